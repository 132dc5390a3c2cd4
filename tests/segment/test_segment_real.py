"""lf-grabcut on a real light field (HCI cotton, 9×9, GT disparity), downsized to 128×128 for speed."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.segment import cross_view_consistency, segment_lightfield


@pytest.mark.real_data
def test_automatic_prompt_finds_the_near_object_on_cotton(cotton_path):
    import cv2

    from lift_nb.io import read_hci_scene

    lf = read_hci_scene(cotton_path)
    small = lf.resize(128, 128)
    # Disparity is in pixels per view step, so it shrinks with the image (512 → 128: ×1/4).
    d = cv2.resize(lf.meta["gt_disparity"], (128, 128), interpolation=cv2.INTER_NEAREST) * 0.25
    res = segment_lightfield(small, "lf-grabcut", disparity=d)
    m = res.centre_mask
    assert res.info["seed"] == "auto" and 0.1 < m.mean() < 0.6
    # The statue stands in front of the wall: its pixels are clearly nearer (measured 0.20 vs −0.16).
    assert np.median(d[m]) > np.median(d[~m]) + 0.2
    # The per-view cuts stay where the geometry puts the object (measured 0.994 mean, 0.985 min).
    c = cross_view_consistency(res.masks, d)
    assert c.mean > 0.97 and c.min > 0.95, (c.mean, c.min)
