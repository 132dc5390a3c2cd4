"""`--method lift` behind the shared run loop: result files, resume, options."""

import json

import numpy as np
import pytest

from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence
from lift_nb.harness.registry import available_methods, default_method
from lift_nb.harness.run import track_sequence

TINY = {"points.source": "sensor", "gaussians.train.steps": 10, "refine.steps": 4, "gaussians.init.max_gaussians": 600}


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    root = tmp_path_factory.mktemp("liftrun") / "seq"
    write_procedural_sequence(root, 3, ProceduralScene(size=(64, 48), views=(5, 5), fov_deg=26),
                              procedural_trajectory(3, step_t=(0.003, 0.0, 0.0), step_rotvec=(0.0, 0.03, 0.0)))
    return root


def test_lift_is_registered_and_the_default():
    assert "lift" in available_methods() and default_method() == "lift"


def test_track_writes_results_and_resumes(seq, tmp_path):
    out = tmp_path / "run"
    first = track_sequence(seq, out, "lift", TINY, max_frames=2)
    assert first.computed == 2 and not first.complete
    lines = (out / "frames.jsonl").read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[1])["info"]["registration"]["fitness"] > 0.5
    second = track_sequence(seq, out, "lift", TINY)
    assert second.computed == 1 and second.complete  # frames 0 and 1 were not recomputed
    assert (out / "poses.npy").is_file() and (out / "results_bop.csv").is_file()
    m = json.loads((out / "metrics.json").read_text())
    assert m["frames"] == 3 and m["method"] == "lift" and m["ADDS_AUC"] > 0.9
    again = track_sequence(seq, out, "lift", TINY)
    assert again.computed == 0 and np.array_equal(again.poses, second.poses)


def test_options_with_the_presets_own_values_are_the_same_run(seq, tmp_path):
    out = tmp_path / "same"
    first = track_sequence(seq, out, "lift", TINY, max_frames=2)
    with_defaults = {**TINY, "seed": 0, "tracking.keyframes": True, "preset": "fast"}  # the preset's own values
    again = track_sequence(seq, out, "lift", with_defaults, max_frames=2)
    assert first.computed == 2 and again.computed == 0  # reused, not refused or retracked
    assert json.loads((out / "run.json").read_text())["overrides"] == {k: str(v) for k, v in TINY.items()}
    track_sequence(seq, tmp_path / "other", "lift", {**TINY, "seed": 1}, max_frames=1)
    assert json.loads((tmp_path / "other" / "run.json").read_text())["overrides"]["seed"] == "1"


def test_ablation_variants_are_rows_of_the_ablation_table():
    from lift_nb.harness.registry import make_method
    from lift_nb.method.presets import ABLATIONS, build_config

    for ablation in ("no-online-training", "no-sh-init", "icp-only"):
        m = make_method(f"lift-{ablation}", {"points.source": "sensor"})
        assert m.name == f"lift-{ablation}" and m.labels["ablation"] == ablation
        expected = build_config("fast", ablation, {"points.source": "sensor"}).resolved()
        assert m.config == expected and m.config.points.source == "sensor"
        for path, value in ABLATIONS[ablation].items():
            assert m.config.flat()[path] == value
    full = make_method("lift")
    assert full.labels["ablation"] == "full" and full.config == build_config().resolved()


def test_icp_only_variant_runs_through_the_loop(seq, tmp_path):
    res = track_sequence(seq, tmp_path / "icp", "lift-icp-only", {"points.source": "sensor"})
    assert res.complete and res.metrics["ADDS_AUC"] > 0.9
    rec = json.loads((tmp_path / "icp" / "frames.jsonl").read_text().splitlines()[1])
    assert "refine" not in rec["info"]


def test_cli_set_reaches_any_setting_and_run_json_records_the_resolved_tree(seq, tmp_path, capsys):
    from lift_nb.cli import main

    out = tmp_path / "cli"
    sets = ["points.source=sensor", "gaussians.train.steps=4", "refine.steps=2", "refine.views_per_step=2",
            "coarse.registration.voxel=0.03", "seed=5"]
    rc = main(["track", str(seq), "--out", str(out), "--max-frames", "2", *sum((["--set", s] for s in sets), [])])
    assert rc == 0, capsys.readouterr().err
    run = json.loads((out / "run.json").read_text())
    cfg = run["config"]
    assert cfg["refine"]["views_per_step"] == 2 and cfg["coarse"]["registration"]["voxel"] == 0.03
    assert cfg["refine"]["seed"] == cfg["gaussians"]["train"]["seed"] == cfg["coarse"]["registration"]["seed"] == 5
    assert run["preset"] == "fast" and run["overrides"]["refine.views_per_step"] == "2"
    rc = main(["track", str(seq), "--out", str(tmp_path / "bad"), "--set", "refine.view_per_step=2"])
    err = capsys.readouterr().err
    assert rc == 2 and "did you mean refine.views_per_step" in err and "Traceback" not in err


def test_verbose_track_shows_the_training_and_refinement_steps(seq, tmp_path, capsys):
    from lift_nb.cli import main

    # the frame-to-frame tracker trains and refines on every frame (against the model, only keyframes train)
    rc = main(["track", str(seq), "--out", str(tmp_path / "v"), "--max-frames", "2", "--verbose",
               "--set", "points.source=sensor", "--set", "gaussians.train.steps=3", "--set", "refine.steps=2",
               "--set", "tracking.mode=frame"])
    err = capsys.readouterr().err
    assert rc == 0 and "training" in err and "refinement" in err and "step" in err
    quiet = main(["track", str(seq), "--out", str(tmp_path / "q"), "--max-frames", "2", "--verbose", "--quiet",
                  "--set", "points.source=sensor", "--set", "gaussians.train.steps=3", "--set", "refine.steps=2"])
    assert quiet == 0 and "training" not in capsys.readouterr().err
