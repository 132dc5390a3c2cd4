"""Rasterizer speed: one pass over all 81 subviews of a 9×9 light field, every available backend
side by side. Writes reports/rasterizer.md.

Scene (lift_nb.testing): N Gaussians on the surface of a bumpy 10 cm object 0.5 m in
front of an ideal 9×9 rig with 5 mm baseline; SH degree 3; 128×128 px per view with f = 480 px
(a 128 px crop of a ~600 px focal length camera, scaled so the object's 96 px footprint stays in
the crop across the rig's ±19 px parallax). Times exclude warm-up; numba's compile time and cache
load time are measured separately in fresh processes.

    .venv/bin/python benchmarks/rasterizer.py            # ~3–6 min on the 2-core machines
    .venv/bin/python benchmarks/rasterizer.py --quick    # cpu only, fewer repeats
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lift_nb.render import RasterSettings, render  # noqa: E402
from lift_nb.render import raster_cpu  # noqa: E402
from lift_nb.testing import object_gaussians, pinhole, rig_poses  # noqa: E402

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


def jit_times() -> tuple[float, float]:
    """(cold compile, warm cache load) of all cpu-backend kernels, float32, in fresh processes."""
    code = ("import time; t=time.perf_counter(); import torch; from lift_nb.render import raster_cpu; "
            "t1=time.perf_counter(); raster_cpu.warmup(); print(time.perf_counter()-t1)")  # fmt: skip
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        runs = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True).stdout.split()[-1]) for _ in range(2)]  # fmt: skip
    return runs[0], runs[1]


def summary(by, n0, scaling, load_before, load_after) -> list[str]:
    """Plain-words verdict on the two targets, from the measured numbers."""
    f, t, c, _ = by[(n0, "cpu")]
    out = []
    if (n0, "torch") in by:
        _, tt, tc, _ = by[(n0, "torch")]
        verdict = "met" if min(tt / t, tc / c) >= 20 else "NOT met"
        out.append(f"* cpu vs torch, fwd+bwd at N={n0}: {tt / t:.0f}× in wall time and {tc / c:.0f}× in CPU time "
                   f"(target ≥ 20×: {verdict}).")  # fmt: skip
    verdict = "met" if t < 1.0 else "NOT met on this run"
    threads = scaling[-1][0]
    out.append(f"* cpu fwd+bwd over 81 views at N={n0}: {t:.2f} s wall (target < 1 s on 2 cores: {verdict}); the "
               f"pass costs {c:.2f} CPU-seconds summed over {threads} worker threads.")  # fmt: skip
    if len(scaling) == 2 and scaling[1][2] > 0.8 * scaling[0][2]:
        out.append(f"* With the machine loaded ({load_before} before, {load_after} after) the process did not get "
                   f"{threads} free cores: {threads} threads were no faster than 1, so the wall times above are "
                   "what a busy shared machine gives, not the 2-core figure; on two free cores it would be about "
                   f"{c / threads:.2f} s ({c:.2f} CPU-s / {threads}) if the threads scaled perfectly, which this run "
                   "could not verify.")  # fmt: skip
    return out


def load_average() -> str:
    try:
        return " / ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="cpu backend only, 2 repeats, no JIT subprocesses")
    ap.add_argument("--full-torch", action="store_true", help="time torch on all 81 views at every size")
    ap.add_argument("--out", default=str(ROOT / "reports" / "rasterizer.md"))
    args = ap.parse_args()

    load_before = load_average()
    cold, warm = (float("nan"), float("nan")) if args.quick else jit_times()
    raster_cpu.warmup()
    c2w = rig_poses(9, 9, baseline=0.005)
    K = pinhole(FOCAL, SIZE, SIZE)
    sizes = [4096, 8192, 16384]
    backends = ["cpu"] if args.quick else ["cpu", "torch"]
    if torch.cuda.is_available():  # pragma: no cover - no GPU on the CI machines
        backends.append("gsplat")
    cpu_repeats = 2 if args.quick else 5

    rows = []  # (n, backend, fwd, total, cpu, note)
    agreement = {}
    for n in sizes:
        gs = object_gaussians(n, sh_degree=3)
        outs = {}
        for backend in backends:
            note = ""
            if backend == "cpu":
                fwd, tot, cpu, out = time_pass("cpu", gs, c2w, K, cpu_repeats)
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
                fwd, tot, cpu, out = time_pass("gsplat", g, c2w.cuda(), K.cuda(), cpu_repeats)
                torch.cuda.synchronize()
            outs[backend] = out
            rows.append((n, backend, fwd, tot, cpu, note))
            print(f"N={n:6d} {backend:6s} fwd {fwd:8.3f} s  fwd+bwd {tot:8.3f} s  cpu {cpu:8.3f} s {note}", flush=True)
        if outs.get("torch") is not None:
            diff = (outs["cpu"].rgb - outs["torch"].rgb).detach().abs().amax(-1)
            agreement[n] = (float(diff.max()), int((diff > 1e-4).sum()), diff.numel(), float(diff.median()))

    # Thread scaling and tile size of the cpu backend at the fast size.
    gs = object_gaussians(sizes[0], sh_degree=3)
    scaling = []
    for threads in (1, raster_cpu.num_threads()):
        raster_cpu.set_num_threads(threads)
        scaling.append((threads, *time_pass("cpu", gs, c2w, K, cpu_repeats)[:3]))
    raster_cpu.set_num_threads(None)
    tiles = [(ts, *time_pass("cpu", gs, c2w, K, cpu_repeats, RasterSettings(tile_size=ts))[:3]) for ts in (8, 16, 32)]
    load_after = load_average()

    by = {(n, b): (f, t, c, note) for n, b, f, t, c, note in rows}
    lines = [
        "# Rasterizer benchmark",
        "",
        "One render pass over all **81 subviews** (9×9 rig, 5 mm baseline) at **128×128 px** per view, SH degree 3,",
        f"Gaussians on a bumpy 10 cm object 0.5 m away; K has f = {FOCAL:.0f} px, principal point at the crop centre",
        "(the object covers ~96 px and stays in the crop over the rig's ±19 px parallax). *fwd* is the forward pass",
        "with autograd recording (what training pays), *fwd+bwd* adds `backward()` of a loss on rgb, alpha and depth.",
        f"Medians of {cpu_repeats} runs for cpu; torch is run once. Warm-up (numba JIT) excluded.",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
        f"({torch.get_num_threads()} threads), cpu backend {raster_cpu.num_threads()} worker threads.",
        f"Load average (1/5/15 min) before: {load_before}, after: {load_after} — the machine is shared, so these",
        "are upper bounds of what the code costs on an idle machine.",
        "",
        "| Gaussians | backend | fwd (s) | fwd+bwd (s) | fwd+bwd CPU (s, all threads) | fwd vs torch | fwd+bwd vs torch"
        " | fwd+bwd CPU vs torch | note |",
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
        lines += ["", f"cpu vs torch at N={n}, all 81 views: median |Δrgb| {median:.1e}, max {worst:.1e}; {n_big} of "
                  f"{n_pix} pixels differ by more than 1e-4 (a contribution right at the alpha = 1/255 skip threshold,"
                  " where float32 rounding decides; a discontinuity every 3DGS rasterizer has)."]  # fmt: skip
    lines += ["", "## Summary", ""] + summary(by, sizes[0], scaling, load_before, load_after)
    lines += [
        "",
        "## cpu backend: threads and tile size (N = 4096)",
        "",
        "| worker threads | fwd (s) | fwd+bwd (s) | fwd+bwd CPU (s) |",
        "|---:|---:|---:|---:|",
    ]
    lines += [f"| {th} | {f:.3f} | {t:.3f} | {c:.3f} |" for th, f, t, c in scaling]
    if len(scaling) == 2:
        lines += ["", f"Speed-up from {scaling[1][0]} threads: {scaling[0][2] / scaling[1][2]:.2f}× (fwd+bwd)."]
    lines += ["", "| tile size | fwd (s) | fwd+bwd (s) | fwd+bwd CPU (s) |", "|---:|---:|---:|---:|"]
    lines += [f"| {ts} | {f:.3f} | {t:.3f} | {c:.3f} |" for ts, f, t, c in tiles]
    lines += [
        "",
        "## numba compile time (cpu backend, float32, all kernels incl. backward)",
        "",
        f"Cold compile in a fresh process with an empty cache: **{cold:.1f} s**; loading the cached kernels in the",
        f"next fresh process: **{warm:.1f} s** (numba import included). `cache=True` keeps them in",
        "`lift_nb/render/__pycache__` (or `$NUMBA_CACHE_DIR`); float64 kernels compile separately on first use.",
        "",
        "Targets: cpu ≥ 20× faster than torch for fwd+bwd at 4096 Gaussians, and fwd+bwd over all 81 views < 1 s on",
        "2 cores. See lift_nb/render/design.md for how the cpu backend gets there.",
        "",
    ]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
