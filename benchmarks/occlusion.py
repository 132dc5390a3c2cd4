"""Occlusion as a state (issue 24): suite sequences with the object out of sight for a few frames.

    .venv/bin/python benchmarks/occlusion.py            # writes reports/bench/occlusion.md

Each scene is rendered as in the suite (same seed and size) with the object hidden in `--hide`
frames (`lift generate SCENE --hide 6-8`: those frames are the empty set, their masks empty). It is
tracked by lift with the masks, by lift without them (automatic segmentation: the model check has to
find the frames), and by the point-to-plane ICP peer on the sensor depth. The table says which
frames each run marked as not tracked, and the error two frames after the object reappears (the
target: within 2 mm / 2° of the truth), beside lift on the unoccluded suite sequence. Finished runs
are reused (a rerun resumes); nothing here is timed.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _job(job: tuple) -> tuple:
    name, seq, out, method = job
    from lift_nb.harness.engine import limit_threads
    from lift_nb.harness.run import track_sequence

    limit_threads(1)  # two runs side by side on the two cores
    res = track_sequence(seq, out, method, log=lambda s: None)
    return name, str(out), res.untracked


def _errors(run: Path, frame: int) -> tuple[float, float]:
    m = json.loads((run / "metrics.json").read_text())["per_frame"]
    return float(m["R_abs_deg"][frame]), 1000 * float(m["t_abs_m"][frame])


def main(argv=None) -> int:
    from lift_nb.cli.cmd_generate import parse_frames
    from lift_nb.io.copies import strip_ground_truth
    from lift_nb.synthetic import SequenceSpec, generate_sequence

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["box_diffuse_slide", "teabox_diffuse_rotate"])
    ap.add_argument("--hide", default="6-8", help="frames in which the object is out of sight")
    ap.add_argument("--data", default=str(ROOT / "data" / "occlusion"))
    ap.add_argument("--suite", default=str(ROOT / "data" / "suite"), help="the unoccluded sequences (reference)")
    ap.add_argument("--runs", default=str(ROOT / "reports" / "bench" / "occlusion" / "runs"))
    ap.add_argument("--out", default=str(ROOT / "reports" / "bench" / "occlusion.md"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    hidden = parse_frames(args.hide, "--hide")
    data, runs = Path(args.data), Path(args.runs)
    jobs = []
    for scene in args.scenes:
        seq = data / f"{scene}_hidden"
        generate_sequence(SequenceSpec.preset(scene, hidden=hidden), seq, replace_stale=True)
        bare = strip_ground_truth(seq, data / "no_masks" / seq.name)
        jobs += [((scene, "lift, masks"), seq, runs / "lift" / seq.name, "lift"),
                 ((scene, "lift, no masks"), bare, runs / "lift-no-masks" / seq.name, "lift"),
                 ((scene, "icp on sensor depth"), seq, runs / "icp" / seq.name, "icp")]
        if (Path(args.suite) / scene / "metadata.json").is_file():
            jobs.append(((scene, "lift, unoccluded"), Path(args.suite) / scene, runs / "lift-unoccluded" / scene, "lift"))
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        done = {name: (Path(out), untracked) for name, out, untracked in pool.map(_job, jobs)}
    back = hidden[-1] + 3  # two frames after the object reappears
    lines = [
        "# Occlusion: the object out of sight, frames " + args.hide,
        "",
        "Written by `benchmarks/occlusion.py` (a rerun reuses finished runs). Each scene as in the suite (320x240, "
        f"9x9 views, seed 0) with the object hidden in frames {args.hide}: those frames show the empty set and "
        "their masks are empty. *Not tracked*: the frames the run marked as no measurement (`lost` for lift, "
        f"`too_few_points` for the peer); *at frame {back}*: the error two frames after the object is back "
        "(target: within 2 mm / 2°). One run each.",
        "",
        f"| scene | run | not tracked | ADD AUC | at frame {back} | worst after frame {hidden[-1]} |",
        "|---|---|---|---|---|---|",
    ]
    verdicts = []
    for (scene, label), (out, untracked) in done.items():
        m = json.loads((out / "metrics.json").read_text())
        deg, mm = _errors(out, back)
        pf = m["per_frame"]
        after = slice(hidden[-1] + 1, None)
        worst = f"{max(pf['R_abs_deg'][after]):.2f}° / {1000 * max(pf['t_abs_m'][after]):.2f} mm"
        lines.append(f"| {scene} | {label} | {untracked or 'none'} | {m['ADD_AUC']:.3f} | "
                     f"{deg:.2f}° / {mm:.2f} mm | {worst} |")
        if label.startswith("lift,") and label != "lift, unoccluded":
            verdicts.append((scene, label, untracked == list(hidden), deg <= 2 and mm <= 2, deg, mm))
    lines += ["", "## Targets", ""]
    for scene, label, exact, within, deg, mm in verdicts:
        ref = done.get((scene, "lift, unoccluded"))
        ref_text = "" if ref is None else "; unoccluded, the same frame is {:.2f}° / {:.2f} mm off".format(*_errors(ref[0], back))
        lines.append(f"- {scene}, {label}: hidden frames {'exactly the lost ones' if exact else 'NOT exactly the lost ones'}; "
                     f"back within 2 mm / 2° two frames after: {'met' if within else 'missed'} ({deg:.2f}°, {mm:.2f} mm"
                     f"{ref_text})")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
