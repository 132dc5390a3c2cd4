"""`lift bench` on the Dask engine: two tiny runs on a 2-worker LocalCluster give the serial run's
files bit for bit, a broken sequence is reported while the others finish, a rerun reuses the
finished runs without starting a cluster, and the Slurm job script pins the threads."""

from __future__ import annotations

import csv
import json
import os
import re

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.harness.bench import BenchFailed, run_bench
from lift_nb.harness.engine import Engine, Task, run_tasks

TIMING_KEYS = {"seconds_per_frame", "cpu_seconds_per_frame", "seconds_init"}
TIMING_COLUMNS = {"s_per_frame", "cpu_s_per_frame"}


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    root = tmp_path_factory.mktemp("suite")
    scene = ProceduralScene(size=(48, 36), views=(3, 3))
    write_procedural_sequence(root / "slide", 3, scene, procedural_trajectory(3, step_t=(0.003, 0.0, 0.0)))
    write_procedural_sequence(root / "depth", 3, scene, procedural_trajectory(3, step_t=(0.0, 0.0, 0.004)))
    (root / "zz_broken").mkdir()
    (root / "zz_broken" / "metadata.json").write_text("{ not json")  # a sequence folder cut short
    return root


def _csv(path):
    with open(path) as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(fh)]


def _metrics(path):
    return {k: v for k, v in json.loads(path.read_text()).items() if k not in TIMING_KEYS}


def test_two_runs_on_a_two_worker_cluster_equal_the_serial_run(suite, tmp_path):
    serial, dist = tmp_path / "serial", tmp_path / "dask"
    run_bench(suite, ["icp"], serial, depth_source="gt", sequences=["slide", "depth"])
    lines = []
    res = run_bench(suite, ["icp"], dist, depth_source="gt", engine=Engine("dask", workers=2), log=lines.append,
                    raise_on_failure=False)
    assert any(s.startswith("[engine] a Dask LocalCluster of 2 worker") for s in lines)
    # The broken folder is one failed run, reported; the two others finished.
    assert [(f["sequence"], f["method"]) for f in res.failed] == [("zz_broken", "icp")]
    assert res.failed[0]["error"].startswith("LiftDataError") and "zz_broken" in res.failed[0]["error"]
    assert any("[bench] zz_broken / icp: FAILED" in s for s in lines)
    assert "1 run(s) failed" in res.md_path.read_text() and "zz_broken / icp" in res.md_path.read_text()
    assert "Traceback" in (dist / "bench_gt.failed.txt").read_text()
    # Bit for bit: the same poses (bytes), metrics and per-frame poses as the serial run.
    for seq in ("slide", "depth"):
        a, b = serial / "runs" / "gt" / "icp" / seq, dist / "runs" / "gt" / "icp" / seq
        for name in ("poses.npy", "poses.txt"):
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
        assert _metrics(a / "metrics.json") == _metrics(b / "metrics.json")
        fa = [json.loads(ln) for ln in (a / "frames.jsonl").read_text().splitlines()]
        fb = [json.loads(ln) for ln in (b / "frames.jsonl").read_text().splitlines()]
        assert [r["pose"] for r in fa] == [r["pose"] for r in fb]
        assert [r["settings_hash"] for r in fa] == [r["settings_hash"] for r in fb]
        assert np.array_equal(np.load(a / "poses.npy"), np.load(b / "poses.npy"))
    assert _csv(serial / "bench_gt.csv") == _csv(dist / "bench_gt.csv")
    # A rerun skips the finished runs: read here, no cluster, nothing recomputed.
    stamp = (dist / "runs" / "gt" / "icp" / "slide" / "frames.jsonl").read_bytes()
    again = []
    res2 = run_bench(suite, ["icp"], dist, depth_source="gt", sequences=["slide", "depth"],
                     engine=Engine("dask", workers=2), log=again.append)
    assert not any(s.startswith("[engine]") for s in again)
    assert len(again) == 2 and all("(0 frames computed" in s for s in again)
    assert (dist / "runs" / "gt" / "icp" / "slide" / "frames.jsonl").read_bytes() == stamp
    assert not res2.failed and not (dist / "bench_gt.failed.txt").exists()


