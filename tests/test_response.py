"""The views' black levels (lift_nb.response): estimated where the image is flat, removed once per
frame, the centre view untouched."""

from dataclasses import replace

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.response import ResponseConfig, align_view_response, estimate_black_levels
from lift_nb.testing import small_procedural_lightfield

S = T = 5
PLAIN = ResponseConfig(detrend=False)  # the bare estimator (the trend removal has its own test)


@pytest.fixture(scope="module")
def lf():
    return small_procedural_lightfield((96, 72), (S, T))


def _offsets(seed: int, sigma: float = 0.01) -> np.ndarray:
    """(S, T, 3) per-view offsets, equal over the channels (a black level), 0 at the centre."""
    b = np.random.default_rng(seed).normal(0.0, sigma, (S, T, 1)).repeat(3, -1).astype(np.float32)
    b[S // 2, T // 2] = 0.0
    return b


def _with(lf, b):
    return replace(lf, images=lf.images + b[:, :, None, None, :])


@pytest.mark.parametrize("seed", [0, 1])
def test_added_offsets_come_back_exactly(lf, seed):
    # a constant changes no gradient, so the flat pixels are the same ones and the medians move by it
    # (up to the few pixels that cross the saturation limits)
    b = _offsets(seed)
    base, _ = estimate_black_levels(lf.images, PLAIN)
    est, info = estimate_black_levels(_with(lf, b).images, PLAIN)
    assert np.abs(est - base - b).max() < 1e-3
    assert np.all(est[S // 2, T // 2] == 0) and info["flat_pixels"][S // 2, T // 2] == 0


def test_clean_views_get_offsets_well_below_a_black_level(lf):
    # an ideal render has no black levels: what the estimator still finds is parallax over smooth
    # shading; it must stay well below the σ = 0.01 the next tests remove, and the trend removal,
    # which takes out the part of that bias linear in the view's offset, must lower it
    plain, _ = estimate_black_levels(lf.images, PLAIN)
    detrended, _ = estimate_black_levels(lf.images, ResponseConfig(detrend=True))
    rms = [np.sqrt(np.mean(b ** 2)) for b in (plain, detrended)]
    assert rms[0] < 0.5 * 0.01 * np.sqrt((S * T - 1) / (S * T)) and rms[1] < rms[0]


def test_alignment_removes_the_offsets_and_keeps_the_centre(lf):
    b = _offsets(2)
    out = align_view_response(_with(lf, b), PLAIN)
    np.testing.assert_array_equal(out.images[S // 2, T // 2], lf.images[S // 2, T // 2])
    left = (out.images - lf.images).mean(axis=(2, 3))  # (S, T, 3) what is left of each view's offset
    assert np.sqrt(np.mean(left ** 2)) < 0.5 * np.sqrt(np.mean(b ** 2))
    np.testing.assert_allclose(np.asarray(out.meta["black_levels"]), b - left, atol=1e-5)


def test_alignment_brings_the_plane_sweep_back(lf):
    from lift_nb.disparity.plane_sweep import PlaneSweepConfig, plane_sweep_disparity

    cfg = PlaneSweepConfig(disparity_range=(-3.0, 3.0))
    clean = plane_sweep_disparity(lf, cfg).disparity
    shifted = _with(lf, _offsets(0))
    m = lf.masks[S // 2, T // 2]
    err_raw = np.abs(plane_sweep_disparity(shifted, cfg).disparity - clean)[m].mean()
    err_aligned = np.abs(plane_sweep_disparity(align_view_response(shifted, PLAIN), cfg).disparity - clean)[m].mean()
    assert err_aligned < 0.6 * err_raw


def test_off_and_already_aligned_light_fields_come_back_as_they_are(lf):
    assert align_view_response(lf, ResponseConfig(black_level="off")) is lf
    once = align_view_response(_with(lf, _offsets(3)))
    assert align_view_response(once) is once
    single = replace(lf, images=lf.images[:1, :1], poses=lf.poses[:1, :1], masks=lf.masks[:1, :1])
    assert align_view_response(single) is single


def test_frame_context_aligns_once_and_the_paper_preset_does_not(lf):
    from lift_nb.method import build_config
    from lift_nb.method.pipeline import FrameContext

    shifted = _with(lf, _offsets(4))
    ctx = FrameContext(shifted, build_config("fast").resolved())
    assert "black_levels" in ctx.lf.meta and "black_levels" not in shifted.meta
    assert FrameContext(ctx.lf, build_config("fast").resolved()).lf is ctx.lf
    assert FrameContext(shifted, build_config("paper").resolved()).lf is shifted


def test_detrend_removes_a_trend_over_the_grid_and_keeps_random_offsets(lf):
    ds, dt = np.meshgrid(np.arange(S) - S // 2, np.arange(T) - T // 2, indexing="ij")
    trend = (0.004 * ds + 0.002 * dt)[..., None].repeat(3, -1).astype(np.float32)
    plain, _ = estimate_black_levels(_with(lf, trend).images, PLAIN)
    plain_base, _ = estimate_black_levels(lf.images, PLAIN)
    flat, _ = estimate_black_levels(_with(lf, trend).images, ResponseConfig(detrend=True))
    base, _ = estimate_black_levels(lf.images, ResponseConfig(detrend=True))
    assert np.abs(plain - plain_base - trend).max() < 1e-3  # without it the trend is taken for black levels ...
    assert np.abs(flat - base).max() < 1e-3  # ... with it the trend is gone, the rest as before
    b = _offsets(5)
    kept, _ = estimate_black_levels(_with(lf, b).images, ResponseConfig(detrend=True))
    # random offsets lose exactly their own least-squares slopes over the non-centre views
    off_centre = np.ones((S, T), bool)
    off_centre[S // 2, T // 2] = False
    A = np.stack([np.ones(S * T), ds.ravel(), dt.ravel()], 1)[off_centre.ravel()]
    coef = np.linalg.lstsq(A, b[..., 0][off_centre], rcond=None)[0]
    expected = np.where(off_centre, b[..., 0] - coef[1] * ds - coef[2] * dt, 0.0)
    np.testing.assert_allclose((kept - base)[..., 0], expected, atol=1e-3)


def test_bad_input_is_named():
    with pytest.raises(LiftDataError, match="views must have shape"):
        estimate_black_levels(np.zeros((5, 5, 8, 8), np.float32))
    with pytest.raises(LiftDataError, match="response.black_level"):
        ResponseConfig(black_level="sometimes").check()
    with pytest.raises(LiftDataError, match="flat_share"):
        ResponseConfig(flat_share=0.0).check()
