"""Prompts (box, point, text, automatic) and the box arithmetic shared by the backends.

Boxes are `(x0, y0, x1, y1)` in pixel coordinates with OpenCV pixel centres (docs/conventions.md):
the pixels of a box are those whose centres lie in `[x0, x1] × [y0, y1]`, so the tight box of a mask
is `(min x, min y, max x, max y)` of its pixels, and a one-pixel box has x0 == x1.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import LiftDataError

PROMPT_KINDS = ("auto", "box", "point", "text")
_NUMERIC = re.compile(r"^[\s,]*[-+]?(\d+\.?\d*|\.\d+)([\s,]+[-+]?(\d+\.?\d*|\.\d+))*[\s,]*$")


@dataclass(frozen=True)
class Prompt:
    """What the user pointed at in the reference (centre) view.

    Attributes:
        kind: "auto" (no prompt), "box", "point" or "text".
        box: (x0, y0, x1, y1) pixels, for kind "box".
        point: (x, y) pixels, for kind "point".
        text: object name for the detector, for kind "text".
    """

    kind: str = "auto"
    box: tuple[float, float, float, float] | None = None
    point: tuple[float, float] | None = None
    text: str | None = None


def _numbers(values, n: int, what: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise LiftDataError(f"{what} must be {n} numbers, got {values!r}") from None
    if arr.size != n:
        raise LiftDataError(f"{what} must be {n} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise LiftDataError(f"{what} contains NaN or infinite values: {values!r}")
    return tuple(float(v) for v in arr)


def parse_prompt(prompt, width: int, height: int) -> Prompt:
    """Normalise a user prompt and check it against a width × height view.

    Args:
        prompt: None (automatic), a str (text; or "x0,y0,x1,y1" a box and "x,y" a point, in
            pixels; a comma-separated string with a number among non-numbers is refused as a
            mistyped box or point), 4 numbers (box x0, y0, x1, y1), 2 numbers (point x, y), a dict with one of the
            keys "box", "point", "text", or a Prompt.
        width, height: view size, pixels.

    Returns:
        A validated Prompt.

    Raises:
        LiftDataError: for a malformed prompt (e.g. "10,20,30,4O"), an empty text, a degenerate box (x1 < x0 or y1 < y0),
            or a box corner / point outside the image `[-0.5, W - 0.5] × [-0.5, H - 0.5]`.
    """
    if isinstance(prompt, Prompt):
        p = prompt
    elif prompt is None:
        p = Prompt("auto")
    elif isinstance(prompt, str) and _NUMERIC.match(prompt):
        values = [v for v in re.split(r"[,\s]+", prompt.strip()) if v]
        if len(values) == 4:
            p = Prompt("box", box=_numbers([float(v) for v in values], 4, "prompt box"))
        elif len(values) == 2:
            p = Prompt("point", point=_numbers([float(v) for v in values], 2, "prompt point"))
        else:
            raise LiftDataError(f"prompt {prompt!r}: numbers make a box 'x0,y0,x1,y1' or a point 'x,y', "
                                f"not {len(values)} values")
    elif isinstance(prompt, str) and _looks_numeric(prompt):
        raise LiftDataError(f"prompt {prompt!r} is neither a box 'x0,y0,x1,y1' nor a point 'x,y': "
                            f"{_first_non_number(prompt)!r} is not a number")
    elif isinstance(prompt, str):
        p = Prompt("text", text=prompt)
    elif isinstance(prompt, dict):
        keys = [k for k in ("box", "point", "text") if prompt.get(k) is not None]
        if len(keys) != 1:
            raise LiftDataError(f"a prompt dict needs exactly one of 'box', 'point', 'text', got keys {sorted(prompt)}")
        k = keys[0]
        if k == "text":
            p = Prompt("text", text=prompt[k])
        elif k == "box":
            p = Prompt("box", box=_numbers(prompt[k], 4, "prompt box"))
        else:
            p = Prompt("point", point=_numbers(prompt[k], 2, "prompt point"))
    else:
        try:
            n = np.asarray(prompt, dtype=np.float64).size
        except (TypeError, ValueError):
            raise LiftDataError(f"cannot read a prompt from {prompt!r} "
                                "(expected None, text, a box or a point)") from None
        if n == 4:
            p = Prompt("box", box=_numbers(prompt, 4, "prompt box"))
        elif n == 2:
            p = Prompt("point", point=_numbers(prompt, 2, "prompt point"))
        else:
            raise LiftDataError(f"a prompt of {n} numbers is neither a box (x0, y0, x1, y1) nor a point (x, y)")
    return _check_prompt(p, width, height)


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _looks_numeric(text: str) -> bool:
    """A comma-separated string with a number among its fields: a box or point typed wrong."""
    fields = [f.strip() for f in text.split(",")]
    return len(fields) >= 2 and any(_is_number(f) for f in fields if f)


def _first_non_number(text: str) -> str:
    return next((f.strip() for f in text.split(",") if not _is_number(f.strip())), text)


def _inside(x: float, y: float, width: int, height: int) -> bool:
    return -0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5


def _check_prompt(p: Prompt, width: int, height: int) -> Prompt:
    if p.kind not in PROMPT_KINDS:
        raise LiftDataError(f"prompt kind must be one of {PROMPT_KINDS}, got {p.kind!r}")
    if p.kind == "text":
        if not isinstance(p.text, str) or not p.text.strip():
            raise LiftDataError("text prompt is empty")
    elif p.kind == "box":
        x0, y0, x1, y1 = _numbers(p.box, 4, "prompt box")
        if x1 < x0 or y1 < y0:
            raise LiftDataError(f"prompt box {p.box} is degenerate: need x0 <= x1 and y0 <= y1")
        if not (_inside(x0, y0, width, height) and _inside(x1, y1, width, height)):
            raise LiftDataError(f"prompt box {p.box} is outside the {width}x{height} image "
                                f"(corners must lie in [-0.5, {width - 0.5}] x [-0.5, {height - 0.5}])")
        p = Prompt("box", box=(x0, y0, x1, y1))
    elif p.kind == "point":
        x, y = _numbers(p.point, 2, "prompt point")
        if not _inside(x, y, width, height):
            raise LiftDataError(f"prompt point ({x:g}, {y:g}) is outside the {width}x{height} image")
        p = Prompt("point", point=(x, y))
    return p


# --- box arithmetic ------------------------------------------------------------------------------
def mask_to_box(mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """Tight box (min x, min y, max x, max y) of an (H, W) mask's pixels, or None when it is empty."""
    ys, xs = np.nonzero(np.asarray(mask, dtype=bool))
    if xs.size == 0:
        return None
    return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


