"""The LiFT tracker recovers a known motion of the procedural box, in every mode."""

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.lift import LiftConfig, LiftTracker
from lift_nb.metrics import add_errors
from lift_nb.procedural import ProceduralScene, procedural_trajectory
from lift_nb.refine import RefineConfig
from lift_nb.splat.config import SplatConfig


@pytest.fixture(scope="module")
def sequence():
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    poses = procedural_trajectory(3, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
    return scene, poses, [scene.render(P) for P in poses]


def _tiny(mode: str, **kw) -> LiftConfig:
    return LiftConfig.preset_config(
        "fast", mode=mode, depth="sensor",
        splat=SplatConfig.preset("fast", n_heldout=0, steps=12, views_per_step=6, max_side=64),
        refine=RefineConfig(steps=6, views_per_step=4), refine_max_side=64, **kw)


def _track(tracker, poses, lfs):
    tracker.init(lfs[0], poses[0])
    est, infos = [poses[0]], []
    for lf in lfs[1:]:
        P, info = tracker.step(lf)
        est.append(P)
        infos.append(info)
    return np.stack(est), infos


@pytest.mark.parametrize("mode", ["icp-only", "full", "no-sh-init", "no-online-training"])
def test_every_mode_tracks_the_procedural_box(sequence, mode):
    scene, poses, lfs = sequence
    est, infos = _track(LiftTracker(_tiny(mode)), poses, lfs)
    V, _ = scene.box_mesh()
    add = add_errors(est, poses, V)
    # Standing still would cost the object's whole motion: ~4 mm translation plus 2.3° per frame.
    still = add_errors(np.repeat(poses[:1], 3, 0), poses, V)
    assert add[0] == 0 and np.all(add[1:] < 0.35 * still[1:]), (mode, add, still)
    for info in infos:
        assert info["registration"]["fitness"] > 0.8
        assert ("refine" in info) == (mode != "icp-only")
        assert set(info["seconds"]) >= {"segment", "points", "register", "total"}


def test_colourless_mode_really_starts_without_colour(sequence):
    from lift_nb.lift import build_frame_model

    _, _, lfs = sequence
    cfg = _tiny("no-sh-init")
    cfg = LiftConfig.preset_config("fast", mode="no-sh-init", depth="sensor",
                                   splat=SplatConfig.preset("fast", n_heldout=0, steps=0))
    g = build_frame_model(lfs[0], cfg).gaussians
    assert float(g.sh.abs().max()) == 0.0
    g_init = build_frame_model(lfs[0], LiftConfig.preset_config(
        "fast", mode="no-online-training", depth="sensor")).gaussians
    assert float(g_init.sh[:, 0].abs().mean()) > 0.05  # the SH fit put colour into DC


def test_config_rejects_unknown_values():
    with pytest.raises(LiftDataError, match="mode"):
        LiftConfig.preset_config("fast", mode="bogus")
    with pytest.raises(LiftDataError, match="unknown LiftConfig fields"):
        LiftConfig.preset_config("fast", colour="red")
    with pytest.raises(LiftDataError, match="preset"):
        LiftConfig.preset_config("slow")


def test_step_before_init_is_an_error(sequence):
    with pytest.raises(LiftDataError, match="before init"):
        LiftTracker(_tiny("icp-only")).step(sequence[2][0])
