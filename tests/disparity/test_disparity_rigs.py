"""Disparity on any regular rig: S×T grids other than 9×9 (odd, even, non-square) and rows spaced
differently from columns (vertical step ratio r = (f_y·b_y)/(f_x·b_x) ≠ 1).

The light fields are exact renders of a textured plane (fronto-parallel or slanted) by warping: a
centre pixel p of disparity d(p) appears at p + d(p)·(−(s − s_c)·r, −(t − t_c)) in view (s, t)
(docs/conventions.md), and the texture is a sum of sinusoids evaluated at the centre coordinates,
so no interpolation enters the views.
"""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.disparity import (
    PlaneSweepConfig,
    StructureTensorConfig,
    estimate_disparity_range,
    plane_sweep_disparity,
    structure_tensor_disparity,
)
from lift_nb.disparity.plane_sweep import GuidedFilter, candidate_disparities, matching_cost_volume, winner_take_all
from lift_nb.disparity.structure_tensor import shear_offsets, structure_tensor_maps
from lift_nb.errors import LiftDataError
from lift_nb.lightfield import LightField, ideal_rig_poses

BX = 0.005   # column spacing (metres)
F = 120.0    # f_x (px)


def plane_views(S, T, ratio, d0, slope=(0.0, 0.0), H=48, W=64, seed=0, stripes=None):
    """(S, T, H, W, 3) views of the plane d(x, y) = d0 + a·x + b·y (disparity in px per column step).

    View (s, t) at pixel p' shows the centre pixel p with p' = p − d(p)·((t − t_c), (s − s_c)·ratio),
    a linear system in p for an affine d. stripes="horizontal": the texture varies along y only, so
    only the vertical EPIs (view columns) see parallax. Returns the views and d on the centre view.
    """
    r = np.random.default_rng(seed)
    n = 10
    f = r.uniform(0.03, 0.17, (n, 2)) * r.choice([-1, 1], (n, 2))
    if stripes == "horizontal":
        f[:, 0] = 0
    phase = r.uniform(0, 2 * np.pi, n)
    amp = r.uniform(0.2, 1.0, (n, 3))
    a, b = slope
    yp, xp = np.mgrid[0:H, 0:W].astype(np.float64)
    out = np.zeros((S, T, H, W, 3), np.float32)
    for s in range(S):
        for t in range(T):
            dt, ds = t - T // 2, (s - S // 2) * ratio
            M = np.array([[1 - dt * a, -dt * b], [-ds * a, 1 - ds * b]])
            x, y = np.einsum("ij,jhw->ihw", np.linalg.inv(M), np.stack([xp + dt * d0, yp + ds * d0]))
            arg = 2 * np.pi * (f[:, 0, None, None] * x + f[:, 1, None, None] * y) + phase[:, None, None]
            out[s, t] = 0.5 + 0.45 * np.tensordot(np.sin(arg), amp, axes=(0, 0)) / amp.sum(0)
    return out, d0 + a * xp + b * yp


def rig_lightfield(views, y_spacing, fy_over_fx=1.0):
    S, T, H, W = views.shape[:4]
    K = np.array([[F, 0, (W - 1) / 2], [0, F * fy_over_fx, (H - 1) / 2], [0, 0, 1]])
    return LightField(views, K, BX, ideal_rig_poses(S, T, BX, y_spacing))


# (S, T, y spacing / x spacing, f_y / f_x): odd square, non-square with taller rows, even counts
# (centre at S // 2, T // 2) with shorter rows and non-square pixels.
RIGS = [(5, 5, 1.0, 1.0), (7, 9, 1.5, 1.0), (4, 6, 0.75, 1.1)]
PLANES = [(0.7, (0.0, 0.0)), (-1.3, (0.0, 0.0)), (0.4, (0.01, -0.008))]


