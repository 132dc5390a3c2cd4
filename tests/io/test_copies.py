"""A sequence copied without its ground truth reads as a real capture."""

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.io import LiftSequence
from lift_nb.io.copies import strip_ground_truth
from lift_nb.synthetic.procedural import ProceduralScene, write_procedural_sequence


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return write_procedural_sequence(tmp_path_factory.mktemp("copies") / "seq", 2,
                                     ProceduralScene(size=(32, 24), views=(3, 3)))


def test_copy_without_masks_keeps_images_and_poses(seq, tmp_path):
    out = strip_ground_truth(seq, tmp_path / "bare")
    full, bare = LiftSequence(seq), LiftSequence(out)
    assert not list(out.rglob("masks"))
    assert bare[0].masks is None and full[0].masks is not None
    np.testing.assert_array_equal(bare[1].images, full[1].images)
    np.testing.assert_array_equal(bare.obj_to_cam, full.obj_to_cam)
    assert strip_ground_truth(seq, out) == out  # reused


def test_copy_without_poses_and_bad_input(seq, tmp_path):
    out = strip_ground_truth(seq, tmp_path / "noposes", poses=False)
    assert LiftSequence(out).obj_to_cam is None and not (out / "object_poses").exists()
    with pytest.raises(LiftDataError, match="metadata.json"):
        strip_ground_truth(tmp_path, tmp_path / "x")
    with pytest.raises(LiftDataError, match="another folder"):
        strip_ground_truth(seq, seq)
