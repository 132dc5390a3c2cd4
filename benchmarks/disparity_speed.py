"""Disparity speed → the "Speed" block of reports/disparity.md.

On full HCI scenes (512×512, 9×9 views) it times, in one process and one after the other:

* the compiled structure tensor (all views, the stage default; centre cross, the `fast` preset) and
  plane sweep (default, 25 views) of this checkout;
* the previous numpy/OpenCV implementation of the same functions, read from the repository's history
  (commit OLD_COMMIT, loaded as modules beside the new ones) — skipped with a note without git;
* plenpy 0.9.2's structure tensor with the reference code's settings (centre cross, σ 0.75 / 2.0, per
  channel, no fusion; fused here by confidence², sign kept) — skipped with a note when plenpy is
  not importable (it is not a requirement; `pip install plenpy==0.9.2`).

Accuracy (MSE×100, BadPix(0.07) at 50 % and 100 % coverage) is printed for every run, and the largest
difference between the old and new disparity maps. Every time is wall-clock seconds with the load
average (1 min) before the run. The first call in a fresh process compiles the kernels or loads them
from numba's cache: that warm-up runs on a small crop first and is reported separately.

    .venv/bin/python benchmarks/disparity_speed.py                 # cotton + backgammon, writes the report
    .venv/bin/python benchmarks/disparity_speed.py --scenes cotton --repeat 1 --no-write
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lift_nb.disparity import (
    DisparityResult,
    PlaneSweepConfig,
    StructureTensorConfig,
    coverage_metrics,
    estimate_disparity_range,
    plane_sweep_disparity,
    structure_tensor_disparity,
)

REAL = Path(os.environ.get("LIFT_REAL_DATA", ROOT.parent / "shared" / "data" / "real"))
OLD_COMMIT = "f4417d5d06ef565bcea80c127b4cf6417059535a"  # last numpy/OpenCV version of both modules
BEGIN, END = "<!-- speed:begin -->", "<!-- speed:end -->"
COVERAGES = (0.5, 1.0)


def load_old(commit: str) -> tuple[dict | None, str]:
    """The two modules as of `commit`, imported as lift_nb.disparity._old_<name> (relative imports
    resolve inside the current package)."""
    mods = {}
    tmp = Path(tempfile.mkdtemp(prefix="lift_old_disparity_"))
    for name in ("structure_tensor", "plane_sweep"):
        try:
            src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:lift_nb/disparity/{name}.py"],
                                 check=True, capture_output=True, text=True).stdout
        except (OSError, subprocess.CalledProcessError) as exc:
            return None, f"old implementation not available ({commit[:7]}: {exc})"
        path = tmp / f"_old_{name}.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location(f"lift_nb.disparity._old_{name}", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        mods[name] = mod
    return mods, f"commit {commit[:7]}"


def load_plenpy():
    """plenpy's LightField, or (None, why). plenpy 0.9.2 imports pkg_resources (gone from recent
    setuptools) for one data path; a stand-in module provides that function."""
    try:
        import pkg_resources  # noqa: F401
    except ImportError:
        import importlib.resources

        shim = types.ModuleType("pkg_resources")
        shim.resource_filename = lambda pkg, name: str(importlib.resources.files(pkg) / name)
        sys.modules["pkg_resources"] = shim
    try:
        import logging

        import plenpy
        from plenpy.lightfields import LightField as PlenpyLightField

        logging.getLogger("plenpy").setLevel(logging.WARNING)
        return PlenpyLightField, f"plenpy {plenpy.__version__}"
    except Exception as exc:  # noqa: BLE001 - not installed or broken (any error): skip the column
        return None, f"plenpy not importable ({type(exc).__name__}: {exc})"


def warm_up(small) -> None:
    for views in ("all", "cross"):
        structure_tensor_disparity(small, StructureTensorConfig(views=views, disparity_range=(-1, 1)))
    plane_sweep_disparity(small, PlaneSweepConfig(disparity_range=(-1, 1)))


def plenpy_disparity(PLF, lf):
    """The reference code's call: (H, W, 6) disparities and confidences (2 directions × RGB)."""
    return PLF(lf.images.astype(np.float64)).get_disparity(method="structure_tensor", fusion_method="no_fusion",
                                                            vmin=-100, vmax=100)


def timed(fn, *args):
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    out = fn(*args)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru.ru_utime - ru0.ru_utime) + (ru.ru_stime - ru0.ru_stime)
    return out, {"wall": wall, "cpu": cpu, "load": load}


