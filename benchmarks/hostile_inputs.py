"""The hostile-input sweep (issue 24): malformed files, implausible values, wrong options and faults
against the `lift` CLI, each in its own process, classified by what came back.

    .venv/bin/python benchmarks/hostile_inputs.py          # writes reports/hostile_inputs.md

A case breaks one thing in a copy of a tiny procedural sequence (4 frames, 5x5 views of 48x36, exact
depth, masks, a mesh) or passes one bad option, and says what a user should get:

* ``refuse``: exit 2 and exactly one ``lift CMD: error: ...`` line, no traceback;
* ``accept``: exit 0, and, for a run, the same ADD AUC as on the pristine sequence (within 0.02) or,
  for occlusion, the hidden frames reported as not tracked.

Outcomes: *clean error*, *accepted* (both as expected), *silently wrong* (exit 0 where a refusal was
due, or a result that differs), *traceback*, *refused a valid input*, *other* (any other exit code,
or several error lines). Every process's peak memory (ru_maxrss) is recorded; `lift info --check` and
`lift eval` must stay under 2 GiB on every input. Tracking cases use the ICP peer (milliseconds per
frame) unless the case is about the LiFT tracker. Nothing is timed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LIFT = [sys.executable, "-m", "lift_nb.cli"]
N_FRAMES = 4
CENTRE = 12  # 5x5 views
W, H = 48, 36
MEMORY_LIMIT_GIB = 2.0
TINY_LIFT = ["--set", "points.source=sensor", "--set", "gaussians.train.steps=8", "--set", "refine.steps=4",
             "--set", "gaussians.train.max_side=48", "--set", "refine.max_side=48"]


@dataclass
class Case:
    id: str
    category: str
    breakage: object  # callable(seq: Path, work: Path) or None
    command: str  # "info", "check", "track", "track-lift", "eval", "raw" (argv given)
    expect: str  # "refuse" or "accept"
    argv: tuple = ()  # extra arguments; "{seq}", "{work}" are filled in
    hidden: tuple = ()  # accept: the frames the run must report as not tracked


# --- breakages ------------------------------------------------------------------------------------

def _png(path: Path, arr: np.ndarray) -> None:
    import cv2

    if arr.ndim == 3 and arr.shape[2] == 2:  # OpenCV writes no grey + alpha PNG; Pillow does
        from PIL import Image

        Image.fromarray(np.ascontiguousarray(arr), mode="LA").save(path, format="PNG")
        return
    ok, buf = cv2.imencode(".png", arr)
    assert ok
    path.write_bytes(buf.tobytes())


def _read(path: Path) -> np.ndarray:
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def meta(**changes):
    def f(s, w):
        m = json.loads((s / "metadata.json").read_text())
        for k, v in changes.items():
            if v is _DROP:
                m.pop(k, None)
            else:
                m[k] = v
        (s / "metadata.json").write_text(json.dumps(m))
    return f


_DROP = object()


def write(rel: str, data: bytes | str):
    def f(s, w):
        p = s / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(data, bytes) else p.write_text)(data)
    return f


def remove(rel: str):
    def f(s, w):
        p = s / rel
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    return f


def image(rel: str, fn):
    """Replace the image at rel by fn(its pixels)."""
    def f(s, w):
        _png(s / rel, fn(_read(s / rel)))
    return f


def every(folder_glob: str, fn):
    def f(s, w):
        for p in sorted(s.glob(folder_glob)):
            _png(p, fn(_read(p)))
    return f


def camera(fn):
    def f(s, w):
        K = np.loadtxt(s / "camera_matrix.txt")
        np.savetxt(s / "camera_matrix.txt", fn(K.copy()))
    return f


def pose_file(rel: str, fn):
    def f(s, w):
        np.savetxt(s / rel, fn(np.loadtxt(s / rel)))
    return f


def object_poses(fn):
    def f(s, w):
        for p in sorted((s / "object_poses").glob("*.txt")):
            np.savetxt(p, fn(np.loadtxt(p)))
    return f


def translate(factor: float):
    def fn(T):
        T = T.copy()
        T[:3, 3] *= factor
        return T
    return fn


def symlink_loop(rel: str):
    def f(s, w):
        p = s / rel
        shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        p.symlink_to(p)
    return f


def broken_link(rel: str):
    def f(s, w):
        p = s / rel
        p.unlink()
        p.symlink_to(s / "does-not-exist.png")
    return f


def ascii_mesh(n_vertices: int | None = None, scale: float = 1.0):
    def f(s, w):
        import open3d as o3d

        from lift_nb.io.mesh import read_mesh

        V, F = read_mesh(s / "object.ply")
        mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V * scale),
                                         o3d.utility.Vector3iVector(F.astype(np.int32)))
        o3d.io.write_triangle_mesh(str(s / "object.ply"), mesh, write_ascii=True)
        if n_vertices is not None:
            text = (s / "object.ply").read_text()
            (s / "object.ply").write_text(text.replace(f"element vertex {len(V)}\n", f"element vertex {n_vertices}\n"))
    return f


def poses_file(name: str, fn):
    """work/NAME.npy: the ground-truth poses through fn (for --init-pose and lift eval)."""
    def f(s, w):
        G = np.stack([np.loadtxt(p) for p in sorted((s / "object_poses").glob("*.txt"))])
        out = fn(G)
        if isinstance(out, (bytes, str)):
            (w / name).write_bytes(out.encode() if isinstance(out, str) else out)
        else:
            np.save(w / name, out)
    return f


def _translation_times(G: np.ndarray, factor: float) -> np.ndarray:
    G = np.array(G, dtype=np.float64)
    G[..., :3, 3] *= factor
    return G


def chain(*fs):
    def f(s, w):
        for g in fs:
            g(s, w)
    return f


def hide(frames, blank: bool = False, keep_masks: bool = True):
    """The object out of sight in `frames` (their views replaced by the background alone)."""
    def f(s, w):
        from lift_nb.synthetic.procedural import ProceduralScene

        empty = ProceduralScene(size=(W, H), views=(5, 5)).render_empty()
        for i in frames:
            for k in range(25):
                img = np.full((H, W, 3), 128, np.uint8) if blank else \
                    np.clip(empty.images.reshape(25, H, W, 3)[k][..., ::-1] * 255 + 0.5, 0, 255).astype(np.uint8)
                _png(s / f"LF_{i:04d}" / f"{k:04d}.png", img)
                if keep_masks:
                    _png(s / f"LF_{i:04d}" / "masks" / f"{k:04d}.png", np.zeros((H, W), np.uint8))
    return f


def strip_masks(s, w):
    for p in s.glob("LF_*/masks"):
        shutil.rmtree(p)


def depth_times(factor: float):
    return every("depth/*.png", lambda d: np.clip(np.rint(d * factor), 0, 65535).astype(np.uint16))


V = f"LF_0001/{CENTRE:04d}.png"
M = f"LF_0001/masks/{CENTRE:04d}.png"
R, A = "refuse", "accept"


def cases() -> list[Case]:
    c = []
    add = lambda *a, **k: c.append(Case(*a, **k))  # noqa: E731
    # metadata.json
    for cid, br in [("not-json", write("metadata.json", '{"n_views": [5, 5],')),
                    ("not-utf8", write("metadata.json", b'{"n_views": [5, 5], "x_spacing": 0.005, "a": "\xe9"}')),
                    ("empty-file", write("metadata.json", "")), ("a-list", write("metadata.json", "[1, 2]")),
                    ("missing", remove("metadata.json")), ("n-views-string", meta(n_views="5x5")),
                    ("n-views-one-number", meta(n_views=[5])), ("n-views-zero", meta(n_views=[0, 5])),
                    ("n-views-negative", meta(n_views=[-5, 5])), ("n-views-float", meta(n_views=[5.5, 5])),
                    ("n-views-transposed", meta(n_views=[1, 25])), ("n-views-too-many", meta(n_views=[7, 7])),
                    ("x-spacing-missing", meta(x_spacing=_DROP)), ("x-spacing-null", meta(x_spacing=None)),
                    ("x-spacing-string", meta(x_spacing="5mm")), ("x-spacing-zero", meta(x_spacing=0)),
                    ("x-spacing-negative", meta(x_spacing=-0.005)), ("x-spacing-mm", meta(x_spacing=5)),
                    ("x-spacing-10x", meta(x_spacing=0.05)), ("x-spacing-10-percent-off", meta(x_spacing=0.0055)),
                    ("x-spacing-nan", write("metadata.json", '{"n_views": [5, 5], "x_spacing": NaN}')),
                    ("x-spacing-inf", write("metadata.json", '{"n_views": [5, 5], "x_spacing": Infinity}')),
                    ("y-spacing-wrong", meta(y_spacing=0.01)), ("centre-view-wrong", meta(centre_view=[0, 0]))]:
        add(f"metadata-{cid}", "metadata.json", br, "info", R)
    add("metadata-extra-keys", "metadata.json", meta(note="hello", scene="x"), "track", A)
    # camera_matrix.txt
    for cid, br in [("missing", remove("camera_matrix.txt")), ("garbage", write("camera_matrix.txt", "a b c\n")),
                    ("empty", write("camera_matrix.txt", "")), ("2x3", write("camera_matrix.txt", "1 0 0\n0 1 0\n")),
                    ("4x4", write("camera_matrix.txt", "\n".join(["1 0 0 0"] * 4))),
                    ("focal-zero", camera(lambda K: (K.__setitem__((0, 0), 0), K)[1])),
                    ("focal-negative", camera(lambda K: (K.__setitem__((1, 1), -K[1, 1]), K)[1])),
                    ("nan", camera(lambda K: (K.__setitem__((0, 2), np.nan), K)[1])),
                    ("principal-point-outside", camera(lambda K: (K.__setitem__((0, 2), 3 * W), K)[1])),
                    ("of-an-image-twice-the-size", camera(lambda K: np.diag([2, 2, 1.0]) @ K)),
                    ("last-row-wrong", camera(lambda K: (K.__setitem__((2, 2), 2.0), K)[1])),
                    ("transposed", camera(lambda K: K.T)),
                    ("focal-in-other-units", camera(lambda K: np.diag([100.0, 100.0, 1.0]) @ K))]:
        add(f"camera-matrix-{cid}", "camera_matrix.txt", br, "info", R)
    # camera_poses/
    for cid, br in [("one-missing", remove("camera_poses/0003.txt")), ("folder-missing", remove("camera_poses")),
                    ("extra", write("camera_poses/0025.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")),
                    ("not-rigid", pose_file("camera_poses/0004.txt", lambda T: T @ np.diag([2.0, 1, 1, 1]))),
                    ("nan", pose_file("camera_poses/0004.txt", lambda T: (T.__setitem__((0, 3), np.nan), T)[1])),
                    ("3x4", pose_file("camera_poses/0004.txt", lambda T: T[:3])),
                    ("garbage", write("camera_poses/0002.txt", "not a pose")),
                    ("shuffled", chain(lambda s, w: (s / "camera_poses/0001.txt").rename(s / "x.tmp"),
                                       lambda s, w: (s / "camera_poses/0007.txt").rename(s / "camera_poses/0001.txt"),
                                       lambda s, w: (s / "x.tmp").rename(s / "camera_poses/0007.txt"))),
                    ("in-millimetres", lambda s, w: [np.savetxt(p, translate(1000.0)(np.loadtxt(p)))
                                                     for p in (s / "camera_poses").glob("*.txt")]),
                    ("unpadded-name", lambda s, w: (s / "camera_poses/0003.txt").rename(s / "camera_poses/3.txt"))]:
        add(f"camera-poses-{cid}", "camera_poses/", br, "info", R)
    # object_poses/
    for cid, br in [("one-missing", remove("object_poses/0001.txt")), ("not-rigid", pose_file(
            "object_poses/0002.txt", lambda T: T @ np.diag([1.0, 1, 3, 1]))),
                    ("nan", pose_file("object_poses/0002.txt", lambda T: (T.__setitem__((1, 3), np.nan), T)[1])),
                    ("garbage", write("object_poses/0001.txt", "x")), ("empty", write("object_poses/0001.txt", "")),
                    ("in-millimetres", object_poses(translate(1000.0))),
                    ("behind-the-camera", pose_file("object_poses/0001.txt", translate(-1.0))),
                    ("one-in-millimetres", pose_file("object_poses/0002.txt", translate(1000.0))),
                    ("3x4", pose_file("object_poses/0001.txt", lambda T: T[:3])),
                    ("extra-frame", write("object_poses/0004.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0.5\n0 0 0 1\n"))]:
        add(f"object-poses-{cid}", "object_poses/", br, "info", R)
    # 15 m: within the 50 m of the open-time check; compared with the light field's depth at run start
    add("object-poses-in-centimetres", "object_poses/", object_poses(translate(30.0)), "track", R)
    add("object-poses-in-centimetres-check", "object_poses/", object_poses(translate(30.0)), "check", R)
    # subviews
    for cid, br in [("missing", remove(V)), ("zero-bytes", write(V, b"")),
                    ("truncated", lambda s, w: (s / V).write_bytes((s / V).read_bytes()[:60])),
                    ("garbage", write(V, b"\x89PNG\r\n\x1a\nrubbish")), ("text", write(V, "hello")),
                    ("wrong-size", image(V, lambda a: a[:30, :40])), ("one-pixel", image(V, lambda a: a[:1, :1])),
                    ("16-bit-holding-8-bit", image(V, lambda a: a.astype(np.uint16))),
                    ("a-folder", chain(remove(V), lambda s, w: (s / V).mkdir())),
                    ("symlink-loop", symlink_loop(V)), ("broken-symlink", broken_link(V)),
                    ("extra-view", lambda s, w: shutil.copy(s / V, s / "LF_0001/0025.png")),
                    ("badly-named", lambda s, w: (s / V).rename(s / "LF_0001/view12.png"))]:
        add(f"view-{cid}", "views", br, "check", R)
    for cid, br in [("rgba", image(V, lambda a: np.dstack([a, np.full(a.shape[:2], 255, np.uint8)]))),
                    ("16-bit-scaled", image(V, lambda a: a.astype(np.uint16) * 257)),
                    ("grey", image(V, lambda a: a.mean(-1).astype(np.uint8))),
                    # decoded by its content, the right size: a JPEG named .png is a valid view
                    ("jpeg-named-png", lambda s, w: __import__("cv2").imwrite(str(s / "x.jpg"), _read(s / V))
                     and (s / "x.jpg").replace(s / V)),
                    ("grey-and-alpha", image(V, lambda a: np.dstack([a.mean(-1), np.full(a.shape[:2], 255)]).astype(np.uint8)))]:
        add(f"view-{cid}", "views", br, "track", A)
    add("frame-folder-symlink-loop", "views", symlink_loop("LF_0002"), "info", R)
    add("frame-folder-missing", "views", remove("LF_0002"), "info", R)
    add("frame-folder-a-file", "views", chain(remove("LF_0002"), write("LF_0002", "x")), "info", R)
    add("frame-folder-gap", "views", lambda s, w: (s / "LF_0003").rename(s / "LF_0005"), "info", R)
    add("frame-folder-unpadded", "views", lambda s, w: (s / "LF_0003").rename(s / "LF_3"), "info", R)
    add("frame-folder-empty", "views", chain(remove("LF_0002"), lambda s, w: (s / "LF_0002").mkdir()), "info", R)
    # masks
    for cid, br, cmd in [("empty-in-frame-0", image(f"LF_0000/masks/{CENTRE:04d}.png", np.zeros_like), "track"),
                         ("all-foreground", image(M, lambda a: np.full_like(a, 255)), "track"),
                         ("inverted", every("LF_0001/masks/*.png", lambda a: 255 - a), "track"),
                         ("wrong-size", image(M, lambda a: a[:30, :40]), "check"),
                         ("one-missing", remove(M), "info"), ("garbage", write(M, b"xx"), "check"),
                         ("extra", lambda s, w: shutil.copy(s / M, s / "LF_0001/masks/0025.png"), "info"),
                         ("side-view-inverted", image("LF_0002/masks/0000.png", lambda a: 255 - a), "check"),
                         ("empty-in-most-frames", chain(*[every(f"LF_{i:04d}/masks/*.png", np.zeros_like)
                                                          for i in (1, 2, 3)]), "check")]:
        add(f"mask-{cid}", "masks", br, cmd, R)
    add("mask-colour", "masks", every("LF_0001/masks/*.png", lambda a: np.dstack([a, a * 0, a])), "track", A)
    add("mask-0-1-values", "masks", every("LF_0001/masks/*.png", lambda a: (a > 0).astype(np.uint8)), "track", A)
    add("mask-16-bit", "masks", every("LF_0001/masks/*.png", lambda a: a.astype(np.uint16) * 257), "track", A)
    # depth (the peers read it)
    for cid, br, cmd in [("all-zero", image("depth/0001.png", np.zeros_like), "track"),
                         ("in-metres", image("depth/0001.png", lambda d: np.rint(d / 1000).astype(np.uint16)), "track"),
                         ("in-centimetres", depth_times(0.1), "track"), ("tum-scale", depth_times(5.0), "track"),
                         ("times-2", depth_times(2.0), "check"), ("halved", depth_times(0.5), "check"),
                         ("wrong-size", image("depth/0002.png", lambda d: d[:30, :40]), "track"),
                         ("8-bit", image("depth/0001.png", lambda d: np.clip(d // 4, 0, 255).astype(np.uint8)), "track"),
                         ("rgb", image("depth/0001.png", lambda d: np.dstack([d, d, d])), "track"),
                         ("missing", remove("depth/0001.png"), "track"), ("garbage", write("depth/0002.png", b"xx"), "track"),
                         ("gt-garbage", write("depth_gt/0002.png", b"\x89PNG\r\n\x1a\nxx"), "check")]:
        add(f"depth-{cid}", "depth", br, cmd, R)
    # mesh
    for cid, br, cmd in [("garbage", write("object.ply", b"\x00\x01xx"), "info"),
                         ("truncated", lambda s, w: (s / "object.ply").write_bytes((s / "object.ply").read_bytes()[:300]), "info"),
                         ("no-vertices", write("object.ply", "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n"), "info"),
                         ("header-claims-1e9", ascii_mesh(1_000_000_000), "eval"),
                         ("header-claims-5e4", ascii_mesh(50_000), "eval"), ("header-claims-fewer", ascii_mesh(5), "eval"),
                         ("in-millimetres", ascii_mesh(scale=1000.0), "eval"),
                         ("too-large", write("object.ply", "ply\nformat binary_little_endian 1.0\nelement vertex "
                                                           "900000000\nproperty float x\nend_header\n"), "info"), ("degenerate", ascii_mesh(scale=1e-6), "eval"),
                         ("no-end-header", write("object.ply", "ply\nformat ascii 1.0\nelement vertex 3\n"), "info"),
                         ("obj-named-ply", write("object.ply", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), "info"),
                         ("a-folder", chain(remove("object.ply"), lambda s, w: (s / "object.ply").mkdir()), "info")]:
        add(f"mesh-{cid}", "object.ply", br, cmd, R)
    add("mesh-ascii", "object.ply", ascii_mesh(), "eval", A)
    add("prompt-not-utf8", "gdino_prompt.txt", write("gdino_prompt.txt", b"bo\xeete"), "info", R)
    add("prompt-empty", "gdino_prompt.txt", write("gdino_prompt.txt", ""), "info", A)
    # the sequence path
    add("sequence-missing", "sequence", lambda s, w: shutil.rmtree(s), "track", R)
    add("sequence-a-file", "sequence", lambda s, w: (shutil.rmtree(s), s.write_text("x")), "track", R)
    add("sequence-empty-folder", "sequence", lambda s, w: (shutil.rmtree(s), s.mkdir()), "info", R)
    add("sequence-symlink-loop", "sequence", lambda s, w: (shutil.rmtree(s), s.symlink_to(s)), "info", R)
    add("sequence-only-metadata", "sequence", lambda s, w: [shutil.rmtree(p) if p.is_dir() else p.unlink()
                                                           for p in s.iterdir() if p.name != "metadata.json"], "info", R)
    # occlusion: a state, not an error
    add("occlusion-empty-masks-1-frame", "occlusion", hide([2]), "track-lift", A, hidden=(2,))
    add("occlusion-empty-masks-2-frames", "occlusion", hide([1, 2]), "track-lift", A, hidden=(1, 2))
    add("occlusion-blank-frame-no-masks", "occlusion", chain(strip_masks, hide([2], blank=True, keep_masks=False)),
        "track-lift", A, hidden=(2,))
    add("occlusion-blank-first-frame", "occlusion", chain(strip_masks, hide([0], blank=True, keep_masks=False)),
        "track-lift", R)
    add("occlusion-peer-empty-masks", "occlusion", hide([2]), "track", A, hidden=(2,))
    # options of lift track
    tr = ("track", "{seq}", "--out", "{work}/run", "--method", "icp")
    for cid, extra in [("max-frames-0", ("--max-frames", "0")), ("max-frames-negative", ("--max-frames", "-1")),
                       ("max-frames-text", ("--max-frames", "two")), ("method-unknown", ("--method", "nope")),
                       ("depth-source-unknown", ("--depth-source", "lidar")),
                       ("init-pose-missing-file", ("--init-pose", "{work}/none.npy")),
                       ("init-pose-garbage", ("--init-pose", "{work}/garbage.npy")),
                       ("init-pose-in-millimetres", ("--init-pose", "{work}/mm.npy")),
                       ("init-pose-behind-the-camera", ("--init-pose", "{work}/behind.npy")),
                       ("init-pose-not-rigid", ("--init-pose", "{work}/scaled.npy")),
                       ("out-is-the-sequence", ("--out", "{seq}")), ("out-inside-the-sequence", ("--out", "{seq}/run")),
                       ("out-is-a-file", ("--out", "{work}/afile")),
                       ("set-unknown-path", ("--set", "refine.nope=1")), ("set-no-equals", ("--set", "refine.lr")),
                       ("set-wrong-type", ("--set", "tracking.keyframes=maybe"))]:
        add(f"track-{cid}", "lift track options", chain(
            poses_file("garbage.npy", lambda G: b"not numpy"), poses_file("mm.npy", lambda G: _translation_times(G, 1000)),
            poses_file("behind.npy", lambda G: _translation_times(G, -1)), poses_file("scaled.npy", lambda G: G * 2),
            write("../afile", "x")), "raw", R, argv=tr + extra)
    lift_tr = ("track", "{seq}", "--out", "{work}/run", "--method", "lift")
    for cid, value in [("lr-nan", "gaussians.train.lr_means=nan"), ("lr-inf", "gaussians.train.lr_means=inf"),
                       ("lr-negative", "gaussians.train.lr_means=-0.001"), ("scale-nan", "refine.opacity_lr_scale=nan"),
                       ("scale-negative", "refine.appearance_lr_scale=-1"), ("overlap-inf", "tracking.loop_min_overlap=inf"),
                       ("overlap-nan", "tracking.lost_overlap=nan"), ("ratio-negative", "tracking.keyframe_loss_ratio=-2"),
                       ("steps-negative", "refine.steps=-5"), ("views-zero", "refine.views_per_step=0"),
                       ("fraction-above-1", "tracking.keyframe_coverage=1.5"), ("betas-nan", "gaussians.train.betas=nan,0.99"),
                       ("mode-unknown", "tracking.mode=fastest"), ("seed-text", "seed=abc")]:
        add(f"set-{cid}", "--set values", None, "raw", R, argv=lift_tr + ("--set", value))
    # lift eval
    ev = ("eval", "{seq}")
    for cid, br in [("poses-missing", None), ("poses-garbage", poses_file("p.npy", lambda G: b"xx")),
                    ("poses-too-few", poses_file("p.npy", lambda G: G[:2])),
                    ("poses-in-millimetres", poses_file("p.npy", lambda G: _translation_times(G, 1000))),
                    ("poses-not-rigid", poses_file("p.npy", lambda G: G * 2)),
                    ("poses-nan", poses_file("p.npy", lambda G: G * np.nan)),
                    ("poses-wrong-shape", poses_file("p.npy", lambda G: G[:, :3]))]:
        add(f"eval-{cid}", "lift eval", br, "raw", R, argv=ev + ("{work}/p.npy",))
    add("eval-ground-truth", "lift eval", poses_file("p.npy", lambda G: G), "raw", A, argv=ev + ("{work}/p.npy",))
    # lift generate
    gen = ("generate", "box_diffuse_slide", "--out", "{work}/gen", "--preset", "tiny")
    for cid, extra in [("size-huge", ("--size", "30000", "30000")), ("size-zero", ("--size", "0", "48")),
                       ("size-text", ("--size", "a", "b")), ("views-zero", ("--views", "0", "5")),
                       ("frames-zero", ("--frames", "0")), ("baseline-mm", ("--baseline", "5")),
                       ("baseline-negative", ("--baseline", "-0.005")), ("hide-first-frame", ("--hide", "0")),
                       ("hide-past-the-end", ("--hide", "9")), ("hide-text", ("--hide", "a-b")),
                       ("hide-backwards", ("--hide", "3-1")), ("scene-unknown", ())]:
        argv = gen + extra if cid != "scene-unknown" else ("generate", "box_diffuse_fly", "--out", "{work}/gen")
        add(f"generate-{cid}", "lift generate", None, "raw", R, argv=argv)
    # lift info / config
    add("info-not-a-sequence", "lift info", None, "raw", R, argv=("info", "{work}"))
    add("config-unknown-preset", "lift config", None, "raw", R, argv=("config", "--preset", "slowest"))
    return c


# --- running ----------------------------------------------------------------------------------------

def _pristine(root: Path) -> Path:
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    seq = root / "pristine"
    if not (seq / "metadata.json").exists():
        poses = procedural_trajectory(N_FRAMES, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
        write_procedural_sequence(seq, scene=ProceduralScene(size=(W, H), views=(5, 5)), poses=poses)
    return seq


def _argv(case: Case, seq: Path, work: Path) -> list[str]:
    base = {"info": ("info", "{seq}"), "check": ("info", "{seq}", "--check"),
            "track": ("track", "{seq}", "--out", "{work}/run", "--method", "icp"),
            "track-lift": ("track", "{seq}", "--out", "{work}/run", "--method", "lift", *TINY_LIFT),
            "eval": ("eval", "{seq}", "{work}/gt.npy"), "raw": ()}[case.command] + tuple(case.argv)
    return [a.replace("{seq}", str(seq)).replace("{work}", str(work)) for a in base]


def _run(argv: list[str], timeout: float = 600) -> tuple[int, str, str, float]:
    """(exit code, stdout, stderr, peak memory GiB) of one `lift` process."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = subprocess.Popen(LIFT + argv, stdout=out, stderr=err, env=env, cwd=ROOT)
        t0 = time.time()
        while True:
            pid, status, usage = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.time() - t0 > timeout:
                p.kill()
                pid, status, usage = os.wait4(p.pid, 0)
                break
            time.sleep(0.05)
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return p.returncode, out.read().decode(errors="replace"), err.read().decode(errors="replace"), \
            usage.ru_maxrss / 2 ** 20