def clip_box(box, width: int, height: int) -> tuple[float, float, float, float] | None:
    """Intersect a box with the image's pixel centres [0, W-1] × [0, H-1]; None when they do not meet."""
    x0, y0, x1, y1 = box
    x0, x1 = max(x0, 0.0), min(x1, width - 1.0)
    y0, y1 = max(y0, 0.0), min(y1, height - 1.0)
    if x1 < x0 or y1 < y0:
        return None
    return float(x0), float(y0), float(x1), float(y1)


def dilate_box(box, margin_px: float, margin_frac: float, width: int, height: int):
    """Grow a box on every side by margin_px + margin_frac·(its larger side), clipped to the image."""
    x0, y0, x1, y1 = box
    m = margin_px + margin_frac * max(x1 - x0 + 1, y1 - y0 + 1)
    return clip_box((x0 - m, y0 - m, x1 + m, y1 + m), width, height)


def box_pixels(box, width: int, height: int) -> tuple[int, int, int, int]:
    """Integer pixel range (c0, r0, c1, r1), inclusive, of the pixel centres inside a box (clipped)."""
    x0, y0, x1, y1 = box
    c0, r0 = int(np.ceil(x0 - 1e-9)), int(np.ceil(y0 - 1e-9))
    c1, r1 = int(np.floor(x1 + 1e-9)), int(np.floor(y1 + 1e-9))
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, width - 1), min(r1, height - 1)
    if c1 < c0 or r1 < r0:
        raise LiftDataError(f"box {tuple(box)} holds no pixel centre of the {width}x{height} image")
    return c0, r0, c1, r1


def view_boxes(box, offsets: np.ndarray, disparity: float) -> np.ndarray:
    """Where a centre-view box lands in every view for an object at one disparity.

    A point of disparity d at (x, y) in the centre view is at (x − Δt·d, y − Δs·d) in view (s, t)
    (docs/conventions.md), so the box moves by (−Δt·d, −Δs·d).

    Args:
        box: (x0, y0, x1, y1) in the centre view, pixels.
        offsets: (..., 2) integer view offsets (Δs, Δt) = (s − s_c, t − t_c).
        disparity: pixels per view step.

    Returns:
        (..., 4) float64 boxes (not clipped).
    """
    offsets = np.asarray(offsets, dtype=np.float64)
    dx = -offsets[..., 1] * disparity
    dy = -offsets[..., 0] * disparity
    b = np.asarray(box, dtype=np.float64)
    return np.stack([b[0] + dx, b[1] + dy, b[2] + dx, b[3] + dy], axis=-1)
