"""`lift bench` serially and on the Dask engine, side by side: wall and CPU time, the ratio, the load.

    python benchmarks/engine.py [--work /tmp/lift_engine_bench] [--methods lift,icp] [--workers 2]
        [--size 160 120] [--views 5 5] [--frames 4] [--idle-load 0.8] [--out reports/engine.md]

Generates (once, not timed) a small suite of synthetic sequences into WORK/suite_*, then runs the
same `lift bench WORK/suite --methods ... --quiet` as a subprocess five times, each from empty run
folders and timed whole (imports, the cluster, the workers' imports included):

1. serially, every core to the one process (torch and the render pool at 2 threads here);
2. `--workers W`: a Dask LocalCluster of W single-threaded worker processes;
3. `--scheduler FILE`: a real cluster, `dask scheduler` and W `dask worker` processes started from
   the command line on the loopback address (lift_nb.harness.loopback), as on several machines,
   with the worker environment the README exports (engine.worker_environment);
4. the same with workers started with Dask's defaults;
5. a rerun of 2 with every run finished (reused without a cluster).

Then it checks that every run's poses.npy / poses.txt are the same bytes in 1 to 4. Before each
command it waits (up to 10 minutes) for the 1-minute load average to fall below --idle-load, so the
table says what the engine does on a machine with its cores free; the load before, during and after
is in the report. Both commands run a snapshot of lift_nb copied into WORK/code first (the checkout
may change under a long measurement).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SEQUENCES = ("box_diffuse_slide", "jug_glossy_tilt", "teabox_diffuse_tilt", "car_diffuse_throw")


def make_suite(suite: Path, size, views, frames) -> None:
    from lift_nb.synthetic import SequenceSpec, generate_sequence

    for name in SEQUENCES:
        if not (suite / name / "metadata.json").is_file():
            print(f"generating {name} ({size[0]}x{size[1]}, {views[0]}x{views[1]} views, {frames} frames) ...",
                  flush=True)
            generate_sequence(SequenceSpec(name, size=tuple(size), frames=frames, views=tuple(views), seed=0),
                              suite / name)


def snapshot(code: Path) -> dict:
    """Copy lift_nb (with its __pycache__: numba's caches stay valid, mtimes kept) to code/; the env to use it."""
    shutil.rmtree(code, ignore_errors=True)
    shutil.copytree(ROOT / "lift_nb", code / "lift_nb")
    return {**os.environ, "PYTHONPATH": str(code)}


def process_cpu(pids) -> float:
    """CPU seconds so far of the processes pids (the command-line cluster's workers, not our children)."""
    import psutil

    total = 0.0
    for pid in pids:
        try:
            t = psutil.Process(pid).cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def timed(cmd: list[str], env: dict, workers=()) -> dict:
    """Run cmd; wall seconds, CPU seconds of it and its children (and of the worker processes
    `workers`), the load before and after."""
    import threading

    load0 = os.getloadavg()
    samples, stop = [], threading.Event()

    def sample() -> None:
        while not stop.wait(5.0):
            samples.append(os.getloadavg()[0])

    sampler = threading.Thread(target=sample, daemon=True)
    ru0, w0 = resource.getrusage(resource.RUSAGE_CHILDREN), process_cpu(workers)
    t0 = time.perf_counter()
    sampler.start()
    r = subprocess.run(cmd, check=False, cwd=env["PYTHONPATH"], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    stop.set()
    sampler.join()
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime) + process_cpu(workers) - w0
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith(("[bench]", "[engine]"))]
    return {"wall": wall, "cpu": cpu, "load0": load0, "load1": os.getloadavg(), "lines": lines,
            "load_mean": sum(samples) / len(samples) if samples else load0[0]}


def run_cpu(out: Path) -> float:
    """Sum over the runs of their own CPU seconds (metrics.json: CPU s/frame × tracked frames + init)."""
    import json

    total = 0.0
    for m in out.glob("runs/*/*/*/metrics.json"):
        d = json.loads(m.read_text())
        total += (d.get("cpu_seconds_per_frame") or 0.0) * max(int(d.get("frames") or 1) - 1, 0)
    return total


def same_files(a: Path, b: Path) -> tuple[int, list[str]]:
    """(runs compared, runs whose poses differ) between two bench outputs."""
    runs = sorted(p.parent.relative_to(a) for p in a.glob("runs/*/*/*/poses.npy"))
    diff = [str(r) for r in runs
            if any((a / r / f).read_bytes() != (b / r / f).read_bytes() for f in ("poses.npy", "poses.txt"))
            or not (b / r / "poses.npy").is_file()]
    return len(runs), diff


