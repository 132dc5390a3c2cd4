"""Tracking metrics: ADD, ADD-S, their AUC up to 0.1 m (three named variants), pose errors.

All poses are obj_to_cam (N, 4, 4), metres (docs/conventions.md). Every frame counts once: the
reference code's duplicated frame 0 is not reproduced.

AUC variants (errors in metres, threshold range [0, 0.1 m], result in [0, 1]):

* ``fp101`` (headline): FoundationPose's `compute_auc_sklearn`: thresholds 0, 0.001, …, 0.1
  (101 steps), accuracy = fraction of errors <= τ, trapezoid area divided by 0.1.
* ``vocap``: the YCB-Video toolbox's `VOCap`, computed exactly as the toolbox does (sorted errors
  as the x axis, cumulative share as the y axis, padded with 0 and 0.1, right-endpoint sum × 10).
  Note that this is *not* the area under the accuracy curve: each step is credited from the previous
  error on, so one frame with any error below 0.1 m scores 1.0. It is here to compare with papers
  that use the toolbox.
* ``lift100``: the LiFT-6DoF reference code: thresholds linspace(0, 0.1, 100), strict `<`, trapezoid
  over linspace(0, 1, 100).
* ``integral`` (not a published variant): the exact area, mean over frames of max(0, 1 − e / 0.1),
  which fp101 and lift100 approximate.
"""

from __future__ import annotations

import numpy as np

from .errors import LiftDataError
from .geometry import invert_rigid, rotation_angle_deg

AUC_MAX = 0.1
HEADLINE_VARIANT = "fp101"


def _as_poses(P, what: str) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4):
        raise LiftDataError(f"{what} must have shape (N, 4, 4), got {P.shape}")
    return P


def _transform(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses, (M, 3) points → (N, M, 3)."""
    return np.einsum("nij,mj->nmi", P[:, :3, :3], X) + P[:, None, :3, 3]


def add_errors(est: np.ndarray, gt: np.ndarray, points: np.ndarray) -> np.ndarray:
    """ADD per frame: mean over model points of ‖T_est x − T_gt x‖, metres.

    Args:
        est, gt: (N, 4, 4) obj_to_cam poses.
        points: (M, 3) model points (mesh vertices), object frame, metres.

    Returns:
        (N,) float64.

    Raises:
        LiftDataError: when a pose array is not (N, 4, 4).

    Identical poses give 0; a 1 cm shift gives 1 cm for every frame:

    >>> import numpy as np
    >>> gt = np.stack([np.eye(4)] * 3)
    >>> gt[:, 2, 3] = 0.5
    >>> X = np.array([[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.05]])
    >>> add_errors(gt, gt, X).tolist()
    [0.0, 0.0, 0.0]
    >>> est = gt.copy()
    >>> est[:, 0, 3] += 0.01
    >>> np.round(add_errors(est, gt, X), 9).tolist()
    [0.01, 0.01, 0.01]
    """
    est, gt = _as_poses(est, "estimated poses"), _as_poses(gt, "ground-truth poses")
    X = np.asarray(points, dtype=np.float64)
    return np.linalg.norm(_transform(est, X) - _transform(gt, X), axis=-1).mean(axis=1)


def adds_errors(est: np.ndarray, gt: np.ndarray, points: np.ndarray) -> np.ndarray:
    """ADD-S per frame: mean over GT-posed points of the distance to the nearest est-posed point.

    Same arguments as :func:`add_errors`. A symmetry of the points costs nothing:

    >>> import numpy as np
    >>> X = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
    >>> flip = np.diag([-1.0, -1.0, 1.0, 1.0])[None]  # 180° about z swaps the two points
    >>> adds_errors(flip, np.eye(4)[None], X).tolist(), np.round(add_errors(flip, np.eye(4)[None], X), 9).tolist()
    ([0.0], [0.1])
    """
    from scipy.spatial import cKDTree

    est, gt = _as_poses(est, "estimated poses"), _as_poses(gt, "ground-truth poses")
    X = np.asarray(points, dtype=np.float64)
    out = np.empty(len(est))
    for i, (Pe, Pg) in enumerate(zip(est, gt)):
        xe = X @ Pe[:3, :3].T + Pe[:3, 3]
        xg = X @ Pg[:3, :3].T + Pg[:3, 3]
        out[i] = cKDTree(xe).query(xg, k=1)[0].mean()
    return out


def auc_fp101(errors: np.ndarray, max_val: float = AUC_MAX) -> float:
    """FoundationPose AUC: trapezoid over 101 thresholds 0..max_val of P(error <= τ), / max_val.

    Args:
        errors: (N,) per-frame errors, metres; max_val: the largest threshold, metres.

    Returns:
        The AUC in [0, 1]: 1 for zero errors, 0 for errors above max_val.

    >>> import numpy as np
    >>> round(auc_fp101(np.zeros(5)), 9), auc_fp101(np.array([0.2, 0.3]))
    (1.0, 0.0)
    """
    e = np.asarray(errors, dtype=np.float64)
    X = np.linspace(0.0, max_val, 101)
    Y = (e[None, :] <= X[:, None]).mean(axis=1)
    return float(np.trapezoid(Y, X) / max_val)


def auc_lift100(errors: np.ndarray, max_val: float = AUC_MAX) -> float:
    """LiFT reference AUC: 100 thresholds linspace(0, max_val), strict <, trapezoid over [0, 1].

    The strict < at the threshold 0 means that even zero errors score 1 − 1/198, not 1:

    >>> import numpy as np
    >>> round(auc_lift100(np.zeros(5)), 6)
    0.994949
    """
    e = np.asarray(errors, dtype=np.float64)
    th = np.linspace(0.0, max_val, 100)
    Y = (e[None, :] < th[:, None]).mean(axis=1)
    return float(np.trapezoid(Y, np.linspace(0.0, 1.0, 100)))


def auc_vocap(errors: np.ndarray, max_val: float = AUC_MAX) -> float:
    """YCB-Video toolbox VOCap, as the toolbox computes it (see the module docstring)."""
    e = np.sort(np.where(np.asarray(errors, dtype=np.float64) > max_val, np.inf, errors))
    n = e.size
    if n == 0:
        raise LiftDataError("AUC of an empty error list")
    acc = np.arange(1, n + 1) / n
    keep = np.isfinite(e)
    rec, prec = e[keep], acc[keep]
    if rec.size == 0:
        return 0.0
    mrec = np.concatenate([[0.0], rec, [max_val]])
    mpre = np.maximum.accumulate(np.concatenate([[0.0], prec, [prec[-1]]]))
    i = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    return float(np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) / max_val)


def auc_integral(errors: np.ndarray, max_val: float = AUC_MAX) -> float:
    """Exact area under the accuracy curve: mean of max(0, 1 − e / max_val).

    >>> auc_integral([0.0, 0.0]), round(auc_integral([0.05]), 9), auc_integral([0.2])
    (1.0, 0.5, 0.0)
    """
    e = np.asarray(errors, dtype=np.float64)
    return float(np.clip(1.0 - e / max_val, 0.0, 1.0).mean())


AUC_VARIANTS = {"fp101": auc_fp101, "vocap": auc_vocap, "lift100": auc_lift100, "integral": auc_integral}


def absolute_pose_errors(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame ΔR_abs = angle(R_est R_gtᵀ) in degrees and Δt_abs = ‖t_est − t_gt‖ in metres.

    Args:
        est, gt: (N, 4, 4) obj_to_cam poses.

    Returns:
        ((N,) degrees, (N,) metres), float64.

    >>> import numpy as np
    >>> gt = np.eye(4)[None]
    >>> est = gt.copy()
    >>> est[0, :3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90° about z
    >>> est[0, :3, 3] = [0.03, 0.0, 0.04]
    >>> dR, dt = absolute_pose_errors(est, gt)
    >>> np.round(dR, 9).tolist(), np.round(dt, 9).tolist()
    ([90.0], [0.05])
    """
    est, gt = _as_poses(est, "estimated poses"), _as_poses(gt, "ground-truth poses")
    dR = rotation_angle_deg(est[:, :3, :3] @ np.swapaxes(gt[:, :3, :3], 1, 2))
    dt = np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1)
    return dR, dt


