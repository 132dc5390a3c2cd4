"""The LiFT-6DoF sequence folder: reader (validated on open, frames loaded lazily) and writer.

Layout (see ../shared/reference/lift6dof-paper-and-code.md §1 and docs/conventions.md)::

    SEQ/
      camera_matrix.txt      3x3 K (whitespace text), one K for all subviews
      metadata.json          {"n_views": [S, T], "x_spacing": b_metres, "y_spacing": optional (default
                             x_spacing), "centre_view": optional, must be [S // 2, T // 2], ...}
      camera_poses/VVVV.txt  S*T camera-to-base 4x4, VVVV = k = s*T + t (row-major)
      object_poses/NNNN.txt  object-to-base 4x4 per frame (NNNN = the frame's number)
      depth/NNNN.png         uint16 mm, centre view, sensor depth
      depth_gt/NNNN.png      uint16 mm, exact depth (synthetic sequences only; lift_nb extension)
      gdino_prompt.txt       text prompt for the detector
      object.ply             optional object mesh in its own frame, metres (lift_nb extension)
      LF_NNNN/0000.png ...   S*T subviews of one frame, VVVV.png as for camera_poses/
      LF_NNNN/masks/0000.png S*T 0/255 masks (optional)

What opening checks, so that nothing is silently wrong later (each problem is one LiftDataError
naming the file and what is wrong):

* frames are paired by the number in their folder name: `LF_0000`, `LF_0001`, ... without gaps;
  unpadded (`LF_2`), duplicate or stray names (`LF_0002_old`) are refused, never sorted as text;
* subview, mask and camera-pose files are named 0000 ... S*T-1 (an unpadded name would sort out of
  row-major order);
* the rig of `camera_poses/` matches `n_views`, `x_spacing` (and `y_spacing` when given): its extent
  is (T-1)·x_spacing by (S-1)·y_spacing, and every view sits at its row-major grid position (a
  baseline in millimetres, a swapped n_views or shuffled files are refused); any S×T works, the
  centre view (the reference camera, identity in `rig_poses`) is (S // 2, T // 2), for even counts
  the view just past the middle;
* every view and mask has the size of the first view (PNG headers only, nothing is decoded);
* object poses are rigid; object.ply has a valid header.

When a frame is loaded its masks are checked too (refused when empty, all foreground, or covering
most of the image border, i.e. inverted), and its depth when a method reads it (refused when all
zero or in metres instead of millimetres). `check()` decodes and validates everything.
"""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..errors import LiftDataError
from ..geometry import check_rigid, invert_rigid
from ..lightfield import LightField
from .files import link_problem, list_dir, read_text
from .images import png_size, read_depth_mm, read_mask, read_rgb, write_depth_mm, write_mask, write_rgb

# A mask covering more than this share of the image border is refused as inverted (an object mask
# touches the border along one side at most, ~1/4 of it; an inverted one covers nearly all of it).
MASK_BORDER_MAX = 0.5
# Depth (metres) whose median over the valid pixels is below this was written in metres, not mm.
DEPTH_MEDIAN_MIN = 0.02
# A depth map more than this factor off the light field's own depth (either way) is refused: measured
# on the suite's first frames, sensor depth / light-field depth is 0.99-1.10 (the shiny box the most).
DEPTH_SCALE_TOL = 1.5
# Rig check: views farther than this many spacings from their grid position are refused; the rig's
# measured extent must be within this factor of n_views × spacing. The light-field depth scales with
# the spacing (Z = f·b/d), so a spacing 10 % off puts every depth 10 % off (t_abs 12.4 against 8.1 mm
# measured); a calibrated rig's extent matches its nominal spacing far closer than 5 % (per-view
# calibration errors of ~0.1 mm on a 40 mm extent).
RIG_POSITION_TOL = 0.3
RIG_SCALE_TOL = 1.05


def _mm(metres: float) -> str:
    """Metres as millimetres for messages: 5, 0.5, 5000, 120 (no exponent)."""
    return f"{metres * 1000:.6f}".rstrip("0").rstrip(".")