def metrics(r: DisparityResult, gt: np.ndarray) -> str:
    m = coverage_metrics(r, gt, COVERAGES)
    return " · ".join(f"{x['mse_x100']:.4f} / {100 * x['badpix']:.4f} %" for x in m)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="*", default=["cotton", "backgammon"])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each new implementation (min and median)")
    ap.add_argument("--no-old", action="store_true", help="skip the previous implementation")
    ap.add_argument("--out", default=str(ROOT / "reports" / "disparity.md"))
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from lift_nb.disparity._kernels import num_threads
    from lift_nb.io import read_hci_scene

    old, old_note = (None, "skipped (--no-old)") if args.no_old else load_old(OLD_COMMIT)
    PLF, plenpy_note = load_plenpy()
    print(f"old: {old_note}; {plenpy_note}", flush=True)

    methods = [("D_s all views (default)", "st", StructureTensorConfig(views="all")),
               ("D_s centre cross (`fast`)", "st", StructureTensorConfig(views="cross")),
               ("D_d plane sweep (default)", "ps", PlaneSweepConfig())]
    rows, warm = [], None
    for name in args.scenes:
        path = REAL / "hci_4d_lf_benchmark" / name
        if not path.is_dir():
            rows.append(f"| {name} | (skipped: {path} not found) | | | | | | |")
            continue
        lf = read_hci_scene(path)
        gt = lf.meta["gt_disparity"]
        if warm is None:  # compile or load the kernels once, on a crop
            _, warm = timed(warm_up, lf.crop(0, 0, 64, 48))
            print(f"warm-up {warm['wall']:.1f} s", flush=True)
        rng, t_rng = timed(estimate_disparity_range, lf)
        print(f"{name}: range {rng[0]:.3f} .. {rng[1]:.3f} in {t_rng['wall']:.2f} s", flush=True)
        for label, kind, cfg in methods:
            cfg.disparity_range = rng
            new_fn = structure_tensor_disparity if kind == "st" else plane_sweep_disparity
            runs = []
            for _ in range(max(1, args.repeat)):
                r_new, t = timed(new_fn, lf, cfg)
                runs.append(t)
                print(f"  {label} new: {t['wall']:.2f} s (cpu {t['cpu']:.2f} s, load {t['load']:.1f})", flush=True)
            walls = sorted(t["wall"] for t in runs)
            t_min, t_med = walls[0], float(np.median(walls))
            cpu_med = float(np.median([t["cpu"] for t in runs]))
            load_new = float(np.mean([t["load"] for t in runs]))
            old_cell, acc_old, diff_cell, ratio_cell = "—", "—", "—", "—"
            if old is not None:
                mod = old["structure_tensor" if kind == "st" else "plane_sweep"]
                old_fn = mod.structure_tensor_disparity if kind == "st" else mod.plane_sweep_disparity
                old_cfg = (mod.StructureTensorConfig if kind == "st" else mod.PlaneSweepConfig)(
                    **{k: getattr(cfg, k) for k in cfg.__dataclass_fields__})
                r_old, t_old = timed(old_fn, lf, old_cfg)
                print(f"  {label} old: {t_old['wall']:.2f} s (cpu {t_old['cpu']:.2f} s, load {t_old['load']:.1f})",
                      flush=True)
                old_cell = f"{t_old['wall']:.1f} (cpu {t_old['cpu']:.1f}; load {t_old['load']:.1f})"
                ratio_cell = f"{t_old['wall'] / t_med:.0f}×"
                acc_old = metrics(r_old, gt)
                dd = np.abs(r_new.disparity.astype(np.float64) - r_old.disparity)
                dc = np.abs(r_new.confidence.astype(np.float64) - r_old.confidence)
                diff_cell = f"{np.nanmax(dd):.1e} px ({int((dd > 1e-3).sum())} px > 1e-3); {dc.max():.1e}"
            rows.append(f"| {name} | {label} | {old_cell} | {t_min:.2f} / {t_med:.2f} (cpu {cpu_med:.2f}; "
                        f"load {load_new:.1f}) | "
                        f"{ratio_cell} | {acc_old} | {metrics(r_new, gt)} | {diff_cell} |")
            print(rows[-1], flush=True)
        if PLF is not None:
            (d, c), t = timed(plenpy_disparity, PLF, lf)
            from lift_nb.disparity.structure_tensor import fuse_by_confidence

            r = DisparityResult(*fuse_by_confidence(d, c, -1, None))
            rows.append(f"| {name} | plenpy 0.9.2 structure tensor (cross, reference settings) | — | "
                        f"{t['wall']:.2f} (cpu {t['cpu']:.2f}; load {t['load']:.1f}) | — | — | {metrics(r, gt)} | — |")
            print(rows[-1], flush=True)
        else:
            rows.append(f"| {name} | plenpy: {plenpy_note} | | | | | | |")

    loads = os.getloadavg()
    intro = (f"One process on {platform.machine()}, {os.cpu_count()} CPU cores shared with other jobs, "
             f"{num_threads()} worker threads; load average at the end {loads[0]:.1f} / {loads[1]:.1f} / "
             f"{loads[2]:.1f} (1 / 5 / 15 min). Seconds are wall-clock for the whole call on a 512×512, 9×9 "
             "scene with the disparity range given (estimated once per scene, not timed here), each with "
             "the 1-minute load average before it and the process's CPU seconds (user + system, all "
             "threads) in brackets. *old* = the previous numpy/OpenCV code "
             f"({old_note}), one run; *new* = this checkout, min / median of {max(1, args.repeat)} runs; "
             "speed-up = old / new median. Accuracy: MSE×100 / BadPix(0.07) at 50 % · 100 % coverage. "
             "Δ: largest |d_new − d_old| (pixels above 1e-3 px), largest |c_new − c_old|.")
    block = [BEGIN, "### Speed (generated by `benchmarks/disparity_speed.py`)", "", intro, "",
             (f"First call in the process (compiling the kernels or loading them from numba's cache, on a "
              f"64×48 crop): {warm['wall']:.1f} s.") if warm else "", "",
             "| scene | method | old s | new s | speed-up | old accuracy | new accuracy | Δ old → new |",
             "|---|---|---|---|---|---|---|---|", *rows, "", END]
    text = "\n".join(block) + "\n"
    print(text)
    if not args.no_write:
        out = Path(args.out)
        cur = out.read_text() if out.is_file() else ""
        if BEGIN in cur and END in cur:
            head, rest = cur.split(BEGIN, 1)
            cur = head + text.rstrip("\n") + rest.split(END, 1)[1]
        else:
            cur = cur.rstrip("\n") + "\n\n" + text
        out.write_text(cur)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
