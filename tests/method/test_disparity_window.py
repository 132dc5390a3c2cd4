"""The disparity window (tracking.disparity_window): the light-field disparity searched only where the
tracker expects the object, and searched again over the whole range when the object is not there."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lift_nb.io import LiftSequence
from lift_nb.method import FrameContext, build_config, frame_points
from lift_nb.method.pipeline import WINDOW_EDGE_SHARE, disparity_window
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq") / "box"
    write_procedural_sequence(root, 1, ProceduralScene(size=(128, 96), views=(5, 5)),
                              procedural_trajectory(1, step_t=(0.0, 0.0, 0.0), step_rotvec=(0.0, 0.0, 0.0)))
    return LiftSequence(root)[0]


def _points(lf, window=None):
    cfg = build_config(overrides={"points.source": "lightfield"}).resolved()
    ctx = FrameContext(lf, cfg, cache={} if window is None else {"disparity_window": window})
    return frame_points(ctx)


def test_window_is_the_disparity_of_the_depths(frame):
    """d = f·b / z − offset at both ends, a quarter pixel of padding; unusable depths give None."""
    fb = frame.focal * frame.baseline
    lo, hi = disparity_window(frame, (0.4, 0.6))
    assert lo == pytest.approx(fb / 0.6 - 0.25) and hi == pytest.approx(fb / 0.4 + 0.25)
    for bad in [(0.0, 0.5), (0.6, 0.4), (np.nan, 0.5), (-0.1, 0.5)]:
        assert disparity_window(frame, bad) is None


def test_a_window_around_the_object_gives_the_same_surface(frame):
    """Searching only the object's depths (± a few cm) finds the same surface as the whole range: the
    window is used (not missed) and the cloud's depths agree to a fraction of the depth step."""
    whole, info_whole = _points(frame)
    z = whole.points[:, 2]
    window = disparity_window(frame, (float(z.min()) - 0.03, float(z.max()) + 0.03))
    cloud, info = _points(frame, window)
    assert "window" not in info_whole
    assert info["window"]["edge_share"] <= WINDOW_EDGE_SHARE and not info["window"].get("missed")
    # one pixel of disparity at the object is this much depth; the two searches differ by far less
    depth_step = float(np.median(z)) ** 2 / (frame.focal * frame.baseline)
    assert abs(np.median(cloud.points[:, 2]) - np.median(z)) < 0.1 * depth_step
    assert abs(len(cloud) - len(whole)) <= 0.05 * len(whole)


def test_a_window_that_misses_the_object_falls_back_to_the_whole_range(frame):
    """A window at twice the object's depth clips every estimate to its edge: the frame is searched
    again over the whole range, and the cloud is the whole-range cloud exactly."""
    whole, _ = _points(frame)
    z = float(np.median(whole.points[:, 2]))
    cloud, info = _points(frame, disparity_window(frame, (1.9 * z, 2.1 * z)))
    assert info["window"]["missed"] and info["window"]["edge_share"] > WINDOW_EDGE_SHARE
    np.testing.assert_array_equal(cloud.points, whole.points)


def test_the_unused_structure_tensor_is_skipped_and_the_cloud_is_the_same(frame):
    """With the plane sweep taken as it is (fusion scale "none", on_bad_fit "fallback") D_s feeds
    nothing: skipping it leaves the cloud bit for bit as it was with it computed for the report."""
    from lift_nb.disparity import object_point_cloud

    cfg = build_config(overrides={"points.source": "lightfield"}).resolved().points.lightfield
    skipped = object_point_cloud(frame, None, cfg)
    reported = object_point_cloud(frame, None, replace(cfg, sparse_report=True))
    assert skipped.info["sparse"] is None and reported.info["sparse"] is not None
    assert skipped.fit.method == "none (unchecked)" and skipped.fit.n_points == 0 and not skipped.flags
    assert reported.fit.method == "none" and reported.fit.n_points > 0
    np.testing.assert_array_equal(skipped.points, reported.points)
    np.testing.assert_array_equal(skipped.cloud.colors, reported.cloud.colors)
    # a fit that uses D_s (β for a prior in disparity, the paper's affine one) still computes it
    for scale in ("offset", "affine"):
        used = object_point_cloud(frame, None, replace(cfg, fusion=replace(cfg.fusion, scale=scale)))
        assert used.info["sparse"] is not None and used.fit.n_points > 0
