"""PNG reading and writing with explicit handling of bit depth and channel count."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from .files import os_problem, read_bytes


def _quiet_imdecode(data: np.ndarray):
    """cv2.imdecode without OpenCV's own log lines on stderr for a broken file (the LiftDataError
    raised for it is the one line the user sees)."""
    import cv2

    try:
        from cv2.utils import logging as cvlog
    except ImportError:  # an OpenCV build without the logging utilities
        return cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    prev = cvlog.getLogLevel()
    cvlog.setLogLevel(cvlog.LOG_LEVEL_SILENT)
    try:
        return cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    finally:
        cvlog.setLogLevel(prev)


def _imread_raw(path: Path) -> np.ndarray:
    data = np.frombuffer(read_bytes(path, "image file"), dtype=np.uint8)
    if data.size == 0:
        raise LiftDataError("image file is empty", path)
    img = _quiet_imdecode(data)
    if img is None:
        raise LiftDataError("cannot decode image (not a valid PNG/JPEG, or truncated)", path)
    return img


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an image as (H, W, 3) float32 RGB in [0, 1].

    Handling, stated so nothing happens silently:
      * 8-bit RGB: divided by 255.
      * 16-bit RGB: divided by 65535; refused when every value is <= 255 (8-bit data in a 16-bit file).
      * RGBA (8 or 16 bit): the alpha channel is dropped.
      * single-channel grey: replicated to three channels.
      * anything else (2 channels, float or 32-bit images): refused with LiftDataError.
    """
    path = Path(path)
    img = _imread_raw(path)
    if img.dtype == np.uint8:
        scale = 255.0
    elif img.dtype == np.uint16:
        scale = 65535.0
        top = int(img[..., :3].max()) if img.ndim == 3 else int(img.max())
        if 0 < top <= 255:  # below 0.4 % of full scale everywhere: 8-bit values written as 16-bit
            raise LiftDataError(f"16-bit image whose values all lie in 0-{top}: 8-bit values saved as 16-bit? "
                                "(16-bit images are read as 0-65535; save it as 8-bit or scale it by 257)", path)
    else:
        raise LiftDataError(f"unsupported pixel type {img.dtype} (expected 8- or 16-bit)", path)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    elif img.ndim == 3 and img.shape[2] == 4:
        img = img[..., [2, 1, 0]]
    elif img.ndim == 3 and img.shape[2] == 3:
        img = img[..., ::-1]
    else:
        raise LiftDataError(f"unsupported channel count {img.shape[2] if img.ndim == 3 else 0} (expected RGB)", path)
    return np.ascontiguousarray(img, dtype=np.float32) / np.float32(scale)


def read_mask(path: str | Path) -> np.ndarray:
    """Read a binary mask PNG as (H, W) bool (nonzero = object). Colour masks use any channel."""
    path = Path(path)
    img = _imread_raw(path)
    if img.ndim == 3:
        img = img[..., :3].max(axis=2)
    return img > 0


def read_depth_mm(path: str | Path) -> np.ndarray:
    """Read a 16-bit depth PNG in millimetres as (H, W) float32 metres (0 = missing)."""
    path = Path(path)
    img = _imread_raw(path)
    if img.ndim != 2:
        raise LiftDataError(f"depth image must be single-channel, got {img.shape[2]} channels", path)
    if img.dtype != np.uint16:
        raise LiftDataError(f"depth image must be 16-bit (millimetres), got {img.dtype}", path)
    return img.astype(np.float32) / 1000.0


def image_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of an image, decoding it (PNG headers are cheap; this is used in checks)."""
    img = _imread_raw(Path(path))
    return img.shape[1], img.shape[0]


def _imwrite(path: Path, img: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise LiftDataError("cannot encode PNG", path)
    try:
        buf.tofile(str(path))
    except OSError as exc:
        raise LiftDataError(f"cannot write the image ({exc.strerror or exc})", path) from None


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    """[0, 1] float → uint8 with rounding (so k/255 survives a write/read round trip exactly)."""
    return np.clip(np.rint(np.asarray(rgb, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)


def write_rgb(path: str | Path, rgb: np.ndarray) -> None:
    """Write (H, W, 3) RGB (float in [0, 1] or uint8) as an 8-bit PNG."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise LiftDataError(f"expected (H, W, 3) RGB, got {rgb.shape}", path)
    u8 = rgb if rgb.dtype == np.uint8 else to_uint8(rgb)
    _imwrite(Path(path), np.ascontiguousarray(u8[..., ::-1]))


def write_mask(path: str | Path, mask: np.ndarray) -> None:
    """Write an (H, W) bool mask as 0/255 uint8 PNG (the LiFT dataset's format)."""
    _imwrite(Path(path), np.where(np.asarray(mask, dtype=bool), 255, 0).astype(np.uint8))


def write_depth_mm(path: str | Path, depth_m: np.ndarray) -> None:
    """Write (H, W) depth in metres as uint16 millimetres (rounded; 0 = missing, >65.535 m clipped)."""
    d = np.asarray(depth_m, dtype=np.float64)
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    _imwrite(Path(path), np.clip(np.rint(d * 1000.0), 0, 65535).astype(np.uint16))


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: str | Path, what: str = "image") -> tuple[int, int]:
    """(width, height) of an image from its PNG header (24 bytes read); other formats are decoded."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except FileNotFoundError:
        raise LiftDataError(f"{what} file is missing", path) from None
    except OSError as exc:
        raise LiftDataError(f"cannot read {what} ({os_problem(exc)})", path) from None
    if len(head) == 24 and head[:8] == _PNG_SIGNATURE and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        if w > 0 and h > 0:
            return int(w), int(h)
    return image_size(path)  # not a PNG header: let the decoder decide (and name the problem)