def relative_pose_errors(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per consecutive pair (N − 1 values): errors of T_rel = inv(T_i) T_{i+1} (object-frame motion)."""
    est, gt = _as_poses(est, "estimated poses"), _as_poses(gt, "ground-truth poses")
    rel_e = invert_rigid(est[:-1]) @ est[1:]
    rel_g = invert_rigid(gt[:-1]) @ gt[1:]
    return absolute_pose_errors(rel_e, rel_g)


def evaluate(est: np.ndarray, gt: np.ndarray, points: np.ndarray | None = None) -> dict:
    """All metrics of a trajectory, as written to metrics.json.

    Args:
        est, gt: (N, 4, 4) obj_to_cam.
        points: (M, 3) model points; without them the ADD/ADD-S keys are None.

    Returns:
        dict with `frames`, `ADD_AUC`, `ADDS_AUC` (headline variant fp101), `R_abs_deg`, `t_abs_m`,
        `R_rel_deg`, `t_rel_m` (means), `ADD_AUC_<variant>` / `ADDS_AUC_<variant>` for every variant,
        `ADD_mean_m`, `ADDS_mean_m`, `auc_variant`, `auc_max_m`, and `per_frame` lists.
    """
    est, gt = _as_poses(est, "estimated poses"), _as_poses(gt, "ground-truth poses")
    if est.shape != gt.shape:
        raise LiftDataError(f"{len(est)} estimated poses for {len(gt)} ground-truth frames")
    if len(est) == 0:
        raise LiftDataError("no poses to evaluate")
    if not np.all(np.isfinite(est)):
        raise LiftDataError("estimated poses contain NaN or infinite values")
    dR, dt = absolute_pose_errors(est, gt)
    out: dict = {"frames": int(len(est)), "auc_variant": HEADLINE_VARIANT, "auc_max_m": AUC_MAX,
                 "R_abs_deg": float(dR.mean()), "t_abs_m": float(dt.mean())}
    if len(est) > 1:
        rR, rt = relative_pose_errors(est, gt)
        out["R_rel_deg"], out["t_rel_m"] = float(rR.mean()), float(rt.mean())
    else:
        rR = rt = np.zeros(0)
        out["R_rel_deg"] = out["t_rel_m"] = 0.0
    per_frame = {"R_abs_deg": dR.tolist(), "t_abs_m": dt.tolist(), "R_rel_deg": rR.tolist(), "t_rel_m": rt.tolist()}
    if points is not None:
        add = add_errors(est, gt, points)
        adds = adds_errors(est, gt, points)
        out["ADD_AUC"] = auc_fp101(add)
        out["ADDS_AUC"] = auc_fp101(adds)
        for name, fn in AUC_VARIANTS.items():
            out[f"ADD_AUC_{name}"] = fn(add)
            out[f"ADDS_AUC_{name}"] = fn(adds)
        out["ADD_mean_m"], out["ADDS_mean_m"] = float(add.mean()), float(adds.mean())
        per_frame["ADD_m"], per_frame["ADDS_m"] = add.tolist(), adds.tolist()
    else:
        out["ADD_AUC"] = out["ADDS_AUC"] = None
    out["per_frame"] = per_frame
    return out