@pytest.mark.parametrize("rig", RIGS, ids=lambda r: f"{r[0]}x{r[1]}-r{r[2] * r[3]:.3g}")
def test_rig_geometry_is_what_the_estimators_use(rig):
    S, T, by, fr = rig
    lf = rig_lightfield(plane_views(S, T, by * fr, 0.5, H=16, W=16)[0], by * BX, fr)
    assert lf.centre_index == (S // 2, T // 2)
    assert lf.vertical_step_ratio == pytest.approx(by * fr)
    sh = lf.disparity_shifts()
    assert sh[0, 0, 0] == pytest.approx(S // 2 * by * fr) and sh[0, 0, 1] == T // 2


@pytest.mark.parametrize("plane", PLANES, ids=lambda p: f"d{p[0]}-slope{p[1][0]}")
@pytest.mark.parametrize("rig", RIGS, ids=lambda r: f"{r[0]}x{r[1]}-r{r[2] * r[3]:.3g}")
def test_structure_tensor_on_any_rig(rig, plane):
    S, T, by, fr = rig
    d0, slope = plane
    views, gt = plane_views(S, T, by * fr, d0, slope)
    lf = rig_lightfield(views, by * BX, fr)
    lo, hi = estimate_disparity_range(lf)
    assert lo < gt.min() and gt.max() < hi
    m = 10
    for views_mode in ("cross", "all"):
        r = structure_tensor_disparity(lf, StructureTensorConfig(views=views_mode))
        ok = r.valid(0.9)[m:-m, m:-m]
        err = (r.disparity - gt)[m:-m, m:-m][ok]
        assert ok.mean() > 0.95
        # Measured over these 9 cases × 2 view modes: |median| ≤ 0.0060, p95 ≤ 0.0141, max ≤ 0.0271 px.
        # Bounds: twice that.
        assert abs(np.median(err)) < 0.012
        assert np.percentile(np.abs(err), 95) < 0.03
        assert np.abs(err).max() < 0.055


@pytest.mark.parametrize("plane", PLANES, ids=lambda p: f"d{p[0]}-slope{p[1][0]}")
@pytest.mark.parametrize("rig", RIGS, ids=lambda r: f"{r[0]}x{r[1]}-r{r[2] * r[3]:.3g}")
def test_plane_sweep_on_any_rig(rig, plane):
    S, T, by, fr = rig
    d0, slope = plane
    views, gt = plane_views(S, T, by * fr, d0, slope)
    lf = rig_lightfield(views, by * BX, fr)
    r = plane_sweep_disparity(lf)
    err = (r.disparity - gt)[6:-6, 6:-6]
    # Measured over these 9 cases: |median| ≤ 0.0119, p95 ≤ 0.0205, max ≤ 0.0308 px. Bounds: twice that.
    assert abs(np.median(err)) < 0.024
    assert np.percentile(np.abs(err), 95) < 0.041
    assert np.abs(err).max() < 0.062


RATIO = 1.5
D = 0.7


def test_structure_tensor_needs_the_vertical_step_ratio():
    """With texture varying along y only, all parallax is in the view columns, where a point moves
    D·r px per view row. Dividing the vertical slope by r recovers D; a square-rig assumption gives
    D·r, wrong by exactly D·(r − 1) = 0.35 px."""
    views, _ = plane_views(7, 9, RATIO, D, stripes="horizontal")
    lf = rig_lightfield(views, RATIO * BX)
    assert lf.vertical_step_ratio == pytest.approx(RATIO)
    cfg = StructureTensorConfig(disparity_range=(-2, 2)).validate()
    offsets = shear_offsets(cfg.disparity_range, cfg.shear_step)
    m = 10
    for ratio, expect in ((RATIO, D), (1.0, D * RATIO)):
        maps = structure_tensor_maps(lf.images, cfg, offsets, ratio)
        ok = (maps["v_confidence"] > 0.9)[m:-m, m:-m]
        assert ok.mean() > 0.95
        # measured: median −0.0074 px (ratio used) and −0.0004 px (ignored) off `expect`
        assert abs(np.median(maps["v_disparity"][m:-m, m:-m][ok]) - expect) < 0.02
    # the light-field entry point uses the rig's ratio
    r = structure_tensor_disparity(lf, StructureTensorConfig(disparity_range=(-2, 2)))
    ok = r.valid(0.5)[m:-m, m:-m]   # one of the two EPI directions sees texture: confidence ≈ 0.71
    assert ok.mean() > 0.95 and abs(np.median(r.disparity[m:-m, m:-m][ok]) - D) < 0.02


def test_structure_tensor_ratio_makes_both_directions_agree():
    """On a fully textured plane the wrong ratio makes the two EPI directions disagree by D·(r − 1),
    which the agreement-weighted confidence turns into no confident pixel at all."""
    views, _ = plane_views(7, 9, RATIO, D)
    lf = rig_lightfield(views, RATIO * BX)
    cfg = StructureTensorConfig(disparity_range=(-2, 2)).validate()
    offsets = shear_offsets(cfg.disparity_range, cfg.shear_step)
    m = 10
    right = structure_tensor_maps(lf.images, cfg, offsets, RATIO)
    wrong = structure_tensor_maps(lf.images, cfg, offsets, 1.0)
    assert (right["confidence"] > 0.9)[m:-m, m:-m].mean() > 0.95   # measured 1.00
    assert (wrong["confidence"] > 0.9)[m:-m, m:-m].mean() < 0.05   # measured 0.00
    gap = np.median((wrong["v_disparity"] - wrong["h_disparity"])[m:-m, m:-m])
    assert gap == pytest.approx(D * (RATIO - 1), abs=0.02)            # measured 0.346


def test_plane_sweep_needs_the_disparity_shifts():
    """Same stripes: the sweep with the rig's per-view shifts finds D; with a square rig's shifts
    every view row is matched at the wrong vertical offset and the winner is D·r."""
    views, _ = plane_views(7, 9, RATIO, D, stripes="horizontal")
    lf = rig_lightfield(views, RATIO * BX)
    cfg = PlaneSweepConfig(disparity_range=(-2, 2)).validate()
    cands = candidate_disparities(cfg.disparity_range, cfg.disparity_step, cfg.max_candidates)
    gf = GuidedFilter(lf.centre_view(), cfg.radius, cfg.eps)
    for shifts, expect in ((lf.disparity_shifts(), D), (None, D * RATIO)):
        vol = gf(matching_cost_volume(lf.images, cands, cfg, shifts))
        d, _ = winner_take_all(vol, cands, cfg.subpixel)
        # measured: median −0.0013 px (rig shifts) and −0.0020 px (square) from `expect`
        assert abs(np.median(d[6:-6, 6:-6]) - expect) < 0.01
    r = plane_sweep_disparity(lf, cfg)
    assert abs(np.median(r.disparity[6:-6, 6:-6]) - D) < 0.01


def test_plane_sweep_on_a_single_view_row():
    """A 1×5 rig (no view rows to estimate a range from) works once the range is given."""
    views, _ = plane_views(1, 5, 1.0, 0.6)
    lf = rig_lightfield(views, BX)
    r = plane_sweep_disparity(lf, PlaneSweepConfig(disparity_range=(-1.5, 1.5), occlusion="none"))
    assert abs(np.median(r.disparity[6:-6, 6:-6] - 0.6)) < 0.01   # measured −0.0034
    with pytest.raises(LiftDataError, match="3x3"):
        structure_tensor_disparity(lf)
