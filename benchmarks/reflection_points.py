"""Which light-field points lie on the object, and which are reflections? Candidate per-point cues
measured against the ground-truth mesh (issue 27, item 1: measure the cues, do not assume them).

On a mirror-like surface the EPI lines have the slope of the reflected scene's virtual depth, so the
plane sweep puts those pixels behind (or in front of) the surface. For every point of the tracker's
light-field cloud (fast preset: the plane sweep as it is) on a few frames of shiny and matte suite
sequences this script computes its distance to the posed mesh and five cues, each oriented so that
larger means "more surface-like":

* `sweep_confidence`: the plane sweep's peak-ratio confidence at the point's pixel;
* `tensor_confidence`: the structure tensor's confidence (coherence) at the pixel;
* `agreement`: −|D_sweep − D_tensor| (px), the two depth estimators' disagreement;
* `lambertian`: −(colour spread over the views that see the point) / its mean colour, the residual
  of a view-independent fit over up to 81 rays (what the SH fit's higher bands would absorb);
* `depth_consistency`: −|z − median z| / the silhouette's width at the median depth (a compact
  object's depth extent is bounded by its lateral one).

The cues are scored on the cloud before the reflection depth band that the tracker now applies
(`points.depth_band`, lift_nb.disparity.reflection_depth_band); the band itself, a keep-or-drop
rule, is reported by the share of the points it keeps that lie more than 10 mm off the surface and
the share of the surface points (within 3 mm) it keeps. `--noise-seed N` scores the noisy copy of
lift_nb.synthetic.perturb that the bench tracks (0: as stored).

For each cue: the ROC AUC of telling points more than 10 mm off the surface from points within 3 mm,
and, keeping the points the cue ranks highest until 80 % of the within-3-mm points are kept, the
share of kept points more than 10 mm off (issue 27's target: ≤ 5 %). Writes reports/reflection_points.md.

    .venv/bin/python benchmarks/reflection_points.py data/synthetic --frames 0,5,10 [--noise-seed 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SEQUENCES = ("box_shiny_slide", "car_shiny_throw", "jug_glossy_tilt", "box_diffuse_slide", "car_diffuse_throw")
CUES = ("sweep_confidence", "tensor_confidence", "agreement", "lambertian", "depth_consistency")
OFF_MM, ON_MM, KEEP_ON = 10.0, 3.0, 0.8


def frame_points(seq, i: int) -> dict:
    """The fast preset's cloud of frame i, each point's GT distance (mm) and cues."""
    from lift_nb.disparity import object_point_cloud, reflection_depth_band
    from lift_nb.disparity.evaluation import mesh_surface_distance
    from lift_nb.fitting.config import SHInitConfig
    from lift_nb.fitting.sh_init import observe_rays, point_zbuffers
    from lift_nb.io.mesh import read_mesh
    from lift_nb.method import build_config

    from lift_nb.response import align_view_response

    tree = build_config("fast").resolved()
    lf = align_view_response(seq.load(i), tree.response)  # the views as the tracker's stages read them
    fast = tree.points.lightfield
    res = object_point_cloud(lf, None, replace(fast, sparse_report=True, depth_band=0.0))
    P = res.points.astype(np.float64)
    V, F = read_mesh(seq.mesh_path)
    dist = 1000 * mesh_surface_distance(P, V, F, seq.obj_to_cam[i])
    x, y = res.cloud.pixels[:, 0], res.cloud.pixels[:, 1]
    sparse, dense = res.info["sparse"], res.info["dense"]
    cues = {"sweep_confidence": dense.confidence[y, x].astype(np.float64),
            "tensor_confidence": sparse.confidence[y, x].astype(np.float64),
            "agreement": -np.abs(dense.disparity[y, x] - sparse.disparity[y, x]).astype(np.float64)}
    zb = point_zbuffers(P, P[:, 2] / lf.focal, lf.poses.reshape(-1, 4, 4), lf.K, lf.W, lf.H)
    rays = observe_rays(lf, P, zb, SHInitConfig())
    w = rays.weights  # (N, V) visibility
    n = np.maximum(w.sum(1), 1e-9)[:, None]
    mean = (w[..., None] * rays.colors).sum(1) / n
    spread = np.sqrt((w[..., None] * (rays.colors - mean[:, None]) ** 2).sum(1) / n).mean(1)
    cues["lambertian"] = -spread / np.maximum(mean.mean(1), 1e-3)
    mask = res.info["mask"]
    cols = np.nonzero(mask.any(0))[0]
    z_med = float(np.median(P[:, 2]))
    width = (cols.max() - cols.min() + 1) * z_med / lf.focal
    cues["depth_consistency"] = -np.abs(P[:, 2] - z_med) / width
    band, _ = reflection_depth_band(P, mask, lf.focal, fast.depth_band, fast.band_min_keep)
    return {"dist": dist, "band": band, **{k: np.nan_to_num(v, nan=-np.inf) for k, v in cues.items()}}


def roc_auc(score: np.ndarray, positive: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties counted half (Mann–Whitney)."""
    from scipy.stats import rankdata

    pos, neg = int(positive.sum()), int((~positive).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    r = rankdata(score)
    return float((r[positive].sum() - pos * (pos + 1) / 2) / (pos * neg))


def kept_off_share(score: np.ndarray, dist: np.ndarray) -> tuple[float, float]:
    """Keep the points with the highest score until KEEP_ON of the within-ON_MM points are kept:
    (share of the kept points more than OFF_MM off, share of all points kept)."""
    on = dist < ON_MM
    order = np.argsort(-score, kind="stable")
    kept_on = np.cumsum(on[order])
    k = int(np.searchsorted(kept_on, KEEP_ON * on.sum())) + 1
    kept = order[:k]
    return float(np.mean(dist[kept] > OFF_MM)), k / len(score)


def report(rows: dict, meta: dict) -> str:
    lines = ["# Reflections in the light-field points: cues against the ground truth", "",
             f"`benchmarks/reflection_points.py`, {meta['date']}, commit {meta['commit']}; frames {meta['frames']} of "
             f"each sequence {meta['input']}, the fast preset's cloud (plane sweep as it is) before the band. "
             f"Off the surface: > {OFF_MM:.0f} mm from the posed GT mesh; on it: < {ON_MM:.0f} mm. AUC: how often "
             "the cue ranks an on-surface point above an off-surface one (0.5: no better than chance). "
             f"Kept off: keep the points the cue ranks highest until {100 * KEEP_ON:.0f} % of the on-surface "
             "points are kept, then the share of kept points that are off the surface (issue 27: ≤ 5 %), and in "
             "brackets the share of all points kept. Band: the reflection depth band as the fast preset "
             "sets it (lift_nb/disparity/design.md#reflection-depth-band): the share of its kept points off the "
             "surface · the share of the on-surface points it keeps (issue 27: ≥ 80 %) (the share of all points "
             "kept).", "",
             "| sequence | points | off > 10 mm | median distance (mm) | band: kept off · surface kept | "
             + " | ".join(f"{c}: AUC · kept off" for c in CUES) + " |", "|---|---|---|---|---|" + "---|" * len(CUES)]
    for seq, r in rows.items():
        d = r["dist"]
        on, off = d < ON_MM, d > OFF_MM
        sel = on | off
        cells = []
        for c in CUES:
            auc = roc_auc(r[c][sel], on[sel])
            share, kept = kept_off_share(r[c], d)
            cells.append(f"{auc:.2f} · {100 * share:.1f} % ({100 * kept:.0f} %)")
        b = r["band"]
        band = (f"{100 * np.mean(off[b]):.1f} % · {100 * np.mean(b[on]):.1f} % ({100 * b.mean():.0f} %)")
        lines.append(f"| {seq} | {len(d)} | {100 * off.mean():.1f} % | {np.median(d):.1f} | {band} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--sequences", default=",".join(SEQUENCES))
    ap.add_argument("--frames", default="0,5,10")
    ap.add_argument("--noise-seed", type=int, default=0,
                    help="the noisy copy (lift_nb.synthetic.perturb); 0: as stored")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "reflection_points.md")
    args = ap.parse_args(argv)
    from lift_nb.io import LiftSequence

    frames = [int(f) for f in args.frames.split(",")]
    rows = {}
    for name in args.sequences.split(","):
        seq = LiftSequence(args.suite / name)
        if args.noise_seed:
            from lift_nb.synthetic.perturb import PerturbConfig, PerturbedSequence

            seq = PerturbedSequence(seq, PerturbConfig(seed=args.noise_seed))
        parts = [frame_points(seq, i) for i in frames if i < len(seq)]
        rows[name] = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        print(name, len(rows[name]["dist"]), f"off {100 * np.mean(rows[name]['dist'] > OFF_MM):.1f} %", flush=True)
    import subprocess

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": commit, "frames": args.frames,
            "input": f"on noise seed {args.noise_seed}'s copy" if args.noise_seed else "as stored (clean renders)"}
    args.out.write_text(report(rows, meta))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
