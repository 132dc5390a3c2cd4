"""Procedural textures: images drawn in code, and how surfaces look them up in their own frame.

Albedo is a function of the surface point in the frame of the part it belongs to (object
coordinates for the tracked object, base coordinates for the background), so every subview sees
the same colour at the same surface point. Images are linear RGB in [0, 1] and are mip-mapped:
each lookup picks the pyramid level that matches the pixel footprint on the surface, so a texture
is neither aliased at the tiny test size nor blurred at the default size.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1 / 2.4) - 0.055).astype(np.float32)


# --- image generators (authored in sRGB, stored linear) -------------------------------------------
def fractal_noise(rng: np.random.Generator, h: int, w: int, cells: int = 4, octaves: int = 4,
                  persistence: float = 0.5) -> np.ndarray:
    """(h, w) float32 smooth value noise in about [0, 1]: random lattices upsampled bicubically and summed."""
    import cv2

    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = cells * 2 ** o
        grid = rng.random((max(2, int(n * h / max(h, w))) + 1, n + 1)).astype(np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= persistence
    out /= total
    lo, hi = np.percentile(out.reshape(-1)[::13], [1, 99])  # a subsample is plenty for the range
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0, 1)


def random_colour(rng: np.random.Generator, sat=(0.55, 0.95), val=(0.55, 0.95)) -> np.ndarray:
    """A saturated sRGB colour (3,) in [0, 1]."""
    import colorsys

    return np.array(colorsys.hsv_to_rgb(rng.random(), rng.uniform(*sat), rng.uniform(*val)))


class Canvas:
    """A uint8 RGB drawing surface at 2x resolution (drawn anti-aliased, downsampled on export).

    Coordinates are in output pixels; colours are sRGB triples in [0, 1].
    """

    def __init__(self, w: int, h: int, colour=(1.0, 1.0, 1.0)):
        self.w, self.h = w, h
        self.img = np.empty((2 * h, 2 * w, 3), np.uint8)
        self.img[:] = self._c(colour)

    @staticmethod
    def _c(colour):
        return tuple(int(round(255 * float(v))) for v in colour)

    def _p(self, x, y):
        return int(round(2 * x)), int(round(2 * y))

    def rect(self, x0, y0, x1, y1, colour, thickness=-1):
        import cv2

        cv2.rectangle(self.img, self._p(x0, y0), self._p(x1, y1), self._c(colour),
                      thickness if thickness < 0 else 2 * thickness, cv2.LINE_AA)

    def circle(self, x, y, r, colour, thickness=-1):
        import cv2

        cv2.circle(self.img, self._p(x, y), int(round(2 * r)), self._c(colour),
                   thickness if thickness < 0 else 2 * thickness, cv2.LINE_AA)

    def ellipse(self, x, y, ax, ay, angle, colour, thickness=-1):
        import cv2

        cv2.ellipse(self.img, self._p(x, y), (int(round(2 * ax)), int(round(2 * ay))), angle, 0, 360,
                    self._c(colour), thickness if thickness < 0 else 2 * thickness, cv2.LINE_AA)

    def poly(self, pts, colour):
        import cv2

        p = (np.asarray(pts, dtype=np.float64) * 2).round().astype(np.int32)
        cv2.fillPoly(self.img, [p], self._c(colour), cv2.LINE_AA)

    def line(self, x0, y0, x1, y1, colour, thickness=1):
        import cv2

        cv2.line(self.img, self._p(x0, y0), self._p(x1, y1), self._c(colour), max(1, 2 * thickness), cv2.LINE_AA)

    def text(self, s: str, x, y, height, colour, thickness=None, font=None):
        """Text with its baseline-left corner at (x, y), about `height` pixels tall."""
        import cv2

        font = cv2.FONT_HERSHEY_DUPLEX if font is None else font
        scale = 2 * height / 22.0  # Hershey duplex capitals are about 22 px tall at scale 1
        th = max(1, int(round(2 * (thickness if thickness is not None else height / 8))))
        cv2.putText(self.img, s, self._p(x, y), font, scale, self._c(colour), th, cv2.LINE_AA)

    def text_width(self, s: str, height, thickness=None) -> float:
        import cv2

        scale = 2 * height / 22.0
        th = max(1, int(round(2 * (thickness if thickness is not None else height / 8))))
        (tw, _), _ = cv2.getTextSize(s, cv2.FONT_HERSHEY_DUPLEX, scale, th)
        return tw / 2

    def modulate(self, gain: np.ndarray):
        """Multiply by an (h, w) gain (paper grain, dirt)."""
        import cv2

        big = cv2.resize(gain.astype(np.float32), (2 * self.w, 2 * self.h), interpolation=cv2.INTER_LINEAR)
        self.img = np.clip(self.img * big[..., None], 0, 255).astype(np.uint8)

    def linear(self) -> np.ndarray:
        """(h, w, 3) float32 linear RGB."""
        import cv2

        small = cv2.resize(self.img, (self.w, self.h), interpolation=cv2.INTER_AREA)
        return srgb_to_linear(small.astype(np.float32) / 255.0)


def wood_image(rng: np.random.Generator, w: int, h: int, planks: int = 6) -> np.ndarray:
    """Table top: planks running along the image's u axis, grain lines, knots. Linear RGB (h, w, 3)."""
    v = np.linspace(0, 1, h, dtype=np.float32)[:, None]
    u = np.linspace(0, 1, w, dtype=np.float32)[None, :]
    n1 = fractal_noise(rng, h, w, cells=3, octaves=4)
    n2 = fractal_noise(rng, h, w, cells=12, octaves=3)
    plank = np.minimum(np.floor(v * planks).astype(np.int64), planks - 1)  # (h, 1)
    offs = rng.random(planks).astype(np.float32)
    tone = (0.85 + 0.3 * offs[plank]).astype(np.float32)                    # (h, 1)
    phase = (v * planks * 9 + offs[plank] * 7).astype(np.float32)           # (h, 1)
    grain = 0.5 + 0.5 * np.sin(np.float32(2 * np.pi) * (phase + 2.5 * n1 + 0.6 * u))
    grain = grain * grain * grain
    t = np.clip(0.55 * grain + 0.35 * n2, 0, 1)
    seam = (np.abs((v * planks) - np.round(v * planks)) < 0.012).astype(np.float32)  # (h, 1)
    shade = tone * (1 - 0.55 * seam)
    base = np.array([0.58, 0.40, 0.24], np.float32)
    dark = np.array([0.36, 0.22, 0.12], np.float32)
    img = (base + (dark - base) * t[..., None]) * shade[..., None]
    return srgb_to_linear(np.clip(img, 0, 1))