def test_serial_bench_reports_a_broken_sequence_and_finishes_the_rest(suite, tmp_path, capsys):
    from lift_nb.cli import main

    out = tmp_path / "b"
    with pytest.raises(BenchFailed, match="1 run.s. failed, first zz_broken / icp") as info:
        run_bench(suite, ["icp"], out, depth_source="gt", sequences=["depth", "zz_broken"])
    assert [r["sequence"] for r in info.value.result.rows] == ["depth", "mean"]
    assert (out / "runs" / "gt" / "icp" / "depth" / "metrics.json").is_file()
    capsys.readouterr()
    assert main(["bench", str(suite), "--methods", "icp", "--out", str(out), "--depth-source", "gt",
                 "--only", "depth,zz_broken", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "| depth | icp |" in cap.out and "zz_broken / icp" in cap.out and "1 run(s) failed" in cap.err


def test_engine_outcomes_threads_and_arguments():
    import torch

    before = (torch.get_num_threads(), os.environ.get("OMP_NUM_THREADS"))
    out = run_tasks([Task("a", os.getpid), Task("b", int, ("x",)), Task("t", torch.get_num_threads),
                     Task("e", os.getenv, ("LIFT_RENDER_THREADS",))], Engine(threads=1))
    assert out[0].ok and out[0].value == os.getpid() and not out[1].ok
    assert out[1].error.startswith("ValueError") and "Traceback" in out[1].traceback
    assert out[2].value == 1 and out[3].value == "1"  # inside a task: one thread
    assert (torch.get_num_threads(), os.environ.get("OMP_NUM_THREADS")) == before  # restored after it
    with pytest.raises(LiftDataError, match="unique"):
        run_tasks([Task("a", os.getpid), Task("a", os.getpid)])
    with pytest.raises(LiftDataError, match="need the dask engine"):
        Engine("serial", workers=2)
    with pytest.raises(LiftDataError, match="engine must be"):
        Engine("ray")
    assert Engine("dask").task_threads == 1 and Engine().task_threads is None

    from lift_nb.cli import build_parser
    from lift_nb.cli.cmd_bench import engine_from_args

    p = build_parser()
    e = engine_from_args(p.parse_args(["bench", "s", "--scheduler", "tcp://h:8786"]))
    assert e.kind == "dask" and e.scheduler == "tcp://h:8786"
    assert engine_from_args(p.parse_args(["bench", "s"])).kind == "serial"
    assert engine_from_args(p.parse_args(["bench", "s", "--workers", "3"])) == Engine("dask", workers=3)


def test_slurm_job_script_runs_one_single_threaded_worker():
    pytest.importorskip("dask_jobqueue")
    from lift_nb.harness.engine import slurm_cluster

    cluster = slurm_cluster(Engine("dask", slurm_jobs=2))
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH" in script and "--nthreads 1" in script
    assert "export OMP_NUM_THREADS=1" in script and "export LIFT_RENDER_THREADS=1" in script
    assert "export MALLOC_MMAP_THRESHOLD_=" in script and "PROFILE__ENABLED=False" in script


def test_lift_bench_joins_a_running_cluster(suite, tmp_path, capsys):
    """The same command pointed at a cluster that is already up (--scheduler ADDRESS) splits its runs
    over that cluster's workers."""
    import logging

    from distributed import Client, LocalCluster

    from lift_nb.cli import main

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        pids = set(client.run(os.getpid).values())
        out = tmp_path / "joined"
        assert main(["bench", str(suite), "--methods", "cv-odometry", "--out", str(out), "--depth-source", "gt",
                     "--only", "slide,depth", "--scheduler", cluster.scheduler_address, "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(f"[engine] the Dask cluster at {cluster.scheduler_address}" in s for s in lines)
    ran = [s for s in lines if s.startswith("[bench]")]
    assert len(ran) == 2 and all("ADD AUC" in s for s in ran)
    assert {int(re.search(r" s on [^:]+:(\d+)", s).group(1)) for s in ran} <= pids  # on the cluster's workers
    assert (out / "runs" / "gt" / "cv-odometry" / "slide" / "poses.npy").is_file()


def _same_run(a, b):
    for name in ("poses.npy", "poses.txt"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), (a, name)
    assert _metrics(a / "metrics.json") == _metrics(b / "metrics.json")
    fa = [json.loads(ln)["pose"] for ln in (a / "frames.jsonl").read_text().splitlines()]
    assert fa == [json.loads(ln)["pose"] for ln in (b / "frames.jsonl").read_text().splitlines()]


def test_lift_bench_on_a_dask_scheduler_and_two_dask_worker_processes_equals_the_serial_run(suite, tmp_path):
    """The multi-machine path for real, on loopback: `dask scheduler` and two `dask worker` processes
    started from the command line, `lift bench --scheduler FILE` run as a user runs it (a subprocess),
    and every run (lift and a peer) equal to the serial run bit for bit."""
    import subprocess
    import sys

    from lift_nb.harness.loopback import loopback_cluster

    serial, dist = tmp_path / "serial", tmp_path / "cluster_out"
    run_bench(suite, ["lift", "icp"], serial, depth_source="gt", sequences=["slide", "depth"])
    with loopback_cluster(2, tmp_path / "cluster") as cluster:
        assert cluster.address.startswith("tcp://127.0.0.1:") and len(set(cluster.worker_pids)) == 2
        r = subprocess.run([sys.executable, "-m", "lift_nb", "bench", str(suite), "--methods", "lift,icp",
                            "--only", "slide,depth", "--depth-source", "gt", "--out", str(dist),
                            "--scheduler", str(cluster.scheduler_file), "--quiet"],
                           capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert any(f"[engine] the Dask cluster at {cluster.scheduler_file}" in s and "2 worker(s)" in s for s in lines)
    ran = [s for s in lines if s.startswith("[bench]")]
    assert len(ran) == 4 and all("ADD AUC" in s for s in ran)
    assert {int(re.search(r" s on [^:]+:(\d+)", s).group(1)) for s in ran} <= set(cluster.worker_pids)
    for method in ("lift", "icp"):
        for seq in ("slide", "depth"):
            _same_run(serial / "runs" / "gt" / method / seq, dist / "runs" / "gt" / method / seq)
    assert _csv(serial / "bench_gt.csv") == _csv(dist / "bench_gt.csv")


def test_lift_worker_joins_a_scheduler_with_the_worker_environment(tmp_path, capsys):
    """`lift worker FILE` becomes a `dask worker` that joins the scheduler with one thread and the
    environment of engine.worker_environment; a missing scheduler file is one line."""
    import subprocess
    import sys

    from distributed import Client

    from lift_nb.cli import main
    from lift_nb.harness.engine import worker_environment
    from lift_nb.harness.loopback import loopback_cluster

    with loopback_cluster(0, tmp_path / "cluster") as cluster:
        proc = subprocess.Popen([sys.executable, "-m", "lift_nb", "worker", str(cluster.scheduler_file)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            with Client(cluster.address, timeout="30s") as client:
                client.wait_for_workers(1, timeout=120)
                info = client.scheduler_info(n_workers=-1)["workers"]
                seen = client.run(lambda: {k: os.environ.get(k) for k in worker_environment(1)})
        finally:
            proc.terminate()
            try:
                out = proc.communicate(timeout=60)[0]
            except subprocess.TimeoutExpired:
                proc.kill()
                out = proc.communicate()[0]
    assert [w["nthreads"] for w in info.values()] == [1]
    assert list(seen.values()) == [worker_environment(1)]
    assert out.splitlines()[0].startswith("lift worker: dask worker --scheduler-file ")
    assert main(["worker", str(tmp_path / "nowhere.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere.json: no such scheduler file" in err[0]


def test_tables_only_tabulates_the_finished_runs_and_computes_nothing(suite, tmp_path, capsys):
    from lift_nb.cli import main

    out = tmp_path / "t"
    run_bench(suite, ["icp"], out, depth_source="gt", sequences=["slide"])
    before = _csv(out / "bench_gt.csv")
    capsys.readouterr()
    assert main(["bench", str(suite), "--methods", "icp,colored-icp", "--out", str(out), "--depth-source", "gt",
                 "--only", "slide,depth", "--tables-only", "--quiet"]) == 0
    cap = capsys.readouterr()
    rows = _csv(out / "bench_gt.csv")
    assert [(r["sequence"], r["method"]) for r in rows] == [("slide", "icp"), ("mean", "icp")]
    assert rows == before  # the finished run's numbers, read back; the unfinished ones left out
    assert "left out" in cap.out and "gt/colored-icp/depth" in cap.out
    assert not (out / "runs" / "gt" / "colored-icp").exists() and not (out / "runs" / "gt" / "icp" / "depth").exists()