def read_matrix(path: Path, shape: tuple[int, int], what: str) -> np.ndarray:
    """Read a whitespace-separated text matrix and check its shape and finiteness."""
    text = read_text(path, f"{what} file")
    try:
        M = np.loadtxt(io.StringIO(text), dtype=np.float64, ndmin=2)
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


# A principal point farther than this share of the image from its centre is a camera matrix of another
# image size (a crop or a resize the matrix did not follow); real cameras sit within a few per cent.
PRINCIPAL_POINT_TOL = 0.25
# f_x as a multiple of the image width: a 127° to a 1.4° horizontal field of view (the suite's is
# 1.9x, a 30° view; HCI's cotton 2.9x, 20°); outside it K is in other units or for other images.
FOCAL_RANGE = (0.25, 40.0)
# Objects farther than this from the camera are a unit mistake (poses in millimetres), not a scene a
# 9x9 rig with a few-millimetre baseline can measure.
MAX_OBJECT_DISTANCE_M = 50.0


def check_intrinsics_fit(K: np.ndarray, size: tuple[int, int], path: Path | None) -> None:
    """Refuse a camera matrix whose principal point lies outside the (W, H) image or far from its
    centre (the K of another image size)."""
    W, H = size
    cx, cy = float(K[0, 2]), float(K[1, 2])
    if not (0 <= cx <= W and 0 <= cy <= H):
        raise LiftDataError(f"principal point ({cx:g}, {cy:g}) px lies outside the {W}x{H} subviews: the camera "
                            "matrix is not for these images", path)
    fx = float(K[0, 0])
    if not FOCAL_RANGE[0] * W <= fx <= FOCAL_RANGE[1] * W:
        fov = 2 * np.degrees(np.arctan(W / (2 * fx)))
        raise LiftDataError(f"focal length {fx:g} px is {fx / W:.2g}x the {W} px image width (a {fov:.1f}° field of "
                            f"view; expected {FOCAL_RANGE[0]:g}-{FOCAL_RANGE[1]:g}x): is the camera matrix for "
                            "these images, in pixels?", path)
    dx, dy = abs(cx - W / 2) / W, abs(cy - H / 2) / H
    if max(dx, dy) > PRINCIPAL_POINT_TOL:
        raise LiftDataError(f"principal point ({cx:g}, {cy:g}) px is {100 * max(dx, dy):.0f} % of the image away "
                            f"from the centre of the {W}x{H} subviews (at most {100 * PRINCIPAL_POINT_TOL:.0f} %): "
                            f"is it the camera matrix of another image size (about {2 * cx:.0f}x{2 * cy:.0f})?", path)


def check_object_pose(T: np.ndarray, what: str, path=None, K: np.ndarray | None = None,
                      size: tuple[int, int] | None = None) -> np.ndarray:
    """An obj_to_cam pose in metres with the object in front of the camera (within
    MAX_OBJECT_DISTANCE_M); with K and the (W, H) size also its origin inside the image."""
    t = np.asarray(T, dtype=np.float64)[:3, 3]
    dist = float(np.linalg.norm(t))
    if dist > MAX_OBJECT_DISTANCE_M:
        raise LiftDataError(f"{what} puts the object {dist:.1f} m from the camera (more than "
                            f"{MAX_OBJECT_DISTANCE_M:g} m): poses are in metres; are these millimetres?", path)
    if t[2] <= 0:
        raise LiftDataError(f"{what} puts the object behind the camera (z = {t[2]:.4g} m): poses are obj_to_cam, "
                            "OpenCV axes (z forward)", path)
    if K is not None and size is not None:
        u, v = (K @ t)[:2] / t[2]
        W, H = size
        if not (0 <= u < W and 0 <= v < H):
            raise LiftDataError(f"{what} puts the object's origin at pixel ({u:.0f}, {v:.0f}), outside the {W}x{H} "
                                "centre view: the tracker starts from the object in view", path)
    return T


