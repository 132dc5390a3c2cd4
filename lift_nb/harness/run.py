"""The run loop shared by every tracking method: `lift track SEQ --out OUT --method NAME`.

It starts the method from the ground-truth first pose (the paper's protocol), tracks frame to frame,
and writes the result files of lift_nb.io.results into OUT:

    run.json         settings of the run (method, its config, depth source, sequence), state
    frames.jsonl     one record per frame, appended as soon as the frame is done: pose, the motion
                     into it, seconds (method step: wall and CPU; loading), the method's info
    poses.npy/.txt   (N, 4, 4) obj_to_cam, once every frame is done
    metrics.json     lift_nb.metrics.evaluate against object_poses/ with SEQ/object.ply
    results_bop.csv  BOP format (time = the method's seconds for the frame)

A rerun of the same command resumes after the last logged frame: earlier frames are not recomputed.
A method that saves its state (Method.checkpoint: the LiFT tracker's keyframes, model, motion prior)
has it written to OUT/state/ after every frame, before the frame's record, and is restored from it, so
its later poses are those of an uninterrupted run; any other method restarts from the logged pose and
motion (Method.resume). run.json lists every resume ("resumes": after which frame, restored or
restarted, when). A rerun with different settings
is refused unless `overwrite` (start over in any case) or `restart_on_change` (start over only then).

One writer per run folder: the run holds an exclusive lock on OUT/.lock (io.results.RunLock) from
before it reads anything there until it is done; a second writer is refused, naming the holder's pid.
Every frames.jsonl record carries the settings hash (io.results.settings_hash) of its run: records
of another run are never taken over, and a run.json lost or cut short beside valid frames is
rewritten from them. A frame the method could not really track (it kept the prediction: a flag of
UNTRACKED_FLAGS, or "registered": false in its info) is said on the console and counted in
metrics.json ("untracked_frames", "untracked_frame_indices"; every flag in "flagged_frames").
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import Interrupted, LiftDataError
from ..flags import UNTRACKED_FLAGS
from ..geometry import check_rigid
from .base import Frame, Method
from .registry import make_method

RUN_VERSION = 1




@dataclass
class RunResult:
    """Outcome of track_sequence: poses (N_done, 4, 4), metrics (or None), the folder, how many frames
    this call computed (0 when the run was already complete), and the frames that were not tracked."""

    out: Path
    poses: np.ndarray
    metrics: dict | None
    computed: int
    complete: bool
    records: list
    untracked: list = field(default_factory=list)


def _settings(method: Method, seq, depth_source: str) -> dict:
    out = {"version": RUN_VERSION, **method.describe(), "depth_source": depth_source,
           "sequence": str(Path(seq.root).resolve()), "n_frames": len(seq)}
    perturb = getattr(seq, "perturb", None)
    if perturb is not None:  # only then: a clean run keeps the settings (and the hash) it always had
        out["perturb"] = perturb.to_dict()
    return out


def _method_seconds(frame: Frame, t0: float, c0: float, t_load: float) -> tuple[float, float, float]:
    """(wall, CPU seconds of the method's call since t0 / c0, the frame's load time): what the method
    spent reading its light field on first use (Frame.lightfield) is load time, not the method's, as
    the peers' centre view is (the same input costs every method the same)."""
    wall = time.perf_counter() - t0 - frame.lazy_load_s
    cpu = time.process_time() - c0 - frame.lazy_load_cpu_s
    return wall, cpu, t_load + frame.lazy_load_s


def open_sequence(seq_path, depth_source: str = "sensor", perturb=None):
    """The LiftSequence at seq_path, or, with `perturb` (a PerturbConfig, or an int: the noise seed
    of the default perturbation), that sequence as a real rig would have recorded it
    (lift_nb.synthetic.perturb: calibration error, per-view response, vignetting, defocus, noise)."""
    from ..io import LiftSequence

    seq = LiftSequence(seq_path, depth_source=depth_source)
    if perturb is None:
        return seq
    from ..synthetic.perturb import PerturbConfig, PerturbedSequence

    if isinstance(perturb, bool) or not isinstance(perturb, (int, PerturbConfig)):
        raise LiftDataError(f"perturb must be a noise seed (int) or a PerturbConfig, got {perturb!r}")
    return PerturbedSequence(seq, perturb if isinstance(perturb, PerturbConfig) else PerturbConfig(seed=int(perturb)))


