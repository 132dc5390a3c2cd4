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
        # Pivot: the bottom edge at x = hi_x of the object, rotating about the object's y axis; +theta
        # lifts the -x side (every bottom point has x <= pivot_x), so the object never enters the table.
        pivot = make_pose(None, [hi[0] if pivot_x is None else pivot_x, 0.0, lo[2]])
        rot = make_pose(rotvec_to_matrix([0.0, theta, 0.0]))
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


REVISIT_ANGLE = np.radians(50.0)  # how far the revisit turns away (reached with 41 frames or more)
REVISIT_RATE = np.radians(2.5)  # mean turn per frame while turning away (the peak is π/2 times this)
REVISIT_SHIFT = 0.02  # metres moved sideways (base x) at the far end of a 50° revisit


def _revisit_profile(n: int) -> tuple[np.ndarray, float]:
    """(u (n,), amplitude rad): u goes 0 → 1 → 0 as (1 − cos(2π i/(n − 1)))/2, so frame i and frame
    n − 1 − i are at the same place of the path and the last frame is back at the first's pose."""
    if n < 3:
        return np.zeros(n), 0.0
    i = np.arange(n)
    u = 0.5 * (1.0 - np.cos(2.0 * np.pi * i / (n - 1)))
    return u, float(min(REVISIT_ANGLE, REVISIT_RATE * (n - 1) / 2))


def revisit(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(20)) -> np.ndarray:
    """Turning away and coming back along the same path: a turn about the vertical by up to 50°
    (2.5° per frame on average while turning, at most 50°; 41 frames reach it) with a 2 cm sideways
    shift, back at the start pose in the last frame (frame i and frame n − 1 − i share a pose)."""
    u, amp = _revisit_profile(n)
    shift = REVISIT_SHIFT * amp / REVISIT_ANGLE
    return np.stack([_upright(lo, STAGE + [shift * ui, 0.0], yaw0 + amp * ui) for ui in u])


# The long sequence: slow mixed motion, every component a sinusoid with its own period (frames), so the
# pose never repeats within 100 frames and every per-frame step is small and changes smoothly.
# (Sized so that the tall tea box stays ~6 px inside the top and bottom of a 200x150 centre view.)
LONG_X = (0.03, 100.0)  # metres, period: sideways (base x)
LONG_Y = (0.01, 70.0)  # towards / away from the camera (base y), about a point 5 mm nearer than STAGE
LONG_Y_OFFSET = -0.005
LONG_YAW = (np.radians(55.0), 120.0)  # about the vertical
LONG_TILT = (np.radians(4.0), 50.0)  # tipping onto the +x edge of the footprint and back (0 .. 4°)


def long(n: int, lo: np.ndarray, hi: np.ndarray, yaw0: float = np.radians(15), pivot_x: float | None = None) -> np.ndarray:
    """Slow mixed motion for long sequences (about 100 frames): ±3 cm sideways, ±1 cm in depth,
    ±55° of yaw and a 0-4° tip onto an edge, each a sinusoid of its own period (at most ~3° and
    ~2.5 mm per frame, changing smoothly)."""
    out = []
    for i in range(n):
        x = LONG_X[0] * np.sin(2 * np.pi * i / LONG_X[1])
        y = LONG_Y_OFFSET + LONG_Y[0] * np.sin(2 * np.pi * i / LONG_Y[1])
        yaw = yaw0 + LONG_YAW[0] * np.sin(2 * np.pi * i / LONG_YAW[1])
        theta = LONG_TILT[0] * 0.5 * (1 - np.cos(2 * np.pi * i / LONG_TILT[1]))
        base = _upright(lo, STAGE + [x, y], yaw)
        # About the object's y axis through the bottom edge at x = pivot_x: +theta lifts the -x side
        # (every bottom point has x <= pivot_x), so the object never goes into the table.
        pivot = make_pose(None, [hi[0] if pivot_x is None else pivot_x, 0.0, lo[2]])
        out.append(base @ pivot @ make_pose(rotvec_to_matrix([0.0, theta, 0.0])) @ np.linalg.inv(pivot))
    return np.stack(out)


def motion_metadata(motion: str, n: int) -> dict:
    """What a sequence's metadata.json records about its motion beyond the poses (revisit: the frame
    back at the start pose, and how far it turned)."""
    if motion == "revisit":
        _, amp = _revisit_profile(n)
        return {"return_frame": n - 1 if n >= 3 else None, "revisit_angle_deg": float(np.degrees(amp)),
                "revisit_pairs": "frame i and frame return_frame - i share the pose"}
    return {}


MOTIONS = {"slide": slide, "tilt": tilt, "rotate": rotate, "zmotion": zmotion, "throw": throw, "revisit": revisit,
           "long": long}
MOTION_HELP = {
    "slide": "horizontal motion across the table (7 mm, 1.5° per frame)",
    "tilt": "tipping onto an edge and back (3° per frame)",
    "rotate": "spinning about the vertical (8° per frame)",
    "zmotion": "motion in depth, away from the camera (9 mm per frame)",
    "throw": "fast projectile: arc through the air, tumbling 20° per frame",
    "revisit": "turning away by up to 50° and back along the same path (last frame = first pose)",
    "long": "slow mixed motion (yaw, tip, sideways and depth), at most ~3° and ~2.5 mm per frame",
}