def wait_for_idle(limit: float, patience: float = 600.0) -> float:
    """Wait until the 1-minute load average is below limit (or patience seconds passed); the load then."""
    t0 = time.monotonic()
    while os.getloadavg()[0] >= limit and time.monotonic() - t0 < patience:
        time.sleep(10)
    return os.getloadavg()[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--work", default="/tmp/lift_engine_bench")
    p.add_argument("--methods", default="lift,icp")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--size", type=int, nargs=2, default=(160, 120))
    p.add_argument("--views", type=int, nargs=2, default=(5, 5))
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--idle-load", type=float, default=0.8,
                   help="wait for the 1-minute load average to drop below this before each command")
    p.add_argument("--out", default=str(ROOT / "reports" / "engine.md"))
    p.add_argument("--report-only", action="store_true",
                   help="measure nothing: rewrite the report from the measurements saved beside it (OUT .json)")
    args = p.parse_args(argv)
    if args.report_only:
        saved = json.loads(Path(args.out).with_suffix(".json").read_text())
        for k, v in saved["args"].items():
            setattr(args, k, v)
        compared = {k: tuple(v) for k, v in saved["compared"].items()}
        print(write_report(Path(args.out), args, saved["runs"], compared, saved["when"]))
        return 0
    from lift_nb.harness.loopback import loopback_cluster

    work = Path(args.work)
    suite = work / f"suite_{args.size[0]}x{args.size[1]}_{args.views[0]}x{args.views[1]}_{args.frames}f"
    make_suite(suite, args.size, args.views, args.frames)
    env = snapshot(work / "code")
    lift = [sys.executable, "-m", "lift_nb", "bench", str(suite), "--methods", args.methods, "--depth-source",
            "sensor", "--quiet"]
    for sub in ("serial", "engine", "cluster", "cluster_defaults"):
        shutil.rmtree(work / sub, ignore_errors=True)
    w = str(args.workers)
    runs = {}

    def measure(key: str, what: str, cmd: list[str], workers=()) -> None:
        load = wait_for_idle(args.idle_load)
        print(f"{what} (load {load:.2f}) ...", flush=True)
        runs[key] = timed(cmd, env, workers)
        print(f"  {runs[key]['wall']:.1f} s", flush=True)

    measure("serial", "serial", lift + ["--out", str(work / "serial")])
    measure("engine", f"engine, a LocalCluster of {w} workers", lift + ["--out", str(work / "engine"), "--workers", w])
    # The cluster is up before the clock starts, as a cluster of machines would be; its start is timed apart.
    # Twice: workers started with our worker environment (README), and with Dask's defaults.
    for key, defaults in (("cluster", False), ("cluster_defaults", True)):
        t0 = time.perf_counter()
        with loopback_cluster(args.workers, work / f"{key}_procs", env=env, dask_defaults=defaults) as cluster:
            runs[f"{key}_start"] = time.perf_counter() - t0
            measure(key, f"engine, dask scheduler + {w} dask worker processes"
                    + (" (Dask's defaults)" if defaults else ""),
                    lift + ["--out", str(work / key), "--scheduler", str(cluster.scheduler_file)], cluster.worker_pids)
    measure("rerun", "engine rerun (all finished)", lift + ["--out", str(work / "engine"), "--workers", w])
    for key in ("serial", "engine", "cluster", "cluster_defaults"):
        runs[key]["run_cpu"] = run_cpu(work / key)
    compared = {key: same_files(work / "serial", work / key) for key in ("engine", "cluster", "cluster_defaults")}
    measured = {"runs": runs, "compared": compared, "when": time.strftime("%Y-%m-%d %H:%M"),
                "args": {k: v for k, v in vars(args).items() if k != "out"}}
    Path(args.out).with_suffix(".json").write_text(json.dumps(measured, indent=1) + "\n")
    report = write_report(Path(args.out), args, runs, compared, measured["when"])
    print(report)
    return 0 if not any(diff for _, diff in compared.values()) else 1


def reading(runs: dict, workers: int) -> str:
    """What limited the commands: the load, the cores they got, the engine's overhead."""
    s, e, c = runs["serial"], runs["engine"], runs["cluster"]
    cores = os.cpu_count() or 2
    text = (f"Serial, the one process got {s['cpu'] / s['wall']:.2f} of {cores} cores on average: torch and the "
            f"render pool use both cores inside a frame, but much of a frame (Open3D registration, Python between "
            f"the stages, the file writes) runs on one. {workers} single-threaded workers keep both cores busy "
            f"with different runs instead ({e['cpu'] / e['wall']:.2f} and {c['cpu'] / c['wall']:.2f} cores). "
            f"In CPU time the LocalCluster command used {e['cpu']:.1f} s against serial's {s['cpu']:.1f} s: its "
            f"workers' imports and the cluster cost a few seconds, and its runs took {e.get('run_cpu', 0):.1f} CPU s "
            f"against {s.get('run_cpu', 0):.1f} s (a run at one thread spends less on threads waiting for each other).")
    load = max(r["load_mean"] for r in (s, e, c))
    if load > 1.5 * cores:
        text += (f" The load reached {load:.1f} on {cores} cores during a command: other jobs held cores, so "
                 "these wall times are not an idle machine's.")
    return text


