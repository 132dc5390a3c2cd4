"""`lift generate` never leaves a stale sequence behind; the long commands show tqdm bars on stderr
(with an ETA) that --quiet turns off, driven by progress events (lift_nb.progress), not by their log lines."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lift_nb.cli import main
from lift_nb.io import LiftSequence

GEN = ["generate", "box_diffuse_slide", "--size", "32", "24", "--views", "1", "1"]


def test_generate_over_another_spec_refuses_or_replaces_completely(tmp_path, capsys):
    out = tmp_path / "seq"
    assert main(GEN + ["--out", str(out), "--frames", "4", "--quiet"]) == 0
    assert len(LiftSequence(out)) == 4
    capsys.readouterr()
    assert main(GEN + ["--out", str(out), "--frames", "2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "holds another sequence (box_diffuse_slide, 4 frames" in err and "--overwrite" in err
    assert len(LiftSequence(out)) == 4  # untouched
    assert main(GEN + ["--out", str(out), "--frames", "2", "--overwrite", "--quiet"]) == 0
    seq = LiftSequence(out)
    assert len(seq) == 2 and len(seq.obj_to_cam) == 2
    assert sorted(p.name for p in out.glob("LF_*")) == ["LF_0000", "LF_0001"]
    assert sorted(p.name for p in (out / "object_poses").iterdir()) == ["0000.txt", "0001.txt"]
    assert len(list((out / "depth").iterdir())) == 2
    assert json.loads((out / "generation.json").read_text())["spec"]["frames"] == 2
    assert not (out / ".generating.json").exists()
    capsys.readouterr()
    assert main(GEN + ["--out", str(out), "--frames", "2", "--quiet"]) == 0  # same spec: reused
    assert "already complete" in capsys.readouterr().out


def test_generate_never_deletes_a_folder_it_did_not_make(tmp_path, capsys):
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    assert main(GEN + ["--out", str(other), "--frames", "1", "--overwrite", "--quiet"]) == 2
    assert "did not make" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "keep me"


def _lift(*args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lift_nb", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


@pytest.fixture(scope="module")
def tiny_sequence(tmp_path_factory) -> Path:
    from lift_nb.synthetic.procedural import ProceduralScene, write_procedural_sequence

    root = tmp_path_factory.mktemp("prog") / "seq"
    write_procedural_sequence(root, n_frames=3, scene=ProceduralScene(size=(48, 36), views=(3, 3)))
    return root


def test_track_shows_a_frame_bar_and_quiet_hides_it(tiny_sequence, tmp_path):
    r = _lift("track", str(tiny_sequence), "--out", str(tmp_path / "run"), "--method", "icp", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "3/3" in r.stderr and ("frame/s" in r.stderr or "s/frame" in r.stderr)  # tqdm: count and rate
    assert "<" in r.stderr  # elapsed<remaining: the ETA
    assert "3 frames logged" in r.stdout
    q = _lift("track", str(tiny_sequence), "--out", str(tmp_path / "run_q"), "--method", "icp", "--quiet",
              cwd=tmp_path)
    assert q.returncode == 0 and q.stderr.strip() == "" and "3 frames logged" in q.stdout


def test_generate_bench_and_reports_have_bars(tiny_sequence, tmp_path):
    g = _lift(*GEN, "--out", str(tmp_path / "g"), "--frames", "2", cwd=tmp_path)
    assert g.returncode == 0 and "2/2" in g.stderr and "wrote" in g.stdout
    suite = tmp_path / "suite"
    suite.mkdir()
    (suite / "seq").symlink_to(tiny_sequence)
    b = _lift("bench", str(suite), "--methods", "icp", "--out", str(tmp_path / "bench"), cwd=tmp_path)
    assert b.returncode == 0, b.stderr
    assert "1/1" in b.stderr and "run" in b.stderr and "[bench] seq / icp" in b.stdout
    bq = _lift("bench", str(suite), "--methods", "icp", "--out", str(tmp_path / "bench"), "--quiet", cwd=tmp_path)
    assert bq.returncode == 0 and bq.stderr.strip() == ""


def test_events_drive_the_bars(capsys):
    """TqdmProgress from events alone: a set-up spinner, then a counted bar that starts when its stage
    does (so set-up time is not in the ETA), notable details printed above it, the rest hidden."""
    from lift_nb.progress import Progress, TqdmProgress

    bars = TqdmProgress("t")
    bars(Progress("set-up", 0, None, "building the set"))
    assert bars.stage == "set-up" and bars.bar.total is None
    bars(Progress("track", 1, 3, "frame 0/3: init in 0.10 s"))
    spinner_gone, track_bar = bars.stage == "track", bars.bar
    bars(Progress("track", 2, 3, "frame 1/3: 0.20 s"))
    bars(Progress("track", 3, 3, "frame 2/3: 0.20 s  NOT TRACKED (too_few_points): kept the prediction", True))
    assert spinner_gone and bars.bar is track_bar and track_bar.n == 3 and track_bar.total == 3
    bars.write("something else")
    bars.close()
    out = capsys.readouterr().out
    assert "NOT TRACKED" in out and "something else" in out and "frame 1/3" not in out
    quiet = TqdmProgress("t", quiet=True)
    quiet(Progress("track", 1, 3, "frame 0/3: init"))
    quiet(Progress("track", 2, 3, "frame 1/3: 0.2 s  flags: x", True))
    assert quiet.bar is None
    assert capsys.readouterr().out.strip() == "frame 1/3: 0.2 s  flags: x"


def test_the_run_loop_and_the_generator_report_events(tiny_sequence, tmp_path):
    """track_sequence: a set-up event, then one track event per frame counting up to n (a resume
    starts the count where it stopped); generate_sequence: set-up events before every render event."""
    from lift_nb.harness import track_sequence
    from lift_nb.synthetic import SequenceSpec, generate_sequence

    events, lines = [], []
    track_sequence(tiny_sequence, tmp_path / "run", "icp", max_frames=2, log=lines.append, progress=events.append)
    assert events[0].stage == "set-up" and events[0].total is None
    assert [(e.stage, e.done, e.total) for e in events[1:]] == [("track", 1, 3), ("track", 2, 3)]
    assert not any(ln.startswith("frame ") for ln in lines)  # frames come as events, not log lines
    events.clear()
    track_sequence(tiny_sequence, tmp_path / "run", "icp", log=lines.append, progress=events.append)
    assert [(e.stage, e.done) for e in events if e.stage == "track"] == [("track", 2), ("track", 3)]
    events.clear()
    spec = SequenceSpec.preset("box_diffuse_slide", size=(32, 24), frames=2, views=(1, 1))
    generate_sequence(spec, tmp_path / "g", progress=events.append)
    stages = [e.stage for e in events]
    assert stages[0] == "set-up" and set(stages[: stages.index("render")]) == {"set-up"}
    assert [(e.done, e.total) for e in events if e.stage == "render"] == [(1, 2), (2, 2)]


def test_a_notebook_progress_widget_follows_the_events():
    from lift_nb.progress import Progress, WidgetProgress

    w = WidgetProgress("tracking", display_widget=True)
    w(Progress("set-up", 0, None, "opening"))
    assert w.bar.bar_style == "info" and "opening" in w.text.value
    w(Progress("track", 2, 5, "frame 1/5: 0.3 s"))
    assert (w.bar.value, w.bar.max) == (2, 5) and "2/5" in w.text.value
    w(Progress("track", 5, 5))
    assert w.bar.bar_style == "success"
