"""Rasterizer speed: one pass over all 81 subviews of a 9×9 light field, every available backend
side by side, and how the cpu backend's worker threads scale. Writes reports/rasterizer.md.

Scene (lift_nb.testing): N Gaussians on the surface of a bumpy 10 cm object 0.5 m in
front of an ideal 9×9 rig with 5 mm baseline; SH degree 3; 128×128 px per view with f = 480 px
(a 128 px crop of a ~600 px focal length camera, scaled so the object's 96 px footprint stays in
the crop across the rig's ±19 px parallax). Times exclude warm-up; numba's compile time and cache
load time are measured separately in fresh processes.

    .venv/bin/python benchmarks/rasterizer.py                 # everything, ~10–20 min on the 2-core machines
    .venv/bin/python benchmarks/rasterizer.py --quick         # cpu only, fewer repeats, no subprocesses
    .venv/bin/python benchmarks/rasterizer.py --threads-only  # thread scaling + speed of light, printed only
    .venv/bin/python benchmarks/rasterizer.py --before HEAD~1 # also time the lift_nb of a git ref, same run

Thread scaling is measured in one process, 1 and 2 worker threads interleaved, once as the machine
is and once beside a busy process (one core spinning); every condition reports the load average and
the CPU the *other* processes used meanwhile (from /proc/stat), so "idle" is a measured claim.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lift_nb.render import raster_cpu, render
from lift_nb.testing import object_gaussians, pinhole, rig_poses

SIZE = 128
FOCAL = 480.0


def _loss(out):
    return out.rgb.mean() + out.alpha.mean() + 0.1 * out.depth.mean()


def time_pass(backend, gaussians, c2w, K, repeats, settings=None):
    """Medians of (forward wall s, forward + backward wall s, forward + backward process CPU s).

    The forward records autograd (what training pays). CPU seconds are summed over all threads of
    the process: on a shared machine they show the work done independently of how many cores the
    process actually got.
    """
    fwd, total, cpu = [], [], []
    out = None
    for _ in range(repeats):
        g = gaussians.clone().requires_grad_()
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = render(g, c2w, K, SIZE, SIZE, backend=backend, settings=settings)
        t1 = time.perf_counter()
        _loss(out).backward()
        t2 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        fwd.append(t1 - t0)
        total.append(t2 - t0)
    return statistics.median(fwd), statistics.median(total), statistics.median(cpu), out


# ---- machine load ----------------------------------------------------------------------------------


def load_average() -> str:
    try:
        return " / ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def autogroup() -> str:
    """Whether Linux shares the CPU between sessions (autogroup) rather than between threads."""
    try:
        on = Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip() == "1"
    except OSError:  # pragma: no cover
        return "scheduler autogroup: unknown"
    return ("scheduler autogroup on: CPU is shared between sessions, so under contention a process gets the same "
            "share with 1 or 2 threads") if on else "scheduler autogroup off"


def _proc_stat():
    """(busy, steal) jiffies summed over all CPUs, or None off Linux."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):  # pragma: no cover
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return user + nice + system + irq + softirq, steal


class Others:
    """CPU that other processes (and the hypervisor, as steal) used during a block, in cores."""

    def __enter__(self):
        self.s0, self.c0, self.t0 = _proc_stat(), time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        s1, c1, t1 = _proc_stat(), time.process_time(), time.perf_counter()
        wall = max(t1 - self.t0, 1e-9)
        if self.s0 is None or s1 is None:  # pragma: no cover
            self.cores = self.steal = float("nan")
            return
        hz = os.sysconf("SC_CLK_TCK")
        busy = (s1[0] - self.s0[0]) / hz
        self.cores = max(0.0, busy - (c1 - self.c0)) / wall
        self.steal = (s1[1] - self.s0[1]) / hz / wall


class BusyNeighbour:
    """A separate process spinning on one core for the duration of the block."""

    def __enter__(self):
        # A session of its own, like any other job on the machine (see autogroup()).
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
        time.sleep(0.5)
        return self

    def __exit__(self, *exc):
        self.proc.kill()
        self.proc.wait()


