"""Structure-tensor disparity: sign and magnitude on exact planes, building blocks, bad input, HCI cotton."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.disparity import StructureTensorConfig, estimate_disparity_range, structure_tensor_disparity
from lift_nb.disparity.structure_tensor import (angular_filter_matrix, epi_structure_tensor, fuse_by_confidence,
                                                gaussian_kernel, shear_offsets, shear_views, tensor_orientation)
from lift_nb.errors import LiftDataError
from lift_nb.lightfield import LightField


def _inner(a, m=10):
    return a[m:-m, m:-m]


@pytest.mark.parametrize("d", [-2.3, -0.6, 0.45, 1.7, 3.2])
@pytest.mark.parametrize("views", ["cross", "all"])
def test_plane_sign_and_magnitude(make_plane, d, views):
    lf = make_plane(d)
    r = structure_tensor_disparity(lf, StructureTensorConfig(views=views))
    conf = r.valid(0.9)
    # Away from the border band that the outer views' shifts push outside, the plane is confident.
    margin = int(np.ceil(4 * abs(d))) + 2
    assert conf[margin:-margin, margin:-margin].mean() > 0.9
    err = (r.disparity - d)[conf]
    assert np.sign(np.median(r.disparity[conf])) == np.sign(d)
    assert abs(np.median(err)) < 0.01
    assert np.percentile(np.abs(err), 95) < 0.03


@pytest.mark.parametrize("stripes", ["vertical", "horizontal"])
@pytest.mark.parametrize("d", [-1.4, 0.8])
def test_each_epi_direction_has_the_convention_sign(make_plane, stripes, d):
    """Vertical stripes only have horizontal parallax (t axis), horizontal stripes only vertical (s axis):
    each EPI direction alone must give +d, so a swapped axis or sign in either shows up."""
    lf = make_plane(d, stripes=stripes)
    r = structure_tensor_disparity(lf, StructureTensorConfig(views="cross", disparity_range=(-2, 2)))
    part = r.info["horizontal"] if stripes == "vertical" else r.info["vertical"]
    other = r.info["vertical"] if stripes == "vertical" else r.info["horizontal"]
    m = part.valid(0.9)
    assert m.mean() > 0.3
    assert abs(np.median(part.disparity[m]) - d) < 0.02
    assert np.median(_inner(other.confidence)) < 0.2      # the other direction sees no texture
    assert abs(np.median(r.disparity[r.valid(0.5)]) - d) < 0.02


def test_shear_moves_disparity_by_offset(make_plane_views):
    views = make_plane_views(1.25)
    sheared = shear_views(views, 1.0)
    # After shearing by d0 = 1 the residual disparity is 0.25: compare with an exact plane of d = 0.25.
    exact = make_plane_views(0.25)
    m = 6  # borders replicate
    assert np.abs(sheared[:, :, m:-m, m:-m] - exact[:, :, m:-m, m:-m]).max() < 1e-5  # integer shear: exact


def test_linear_boundary_keeps_angular_slope():
    g = gaussian_kernel(0.75)
    deriv = np.convolve(g, [-0.5, 0.0, 0.5])
    M = angular_filter_matrix(9, deriv, "linear")
    ramp = 0.3 + 0.17 * np.arange(9)
    assert np.allclose(M @ ramp, 0.17, atol=1e-12)      # every row, including the first and last views
    M_mirror = angular_filter_matrix(9, deriv, "renormalise")
    assert abs((M_mirror @ ramp)[0] - 0.17) > 0.01       # the naive boundary does bias the end rows
    W = angular_filter_matrix(9, gaussian_kernel(2.0), "renormalise")
    assert np.allclose(W.sum(axis=1), 1.0) and (W >= 0).all()


def test_tensor_orientation_on_analytic_gradients(rng):
    """Gradients exactly along (g_s, g_a) = (1, d)·f' give slope d and coherence 1."""
    d = rng.uniform(-1, 1, 50)
    fp = rng.uniform(0.1, 2.0, (50, 30))
    g_s, g_a = fp, fp * d[:, None]
    J = np.stack([(g_s ** 2).sum(1), (g_a ** 2).sum(1), (g_s * g_a).sum(1)], axis=-1)
    slope, coh = tensor_orientation(J)
    assert np.allclose(slope, d, atol=1e-5)
    assert np.allclose(coh, 1.0, atol=1e-5)
    # Isotropic gradients: no orientation, coherence 0.
    iso = np.array([[2.0, 2.0, 0.0]])
    assert tensor_orientation(iso)[1][0] < 1e-6
    assert tensor_orientation(np.zeros((1, 3)))[1][0] == 0.0


