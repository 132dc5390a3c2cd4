"""Propagation geometry: masks move by (−Δt·d, −Δs·d), nearer pixels win, round trips close."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.segment.prompts import view_boxes
from lift_nb.segment.propagate import (
    UNKNOWN,
    forward_warp_labels,
    grid_offsets,
    harmonise_disparity,
    propagate_mask,
    region_disparity_by_matching,
    warp_to_centre,
)


def shifted(mask: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """Independent reference: translate a mask by whole pixels, dropping what leaves the image."""
    H, W = mask.shape
    out = np.zeros_like(mask)
    ys, xs = np.nonzero(mask)
    xs, ys = xs + dx, ys + dy
    ok = (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H)
    out[ys[ok], xs[ok]] = True
    return out


@pytest.mark.parametrize("d", [1.0, 1.5, -0.75, 2.25])
def test_constant_disparity_lands_where_expected(square_labels, d):
    mask = square_labels == 1
    S = T = 5
    masks = propagate_mask(mask, np.full(mask.shape, d), (S, T), close_px=0)
    for s in range(S):
        for t in range(T):
            ds, dt = s - S // 2, t - T // 2
            # Pixel x lands on round-half-up(x − Δt·d) = x + floor(−Δt·d + 0.5) for integer x.
            expected = shifted(mask, int(np.floor(-dt * d + 0.5)), int(np.floor(-ds * d + 0.5)))
            np.testing.assert_array_equal(masks[s, t], expected, err_msg=f"view {(s, t)}, d = {d}")


def test_grid_offsets_row_major():
    off = grid_offsets(3, 5)
    assert off.shape == (3, 5, 2)
    assert tuple(off[0, 0]) == (-1, -2) and tuple(off[2, 4]) == (1, 2) and tuple(off[1, 2]) == (0, 0)


def test_nearer_occluder_wins(square_labels):
    # Background at d = 0, the object square at d = 1, and a background-labelled occluder bar at d = 4
    # to its right. Moving one step right (Δt = +1) shifts the bar by −4 px and the object by −1 px,
    # so the bar covers the object's right part and must hide it there.
    lab = square_labels.copy()
    d = np.zeros(lab.shape)
    d[lab == 1] = 1.0
    d[15:25, 38:42] = 4.0  # occluder: label stays 0
    out = forward_warp_labels(lab, d, np.array([[0, 1]]))[0]
    bar_cols = np.arange(38, 42) - 4  # 34..37
    assert np.all(out[15:25, bar_cols] == 0), "the nearer occluder must cover the object"
    obj_cols = np.arange(24, 36) - 1  # 23..34; 34 is covered by the bar
    assert np.all(out[15:25, 23:34] == 1)
    assert np.all(out[15:25, obj_cols[-1]] == 0)

    # The same pixels with the depths swapped (object nearer than the bar): the object wins.
    d2 = np.zeros(lab.shape)
    d2[lab == 1] = 4.0
    d2[15:25, 38:42] = 1.0
    out2 = forward_warp_labels(lab, d2, np.array([[0, 1]]))[0]
    assert np.all(out2[15:25, 20:32] == 1)


def test_unknown_where_nothing_lands(square_labels):
    # A near object moving over a far background uncovers pixels no centre pixel reaches.
    d = np.where(square_labels == 1, 3.0, 0.0)
    out = forward_warp_labels(square_labels, d, np.array([[0, 1]]))[0]
    # The object moves 3 px left; background stays. Columns 33..35 were object and now are uncovered.
    assert np.all(out[15:25, 33:36] == UNKNOWN)
    assert np.all(out[15:25, 21:33] == 1)
    assert (out == UNKNOWN).sum() == 10 * 3


def test_crack_closing_fills_only_unknown(square_labels):
    # A slanted object surface: disparity grows along x, so the forward warp stretches it and leaves
    # one-pixel cracks that the closing fills.
    mask = square_labels == 1
    d = np.zeros(mask.shape)
    xs = np.arange(mask.shape[1])
    d[mask] = np.broadcast_to(0.25 * (xs - 24), mask.shape)[mask]
    raw = propagate_mask(mask, d, (1, 5), close_px=0)[0, 0]
    closed = propagate_mask(mask, d, (1, 5), close_px=1)[0, 0]
    assert (closed & ~raw).sum() > 0, "this geometry should produce cracks"
    rows = closed[15:25]
    cols = np.nonzero(rows.any(axis=0))[0]
    assert rows[:, cols.min():cols.max() + 1].all(), "the stretched object has no holes after closing"


def test_warp_to_centre_round_trip(square_labels):
    mask = square_labels == 1
    d = np.where(mask, 2.0, 0.5)
    masks = propagate_mask(mask, d, (5, 5), close_px=1)
    pulled, valid = warp_to_centre(masks, d)
    for s in range(5):
        for t in range(5):
            v = valid[s, t]
            assert v[mask].all(), "the near object is visible in every view"
            np.testing.assert_array_equal(pulled[s, t][v], mask[v])


def test_warp_to_centre_marks_occluded_pixels_invalid():
    # A near bar in front of a far object: in a side view the bar covers part of the object, and those
    # object pixels must not count as seen.
    H, W = 30, 40
    d = np.zeros((H, W))
    d[10:20, 10:20] = 1.0           # object
    d[10:20, 22:26] = 5.0           # near bar just right of it
    masks = np.zeros((1, 3, H, W), bool)
    _, valid = warp_to_centre(masks, d)
    # View t = 2 (Δt = +1): bar moves by −5 → columns 17..20; object moves by −1 → centre columns 18..19
    # land on 17..18, behind the bar.
    assert not valid[0, 2, 12, 18] and not valid[0, 2, 12, 19]
    assert valid[0, 2, 12, 12]


def test_harmonise_fixes_boundary_halo():
    H, W = 30, 40
    mask = np.zeros((H, W), bool)
    mask[8:22, 10:30] = True
    clean = np.where(mask, 2.0, 0.5)
    halo = clean.copy()
    ring = np.zeros_like(mask)
    ring[7:23, 9:31] = True
    ring &= ~mask
    halo[ring] = 1.8           # foreground fattening: background pixels next to the object look near
    halo[8, 10:30] = 0.7       # anti-aliasing: the object's top row looks far
    fixed = harmonise_disparity(halo, mask, radius=2, tol=0.3)
    np.testing.assert_allclose(fixed, clean)
    # Within tolerance nothing changes.
    assert np.array_equal(harmonise_disparity(clean + 0.1 * mask, mask), clean + 0.1 * mask)


def test_view_boxes_follow_disparity():
    off = grid_offsets(3, 3)
    b = view_boxes((10.0, 20.0, 30.0, 40.0), off, 2.0)
    # View (0, 2): Δs = −1, Δt = +1 → x − 2, y + 2.
    np.testing.assert_allclose(b[0, 2], [8, 22, 28, 42])
    np.testing.assert_allclose(b[1, 1], [10, 20, 30, 40])
    np.testing.assert_allclose(b[2, 0], [12, 18, 32, 38])


def test_region_disparity_by_matching(procedural_lf, exact_disparity):
    mask = procedural_lf.masks[procedural_lf.centre_index]
    d = region_disparity_by_matching(procedural_lf, mask)
    lo, hi = np.quantile(exact_disparity[mask], [0.05, 0.95])
    assert lo - 0.1 <= d <= hi + 0.1


def test_bad_disparity_rejected(square_labels):
    with pytest.raises(LiftDataError, match="shape"):
        propagate_mask(square_labels == 1, np.zeros((3, 3)), (3, 3))
    d = np.zeros(square_labels.shape)
    d[0, 0] = np.nan
    with pytest.raises(LiftDataError, match="NaN"):
        propagate_mask(square_labels == 1, d, (3, 3))
