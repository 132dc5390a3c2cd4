"""Object trajectories (object-to-base poses, base frame z up, table top at z = 0).

Each motion is defined by its per-frame rates, so a short sequence shows the same inter-frame motion
as a long one; trajectories are centred on the middle frame so the object stays near the middle of
the stage. The object frame's origin is its bounding-box centre (objects.py), so an upright object
resting on the table sits at z = -lo_z.
"""

from __future__ import annotations

import numpy as np

from ..geometry import make_pose, rotvec_to_matrix

STAGE = np.array([0.0, 0.03])  # where objects stand on the table (base x, y), metres


def _rz(a: float) -> np.ndarray:
    return rotvec_to_matrix([0.0, 0.0, a])


def _upright(lo: np.ndarray, xy, yaw: float) -> np.ndarray:
    return make_pose(_rz(yaw), [xy[0], xy[1], -lo[2]])


def slide(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(35)) -> np.ndarray:
    """Horizontal motion across the table: 7 mm and 1.5° of yaw per frame, a slight drift in y."""
    k = np.arange(n) - (n - 1) / 2
    return np.stack([_upright(lo, STAGE + [0.007 * i, 0.004 * np.sin(0.4 * i)], yaw0 + np.radians(1.5) * i)
                     for i in k])


def tilt(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(30), pivot_x: float | None = None) -> np.ndarray:
    """Tipping onto an edge of the base and back: 3° per frame about the +x edge of the footprint
    (at x = pivot_x, default hi_x), up to the middle frame, then down again; a little yaw."""
    out = []
    for i in range(n):
        theta = np.radians(3.0) * min(i, n - 1 - i)
        base = _upright(lo, STAGE, yaw0 + np.radians(0.8) * i)
        # Pivot: the bottom edge at x = hi_x of the object, rotating about the object's y axis.
        pivot = make_pose(None, [hi[0] if pivot_x is None else pivot_x, 0.0, lo[2]])
        rot = make_pose(rotvec_to_matrix([0.0, -theta, 0.0]))
        out.append(base @ pivot @ rot @ np.linalg.inv(pivot))
    return np.stack(out)


def rotate(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(10)) -> np.ndarray:
    """Spinning on the table about the vertical: 8° per frame, with a 1 cm circular wobble."""
    k = np.arange(n) - (n - 1) / 2
    return np.stack([_upright(lo, STAGE + 0.01 * np.array([np.cos(0.3 * i), np.sin(0.3 * i)]),
                              yaw0 + np.radians(8.0) * i) for i in k])


def zmotion(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(40),
            towards: np.ndarray | None = None) -> np.ndarray:
    """Motion in depth: 9 mm per frame along the camera's horizontal viewing direction `towards`
    (unit (2,), base x-y; default -y, towards a camera in front), away from the camera over time,
    starting 2 cm in front of the stage."""
    d = np.array([0.0, -1.0]) if towards is None else np.asarray(towards, dtype=np.float64)
    return np.stack([_upright(lo, STAGE + (0.02 - 0.009 * i) * d, yaw0 + np.radians(1.0) * i) for i in range(n)])


def throw(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(20)) -> np.ndarray:
    """A fast projectile: a shallow arc through the air (7 mm per frame sideways) while tumbling at
    20° per frame about a tilted axis (the paper's Car sequences)."""
    r = 0.5 * float(np.linalg.norm(hi - lo))
    axis = np.array([0.35, 0.55, 0.76])
    axis /= np.linalg.norm(axis)
    k = np.arange(n) - (n - 1) / 2
    half = max((n - 1) / 2, 1.0)
    out = []
    R0 = _rz(yaw0)
    for i in k:
        u = i / half  # -1 .. 1
        z = r + 0.004 + 0.012 * (1 - u * u)  # clear of the table, peak at the middle frame
        p = [STAGE[0] + 0.007 * i, STAGE[1] + 0.002 * i, z]
        out.append(make_pose(rotvec_to_matrix(axis * np.radians(20.0) * i) @ R0, p))
    return np.stack(out)


MOTIONS = {"slide": slide, "tilt": tilt, "rotate": rotate, "zmotion": zmotion, "throw": throw}
MOTION_HELP = {
    "slide": "horizontal motion across the table (7 mm, 1.5° per frame)",
    "tilt": "tipping onto an edge and back (3° per frame)",
    "rotate": "spinning about the vertical (8° per frame)",
    "zmotion": "motion in depth, away from the camera (9 mm per frame)",
    "throw": "fast projectile: arc through the air, tumbling 20° per frame",
}