# ---- thread scaling ----------------------------------------------------------------------------------


def threads_study(gs, c2w, K, repeats, threads=(1, 2)):
    """1 and 2 worker threads, interleaved, in this process: medians of fwd wall, fwd+bwd wall and CPU,
    with the load average and the other processes' CPU use over the whole measurement."""
    samples = {t: ([], [], []) for t in threads}
    load0 = load_average()
    with Others() as others:
        for _ in range(repeats):
            for t in threads:
                raster_cpu.set_num_threads(t)
                f, tot, c, _ = time_pass("cpu", gs, c2w, K, 1)
                for lst, v in zip(samples[t], (f, tot, c)):
                    lst.append(v)
    raster_cpu.set_num_threads(None)
    res = {t: tuple(statistics.median(x) for x in samples[t]) for t in threads}
    return res, load0, load_average(), others.cores, others.steal


def _makespan(costs, workers):
    """Finish time of chunks handed in order to the first free of `workers` dedicated cores."""
    free = [0.0] * workers
    for d in costs:
        heapq.heappush(free, heapq.heappop(free) + d)
    return max(free)


def chunk_profile(gs, c2w, K, repeats, workers=2):
    """Per kernel: CPU of every chunk (2 worker threads), and from them the wall time 2 dedicated cores
    would need (the executor's first-free-worker schedule). Returns (median pass CPU, median serial
    CPU, median ideal 2-core wall, per-kernel [(name, chunks, CPU, ideal wall)], evaluations)."""
    orig = raster_cpu._parallel
    rec, evals = [], []

    def par(kernel, n, *a):
        costs, lock = [], threading.Lock()

        def wrapped(s, e, *aa):
            c = time.thread_time()
            kernel(s, e, *aa)
            d = time.thread_time() - c
            with lock:
                costs.append((s, d))

        orig(wrapped, n, *a)
        rec.append((kernel.__name__, [d for _, d in sorted(costs)]))
        if kernel.__name__ == "fill_bands":  # the row table: (lo, hi) per footprint row
            cols = a[-3].astype(np.int64)
            evals.append(int(np.maximum(cols[:, 1] - cols[:, 0] + 1, 0).sum()))

    raster_cpu.set_num_threads(workers)
    raster_cpu._parallel = par
    runs = []
    try:
        for _ in range(repeats):
            rec.clear()
            c0 = time.process_time()
            time_pass("cpu", gs, c2w, K, 1)
            cpu = time.process_time() - c0
            kern = sum(sum(c) for _, c in rec)
            ideal = cpu - kern + sum(_makespan(c, workers) for _, c in rec)
            runs.append((cpu, cpu - kern, ideal, [(n, len(c), sum(c), _makespan(c, workers)) for n, c in rec]))
    finally:
        raster_cpu._parallel = orig
        raster_cpu.set_num_threads(None)
    runs.sort(key=lambda r: r[0])
    mid = runs[len(runs) // 2]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs), \
        statistics.median(r[2] for r in runs), mid[3], evals[-1]  # fmt: skip


# ---- speed of light ---------------------------------------------------------------------------------


def roof(row_len: int, rows: int = 200_000):
    """ns per Gaussian-pixel evaluation of the compositing kernels' inner loops on one core, with every
    operand in L1 and every branch predictable: the same per-pixel arithmetic as composite_forward and
    composite_backward, over `rows` rows of `row_len` pixels (a row: four table loads, then the pixels)."""
    from numba import njit

    @njit(nogil=True, error_model="numpy")
    def fwd(table, T, acc, last, op, q, f, a_min, a_max, one, t_min, reps):  # pragma: no cover - compiled
        n = table.shape[0]
        zero = one - one
        for r in range(reps):
            i = r % n
            lo, hi, gauss, step = int(table[i, 0]), int(table[i, 1]), table[i, 2], table[i, 3]
            if r % 512 == 0:
                T[:] = one
            for px in range(lo, hi + 1):
                g_cur = gauss
                gauss *= step
                step *= q
                t = T[px]
                if t < zero:
                    continue
                alpha = min(a_max, op * g_cur)
                if alpha < a_min:
                    continue
                nt = t * (one - alpha)
                if nt < t_min:
                    T[px] = -t
                    continue
                w = alpha * t
                acc[px, 0] += w * f[0]
                acc[px, 1] += w * f[1]
                acc[px, 2] += w * f[2]
                acc[px, 3] += w * f[3]
                T[px] = nt
                last[px] = r + 1

    @njit(nogil=True, error_model="numpy")
    def bwd(table, st, last, xs, op, q, f, a_min, a_max, one, mx, reps, out):  # pragma: no cover - compiled
        n = table.shape[0]
        d = np.zeros(8, dtype=st.dtype)
        for r in range(reps):
            i = r % n
            lo, hi, g_run, step = int(table[i, 0]), int(table[i, 1]), table[i, 2], table[i, 3]
            if r % 512 == 0:
                st[:, 0] = one / 2
                st[:, 1] = one - one
            s0 = s1 = s2 = d_o = d_f0 = d_f1 = d_f2 = d_f3 = one - one
            for px in range(lo, hi + 1):
                gauss = g_run
                g_run *= step
                step *= q
                if r >= last[px]:
                    continue
                raw = op * gauss
                alpha = min(a_max, raw)
                if alpha < a_min:
                    continue
                inv = one / (one - alpha)
                t_before = st[px, 0] * inv
                st[px, 0] = t_before
                w = alpha * t_before
                g0, g1, g2, g3 = st[px, 3], st[px, 4], st[px, 5], st[px, 6]
                d_f0 += w * g0
                d_f1 += w * g1
                d_f2 += w * g2
                d_f3 += w * g3
                gf = g0 * f[0] + g1 * f[1] + g2 * f[2] + g3 * f[3]
                dl = t_before * gf + (st[px, 2] - st[px, 1]) * inv
                st[px, 1] += w * gf
                if raw > a_max:
                    continue
                d_o += dl * gauss
                ds = -dl * alpha
                dx = mx - xs[px]
                s0 += ds
                t1 = ds * dx
                s1 += t1
                s2 += t1 * dx
            d[0] += s0
            d[1] += s1
            d[2] += s2
            d[3] += d_o
            d[4] += d_f0 + d_f1 + d_f2 + d_f3
        out[:] = d[:5]

    f32 = np.float32
    table = np.zeros((64, 4), f32)
    table[:, 1] = row_len - 1
    table[:, 2] = 0.02
    table[:, 3] = 1.0  # with q = 1, alpha stays 0.02·op = 0.01: above alpha_min, T stays above t_min for 512 rows
    T = np.ones(row_len, f32)
    acc = np.zeros((row_len, 4), f32)
    last = np.full(row_len, 2**30, np.int32)
    st = np.full((row_len, 7), 0.1, f32)
    f = np.array([0.5, 0.4, 0.3, 0.5], f32)
    consts = (f32(0.5), f32(1.0), f, f32(1 / 255), f32(0.99), f32(1.0))
    out = np.zeros(5, f32)
    fwd(table, T, acc, last, *consts, f32(1e-4), 10)
    xs = np.arange(row_len, dtype=f32)
    bwd(table, st, last, xs, *consts, f32(3.0), 10, out)
    res = []
    for fn, args in ((fwd, (table, T, acc, last, *consts, f32(1e-4), rows)),
                     (bwd, (table, st, last, xs, *consts, f32(3.0), rows, out))):  # fmt: skip
        best = float("inf")
        for _ in range(5):
            c = time.thread_time()
            fn(*args)
            best = min(best, time.thread_time() - c)
        res.append(best / (rows * row_len) * 1e9)
    return tuple(res)


def kernel_cpu_1thread(gs, c2w, K, repeats):
    """Median CPU of composite_forward and composite_backward with one worker thread (in the main thread)."""
    orig = raster_cpu._parallel
    got = {"composite_forward": [], "composite_backward": []}

    def par(kernel, n, *a):
        c = time.thread_time()
        orig(kernel, n, *a)
        if kernel.__name__ in got:
            got[kernel.__name__].append(time.thread_time() - c)

    raster_cpu.set_num_threads(1)
    raster_cpu._parallel = par
    try:
        for _ in range(repeats):
            time_pass("cpu", gs, c2w, K, 1)
    finally:
        raster_cpu._parallel = orig
        raster_cpu.set_num_threads(None)
    return statistics.median(got["composite_forward"]), statistics.median(got["composite_backward"])


# ---- before / after in one run ---------------------------------------------------------------------

_PASS_CODE = """
import json, os, statistics, sys, time, torch
threads, torch_threads, repeats = (int(x) for x in sys.argv[1:4])
torch.set_num_threads(torch_threads)
from lift_nb.render import render, raster_cpu
from lift_nb.testing import object_gaussians, pinhole, rig_poses
raster_cpu.warmup(); raster_cpu.set_num_threads(threads)
c2w = rig_poses(9, 9, baseline=0.005); K = pinhole(480.0, 128, 128); gs = object_gaussians(4096, sh_degree=3)
F, T, C = [], [], []
for _ in range(repeats + 1):
    g = gs.clone().requires_grad_(); c0 = time.process_time(); t0 = time.perf_counter()
    out = render(g, c2w, K, 128, 128, backend="cpu"); t1 = time.perf_counter()
    (out.rgb.mean() + out.alpha.mean() + 0.1 * out.depth.mean()).backward()
    F.append(t1 - t0); T.append(time.perf_counter() - t0); C.append(time.process_time() - c0)
m = statistics.median
print(json.dumps([m(F[1:]), m(T[1:]), m(C[1:])]))
"""


def before_after(ref: str, repeats: int, configs=((1, 1), (2, 1), (2, 2))):
    """fwd, fwd+bwd wall and CPU (medians) of lift_nb at git `ref` and of this tree, in fresh processes,
    alternating ref / tree twice per (worker threads, torch threads) config."""
    sha = subprocess.run(["git", "rev-parse", "--short", ref], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()  # fmt: skip
    out = {}
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as empty:
        archive = subprocess.run(["git", "archive", ref, "lift_nb"], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        trees = {"before": tmp, "after": str(ROOT)}
        for threads, tt in configs:
            runs = {"before": [], "after": []}
            for _ in range(2):
                for name, path in trees.items():
                    env = dict(os.environ, PYTHONPATH=path)
                    res = subprocess.run([sys.executable, "-c", _PASS_CODE, str(threads), str(tt), str(repeats)],
                                         env=env, capture_output=True, text=True, check=True, cwd=empty)  # fmt: skip
                    runs[name].append(json.loads(res.stdout.split("\n")[-2]))
            for name, r in runs.items():
                out[(threads, tt, name)] = tuple(statistics.median(x[i] for x in r) for i in range(3))
    return sha, out


def jit_times() -> tuple[float, float]:
    """(cold compile, warm cache load) of all cpu-backend kernels, float32, in fresh processes."""
    code = ("import time; t=time.perf_counter(); import torch; from lift_nb.render import raster_cpu; "
            "t1=time.perf_counter(); raster_cpu.warmup(); print(time.perf_counter()-t1)")  # fmt: skip
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        runs = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True).stdout.split()[-1]) for _ in range(2)]  # fmt: skip
    return runs[0], runs[1]