def write_report(out: Path, args, runs: dict, compared: dict, when: str) -> str:
    import torch

    import lift_nb

    methods = args.methods.split(",")
    tasks = len(SEQUENCES) * len(methods)
    w = args.workers

    def load(r):
        return f"{r['load0'][0]:.2f} → {r['load1'][0]:.2f} (mean {r['load_mean']:.2f})"

    rows = [("serial (`lift bench ...`), one process, 2 threads", runs["serial"]),
            (f"engine, LocalCluster (`lift bench ... --workers {w}`), {w} × 1 thread", runs["engine"]),
            (f"engine, `dask scheduler` + {w} `dask worker` (`lift bench ... --scheduler FILE`), {w} × 1 thread, "
             "workers started with `worker_environment`", runs["cluster"]),
            ("the same, workers started with Dask's defaults", runs["cluster_defaults"]),
            ("engine rerun, every run finished", runs["rerun"])]
    ratio_e = runs["engine"]["wall"] / runs["serial"]["wall"]
    ratio_c = runs["cluster"]["wall"] / runs["serial"]["wall"]
    cd, c = runs["cluster_defaults"], runs["cluster"]
    longest = max((float(m.group(1)) for ln in runs["serial"]["lines"]
                   if (m := re.search(r"computed, ([0-9.]+) s\)", ln))), default=0.0)
    lines = [
        "# `lift bench` on the Dask engine against the serial run",
        "",
        (f"`benchmarks/engine.py`: {os.cpu_count()} CPU cores, lift_nb {lift_nb.__version__}, torch "
         f"{torch.__version__}, Python {sys.version.split()[0]}; measured {when}, each "
         f"command started once the 1-minute load average was below {args.idle_load} or after 10 minutes of "
         "waiting (the load at each start is in the table). One run of each command: on this machine wall "
         "times of the same command differ by 10–20 % between runs, so compare the ratios, not the seconds."),
        "",
        (f"Bench: {len(SEQUENCES)} synthetic sequences ({', '.join(SEQUENCES)}; {args.size[0]}×{args.size[1]}, "
         f"{args.views[0]}×{args.views[1]} views, {args.frames} frames) × {len(methods)} methods "
         f"({', '.join(methods)}) = {tasks} runs, sensor depth. Each command starts from empty run folders and "
         "is timed whole as a subprocess (imports, the LocalCluster's start and the workers' imports included; "
         f"the command-line cluster was started before the clock, in {runs['cluster_start']:.1f} s, as a cluster "
         "of machines would already be up). CPU s: the command and its children, and the command-line "
         "cluster's worker processes; runs' CPU s: the sum of what "
         "the runs' own metrics.json say (tracking steps only)."),
        "",
        "## Idle machine",
        "",
        "| command | wall s | wall / serial | CPU s | cores it got (CPU s / wall s) | runs' CPU s | load (1 min) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in rows:
        lines.append(f"| {name} | {r['wall']:.1f} | {r['wall'] / runs['serial']['wall']:.2f} | {r['cpu']:.1f} | "
                     f"{r['cpu'] / r['wall']:.2f} | " + (f"{r['run_cpu']:.1f}" if "run_cpu" in r else "–")
                     + f" | {load(r)} |")
    lines += [
        "",
        (f"**Engine / serial wall time: {ratio_e:.2f} (LocalCluster), {ratio_c:.2f} (command-line cluster).**"),
        "",
        reading(runs, w),
        "",
        (f"Workers you start yourself: with Dask's defaults (the nanny's `MALLOC_TRIM_THRESHOLD_=65536`, the "
         f"statistical profiler on) the same runs took {cd['run_cpu']:.1f} CPU s against {c['run_cpu']:.1f} with "
         f"`lift_nb.harness.engine.worker_environment` exported first ({100 * (cd['run_cpu'] / c['run_cpu'] - 1):+.0f} %), "
         f"and the command {cd['wall']:.1f} s against {c['wall']:.1f} s. `lift worker` starts a `dask worker` with it."),
        "",
        "## When the engine helps on one machine",
        "",
        (f"It pays when there are at least as many independent runs as workers and the runs are long next to a "
         f"worker's start (a few seconds of imports): here {tasks} runs, the longest {longest:.0f} s serially. "
         "Its gain is what one process leaves idle: on this machine a run at 2 threads uses "
         f"{runs['serial']['cpu'] / runs['serial']['wall']:.2f} cores, so {w} runs side by side at one thread each "
         "finish sooner. It does not pay for one run (nothing to overlap; use the threads), for a bench of only "
         "peers (each run takes a fraction of a second, less than a worker's imports), or when the longest run "
         "is most of the total (the others finish and a worker waits). On several machines (`dask worker` on "
         "each, `--scheduler`), it scales with the workers up to the number of runs."),
        "",
        "Results: "
        + "; ".join(f"{key}: {n} runs compared with serial, poses.npy and poses.txt "
                    + ("byte-identical in every run" if not diff else f"DIFFER in {diff}")
                    for key, (n, diff) in compared.items()) + ".",
        "",
        "Per-run lines of the commands:",
        "",
        "```",
        *[f"{key:<17}{ln}" for key in ("serial", "engine", "cluster", "cluster_defaults", "rerun")
          for ln in runs[key]["lines"]],
        "```",
        "",
    ]
    text = "\n".join(lines)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return text


if __name__ == "__main__":
    sys.exit(main())
