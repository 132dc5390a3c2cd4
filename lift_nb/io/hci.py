"""HCI 4D light-field benchmark scenes (Honauer et al., ACCV 2016).

A scene folder holds `input_Cam000.png … input_Cam080.png` (view i at row i // T, column i % T;
the benchmark's grids are 9×9), `parameters.cfg`, and centre-view ground truth `gt_disp_lowres.pfm`
/ `gt_depth_lowres.pfm`. Other grids are read from `num_cams_y` (S) × `num_cams_x` (T) in
parameters.cfg (without it the view count must be a square); the format has one `baseline_mm` for
both directions, and the ground truth belongs to the centre view (S // 2, T // 2).

Disparity mapping. HCI renders a *sheared* rig: every camera looks parallel, but the sensors are
shifted so that the focus plane Z0 has zero disparity. The image-space shift per view step (which
is what lift_nb calls disparity, with the same sign: a point moves by −d pixels per step to the right
and per step down) is therefore

    d_hci = f·b/Z − f·b/Z0,

and `LightField.meta["disparity_offset"] = f·b/Z0` records the shear, so `f·b/(d + offset)` is depth.
The warp test in tests/io/test_hci.py checks the sign on the cotton scene.
"""

from __future__ import annotations

import configparser
import re
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..lightfield import LightField, ideal_rig_poses
from .images import read_rgb

# The benchmark's shared camera model (every scene): 100 mm lens on a 35 mm sensor.
HCI_FOCAL_MM = 100.0
HCI_SENSOR_MM = 35.0


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM file as float32 (H, W) or (H, W, 3), top row first (PFM stores bottom-up)."""
    path = Path(path)
    if not path.is_file():
        raise LiftDataError("PFM file is missing", path)
    with open(path, "rb") as fh:
        header = fh.readline().strip()
        if header not in (b"Pf", b"PF"):
            raise LiftDataError(f"not a PFM file (header {header[:10]!r})", path)
        channels = 1 if header == b"Pf" else 3
        dims = fh.readline().split()
        while dims and dims[0].startswith(b"#"):
            dims = fh.readline().split()
        try:
            w, h = int(dims[0]), int(dims[1])
            scale = float(fh.readline().strip())
        except (ValueError, IndexError):
            raise LiftDataError("malformed PFM header", path) from None
        dtype = "<f4" if scale < 0 else ">f4"
        data = np.fromfile(fh, dtype=dtype)
    if data.size != w * h * channels:
        raise LiftDataError(f"PFM holds {data.size} values, header says {w}x{h}x{channels}", path)
    shape = (h, w) if channels == 1 else (h, w, 3)
    return np.flipud(data.reshape(shape)).astype(np.float32)


def write_pfm(path: str | Path, image: np.ndarray) -> None:
    """Write float32 (H, W) or (H, W, 3), top row first, as little-endian PFM."""
    image = np.asarray(image, dtype="<f4")
    header = b"Pf" if image.ndim == 2 else b"PF"
    with open(path, "wb") as fh:
        fh.write(header + b"\n" + f"{image.shape[1]} {image.shape[0]}\n-1\n".encode())
        np.flipud(image).tofile(fh)


def read_parameters(path: Path) -> dict:
    cfg = configparser.ConfigParser()
    try:
        cfg.read_string(path.read_text())
        out = {
            "focal_length_mm": cfg.getfloat("intrinsics", "focal_length_mm"),
            "sensor_size_mm": cfg.getfloat("intrinsics", "sensor_size_mm"),
            "width": cfg.getint("intrinsics", "image_resolution_x_px"),
            "height": cfg.getint("intrinsics", "image_resolution_y_px"),
            "num_cams_x": cfg.getint("extrinsics", "num_cams_x"),
            "num_cams_y": cfg.getint("extrinsics", "num_cams_y"),
            "baseline_mm": cfg.getfloat("extrinsics", "baseline_mm"),
            "focus_distance_m": cfg.getfloat("extrinsics", "focus_distance_m"),
        }
    except (configparser.Error, ValueError) as exc:
        raise LiftDataError(f"malformed parameters.cfg ({exc})", path) from None
    return out


def is_hci_scene(path: Path) -> bool:
    return path.is_dir() and (path / "input_Cam000.png").is_file()


def read_hci_scene(root: str | Path) -> LightField:
    """Read an HCI scene as a LightField with `depth` (when gt depth exists) and meta ground truth.

    meta keys: "gt_disparity" ((H, W) float32, HCI convention = ours, see module doc) when present,
    "disparity_offset" (f·b/Z0 px, nan without parameters.cfg), "focus_distance".
    """
    root = Path(root)
    if not root.is_dir():
        raise LiftDataError("HCI scene folder does not exist", root)
    views = {}
    for p in root.iterdir():
        m = re.fullmatch(r"input_Cam(\d{3})\.png", p.name)
        if m:
            views[int(m.group(1))] = p
    if not views:
        raise LiftDataError("no input_CamNNN.png views", root)
    params = read_parameters(root / "parameters.cfg") if (root / "parameters.cfg").is_file() else None
    S = params["num_cams_y"] if params else int(round(np.sqrt(len(views))))
    T = params["num_cams_x"] if params else S
    if len(views) != S * T or sorted(views) != list(range(S * T)):
        raise LiftDataError(f"expected views input_Cam000..{S * T - 1:03d} for a {S}x{T} grid, found {len(views)}",
                            root)
    imgs = []
    for k in range(S * T):
        img = read_rgb(views[k])
        if imgs and img.shape != imgs[0].shape:
            raise LiftDataError(f"view size {img.shape[1]}x{img.shape[0]} differs from the first view's", views[k])
        imgs.append(img)
    H, W = imgs[0].shape[:2]
    focal_mm = params["focal_length_mm"] if params else HCI_FOCAL_MM
    sensor_mm = params["sensor_size_mm"] if params else HCI_SENSOR_MM
    f_px = focal_mm / sensor_mm * max(W, H)
    K = np.array([[f_px, 0, (W - 1) / 2], [0, f_px, (H - 1) / 2], [0, 0, 1]])
    baseline = params["baseline_mm"] / 1000.0 if params else float("nan")
    Z0 = params["focus_distance_m"] if params else float("nan")
    meta = {"format": "hci", "path": str(root), "scene": root.name, "focus_distance": Z0,
            "disparity_offset": f_px * baseline / Z0 if params else float("nan")}
    if (root / "gt_disp_lowres.pfm").is_file():
        meta["gt_disparity"] = read_pfm(root / "gt_disp_lowres.pfm")
    depth = read_pfm(root / "gt_depth_lowres.pfm") if (root / "gt_depth_lowres.pfm").is_file() else None
    return LightField(images=np.stack(imgs).reshape(S, T, H, W, 3), K=K, baseline=baseline,
                      poses=ideal_rig_poses(S, T, 0.0 if not params else baseline), depth=depth, meta=meta)
