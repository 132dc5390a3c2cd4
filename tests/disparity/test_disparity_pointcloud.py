"""Object point cloud: unprojection, outlier removal, the procedural box mesh, sheared rigs, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lift_nb.disparity import (DisparityResult, PointCloudConfig, StructureTensorConfig, box_surface_distance,
                               disparity_to_depth, object_point_cloud, remove_outliers, sensor_disparity,
                               structure_tensor_disparity, unproject)
from lift_nb.disparity.structure_tensor import shear_views
from lift_nb.disparity.fusion import FusionConfig
from lift_nb.errors import LiftDataError
from lift_nb.lightfield import LightField
from lift_nb.synthetic.procedural import default_pose


def test_unproject_matches_per_point_solve(rng):
    K = np.array([[520.0, 1.5, 319.2], [0, 515.0, 241.7], [0, 0, 1]])
    px = rng.uniform(0, 640, (50, 2))
    Z = rng.uniform(0.2, 2.0, 50)
    P = unproject(px, Z, K)
    for (u, v), z, X in zip(px, Z, P):
        # Independent: X is the point on the ray with depth z whose projection is (u, v).
        assert X[2] == pytest.approx(z)
        proj = K @ X
        assert proj[:2] / proj[2] == pytest.approx([u, v], abs=1e-9)


def test_disparity_to_depth_with_offset():
    d = np.array([1.0, 0.0, -0.5, np.nan, -2.0])
    Z = disparity_to_depth(d, 100.0, 0.01, offset=1.0)
    assert Z[0] == pytest.approx(0.5) and Z[1] == pytest.approx(1.0) and Z[2] == pytest.approx(2.0)
    assert np.isnan(Z[3]) and np.isnan(Z[4])


def test_outlier_removal_removes_planted_points(rng):
    plane = np.column_stack([rng.uniform(-0.05, 0.05, (1000, 2)), 0.5 + rng.normal(0, 5e-4, 1000)])
    far = np.column_stack([rng.uniform(-0.05, 0.05, (20, 2)), rng.uniform(0.9, 1.5, 20)])
    keep, rep = remove_outliers(np.vstack([plane, far]))
    assert not keep[1000:].any()
    assert keep[:1000].mean() > 0.95
    assert rep["input"] == 1020 and not rep["floor_reached"]


def test_outlier_removal_floor_cannot_empty_a_cloud(rng):
    tight = np.column_stack([rng.uniform(-0.05, 0.05, (700, 2)), 0.5 + rng.normal(0, 1e-4, 700)])
    spread = np.column_stack([rng.uniform(-0.05, 0.05, (300, 2)), rng.uniform(0.2, 0.8, 300)])
    keep, rep = remove_outliers(np.vstack([tight, spread]), min_keep_fraction=0.9)
    assert rep["floor_reached"]
    assert rep["after_depth"] == 900                     # ceil(0.9·1000): the 900 nearest the median depth
    assert keep.sum() >= 0.9 * 0.9 * 1000
    assert keep[:700].all()                               # the good core always survives


@pytest.fixture(scope="module")
def box_maps(procedural_lf):
    """D_s of the procedural box light field, computed once for the tests below."""
    scene, lf = procedural_lf
    return structure_tensor_disparity(lf)


def _mesh_errors_mm(result, scene):
    return box_surface_distance(result.points, default_pose(), scene.box_size) * 1000


def test_cloud_lies_on_the_box_mesh(procedural_lf):
    scene, lf = procedural_lf
    r = object_point_cloud(lf)
    assert r.ok and r.flags == [] and len(r) > 0.8 * lf.centre_mask().sum()
    err = _mesh_errors_mm(r, scene)
    assert np.median(err) < 2.0 and np.percentile(err, 90) < 5.0
    assert 0.95 < r.alpha < 1.05 and abs(r.beta) < 0.1      # plane sweep and structure tensor share units
    assert r.inlier_share > 0.9 and r.residual < 0.05
    x, y = r.pixels.T
    assert lf.centre_mask()[y, x].all()
    assert np.allclose(r.colors, lf.centre_view()[y, x])
    assert r.points.dtype == np.float32 and r.points.shape == (len(r), 3)
    # Unprojection consistency: the points re-project to their pixels.
    proj = r.points.astype(np.float64) @ lf.K.T
    assert np.allclose(proj[:, :2] / proj[:, 2:], r.pixels, atol=1e-3)


def test_cloud_with_sensor_prior(procedural_lf, box_maps):
    scene, lf = procedural_lf
    r = object_point_cloud(lf, config=PointCloudConfig(prior="sensor"), sparse=box_maps)
    err = _mesh_errors_mm(r, scene)
    assert np.median(err) < 1.0
    assert abs(r.alpha - 1.0) < 0.03 and abs(r.beta) < 0.05    # exact depth: the fit is nearly the identity


def test_sheared_rig_uses_the_offset(procedural_lf):
    """Shear the box light field by 1 px/view (as HCI's rig is sheared): image disparities drop by 1 and
    meta['disparity_offset'] = 1 must restore the same metric cloud."""
    scene, lf = procedural_lf
    sheared = LightField(shear_views(lf.images, 1.0), lf.K, lf.baseline, lf.poses, lf.masks, lf.depth,
                         {"disparity_offset": 1.0})
    cfg = PointCloudConfig(prior="sensor", sparse=StructureTensorConfig(views="cross"))
    r = object_point_cloud(sheared, lf.centre_mask(), config=cfg)
    assert np.median(r.disparity) < 1.0                 # image-space: the unsheared box has d ≈ 1.6–2.0
    assert np.median(_mesh_errors_mm(r, scene)) < 1.0
    no_offset = replace(sheared, meta={})
    r_wrong = object_point_cloud(no_offset, lf.centre_mask(), config=replace(cfg, on_bad_fit="flag"))
    assert not r_wrong.ok or np.median(_mesh_errors_mm(r_wrong, scene)) > 50


def test_box_prompt_and_mask_stack(procedural_lf, box_maps):
    scene, lf = procedural_lf
    ys, xs = np.nonzero(lf.centre_mask())
    kw = dict(config=PointCloudConfig(prior="sensor"), sparse=box_maps, dense=sensor_disparity(lf))
    r = object_point_cloud(lf, (xs.min(), ys.min(), xs.max(), ys.max()), **kw)
    assert r.pixels[:, 0].min() >= xs.min() and r.pixels[:, 1].max() <= ys.max()
    r4 = object_point_cloud(lf, lf.masks, **kw)
    assert len(r4) == len(object_point_cloud(lf, lf.centre_mask(), **kw))


def test_bad_masks_and_prompts(procedural_lf, box_maps):
    scene, lf = procedural_lf
    kw = dict(sparse=box_maps, dense=sensor_disparity(lf))
    with pytest.raises(LiftDataError, match="empty"):
        object_point_cloud(lf, np.zeros((lf.H, lf.W), bool), **kw)
    with pytest.raises(LiftDataError, match="covers 100.0 %"):
        object_point_cloud(lf, np.ones((lf.H, lf.W), bool), **kw)
    with pytest.raises(LiftDataError, match="outside the 96x72 image"):
        object_point_cloud(lf, (200, 10, 260, 40), **kw)
    with pytest.raises(LiftDataError, match="must have shape"):
        object_point_cloud(lf, np.ones((10, 10), bool), **kw)
    with pytest.raises(LiftDataError, match="no object mask"):
        object_point_cloud(replace(lf, masks=None), None, **kw)


def test_flat_texture_is_reported(procedural_lf):
    _, lf = procedural_lf
    flat = replace(lf, images=np.full_like(lf.images, 0.5))
    with pytest.raises(LiftDataError, match="no textured region"):
        object_point_cloud(flat, lf.centre_mask())
    cfg = PointCloudConfig(sparse=StructureTensorConfig(disparity_range=(0.5, 2.5), views="cross"), prior="sensor")
    with pytest.raises(LiftDataError, match="too flat"):
        object_point_cloud(flat, lf.centre_mask(), cfg)


def test_missing_sensor_depth(procedural_lf, box_maps):
    _, lf = procedural_lf
    with pytest.raises(LiftDataError, match="valid pixels"):
        object_point_cloud(replace(lf, depth=np.zeros_like(lf.depth)), config=PointCloudConfig(prior="sensor"),
                           sparse=box_maps)
    holes = lf.depth.copy()
    m = lf.centre_mask()
    ys, xs = np.nonzero(m)
    holes[ys[::3], xs[::3]] = np.nan                      # a third of the object has no depth
    r = object_point_cloud(replace(lf, depth=holes), config=PointCloudConfig(prior="sensor"), sparse=box_maps)
    assert np.isfinite(r.points).all() and r.info["invalid_depth"] > 0
    assert not np.isin(np.ravel_multi_index((ys[::3], xs[::3]), m.shape),
                       np.ravel_multi_index((r.pixels[:, 1], r.pixels[:, 0]), m.shape)).any()


def test_fit_with_too_few_inliers(procedural_lf, box_maps, rng):
    _, lf = procedural_lf
    junk = DisparityResult(rng.uniform(0, 3, (lf.H, lf.W)).astype(np.float32), np.ones((lf.H, lf.W), np.float32))
    # Junk matches the light field only through β on the flat background: flagged as uncorrelated.
    affine = PointCloudConfig(fusion=FusionConfig(scale="affine"))
    with pytest.raises(LiftDataError, match="does not follow the light-field disparity"):
        object_point_cloud(lf, config=affine, sparse=box_maps, dense=junk)
    r = object_point_cloud(lf, config=replace(affine, on_bad_fit="flag"), sparse=box_maps, dense=junk)
    assert len(r) == 0 and not r.ok and "uncorrelated_prior" in r.flags
    # taken as a prior in disparity units (the default plane sweep: α = 1), junk has too few inliers
    with pytest.raises(LiftDataError, match="agree with the affine model"):
        object_point_cloud(lf, sparse=box_maps, dense=junk)
    # A prior that is right on only 40 % of the pixels: too few inliers.
    good = sensor_disparity(lf)
    wrong = rng.random(good.shape) < 0.6
    bent = np.where(wrong, good.disparity + rng.choice([-1, 1], good.shape) * rng.uniform(0.3, 1.0, good.shape),
                    good.disparity)
    half = DisparityResult(bent.astype(np.float32), good.confidence)
    with pytest.raises(LiftDataError, match="disparity fusion failed"):
        object_point_cloud(lf, sparse=box_maps, dense=half)
    r3 = object_point_cloud(lf, config=PointCloudConfig(on_bad_fit="flag"), sparse=box_maps, dense=half)
    assert len(r3) == 0 and {"low_inlier_share", "uncorrelated_prior"} & set(r3.flags)


def test_fallback_after_a_failed_fit(procedural_lf, box_maps, rng):
    """on_bad_fit="fallback": a prior in disparity units is used as it is; a relative prior gives way
    to the confident D_s pixels. Either way the cloud's depths are f·b/d of the map it came from."""
    _, lf = procedural_lf
    good = sensor_disparity(lf)
    wrong = rng.random(good.shape) < 0.6  # fails the fit (too few inliers) but is right on 40 %
    bent = np.where(wrong, good.disparity + rng.choice([-1, 1], good.shape) * rng.uniform(0.3, 1.0, good.shape),
                    good.disparity).astype(np.float32)
    half = DisparityResult(bent, good.confidence)
    cfg = PointCloudConfig(prior="sensor", on_bad_fit="fallback", depth_mad_k=1e9, sor_std_ratio=1e9,
                           fusion=FusionConfig(scale="affine"))
    r = object_point_cloud(lf, config=cfg, sparse=box_maps, dense=half)
    assert not r.fit.ok and "fit_fallback_prior_as_is" in r.flags and len(r) > 0
    d_used = bent[r.pixels[:, 1], r.pixels[:, 0]]
    np.testing.assert_allclose(r.depth, lf.focal * lf.baseline / d_used, rtol=1e-5)
    assert "disparity fusion failed" in r.info["fallback_reason"]
    # the default for a prior in disparity units (α = 1, β alone): no switch to a fallback, the
    # robust β is kept (near 0: the bent pixels are off both ways), flags still saying why
    r1 = object_point_cloud(lf, config=replace(cfg, fusion=FusionConfig()), sparse=box_maps, dense=half)
    assert r1.fit.method == "offset" and "low_inlier_share" in r1.flags and abs(r1.fit.beta) < 0.05
    assert not any(f.startswith("fit_fallback") for f in r1.flags) and len(r1) > 0
    np.testing.assert_allclose(r1.depth, lf.focal * lf.baseline / (bent[r1.pixels[:, 1], r1.pixels[:, 0]]
                                                                    + np.float32(r1.fit.beta)), rtol=1e-5)

    rel = replace(cfg, prior="depth-anything")  # a relative prior cannot be used as it is
    r2 = object_point_cloud(lf, config=rel, sparse=box_maps, dense=half)
    assert "fit_fallback_sparse_only" in r2.flags and len(r2) > 0
    conf = box_maps.confidence[r2.pixels[:, 1], r2.pixels[:, 0]]
    assert conf.min() >= rel.fusion.min_confidence
    np.testing.assert_allclose(r2.depth, lf.focal * lf.baseline / box_maps.disparity[r2.pixels[:, 1], r2.pixels[:, 0]],
                               rtol=1e-5)
    with pytest.raises(LiftDataError, match="on_bad_fit"):
        object_point_cloud(lf, config=replace(cfg, on_bad_fit="ignore"), sparse=box_maps, dense=half)
