"""Benches over noise seeds: `lift bench --noise-seeds M` tracks each sequence as M perturbed copies
(lift_nb.synthetic.perturb), one run folder per seed, and tabulates mean ± std over them (checked
against the runs' own metrics); a perturbed run is its own setting, reproducible and resumable."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.harness.bench import run_bench
from lift_nb.harness.run import track_sequence


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    root = tmp_path_factory.mktemp("suite")
    scene = ProceduralScene(size=(48, 36), views=(3, 3))
    write_procedural_sequence(root / "slide", 4, scene, procedural_trajectory(4, step_t=(0.003, 0.0, 0.0)))
    write_procedural_sequence(root / "depth", 4, scene, procedural_trajectory(4, step_t=(0.0, 0.0, 0.004)))
    return root


def _runs_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_noise_seeds_give_one_run_per_seed_and_their_mean_and_spread(suite, tmp_path):
    out = tmp_path / "b"
    lines = []
    res = run_bench(suite, ["colored-icp"], out, depth_source="gt", noise_seeds=3, log=lines.append)
    assert len([s for s in lines if s.startswith("[bench]")]) == 6
    assert any("slide noise 2 / colored-icp" in s for s in lines)
    per_run = _runs_csv(out / "bench_gt_runs.csv")
    assert sorted((r["sequence"], r["noise_seed"]) for r in per_run) == [
        (s, str(k)) for s in ("depth", "slide") for k in (1, 2, 3)]
    for seq in ("slide", "depth"):
        aucs = [json.loads((out / "runs" / "gt" / "colored-icp" / seq / f"noise{k}" / "metrics.json").read_text())
                ["ADD_AUC"] for k in (1, 2, 3)]
        row = next(r for r in res.rows if r["sequence"] == seq)
        assert row["n_seeds"] == 3
        assert row["add_auc"] == pytest.approx(np.mean(aucs), abs=1e-12)
        assert row["add_auc_std"] == pytest.approx(np.std(aucs, ddof=1), abs=1e-12)
        assert (row["add_auc_min"], row["add_auc_max"]) == (pytest.approx(min(aucs)), pytest.approx(max(aucs)))
    # the seeds are different inputs: the colour-using peer's poses differ between them
    p1, p2 = (np.load(out / "runs" / "gt" / "colored-icp" / "slide" / f"noise{k}" / "poses.npy") for k in (1, 2))
    assert not np.array_equal(p1, p2)
    # the suite mean's spread is over the per-seed suite means
    mean = next(r for r in res.rows if r["sequence"] == "mean")
    by_seed = {}
    for r in per_run:
        by_seed.setdefault(r["noise_seed"], []).append(float(r["add_auc"]))
    suite_means = [np.mean(v) for v in by_seed.values()]
    assert mean["add_auc"] == pytest.approx(np.mean(suite_means), abs=1e-6)
    assert mean["add_auc_std"] == pytest.approx(np.std(suite_means, ddof=1), abs=1e-6)
    md = (out / "bench_gt.md").read_text()
    assert " ± " in md and "3 noise seed(s)" in md
    header = next(csv.reader(open(out / "bench_gt.csv")))
    assert {"n_seeds", "add_auc_std", "add_auc_min", "add_auc_max"} <= set(header)
    # a rerun reads the finished runs: nothing recomputed
    again = []
    run_bench(suite, ["colored-icp"], out, depth_source="gt", noise_seeds=3, log=again.append)
    assert all("(0 frames computed" in s for s in again if s.startswith("[bench]"))
    # a single-seed bench into the same folder: the per-run rows of the noise bench no longer
    # describe its table and go (lift_targets.py would otherwise judge it on them)
    run_bench(suite, ["colored-icp"], out, depth_source="gt")
    assert not (out / "bench_gt_runs.csv").exists() and "n_seeds" not in next(csv.reader(open(out / "bench_gt.csv")))
    with pytest.raises(LiftDataError, match="noise-seeds"):
        run_bench(suite, ["icp"], tmp_path / "c", depth_source="gt", noise_seeds=-1)


def test_a_perturbed_run_is_its_own_setting_reproducible_and_resumable(suite, tmp_path):
    seq = suite / "slide"
    whole = track_sequence(seq, tmp_path / "whole", "colored-icp", depth_source="gt", perturb=4)
    again = track_sequence(seq, tmp_path / "again", "colored-icp", depth_source="gt", perturb=4)
    assert np.array_equal(whole.poses, again.poses)
    info = json.loads((tmp_path / "whole" / "run.json").read_text())
    assert info["perturb"]["seed"] == 4
    # interrupted after two frames and resumed: the frames it reads are the ones the uninterrupted run
    # read (noise by frame and view, not by reading order), so the poses agree; to round-off only,
    # because a peer resumes from its logged pose (a JSON round trip), and the clean run does the same
    track_sequence(seq, tmp_path / "resumed", "colored-icp", depth_source="gt", perturb=4, max_frames=2)
    resumed = track_sequence(seq, tmp_path / "resumed", "colored-icp", depth_source="gt", perturb=4)
    assert resumed.computed == 2 and np.allclose(resumed.poses, whole.poses, atol=1e-12, rtol=0)
    track_sequence(seq, tmp_path / "clean_resumed", "colored-icp", depth_source="gt", max_frames=2)
    clean_resumed = track_sequence(seq, tmp_path / "clean_resumed", "colored-icp", depth_source="gt")
    # a clean run is another setting: it does not silently continue a perturbed one
    with pytest.raises(LiftDataError, match="other settings"):
        track_sequence(seq, tmp_path / "whole", "colored-icp", depth_source="gt")
    clean = track_sequence(seq, tmp_path / "clean", "colored-icp", depth_source="gt")
    assert "perturb" not in json.loads((tmp_path / "clean" / "run.json").read_text())
    assert np.allclose(clean_resumed.poses, clean.poses, atol=1e-12, rtol=0)
    assert not np.array_equal(clean.poses, whole.poses)
    with pytest.raises(LiftDataError, match="noise seed"):
        track_sequence(seq, tmp_path / "bad", "icp", depth_source="gt", perturb="loud")


def test_the_tracking_viewer_shows_a_noise_run_the_frames_it_tracked(suite, tmp_path):
    from lift_nb.harness.plots import RunView
    from lift_nb.harness.run import open_sequence

    track_sequence(suite / "slide", tmp_path / "run", "icp", depth_source="gt", perturb=2, max_frames=2)
    view = RunView(tmp_path / "run")
    seen = view.seq.read_view(1, view.seq.centre_index)
    assert np.array_equal(seen, open_sequence(suite / "slide", "gt", 2).read_view(1, view.seq.centre_index))
    assert not np.array_equal(seen, open_sequence(suite / "slide", "gt").read_view(1, view.seq.centre_index))
