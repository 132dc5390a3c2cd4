"""Result files of a tracking run: poses.npy (+ text copy), metrics.json, BOP CSV, per-frame log.

A run folder holds::

    poses.npy        (N, 4, 4) float64 obj_to_cam, centre camera, metres
    poses.txt        the same, one row-major 4x4 (16 numbers) per line
    metrics.json     see lift_nb.metrics.evaluate (written when ground truth exists)
    results_bop.csv  BOP format: scene_id,im_id,obj_id,score,R,t,time (R row-major, t in mm)
    frames.jsonl     one JSON object per frame, appended as soon as the frame is done; each carries
                     "settings_hash" (settings_hash of the run's settings), so records of another
                     run are never mixed in
    .lock            held (fcntl.flock) by the one process writing the folder (RunLock)

Every file but frames.jsonl (appended line by line) is written atomically: a temporary file in the
same folder, then os.replace (lift_nb.io.files.atomic_path).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..geometry import check_rigid
from .files import atomic_path, os_problem, read_bytes


def write_poses(folder: str | Path, poses: np.ndarray) -> Path:
    """Write poses.npy and poses.txt (each atomically); returns the .npy path."""
    folder = Path(folder)
    poses = np.asarray(poses, dtype=np.float64)
    with atomic_path(folder / "poses.npy", "poses") as tmp:
        with open(tmp, "wb") as fh:
            np.save(fh, poses)
    with atomic_path(folder / "poses.txt", "poses") as tmp:
        np.savetxt(tmp, poses.reshape(len(poses), 16), fmt="%.12g",
                   header="obj_to_cam, one row-major 4x4 per line (metres, centre camera)")
    return folder / "poses.npy"


def read_poses(path: str | Path) -> np.ndarray:
    """Read (N, 4, 4) poses from .npy or a 16-numbers-per-line .txt, checking rigidity."""
    import io

    path = Path(path)
    data = read_bytes(path, "poses file")
    if not data:
        raise LiftDataError("poses file is empty", path)
    try:
        if path.suffix == ".npy":
            P = np.load(io.BytesIO(data), allow_pickle=False)
        else:
            P = np.loadtxt(io.StringIO(data.decode("utf-8")), ndmin=2).reshape(-1, 4, 4)
    except EOFError:
        raise LiftDataError("poses file is truncated (ends before its data)", path) from None
    except UnicodeDecodeError:
        raise LiftDataError("poses text file is not UTF-8 text (a .npy file needs the .npy suffix)", path) from None
    except ValueError as exc:
        raise LiftDataError(f"cannot read poses ({exc})", path) from None
    if not isinstance(P, np.ndarray) or P.dtype.kind not in "fiu":
        raise LiftDataError("poses must be a numeric array", path)
    if P.ndim != 3 or P.shape[1:] != (4, 4):
        raise LiftDataError(f"poses must have shape (N, 4, 4), got {P.shape}", path)
    return check_rigid(P, "poses", path)


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


def _clean(x):
    """NaN/inf → None so metrics.json stays standard JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def to_json_data(data):
    """JSON-able copy of data: numpy scalars and arrays as Python values, NaN/inf as None."""
    return _clean(json.loads(json.dumps(data, default=_json_default)))


def write_json(path: str | Path, data: dict, what: str = "JSON file") -> Path:
    """Write data as JSON atomically: an interrupted run never leaves half a file, a failed write
    leaves no temporary file, and an OSError (a folder in the way, no space, read-only) is one
    LiftDataError naming the path."""
    path = Path(path)
    text = json.dumps(to_json_data(data), indent=2) + "\n"
    with atomic_path(path, what) as tmp:
        tmp.write_text(text)
    return path


def settings_hash(settings: dict) -> str:
    """First 16 hex digits of the sha256 of the canonical JSON (sorted keys, no spaces) of a run's
    settings: the identity each frames.jsonl record carries."""
    canon = json.dumps(to_json_data(settings), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(canon.encode("ascii")).hexdigest()[:16]


def write_metrics(folder: str | Path, metrics: dict) -> Path:
    return write_json(Path(folder) / "metrics.json", metrics)


BOP_HEADER = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]


def write_bop_csv(path: str | Path, poses: np.ndarray, scene_id: int = 0, obj_id: int = 1,
                  times: np.ndarray | None = None, scores: np.ndarray | None = None) -> Path:
    """Write poses (N, 4, 4, metres) as a BOP results CSV (R row-major, t in mm, time in s, -1 unknown)."""
    path = Path(path)
    poses = np.asarray(poses, dtype=np.float64)
    with atomic_path(path, "BOP results CSV") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(BOP_HEADER)
        for i, P in enumerate(poses):
            R = " ".join(f"{v:.9g}" for v in P[:3, :3].reshape(-1))
            t = " ".join(f"{v:.6f}" for v in P[:3, 3] * 1000.0)
            time = -1.0 if times is None else float(times[i])
            score = 1.0 if scores is None else float(scores[i])
            w.writerow([scene_id, i, obj_id, f"{score:.6g}", R, t, f"{time:.6g}"])
    return path