def _add_auc(run: Path) -> float | None:
    m = run / "metrics.json"
    return json.loads(m.read_text())["ADD_AUC"] if m.is_file() else None


def classify(case: Case, rc: int, out: str, err: str, work: Path, reference: float | None) -> tuple[str, str]:
    """(outcome, detail)."""
    errors = [ln for ln in re.split(r"[\r\n]+", err) if ": error: " in ln]
    if "Traceback" in err or "Traceback" in out:
        return "traceback", err.strip().splitlines()[-1][:160] if err.strip() else ""
    if case.expect == "refuse":
        if rc == 0:
            return "silently wrong", "exit 0 where a refusal was due"
        if rc == 2 and len(errors) == 1:
            return "clean error", errors[0][:220]
        return "other", f"exit {rc}, {len(errors)} error lines: {(errors or err.strip().splitlines() or [''])[-1][:160]}"
    if rc != 0:
        return "refused a valid input", (errors or err.strip().splitlines() or [""])[-1][:200]
    run = work / "run"
    if case.hidden:
        m = json.loads((run / "metrics.json").read_text())
        got = m.get("untracked_frame_indices")
        if got != list(case.hidden):
            return "silently wrong", f"not tracked: {got}, hidden: {list(case.hidden)}"
        return "accepted", f"frames {got} reported as not tracked"
    if case.command == "track" and reference is not None:
        auc = _add_auc(run)
        if auc is None or abs(auc - reference) > 0.02:
            return "silently wrong", f"ADD AUC {auc} against {reference:.3f} on the pristine sequence"
        return "accepted", f"ADD AUC {auc:.3f} (pristine {reference:.3f})"
    return "accepted", (out.strip().splitlines() or [""])[-1][:160]


