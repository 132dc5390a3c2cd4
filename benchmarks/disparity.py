"""Disparity benchmark → reports/disparity.md.

1. HCI 4D benchmark scenes (cotton, backgammon; skipped when ../shared/data/real is absent):
   MSE×100 and BadPix(0.07) of the structure-tensor map D_s at several coverages (most confident
   share of all pixels kept), for the reference-style variant (centre cross, plain coherence) and
   ours (cross / all views, agreement-weighted confidence), and of the dense plane sweep; seconds
   per scene. Metrics over all 512×512 pixels, disparity ranges estimated (not taken from the GT).
2. Point-cloud error against the mesh (median / 90th percentile distance, mm) on the synthetic
   suite `data/synthetic/<seq>` when it exists, else (and always) on procedural box light fields
   with exact ground truth (`lift_nb.synthetic.procedural`), for the plane-sweep and sensor priors.

    .venv/bin/python benchmarks/disparity.py            # everything (≈ 5 min on 2 cores)
    .venv/bin/python benchmarks/disparity.py --quick    # cross views only, procedural 96×72 only
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lift_nb.disparity import (PlaneSweepConfig, PointCloudConfig, StructureTensorConfig,  # noqa: E402
                               coverage_metrics, estimate_disparity_range, mesh_surface_distance, object_point_cloud,
                               plane_sweep_disparity, structure_tensor_disparity)

REAL = Path(os.environ.get("LIFT_REAL_DATA", ROOT.parent / "shared" / "data" / "real"))
COVERAGES = (0.25, 0.5, 0.75, 1.0)


def hci_section(scenes, quick: bool) -> list[str]:
    from lift_nb.io import read_hci_scene

    lines = ["## 1. HCI 4D light-field benchmark: sparse D_s and dense D_d", "",
             "MSE×100 = 100·mean((d − d_gt)²), BadPix = share of |d − d_gt| > 0.07 px, over all pixels of the "
             "512×512 centre view. For D_s, *coverage c* keeps the share c of all pixels with the highest "
             "confidence (100 % keeps every pixel, including those without a confident estimate). The "
             "disparity range is estimated from the light field (`estimate_disparity_range`), not taken "
             "from the ground truth.", ""]
    st_variants = [("reference-style: cross, plain coherence",
                    StructureTensorConfig(views="cross", agreement_scale=None)),
                   ("cross, agreement-weighted confidence", StructureTensorConfig(views="cross"))]
    if not quick:
        st_variants.append(("all views, agreement-weighted (default)", StructureTensorConfig(views="all")))
    ps_variants = [("plane sweep, 25 views (stride 2, default)", PlaneSweepConfig())]
    if not quick:
        ps_variants.append(("plane sweep, all 81 views", PlaneSweepConfig(view_stride=1)))
    header = "| scene | method | " + " | ".join(f"{int(c * 100)} %: MSE×100 / BadPix" for c in COVERAGES) + " | s |"
    lines += [header, "|" + "---|" * (3 + len(COVERAGES))]
    summary = {}
    for name in scenes:
        path = REAL / "hci_4d_lf_benchmark" / name
        if not path.is_dir():
            lines.append(f"| {name} | (skipped: {path} not found) |" + " |" * (len(COVERAGES) + 1))
            continue
        lf = read_hci_scene(path)
        gt = lf.meta["gt_disparity"]
        t0 = time.perf_counter()
        rng = estimate_disparity_range(lf)
        t_rng = time.perf_counter() - t0
        summary[name] = {"range": rng, "gt": (float(gt.min()), float(gt.max())), "range_s": t_rng}
        for label, cfg in st_variants:
            cfg.disparity_range = rng
            t0 = time.perf_counter()
            r = structure_tensor_disparity(lf, cfg)
            dt = time.perf_counter() - t0 + t_rng
            cells = [f"{m['mse_x100']:.2f} / {100 * m['badpix']:.2f} %" for m in coverage_metrics(r, gt, COVERAGES)]
            lines.append(f"| {name} | D_s {label} | " + " | ".join(cells) + f" | {dt:.1f} |")
            print(lines[-1], flush=True)
        for label, cfg in ps_variants:
            cfg.disparity_range = rng
            t0 = time.perf_counter()
            r = plane_sweep_disparity(lf, cfg)
            dt = time.perf_counter() - t0 + t_rng
            cells = [f"{m['mse_x100']:.2f} / {100 * m['badpix']:.2f} %" for m in coverage_metrics(r, gt, COVERAGES)]
            lines.append(f"| {name} | D_d {label} | " + " | ".join(cells) + f" | {dt:.1f} |")
            print(lines[-1], flush=True)
    lines.append("")
    for name, s in summary.items():
        lines.append(f"* {name}: estimated range [{s['range'][0]:.2f}, {s['range'][1]:.2f}] px/view in "
                     f"{s['range_s']:.1f} s (ground truth spans [{s['gt'][0]:.2f}, {s['gt'][1]:.2f}]); the times "
                     "above include it.")
    lines.append("")
    return lines


def _cloud_rows(label, lf, mask, V, F, pose, priors, sparse_cfg) -> list[str]:
    rows = []
    sparse = None
    for prior in priors:
        cfg = PointCloudConfig(prior=prior, sparse=sparse_cfg)
        t0 = time.perf_counter()
        try:
            r = object_point_cloud(lf, mask, cfg, sparse=sparse)
        except Exception as exc:  # report, keep benchmarking the other variants
            rows.append(f"| {label} | {prior} | failed: {exc} |" + " |" * 6)
            continue
        dt = time.perf_counter() - t0
        if sparse is None:
            sparse = r.info["sparse"]  # reuse D_s for the other priors (same light field and mask)
        dist = mesh_surface_distance(r.points, V, F, pose) * 1000
        rows.append(f"| {label} | {prior} | {len(r)} | {np.median(dist):.2f} | {np.percentile(dist, 90):.2f} | "
                    f"{r.alpha:.4f} / {r.beta:+.4f} | {r.residual:.4f} | {100 * r.inlier_share:.1f} % | {dt:.1f} |")
        print(rows[-1], flush=True)
    return rows


def cloud_section(quick: bool, synth_root: Path) -> list[str]:
    from lift_nb.synthetic.procedural import ProceduralScene, default_pose, procedural_lightfield

    lines = ["## 2. Object point cloud against the mesh", "",
             "Distance of every cloud point to the object's mesh surface (Open3D raycasting scene), after the "
             "affine fit on the object band and outlier removal; priors: `plane-sweep` (weight-free default) "
             "and `sensor` (the dataset's depth). `s` is the whole `object_point_cloud` call (D_s is computed "
             "in the first row and reused by the second).", "",
             "| data | prior | points | median mm | p90 mm | α / β | residual px | inliers | s |",
             "|---|---|---|---|---|---|---|---|---|"]
    # --- hook: the synthetic suite written by lift_nb.synthetic (data/synthetic/<seq>) -------------
    seqs = sorted(p for p in synth_root.iterdir() if p.is_dir()) if synth_root.is_dir() else []
    if seqs:
        from lift_nb.io import LiftSequence
        from lift_nb.io.mesh import read_mesh

        for seq_path in seqs:
            try:
                seq = LiftSequence(seq_path, depth_source="sensor")
            except Exception as exc:
                lines.append(f"| synthetic/{seq_path.name} | — | not readable: {exc} |" + " |" * 6)
                continue
            if seq.mesh_path is None or seq.obj_to_cam is None or not seq.has_masks:
                lines.append(f"| synthetic/{seq_path.name} | — | needs object.ply, object poses and masks |" + " |" * 6)
                continue
            V, F = read_mesh(seq.mesh_path)
            for i in sorted({0, len(seq) - 1})[: 1 if quick else 2]:
                lf = seq[i]
                lines += _cloud_rows(f"{synth_root.name}/{seq_path.name} frame {i}", lf, None, V, F, seq.obj_to_cam[i],
                                     ("plane-sweep", "sensor"),
                                     StructureTensorConfig(views="cross" if quick else "all"))
    else:
        lines.insert(4, f"The synthetic suite (`{synth_root}/<seq>`) is not present on this machine; "
                        "when it is, this section reports it first (hook in `cloud_section`). Until then: procedural "
                        "boxes (`lift_nb.synthetic.procedural`, exact ray-cast views, mask, depth and mesh).\n")
    sizes = [(96, 72)] if quick else [(96, 72), (320, 240)]
    for size in sizes:
        scene = ProceduralScene(size=size)
        lf = procedural_lightfield(scene)
        V, F = scene.box_mesh()
        d = lf.depth_to_disparity(lf.depth)[lf.centre_mask()]
        lo, hi = np.percentile(d, [2, 98])
        label = f"procedural box {size[0]}×{size[1]} (f = {lf.focal:.0f} px, box d ≈ {lo:.1f}–{hi:.1f} px)"
        lines += _cloud_rows(label, lf, None, V, F, default_pose(), ("plane-sweep", "sensor"),
                             StructureTensorConfig(views="cross" if quick else "all"))
    lines += ["", "Depth Anything is not in this table: no weights can be loaded here (its code path is tested with a "
              "tiny random model, which says nothing about accuracy).", ""]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", nargs="*", default=["cotton", "backgammon"])
    ap.add_argument("--out", default=str(ROOT / "reports" / "disparity.md"))
    ap.add_argument("--synthetic", default=str(ROOT / "data" / "synthetic"),
                    help="folder of synthetic LiFT sequences (lift_nb.synthetic.suite) for section 2")
    ap.add_argument("--skip-hci", action="store_true", help="only section 2")
    args = ap.parse_args()
    t0 = time.perf_counter()
    lines = ["# Disparity benchmark (paper §3.1)", "",
             f"Generated by `benchmarks/disparity.py{' --quick' if args.quick else ''}` on {platform.machine()} "
             f"with {os.cpu_count()} CPU cores (shared with other jobs, so seconds are indicative).", ""]
    if not args.skip_hci:
        lines += hci_section(args.scenes, args.quick)
    lines += cloud_section(args.quick, Path(args.synthetic))
    lines.append(f"Total run time {time.perf_counter() - t0:.0f} s.")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines) + "\n"
    marker = "<!-- analysis -->"
    if out.is_file() and marker in out.read_text():  # keep the hand-written analysis below the marker
        text += "\n" + marker + out.read_text().split(marker, 1)[1]
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