def wallpaper_image(rng: np.random.Generator, w: int, h: int, px_per_m: float) -> np.ndarray:
    """Back wall: a damask-like repeating pattern on a tinted paper, with two posters. Linear RGB."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32) / px_per_m
    period = 0.06
    a = np.sin(2 * np.pi * xx / period) * np.sin(2 * np.pi * yy / period)
    b = np.cos(2 * np.pi * (xx + yy) / (0.7 * period))
    motif = np.clip(0.5 + 0.35 * a + 0.2 * b, 0, 1)
    paper = np.array([0.78, 0.74, 0.64], np.float32)
    ink = np.array([0.50, 0.56, 0.62], np.float32)
    n = fractal_noise(rng, h, w, cells=6, octaves=4)
    img = paper * (1 - 0.45 * motif[..., None]) + ink * 0.45 * motif[..., None]
    img *= (0.9 + 0.15 * n)[..., None]
    c = Canvas(w, h)
    c.img[:] = (np.clip(img, 0, 1) * 255).astype(np.uint8).repeat(2, 0).repeat(2, 1)
    for k in range(2):  # posters
        pw, ph = 0.20 * px_per_m, 0.26 * px_per_m
        x0 = (0.15 + 0.5 * k + 0.1 * rng.random()) * w - pw / 2
        y0 = (0.12 + 0.1 * rng.random()) * h
        bg = random_colour(rng, val=(0.7, 0.95))
        c.rect(x0, y0, x0 + pw, y0 + ph, bg)
        for _ in range(6):
            col = random_colour(rng)
            cx, cy = x0 + pw * rng.uniform(0.15, 0.85), y0 + ph * rng.uniform(0.15, 0.7)
            if rng.random() < 0.5:
                c.circle(cx, cy, pw * rng.uniform(0.05, 0.2), col)
            else:
                s = pw * rng.uniform(0.05, 0.2)
                c.rect(cx - s, cy - s * 0.6, cx + s, cy + s * 0.6, col)
        c.text(["GALLERY", "LIGHT"][k], x0 + 0.08 * pw, y0 + 0.92 * ph, 0.09 * ph, (0.1, 0.1, 0.12))
    return c.linear()


def sticker_face(rng: np.random.Generator, w: int, h: int, label: str, base=None) -> np.ndarray:
    """A colourful printed face: base colour, geometric stickers, a big label (breaks symmetry)."""
    base = random_colour(rng, sat=(0.4, 0.8), val=(0.6, 0.9)) if base is None else np.asarray(base)
    c = Canvas(w, h, base)
    s = min(w, h)
    for _ in range(7):
        col = random_colour(rng)
        x, y = rng.uniform(0.1, 0.9) * w, rng.uniform(0.1, 0.9) * h
        kind = rng.integers(3)
        if kind == 0:
            c.circle(x, y, s * rng.uniform(0.06, 0.16), col)
        elif kind == 1:
            r = s * rng.uniform(0.05, 0.14)
            c.rect(x - r, y - r * 0.7, x + r, y + r * 0.7, col)
        else:
            r = s * rng.uniform(0.08, 0.18)
            ang = rng.uniform(0, 2 * np.pi)
            c.poly([[x + r * np.cos(ang + k * 2.094), y + r * np.sin(ang + k * 2.094)] for k in range(3)], col)
    for k in range(3):
        y = h * (0.15 + 0.3 * k + 0.05 * rng.random())
        c.line(0.05 * w, y, 0.95 * w, y + 0.1 * h * rng.uniform(-1, 1), random_colour(rng, val=(0.2, 0.5)),
               thickness=max(1, s // 60))
    th = 0.42 * s
    tw = c.text_width(label, th)
    c.text(label, (w - tw) / 2, (h + th) / 2, th, (0.08, 0.08, 0.1))
    c.modulate(0.92 + 0.12 * fractal_noise(rng, h, w, cells=8, octaves=3))
    return c.linear()


def teabox_faces(rng: np.random.Generator, px_per_m: float, size) -> dict:
    """Printed tea-box artwork for the six faces of a box of size (sx, sy, sz) metres (standing, z up)."""
    sx, sy, sz = size
    green, cream, gold, dark = (0.13, 0.45, 0.25), (0.96, 0.93, 0.82), (0.85, 0.68, 0.25), (0.08, 0.18, 0.1)
    px = lambda m: max(8, int(round(m * px_per_m)))  # noqa: E731
    faces = {}
    # Front (-y): brand, cup, leaves.
    w, h = px(sx), px(sz)
    c = Canvas(w, h, green)
    c.rect(0.06 * w, 0.05 * h, 0.94 * w, 0.95 * h, cream, thickness=max(1, w // 50))
    c.text("LIFT", 0.12 * w, 0.24 * h, 0.16 * h, cream)
    c.text("TEA", 0.16 * w, 0.40 * h, 0.13 * h, gold)
    c.ellipse(0.5 * w, 0.66 * h, 0.26 * w, 0.06 * h, 0, cream)            # saucer
    c.poly([[0.3 * w, 0.56 * h], [0.7 * w, 0.56 * h], [0.62 * w, 0.66 * h], [0.38 * w, 0.66 * h]], cream)
    c.circle(0.74 * w, 0.59 * h, 0.05 * w, cream, thickness=max(1, w // 60))
    for k in range(4):
        c.ellipse((0.2 + 0.2 * k) * w, 0.84 * h, 0.07 * w, 0.025 * h, 30 + 25 * k, (0.3, 0.65, 0.3))
    c.text("organic green", 0.14 * w, 0.93 * h, 0.035 * h, cream, thickness=1)
    faces["-y"] = c
    # Back (+y): barcode and small print.
    c = Canvas(w, h, cream)
    for k in range(9):
        c.line(0.1 * w, (0.1 + 0.05 * k) * h, (0.5 + 0.4 * rng.random()) * w, (0.1 + 0.05 * k) * h, dark, 1)
    x = 0.2 * w
    while x < 0.8 * w:
        bw = rng.choice([1, 2, 3]) * w / 200
        c.rect(x, 0.7 * h, x + bw, 0.88 * h, (0, 0, 0))
        x += bw + rng.choice([1, 2]) * w / 200
    c.text("20 BAGS", 0.15 * w, 0.64 * h, 0.06 * h, green)
    faces["+y"] = c
    # Sides (+x, -x): vertical bands and text.
    for key, word in (("+x", "GREEN"), ("-x", "LEAF")):
        w2 = px(sy)
        c = Canvas(w2, h, green if key == "+x" else gold)
        for k in range(5):
            c.rect(0, (0.1 + 0.18 * k) * h, w2, (0.14 + 0.18 * k) * h, cream if key == "+x" else green)
        c.text(word, 0.08 * w2, 0.55 * h, 0.22 * w2, dark)
        faces[key] = c
    # Top and bottom.
    c = Canvas(px(sx), px(sy), green)
    c.rect(0.05 * px(sx), 0.1 * px(sy), 0.95 * px(sx), 0.4 * px(sy), cream)
    c.text("OPEN", 0.3 * px(sx), 0.34 * px(sy), 0.18 * px(sy), green)
    faces["+z"] = c
    faces["-z"] = Canvas(px(sx), px(sy), (0.7, 0.66, 0.55))
    out = {}
    for k, c in faces.items():
        c.modulate(0.93 + 0.1 * fractal_noise(rng, c.h, c.w, cells=10, octaves=3))
        out[k] = c.linear()
    return out


def jug_band_image(rng: np.random.Generator, w: int, h: int) -> np.ndarray:
    """The painted glaze wrapped around the jug (u = angle, v = height downwards)."""
    cream, blue, ochre = (0.93, 0.89, 0.80), (0.16, 0.30, 0.62), (0.80, 0.52, 0.18)
    c = Canvas(w, h, cream)
    for y0 in (0.22, 0.70):
        xs = np.linspace(0, w, 200)
        ys = (y0 + 0.03 * np.sin(xs / w * 2 * np.pi * 9)) * h
        for k in range(len(xs) - 1):
            c.line(xs[k], ys[k], xs[k + 1], ys[k + 1], blue, thickness=max(1, h // 70))
    for k in range(7):  # flowers, unevenly spaced around (no rotational symmetry)
        x = (0.05 + 0.13 * k + 0.03 * rng.random()) * w
        y = (0.46 + 0.05 * rng.uniform(-1, 1)) * h
        r = 0.06 * h
        for p in range(5):
            a = p * 2 * np.pi / 5
            c.circle(x + r * np.cos(a), y + r * np.sin(a), 0.45 * r, blue)
        c.circle(x, y, 0.35 * r, ochre)
    c.text("MILK", 0.55 * w, 0.62 * h, 0.12 * h, ochre)
    c.modulate(0.95 + 0.08 * fractal_noise(rng, h, w, cells=12, octaves=3))
    return c.linear()


def can_label_image(rng: np.random.Generator, w: int, h: int, word: str) -> np.ndarray:
    base = random_colour(rng, val=(0.6, 0.85))
    c = Canvas(w, h, base)
    c.rect(0, 0.12 * h, w, 0.2 * h, (0.95, 0.95, 0.95))
    c.rect(0, 0.8 * h, w, 0.88 * h, (0.95, 0.95, 0.95))
    c.text(word, 0.1 * w, 0.62 * h, 0.3 * h, (0.97, 0.97, 0.97))
    c.circle(0.75 * w, 0.5 * h, 0.18 * h, random_colour(rng))
    return c.linear()


def checker_image(w: int, h: int, nu: int, nv: int, c0, c1) -> np.ndarray:
    c = Canvas(w, h, c0)
    for i in range(nu):
        for j in range(nv):
            if (i + j) % 2:
                c.rect(i * w / nu, j * h / nv, (i + 1) * w / nu, (j + 1) * h / nv, c1)
    return c.linear()


# --- mip-mapped image lookup ----------------------------------------------------------------------
@dataclass
class MipImage:
    """A linear-RGB image with a pyramid; u right, v down, both in [0, 1] over the image."""

    image: np.ndarray
    wrap_u: bool = False
    levels: list = field(default_factory=list, repr=False)

    def __post_init__(self):
        import cv2

        img = np.ascontiguousarray(self.image, dtype=np.float32)
        self.levels = [img]
        while min(self.levels[-1].shape[:2]) > 4:
            self.levels.append(cv2.pyrDown(self.levels[-1]))
        self._flat = np.ascontiguousarray(np.concatenate([lv.reshape(-1, 3) for lv in self.levels]))
        sizes = [lv.shape[0] * lv.shape[1] for lv in self.levels]
        self._offs = np.cumsum([0] + sizes[:-1]).astype(np.int64)
        self._hs = np.array([lv.shape[0] for lv in self.levels], np.int64)
        self._ws = np.array([lv.shape[1] for lv in self.levels], np.int64)

    def sample(self, u: np.ndarray, v: np.ndarray, footprint_uv: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) colours at (u, v); footprint_uv is the pixel's size in u units (selects the mip level)."""
        from .kernels import sample_mip

        u = np.ascontiguousarray(u, dtype=np.float32)
        v = np.ascontiguousarray(v, dtype=np.float32)
        if footprint_uv is None:
            texels = np.ones(len(u), np.float32)
        else:
            texels = np.ascontiguousarray(np.asarray(footprint_uv, dtype=np.float32) * np.float32(self._ws[0]))
        return sample_mip(self._flat, self._offs, self._hs, self._ws, self.wrap_u, u, v, texels)


