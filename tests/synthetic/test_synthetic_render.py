"""Pieces of the renderer and the sensor against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.lightfield import ideal_rig_poses
from lift_nb.synthetic.environment import Room
from lift_nb.synthetic.generate import (CAMERA_POSITION, CAMERA_TARGET, SequenceSpec, intrinsics, look_at,
                                        trajectory)
from lift_nb.synthetic.materials import ggx_d, smith_visibility
from lift_nb.synthetic.objects import make_object, make_set
from lift_nb.synthetic.render import LightFieldRenderer, RenderConfig, to_display
from lift_nb.synthetic.sensor import SensorConfig, StereoSensor


@pytest.fixture(scope="module")
def scene():
    size = (96, 72)
    obj = make_object("box", "diffuse", np.random.default_rng(5))
    pose = trajectory(SequenceSpec("box_diffuse_slide", size=size), *obj.mesh.bounds(), obj.mesh.vertices)[3]
    return size, make_set(np.random.default_rng([0, 1])), obj, pose


@pytest.mark.parametrize("lit", [False, True])
def test_reusing_the_empty_set_equals_a_full_render(scene, lit):
    """Per frame only the pixels the object can change are re-rendered; a full render of every pixel
    gives the same light field (exactly without shadows and AO; with them, up to the sampling of the
    few points the centre view does not see)."""
    size, set_surfaces, obj, pose = scene
    cfg = RenderConfig(noise_std=0.0) if lit else RenderConfig(noise_std=0.0, shadow_samples=0, ao_samples=0)
    r = LightFieldRenderer(set_surfaces, Room(), look_at(CAMERA_POSITION, CAMERA_TARGET), intrinsics(size), size,
                           ideal_rig_poses(3, 3, 0.02), cfg, seed=0)
    fast = r.render(obj, pose, 3)
    full = r.render(obj, pose, 3, full=True)
    assert fast.stats["rerendered_fraction"] < 0.8
    assert np.array_equal(fast.masks, full.masks) and np.array_equal(fast.depth_gt, full.depth_gt)
    d = np.abs(fast.images - full.images)
    if lit:
        assert d.max() < 0.15 and np.quantile(d, 0.999) < 0.03
    else:
        assert d.max() == 0.0
    # And the object changed the image where it is (the re-use is not just returning the empty set).
    bg = to_display(r.background()[1][1].radiance.reshape(size[1], size[0], 3), cfg, np.random.default_rng(0))
    m = fast.masks[1, 1]
    assert m.sum() > 500 and np.abs(fast.images[1, 1] - bg)[m].mean() > 0.05


def test_ggx_distribution_is_normalised():
    """∫ D(h) (n·h) dω_h = 1 over the hemisphere, for any roughness (numerical quadrature)."""
    theta = np.linspace(0, np.pi / 2, 20001)
    for alpha in (0.05, 0.2, 0.5, 1.0):
        c = np.cos(theta)
        integrand = ggx_d(c, np.full_like(c, alpha)) * c * np.sin(theta) * 2 * np.pi
        assert np.trapezoid(integrand, theta) == pytest.approx(1.0, abs=2e-3)
    # The visibility term already holds 1 / (4 n·l n·v): at α → 0 and normal incidence it is 1/4.
    assert smith_visibility(np.array([1.0]), np.array([1.0]), np.array([1e-4]))[0] == pytest.approx(0.25, rel=1e-3)


def test_sensor_reprojection_of_a_constant_disparity():
    """A constant disparity d in the left infrared camera is a plane at Z = f·B/d in front of it;
    re-projected into a subview whose camera coincides with it, the depth is that Z everywhere the
    plane is seen (and holes only at the invalid left band)."""
    K = intrinsics((80, 60))
    cfg = SensorConfig(position=(0.0, 0.0, 0.0), aim_depth=1.0, fov_scale=1.0, focal_scale=1.0)
    sen = StereoSensor(K, (80, 60), cfg)
    assert np.allclose(sen.left, np.eye(4))
    f = sen.K_ir[0, 0]
    disp = np.full((60, 80), 10.0, np.float32)
    disp[:, :5] = -1  # invalid, as SGBM leaves its left band
    z = sen.depth_in_centre_view(disp)
    expect = f * cfg.baseline / 10.0
    assert np.allclose(z[:, 6:], expect, rtol=1e-6)
    assert np.all(z[:, :4] == 0)
    # Out of the valid range → missing.
    far = sen.depth_in_centre_view(np.full((60, 80), 0.6, np.float32))
    assert np.all(far == 0)
