"""`lift eval SEQ POSES.npy`: metrics of a trajectory against the sequence's ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import LiftDataError


def align_first_frame(est, gt):
    """Poses of a run whose object frame was defined by its first frame, expressed in the ground
    truth's object frame: P_t · inv(P_0) · G_0.

    The two object frames differ by one fixed transform A (X_defined = A · X_gt), so P_t · A is the
    pose in the ground truth's frame, and frame 0 fixes A = inv(P_0) · G_0. Frame 0 then scores
    zero error, as with a given first pose; later frames are scored on the motion tracked since.
    """
    import numpy as np

    A = np.linalg.inv(est[0]) @ gt[0]
    return np.stack([P @ A for P in est])


def evaluate_sequence(seq_path, poses_path, mesh=None, align: str = "none") -> dict:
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
    from ..io.lift_sequence import MAX_OBJECT_DISTANCE_M

    # estimates in millimetres would score as a tracker 1000x off; a diverged tracker's poses are
    # scored as they are (only the median distance is looked at)
    distance = float(np.median(np.linalg.norm(est[:, :3, 3], axis=1)))
    if align == "none" and distance > MAX_OBJECT_DISTANCE_M:
        raise LiftDataError(f"the poses put the object {distance:.1f} m from the camera (median; more than "
                            f"{MAX_OBJECT_DISTANCE_M:g} m): poses are in metres; are these millimetres?", poses_path)
    points = check_model_points(read_mesh_vertices(mesh), mesh) if mesh is not None else seq.mesh_points()
    if align == "first-frame":
        est = align_first_frame(est, seq.obj_to_cam)
    elif align != "none":
        raise LiftDataError(f"--align must be 'none' or 'first-frame', got {align!r}")
    return {**evaluate(est, seq.obj_to_cam, points), "align": align}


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
    m = evaluate_sequence(args.seq, args.poses, args.mesh, args.align)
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
    p.add_argument("--align", choices=("none", "first-frame"), default="none",
                   help="first-frame: the poses' object frame was defined by their first frame (lift track "
                        "without a first pose); express them in the ground truth's frame by matching frame 0")
    p.set_defaults(func=run)