def _pose16(P: np.ndarray) -> list:
    return [float(v) for v in np.asarray(P, dtype=np.float64).reshape(-1)]


def untracked_reasons(info: dict | None) -> list[str]:
    """Why a frame's info says it was not really tracked ([] when it was)."""
    info = info or {}
    why = [f for f in (info.get("flags") or []) if f in UNTRACKED_FLAGS]
    if info.get("registered") is False and not why:
        why = ["not_registered"]
    return why


def _valid_prefix(records: list, n: int, digest: str | None = None, allow_unhashed: bool = True) -> int:
    """Number of leading records that are frames 0, 1, 2, ... with a rigid pose (and, given digest,
    this run's settings hash; records without one only when allow_unhashed)."""
    k = 0
    for r in records:
        if r.get("frame") != k or not isinstance(r.get("pose"), list) or len(r["pose"]) != 16 or k >= n:
            break
        if digest is not None:
            h = r.get("settings_hash")
            if h != digest and not (h is None and allow_unhashed):
                break
        try:
            check_rigid(np.array(r["pose"], dtype=np.float64).reshape(4, 4), "logged pose")
        except (LiftDataError, TypeError, ValueError):
            break
        k += 1
    return k


def _read_run_json(path: Path) -> tuple[dict | None, str | None]:
    """(settings recorded in run.json, None) or (None, what is wrong with it / None when absent)."""
    from ..io.files import read_bytes

    if not path.exists():
        return None, "missing"
    try:
        old = json.loads(read_bytes(path, "run.json").decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None, "unreadable (cut short or damaged)"
    if not isinstance(old, dict):
        return None, "not a JSON object"
    return old, None


RESULT_FILES = ("frames.jsonl", "poses.npy", "poses.txt", "metrics.json", "results_bop.csv")
STATE_DIR = "state"


def _state_path(out: Path, frame: int) -> Path:
    return out / STATE_DIR / f"after_{frame:06d}.pkl"


def _save_state(out: Path, m: Method, frame: int) -> None:
    """The method's state after `frame`, written atomically before that frame's record is logged;
    the state of the frame before stays until the record is in (a kill between the two finds it)."""
    from ..io.files import atomic_path

    blob = m.checkpoint()
    if blob is None:
        return
    path = _state_path(out, frame)
    path.parent.mkdir(exist_ok=True)
    with atomic_path(path, "tracker state") as tmp:
        tmp.write_bytes(blob)


def _drop_states(out: Path, keep: int | None) -> None:
    """Remove the saved states other than the one after frame `keep` (all with None)."""
    folder = out / STATE_DIR
    if folder.is_dir():
        for f in folder.glob("after_*.pkl"):
            if keep is None or f != _state_path(out, keep):
                f.unlink(missing_ok=True)


def track_sequence(seq_path, out, method: str | Method = "icp", options: dict | None = None,
                   depth_source: str = "sensor", init_pose: np.ndarray | None = None, max_frames: int | None = None,
                   overwrite: bool = False, restart_on_change: bool = False, log=None,
                   progress=None, perturb=None) -> RunResult:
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
        log: optional callable(str) for the run's messages (resumes, repairs, frames not tracked).
        progress: optional lift_nb.progress callback: a "set-up" event, then a "track" event per
            frame (its detail the frame's line; with a callback, frame lines are not also logged).
        perturb: None (the sequence as stored), a noise seed, or a PerturbConfig: track what a real
            rig would have recorded (:func:`open_sequence`); the ground truth is unchanged, and the
            perturbation is part of the run's settings (another seed is another run).

    Raises:
        LiftDataError: bad input, a bad `out`, another writer holding `out`, or other settings there.
    """
    from ..io.results import RunLock, prepare_run_folder

    if depth_source not in ("sensor", "gt"):
        raise LiftDataError(f"--depth-source must be 'sensor' or 'gt', got {depth_source!r}")
    if max_frames is not None and (isinstance(max_frames, bool) or int(max_frames) != max_frames or max_frames < 1):
        raise LiftDataError(f"--max-frames must be a whole number >= 1, got {max_frames}")
    seq = open_sequence(seq_path, depth_source, perturb)
    if _inside(Path(out), seq.root):
        raise LiftDataError(f"--out {out} is inside the sequence folder {seq.root}: run files would mix with the "
                            "data; choose a folder outside it", out)
    m = method if isinstance(method, Method) else make_method(method, options)
    out = prepare_run_folder(out)
    with RunLock(out):
        return _track_locked(seq, out, m, depth_source, init_pose, max_frames, overwrite, restart_on_change,
                             log or (lambda s: None), progress)


def _track_locked(seq, out: Path, m: Method, depth_source: str, init_pose, max_frames, overwrite: bool,
                  restart_on_change: bool, say, progress=None) -> RunResult:
    from ..io.results import FrameLog, settings_hash, to_json_data, write_json
    from ..progress import emit

    def frame_line(line: str, done: int, notable: bool = False) -> None:
        emit(progress, "track", done, n, line, notable)
        if progress is None:
            say(line)

    settings = _settings(m, seq, depth_source)
    digest = settings_hash(settings)
    canon = to_json_data(settings)
    run_json = out / "run.json"
    flog = FrameLog(out)
    records, n_lines, clean_end, damage = flog.scan()
    old, run_json_problem = _read_run_json(run_json)
    if old is not None:
        same = {k: v for k, v in old.items() if k not in ("state", "updated", "settings_hash", "resumes")} == canon
        theirs = f"{old.get('method')}, depth {old.get('depth_source')}, {old.get('sequence')}"
    elif records:  # run.json missing or cut short beside logged frames: the frames say whose they are
        same = records[0].get("settings_hash") == digest
        theirs = (f"settings hash {records[0].get('settings_hash')}, this run's {digest}"
                  if records[0].get("settings_hash") else "records without a settings hash, from an older lift_nb")
        if same and not overwrite:
            say(f"{run_json}: {run_json_problem}; rewritten from the {_valid_prefix(records, len(seq), digest, False)} "
                "frames of frames.jsonl logged with these settings")
    else:
        same, theirs = True, ""
    if not same or overwrite:
        if not same and not overwrite and not restart_on_change:
            where = "" if old is not None else f"run.json is {run_json_problem} and frames.jsonl "
            raise LiftDataError(f"{where}holds a run with other settings ({theirs}); use --overwrite or another --out",
                                out)
        for f in RESULT_FILES:
            (out / f).unlink(missing_ok=True)
        _drop_states(out, None)
        records, n_lines, clean_end, damage = [], 0, True, None
        old = None
    if init_pose is None and seq.obj_to_cam is not None:
        init_pose = seq.obj_to_cam[0]
    if init_pose is None and not m.defines_object_frame:
        raise LiftDataError(f"the sequence has no object_poses/ to start from and method {m.name!r} cannot define "
                            "the object frame itself; give an initial pose (--init-pose)", seq.root)
    if init_pose is not None:
        from ..io.lift_sequence import check_object_pose

        init_pose = check_object_pose(check_rigid(init_pose, "initial pose"), "initial pose", K=seq.K,
                                      size=seq.image_size())
    points = seq.mesh_points() if seq.obj_to_cam is not None else None  # a broken mesh fails now, not at the end
    missing = [w for w in m.needs if w in ("depth", "mask")]
    with_depth = m.reads_depth()
    n = len(seq)
    k = _valid_prefix(records, n, digest, allow_unhashed=old is not None)
    if n_lines != k or not clean_end:
        dropped = n_lines - k
        if damage or dropped > (0 if clean_end else 1):
            why = damage or (f"{dropped} record(s) of another run or out of order" if dropped else "")
            say(f"{flog.path}: {why}; kept the first {k} frames, the rest is recomputed")
        flog.rewrite(records[:k])  # drop a record cut short by an interruption (and anything after it)
    records = records[:k]
    resumes = list((old or {}).get("resumes") or []) if k else []
    write_json(run_json, {**settings, "settings_hash": digest, "state": "running" if k < n else "complete",
                          "updated": time.time(), "resumes": resumes}, "run.json")
    stop = n if max_frames is None else min(n, int(max_frames))
    computed = 0

    def load(i: int) -> tuple[Frame, float]:
        t0 = time.perf_counter()
        fr = Frame.from_sequence(seq, i, depth_source, with_depth=with_depth)
        for w in missing:
            if getattr(fr, w) is None:
                what = {"depth": f"{'depth' if depth_source == 'sensor' else 'depth_gt'}/{i:04d}.png",
                        "mask": f"LF_{i:04d}/masks/"}[w]
                raise LiftDataError(f"method {m.name!r} needs the {w} of every frame; {what} is missing", seq.root)
        return fr, time.perf_counter() - t0

    try:  # Ctrl-C ends with one line saying where (the CLI prints it); the state on disk resumes
        if k < stop:
            # a depth PNG or a pose in another unit is plausible on its own: compare them with the light field
            emit(progress, "set-up", 0, None, f"checking {seq.root.name} (depth, poses, scale)")
            seq.check_scales(0, sources=(depth_source,) if with_depth else ())
            if k == 0:
                fr, t_load = load(0)
                t0, c0 = time.perf_counter(), time.process_time()
                info = m.init(fr, init_pose) or {}
                dt, dc, t_load = _method_seconds(fr, t0, c0, t_load)
                _save_state(out, m, 0)
                if init_pose is None:  # the method defined the object frame on frame 0 (Method.defines_object_frame)
                    init_pose = check_rigid(np.array(info["init_pose"]), "initial pose defined by the method")
                    say("frame 0 defines the object frame (no initial pose and no object_poses/): origin at the "
                        "object's centroid, axes of the centre camera")
                rec = {"frame": 0, "pose": _pose16(init_pose), "rel": None, "step_s": dt, "step_cpu_s": dc,
                       "load_s": t_load, "time": time.time(), "settings_hash": digest, "info": info}
                flog.append(rec)
                _drop_states(out, 0)
                records.append(rec)
                computed += 1
                k = 1
                frame_line(f"frame 0/{n}: init in {dt:.2f} s", 1)
            else:
                how = _resume(out, m, load(k - 1)[0], records[-1])
                resumes.append({"after_frame": k - 1, "how": how, "time": time.time()})
                write_json(run_json, {**settings, "settings_hash": digest, "state": "running", "updated": time.time(),
                                      "resumes": resumes}, "run.json")
                say(f"resuming after frame {k - 1} ({how})")
                emit(progress, "track", k, n, f"resumed after frame {k - 1}")
            for i in range(k, stop):
                fr, t_load = load(i)
                t0, c0 = time.perf_counter(), time.process_time()
                pose, info = m.step(fr)
                dt, dc, t_load = _method_seconds(fr, t0, c0, t_load)
                pose = check_rigid(pose, f"pose returned by {m.name} for frame {i}", tol=1e-3)
                _save_state(out, m, i)
                prev = np.array(records[-1]["pose"]).reshape(4, 4)
                rel = pose @ np.linalg.inv(prev)
                rec = {"frame": i, "pose": _pose16(pose), "rel": _pose16(rel), "step_s": dt, "step_cpu_s": dc,
                       "load_s": t_load, "time": time.time(), "settings_hash": digest, "info": info or {}}
                flog.append(rec)
                _drop_states(out, i)
                records.append(rec)
                computed += 1
                why = untracked_reasons(info)
                flags = [f for f in (info or {}).get("flags") or [] if f not in why]
                frame_line(f"frame {i}/{n}: {dt:.2f} s" + (f"  NOT TRACKED ({', '.join(why)}): kept the prediction"
                                                           if why else "")
                           + (f"  flags: {', '.join(map(str, flags))}" if flags else ""), i + 1, bool(why or flags))
    except KeyboardInterrupt:
        saved = f"frames 0-{len(records) - 1} are saved in {out}" if records else "no frame was saved yet"
        raise Interrupted(f"at frame {len(records)} of {n} ({saved})") from None
    complete = len(records) == n
    untracked = [r["frame"] for r in records[1:] if untracked_reasons(r.get("info"))]
    if untracked:
        say(f"{len(untracked)} of {len(records) - 1} frames were not tracked (the method kept its prediction): "
            f"frames {', '.join(map(str, untracked))} (details in {flog.path})")
    poses = np.stack([np.array(r["pose"]).reshape(4, 4) for r in records]) if records else np.zeros((0, 4, 4))
    metrics = _finish(out, seq, poses, records, settings, points) if complete else None
    write_json(run_json, {**settings, "settings_hash": digest, "state": "complete" if complete else "running",
                          "updated": time.time(), "resumes": resumes}, "run.json")
    return RunResult(out, poses, metrics, computed, complete, records, untracked)


def _inside(path: Path, folder: Path) -> bool:
    """Whether `path` is `folder` or lies inside it (links resolved)."""
    return path.expanduser().resolve().is_relative_to(folder.expanduser().resolve())


def _resume(out: Path, m: Method, frame: Frame, last: dict) -> str:
    """Restart `m` after the last logged frame: from its saved state when there is one ("restored"),
    else from the logged pose and motion ("restarted")."""
    path = _state_path(out, last["frame"])
    if path.is_file():
        try:
            m.restore(frame, path.read_bytes())
            return "restored"
        except LiftDataError:
            pass  # not this version's state: start from the logged pose, as a method without one does
    m.resume(frame, np.array(last["pose"]).reshape(4, 4),
             None if last.get("rel") is None else np.array(last["rel"]).reshape(4, 4),
             (last.get("info") or {}).get("state"))
    return "restarted"


def _finish(out: Path, seq, poses: np.ndarray, records: list, settings: dict, points=None) -> dict | None:
    from ..io.results import write_bop_csv, write_metrics, write_poses
    from ..metrics import evaluate

    write_poses(out, poses)
    times = np.array([r.get("step_s", -1.0) for r in records])
    # BOP's score is the method's confidence: 0 where the pose is the prediction, not a measurement
    scores = np.array([0.0 if untracked_reasons(r.get("info")) else 1.0 for r in records])
    write_bop_csv(out / "results_bop.csv", poses, times=times, scores=scores)
    if seq.obj_to_cam is None:
        return None
    metrics = evaluate(poses, seq.obj_to_cam, points)
    steps = times[1:] if len(times) > 1 else times
    cpu = [r.get("step_cpu_s") for r in records[1:]]
    untracked = [r["frame"] for r in records[1:] if untracked_reasons(r.get("info"))]
    flagged: dict = {}
    for r in records[1:]:
        for f in (r.get("info") or {}).get("flags") or []:
            flagged.setdefault(str(f), []).append(r["frame"])
    metrics.update(method=settings["method"], depth_source=settings["depth_source"], sequence=Path(seq.root).name,
                   seconds_per_frame=float(np.mean(steps)) if len(steps) else None,
                   cpu_seconds_per_frame=float(np.mean(cpu)) if cpu and None not in cpu else None,
                   seconds_init=float(times[0]) if len(times) else None,
                   mesh=str(seq.mesh_path) if seq.mesh_path is not None else None,
                   untracked_frames=len(untracked), untracked_frame_indices=untracked, flagged_frames=flagged)
    write_metrics(out, metrics)
    return metrics