def _numbered_files(folder: Path, suffix: str, n: int, what: str) -> list[Path]:
    """The n files 0000<suffix> ... of a folder in index order; refuses other counts and names."""
    files = [p for p in list_dir(folder) if p.suffix.lower() == suffix]
    if len(files) != n:
        raise LiftDataError(f"expected S*T = {n} {what}s, found {len(files)}", folder)
    expected = [f"{k:04d}{suffix}" for k in range(n)]
    names = {p.name for p in files}
    if names != set(expected):
        bad = sorted(names - set(expected))[0]
        raise LiftDataError(f"{what}s must be named {expected[0]} ... {expected[-1]} (row-major k = s*T + t); "
                            f"found {bad!r}", folder)
    for p in files:
        if not p.is_file():
            raise LiftDataError(f"{what} {link_problem(p) or 'is a folder, expected a file'}", p)
    return [folder / name for name in expected]


@dataclass(frozen=True)
class FrameFiles:
    folder: Path
    views: list[Path]
    masks: list[Path] | None


def mask_problem(m: np.ndarray, allow_empty: bool = False) -> str | None:
    """Why a (H, W) bool object mask is implausible (empty unless `allow_empty`, all foreground,
    inverted), or None. An empty mask is the object out of sight in that view (occlusion): allowed
    from frame 1 on; frame 0 starts the track, so its centre view must show the object."""
    n = int(m.sum())
    if n == 0:
        return None if allow_empty else "mask is empty (no object pixel)"
    if n == m.size:
        return "mask is all foreground (every pixel set)"
    border = np.concatenate([m[0], m[-1], m[1:-1, 0], m[1:-1, -1]])
    share = float(border.mean())
    if share > MASK_BORDER_MAX:
        return (f"mask covers {100 * share:.0f}% of the image border: inverted? (object must be nonzero, "
                "background 0)")
    return None


def depth_problem(d: np.ndarray) -> str | None:
    """Why a (H, W) depth map in metres is implausible (all zero, or written in metres), or None."""
    valid = d[d > 0]
    if valid.size == 0:
        return "depth map is all zero (no valid depth)"
    med = float(np.median(valid))
    if med < DEPTH_MEDIAN_MIN:
        return (f"depth values are {1000 * med:.0f} mm (median): depth PNGs hold uint16 millimetres "
                "(is it written in metres?)")
    return None


