"""The named synthetic suite: `python -m lift_nb.synthetic.suite --out data/synthetic` (or `lift generate-suite`).

Eight sequences of the kinds the paper evaluates, in material pairs where the paper has them, and
three that test drift (a revisit of the start pose, and a long sequence):

==========================  =========================================================
box_diffuse_slide           textured box, matte, horizontal motion
box_shiny_slide             the same box and motion, metallic foil (only the material differs)
jug_glossy_tilt             glazed jug with a handle, tipping onto an edge and back
jug_glossy_zmotion          the same jug moving away from the camera (0.43 → 0.58 m)
teabox_diffuse_tilt         printed tea box, tipping
teabox_diffuse_rotate       the same tea box spinning about the vertical
car_diffuse_throw           toy car thrown: arc through the air, tumbling 20° per frame
car_shiny_throw             the same throw with metallic paint
box_diffuse_revisit         the box turning away by 50° and back along the same path, 41 frames
                            (frame 40 = frame 0's pose: metadata.json "return_frame")
box_shiny_revisit           the same revisit, metallic foil
teabox_diffuse_long         the tea box in slow mixed motion (yaw, tip, sideways, depth), 100 frames
==========================  =========================================================

Default preset: 320x240 per view, 9x9 views, 15 frames, except the revisit and long sequences:
200x150 per view and 41 / 100 frames (generate.MOTION_PRESETS; a 9x9 frame at 320x240 takes ~35 s
here). `--preset tiny` (64x48, 5x5, 4 frames) is for tests and quick demos. A sequence folder that already holds its exact settings is skipped, so
an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

SUITE = ("box_diffuse_slide", "box_shiny_slide", "jug_glossy_tilt", "jug_glossy_zmotion", "teabox_diffuse_tilt",
         "teabox_diffuse_rotate", "car_diffuse_throw", "car_shiny_throw", "box_diffuse_revisit", "box_shiny_revisit",
         "teabox_diffuse_long")


def _one(job) -> tuple[str, dict, bool]:
    """Generate one sequence (in a worker process when workers > 1)."""
    from .generate import SequenceSpec, _is_complete, generate_sequence

    name, out, preset, seed, overwrite, frames, size, views, quiet = job
    spec = SequenceSpec.preset(name, preset, seed=seed, frames=frames, size=size, views=views)
    reused = not overwrite and _is_complete(Path(out) / name, spec)
    if not quiet:
        print(f"[suite] {name}: {spec.size[0]}x{spec.size[1]}, {spec.views[0]}x{spec.views[1]} views, "
              f"{spec.frames} frames{' (already complete)' if reused else ''}", flush=True)

    def progress(event):
        if not quiet and event.stage == "render":
            print(f"[suite]   {name} {event.detail}", flush=True)

    # the suite's folder is regenerated when the spec or the generator changed (replace_stale)
    st = generate_sequence(spec, Path(out) / name, overwrite=overwrite, progress=progress, replace_stale=True)
    return name, st, reused


def generate_suite(out: str | Path, preset: str = "default", names=None, seed: int = 0, overwrite: bool = False,
                   frames: int | None = None, size=None, views=None, workers: int = 1, quiet: bool = False) -> dict:
    """Generate the suite (or `names` from it) under `out`; returns and writes out/suite.json.

    Args:
        workers: processes generating sequences side by side (each renders its own empty set).
        quiet: no progress lines.

    The summary holds, per sequence, the wall and CPU seconds of its generation (from its
    generation.json, so a reused sequence reports the run that made it) and the total.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = list(SUITE if not names else names)
    jobs = [(n, str(out), preset, seed, overwrite, frames, size, views, quiet) for n in names]
    t0 = time.perf_counter()
    c0 = time.process_time()
    results = {}
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        # spawn: Open3D and numba hold thread pools that must not be forked.
        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for name, st, reused in pool.imap_unordered(_one, jobs):
                results[name] = (st, reused)
    else:
        for job in jobs:
            name, st, reused = _one(job)
            results[name] = (st, reused)
    summary = {"preset": preset, "seed": seed, "workers": workers, "sequences": {}}
    for name in names:
        st, reused = results[name]
        summary["sequences"][name] = {"wall_s": st["wall_s"], "cpu_s": st["cpu_s"], "reused": reused, **st["summary"]}
    summary["wall_s_this_run"] = time.perf_counter() - t0
    summary["cpu_s_sum"] = float(sum(v["cpu_s"] for v in summary["sequences"].values()))
    summary["wall_s_sum"] = float(sum(v["wall_s"] for v in summary["sequences"].values()))
    del c0
    (out / "suite.json").write_text(json.dumps(summary, indent=1) + "\n")
    if not quiet:
        print(f"[suite] done: {len(names)} sequences; this run {summary['wall_s_this_run']:.0f} s wall; "
              f"generation CPU {summary['cpu_s_sum']:.0f} s in total", flush=True)
    return summary


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="folder for the sequences (e.g. data/synthetic; never commit it)")
    p.add_argument("--preset", default="default", choices=["default", "tiny"],
                   help="default: 320x240, 9x9 views, 15 frames (revisit: 200x150, 41 frames; long: 200x150, "
                        "100 frames); tiny: 64x48, 5x5, 4 frames")
    p.add_argument("--only", default=None, help="comma-separated subset of the suite's names")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=None, help="override the preset's frame count")
    p.add_argument("--views", type=int, nargs=2, metavar=("S", "T"), default=None,
                   help="override the preset's view grid (e.g. 5 5; the centre view is S//2, T//2)")
    p.add_argument("--overwrite", action="store_true", help="regenerate sequences that are already complete")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="sequences generated side by side (default: 2, or 1 on a one-core machine)")


def run(args) -> int:
    from ..errors import LiftDataError

    names = None
    if args.only:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        unknown = [n for n in names if n not in SUITE]
        if unknown:
            raise LiftDataError(f"--only: {unknown} not in the suite {list(SUITE)}")
    generate_suite(args.out, args.preset, names, args.seed, args.overwrite, args.frames, views=args.views,
                   workers=args.workers)
    return 0


def main(argv=None) -> int:
    import signal

    from ..errors import LiftDataError

    # A terminated run stops its worker processes too (the pool is closed on the way out).
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    p = argparse.ArgumentParser(prog="python -m lift_nb.synthetic.suite", description=__doc__.split("\n")[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except LiftDataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