# ---- report ------------------------------------------------------------------------------------------


def threads_section(gs, c2w, K, repeats) -> list[str]:
    """Thread scaling (as is and beside a busy process), torch threads, work split, speed of light."""
    lines = ["## cpu backend: worker threads (N = 4096, 81 views, fwd+bwd)", ""]
    studies = []
    for label, ctx in (("as is", None), ("beside a busy process", BusyNeighbour)):
        if ctx is None:
            studies.append((label, *threads_study(gs, c2w, K, repeats)))
        else:
            with ctx():
                studies.append((label, *threads_study(gs, c2w, K, repeats)))
        print(label, studies[-1], flush=True)
    lines += [
        ("1 and 2 worker threads interleaved in one process (torch: 1 intra-op thread), medians of "
        f"{repeats} passes each. *others* is the CPU the other processes on the machine used meanwhile, in "
        "cores (/proc/stat, this process subtracted); *steal* the hypervisor's."),
        "",
        ("| condition | load before → after | others (cores) | steal (cores) | threads | fwd (s) | fwd+bwd (s) "
        "| fwd+bwd CPU (s) | 2 vs 1 (wall) |"),
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for label, res, l0, l1, others, steal in studies:
        for t, (f, tot, c) in res.items():
            ratio = f"{res[1][1] / tot:.2f}×" if t != 1 else ""
            lines.append(f"| {label} | {l0} → {l1} | {others:.2f} | {steal:.2f} | {t} | {f:.3f} | {tot:.3f} | "
                         f"{c:.3f} | {ratio} |")  # fmt: skip
    idle = studies[0][4] < 0.2
    speedup = studies[0][1][1][1] / studies[0][1][2][1]
    verdict = (f"* 2 worker threads vs 1, fwd+bwd wall, same process: {speedup:.2f}× "
               + (f"on an idle machine (target ≥ 1.7×: {'met' if speedup >= 1.7 else 'NOT met'})" if idle else
                  f"with other processes using {studies[0][4]:.1f} cores (no idle machine: the 1.7× target could not "
                  "be checked directly; see the work-split estimate)")
               + f"; beside a busy process {studies[1][1][1][1] / studies[1][1][2][1]:.2f}×.")
    lines += ["", ("The machine was idle during the first condition (others < 0.2 cores)." if idle else
                   f"**An idle machine was not available**: other processes used {studies[0][4]:.1f} cores on "
                   "average during the first condition (load average above), so its 2-vs-1 ratio is what a "
                   "shared machine gives, not the idle figure; the work-split estimate below is the "
                   "load-independent part.")]  # fmt: skip

    # torch intra-op threads beside the raster threads
    tt = {}
    for _ in range(2):
        for n in (1, 2):
            torch.set_num_threads(n)
            raster_cpu.set_num_threads(2)
            tt.setdefault(n, []).append(time_pass("cpu", gs, c2w, K, max(2, repeats // 2))[:3])
    torch.set_num_threads(1)
    raster_cpu.set_num_threads(None)
    lines += ["", ("Torch intra-op threads beside 2 raster threads (same process, interleaved; the loss and the "
              "N-sized autograd steps are torch):"), "",
              "| torch threads | fwd (s) | fwd+bwd (s) | fwd+bwd CPU (s) |", "|---:|---:|---:|---:|"]  # fmt: skip
    for n, rs in tt.items():
        f, t, c = (statistics.median(r[i] for r in rs) for i in range(3))
        lines.append(f"| {n} | {f:.3f} | {t:.3f} | {c:.3f} |")

    # work split: chunk costs → what two dedicated cores would take
    lines += ["", "### Work split", "",
              ("Every chunk's CPU time measured with 2 worker threads, then the executor's schedule (next chunk to "
              "the first free worker) replayed on two dedicated cores: the wall time the split allows, "
              "independent of the machine's load. *serial* is the CPU outside the kernels (torch, numpy, "
              "Python)."), "",
              ("| work item (rows per band) | items | pass CPU (s) | serial CPU (s) | 2-core wall (s) | "
              "2 vs 1 allowed |"), "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    saved = raster_cpu.MIN_WORK_ITEMS
    profile = None
    try:
        for label, items in (("view (128)", 64), ("band (32)", 81 * 4), ("band (8)", 81 * 16)):
            raster_cpu.MIN_WORK_ITEMS = items
            cpu, serial, ideal, kernels, evals = chunk_profile(gs, c2w, K, repeats)
            n_items = 81 * -(-SIZE // raster_cpu.band_height(81, SIZE))
            lines.append(f"| {label} | {n_items} | {cpu:.3f} | {serial:.3f} | {ideal:.3f} | {cpu / ideal:.2f}× |")
            if profile is None:
                profile = (cpu, serial, ideal, kernels, evals)
    finally:
        raster_cpu.MIN_WORK_ITEMS = saved
    cpu, serial, ideal, kernels, evals = profile
    lines += ["", "Per kernel (default split, one pass, 2 worker threads):", "",
              "| kernel | chunks | CPU (s) | 2-core wall (s) | balance |", "|---|---:|---:|---:|---:|"]  # fmt: skip
    for name, n, c, w in kernels:
        lines.append(f"| {name} | {n} | {c:.4f} | {w:.4f} | {c / (2 * w):.2f} |")

    # speed of light
    kf, kb = kernel_cpu_1thread(gs, c2w, K, repeats)
    mean_row = evals / max(1, _ROWS.get("rows", 1))
    rf, rb = roof(max(1, round(mean_row)))
    rf64, rb64 = roof(64, rows=40_000)
    res1, res2 = studies[0][1][1], studies[0][1][2]
    m = 1e-6
    lines += [
        "",
        "### Speed of light",
        "",
        (f"One pass evaluates **{evals / 1e6:.1f} M Gaussian-pixel pairs** (pixels inside the footprint ellipses; "
        f"{mean_row:.1f} per footprint row) in the forward and again in the backward."),
        "",
        "| what | ns per evaluation | M evaluations / s |",
        "|---|---:|---:|",
        f"| composite_forward, 1 thread (CPU) | {kf / evals * 1e9:.2f} | {evals / kf * m:.0f} |",
        f"| composite_backward, 1 thread (CPU) | {kb / evals * 1e9:.2f} | {evals / kb * m:.0f} |",
        (f"| whole fwd+bwd pass, 1 thread (CPU; 2 evaluations per pair) | {res1[2] / (2 * evals) * 1e9:.2f} | "
        f"{2 * evals / res1[2] * m:.0f} |"),
        (f"| whole fwd+bwd pass, 2 threads (wall, {studies[0][0]}) | {res2[1] / (2 * evals) * 1e9:.2f} | "
        f"{2 * evals / res2[1] * m:.0f} |"),
        f"| one core's roof, forward loop, rows of {round(mean_row)} px | {rf:.2f} | {1e3 / rf:.0f} |",
        f"| one core's roof, backward loop, rows of {round(mean_row)} px | {rb:.2f} | {1e3 / rb:.0f} |",
        f"| one core's roof, forward loop, rows of 64 px | {rf64:.2f} | {1e3 / rf64:.0f} |",
        f"| one core's roof, backward loop, rows of 64 px | {rb64:.2f} | {1e3 / rb64:.0f} |",
        "",
        ("The *roof* is the kernels' own per-pixel arithmetic run by one core with every operand in L1 and every "
        "branch predictable (benchmarks/rasterizer.py `roof`): what one core can do with this algorithm. "
        f"The forward kernel reaches {rf / (kf / evals * 1e9):.0%} of it, the backward "
        f"{rb / (kb / evals * 1e9):.0%}; the rest is the per-footprint and per-row work, cache misses on the "
        "image-sized pixel state, and mispredicted row ends."),
    ]
    verdict += (f" Work split: 2 dedicated cores would run the pass {cpu / ideal:.2f}× faster than its 2-thread CPU "
                "time on one core.")
    return lines, verdict


_ROWS: dict = {}


def count_rows(gs, c2w, K):
    """Footprint rows of the benchmark pass (from the row table)."""
    orig = raster_cpu._parallel

    def par(kernel, n, *a):
        orig(kernel, n, *a)
        if kernel.__name__ == "fill_bands":
            cols = a[-3].astype(np.int64)
            _ROWS["rows"] = int((cols[:, 1] >= cols[:, 0]).sum())

    raster_cpu._parallel = par
    try:
        time_pass("cpu", gs, c2w, K, 1)
    finally:
        raster_cpu._parallel = orig


def summary(by, n0, scaling_line, load_before, load_after) -> list[str]:
    """Plain-words verdict on the speed targets, from the measured numbers."""
    _f, t, c, _ = by[(n0, "cpu")]
    out = []
    if (n0, "torch") in by:
        _, tt, tc, _ = by[(n0, "torch")]
        verdict = "met" if min(tt / t, tc / c) >= 20 else "NOT met"
        out.append(f"* cpu vs torch, fwd+bwd at N={n0}: {tt / t:.0f}× in wall time and {tc / c:.0f}× in CPU time "
                   f"(target ≥ 20×: {verdict}).")  # fmt: skip
    verdict = "met" if t < 1.0 else "NOT met on this run"
    out.append(f"* cpu fwd+bwd over 81 views at N={n0}: {t:.2f} s wall (target < 1 s on 2 cores: {verdict}; load "
               f"{load_before} before, {load_after} after); the pass costs {c:.2f} CPU-seconds summed over all "
               "threads.")  # fmt: skip
    if scaling_line:
        out.append(scaling_line)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="cpu backend only, 2 repeats, no subprocesses")
    ap.add_argument("--threads-only", action="store_true", help="thread scaling and speed of light only (printed)")
    ap.add_argument("--full-torch", action="store_true", help="time torch on all 81 views at every size")
    ap.add_argument("--before", metavar="GIT_REF", help="also time lift_nb as of GIT_REF, in the same run")
    ap.add_argument("--repeats", type=int, default=None, help="passes per measurement (default 5, --quick 2)")
    ap.add_argument("--out", default=str(ROOT / "reports" / "rasterizer.md"))
    args = ap.parse_args()
    repeats = args.repeats or (2 if args.quick else 5)

    torch.set_num_threads(1)  # the raster threads use the cores; torch's pool would only spin beside them
    load_before = load_average()
    raster_cpu.warmup()
    c2w = rig_poses(9, 9, baseline=0.005)
    K = pinhole(FOCAL, SIZE, SIZE)
    gs4096 = object_gaussians(4096, sh_degree=3)
    count_rows(gs4096, c2w, K)
    if args.threads_only:
        lines, verdict = threads_section(gs4096, c2w, K, repeats)
        print("\n".join(lines + ["", verdict]))
        return 0

    cold, warm = (float("nan"), float("nan")) if args.quick else jit_times()
    sizes = [4096, 8192, 16384]
    backends = ["cpu"] if args.quick else ["cpu", "torch"]
    if torch.cuda.is_available():  # pragma: no cover - no GPU on the CI machines
        backends.append("gsplat")

    rows = []  # (n, backend, fwd, total, cpu, note)
    agreement = {}
    for n in sizes:
        gs = object_gaussians(n, sh_degree=3)
        outs = {}
        for backend in backends:
            note = ""
            # cpu: 1 torch thread beside the raster threads; the torch reference gets all the cores.
            torch.set_num_threads(1 if backend == "cpu" else (os.cpu_count() or 1))
            if backend == "cpu":
                fwd, tot, cpu, out = time_pass("cpu", gs, c2w, K, repeats)
            elif backend == "torch":
                if n == sizes[0] or args.full_torch:
                    fwd, tot, cpu, out = time_pass("torch", gs, c2w, K, 1)
                else:
                    # The torch reference loops over cameras, so its time is linear in the views:
                    # time 9 of the 81 (one per rig row, spread over the columns) and scale by 9.
                    sub = c2w[torch.arange(9) * 9 + torch.arange(9)]
                    fwd, tot, cpu, out = time_pass("torch", gs, sub, K, 1)
                    fwd, tot, cpu, out = 9 * fwd, 9 * tot, 9 * cpu, None
                    note = "timed on 9 of the 81 views, ×9"
            else:  # pragma: no cover
                g = gs.to("cuda")
                fwd, tot, cpu, out = time_pass("gsplat", g, c2w.cuda(), K.cuda(), repeats)
                torch.cuda.synchronize()
            outs[backend] = out
            rows.append((n, backend, fwd, tot, cpu, note))
            print(f"N={n:6d} {backend:6s} fwd {fwd:8.3f} s  fwd+bwd {tot:8.3f} s  cpu {cpu:8.3f} s {note}", flush=True)
        if outs.get("torch") is not None:
            diff = (outs["cpu"].rgb - outs["torch"].rgb).detach().abs().amax(-1)
            agreement[n] = (float(diff.max()), int((diff > 1e-4).sum()), diff.numel(), float(diff.median()))
    torch.set_num_threads(1)
    load_after = load_average()

    before = before_after(args.before, repeats) if args.before and not args.quick else None
    threads_lines, scaling_line = threads_section(gs4096, c2w, K, repeats)

    by = {(n, b): (f, t, c, note) for n, b, f, t, c, note in rows}
    lines = [
        "# Rasterizer benchmark",
        "",
        "One render pass over all **81 subviews** (9×9 rig, 5 mm baseline) at **128×128 px** per view, SH degree 3,",
        f"Gaussians on a bumpy 10 cm object 0.5 m away; K has f = {FOCAL:.0f} px, principal point at the crop centre",
        "(the object covers ~96 px and stays in the crop over the rig's ±19 px parallax). *fwd* is the forward pass",
        "with autograd recording (what training pays), *fwd+bwd* adds `backward()` of a loss on rgb, alpha and depth.",
        f"Medians of {repeats} runs for cpu; torch is run once. Warm-up (numba JIT) excluded.",
        "",
        (f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
        f"({os.cpu_count()} intra-op threads for the torch backend, 1 beside the cpu backend's "
        f"{raster_cpu.num_threads()} worker threads); {autogroup()}."),
        f"Load average (1/5/15 min) before: {load_before}, after: {load_after} — the machine is shared, so the",
        "wall times are upper bounds of what the code costs on an idle machine; CPU seconds are the work.",
        "",
        ("| Gaussians | backend | fwd (s) | fwd+bwd (s) | fwd+bwd CPU (s, all threads) | fwd vs torch | fwd+bwd vs torch"
        " | fwd+bwd CPU vs torch | note |"),
        "|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for n in sizes:
        for b in backends:
            f, t, c, note = by[(n, b)]
            if (n, "torch") in by:
                tf, tt, tc, _ = by[(n, "torch")]
                ratios = f"{tf / f:.1f}× | {tt / t:.1f}× | {tc / c:.1f}×"
            else:
                ratios = "– | – | –"
            lines.append(f"| {n} | {b} | {f:.3f} | {t:.3f} | {c:.3f} | {ratios} | {note} |")
    for n, (worst, n_big, n_pix, median) in agreement.items():
        lines += ["", (f"cpu vs torch at N={n}, all 81 views: median |Δrgb| {median:.1e}, max {worst:.1e}; {n_big} of "
                  f"{n_pix} pixels differ by more than 1e-4 (a contribution right at the alpha = 1/255 skip threshold,"
                  " where float32 rounding decides; a discontinuity every 3DGS rasterizer has).")]  # fmt: skip
    lines += ["", "## Summary", ""] + summary(by, sizes[0], scaling_line, load_before, load_after)
    if before is not None:
        sha, res = before
        lines += ["", f"## Before / after (lift_nb at `{sha}` vs this tree, N = 4096)", "",
                  "Fresh processes, alternating before / after twice per row, medians.", "",
                  "| worker threads | torch threads | version | fwd (s) | fwd+bwd (s) | fwd+bwd CPU (s) | CPU before / after |",
                  "|---:|---:|---|---:|---:|---:|---:|"]  # fmt: skip
        for (th, tt, name), (f, t, c) in res.items():
            ratio = f"{res[(th, tt, 'before')][2] / c:.2f}×" if name == "after" else ""
            lines.append(f"| {th} | {tt} | {name} | {f:.3f} | {t:.3f} | {c:.3f} | {ratio} |")
    lines += [""] + threads_lines
    lines += [
        "",
        "## numba compile time (cpu backend, float32, all kernels incl. backward)",
        "",
        f"Cold compile in a fresh process with an empty cache: **{cold:.1f} s**; loading the cached kernels in the",
        f"next fresh process: **{warm:.1f} s** (numba import included). `cache=True` keeps them in",
        "`lift_nb/render/__pycache__` (or `$NUMBA_CACHE_DIR`); float64 kernels compile separately on first use.",
        "",
        "Targets: cpu ≥ 20× faster than torch for fwd+bwd at 4096 Gaussians, fwd+bwd over all 81 views < 1 s on",
        "2 cores, 2 worker threads ≥ 1.7× faster than 1 on an idle machine. See lift_nb/render/design.md for how",
        "the cpu backend gets there.",
        "",
    ]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
