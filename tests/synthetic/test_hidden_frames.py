"""`lift generate --hide`: frames in which the object is out of sight (the tracker's lost state is
tested on them in tests/method/test_occlusion.py), and the generator's refusals."""

import numpy as np
import pytest

from lift_nb.cli import main
from lift_nb.errors import LiftDataError
from lift_nb.io import LiftSequence
from lift_nb.synthetic import SequenceSpec


def test_a_hidden_frame_is_the_empty_set_with_empty_masks_and_its_true_pose(tmp_path, capsys):
    out = tmp_path / "seq"
    assert main(["generate", "box_diffuse_slide", "--preset", "tiny", "--frames", "4", "--hide", "2",
                 "--out", str(out), "--quiet"]) == 0
    seq = LiftSequence(out)
    shown, hidden, after = seq.load(1), seq.load(2), seq.load(3)
    assert not hidden.masks.any() and shown.masks[2, 2].any() and after.masks[2, 2].any()
    # where the object was, the hidden frame shows the set behind it; far from it, the same set
    inside = shown.masks[2, 2]
    far = ~np.any(shown.masks | after.masks, axis=(0, 1))
    far[:, : far.shape[1] // 2] = False  # the lit side, away from the object's shadow (lights on the left)
    assert np.abs(hidden.images[2, 2][inside] - shown.images[2, 2][inside]).mean() > 0.03
    assert np.abs(hidden.images[2, 2][far] - shown.images[2, 2][far]).mean() < 0.02
    assert seq.obj_to_cam[2][2, 3] > 0.2  # the ground truth still says where it is
    assert seq.metadata["hidden_frames"] == [2]
    assert main(["info", str(out), "--check"]) == 0
    assert "out of sight (masks empty) in frames [2]" in capsys.readouterr().out


@pytest.mark.parametrize("kw, message", [
    ({"hidden": (0,)}, r"--hide: frames 1 \.\.\. 3 can be hidden"),
    ({"hidden": (4,)}, r"--hide: frames 1 \.\.\. 3 can be hidden"),
    ({"size": (30000, 30000)}, r"needs about .* GiB to render \(at most 8 GiB"),
])
def test_the_generator_refuses_what_it_cannot_do(kw, message):
    with pytest.raises(LiftDataError, match=message):
        SequenceSpec.preset("box_diffuse_slide", "tiny", **kw)


@pytest.mark.parametrize("text, frames", [("5-7", (5, 6, 7)), ("2,9", (2, 9)), ("3", (3,))])
def test_frame_lists_parse(text, frames):
    from lift_nb.cli.cmd_generate import parse_frames

    assert parse_frames(text, "--hide") == frames
    with pytest.raises(LiftDataError, match="--hide"):
        parse_frames("7-5", "--hide")
