"""The reflection depth band (lift_nb.disparity.reflection_depth_band): a mirror's points, which lie at
the virtual depth of what it reflects, are cut; a matte object's points are all kept."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lift_nb.disparity import PointCloudConfig, mesh_surface_distance, object_point_cloud, reflection_depth_band
from lift_nb.errors import LiftDataError
from lift_nb.io import LiftSequence
from lift_nb.io.mesh import read_mesh
from lift_nb.synthetic import SequenceSpec, generate_sequence

FOCAL = 600.0


def _sphere_front(rng, n=2000, radius=0.05, z=0.5):
    """Points on the camera-facing half of a sphere of `radius` centred at depth z + radius, and the
    centre-view mask they cover (a disk)."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v[:, 2] = -np.abs(v[:, 2])
    P = v * radius + [0.0, 0.0, z + radius]
    H = W = 240
    yy, xx = np.mgrid[0:H, 0:W]
    r_px = FOCAL * radius / (z + radius)
    mask = (xx - W / 2) ** 2 + (yy - H / 2) ** 2 <= r_px ** 2
    return P, mask


def test_virtual_depth_points_are_cut_and_the_surface_kept(rng):
    surface, mask = _sphere_front(rng)
    # a mirror shows the room at its virtual depth behind the surface: 0.3-1 m behind the sphere
    lateral = rng.uniform(-0.04, 0.04, (800, 2))
    virtual = np.column_stack([lateral, 0.5 + rng.uniform(0.3, 1.0, 800)])
    keep, rep = reflection_depth_band(np.vstack([surface, virtual]), mask, FOCAL, band=0.75)
    assert keep[:2000].all()
    assert not keep[2000:].any()
    assert rep["kept"] == 2000 and not rep["floor_reached"]
    # the extent is the disk's diameter at the median depth (not the metric diameter, 0.1 m, exactly)
    assert rep["extent_m"] == pytest.approx(0.1, rel=0.1)


def test_a_matte_object_keeps_every_point(rng):
    surface, mask = _sphere_front(rng)
    keep, rep = reflection_depth_band(surface, mask, FOCAL, band=0.75)
    assert keep.all() and rep["kept"] == len(surface)


def test_band_zero_is_off_and_the_floor_keeps_the_front_most(rng):
    surface, mask = _sphere_front(rng, n=300)
    behind = np.column_stack([rng.uniform(-0.04, 0.04, (700, 2)), rng.uniform(0.9, 1.5, 700)])
    P = np.vstack([surface, behind])
    assert reflection_depth_band(P, mask, FOCAL, band=0.0)[0].all()
    keep, rep = reflection_depth_band(P, mask, FOCAL, band=0.75, min_keep_fraction=0.5)
    assert rep["floor_reached"] and keep.sum() == 500
    assert keep[:300].all()                               # the surface is the front-most half
    assert np.max(P[keep, 2]) <= np.min(P[~keep, 2])


def test_bad_input_is_refused(rng):
    surface, mask = _sphere_front(rng, n=50)
    with pytest.raises(LiftDataError, match="non-empty mask"):
        reflection_depth_band(surface, np.zeros_like(mask), FOCAL, band=0.75)
    with pytest.raises(LiftDataError, match="depth_band"):
        PointCloudConfig(depth_band=-1.0).check()


@pytest.fixture(scope="module")
def box_pair(tmp_path_factory):
    """Frame 0 of box_diffuse_slide and box_shiny_slide at 160x120 on a 5x5 rig (20 mm across)."""
    root = tmp_path_factory.mktemp("band")
    out = {}
    for name in ("box_diffuse_slide", "box_shiny_slide"):
        generate_sequence(SequenceSpec(name, size=(160, 120), frames=1, views=(5, 5), seed=3, baseline=0.005),
                          root / name)
        out[name] = LiftSequence(root / name)
    return out


def _cloud_distances_mm(seq, band):
    cfg = replace(PointCloudConfig(on_bad_fit="fallback"), depth_band=band)
    res = object_point_cloud(seq[0], None, cfg)
    V, F = read_mesh(seq.mesh_path)
    return 1000 * mesh_surface_distance(res.points.astype(np.float64), V, F, seq.obj_to_cam[0])


def test_rendered_mirror_reflections_are_cut_and_matte_unchanged(box_pair):
    shiny_off, shiny_on = (_cloud_distances_mm(box_pair["box_shiny_slide"], b) for b in (0.0, 0.75))
    # the shiny box's reflections: without the band a fifth of its points lie more than 30 mm off the
    # mesh (measured 19 %), with it none (measured 0 %); the surface points (within 3 mm) are kept
    # (measured 96 %). The diffuse twin keeps 99.5 % of its points.
    assert np.mean(shiny_off > 30) > 0.1
    assert np.mean(shiny_on > 30) < 0.01
    assert np.sum(shiny_on < 3) >= 0.9 * np.sum(shiny_off < 3)
    diffuse_off, diffuse_on = (_cloud_distances_mm(box_pair["box_diffuse_slide"], b) for b in (0.0, 0.75))
    assert len(diffuse_on) >= 0.99 * len(diffuse_off)