def test_epi_tensor_of_a_slanted_sinusoid():
    """A single EPI E(a, x) = sin(ω(x + (a − a_c)·d)): the tensor slope must be d."""
    d, w = 0.35, 0.6
    a = np.arange(9)[:, None]
    x = np.arange(80)[None, :]
    E = np.sin(w * (x + (a - 4) * d)).astype(np.float32)      # (A, W)
    stack = E[:, None, :, None]                                # (A, H=1, W, C=1)
    J = epi_structure_tensor(stack, spatial_axis=2, centre=4)[0, 0, 20:60, 0]
    slope, coh = tensor_orientation(J)
    # Discrete derivatives bias the slope by their transfer functions: with Scharr's cross-smoothing
    # the ratio is sin(ωd)·S(ω) / (sin(ω)·S(ωd)), S(θ) = (10 + 6 cos θ)/16 — 0.6 % low here.
    S = lambda th: (10 + 6 * np.cos(th)) / 16
    expected = np.sin(w * d) * S(w) / (np.sin(w) * S(w * d))
    assert np.allclose(slope, expected, atol=6e-4)
    assert abs(expected - d) < 0.01 * d
    assert coh.min() > 0.99


def test_fuse_by_confidence_matches_direct_formula(rng):
    est = rng.normal(0, 1, (7, 6))
    con = rng.uniform(0, 1, (7, 6))
    d, c = fuse_by_confidence(est, con, axis=-1, agreement_scale=None)
    w = con ** 2
    assert np.allclose(d, (w * est).sum(1) / w.sum(1), atol=1e-6)
    assert np.allclose(c, np.sqrt(w.mean(1)), atol=1e-6)
    d2, c2 = fuse_by_confidence(est, con, axis=-1, agreement_scale=0.5)
    spread = (w * (est - d[:, None]) ** 2).sum(1) / w.sum(1)
    assert np.allclose(c2, c * np.exp(-spread / 0.5), atol=1e-5)
    # Agreeing estimates keep their confidence.
    same = np.full((3, 4), 0.7)
    assert np.allclose(fuse_by_confidence(same, np.full((3, 4), 0.8), -1, 0.05)[1], 0.8, atol=1e-6)


def test_shear_offsets_cover_range():
    off = shear_offsets((-1.3, 2.2), 0.5)
    assert off[0] <= -1.0 and off[-1] >= 2.0 and np.allclose(np.diff(off), 0.5)
    assert np.any(np.isclose(off, 0.0))


def test_range_estimate_brackets_the_truth(make_plane):
    for d in (-2.8, 0.3, 4.5):
        lo, hi = estimate_disparity_range(make_plane(d, H=64, W=96))
        assert lo < d < hi and hi - lo < 3.0


def test_flat_texture_has_no_confidence():
    lf = LightField(np.full((9, 9, 40, 50, 3), 0.4, np.float32), np.eye(3), 0.005)
    r = structure_tensor_disparity(lf, StructureTensorConfig(disparity_range=(-1, 1)))
    assert r.confidence.max() == 0.0
    with pytest.raises(LiftDataError, match="no textured region"):
        estimate_disparity_range(lf)
    with pytest.raises(LiftDataError, match="no textured region"):
        structure_tensor_disparity(lf)


def test_bad_config_and_input(make_plane):
    lf = make_plane(0.5)
    with pytest.raises(LiftDataError, match="views"):
        structure_tensor_disparity(lf, StructureTensorConfig(views="ring"))
    with pytest.raises(LiftDataError, match="disparity_range"):
        structure_tensor_disparity(lf, StructureTensorConfig(disparity_range=(2.0, -1.0)))
    bad = LightField(np.where(np.ones((9, 9, 20, 20, 3), bool), np.nan, 0).astype(np.float32), np.eye(3), 0.005)
    with pytest.raises(LiftDataError, match="NaN"):
        structure_tensor_disparity(bad)
    small = LightField(np.zeros((2, 2, 20, 20, 3), np.float32), np.eye(3), 0.005)
    with pytest.raises(LiftDataError, match="3x3 views"):
        structure_tensor_disparity(small)


@pytest.mark.real_data
def test_cotton_badpix_at_half_coverage(cotton_path):
    """HCI cotton (GT disparity in our convention): BadPix(0.07) of the most confident 50 % < 5 %."""
    from lift_nb.disparity import coverage_metrics
    from lift_nb.io import read_hci_scene

    lf = read_hci_scene(cotton_path)
    gt = lf.meta["gt_disparity"]
    r = structure_tensor_disparity(lf, StructureTensorConfig(views="cross", disparity_range=(-1.6, 1.5)))
    half = coverage_metrics(r, gt, coverages=(0.5,))[0]
    assert half["kept"] == pytest.approx(0.5, abs=0.01)
    assert half["badpix"] < 0.05
    assert half["mse_x100"] < 5.0
    # Confidence must rank: the most confident quarter is more accurate than all pixels.
    quarter, full = coverage_metrics(r, gt, coverages=(0.25, 1.0))
    assert quarter["badpix"] < full["badpix"]