def run_case(case: Case, pristine: Path, scratch: Path, reference: float | None) -> dict:
    work = scratch / case.id
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    seq = work / "seq"
    shutil.copytree(pristine, seq, symlinks=True)
    if case.command == "eval":
        np.save(work / "gt.npy", np.stack([np.loadtxt(p) for p in sorted((seq / "object_poses").glob("*.txt"))]))
    if case.breakage is not None:
        try:
            case.breakage(seq, work)
        except Exception as exc:  # noqa: BLE001 (a case this script could not build is reported, not fatal)
            return {"id": case.id, "category": case.category, "command": case.command, "expect": case.expect,
                    "outcome": "case not built", "detail": f"{type(exc).__name__}: {exc}"[:200], "exit": -1,
                    "peak_gib": 0.0}
    rc, out, err, gib = _run(_argv(case, seq, work))
    outcome, detail = classify(case, rc, out, err, work, reference)
    detail = detail.replace(str(seq), "seq").replace(str(work), "work")
    return {"id": case.id, "category": case.category, "command": case.command, "expect": case.expect,
            "outcome": outcome, "detail": detail, "exit": rc, "peak_gib": gib}


def interrupt_case(pristine: Path, scratch: Path) -> dict:
    """SIGINT during `lift track`: one line, exit 130, and a rerun completes with the same poses."""
    work = scratch / "fault-sigint"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    argv = ["track", str(pristine), "--out", str(work / "run"), "--method", "lift", *TINY_LIFT]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    frames = work / "run" / "frames.jsonl"
    for _attempt in range(3):
        # signal once frame 0 is saved; the tiny run may finish first on a loaded machine (then the
        # case says nothing about Ctrl-C), so it starts again from scratch
        shutil.rmtree(work / "run", ignore_errors=True)
        p = subprocess.Popen(LIFT + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT,
                             text=True)
        t0 = time.time()
        while time.time() - t0 < 300 and p.poll() is None and not (frames.exists() and frames.read_text().strip()):
            time.sleep(0.05)
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            break
        p.communicate()
    out, err = p.communicate(timeout=120)
    rc2, out2, err2, _ = _run(argv)
    lines = [ln for ln in err.splitlines() if ln.strip() and "Open3D" not in ln]
    ok = p.returncode == 130 and "Traceback" not in err and any("rerun the same command" in ln for ln in lines) \
        and rc2 == 0 and "Traceback" not in err2
    return {"id": "fault-sigint-during-track", "category": "faults", "command": "raw", "expect": "refuse",
            "outcome": "clean error" if ok else ("traceback" if "Traceback" in err + err2 else "other"),
            "detail": (lines[-1] if lines else "")[:200] + f"; rerun exit {rc2}", "exit": p.returncode, "peak_gib": 0.0}


