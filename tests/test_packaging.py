"""Packaging conventions: `python -m lift_nb`, `lift --version`, pyproject.toml's dependencies (the
runtime part of requirements.txt), and `pip install .` into a throwaway venv giving a working `lift`."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import lift_nb

REPO = Path(__file__).resolve().parents[1]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirements() -> tuple[dict, dict]:
    text = (REPO / "requirements.txt").read_text()
    runtime, _, tests = text.partition("# --- test-only")
    pin = re.compile(r"^([A-Za-z0-9_.\-]+)==([^\s#]+)", re.M)
    return ({_norm(n): v for n, v in pin.findall(runtime)}, {_norm(n): v for n, v in pin.findall(tests)})


def test_pyproject_declares_the_runtime_requirements():
    from packaging.requirements import Requirement

    deps = [Requirement(d) for d in tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]]
    declared = {_norm(r.name): r for r in deps}
    runtime, tests = _requirements()
    assert set(declared) - {"torch"} == set(runtime), "pyproject.toml and requirements.txt name other packages"
    for name, version in runtime.items():
        assert declared[name].specifier.contains(version), f"{name}=={version} is outside {declared[name]}"
    assert not set(tests) & set(declared), "test-only packages must not be runtime dependencies"
    import torch

    assert declared["torch"].specifier.contains(torch.__version__.split("+")[0])


def test_every_pin_is_used():
    """Each pinned package is imported by lift_nb / the notebooks / tools / tests, or named in
    requirements.txt's comment as the pinned dependency of one that is."""
    runtime, tests = _requirements()
    text = (REPO / "requirements.txt").read_text()
    comment = " ".join(ln for ln in text.splitlines() if ln.startswith("#"))
    imports = {"opencv-python-headless": "cv2", "open3d-cpu": "open3d", "pyyaml": "yaml", "huggingface-hub":
               "huggingface_hub", "pytest": "pytest"}
    code = "\n".join(p.read_text(errors="replace") for d in ("lift_nb", "notebooks", "tools", "tests")
                     for p in (REPO / d).rglob("*.py"))
    unused = []
    for name in {**runtime, **tests}:
        mod = imports.get(name, name.replace("-", "_"))
        if not re.search(rf"^\s*(import|from) {re.escape(mod)}\b", code, re.M) and name not in comment:
            unused.append(name)
    assert not unused, f"pinned but unused: {unused} (drop them or say why in requirements.txt)"


def test_python_m_lift_nb_and_version():
    r = subprocess.run([sys.executable, "-m", "lift_nb", "--version"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == f"lift_nb {lift_nb.__version__}"
    r = subprocess.run([sys.executable, "-m", "lift_nb", "generate", "--list"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and "scenes are OBJECT_MATERIAL_MOTION" in r.stdout


@pytest.mark.slow
def test_pip_install_into_a_venv_that_has_torch(tmp_path):
    """`pip install .` (no network: --no-index) into a fresh venv that sees this environment's
    packages (torch and the rest) through a .pth file: pip finds every declared dependency satisfied,
    installs lift_nb itself, and its `lift` runs from outside the checkout."""
    import site
    import venv

    env = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False, symlinks=True).create(env)
    py = env / "bin" / "python"
    sp = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        capture_output=True, text=True, check=True).stdout.strip()
    # this environment's site-packages as plain path entries (their .pth files, e.g. the editable
    # install of lift_nb, are not run), after the new venv's own
    (Path(sp) / "outer.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    # a copy of what the sdist holds, so setuptools' build/ and egg-info stay out of the checkout
    import shutil

    src = tmp_path / "src"
    shutil.copytree(REPO / "lift_nb", src / "lift_nb", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / f, src / f)
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-index",
                        "--no-build-isolation", str(src)], capture_output=True, text=True, timeout=600,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    check = subprocess.run([str(py), "-m", "pip", "check"], capture_output=True, text=True, timeout=300)
    lift = env / "bin" / "lift"
    assert lift.is_file()
    out = subprocess.run([str(lift), "--version"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 0 and out.stdout.strip() == f"lift_nb {lift_nb.__version__}", out.stderr
    where = subprocess.run([str(py), "-c", "import lift_nb, torch; print(lift_nb.__file__)"], capture_output=True,
                           text=True, timeout=120, cwd=tmp_path).stdout.strip()
    assert where.startswith(sp), f"lift_nb imported from {where}, not the new venv"
    info = subprocess.run([str(lift), "generate", "--list"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert info.returncode == 0, info.stderr
    assert "lift-nb" not in check.stdout.lower() or check.returncode == 0, check.stdout