# --- surface mappings ------------------------------------------------------------------------------
class Texture:
    """Albedo of a surface as a function of the point and normal in the part's own frame."""

    def albedo(self, P: np.ndarray, N: np.ndarray, footprint: np.ndarray) -> np.ndarray:
        """(n, 3) linear albedo for points P (n, 3) metres, normals N (n, 3), pixel footprint (n,) metres."""
        raise NotImplementedError


@dataclass
class Solid(Texture):
    """A uniform colour (sRGB) with a faint 3D mottling, so even plain parts carry some texture."""

    colour: tuple
    mottle: float = 0.06
    seed: int = 0

    def albedo(self, P, N, footprint):
        base = srgb_to_linear(np.asarray(self.colour, dtype=np.float32))
        if self.mottle <= 0:
            return np.broadcast_to(base, (len(P), 3)).copy()
        r = np.random.default_rng(self.seed)
        freq = r.normal(0, 1, (4, 3)) * 120.0
        ph = r.uniform(0, 2 * np.pi, 4)
        m = np.sin(P @ freq.T + ph).mean(axis=1)
        return (base[None] * (1 + self.mottle * m[:, None])).astype(np.float32)


_FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass
class BoxProjection(Texture):
    """Six face images projected along the dominant axis of the normal over a bounding box.

    Each image is seen upright from outside: side faces have v pointing down (-z); the top face has
    +x to the right and +y up; the bottom mirrors it.
    """

    faces: dict
    lo: np.ndarray
    hi: np.ndarray
    mips: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.lo = np.asarray(self.lo, dtype=np.float64)
        self.hi = np.asarray(self.hi, dtype=np.float64)
        self.mips = {k: MipImage(self.faces[k]) for k in _FACES}

    def albedo(self, P, N, footprint):
        ext = self.hi - self.lo
        q = (P - self.lo) / ext  # (n, 3) in [0, 1]
        axis = np.argmax(np.abs(N), axis=1)
        sign = np.take_along_axis(N, axis[:, None], 1)[:, 0] >= 0
        out = np.zeros((len(P), 3), np.float32)
        rules = {  # face: (u, v, size of u in metres)
            "+x": (lambda q: q[:, 1], lambda q: 1 - q[:, 2], ext[1]),
            "-x": (lambda q: 1 - q[:, 1], lambda q: 1 - q[:, 2], ext[1]),
            "+y": (lambda q: 1 - q[:, 0], lambda q: 1 - q[:, 2], ext[0]),
            "-y": (lambda q: q[:, 0], lambda q: 1 - q[:, 2], ext[0]),
            "+z": (lambda q: q[:, 0], lambda q: 1 - q[:, 1], ext[0]),
            "-z": (lambda q: q[:, 0], lambda q: q[:, 1], ext[0]),
        }
        for ax, name_pos, name_neg in ((0, "+x", "-x"), (1, "+y", "-y"), (2, "+z", "-z")):
            for name, s in ((name_pos, True), (name_neg, False)):
                sel = (axis == ax) & (sign == s)
                if np.any(sel):
                    fu, fv, size = rules[name]
                    qs = q[sel]
                    out[sel] = self.mips[name].sample(np.clip(fu(qs), 0, 1), np.clip(fv(qs), 0, 1),
                                                      footprint[sel] / size)
        return out


