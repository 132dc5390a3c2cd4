"""The joint objective: the admissibility rule and the depth from geometry along the ray."""

import numpy as np

from lift_nb.method.objective import MotionObjective, ObjectiveConfig, split_selection, spread_rows


def _box(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    half = np.array([0.05, 0.035, 0.025])
    face = rng.integers(0, 6, n)
    p = rng.uniform(-1, 1, (n, 3)) * half
    axis = face % 3
    p[np.arange(n), axis] = np.where(face < 3, -1, 1) * half[axis]
    return p + [0.02, -0.01, 0.5]


def _shift(t):
    M = np.eye(4)
    M[:3, 3] = t
    return M


def test_along_ray_recovers_a_depth_offset_and_keeps_the_rest():
    P = _box()
    obj = MotionObjective(P, _box(seed=1), ObjectiveConfig())
    ray = P.mean(0) / np.linalg.norm(P.mean(0))
    lateral = np.cross(ray, [0, 1, 0])
    lateral /= np.linalg.norm(lateral)
    start = _shift(0.003 * ray + 0.001 * lateral)
    moved, shift = obj.along_ray(start)
    assert abs(shift + 0.003) < 2e-4  # the 3 mm along the ray is taken out ...
    left = moved[:3, 3]
    assert abs(left @ ray) < 2e-4 and abs(left @ lateral - 0.001) < 2e-4  # ... the lateral 1 mm stays
    np.testing.assert_array_equal(moved[:3, :3], start[:3, :3])


def test_rank_without_photometry_takes_the_lowest_residual_and_flags_admissibility():
    P = _box()
    obj = MotionObjective(P, P, ObjectiveConfig(geometric_tolerance=0.5))
    best, terms = obj.rank({"exact": np.eye(4), "off": _shift([0, 0, 0.004])})
    assert best == "exact" and terms["exact"]["admissible"] and not terms["off"]["admissible"]
    assert terms["exact"]["geometric"] < 1e-9 < terms["off"]["geometric"]


def test_selection_views_are_spread_and_disjoint():
    rows = spread_rows(81, 8)
    assert len(rows) == 8 and rows[0] == 0 and rows[-1] == 80

    class Views:  # the two methods split_selection uses
        def __init__(self, idx):
            self.idx = np.asarray(idx)

        def __len__(self):
            return len(self.idx)

        def subset(self, rows):
            return Views(self.idx[np.asarray(rows)])

    pool, sel = split_selection(Views(np.arange(25)), 8)
    assert len(sel) == 8 and len(pool) == 17 and not set(pool.idx) & set(sel.idx)
    pool, sel = split_selection(Views(np.arange(10)), 8)
    assert sel is None and len(pool) == 10
