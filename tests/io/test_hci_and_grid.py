import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.io import detect_format, read_grid_folder, read_hci_scene, read_pfm, write_pfm
from lift_nb.io.images import write_rgb


def warp_to_centre(view: np.ndarray, disparity: np.ndarray, ds: int, dt: int) -> np.ndarray:
    """Sample view (s, t) at (x − dt·d, y − ds·d): the centre view if the convention holds."""
    import cv2

    H, W = disparity.shape
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    return cv2.remap(view, xs - dt * disparity, ys - ds * disparity, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


@pytest.mark.real_data
def test_cotton_gt_disparity_warps_subviews_onto_the_centre(cotton_path):
    lf = read_hci_scene(cotton_path)
    assert lf.images.shape == (9, 9, 512, 512, 3)
    d = lf.meta["gt_disparity"]
    c = lf.centre_view()
    m = np.zeros(d.shape, bool)
    m[20:-20, 20:-20] = True  # away from borders where the warp leaves the image
    for s, t in [(4, 8), (0, 4), (8, 8), (0, 0), (2, 7)]:
        ds, dt = s - 4, t - 4
        err_gt = np.abs(warp_to_centre(lf.images[s, t], d, ds, dt) - c)[m].mean()
        err_zero = np.abs(lf.images[s, t] - c)[m].mean()
        err_flipped = np.abs(warp_to_centre(lf.images[s, t], -d, ds, dt) - c)[m].mean()
        # The convention is right when the GT warp explains the parallax far better than no warp,
        # and the opposite sign is worse than no warp at all.
        assert err_gt < 0.5 * err_zero, (s, t, err_gt, err_zero)
        assert err_flipped > err_zero


@pytest.mark.real_data
def test_cotton_disparity_and_depth_agree(cotton_path):
    lf = read_hci_scene(cotton_path)
    d, Z = lf.meta["gt_disparity"], lf.depth
    # d_hci = f·b/Z − offset (sheared rig), offset = f·b/Z0.
    err = np.abs(lf.focal * lf.baseline / Z - lf.meta["disparity_offset"] - d)
    assert np.median(err) < 1e-3 and np.percentile(err, 99) < 1e-2
    assert lf.baseline == pytest.approx(0.025) and lf.focal == pytest.approx(100 / 35 * 512)


@pytest.mark.real_data
def test_backgammon_without_parameters(backgammon_path):
    lf = read_hci_scene(backgammon_path)
    assert np.isnan(lf.baseline) and lf.meta["gt_disparity"].shape == (512, 512)
    assert detect_format(backgammon_path) == "hci"


@pytest.mark.real_data
def test_lytro_grid(lytro_path):
    lf = read_grid_folder(lytro_path)
    assert lf.images.shape == (9, 9, 383, 552, 3)
    assert lf.meta["name"] == "2067" and not lf.meta["calibrated"]
    # The centre view is 2067_05_05.png.
    from lift_nb.io.images import read_rgb

    assert np.array_equal(lf.centre_view(), read_rgb(lytro_path / "2067_05_05.png"))


def test_pfm_round_trip_and_flip(tmp_path):
    img = np.arange(12, dtype=np.float32).reshape(3, 4)
    write_pfm(tmp_path / "a.pfm", img)
    assert np.array_equal(read_pfm(tmp_path / "a.pfm"), img)
    # Stored bottom-up: the first float in the file is the last row's first value.
    raw = (tmp_path / "a.pfm").read_bytes()
    assert np.frombuffer(raw[-48:], "<f4")[0] == img[-1, 0]
    (tmp_path / "b.pfm").write_bytes(b"P6\n1 1\n255\n\0\0\0")
    with pytest.raises(LiftDataError, match="b.pfm.*not a PFM"):
        read_pfm(tmp_path / "b.pfm")


def test_grid_folder_must_be_complete(tmp_path):
    for r in (1, 2):
        for c in (1, 2, 3):
            if (r, c) != (2, 3):
                write_rgb(tmp_path / f"x_{r:02d}_{c:02d}.png", np.zeros((4, 5, 3)))
    with pytest.raises(LiftDataError, match="complete grid"):
        read_grid_folder(tmp_path)
    write_rgb(tmp_path / "x_02_03.png", np.ones((4, 5, 3)))
    lf = read_grid_folder(tmp_path)
    assert lf.images.shape == (2, 3, 4, 5, 3) and lf.images[1, 2].min() == 1.0


def test_hci_folder_with_missing_view(tmp_path):
    for k in range(80):
        write_rgb(tmp_path / f"input_Cam{k:03d}.png", np.zeros((4, 4, 3)))
    with pytest.raises(LiftDataError, match="input_Cam000..080"):
        read_hci_scene(tmp_path)
