"""The run loop shared by every tracking method: `lift track SEQ --out OUT --method NAME`.

It starts the method from the ground-truth first pose (the paper's protocol), tracks frame to frame,
and writes the result files of lift_nb.io.results into OUT:

    run.json         settings of the run (method, its config, depth source, sequence), state
    frames.jsonl     one record per frame, appended as soon as the frame is done: pose, the motion
                     into it, seconds (method step: wall and CPU; loading), the method's info
    poses.npy/.txt   (N, 4, 4) obj_to_cam, once every frame is done
    metrics.json     lift_nb.metrics.evaluate against object_poses/ with SEQ/object.ply
    results_bop.csv  BOP format (time = the method's seconds for the frame)

A rerun of the same command resumes after the last logged frame: earlier frames are not recomputed;
the method restarts from the logged pose and motion (Method.resume). A rerun with different settings
is refused unless `overwrite` (start over in any case) or `restart_on_change` (start over only then).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..geometry import check_rigid
from .base import Frame, Method
from .registry import make_method

RUN_VERSION = 1


@dataclass
class RunResult:
    """Outcome of track_sequence: poses (N_done, 4, 4), metrics (or None), the folder, and how many
    frames this call computed (0 when the run was already complete)."""

    out: Path
    poses: np.ndarray
    metrics: dict | None
    computed: int
    complete: bool
    records: list


def _settings(method: Method, seq, depth_source: str) -> dict:
    return {"version": RUN_VERSION, **method.describe(), "depth_source": depth_source,
            "sequence": str(Path(seq.root).resolve()), "n_frames": len(seq)}


def _pose16(P: np.ndarray) -> list:
    return [float(v) for v in np.asarray(P, dtype=np.float64).reshape(-1)]


def _valid_prefix(records: list, n: int) -> int:
    """Number of leading records that are frames 0, 1, 2, ... with a rigid pose."""
    k = 0
    for r in records:
        if r.get("frame") != k or not isinstance(r.get("pose"), list) or len(r["pose"]) != 16 or k >= n:
            break
        try:
            check_rigid(np.array(r["pose"], dtype=np.float64).reshape(4, 4), "logged pose")
        except (LiftDataError, TypeError, ValueError):
            break
        k += 1
    return k


def track_sequence(seq_path, out, method: str | Method = "icp", options: dict | None = None,
                   depth_source: str = "sensor", init_pose: np.ndarray | None = None, max_frames: int | None = None,
                   overwrite: bool = False, restart_on_change: bool = False, log=None) -> RunResult:
    """Track a LiFT sequence with a registered method (see the module docstring).

    Args:
        seq_path: the sequence folder.
        out: run folder (created).
        method: a registered name (with `options`) or a Method instance.
        depth_source: "sensor" (depth/) or "gt" (depth_gt/).
        init_pose: (4, 4) obj_to_cam of frame 0; default: the sequence's ground truth.
        max_frames: stop after this many frames in total (the run stays resumable).
        overwrite: discard an existing run in `out` with other settings, or a finished one.
        restart_on_change: discard an existing run only when its settings differ (e.g. a scratch
            folder such as the demo's, after the method gained an option); a finished run with the
            same settings is still reused. Without it (and without overwrite) other settings raise.
        log: optional callable(str) for progress lines.
    """
    from ..io import LiftSequence
    from ..io.results import FrameLog, write_json

    if depth_source not in ("sensor", "gt"):
        raise LiftDataError(f"--depth-source must be 'sensor' or 'gt', got {depth_source!r}")
    seq = LiftSequence(seq_path, depth_source=depth_source)
    m = method if isinstance(method, Method) else make_method(method, options)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = _settings(m, seq, depth_source)
    run_json = out / "run.json"
    flog = FrameLog(out)
    if run_json.is_file():
        try:
            old = json.loads(run_json.read_text())
        except json.JSONDecodeError:
            old = {}
        same = {k: v for k, v in old.items() if k not in ("state", "updated")} == json.loads(json.dumps(settings))
        if not same or overwrite:
            if not overwrite and not restart_on_change:
                raise LiftDataError(f"holds a run with other settings ({old.get('method')}, depth "
                                    f"{old.get('depth_source')}, {old.get('sequence')}); use --overwrite or another --out",
                                    out)
            for f in ("frames.jsonl", "poses.npy", "poses.txt", "metrics.json", "results_bop.csv"):
                (out / f).unlink(missing_ok=True)
    if init_pose is None:
        if seq.obj_to_cam is None:
            raise LiftDataError("the sequence has no object_poses/ to start from; give an initial pose", seq.root)
        init_pose = seq.obj_to_cam[0]
    init_pose = check_rigid(init_pose, "initial pose")
    missing = [w for w in m.needs if w in ("depth", "mask")]
    n = len(seq)
    records = flog.read()
    k = _valid_prefix(records, n)
    if flog.path.is_file():
        text = flog.path.read_text()
        lines = [ln for ln in text.splitlines() if ln.strip()]
        if len(lines) != k or (text and not text.endswith("\n")):
            flog.truncate(k)  # drop a record cut short by an interruption (and anything after it)
    records = records[:k]
    write_json(run_json, {**settings, "state": "running" if k < n else "complete", "updated": time.time()})
    stop = n if max_frames is None else min(n, max(int(max_frames), 1))
    computed = 0
    say = log or (lambda s: None)

    def load(i: int) -> tuple[Frame, float]:
        t0 = time.perf_counter()
        fr = Frame.from_sequence(seq, i, depth_source)
        for w in missing:
            if getattr(fr, w) is None:
                what = {"depth": f"{'depth' if depth_source == 'sensor' else 'depth_gt'}/{i:04d}.png",
                        "mask": f"LF_{i:04d}/masks/"}[w]
                raise LiftDataError(f"method {m.name!r} needs the {w} of every frame; {what} is missing", seq.root)
        return fr, time.perf_counter() - t0

    if k < stop:
        if k == 0:
            fr, t_load = load(0)
            t0, c0 = time.perf_counter(), time.process_time()
            info = m.init(fr, init_pose) or {}
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            rec = {"frame": 0, "pose": _pose16(init_pose), "rel": None, "step_s": dt, "step_cpu_s": dc,
                   "load_s": t_load, "time": time.time(), "info": info}
            flog.append(rec)
            records.append(rec)
            computed += 1
            k = 1
            say(f"frame 0/{n}: init in {dt:.2f} s")
        else:
            fr, _ = load(k - 1)
            last = records[-1]
            m.resume(fr, np.array(last["pose"]).reshape(4, 4),
                     None if last.get("rel") is None else np.array(last["rel"]).reshape(4, 4),
                     (last.get("info") or {}).get("state"))
            say(f"resuming after frame {k - 1}")
        for i in range(k, stop):
            fr, t_load = load(i)
            t0, c0 = time.perf_counter(), time.process_time()
            pose, info = m.step(fr)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            pose = check_rigid(pose, f"pose returned by {m.name} for frame {i}", tol=1e-3)
            prev = np.array(records[-1]["pose"]).reshape(4, 4)
            rel = pose @ np.linalg.inv(prev)
            rec = {"frame": i, "pose": _pose16(pose), "rel": _pose16(rel), "step_s": dt, "step_cpu_s": dc,
                   "load_s": t_load, "time": time.time(), "info": info or {}}
            flog.append(rec)
            records.append(rec)
            computed += 1
            say(f"frame {i}/{n}: {dt:.2f} s")
    complete = len(records) == n
    poses = np.stack([np.array(r["pose"]).reshape(4, 4) for r in records]) if records else np.zeros((0, 4, 4))
    metrics = _finish(out, seq, poses, records, settings) if complete else None
    write_json(run_json, {**settings, "state": "complete" if complete else "running", "updated": time.time()})
    return RunResult(out, poses, metrics, computed, complete, records)


def _finish(out: Path, seq, poses: np.ndarray, records: list, settings: dict) -> dict | None:
    from ..io.mesh import read_mesh_vertices
    from ..io.results import write_bop_csv, write_metrics, write_poses
    from ..metrics import evaluate

    write_poses(out, poses)
    times = np.array([r.get("step_s", -1.0) for r in records])
    write_bop_csv(out / "results_bop.csv", poses, times=times)
    if seq.obj_to_cam is None:
        return None
    points = read_mesh_vertices(seq.mesh_path) if seq.mesh_path is not None else None
    metrics = evaluate(poses, seq.obj_to_cam, points)
    steps = times[1:] if len(times) > 1 else times
    cpu = [r.get("step_cpu_s") for r in records[1:]]
    metrics.update(method=settings["method"], depth_source=settings["depth_source"], sequence=Path(seq.root).name,
                   seconds_per_frame=float(np.mean(steps)) if len(steps) else None,
                   cpu_seconds_per_frame=float(np.mean(cpu)) if cpu and None not in cpu else None,
                   seconds_init=float(times[0]) if len(times) else None,
                   mesh=str(seq.mesh_path) if seq.mesh_path is not None else None)
    write_metrics(out, metrics)
    return metrics