def report(rows: list[dict], path: Path) -> str:
    counts: dict = {}
    for r in rows:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    bad = {k: v for k, v in counts.items() if k not in ("clean error", "accepted")}
    mem = [r for r in rows if r["command"] in ("check", "eval") or (r["command"] == "raw" and r["id"].startswith(("eval", "info")))]
    peak = max((r["peak_gib"] for r in mem), default=0.0)
    lines = [
        "# Hostile inputs: the sweep",
        "",
        "Written by `benchmarks/hostile_inputs.py` (issue 24): each case breaks one thing in a copy of a tiny "
        "procedural sequence (4 frames, 5x5 views of 48x36) or passes one bad option, and runs one `lift` "
        "process. *clean error*: exit 2 and one `lift CMD: error:` line; *accepted*: exit 0 with the pristine "
        "result (ADD AUC within 0.02) or, for occlusion, exactly the hidden frames reported as not tracked. "
        "Occlusion on suite sequences (the track back within 2 mm / 2°): `reports/bench/occlusion.md`.",
        "",
        f"**{len(rows)} cases:** " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ".",
        "",
        f"- Silently wrong: **{counts.get('silently wrong', 0)}** (target 0); tracebacks: "
        f"**{counts.get('traceback', 0)}** (target 0); other failures: {sum(bad.values()) - counts.get('silently wrong', 0) - counts.get('traceback', 0)}.",
        f"- Peak memory of `lift info --check` and `lift eval` over their {len(mem)} cases: **{peak:.2f} GiB** "
        f"(target <= {MEMORY_LIMIT_GIB:g} GiB); over every case {max(r['peak_gib'] for r in rows):.2f} GiB.",
        "",
        "| case | what | command | expected | outcome | exit | peak GiB | what the user saw |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        detail = r["detail"].replace("|", "\\|").replace(str(ROOT), ".")
        lines.append(f"| {r['id']} | {r['category']} | {r['command']} | {r['expect']} | {r['outcome']} | {r['exit']} | "
                     f"{r['peak_gib']:.2f} | {detail} |")
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


def main(argv=None) -> int:
    from concurrent.futures import ThreadPoolExecutor

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "reports" / "hostile_inputs.md"))
    ap.add_argument("--scratch", default=None, help="working folder (default: a temporary one)")
    ap.add_argument("--only", nargs="*", help="case ids (prefixes) to run")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    scratch = Path(args.scratch or tempfile.mkdtemp(prefix="lift-hostile-"))
    pristine = _pristine(scratch)
    rc, out, err, _ = _run(["track", str(pristine), "--out", str(scratch / "pristine-run"), "--method", "icp"])
    assert rc == 0, err
    reference = _add_auc(scratch / "pristine-run")
    todo = [c for c in cases() if not args.only or c.id.startswith(tuple(args.only))]
    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        rows = list(pool.map(lambda c: run_case(c, pristine, scratch / "cases", reference), todo))
    if not args.only or any("fault-sigint-during-track".startswith(o) for o in args.only):
        rows.append(interrupt_case(pristine, scratch / "cases"))
    print(report(rows, Path(args.out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
