"""A `lift track` run interrupted at any frame — --max-frames, SIGINT, SIGKILL — and resumed gives the
poses of an uninterrupted run byte for byte: the tracker's whole state (keyframes, model, motion
prior) is saved beside the log after every frame and restored (lift_nb.method.state)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lift_nb.cli import main

FRAMES = 12


@pytest.fixture(scope="module")
def revisit_seq(tmp_path_factory) -> Path:
    """A tiny box turning away and back (box_diffuse_revisit's motion): keyframes and a revisit."""
    out = tmp_path_factory.mktemp("resume") / "box"
    assert main(["generate", "box_diffuse_revisit", "--preset", "tiny", "--frames", str(FRAMES), "--out", str(out),
                 "-q"]) == 0
    return out


def _lift(seq: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.Popen([sys.executable, "-m", "lift_nb", "track", str(seq), "--out", str(out), "-q", *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def _logged(out: Path) -> int:
    try:
        return sum(1 for line in (out / "frames.jsonl").read_text().splitlines() if line.endswith("}"))
    except FileNotFoundError:
        return 0


def _interrupt(seq: Path, out: Path, at: int, sig: int) -> None:
    """Start a full run and send `sig` once `at` frames are logged (the run is then somewhere in a frame)."""
    proc = _lift(seq, out)
    deadline = time.monotonic() + 300
    while _logged(out) < at and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, f"the run ended before frame {at}: {proc.stderr.read().decode()[-2000:]}"
    proc.send_signal(sig)
    proc.wait(60)
    assert proc.returncode != 0
    if sig == signal.SIGINT:  # one line saying where it stopped, no traceback
        err = [line for line in proc.stderr.read().decode().splitlines() if line.strip()]
        assert proc.returncode == 130 and len(err) == 1 and "interrupted at frame" in err[0] \
            and "rerun the same command to resume" in err[0], err


def test_an_interrupted_run_resumes_to_the_uninterrupted_poses(revisit_seq, tmp_path):
    whole = tmp_path / "whole"
    assert _lift(revisit_seq, whole).wait(600) == 0
    records = [json.loads(line) for line in (whole / "frames.jsonl").read_text().splitlines()]
    # the sequence exercises what the state carries: keyframes after the first, a revisit
    assert sum(bool(r["info"].get("keyframe")) for r in records[1:]) >= 1
    assert any(str((r["info"].get("model") or {}).get("against", "")).startswith("keyframe") for r in records)

    cut = tmp_path / "cut"
    assert _lift(revisit_seq, cut, "--max-frames", "2").wait(600) == 0
    _interrupt(revisit_seq, cut, 4, signal.SIGKILL)
    _interrupt(revisit_seq, cut, 6, signal.SIGINT)
    _interrupt(revisit_seq, cut, 9, signal.SIGKILL)
    assert _lift(revisit_seq, cut, "--max-frames", "10").wait(600) == 0
    assert _lift(revisit_seq, cut).wait(600) == 0

    run = json.loads((cut / "run.json").read_text())
    assert len(run["resumes"]) >= 5 and {r["how"] for r in run["resumes"]} == {"restored"}, run["resumes"]
    assert (cut / "poses.npy").read_bytes() == (whole / "poses.npy").read_bytes()
    assert [p.name for p in (cut / "state").iterdir()] == [f"after_{FRAMES - 1:06d}.pkl"]  # one state kept


def test_a_run_without_a_saved_state_restarts_from_the_logged_pose(revisit_seq, tmp_path):
    """The state is an optimisation of the resume, not a requirement: without it (deleted, or from
    another version) the run restarts from the logged pose and motion, and says so in run.json."""
    out = tmp_path / "run"
    assert main(["track", str(revisit_seq), "--out", str(out), "--max-frames", "3", "-q"]) == 0
    for f in (out / "state").iterdir():
        f.write_bytes(b"not a state")
    assert main(["track", str(revisit_seq), "--out", str(out), "--max-frames", "4", "-q"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert [r["how"] for r in run["resumes"]] == ["restarted"] and run["resumes"][0]["after_frame"] == 2
    poses = [json.loads(line)["pose"] for line in (out / "frames.jsonl").read_text().splitlines()]
    assert len(poses) == 4 and np.all(np.isfinite(poses))


@pytest.mark.parametrize("delay", [0.15, 0.4, 0.8])
def test_ctrl_c_while_starting_is_one_line(tmp_path, delay):
    """Ctrl-C at any moment of start-up (Python's imports, the commands' imports, the first frame):
    exit 130 and one line, never a traceback, whichever phase the signal lands in."""
    import sys

    seq = tmp_path / "missing-is-fine"
    p = subprocess.Popen([sys.executable, "-m", "lift_nb.cli", "info", str(seq), "--check"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if p.returncode == 2:  # finished before the signal: the refusal of the missing folder, one line
        assert len(lines) == 1 and "error" in lines[0]
        return
    assert p.returncode == 130, err
    assert "Traceback" not in err and len(lines) == 1 and "interrupted" in lines[0], err