class LiftSequence:
    """A LiFT-6DoF sequence folder, validated on open, frames loaded lazily (see the module docstring).

    Attributes:
        root: the sequence folder.
        S, T: view grid size; baseline: metres (x_spacing); y_spacing: metres (x_spacing when not
            given); K: (3, 3) intrinsics.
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
            raise LiftDataError("sequence folder does not exist" if not root.exists() else
                                "expected a sequence folder, found a file", root)
        if depth_source not in ("sensor", "gt"):
            raise LiftDataError(f"depth_source must be 'sensor' or 'gt', got {depth_source!r}")
        self.root = root
        self.depth_source = depth_source
        self.K = check_intrinsics(read_matrix(root / "camera_matrix.txt", (3, 3), "camera matrix"),
                                  root / "camera_matrix.txt")
        self.S, self.T, self.baseline, self.y_spacing, self.metadata = self._read_metadata(root / "metadata.json")
        self.camera_poses = self._read_camera_poses(root / "camera_poses")
        centre = self.camera_poses[self.S // 2, self.T // 2]
        self.rig_poses = invert_rigid(centre)[None, None] @ self.camera_poses
        self._check_rig(root / "camera_poses")
        self.frames = self._list_frames()
        self._size: tuple[int, int] = self._check_image_sizes()
        check_intrinsics_fit(self.K, self._size, root / "camera_matrix.txt")
        self.obj_to_cam = self._read_object_poses(root / "object_poses", invert_rigid(centre))
        prompt_path = root / "gdino_prompt.txt"
        self.prompt = read_text(prompt_path, "prompt file").strip() if prompt_path.is_file() else None
        mesh = root / "object.ply"
        self.mesh_path = mesh if mesh.exists() else None
        if self.mesh_path is not None:
            from .mesh import check_ply_header

            check_ply_header(mesh)
        self._mesh_points: np.ndarray | None = None

    # --- validation on open ---------------------------------------------------------------------
    @staticmethod
    def _read_metadata(path: Path):
        text = read_text(path, "metadata.json")
        try:
            meta = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LiftDataError(f"metadata.json is not valid JSON ({exc.msg} at line {exc.lineno})", path) from None
        if not isinstance(meta, dict):
            raise LiftDataError("metadata.json must hold a JSON object", path)
        nv = meta.get("n_views")
        if (not isinstance(nv, list) or len(nv) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in nv)):
            raise LiftDataError(f"metadata.json 'n_views' must be [S, T] with positive integers, got {nv!r}", path)

        def spacing(key):
            b = meta.get(key)
            if not isinstance(b, (int, float)) or isinstance(b, bool) or not np.isfinite(b) or b <= 0:
                raise LiftDataError(f"metadata.json '{key}' must be a positive number (metres), got {b!r}", path)
            return float(b)

        bx = spacing("x_spacing")
        by = spacing("y_spacing") if "y_spacing" in meta else bx
        S, T = nv
        cv = meta.get("centre_view")
        if cv is not None and (not isinstance(cv, list) or list(cv) != [S // 2, T // 2]):
            raise LiftDataError(
                f"metadata.json 'centre_view' is {cv!r}, but lift_nb's centre view of a {S}x{T} grid is "
                f"[{S // 2}, {T // 2}] (S // 2, T // 2; docs/conventions.md): re-index the views so that the "
                "reference camera sits there", path)
        return S, T, bx, by, meta

    def _read_camera_poses(self, folder: Path) -> np.ndarray:
        if not folder.is_dir():
            raise LiftDataError("camera_poses folder is missing", folder)
        files = _numbered_files(folder, ".txt", self.S * self.T, "camera pose file")
        poses = np.stack([check_rigid(read_matrix(f, (4, 4), "camera pose"), "camera pose", f) for f in files])
        return poses.reshape(self.S, self.T, 4, 4)

    def _check_rig(self, folder: Path) -> None:
        """camera_poses/ against n_views and the spacings (see the module docstring)."""
        S, T, bx, by = self.S, self.T, self.baseline, self.y_spacing
        off = self.rig_poses[..., :3, 3]  # view centres in the centre camera frame
        meta = f"n_views [{S}, {T}], x_spacing {_mm(bx)} mm" + (
            f", y_spacing {_mm(by)} mm" if "y_spacing" in self.metadata else "")
        for axis, n, b, key in ((0, T, bx, "x_spacing"), (1, S, by, "y_spacing" if "y_spacing" in self.metadata
                                                            else "x_spacing")):
            if n < 2:
                continue
            span = float(off[..., axis].max() - off[..., axis].min())
            want = (n - 1) * b
            if not want / RIG_SCALE_TOL <= span <= want * RIG_SCALE_TOL:
                hint = (" (or give y_spacing for a rig whose rows are spaced differently)"
                        if axis == 1 and "y_spacing" not in self.metadata else "")
                raise LiftDataError(
                    f"the rig of camera_poses/ spans {_mm(span)} mm {'horizontally' if axis == 0 else 'vertically'}"
                    f", but metadata.json ({meta}) says {n - 1} steps of {_mm(b)} mm = {_mm(want)} mm: "
                    f"check n_views and {key} (metres) in metadata.json{hint}", folder)
        s = np.arange(S)[:, None] - S // 2
        t = np.arange(T)[None, :] - T // 2
        want = np.stack(np.broadcast_arrays(t * bx, s * by, np.zeros((S, T))), -1)
        err = np.linalg.norm(off - want, axis=-1) / min(bx, by)
        if err.max() > RIG_POSITION_TOL:
            si, ti = np.unravel_index(int(np.argmax(err)), err.shape)
            k = si * T + ti
            x, y, z = off[si, ti] * 1000
            hint = "" if "y_spacing" in self.metadata or S < 2 else ", or is y_spacing missing"
            raise LiftDataError(
                f"view {k} (s={si}, t={ti}) sits at ({x:.1f}, {y:.1f}, {z:.1f}) mm from the centre view, but a "
                f"row-major {S}x{T} grid ({meta}) puts it at ({want[si, ti, 0] * 1000:.1f}, "
                f"{want[si, ti, 1] * 1000:.1f}, 0) mm: are the files shuffled, or n_views wrong{hint}?",
                folder / f"{k:04d}.txt")

    def _list_frames(self) -> list[FrameFiles]:
        entries = [p for p in list_dir(self.root, "sequence folder") if "LF_" in p.name]
        if not entries:
            raise LiftDataError("no LF_xxxx frame folders", self.root)
        numbered = {}
        for p in entries:
            m = re.fullmatch(r"LF_(\d+)", p.name)
            if m is None or p.name != f"LF_{int(m[1]):04d}":
                raise LiftDataError("not a frame folder name: frames are LF_NNNN, numbered from LF_0000 with 4 "
                                    "or more digits (e.g. LF_0002); rename it or move it out of the sequence", p)
            if not p.is_dir():
                raise LiftDataError(link_problem(p) or "is a file, expected a frame folder", p)
            numbered[int(m[1])] = p
        numbers = sorted(numbered)
        if numbers != list(range(len(numbers))):
            gap = next(i for i in range(len(numbers) + 1) if i not in numbered)
            raise LiftDataError(f"frames must be LF_0000 ... LF_{len(numbers) - 1:04d} without gaps: LF_{gap:04d} is "
                                f"missing (found {len(numbers)} frame folders up to LF_{numbers[-1]:04d})", self.root)
        frames = []
        n = self.S * self.T
        for i in numbers:
            f = numbered[i]
            views = _numbered_files(f, ".png", n, "subview PNG")
            masks = None
            if (f / "masks").is_dir():
                masks = _numbered_files(f / "masks", ".png", n, "mask PNG")
            frames.append(FrameFiles(f, views, masks))
        return frames

    def _check_image_sizes(self) -> tuple[int, int]:
        """Every view and mask against the first view's size (PNG headers only)."""
        first = self.frames[0].views[0]
        size = png_size(first, "subview")
        for ff in self.frames:
            for p in ff.views:
                wh = png_size(p, "subview")
                if wh != size:
                    raise LiftDataError(f"view size {wh[0]}x{wh[1]} differs from {size[0]}x{size[1]} of "
                                        f"{first.parent.name}/{first.name}", p)
            for p in ff.masks or ():
                wh = png_size(p, "mask")
                if wh != size:
                    raise LiftDataError(f"mask is {wh[0]}x{wh[1]} but the views are {size[0]}x{size[1]}", p)
        return size

    def _read_object_poses(self, folder: Path, cam_from_base: np.ndarray) -> np.ndarray | None:
        if not folder.is_dir():
            return None
        extra = sorted(p.name for p in list_dir(folder, "object_poses/") if p.suffix == ".txt"
                       and p.stem.isdigit() and int(p.stem) >= len(self.frames))
        if extra:  # a pose for a frame that is not there: frames missing, or poses of another sequence
            raise LiftDataError(f"object pose {extra[0]} is for a frame past the sequence's {len(self.frames)} "
                                "(LF_ folders missing, or poses of another sequence?)", folder)
        poses = []
        for i in range(len(self.frames)):
            p = folder / f"{i:04d}.txt"
            poses.append(check_rigid(read_matrix(p, (4, 4), "object pose"), "object pose", p))
        out = cam_from_base[None] @ np.stack(poses)
        for i, T in enumerate(out):
            check_object_pose(T, "object pose", folder / f"{i:04d}.txt")
        return out

    # --- access --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[LightField]:
        for i in range(len(self)):
            yield self[i]

    @property
    def has_masks(self) -> bool:
        return all(f.masks is not None for f in self.frames)

    @property
    def centre_index(self) -> int:
        """Flat index k = s*T + t of the centre view (s, t) = (S // 2, T // 2)."""
        return (self.S // 2) * self.T + self.T // 2

    @property
    def spacing(self) -> tuple[float, float]:
        """(y_spacing, x_spacing) in metres, as metadata.json states them (checked against the poses)."""
        return self.y_spacing, self.baseline

    def depth_path(self, i: int, source: str | None = None) -> Path:
        sub = {"sensor": "depth", "gt": "depth_gt"}[source or self.depth_source]
        return self.root / sub / f"{i:04d}.png"

    def read_depth(self, i: int, source: str | None = None) -> np.ndarray | None:
        """(H, W) float32 centre-view depth in metres, or None when the file does not exist. Refused
        (LiftDataError naming the frame and file) when its size differs from the views', when it is
        all zero, or when it was written in metres."""
        p = self.depth_path(i, source)
        if not p.exists():
            return None
        d = read_depth_mm(p)
        W, H = self._size
        if d.shape != (H, W):
            raise LiftDataError(f"frame {i}: depth is {d.shape[1]}x{d.shape[0]}, views {W}x{H}", p)
        problem = depth_problem(d)
        if problem:
            raise LiftDataError(f"frame {i}: {problem}", p)
        return d

    def read_view(self, i: int, k: int) -> np.ndarray:
        """(H, W, 3) float32 subview k (= s*T + t) of frame i."""
        p = self.frames[self._check_index(i)].views[k]
        img = read_rgb(p)
        W, H = self._size
        if img.shape[:2] != (H, W):
            raise LiftDataError(f"view size {img.shape[1]}x{img.shape[0]} differs from {W}x{H} of the first view", p)
        return img

    def read_mask(self, i: int, k: int) -> np.ndarray | None:
        """(H, W) bool mask k of frame i, or None without masks; refused when implausible (see
        mask_problem: an empty mask is the object out of sight, except in frame 0's centre view)."""
        ff = self.frames[self._check_index(i)]
        if ff.masks is None:
            return None
        p = ff.masks[k]
        m = read_mask(p)
        W, H = self._size
        if m.shape != (H, W):
            raise LiftDataError(f"frame {i}: mask is {m.shape[1]}x{m.shape[0]} but the views are {W}x{H}", p)
        problem = mask_problem(m, allow_empty=i > 0 or k != self.centre_index)
        if problem:
            raise LiftDataError(f"frame {i}: {problem}" + (": the first frame must show the object (it starts "
                                                           "the track)" if i == 0 and not m.any() else ""), p)
        return m

    def read_views(self, i: int) -> np.ndarray:
        """(S, T, H, W, 3) float32 views of frame i (checked for equal sizes)."""
        i = self._check_index(i)
        W, H = self._size
        imgs = [self.read_view(i, k) for k in range(self.S * self.T)]
        return np.stack(imgs).reshape(self.S, self.T, H, W, 3)

    def read_masks(self, i: int) -> np.ndarray | None:
        """(S, T, H, W) bool masks of frame i, or None (each checked as in read_mask)."""
        i = self._check_index(i)
        if self.frames[i].masks is None:
            return None
        W, H = self._size
        return np.stack([self.read_mask(i, k) for k in range(self.S * self.T)]).reshape(self.S, self.T, H, W)

    def load(self, i: int, depth: bool = True) -> LightField:
        """Frame i as a LightField; depth=False leaves the depth map unread (None)."""
        i = self._check_index(i)
        return LightField(
            images=self.read_views(i), K=self.K, baseline=self.baseline, poses=self.rig_poses,
            masks=self.read_masks(i), depth=self.read_depth(i) if depth else None,
            meta={"format": "lift", "path": str(self.frames[i].folder), "frame": i},
        )

    def __getitem__(self, i: int) -> LightField:
        return self.load(i)

    def _check_index(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames in {self.root}")
        return i % len(self)

    def image_size(self) -> tuple[int, int]:
        """(W, H) of the subviews (from the PNG headers, checked on open)."""
        return self._size

    def scale_problems(self, i: int = 0, sources=("sensor", "gt"), pose: bool = True) -> list[tuple[str, str]]:
        """[(path, problem)] of frame i's depth maps (of `sources`, where present) and, with `pose`,
        its ground-truth object pose, whose scale disagrees with the light field's own depth
        (Z = f_x·b/d, estimated once) by more than DEPTH_SCALE_TOL: depth PNGs in centimetres or at
        TUM's 5000 per metre, poses in centimetres (within the 50 m of check_object_pose), or a K /
        x_spacing of other images. The pose is compared over the object's mask (needs masks);
        nothing is compared where the light field has too little confident texture."""
        from ..disparity.structure_tensor import depth_ratio, quick_depth

        depths = {src: d for src in sources if (d := self.read_depth(i, src)) is not None}
        pose = pose and self.obj_to_cam is not None and self.frames[i].masks is not None
        if not depths and not pose:
            return []
        lf = self.load(i, depth=False)
        Z = quick_depth(lf)
        if Z is None:
            return []
        problems = []
        for src, depth in depths.items():
            found = depth_ratio(Z, depth, lf.centre_mask())
            if found is not None and not 1 / DEPTH_SCALE_TOL <= found[0] <= DEPTH_SCALE_TOL:
                ratio, z_lf = found
                problems.append((str(self.depth_path(i, src)), (
                    f"frame {i}: the depth map is {ratio:.2f}x the depth the light field measures (median "
                    f"{1000 * ratio * z_lf:.0f} mm against {1000 * z_lf:.0f} mm from K, x_spacing and the views): "
                    "depth PNGs hold uint16 millimetres (centimetres? TUM's 5000 per metre?), or K / x_spacing "
                    "belong to other images")))
        if pose:
            z_pose = float(self.obj_to_cam[i][2, 3])
            found = depth_ratio(Z, np.full((lf.H, lf.W), z_pose, np.float32), lf.centre_mask())
            if found is not None and not 1 / DEPTH_SCALE_TOL <= found[0] <= DEPTH_SCALE_TOL:
                problems.append((str(self.root / "object_poses" / f"{i:04d}.txt"), (
                    f"frame {i}: the object pose puts the object at z = {1000 * z_pose:.0f} mm, {found[0]:.2f}x the "
                    f"depth the light field measures on its mask ({1000 * found[1]:.0f} mm from K, x_spacing and "
                    "the views): poses are in metres (centimetres?), or K / x_spacing belong to other images")))
        return problems

    def check_scales(self, i: int = 0, sources=("sensor", "gt"), pose: bool = True) -> None:
        """:meth:`scale_problems`, the first one raised (LiftDataError naming its file)."""
        problems = self.scale_problems(i, sources, pose)
        if problems:
            raise LiftDataError(problems[0][1], problems[0][0])

    def mesh_points(self) -> np.ndarray | None:
        """(N, 3) vertices of object.ply (metres; read once and checked), or None without a mesh."""
        if self.mesh_path is None:
            return None
        if self._mesh_points is None:
            from .mesh import check_model_points, read_mesh_vertices

            self._mesh_points = check_model_points(read_mesh_vertices(self.mesh_path), self.mesh_path)
        return self._mesh_points

    def check(self, log: Callable[[str], None] | None = None) -> dict:
        """Decode and validate everything: every view, mask and depth map (both sources where present)
        of every frame, and the mesh. Returns {"problems": [(path, problem), ...], "decoded": {...}}
        (poses and headers were checked on open)."""
        problems: list[tuple[str, str]] = []
        counts = {"views": 0, "masks": 0, "depth": 0, "depth_gt": 0, "object poses": 0 if self.obj_to_cam is None
                  else len(self), "camera poses": self.S * self.T}

        def attempt(what, fn):
            try:
                out = fn()
                counts[what] += 1
                return out
            except LiftDataError as exc:
                problems.append((str(exc.path or self.root), exc.problem))

        hidden = []  # frames whose masks are all empty: the object out of sight
        for i, ff in enumerate(self.frames):
            seen = False
            for k in range(self.S * self.T):
                attempt("views", lambda: self.read_view(i, k))
                if ff.masks is not None:
                    m = attempt("masks", lambda: self.read_mask(i, k))
                    seen = seen or m is None or bool(m.any())
            if ff.masks is not None and not seen:
                hidden.append(i)
            for source, key in (("sensor", "depth"), ("gt", "depth_gt")):
                if self.depth_path(i, source).exists():
                    attempt(key, lambda: self.read_depth(i, source))
            if log and (i + 1) % 10 == 0:
                log(f"checked {i + 1}/{len(self)} frames")
        problems += self.scale_problems(0)  # frame 0's depth maps and pose against the light field
        if self.mesh_path is not None:
            counts["mesh"] = 0
            attempt("mesh", self.mesh_points)
        if len(hidden) > len(self) // 2:  # a few hidden frames are occlusion; most of them a writing mistake
            problems.append((str(self.root), f"the masks are empty in {len(hidden)} of {len(self)} frames (the "
                                             "object out of sight that often? masks hold object > 0)"))
        return {"problems": problems, "decoded": counts, "hidden_frames": hidden}


def rig_row_spacing(camera_poses: np.ndarray) -> float | None:
    """Metres between neighbouring view rows of (S, T, 4, 4) camera poses (median step of the view
    centres along the centre camera's y axis), or None for a single row."""
    S, T = camera_poses.shape[:2]
    if S < 2:
        return None
    off = (invert_rigid(camera_poses[S // 2, T // 2])[None, None] @ camera_poses)[..., 1, 3]
    return float(np.median(np.abs(np.diff(off, axis=0))))


class LiftSequenceWriter:
    """Writes a LiFT sequence folder frame by frame (so a generator never holds all frames).

    Args:
        root: output folder (created).
        K: (3, 3) intrinsics; baseline: metres between view columns (x_spacing);
        camera_poses: (S, T, 4, 4) camera-to-base.
        prompt: written to gdino_prompt.txt; extra_metadata: merged into metadata.json.
        y_spacing: metres between view rows. None: measured from camera_poses, and written only when
            it differs from the baseline (so a square rig's metadata.json stays as the dataset's).
    """

    def __init__(self, root: str | Path, K: np.ndarray, baseline: float, camera_poses: np.ndarray,
                 prompt: str | None = None, extra_metadata: dict | None = None, y_spacing: float | None = None):
        self.root = Path(root)
        camera_poses = check_rigid(camera_poses, "camera poses")
        if camera_poses.ndim != 4:
            raise LiftDataError(f"camera_poses must be (S, T, 4, 4), got {camera_poses.shape}")
        self.S, self.T = camera_poses.shape[:2]
        meta = {"n_views": [self.S, self.T], "x_spacing": float(baseline), **(extra_metadata or {})}
        if y_spacing is None and "y_spacing" not in meta:
            by = rig_row_spacing(camera_poses)
            if by is not None and np.isfinite(baseline) and abs(by - baseline) > 1e-6 * max(baseline, 1e-9):
                y_spacing = by
        if y_spacing is not None:
            meta["y_spacing"] = float(y_spacing)
        self.root.mkdir(parents=True, exist_ok=True)
        np.savetxt(self.root / "camera_matrix.txt", np.asarray(K, dtype=np.float64), fmt="%.10g")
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
        frames: LightFields sharing K, baseline and rig poses (a row spacing other than the baseline
            is measured from the poses and written as y_spacing).
        obj_to_cam: (N, 4, 4) object poses in the centre camera frame.
        camera_to_base: (4, 4) pose of the centre camera in the base frame (default identity);
            subview poses are written as camera_to_base @ rig_pose.
    """
    if not frames:
        raise LiftDataError("no frames to write")
    lf0 = frames[0]
    base = np.eye(4) if camera_to_base is None else check_rigid(camera_to_base, "camera_to_base")
    w = LiftSequenceWriter(root, lf0.K, lf0.baseline, base[None, None] @ lf0.poses, prompt=prompt)  # y: from poses
    for i, lf in enumerate(frames):
        pose = None if obj_to_cam is None else base @ obj_to_cam[i]
        w.write_frame(i, lf.images, pose, lf.masks, lf.depth, None if depth_gt is None else depth_gt[i])
    return Path(root)
