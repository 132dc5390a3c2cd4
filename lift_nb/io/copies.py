"""A copy of a LiFT sequence without some of its ground truth, as a real capture would come.

`lift track` on such a copy is the real-capture path: no masks (automatic segmentation), and
optionally no object poses (the first frame defines the object frame). Files are hard-linked where
the file system allows (no extra space), else copied; the copy is rebuilt only when missing.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ..errors import LiftDataError


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def strip_ground_truth(src, dst, masks: bool = False, poses: bool = True) -> Path:
    """Write `dst`: the sequence `src` without its masks/ (unless `masks`) and, unless `poses`,
    without object_poses/.

    Args:
        src: a LiFT sequence folder (with metadata.json).
        dst: the copy's folder; reused as it is when its metadata.json exists.
        masks: keep every frame's masks/.
        poses: keep object_poses/ (ground truth for scoring; `lift track` then starts from frame 0's).

    Returns:
        dst as a Path.

    Raises:
        LiftDataError: `src` is not a LiFT sequence, or `dst` is `src`.
    """
    src, dst = Path(src), Path(dst)
    if not (src / "metadata.json").is_file():
        raise LiftDataError("not a LiFT sequence (no metadata.json)", src)
    if dst.resolve() == src.resolve():
        raise LiftDataError("the copy must go to another folder than the sequence", dst)
    if (dst / "metadata.json").is_file():
        return dst
    tmp = dst.with_name(dst.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    for path in sorted(src.rglob("*")):
        rel = path.relative_to(src)
        if (not masks and "masks" in rel.parts) or (not poses and rel.parts[0] == "object_poses"):
            continue
        if path.is_dir():
            (tmp / rel).mkdir(parents=True, exist_ok=True)
        elif path.name != "metadata.json":
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            _link_or_copy(path, tmp / rel)
    shutil.copy2(src / "metadata.json", tmp / "metadata.json")  # last: its presence marks a finished copy
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(dst, ignore_errors=True)
    tmp.rename(dst)
    return dst


__all__ = ["strip_ground_truth"]
