"""The LiFT-6DoF sequence folder: reader (lazy, validated) and writer.

Layout (see ../shared/reference/lift6dof-paper-and-code.md §1 and docs/conventions.md)::

    SEQ/
      camera_matrix.txt      3x3 K (whitespace text), one K for all subviews
      metadata.json          {"n_views": [S, T], "x_spacing": b_metres, ...}
      camera_poses/VVVV.txt  S*T camera-to-base 4x4 (sorted by name, row-major k = s*T + t)
      object_poses/NNNN.txt  object-to-base 4x4 per frame (NNNN = frame position)
      depth/NNNN.png         uint16 mm, centre view, sensor depth
      depth_gt/NNNN.png      uint16 mm, exact depth (synthetic sequences only; lift_nb extension)
      gdino_prompt.txt       text prompt for the detector
      object.ply             optional object mesh in its own frame, metres (lift_nb extension)
      LF_NNNN/0000.png ...   S*T subviews of one frame
      LF_NNNN/masks/0000.png S*T 0/255 masks (optional)

Frames are read on demand: `seq[i]` loads one frame; nothing else is held in memory.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import LiftDataError
from ..geometry import check_rigid, invert_rigid
from ..lightfield import LightField
from .images import read_depth_mm, read_mask, read_rgb, write_depth_mm, write_mask, write_rgb


def read_matrix(path: Path, shape: tuple[int, int], what: str) -> np.ndarray:
    """Read a whitespace-separated text matrix and check its shape and finiteness."""
    if not path.is_file():
        raise LiftDataError(f"{what} file is missing", path)
    try:
        M = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise LiftDataError(f"{what} is not a whitespace-separated numeric matrix ({exc})", path) from None
    if M.shape != shape:
        raise LiftDataError(f"{what} must be a {shape[0]}x{shape[1]} matrix, got {M.shape[0]}x{M.shape[1]}", path)
    if not np.all(np.isfinite(M)):
        raise LiftDataError(f"{what} contains NaN or infinite values", path)
    return M


def check_intrinsics(K: np.ndarray, path: Path | None) -> np.ndarray:
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0 or K[2, 0] != 0:
        raise LiftDataError(
            "camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with positive focal lengths", path
        )
    return K


def _sorted_pngs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() == ".png" and p.is_file())


@dataclass(frozen=True)
class FrameFiles:
    folder: Path
    views: list[Path]
    masks: list[Path] | None


class LiftSequence:
    """A LiFT-6DoF sequence folder, validated on open, frames loaded lazily.

    Attributes:
        root: the sequence folder.
        S, T: view grid size; baseline: metres; K: (3, 3) intrinsics.
        camera_poses: (S, T, 4, 4) camera-to-base transforms as stored.
        rig_poses: (S, T, 4, 4) camera-to-centre-camera transforms (identity at the centre).
        obj_to_cam: (N, 4, 4) ground-truth object poses in the centre camera frame, or None.
        prompt: text prompt or None; mesh_path: `object.ply` or None.

    Args:
        root: the folder.
        depth_source: "sensor" reads `depth/`, "gt" reads `depth_gt/` (synthetic data only).
    """

    format = "lift"

    def __init__(self, root: str | Path, depth_source: str = "sensor"):
        root = Path(root)
        if not root.is_dir():
            raise LiftDataError("sequence folder does not exist", root)
        if depth_source not in ("sensor", "gt"):
            raise LiftDataError(f"depth_source must be 'sensor' or 'gt', got {depth_source!r}")
        self.root = root
        self.depth_source = depth_source
        self.K = check_intrinsics(read_matrix(root / "camera_matrix.txt", (3, 3), "camera matrix"),
                                  root / "camera_matrix.txt")
        self.S, self.T, self.baseline, self.metadata = self._read_metadata(root / "metadata.json")
        self.camera_poses = self._read_camera_poses(root / "camera_poses")
        centre = self.camera_poses[self.S // 2, self.T // 2]
        self.rig_poses = invert_rigid(centre)[None, None] @ self.camera_poses
        self.frames = self._list_frames()
        self.obj_to_cam = self._read_object_poses(root / "object_poses", invert_rigid(centre))
        prompt_path = root / "gdino_prompt.txt"
        self.prompt = prompt_path.read_text().strip() if prompt_path.is_file() else None
        mesh = root / "object.ply"
        self.mesh_path = mesh if mesh.is_file() else None
        self._size: tuple[int, int] | None = None

    # --- validation on open ---------------------------------------------------------------------
    @staticmethod
    def _read_metadata(path: Path):
        if not path.is_file():
            raise LiftDataError("metadata.json is missing", path)
        try:
            meta = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise LiftDataError(f"metadata.json is not valid JSON ({exc.msg} at line {exc.lineno})", path) from None
        if not isinstance(meta, dict):
            raise LiftDataError("metadata.json must hold a JSON object", path)
        nv = meta.get("n_views")
        if (not isinstance(nv, list) or len(nv) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in nv)):
            raise LiftDataError(f"metadata.json 'n_views' must be [S, T] with positive integers, got {nv!r}", path)
        b = meta.get("x_spacing")
        if not isinstance(b, (int, float)) or isinstance(b, bool) or not np.isfinite(b) or b <= 0:
            raise LiftDataError(f"metadata.json 'x_spacing' must be a positive number (metres), got {b!r}", path)
        return nv[0], nv[1], float(b), meta

    def _read_camera_poses(self, folder: Path) -> np.ndarray:
        if not folder.is_dir():
            raise LiftDataError("camera_poses folder is missing", folder)
        files = sorted(p for p in folder.iterdir() if p.suffix == ".txt")
        if len(files) != self.S * self.T:
            raise LiftDataError(
                f"expected S*T = {self.S}*{self.T} = {self.S * self.T} camera pose files, found {len(files)}", folder)
        poses = np.stack([check_rigid(read_matrix(f, (4, 4), "camera pose"), "camera pose", f) for f in files])
        return poses.reshape(self.S, self.T, 4, 4)

    def _list_frames(self) -> list[FrameFiles]:
        folders = sorted(p for p in self.root.iterdir() if p.is_dir() and "LF_" in p.name)
        if not folders:
            raise LiftDataError("no LF_xxxx frame folders", self.root)
        frames = []
        n = self.S * self.T
        for f in folders:
            views = _sorted_pngs(f)
            if len(views) != n:
                raise LiftDataError(f"expected S*T = {n} subview PNGs, found {len(views)}", f)
            masks = None
            if (f / "masks").is_dir():
                masks = _sorted_pngs(f / "masks")
                if len(masks) != n:
                    raise LiftDataError(f"expected {n} mask PNGs, found {len(masks)}", f / "masks")
            frames.append(FrameFiles(f, views, masks))
        return frames

    def _read_object_poses(self, folder: Path, cam_from_base: np.ndarray) -> np.ndarray | None:
        if not folder.is_dir():
            return None
        poses = []
        for i in range(len(self.frames)):
            p = folder / f"{i:04d}.txt"
            poses.append(check_rigid(read_matrix(p, (4, 4), "object pose"), "object pose", p))
        return cam_from_base[None] @ np.stack(poses)

    # --- access --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[LightField]:
        for i in range(len(self)):
            yield self[i]

    @property
    def has_masks(self) -> bool:
        return all(f.masks is not None for f in self.frames)

    def depth_path(self, i: int, source: str | None = None) -> Path:
        sub = {"sensor": "depth", "gt": "depth_gt"}[source or self.depth_source]
        return self.root / sub / f"{i:04d}.png"

    def read_depth(self, i: int, source: str | None = None) -> np.ndarray | None:
        """(H, W) float32 centre-view depth in metres, or None when the file does not exist."""
        p = self.depth_path(i, source)
        return read_depth_mm(p) if p.is_file() else None

    def read_views(self, i: int) -> np.ndarray:
        """(S, T, H, W, 3) float32 views of frame i (checked for equal sizes)."""
        ff = self.frames[self._check_index(i)]
        imgs = []
        for p in ff.views:
            img = read_rgb(p)
            if imgs and img.shape != imgs[0].shape:
                raise LiftDataError(
                    f"view size {img.shape[1]}x{img.shape[0]} differs from {imgs[0].shape[1]}x{imgs[0].shape[0]} "
                    f"of {ff.views[0].name}", p)
            imgs.append(img)
        size = (imgs[0].shape[1], imgs[0].shape[0])
        if self._size is not None and size != self._size:
            raise LiftDataError(f"views are {size[0]}x{size[1]} but earlier frames are {self._size[0]}x{self._size[1]}",
                                ff.folder)
        self._size = size
        return np.stack(imgs).reshape(self.S, self.T, size[1], size[0], 3)

    def read_masks(self, i: int) -> np.ndarray | None:
        ff = self.frames[self._check_index(i)]
        if ff.masks is None:
            return None
        m = np.stack([read_mask(p) for p in ff.masks])
        return m.reshape(self.S, self.T, *m.shape[1:])

    def __getitem__(self, i: int) -> LightField:
        i = self._check_index(i)
        images = self.read_views(i)
        masks = self.read_masks(i)
        if masks is not None and masks.shape != images.shape[:4]:
            raise LiftDataError(f"masks are {masks.shape[3]}x{masks.shape[2]}, views {images.shape[3]}x{images.shape[2]}",
                                self.frames[i].folder / "masks")
        depth = self.read_depth(i)
        if depth is not None and depth.shape != images.shape[2:4]:
            raise LiftDataError(f"depth is {depth.shape[1]}x{depth.shape[0]}, views {images.shape[3]}x{images.shape[2]}",
                                self.depth_path(i))
        return LightField(
            images=images, K=self.K, baseline=self.baseline, poses=self.rig_poses, masks=masks, depth=depth,
            meta={"format": "lift", "path": str(self.frames[i].folder), "frame": i},
        )

    def _check_index(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames in {self.root}")
        return i % len(self)

    def image_size(self) -> tuple[int, int]:
        """(W, H) of the subviews (decodes one image)."""
        if self._size is None:
            img = read_rgb(self.frames[0].views[0])
            self._size = (img.shape[1], img.shape[0])
        return self._size


class LiftSequenceWriter:
    """Writes a LiFT sequence folder frame by frame (so a generator never holds all frames).

    Args:
        root: output folder (created).
        K: (3, 3) intrinsics; baseline: metres; camera_poses: (S, T, 4, 4) camera-to-base.
        prompt: written to gdino_prompt.txt; extra_metadata: merged into metadata.json.
    """

    def __init__(self, root: str | Path, K: np.ndarray, baseline: float, camera_poses: np.ndarray,
                 prompt: str | None = None, extra_metadata: dict | None = None):
        self.root = Path(root)
        camera_poses = check_rigid(camera_poses, "camera poses")
        if camera_poses.ndim != 4:
            raise LiftDataError(f"camera_poses must be (S, T, 4, 4), got {camera_poses.shape}")
        self.S, self.T = camera_poses.shape[:2]
        self.root.mkdir(parents=True, exist_ok=True)
        np.savetxt(self.root / "camera_matrix.txt", np.asarray(K, dtype=np.float64), fmt="%.10g")
        meta = {"n_views": [self.S, self.T], "x_spacing": float(baseline), **(extra_metadata or {})}
        (self.root / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
        (self.root / "camera_poses").mkdir(exist_ok=True)
        for k, P in enumerate(camera_poses.reshape(-1, 4, 4)):
            np.savetxt(self.root / "camera_poses" / f"{k:04d}.txt", P, fmt="%.12g")
        if prompt is not None:
            (self.root / "gdino_prompt.txt").write_text(prompt + "\n")

    def write_frame(self, i: int, images: np.ndarray, object_pose: np.ndarray | None = None,
                    masks: np.ndarray | None = None, depth: np.ndarray | None = None,
                    depth_gt: np.ndarray | None = None) -> None:
        """Write frame i.

        Args:
            images: (S, T, H, W, 3) float in [0, 1] or uint8.
            object_pose: (4, 4) object-to-base.
            masks: (S, T, H, W) bool; depth, depth_gt: (H, W) metres (centre view).
        """
        if images.shape[:2] != (self.S, self.T):
            raise LiftDataError(f"frame {i}: images must be ({self.S}, {self.T}, H, W, 3), got {images.shape}")
        folder = self.root / f"LF_{i:04d}"
        flat = images.reshape(-1, *images.shape[2:])
        for k, img in enumerate(flat):
            write_rgb(folder / f"{k:04d}.png", img)
        if masks is not None:
            for k, m in enumerate(masks.reshape(-1, *masks.shape[2:])):
                write_mask(folder / "masks" / f"{k:04d}.png", m)
        if object_pose is not None:
            (self.root / "object_poses").mkdir(exist_ok=True)
            np.savetxt(self.root / "object_poses" / f"{i:04d}.txt",
                       check_rigid(object_pose, f"object pose of frame {i}"), fmt="%.12g")
        if depth is not None:
            write_depth_mm(self.root / "depth" / f"{i:04d}.png", depth)
        if depth_gt is not None:
            write_depth_mm(self.root / "depth_gt" / f"{i:04d}.png", depth_gt)

    def write_mesh(self, vertices: np.ndarray, triangles: np.ndarray, colors: np.ndarray | None = None) -> Path:
        """Write object.ply (object frame, metres)."""
        from .mesh import write_mesh_ply

        return write_mesh_ply(self.root / "object.ply", vertices, triangles, colors)


def write_lift_sequence(root: str | Path, frames: list[LightField], obj_to_cam: np.ndarray | None = None,
                        camera_to_base: np.ndarray | None = None, prompt: str | None = None,
                        depth_gt: list[np.ndarray] | None = None) -> Path:
    """Write whole light fields as a LiFT sequence (convenience over LiftSequenceWriter).

    Args:
        frames: LightFields sharing K, baseline and rig poses.
        obj_to_cam: (N, 4, 4) object poses in the centre camera frame.
        camera_to_base: (4, 4) pose of the centre camera in the base frame (default identity);
            subview poses are written as camera_to_base @ rig_pose.
    """
    if not frames:
        raise LiftDataError("no frames to write")
    lf0 = frames[0]
    base = np.eye(4) if camera_to_base is None else check_rigid(camera_to_base, "camera_to_base")
    w = LiftSequenceWriter(root, lf0.K, lf0.baseline, base[None, None] @ lf0.poses, prompt=prompt)
    for i, lf in enumerate(frames):
        pose = None if obj_to_cam is None else base @ obj_to_cam[i]
        w.write_frame(i, lf.images, pose, lf.masks, lf.depth, None if depth_gt is None else depth_gt[i])
    return Path(root)
