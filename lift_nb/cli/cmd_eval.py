"""`lift eval SEQ POSES.npy`: metrics of a trajectory against the sequence's ground truth."""

from __future__ import annotations

from pathlib import Path

from ..errors import LiftDataError


def evaluate_sequence(seq_path, poses_path, mesh=None) -> dict:
    from ..io import LiftSequence
    from ..io.mesh import check_model_points, read_mesh_vertices
    from ..io.results import read_poses
    from ..metrics import evaluate

    seq = LiftSequence(seq_path)
    if seq.obj_to_cam is None:
        raise LiftDataError("sequence has no object_poses/ ground truth", seq.root)
    est = read_poses(poses_path)
    if len(est) != len(seq):
        raise LiftDataError(f"{len(est)} poses for a sequence of {len(seq)} frames", poses_path)
    points = check_model_points(read_mesh_vertices(mesh), mesh) if mesh is not None else seq.mesh_points()
    return evaluate(est, seq.obj_to_cam, points)


def format_metrics(m: dict) -> str:
    def f(key, fmt):
        v = m.get(key)
        return "n/a" if v is None else format(v, fmt)

    return (f"frames {m['frames']}  ADD AUC {f('ADD_AUC', '.3f')}  ADD-S AUC {f('ADDS_AUC', '.3f')} "
            f"({m['auc_variant']}, 0-{m['auc_max_m']} m)\n"
            f"R_abs {f('R_abs_deg', '.3f')} deg  t_abs {f('t_abs_m', '.4f')} m  "
            f"R_rel {f('R_rel_deg', '.3f')} deg  t_rel {f('t_rel_m', '.4f')} m")


def run(args) -> int:
    from ..io.results import write_json

    if args.out and Path(args.out).is_dir():
        raise LiftDataError("--out is a folder; give the metrics file to write, e.g. "
                            f"{Path(args.out) / 'metrics.json'}", args.out)
    m = evaluate_sequence(args.seq, args.poses, args.mesh)
    print(format_metrics(m))
    if args.out:
        print(f"wrote {write_json(Path(args.out), m, 'metrics file')}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("eval", help="metrics of poses against a sequence's ground truth")
    p.add_argument("seq", help="LiFT sequence folder")
    p.add_argument("poses", help="poses.npy (N, 4, 4) obj_to_cam, or a 16-per-line .txt")
    p.add_argument("--mesh", default=None, help="model mesh (default SEQ/object.ply)")
    p.add_argument("--out", default=None, help="write metrics JSON here")
    p.set_defaults(func=run)
