"""Result files of a tracking run: poses.npy (+ text copy), metrics.json, BOP CSV, per-frame log.

A run folder holds::

    poses.npy        (N, 4, 4) float64 obj_to_cam, centre camera, metres
    poses.txt        the same, one row-major 4x4 (16 numbers) per line
    metrics.json     see lift_nb.metrics.evaluate (written when ground truth exists)
    results_bop.csv  BOP format: scene_id,im_id,obj_id,score,R,t,time (R row-major, t in mm)
    frames.jsonl     one JSON object per frame, appended as soon as the frame is done
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..geometry import check_rigid


def write_poses(folder: str | Path, poses: np.ndarray) -> Path:
    """Write poses.npy and poses.txt; returns the .npy path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    poses = np.asarray(poses, dtype=np.float64)
    np.save(folder / "poses.npy", poses)
    np.savetxt(folder / "poses.txt", poses.reshape(len(poses), 16), fmt="%.12g",
               header="obj_to_cam, one row-major 4x4 per line (metres, centre camera)")
    return folder / "poses.npy"


def read_poses(path: str | Path) -> np.ndarray:
    """Read (N, 4, 4) poses from .npy or a 16-numbers-per-line .txt, checking rigidity."""
    path = Path(path)
    if not path.is_file():
        raise LiftDataError("poses file is missing", path)
    try:
        P = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, ndmin=2).reshape(-1, 4, 4)
    except (ValueError, OSError) as exc:
        raise LiftDataError(f"cannot read poses ({exc})", path) from None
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


def write_json(path: str | Path, data: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(json.loads(json.dumps(data, default=_json_default))), indent=2) + "\n")
    tmp.replace(path)  # atomic: an interrupted run never leaves half a file
    return path


def write_metrics(folder: str | Path, metrics: dict) -> Path:
    return write_json(Path(folder) / "metrics.json", metrics)


BOP_HEADER = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]


def write_bop_csv(path: str | Path, poses: np.ndarray, scene_id: int = 0, obj_id: int = 1,
                  times: np.ndarray | None = None, scores: np.ndarray | None = None) -> Path:
    """Write poses (N, 4, 4, metres) as a BOP results CSV (R row-major, t in mm, time in s, -1 unknown)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    poses = np.asarray(poses, dtype=np.float64)
    with open(path, "w", newline="") as fh:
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
    """Append-only per-frame log (frames.jsonl) that lets a rerun resume where it stopped."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder) / "frames.jsonl"
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def read(self) -> list[dict]:
        if not self.path.is_file():
            return []
        out = []
        for line in self.path.read_text().splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a line cut short by an interruption: everything after it is redone
        return out

    def append(self, record: dict) -> None:
        with open(self.path, "a") as fh:
            fh.write(json.dumps(_clean(json.loads(json.dumps(record, default=_json_default)))) + "\n")
            fh.flush()

    def truncate(self, n: int) -> None:
        """Keep only the first n records (used when resuming after a partial write)."""
        recs = self.read()[:n]
        self.path.write_text("".join(json.dumps(r) + "\n" for r in recs))
