"""Cost of making one synthetic frame, by stage and renderer variant, side by side in one run.

    .venv/bin/python benchmarks/synthetic_render.py [--size 160 120] [--views 5 5] [--frames 3]

Variants of the light-field render: `full` (every pixel of every view ray cast and shaded) and
`reuse` (the default: the empty set rendered once, then per frame only what the object can change).
Also timed: the active-stereo sensor simulation and writing the frame's files. CPU seconds
(process time, all threads) are reported next to wall seconds, because the machine may be shared.
Writes reports/bench/synthetic_render.md.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    from lift_nb.io.lift_sequence import LiftSequenceWriter
    from lift_nb.synthetic.generate import _CACHE, CAMERA_TARGET, SequenceSpec, _OBJECT_SEEDS, trajectory
    from lift_nb.synthetic.objects import make_object

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, nargs=2, default=(160, 120))
    p.add_argument("--views", type=int, nargs=2, default=(5, 5))
    p.add_argument("--frames", type=int, default=3)
    p.add_argument("--scene", default="box_diffuse_slide")
    p.add_argument("--out", default=str(REPO / "reports" / "bench" / "synthetic_render.md"))
    a = p.parse_args(argv)
    spec = SequenceSpec(a.scene, size=tuple(a.size), frames=a.frames, views=tuple(a.views))
    renderer, sensor = _CACHE.get(spec, CAMERA_TARGET)
    obj_name = a.scene.split("_")[0]
    obj = make_object(obj_name, a.scene.split("_")[1], np.random.default_rng([0, _OBJECT_SEEDS[obj_name]]))
    poses = trajectory(spec, *obj.mesh.bounds(), obj.mesh.vertices)

    def timed(fn):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        return out, time.perf_counter() - w, time.process_time() - c

    _, bg_wall, bg_cpu = timed(renderer.background)
    renderer.render(obj, poses[0], 0)  # warm caches and compiled kernels before timing
    rows = {}
    for name, full in (("full", True), ("reuse", False)):
        w = c = 0.0
        frac = []
        for i, P in enumerate(poses):
            lf, dw, dc = timed(lambda P=P, i=i: renderer.render(obj, P, i, full=full))
            w += dw
            c += dc
            frac.append(lf.stats["rerendered_fraction"])
        rows[name] = (w / len(poses), c / len(poses), float(np.mean(frac)))
    lf = renderer.render(obj, poses[0], 0)
    _, s_wall, s_cpu = timed(lambda: sensor.measure(lf.geometry, np.random.default_rng(0)))
    with tempfile.TemporaryDirectory() as tmp:
        writer = LiftSequenceWriter(tmp, renderer.K, spec.baseline, renderer.cam_to_base[None, None] @ renderer.rig_poses)
        _, wr_wall, wr_cpu = timed(lambda: writer.write_frame(0, lf.images, poses[0], lf.masks, lf.depth_gt, lf.depth_gt))
    W, H = spec.size
    S, T = spec.views
    lines = [f"# Synthetic frame cost — {a.scene}, {W}x{H} per view, {S}x{T} views", "",
             f"One run, {len(poses)} frames per variant after a warm-up frame; seconds per frame. "
             "CPU = process time of all threads (the machine is shared, so wall time varies).", "",
             "| Stage | Variant | wall s/frame | CPU s/frame | pixels re-rendered |", "|---|---|---|---|---|"]
    for name in ("full", "reuse"):
        wv, cv, fr = rows[name]
        lines.append(f"| light field | {name} | {wv:.2f} | {cv:.2f} | {100 * fr:.0f} % |")
    lines.append(f"| empty set (once per sequence) | reuse | {bg_wall:.2f} | {bg_cpu:.2f} | 100 % |")
    lines.append(f"| active-stereo depth | — | {s_wall:.2f} | {s_cpu:.2f} | — |")
    lines.append(f"| write PNGs | — | {wr_wall:.2f} | {wr_cpu:.2f} | — |")
    r_wall = rows["full"][0] / max(rows["reuse"][0], 1e-9)
    r_cpu = rows["full"][1] / max(rows["reuse"][1], 1e-9)
    lines += ["", f"Re-using the empty set: **{r_wall:.2f}x** faster per frame than a full render in wall time, "
                  f"{r_cpu:.2f}x in CPU time (the same images up to shadow-sample noise; "
                  "tests/synthetic/test_synthetic_render.py). CPU time counts every thread: Open3D's thread pool "
                  "keeps spinning between its calls, so on an idle machine CPU time exceeds wall time and "
                  "penalises the variant with more, smaller calls; on a loaded machine wall time is inflated "
                  "instead. Compare both.", ""]
    text = "\n".join(lines)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
