"""The papermill batch runner: order, parameter files, failure handling, index."""

from __future__ import annotations

import json

import nbformat
import pytest

from lift_nb.reports import run_reports


def _notebook(path, body: str, params: str = 'smoke = True\nseed = 0\ndevice = "cpu"\nout_dir = "x"\nvalue = 1'):
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    p = nbformat.v4.new_code_cell(params)
    p.metadata["tags"] = ["parameters"]
    nb.cells = [p, nbformat.v4.new_code_cell(body)]
    nbformat.write(nb, str(path))


FIGURE = """
import lift_nb.notebook as nb, matplotlib.pyplot as plt
nb.setup(out_dir)
fig, ax = plt.subplots(); ax.plot([0, value])
nb.savefig(fig, "line", caption=f"a line to {value}")
"""


@pytest.fixture
def project(tmp_path):
    nbs = tmp_path / "notebooks"
    nbs.mkdir()
    _notebook(nbs / "01_a.ipynb", FIGURE)
    _notebook(nbs / "02_b.ipynb", FIGURE)
    params = tmp_path / "params"
    params.mkdir()
    (params / "02_b.yaml").write_text("value: 7\n")
    return tmp_path


def test_runs_in_order_with_parameter_files_and_indexes(project):
    out = project / "reports"
    runs = run_reports(out=out, notebooks_dir=project / "notebooks", params_dir=project / "params", log=lambda *_: None)
    assert [r.name for r in runs] == ["01_a", "02_b"] and all(r.ok for r in runs)
    assert (out / "02_b" / "line.png").is_file() and (out / "02_b" / "02_b.ipynb").is_file()
    assert json.loads((out / "02_b" / "captions.json").read_text()) == {"line.png": "a line to 7"}
    index = (out / "README.md").read_text()
    assert "[line.png](01_a/line.png) — a line to 1" in index and "a line to 7" in index


def test_a_failure_stops_the_run_and_keeps_earlier_reports(project):
    out = project / "reports"
    run_reports(out=out, notebooks_dir=project / "notebooks", params_dir=project / "params", log=lambda *_: None)
    before = (out / "02_b" / "line.png").read_bytes()
    _notebook(project / "notebooks" / "01_a.ipynb", "raise ValueError('broken on purpose')")
    messages = []
    runs = run_reports(out=out, notebooks_dir=project / "notebooks", params_dir=project / "params",
                       log=messages.append)
    assert [r.ok for r in runs] == [False]  # 02_b was not run
    assert "ValueError" in runs[0].error and "broken on purpose" in runs[0].error
    assert "raise ValueError" in runs[0].error  # the failing cell's source is shown
    assert (out / "02_b" / "line.png").read_bytes() == before  # untouched
    assert (out / "01_a" / "line.png").is_file()  # the last good 01_a is kept too
    assert "Incomplete run" in (out / "README.md").read_text()


def test_index_lists_benchmark_tables_and_says_when_a_run_was_partial(project):
    out = project / "reports"
    (out / "bench").mkdir(parents=True)
    (out / "bench" / "bench_sensor.md").write_text("# Peer trackers on the suite\n\n| a |\n")
    (out / "rasterizer.md").write_text("intro\n## Rasterizer speed\n")
    run_reports(out=out, notebooks_dir=project / "notebooks", params_dir=project / "params", log=lambda *_: None)
    first = json.loads((out / "01_a" / "notebook_run.json").read_text())
    runs = run_reports(out=out, notebooks_dir=project / "notebooks", params_dir=project / "params",
                       only=["02"], log=lambda *_: None)
    assert [r.name for r in runs] == ["02_b"]
    index = (out / "README.md").read_text()
    assert "this run (of 02_b) took" in index
    # the notebook not rerun keeps its own time, date and commit in the index
    assert f"## 01_a — {first['seconds']:.0f} s, {first['utc']} at `{first['commit']}`" in index
    assert json.loads((out / "01_a" / "notebook_run.json").read_text()) == first
    assert "[bench_sensor.md](bench/bench_sensor.md) — Peer trackers on the suite" in index
    assert "[rasterizer.md](rasterizer.md) — Rasterizer speed" in index


def test_replacing_a_report_folder_keeps_the_browser_screenshots(tmp_path):
    """`lift reports` replaces reports/<notebook>/ with the new run; the browser test's screenshots
    (made by `make test`, not by the notebook) and their captions survive it."""
    import json

    from lift_nb.reports import _keep_browser_shots

    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir()
    new.mkdir()
    (old / "browser_x.png").write_bytes(b"png")
    (old / "stale.png").write_bytes(b"old figure")
    (old / "captions.json").write_text(json.dumps({"browser_x.png": "a shot", "stale.png": "old"}))
    (new / "fig.png").write_bytes(b"new")
    (new / "captions.json").write_text(json.dumps({"fig.png": "new figure"}))
    _keep_browser_shots(old, new)
    assert (new / "browser_x.png").read_bytes() == b"png" and not (new / "stale.png").exists()
    assert json.loads((new / "captions.json").read_text()) == {"browser_x.png": "a shot", "fig.png": "new figure"}


def test_report_kernels_talk_over_ipc_and_print_no_tcp_warning(tmp_path):
    """The kernels papermill starts for `lift reports` / `lift sweep` use IPC sockets: the kernel runs
    code, its connection says ipc, and ipykernel's 'running over TCP without encryption' warning
    does not appear on its stderr."""
    import os
    import subprocess
    import sys

    if os.name != "posix":
        pytest.skip("IPC transport is POSIX only")
    nbf = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "from ipykernel.kernelapp import IPKernelApp\n"
        "print(IPKernelApp.instance().transport, 6 * 7)")])
    nbf.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    path = tmp_path / "k.ipynb"
    nbformat.write(nbf, path)
    script = ("import papermill, sys\nfrom lift_nb.reports import local_kernel_config\n"
              f"papermill.execute_notebook({str(path)!r}, {str(path)!r}, kernel_name='python3', progress_bar=False, "
              "config=local_kernel_config())\n")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    out = nbformat.read(path, as_version=4).cells[0].outputs[0]["text"]
    assert out.split() == ["ipc", "42"]
    assert "without encryption" not in r.stderr + r.stdout