def read_bop_csv(path: str | Path) -> list[dict]:
    """Read a BOP results CSV back: list of dicts with R (3, 3), t (3,) in metres, and the ids."""
    path = Path(path)
    rows = []
    with open(path, newline="") as fh:
        r = csv.DictReader(fh)
        if r.fieldnames != BOP_HEADER:
            raise LiftDataError(f"BOP CSV header must be {','.join(BOP_HEADER)}", path)
        for row in r:
            rows.append({"scene_id": int(row["scene_id"]), "im_id": int(row["im_id"]), "obj_id": int(row["obj_id"]),
                         "score": float(row["score"]), "time": float(row["time"]),
                         "R": np.array(row["R"].split(), dtype=np.float64).reshape(3, 3),
                         "t": np.array(row["t"].split(), dtype=np.float64) / 1000.0})
    return rows


class FrameLog:
    """Append-only per-frame log (frames.jsonl) that lets a rerun resume where it stopped.

    Reading stops at the first line that is not a UTF-8 JSON object (a line cut short by a kill, or
    damaged bytes): that record and everything after it are redone by the run loop."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder) / "frames.jsonl"

    def scan(self) -> tuple[list[dict], int, bool, str | None]:
        """(records up to the first unreadable line, number of non-blank lines in the file, whether
        the file ends with a newline, what is wrong with the first unreadable line or None)."""
        if not self.path.exists():
            return [], 0, True, None
        data = read_bytes(self.path, "frame log")
        lines = [ln for ln in data.split(b"\n") if ln.strip()]
        out: list[dict] = []
        problem = None
        for k, raw in enumerate(lines):
            try:
                rec = json.loads(raw.decode("utf-8"))
            except UnicodeDecodeError:
                problem = f"line {k + 1} is not UTF-8 text"
                break
            except json.JSONDecodeError:
                problem = f"line {k + 1} is not a complete JSON record"
                break
            if not isinstance(rec, dict):
                problem = f"line {k + 1} is not a JSON object"
                break
            out.append(rec)
        return out, len(lines), (not data or data.endswith(b"\n")), problem

    def read(self) -> list[dict]:
        return self.scan()[0]

    def append(self, record: dict) -> None:
        line = json.dumps(to_json_data(record)) + "\n"
        try:
            with open(self.path, "a") as fh:
                fh.write(line)
                fh.flush()
        except OSError as exc:
            raise LiftDataError(f"cannot append to the frame log ({os_problem(exc)})", self.path) from None

    def rewrite(self, records: list[dict]) -> None:
        """Replace the log by these records, atomically (a kill leaves the old log or the new one)."""
        with atomic_path(self.path, "frame log") as tmp:
            tmp.write_text("".join(json.dumps(r) + "\n" for r in records))

    def truncate(self, n: int) -> None:
        """Keep only the first n records (used when resuming after a partial write)."""
        self.rewrite(self.read()[:n])


def prepare_run_folder(out: str | Path) -> Path:
    """Create the run folder `out`, or LiftDataError in one line when it cannot be one: an existing
    file, a path under a file, or a folder that cannot be created or written."""
    out = Path(out)
    for p in (out, *out.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                if p == out:
                    raise LiftDataError("--out is an existing file, not a folder: give a folder for the run", out)
                raise LiftDataError(f"--out lies under {p}, which is a file, not a folder", out)
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LiftDataError(f"cannot create the run folder ({os_problem(exc)})", out) from None
    return out


class RunLock:
    """An exclusive lock on a run folder (fcntl.flock on OUT/.lock, non-blocking), held while a run
    writes there; the holder's pid is written into the file. A second writer gets a LiftDataError
    naming that pid. The lock goes with the process (a killed run leaves no stale lock)."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder) / ".lock"
        self.fd: int | None = None

    def acquire(self) -> "RunLock":
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise LiftDataError(f"cannot write in the run folder ({os_problem(exc)})", self.path.parent) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 64, 0).decode("ascii", "replace").split()
            except OSError:
                holder = []
            os.close(fd)
            who = f"pid {holder[0]}" if holder else "a process that has not written its pid yet"
            raise LiftDataError(f"another lift run ({who}) is writing this run folder; wait for it to finish or "
                                "use another --out", self.path.parent) from None
        except OSError as exc:
            os.close(fd)
            raise LiftDataError(f"cannot lock the run folder ({os_problem(exc)})", self.path.parent) from None
        self.fd = fd
        try:  # the holder's pid, for the message a second writer gets
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            self.release()
            raise LiftDataError(f"cannot write the run folder's lock file ({os_problem(exc)})", self.path) from None
        return self

    def release(self) -> None:
        if self.fd is not None:
            import fcntl

            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