@dataclass
class CylinderProjection(Texture):
    """An image wrapped around the z axis (u = angle from +x, counter-clockwise; v = down the height);
    faces whose normal is mostly along z use the cap texture instead."""

    side: np.ndarray
    z0: float
    z1: float
    radius: float
    cap: Texture | None = None
    mip: MipImage | None = field(default=None, repr=False)

    def __post_init__(self):
        self.mip = MipImage(self.side, wrap_u=True)

    def albedo(self, P, N, footprint):
        out = np.empty((len(P), 3), np.float32)
        capsel = np.abs(N[:, 2]) > 0.8 if self.cap is not None else np.zeros(len(P), bool)
        side = ~capsel
        if np.any(side):
            ang = np.arctan2(P[side, 1], P[side, 0])
            u = (ang / (2 * np.pi)) % 1.0
            v = (self.z1 - P[side, 2]) / (self.z1 - self.z0)
            out[side] = self.mip.sample(u, np.clip(v, 0, 1), footprint[side] / (2 * np.pi * self.radius))
        if np.any(capsel):
            out[capsel] = self.cap.albedo(P[capsel], N[capsel], footprint[capsel])
        return out


@dataclass
class SphereProjection(Texture):
    """Latitude-longitude image on a sphere centred at the origin."""

    image: np.ndarray
    radius: float
    mip: MipImage | None = field(default=None, repr=False)

    def __post_init__(self):
        self.mip = MipImage(self.image, wrap_u=True)

    def albedo(self, P, N, footprint):
        d = P / np.maximum(np.linalg.norm(P, axis=1, keepdims=True), 1e-12)
        u = (np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi)) % 1.0
        v = np.arccos(np.clip(d[:, 2], -1, 1)) / np.pi
        return self.mip.sample(u, v, footprint / (2 * np.pi * self.radius))


@dataclass
class PlanarProjection(Texture):
    """An image laid on a plane: u along u_axis over size_u metres from origin, v along v_axis."""

    image: np.ndarray
    origin: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    size_u: float
    size_v: float
    mip: MipImage | None = field(default=None, repr=False)

    def __post_init__(self):
        self.mip = MipImage(self.image)
        self.origin, self.u_axis, self.v_axis = (np.asarray(a, dtype=np.float64)
                                                 for a in (self.origin, self.u_axis, self.v_axis))

    def albedo(self, P, N, footprint):
        d = P - self.origin
        u = d @ self.u_axis / self.size_u
        v = d @ self.v_axis / self.size_v
        return self.mip.sample(np.clip(u, 0, 1), np.clip(v, 0, 1), footprint / self.size_u)
