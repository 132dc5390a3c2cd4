"""The procedural objects and the set around them.

Every object is asymmetric (in shape or print), 8–15 cm, and built in its own frame (metres, z up,
origin near the centre of its bounding box). A :class:`SceneObject` is a mesh whose triangles carry
a part index; each :class:`Part` has a material and a texture evaluated in the part's frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import make_pose, rotvec_to_matrix
from . import meshes as M
from . import textures as tx
from .materials import MATERIALS, Material

TEXELS_PER_M = 3000.0  # 0.33 mm texels: finer than a pixel at 0.4 m for 320x240 views


@dataclass
class Part:
    """One material region of a surface.

    Attributes:
        name: for listings.
        material: reflectance.
        texture: albedo lookup (textures.Texture) in the part frame.
        local_from_surface: (4, 4) transform from the surface's frame to the part's texture frame.
    """

    name: str
    material: Material
    texture: tx.Texture
    local_from_surface: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass
class SceneObject:
    """A mesh (own frame, metres) with parts; `prompt` is the detector text for the LiFT folder."""

    name: str
    mesh: M.Mesh
    parts: list
    prompt: str

    def vertex_colours(self) -> np.ndarray:
        """(N, 3) sRGB albedo at the mesh vertices (for object.ply)."""
        out = np.zeros((len(self.mesh.vertices), 3), np.float32)
        for k, part in enumerate(self.parts):
            tri = self.mesh.triangles[self.mesh.part == k]
            idx = np.unique(tri)
            if len(idx) == 0:
                continue
            T = part.local_from_surface
            P = self.mesh.vertices[idx] @ T[:3, :3].T + T[:3, 3]
            N = self.mesh.normals[idx] @ T[:3, :3].T
            out[idx] = part.texture.albedo(P, N, np.full(len(idx), 1e-3))
        return tx.linear_to_srgb(out)


def _assemble(name: str, pieces: list[tuple[M.Mesh, Part]], prompt: str) -> SceneObject:
    meshes, parts = [], []
    for k, (mesh, part) in enumerate(pieces):
        meshes.append(mesh.with_part(k))
        parts.append(part)
    return SceneObject(name, M.merge(meshes), parts, prompt)


# --- objects --------------------------------------------------------------------------------------
def make_box(rng: np.random.Generator, material: Material) -> SceneObject:
    """A 12 x 9 x 7.5 cm box, each face printed differently with a big digit."""
    size = np.array([0.12, 0.09, 0.075])
    px = lambda m: int(round(m * TEXELS_PER_M))  # noqa: E731
    dims = {"+x": (size[1], size[2]), "-x": (size[1], size[2]), "+y": (size[0], size[2]),
            "-y": (size[0], size[2]), "+z": (size[0], size[1]), "-z": (size[0], size[1])}
    faces = {k: tx.sticker_face(rng, px(w), px(h), label) for (k, (w, h)), label
             in zip(dims.items(), ["1", "2", "3", "4", "5", "6"])}
    tex = tx.BoxProjection(faces, -size / 2, size / 2)
    return _assemble("box", [(M.box(size, 0.008), Part("body", material, tex))], "box")


def make_teabox(rng: np.random.Generator, material: Material) -> SceneObject:
    """A standing 9 x 6 x 14 cm tea box with printed artwork on every face."""
    size = np.array([0.09, 0.06, 0.14])
    tex = tx.BoxProjection(tx.teabox_faces(rng, TEXELS_PER_M, size), -size / 2, size / 2)
    return _assemble("teabox", [(M.box(size, 0.008), Part("body", material, tex))], "tea box")


def _smoothstep(a, b, x):
    t = np.clip((x - a) / (b - a), 0, 1)
    return t * t * (3 - 2 * t)


def make_jug(rng: np.random.Generator, material: Material, scale: float = 1.1) -> SceneObject:
    """A 13 cm glazed jug: a lathed body with a spout on -x, an open top, and a handle on +x.

    The profile below is drawn for a 12 cm jug and scaled by `scale`.
    """
    # Outer wall up, rim, inner wall down (normals follow the profile direction; see meshes.lathe).
    outer = [(0.0, -0.060), (0.030, -0.060), (0.0345, -0.0595), (0.036, -0.058), (0.041, -0.045),
             (0.0445, -0.028), (0.0450, -0.018), (0.0435, 0.000), (0.0400, 0.018), (0.0350, 0.034),
             (0.0335, 0.044), (0.0345, 0.053), (0.0365, 0.0585), (0.0360, 0.0600)]
    rim = [(0.0340, 0.0605), (0.0320, 0.0595)]
    inner = [(0.0315, 0.053), (0.0305, 0.044), (0.0320, 0.034), (0.0370, 0.018), (0.0405, 0.000),
             (0.0420, -0.018), (0.0415, -0.028), (0.0380, -0.045), (0.0320, -0.053), (0.0, -0.054)]

    def spout(theta, z):
        dth = np.angle(np.exp(1j * (theta[:, None] - np.pi)))
        return 1 + 0.28 * np.exp(-(dth / 0.32) ** 2) * _smoothstep(0.030, 0.060, z)[None, :]

    outer_mesh = M.lathe(np.array(outer + rim), n_seg=72, radial_scale=spout)
    inner_mesh = M.lathe(np.array(rim[-1:] + inner), n_seg=72, radial_scale=spout)
    a = np.radians(np.linspace(80, -80, 28))
    path = np.stack([0.040 + 0.030 * np.cos(a), np.zeros_like(a), 0.004 + 0.036 * np.sin(a)], 1)
    path = np.concatenate([[[0.030, 0.0, path[0, 2]]], path, [[0.030, 0.0, path[-1, 2]]]])
    handle = M.tube(path, 0.0065, n_seg=18)
    outer_mesh, inner_mesh, handle = (_scaled(m, scale) for m in (outer_mesh, inner_mesh, handle))
    band = tx.jug_band_image(rng, int(2 * np.pi * 0.045 * scale * TEXELS_PER_M), int(0.12 * scale * TEXELS_PER_M))
    glaze = tx.Solid((0.93, 0.89, 0.80), mottle=0.04, seed=int(rng.integers(1 << 30)))
    tex = tx.CylinderProjection(band, -0.06 * scale, 0.06 * scale, 0.045 * scale, cap=glaze)
    return _assemble("jug", [(outer_mesh, Part("body", material, tex)),
                             (inner_mesh, Part("body_inside", material, glaze)),
                             (handle, Part("body_handle", material, glaze))], "jug")


def _scaled(m: M.Mesh, scale: float) -> M.Mesh:
    return M.Mesh(m.vertices * scale, m.triangles, m.normals, m.part)


def make_car(rng: np.random.Generator, material: Material) -> SceneObject:
    """A 14 cm toy car: body and cabin prisms, a spoiler, four wheels; x forward, y left, z up."""
    body_prof = [(-0.070, -0.018), (0.070, -0.018), (0.071, 0.002), (0.052, 0.014), (-0.058, 0.018),
                 (-0.070, 0.013)]
    body = M.prism(body_prof, -0.031, 0.031, 0.007)
    cabin = M.prism([(-0.045, 0.0165), (0.026, 0.014), (0.008, 0.035), (-0.035, 0.036)], -0.026, 0.026, 0.007)
    roof = M.box((0.036, 0.050, 0.003), 0.007, centre=(-0.0135, 0.0, 0.0365))
    spoiler = M.prism([(-0.071, 0.013), (-0.056, 0.0185), (-0.072, 0.027)], -0.029, 0.029, 0.007)
    red = tx.random_colour(rng, sat=(0.75, 0.9), val=(0.75, 0.9))
    lo, hi = np.array([-0.072, -0.031, -0.018]), np.array([0.072, 0.031, 0.037])
    px = lambda m: int(round(m * TEXELS_PER_M))  # noqa: E731
    faces = {}
    L, Wd, Hh = hi - lo
    for key, label in (("+y", "7"), ("-y", "42")):
        c = tx.Canvas(px(L), px(Hh), red)
        c.line(0.35 * px(L), 0.35 * px(Hh), 0.35 * px(L), 0.95 * px(Hh), (0.2, 0.05, 0.05), 1)
        c.line(0.62 * px(L), 0.35 * px(Hh), 0.62 * px(L), 0.95 * px(Hh), (0.2, 0.05, 0.05), 1)
        cx = 0.48 * px(L)
        c.circle(cx, 0.62 * px(Hh), 0.2 * px(Hh), (0.97, 0.97, 0.95))
        tw = c.text_width(label, 0.22 * px(Hh))
        c.text(label, cx - tw / 2, 0.73 * px(Hh), 0.22 * px(Hh), (0.05, 0.05, 0.08))
        c.rect(0, 0.9 * px(Hh), px(L), px(Hh), (0.15, 0.15, 0.17))
        faces[key] = c.linear()
    c = tx.Canvas(px(L), px(Wd), red)  # top: two racing stripes, off centre
    for y0 in (0.28, 0.46):
        c.rect(0, y0 * px(Wd), px(L), (y0 + 0.1) * px(Wd), (0.97, 0.97, 0.95))
    faces["+z"] = c.linear()
    c = tx.Canvas(px(Wd), px(Hh), red)  # front: grille + headlights
    c.rect(0.25 * px(Wd), 0.55 * px(Hh), 0.75 * px(Wd), 0.85 * px(Hh), (0.1, 0.1, 0.1))
    for x in (0.12, 0.88):
        c.circle(x * px(Wd), 0.6 * px(Hh), 0.09 * px(Hh), (1.0, 0.92, 0.5))
    faces["+x"] = c.linear()
    c = tx.Canvas(px(Wd), px(Hh), red)  # back: tail lights + plate
    for x in (0.05, 0.75):
        c.rect(x * px(Wd), 0.45 * px(Hh), (x + 0.2) * px(Wd), 0.6 * px(Hh), (0.6, 0.02, 0.02))
    c.rect(0.3 * px(Wd), 0.62 * px(Hh), 0.7 * px(Wd), 0.85 * px(Hh), (0.95, 0.9, 0.3))
    c.text("LF6D", 0.33 * px(Wd), 0.8 * px(Hh), 0.15 * px(Hh), (0.05, 0.05, 0.05), thickness=1)
    faces["-x"] = c.linear()
    faces["-z"] = tx.Canvas(px(L), px(Wd), (0.1, 0.1, 0.1)).linear()
    paint = tx.BoxProjection(faces, lo, hi)
    glass_tex = tx.Solid((0.10, 0.13, 0.16), mottle=0.0)
    pieces = [(body, Part("body", material, paint)), (roof, Part("body_roof", material, paint)),
              (spoiler, Part("body_spoiler", material, paint)),
              (cabin, Part("cabin", MATERIALS["glass"], glass_tex))]
    hub = tx.checker_image(px(0.03), px(0.03), 6, 6, (0.12, 0.12, 0.12), (0.55, 0.55, 0.58))
    hub_tex = tx.PlanarProjection(hub, (-0.015, 0.015, 0.0), (1, 0, 0), (0, -1, 0), 0.03, 0.03)
    for i, (x, y) in enumerate(((0.045, 0.030), (0.045, -0.030), (-0.045, 0.030), (-0.045, -0.030))):
        place = make_pose(rotvec_to_matrix([np.pi / 2, 0, 0]), [x, y, -0.017])
        wheel = M.cylinder(0.0145, 0.012, n_seg=36).transformed(place)
        tex = tx.CylinderProjection(np.full((8, 8, 3), tx.srgb_to_linear(np.full(3, 0.06))), -0.006, 0.006,
                                    0.0145, cap=hub_tex)
        pieces.append((wheel, Part(f"wheel{i}", MATERIALS["rubber"], tex, np.linalg.inv(place))))
    return _assemble("car", pieces, "toy car")


OBJECTS = {"box": make_box, "teabox": make_teabox, "jug": make_jug, "car": make_car}


def make_object(name: str, material: str, rng: np.random.Generator) -> SceneObject:
    """Build object `name` with the variant material `material` ('diffuse', 'glossy', 'shiny')."""
    return OBJECTS[name](rng, MATERIALS[material])


# --- the set --------------------------------------------------------------------------------------
@dataclass
class Surface:
    """A mesh in a frame (the object frame, or the base frame for the static set) with its parts."""

    mesh: M.Mesh
    parts: list
    is_object: bool = False


def make_set(rng: np.random.Generator) -> list[Surface]:
    """Table, back wall and four distractors, in the base frame (z up, table top at z = 0)."""
    out = []
    tw, td = 1.6, 1.05  # table: x in [-0.8, 0.8], y in [-0.7, 0.35]
    table = M.planar_face((-0.8, -0.7, 0.0), (tw, 0, 0), (0, td, 0), 0.1)
    wood = tx.wood_image(rng, 2400, int(2400 * td / tw))
    out.append(Surface(table, [Part("table", MATERIALS["wood"],
                                    tx.PlanarProjection(wood, (-0.8, 0.35, 0), (1, 0, 0), (0, -1, 0), tw, td))]))
    wall = M.planar_face((-0.8, 0.35, 0.0), (0, 0, 0.9), (1.6, 0, 0), 0.1)
    paper = tx.wallpaper_image(rng, 1600, 900, 1000.0)
    out.append(Surface(wall, [Part("wall", MATERIALS["paper"],
                                   tx.PlanarProjection(paper, (-0.8, 0.35, 0.9), (1, 0, 0), (0, 0, -1), 1.6, 0.9))]))
    j = lambda s=0.01: rng.uniform(-s, s, 2)  # noqa: E731
    # A can on the left.
    p = np.array([-0.175, 0.17]) + j()
    place = make_pose(None, [p[0], p[1], 0.06])
    can = M.cylinder(0.033, 0.12, 48).transformed(place)
    lab = tx.can_label_image(rng, int(2 * np.pi * 0.033 * 2000), int(0.12 * 2000), "COLA")
    out.append(Surface(can, [Part("can", MATERIALS["plastic"],
                                  tx.CylinderProjection(lab, -0.06, 0.06, 0.033, cap=tx.Solid((0.7, 0.7, 0.72))),
                                  np.linalg.inv(place))]))
    # A striped ball on the right.
    p = np.array([0.175, 0.19]) + j()
    place = make_pose(rotvec_to_matrix(rng.normal(0, 1, 3)), [p[0], p[1], 0.04])
    ball = M.sphere(0.04, 24, 48).transformed(place)
    stripes = tx.checker_image(512, 256, 8, 4, tx.random_colour(rng), (0.95, 0.95, 0.9))
    out.append(Surface(ball, [Part("ball", MATERIALS["plastic"], tx.SphereProjection(stripes, 0.04),
                                   np.linalg.inv(place))]))
    # A book lying behind.
    p = np.array([0.03, 0.27]) + j()
    place = make_pose(rotvec_to_matrix([0, 0, 0.14 + rng.uniform(-0.05, 0.05)]), [p[0], p[1], 0.016])
    size = np.array([0.22, 0.15, 0.032])
    book = M.box(size, 0.02).transformed(place)
    cover = {k: tx.sticker_face(rng, 330, 225, w) for k, w in
             zip(("+x", "-x", "+y", "-y", "+z", "-z"), ("", "", "", "", "LF", ""))}
    out.append(Surface(book, [Part("book", MATERIALS["paper"], tx.BoxProjection(cover, -size / 2, size / 2),
                                   np.linalg.inv(place))]))
    # A ring lying flat, left-behind.
    p = np.array([-0.09, 0.24]) + j()
    place = make_pose(None, [p[0], p[1], 0.012])
    ring = M.torus(0.035, 0.012, 48, 16).transformed(place)
    out.append(Surface(ring, [Part("ring", MATERIALS["plastic"], tx.Solid(tx.random_colour(rng), 0.1, 7),
                                   np.linalg.inv(place))]))
    return out
