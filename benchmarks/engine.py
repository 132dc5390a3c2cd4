"""`lift bench` serially and on the Dask engine, side by side: wall and CPU time, the ratio, the load.

    python benchmarks/engine.py [--work /tmp/lift_engine_bench] [--methods lift,icp] [--workers 2]
        [--size 160 120] [--views 5 5] [--frames 4] [--out reports/engine.md]

Generates (once, not timed) a small suite of two synthetic sequences into WORK/suite_*, then runs the
same `lift bench WORK/suite --methods ... --quiet` twice as a subprocess: serially into WORK/serial
and with `--workers W` (a Dask LocalCluster) into WORK/engine, each from empty run folders, so both
include the start-up (imports, the cluster, the workers' imports). Then it checks that every run's
poses.npy / poses.txt are the same bytes, and times a rerun on the engine (every run finished:
reused without a cluster). Both commands run a snapshot of lift_nb copied into WORK/code first (the
checkout may change under a long measurement). The machine is shared: CPU seconds (the command and
its children, workers included; and each run's own, from its metrics.json) and os.getloadavg()
before and after each command are in the report.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SEQUENCES = ("box_diffuse_slide", "jug_glossy_tilt")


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


def timed(cmd: list[str], env: dict) -> dict:
    """Run cmd; wall seconds, CPU seconds of it and its children, the load before and after."""
    import threading

    load0 = os.getloadavg()
    samples, stop = [], threading.Event()

    def sample() -> None:
        while not stop.wait(5.0):
            samples.append(os.getloadavg()[0])

    sampler = threading.Thread(target=sample, daemon=True)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    sampler.start()
    r = subprocess.run(cmd, check=False, cwd=env["PYTHONPATH"], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    stop.set()
    sampler.join()
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--work", default="/tmp/lift_engine_bench")
    p.add_argument("--methods", default="lift,icp")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--size", type=int, nargs=2, default=(160, 120))
    p.add_argument("--views", type=int, nargs=2, default=(5, 5))
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--out", default=str(ROOT / "reports" / "engine.md"))
    args = p.parse_args(argv)
    work = Path(args.work)
    suite = work / f"suite_{args.size[0]}x{args.size[1]}_{args.views[0]}x{args.views[1]}_{args.frames}f"
    make_suite(suite, args.size, args.views, args.frames)
    env = snapshot(work / "code")
    lift = [sys.executable, "-m", "lift_nb", "bench", str(suite), "--methods", args.methods, "--depth-source",
            "sensor", "--quiet"]
    for sub in ("serial", "engine"):
        shutil.rmtree(work / sub, ignore_errors=True)
    runs = {}
    print("serial ...", flush=True)
    runs["serial"] = timed(lift + ["--out", str(work / "serial")], env)
    print(f"  {runs['serial']['wall']:.1f} s", flush=True)
    print(f"engine ({args.workers} workers) ...", flush=True)
    runs["engine"] = timed(lift + ["--out", str(work / "engine"), "--workers", str(args.workers)], env)
    print(f"  {runs['engine']['wall']:.1f} s", flush=True)
    print("engine rerun (all finished) ...", flush=True)
    runs["rerun"] = timed(lift + ["--out", str(work / "engine"), "--workers", str(args.workers)], env)
    runs["serial"]["run_cpu"], runs["engine"]["run_cpu"] = run_cpu(work / "serial"), run_cpu(work / "engine")
    n, diff = same_files(work / "serial", work / "engine")
    ratio = runs["engine"]["wall"] / runs["serial"]["wall"]
    report = write_report(Path(args.out), args, runs, ratio, n, diff)
    print(report)
    return 0 if not diff else 1


def reading(runs: dict) -> str:
    """One paragraph on what limited the two commands (the load, the cores they got, the engine's overhead)."""
    s, e = runs["serial"], runs["engine"]
    load = (s["load_mean"] + e["load_mean"]) / 2
    text = (f"The engine command used {e['cpu'] - s['cpu']:+.1f} CPU s more than the serial one (the workers' own "
            f"imports of torch, Open3D and lift_nb, the cluster), its runs {e.get('run_cpu', 0) - s.get('run_cpu', 0):+.1f} s.")
    if load > 2 * (os.cpu_count() or 2):
        text += (f" The load averaged {load:.0f} on {os.cpu_count()} cores during the runs: both commands got only what "
                 f"the other jobs left ({s['cpu'] / s['wall']:.2f} and {e['cpu'] / e['wall']:.2f} cores), so the wall "
                 "times say how busy the machine was, not how well the runs split; the ratio needs a machine with "
                 "its cores free.")
    return text


def write_report(out: Path, args, runs: dict, ratio: float, n: int, diff: list) -> str:
    import torch

    import lift_nb

    methods = args.methods.split(",")
    tasks = len(SEQUENCES) * len(methods)

    def load(r):
        return f"{r['load0'][0]:.1f} → {r['load1'][0]:.1f} (mean {r['load_mean']:.1f})"

    rows = [("serial (`lift bench ...`)", runs["serial"]),
            (f"engine (`lift bench ... --workers {args.workers}`)", runs["engine"]),
            ("engine rerun, every run finished", runs["rerun"])]
    lines = [
        "# `lift bench` on the Dask engine against the serial run",
        "",
        (f"`benchmarks/engine.py`: {os.cpu_count()} CPU cores (shared with other jobs), lift_nb "
         f"{lift_nb.__version__}, torch {torch.__version__}, Python {sys.version.split()[0]}; measured "
         f"{time.strftime('%Y-%m-%d %H:%M')}."),
        "",
        (f"Bench: {len(SEQUENCES)} synthetic sequences ({', '.join(SEQUENCES)}; {args.size[0]}×{args.size[1]}, "
        f"{args.views[0]}×{args.views[1]} views, {args.frames} frames) × "
        f"{len(methods)} methods ({', '.join(methods)}) = {tasks} runs, sensor depth. Each command starts "
        "from empty run folders and is timed whole as a subprocess (imports, cluster start and the workers' "
        "imports included). CPU s: the command and its children (the workers); runs' CPU s: the sum of "
        "what the runs' own metrics.json say (tracking steps only). Load: the 1-minute load average "
        "before → after."),
        "",
        "| command | wall s | CPU s | cores it got (CPU s / wall s) | runs' CPU s | load (1 min) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [f"| {name} | {r['wall']:.1f} | {r['cpu']:.1f} | {r['cpu'] / r['wall']:.2f} | "
              + (f"{r['run_cpu']:.1f}" if "run_cpu" in r else "–") + f" | {load(r)} |" for name, r in rows]
    lines += [
        "",
        (f"**Engine / serial wall time: {ratio:.2f}** (target ≤ 0.6 on this 2-core machine). Cores it got: "
         "how many of the machine's 2 cores the command's processes ran on, on average; a load far above 2 "
         "means other jobs held most of them."),
        "",
        reading(runs),
        "",
        f"Results: {n} runs compared, poses.npy and poses.txt "
        + ("byte-identical in every run." if not diff else f"DIFFER in {diff}."),
        "",
        "Per-run lines of the two commands:",
        "",
        "```",
        *[f"serial  {ln}" for ln in runs["serial"]["lines"]],
        *[f"engine  {ln}" for ln in runs["engine"]["lines"]],
        *[f"rerun   {ln}" for ln in runs["rerun"]["lines"]],
        "```",
        "",
    ]
    text = "\n".join(lines)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return text


if __name__ == "__main__":
    sys.exit(main())
