"""The malformed-input sweep (issue #15): every bad input gives exit code 2 and one line naming the
file and the problem — never a traceback, never a silently wrong result — or is handled correctly.

Each case copies a tiny procedural sequence (3 frames, 5x5 views of 48x36), breaks one thing, runs
the `lift` CLI in-process and checks the exit code and the message. Tracking cases use
`--method icp` (milliseconds per frame). The whole module takes a few seconds.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from lift_nb.cli import main
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

N_FRAMES = 3


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("malformed") / "seq"
    write_procedural_sequence(root, N_FRAMES, ProceduralScene(size=(48, 36), views=(5, 5)),
                              procedural_trajectory(N_FRAMES))
    return root


@pytest.fixture
def seq(pristine, tmp_path) -> Path:
    dst = tmp_path / "seq"
    shutil.copytree(pristine, dst)
    return dst


def run_cli(argv, capsys) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_one_line_error(rc, err, pattern):
    """Exit 2, no traceback, and exactly one `lift CMD: error: ...` line matching pattern (a progress
    bar may share stderr)."""
    assert rc == 2, err
    lines = [ln for ln in re.split(r"[\r\n]+", err) if ": error: " in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert re.search(pattern, lines[0]), (pattern, lines[0])


# --- the breakages -------------------------------------------------------------------------------------

def _png(path: Path, arr: np.ndarray) -> None:
    import cv2

    ok, buf = cv2.imencode(".png", arr)
    assert ok
    path.write_bytes(buf.tobytes())


def _read_png(path: Path) -> np.ndarray:
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def _meta(seq: Path, **changes) -> None:
    meta = json.loads((seq / "metadata.json").read_text())
    meta.update(changes)
    (seq / "metadata.json").write_text(json.dumps(meta))


def _swap(a: Path, b: Path) -> None:
    tmp = a.with_name("swap.tmp")
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)


def _scale_mesh(seq: Path, factor: float) -> None:
    from lift_nb.io.mesh import read_mesh, write_mesh_ply

    V, F = read_mesh(seq / "object.ply")
    write_mesh_ply(seq / "object.ply", V * factor, F)


def _ascii_mesh_claiming(seq: Path, n_vertices: int) -> None:
    """object.ply rewritten as ASCII with a header claiming `n_vertices` vertices."""
    import open3d as o3d

    from lift_nb.io.mesh import read_mesh

    V, F = read_mesh(seq / "object.ply")
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
    o3d.io.write_triangle_mesh(str(seq / "object.ply"), mesh, write_ascii=True)
    text = (seq / "object.ply").read_text()
    (seq / "object.ply").write_text(text.replace(f"element vertex {len(V)}\n", f"element vertex {n_vertices}\n"))


def _scale_depth(seq: Path, factor: float) -> None:
    """Every sensor depth PNG times `factor` (another unit)."""
    for p in sorted((seq / "depth").glob("*.png")):
        _png(p, np.clip(np.rint(_read_png(p) * factor), 0, 65535).astype(np.uint16))


def _camera(seq: Path, **entries) -> None:
    K = np.loadtxt(seq / "camera_matrix.txt")
    K[0, 2], K[1, 2] = entries.get("cx", K[0, 2]), entries.get("cy", K[1, 2])
    np.savetxt(seq / "camera_matrix.txt", K)


def _scale_object_poses(seq: Path, factor: float, only: int | None = None) -> None:
    """Every object pose's translation (or frame `only`'s) times `factor`."""
    for p in sorted((seq / "object_poses").glob("*.txt")):
        if only is None or p.stem == f"{only:04d}":
            T = np.loadtxt(p)
            T[:3, 3] *= factor
            np.savetxt(p, T)


CENTRE = 12  # 5x5 views: k = 2*5 + 2

# (id, breakage(seq), command, expected message regex). Commands: "info" (open only), "check"
# (`lift info --check`), "track" (`lift track --method icp`), "eval" (`lift eval` of the ground truth).
SEQUENCE_CASES = [
    # metadata.json
    ("metadata-not-utf8", lambda s: (s / "metadata.json").write_bytes(
        b'{"n_views": [5, 5], "x_spacing": 0.005, "note": "caf\xe9"}'), "info",
     r"metadata.json: metadata.json is not UTF-8 text \(byte 0xe9"),
    ("metadata-not-json", lambda s: (s / "metadata.json").write_text('{"n_views": [5, 5], '), "info",
     r"metadata.json: metadata.json is not valid JSON"),
    ("metadata-n-views-type", lambda s: _meta(s, n_views="5x5"), "info", r"'n_views' must be \[S, T\]"),
    ("metadata-no-spacing", lambda s: _meta(s, x_spacing=None), "info", r"'x_spacing' must be a positive number"),
    ("baseline-in-mm", lambda s: _meta(s, x_spacing=5), "track",
     r"camera_poses: the rig of camera_poses/ spans 20 mm horizontally, but metadata.json .* says 4 steps of "
     r"5000 mm .*check n_views and x_spacing \(metres\)"),
    ("baseline-10x", lambda s: _meta(s, x_spacing=0.05), "info", r"spans 20 mm horizontally.*x_spacing"),
    ("n-views-transposed", lambda s: _meta(s, n_views=[1, 25]), "info",
     r"spans 20 mm horizontally.*n_views \[1, 25\].*24 steps"),
    ("baseline-10-percent-off", lambda s: _meta(s, x_spacing=0.0055), "info",
     r"spans 20 mm horizontally, but metadata.json .* says 4 steps of 5.5 mm = 22 mm"),
    ("y-spacing-wrong", lambda s: _meta(s, y_spacing=0.01), "info", r"spans 20 mm vertically.*y_spacing"),
    # camera_poses/
    ("camera-poses-shuffled", lambda s: _swap(s / "camera_poses" / "0001.txt", s / "camera_poses" / "0007.txt"),
     "track", r"camera_poses/0001.txt: view 1 \(s=0, t=1\) sits at \(0.0, -5.0, 0.0\) mm .*shuffled"),
    ("camera-pose-unpadded-name", lambda s: (s / "camera_poses" / "0003.txt").rename(s / "camera_poses" / "3.txt"),
     "info", r"camera_poses: camera pose files must be named 0000.txt \.\.\. 0024.txt .*found '3.txt'"),
    ("camera-pose-missing", lambda s: (s / "camera_poses" / "0024.txt").unlink(), "info",
     r"camera_poses: expected S\*T = 25 camera pose files, found 24"),
    ("camera-pose-not-rigid", lambda s: np.savetxt(s / "camera_poses" / "0004.txt", np.diag([2.0, 1, 1, 1])),
     "info", r"0004.txt: .*not a rigid transform"),
    ("camera-matrix-not-utf8", lambda s: (s / "camera_matrix.txt").write_bytes(b"89.5 0 23.5\n0 89.5 17.5\n0 0 1\xff\n"),
     "info", r"camera_matrix.txt: camera matrix file is not UTF-8 text"),
    ("camera-matrix-malformed", lambda s: (s / "camera_matrix.txt").write_text("1 2 3\n4 five 6\n"), "info",
     r"camera_matrix.txt: camera matrix is not a whitespace-separated numeric matrix"),
    ("principal-point-outside", lambda s: _camera(s, cx=100.0), "info",
     r"camera_matrix.txt: principal point \(100, 17.5\) px lies outside the 48x36 subviews"),
    ("camera-matrix-of-another-size", lambda s: _camera(s, cx=47.5, cy=35.5), "info",
     r"camera_matrix.txt: principal point \(47.5, 35.5\) px is 49 % .* another image size"),
    # frame folders
    ("frame-gap", lambda s: (s / "LF_0001").rename(s / "LF_0003"), "track",
     r"seq: frames must be LF_0000 \.\.\. LF_0002 without gaps: LF_0001 is missing"),
    ("frame-unpadded", lambda s: [(s / f"LF_{i:04d}").rename(s / f"LF_{i}") for i in range(N_FRAMES)], "track",
     r"LF_0: not a frame folder name: frames are LF_NNNN"),
    ("frame-stray-old", lambda s: shutil.copytree(s / "LF_0002", s / "LF_0002_old"), "track",
     r"LF_0002_old: not a frame folder name"),
    ("frame-duplicate-number", lambda s: shutil.copytree(s / "LF_0001", s / "LF_00001"), "info",
     r"LF_00001: not a frame folder name"),
    ("frame-is-a-file", lambda s: (s / "LF_0003").write_text("x"), "info", r"LF_0003: is a file, expected a frame folder"),
    ("no-frames", lambda s: [shutil.rmtree(p) for p in s.glob("LF_*")], "info", r"no LF_xxxx frame folders"),
    # views
    ("view-missing", lambda s: (s / "LF_0001" / "0005.png").unlink(), "info",
     r"LF_0001: expected S\*T = 25 subview PNGs, found 24"),
    ("view-unpadded-name", lambda s: (s / "LF_0001" / "0005.png").rename(s / "LF_0001" / "5.png"), "info",
     r"LF_0001: subview PNGs must be named 0000.png \.\.\. 0024.png .*found '5.png'"),
    ("view-other-resolution", lambda s: _png(s / "LF_0002" / f"{CENTRE:04d}.png", np.zeros((30, 40, 3), np.uint8)),
     "track", r"LF_0002/0012.png: view size 40x30 differs from 48x36"),
    ("view-not-an-image", lambda s: (s / "LF_0001" / "0003.png").write_bytes(b"garbage"), "info",
     r"LF_0001/0003.png: cannot decode image"),
    ("view-truncated", lambda s: (s / "LF_0001" / f"{CENTRE:04d}.png").write_bytes(
        (s / "LF_0001" / f"{CENTRE:04d}.png").read_bytes()[:40]), "track", r"LF_0001/0012.png: cannot decode image"),
    ("view-truncated-check", lambda s: (s / "LF_0001" / "0003.png").write_bytes(
        (s / "LF_0001" / "0003.png").read_bytes()[:40]), "check", r"LF_0001/0003.png: cannot decode image"),
    # masks
    ("side-mask-wrong-size", lambda s: _png(s / "LF_0001" / "masks" / "0003.png", np.zeros((30, 40), np.uint8)),
     "info", r"LF_0001/masks/0003.png: mask is 40x30 but the views are 48x36"),
    ("mask-count", lambda s: (s / "LF_0001" / "masks" / "0003.png").unlink(), "info",
     r"LF_0001/masks: expected S\*T = 25 mask PNGs, found 24"),
    # an empty mask later on is the object out of sight (a lost frame: tests/method/test_occlusion.py)
    ("mask-empty-first-frame", lambda s: _png(s / "LF_0000" / "masks" / f"{CENTRE:04d}.png", np.zeros((36, 48), np.uint8)),
     "track", r"LF_0000/masks/0012.png: frame 0: mask is empty .*the first frame must show the object"),
    ("mask-all-true", lambda s: _png(s / "LF_0002" / "masks" / f"{CENTRE:04d}.png", np.full((36, 48), 255, np.uint8)),
     "track", r"LF_0002/masks/0012.png: frame 2: mask is all foreground"),
    ("mask-inverted", lambda s: [_png(p, 255 - _read_png(p)) for p in (s / "LF_0001" / "masks").glob("*.png")],
     "track", r"LF_0001/masks/0012.png: frame 1: mask covers 100% of the image border: inverted\?"),
    ("side-mask-inverted-check", lambda s: _png(s / "LF_0002" / "masks" / "0000.png",
                                                255 - _read_png(s / "LF_0002" / "masks" / "0000.png")),
     "check", r"LF_0002/masks/0000.png: frame 2: mask covers .* inverted"),
    # depth (read by the peers)
    ("depth-all-zero", lambda s: _png(s / "depth" / "0001.png", np.zeros((36, 48), np.uint16)), "track",
     r"depth/0001.png: frame 1: depth map is all zero"),
    ("depth-in-metres", lambda s: _png(s / "depth" / "0001.png",
                                       np.rint(_read_png(s / "depth" / "0001.png") / 1000).astype(np.uint16)),
     "track", r"depth/0001.png: frame 1: depth values are 1 mm \(median\).*written in metres"),
    ("depth-wrong-size", lambda s: _png(s / "depth" / "0002.png", np.full((30, 40), 500, np.uint16)), "track",
     r"depth/0002.png: frame 2: depth is 40x30, views 48x36"),
    ("depth-8-bit", lambda s: _png(s / "depth" / "0001.png", np.full((36, 48), 200, np.uint8)), "track",
     r"depth/0001.png: depth image must be 16-bit"),
    ("depth-missing", lambda s: (s / "depth" / "0001.png").unlink(), "track",
     r"method 'icp' needs the depth of every frame; depth/0001.png is missing"),
    # a depth map in another unit is plausible on its own; frame 0 is compared with the light field's depth
    ("depth-in-centimetres", lambda s: _scale_depth(s, 0.1), "track",
     r"depth/0000.png: frame 0: the depth map is 0.1\dx the depth the light field measures .*centimetres\?"),
    ("depth-tum-scale", lambda s: _scale_depth(s, 5.0), "check",
     r"depth/0000.png: frame 0: the depth map is [45].\d\dx the depth the light field measures"),
    ("depth-bad-check", lambda s: (s / "depth_gt" / "0002.png").write_bytes(b"\x89PNG\r\n\x1a\n broken"), "check",
     r"depth_gt/0002.png: cannot decode image"),
    # ground truth, mesh, prompt
    ("object-pose-missing", lambda s: (s / "object_poses" / "0001.txt").unlink(), "info",
     r"object_poses/0001.txt: object pose file is missing"),
    ("object-pose-not-rigid", lambda s: np.savetxt(s / "object_poses" / "0002.txt", np.diag([1.0, 1, 3, 1])), "info",
     r"object_poses/0002.txt: .*not a rigid transform"),
    ("object-poses-in-millimetres", lambda s: _scale_object_poses(s, 1000.0), "info",
     r"object_poses/0000.txt: object pose puts the object .* m from the camera .* millimetres\?"),
    ("object-pose-past-the-frames", lambda s: shutil.copy(s / "object_poses" / "0002.txt", s / "object_poses" / "0003.txt"),
     "info", r"object_poses: object pose 0003.txt is for a frame past the sequence's 3"),
    ("object-pose-behind-the-camera", lambda s: _scale_object_poses(s, -1.0, only=1), "info",
     r"object_poses/0001.txt: object pose puts the object behind the camera"),
    ("mesh-garbage", lambda s: (s / "object.ply").write_bytes(b"\x00\x01garbage"), "info",
     r"object.ply: not a PLY file"),
    ("mesh-truncated", lambda s: (s / "object.ply").write_bytes((s / "object.ply").read_bytes()[:300]), "info",
     r"object.ply: PLY is truncated"),
    ("mesh-header-count-lies", lambda s: _ascii_mesh_claiming(s, 50000), "info",
     r"object.ply: PLY header declares 50000 vertex, 12 face \(50012 data lines\), but the file holds 20"),
    ("mesh-header-count-short", lambda s: _ascii_mesh_claiming(s, 7), "info", r"object.ply: PLY header declares 7 vertex"),
    ("mesh-too-large", lambda s: (s / "object.ply").write_text("ply\nformat binary_little_endian 1.0\nelement vertex "
                                                             "900000000\nproperty float x\nend_header\n"), "info",
     r"object.ply: PLY declares 900000000 vertices \(at most 20000000"),
    ("object-poses-scaled-30x", lambda s: _scale_object_poses(s, 30.0), "check",  # within the 50 m bound
     r"object_poses/0000.txt: frame 0: the object pose puts the object at z = .* the depth the light field measures"),
    ("focal-length-in-other-units", lambda s: np.savetxt(s / "camera_matrix.txt", np.loadtxt(s / "camera_matrix.txt")
                                                         @ np.diag([100.0, 100.0, 1.0]) ), "info",
     r"camera_matrix.txt: focal length .* px is .*x the 48 px image width"),
    ("mesh-no-vertices", lambda s: (s / "object.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nend_header\n"),
     "info", r"object.ply: PLY has no vertices"),
    ("mesh-in-millimetres", lambda s: _scale_mesh(s, 1000.0), "track",
     r"object.ply: mesh is .* m across \(is it in millimetres\?"),
    ("mesh-in-millimetres-eval", lambda s: _scale_mesh(s, 1000.0), "eval", r"object.ply: mesh is .* m across"),
    ("prompt-not-utf8", lambda s: (s / "gdino_prompt.txt").write_bytes(b"bo\xeete\n"), "info",
     r"gdino_prompt.txt: prompt file is not UTF-8 text"),
    # views and links that are not what they seem
    ("view-16-bit-holding-8-bit", lambda s: _png(s / "LF_0001" / "0003.png",
                                                 _read_png(s / "LF_0001" / "0003.png").astype(np.uint16)), "check",
     r"LF_0001/0003.png: 16-bit image whose values all lie in 0-\d+: 8-bit values saved as 16-bit"),
    ("frame-folder-symlink-loop", lambda s: (shutil.rmtree(s / "LF_0002"), (s / "LF_0002").symlink_to(s / "LF_0002")),
     "info", r"LF_0002: is a symbolic link that loops"),
    ("view-broken-symlink", lambda s: ((s / "LF_0001" / "0003.png").unlink(),
                                       (s / "LF_0001" / "0003.png").symlink_to(s / "gone.png")), "info",
     r"LF_0001/0003.png: subview PNG is a broken symbolic link \(its target .*gone.png' does not exist\)"),
    # the sequence path itself
    ("sequence-is-a-file", lambda s: (shutil.rmtree(s), s.write_text("x")), "track",
     r"seq: expected a sequence folder, found a file"),
    ("sequence-missing", lambda s: shutil.rmtree(s), "track", r"seq: sequence folder does not exist"),
]


@pytest.mark.parametrize("case_id, breakage, command, pattern", SEQUENCE_CASES, ids=[c[0] for c in SEQUENCE_CASES])
def test_a_broken_sequence_is_one_line_and_exit_2(case_id, breakage, command, pattern, seq, tmp_path, capsys):
    breakage(seq)
    argv = {"info": ["info", seq], "check": ["info", seq, "--check"],
            "track": ["track", seq, "--out", tmp_path / "run", "--method", "icp"],
            "eval": ["eval", seq, tmp_path / "gt.npy"]}[command]
    if command == "eval":
        np.save(tmp_path / "gt.npy", np.stack([np.loadtxt(p) for p in sorted((seq / "object_poses").glob("*.txt"))]))
    rc, out, err = run_cli(argv, capsys)
    if command == "check":  # one line per problem; here there is one
        assert "check: 1 problem(s)" in out
    assert_one_line_error(rc, err, pattern)
    if command == "track":
        assert not (tmp_path / "run" / "poses.npy").exists()


def test_the_pristine_sequence_passes_every_check(seq, tmp_path, capsys):
    rc, out, err = run_cli(["info", seq, "--check"], capsys)
    assert rc == 0 and "everything decoded and valid (75 views, 75 masks, 3 depth, 3 depth_gt" in out, err
    rc, out, err = run_cli(["track", seq, "--out", tmp_path / "run", "--method", "icp"], capsys)
    assert rc == 0 and "ADD AUC" in out and "NOT TRACKED" not in out, err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["untracked_frames"] == 0 and m["untracked_frame_indices"] == []


def test_a_view_is_decoded_only_when_a_frame_is_read(seq, capsys):
    """`lift info` reads PNG headers, not pixels: a view cut short after its header is found by
    --check (and by a method loading the frame), not by a plain info."""
    p = seq / "LF_0002" / "0007.png"
    p.write_bytes(p.read_bytes()[:40])
    rc, out, err = run_cli(["info", seq], capsys)
    assert rc == 0 and "frames      3" in out, err


# --- unreadable files and folders (permissions) ---------------------------------------------------------

def _deny(monkeypatch, target: Path, method: str):
    """Make pathlib's `method` (read_bytes / iterdir) raise PermissionError for `target`, as a chmod 000
    would for a non-root user (the tests also run as root, where chmod does not stop reads)."""
    original = getattr(Path, method)
    target = Path(target)

    def denied(self, *a, **k):
        if Path(self) == target:
            raise PermissionError(13, "Permission denied", str(self))
        return original(self, *a, **k)

    monkeypatch.setattr(Path, method, denied)


@pytest.mark.parametrize("what, rel, method, pattern", [
    ("metadata", "metadata.json", "read_bytes", r"metadata.json: cannot read metadata.json \(Permission denied\)"),
    ("camera pose", "camera_poses/0003.txt", "read_bytes", r"0003.txt: cannot read camera pose file \(Permission denied\)"),
    ("object pose", "object_poses/0001.txt", "read_bytes", r"0001.txt: cannot read object pose file \(Permission denied\)"),
    ("view", "LF_0001/0012.png", "read_bytes", r"LF_0001/0012.png: cannot read image file \(Permission denied\)"),
    ("mask", "LF_0001/masks/0012.png", "read_bytes", r"masks/0012.png: cannot read image file \(Permission denied\)"),
    ("depth", "depth/0002.png", "read_bytes", r"depth/0002.png: cannot read image file \(Permission denied\)"),
    ("frame folder", "LF_0001", "iterdir", r"LF_0001: cannot list folder \(Permission denied\)"),
    ("masks folder", "LF_0001/masks", "iterdir", r"LF_0001/masks: cannot list folder \(Permission denied\)"),
    ("sequence folder", "", "iterdir", r"seq: cannot list sequence folder \(Permission denied\)"),
])
def test_an_unreadable_input_is_one_line(what, rel, method, pattern, seq, tmp_path, capsys, monkeypatch):
    _deny(monkeypatch, seq / rel if rel else seq, method)
    rc, out, err = run_cli(["track", seq, "--out", tmp_path / "run", "--method", "icp"], capsys)
    assert_one_line_error(rc, err, pattern)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_a_chmod_000_file_is_one_line(seq, tmp_path, capsys):
    p = seq / "LF_0001" / "0012.png"
    p.chmod(0)
    try:
        rc, out, err = run_cli(["track", seq, "--out", tmp_path / "run", "--method", "icp"], capsys)
    finally:
        p.chmod(0o644)
    assert_one_line_error(rc, err, r"0012.png: .*Permission denied")


# --- outputs -------------------------------------------------------------------------------------------

def test_out_is_an_existing_file(seq, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    rc, out, err = run_cli(["track", seq, "--out", tmp_path / "file", "--method", "icp"], capsys)
    assert_one_line_error(rc, err, r"file: --out is an existing file, not a folder")


def test_out_under_a_file(seq, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    rc, out, err = run_cli(["track", seq, "--out", tmp_path / "file" / "run", "--method", "icp"], capsys)
    assert_one_line_error(rc, err, r"--out lies under .*file, which is a file, not a folder")


def test_out_is_read_only(seq, tmp_path, capsys, monkeypatch):
    """A read-only folder (or file system): the first write, the lock file, fails in one line."""
    out = tmp_path / "ro"
    out.mkdir()
    real_open = os.open

    def ro_open(path, flags, *a, **k):
        if Path(path).parent == out and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", ro_open)
    rc, o, err = run_cli(["track", seq, "--out", out, "--method", "icp"], capsys)
    assert_one_line_error(rc, err, r"ro: cannot write in the run folder \(Permission denied\)")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_is_chmod_read_only(seq, tmp_path, capsys):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        rc, o, err = run_cli(["track", seq, "--out", out, "--method", "icp"], capsys)
    finally:
        out.chmod(0o755)
    assert_one_line_error(rc, err, r"ro: cannot write in the run folder \(Permission denied\)")


def _gt_npy(seq: Path, path: Path) -> Path:
    np.save(path, np.stack([np.loadtxt(p) for p in sorted((seq / "object_poses").glob("*.txt"))]))
    return path


def test_eval_out_is_a_folder(seq, tmp_path, capsys):
    poses = _gt_npy(seq, tmp_path / "p.npy")
    (tmp_path / "dir").mkdir()
    rc, out, err = run_cli(["eval", seq, poses, "--out", tmp_path / "dir"], capsys)
    assert_one_line_error(rc, err, r"dir: --out is a folder; give the metrics file to write, e.g. .*dir/metrics.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "p.npy", "seq"]  # no dir.tmp left behind
    assert not any((tmp_path / "dir").iterdir())
    rc, out, err = run_cli(["eval", seq, poses, "--out", tmp_path / "dir" / "m.json"], capsys)
    assert rc == 0 and json.loads((tmp_path / "dir" / "m.json").read_text())["frames"] == N_FRAMES


def test_eval_out_under_a_file(seq, tmp_path, capsys):
    poses = _gt_npy(seq, tmp_path / "p.npy")
    rc, out, err = run_cli(["eval", seq, poses, "--out", tmp_path / "p.npy" / "m.json"], capsys)
    assert_one_line_error(rc, err, r"m.json: cannot write the metrics file: it lies under .*p.npy, which is a file")


@pytest.mark.parametrize("case_id, content, pattern", [
    ("empty-npy", b"", r"p.npy: poses file is empty"),
    ("header-only-npy", None, r"p.npy: poses file is truncated|p.npy: cannot read poses"),
    ("not-npy", b"hello", r"p.npy: cannot read poses"),
    ("pickled-npy", "pickle", r"p.npy: cannot read poses"),
    ("wrong-count", "short", r"p.npy: 2 poses for a sequence of 3 frames"),
    ("not-rigid", "scaled", r"p.npy: poses .*rigid"),
], ids=lambda v: v if isinstance(v, str) and "-" in v else None)
def test_eval_bad_poses_file(case_id, content, pattern, seq, tmp_path, capsys):
    p = tmp_path / "p.npy"
    gt = np.load(_gt_npy(seq, p))
    if content is None:
        p.write_bytes(p.read_bytes()[:128])  # the .npy header, no data
    elif content == "pickle":
        np.save(p, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    elif content == "short":
        np.save(p, gt[:2])
    elif content == "scaled":
        np.save(p, gt * 2)
    else:
        p.write_bytes(content)
    rc, out, err = run_cli(["eval", seq, p], capsys)
    assert_one_line_error(rc, err, pattern)


def test_eval_poses_text_not_utf8(seq, tmp_path, capsys):
    p = tmp_path / "p.txt"
    p.write_bytes(b"1 0 0 0 \xff\n")
    rc, out, err = run_cli(["eval", seq, p], capsys)
    assert_one_line_error(rc, err, r"p.txt: poses text file is not UTF-8")


# --- run folders: damaged logs, lost run.json, other runs --------------------------------------------------

def _track(seq, out, capsys, *extra):
    return run_cli(["track", seq, "--out", out, "--method", "icp", *extra], capsys)


def test_non_utf8_bytes_in_frames_jsonl_are_recomputed(seq, tmp_path, capsys):
    ref, out = tmp_path / "ref", tmp_path / "run"
    assert _track(seq, ref, capsys)[0] == 0
    assert _track(seq, out, capsys, "--max-frames", "2")[0] == 0
    log = out / "frames.jsonl"
    lines = log.read_bytes().split(b"\n")
    log.write_bytes(lines[0] + b"\n" + lines[1][:30] + b"\xff\xfe" + lines[1][30:] + b"\n")
    rc, text, err = _track(seq, out, capsys)
    assert rc == 0 and "line 2 is not UTF-8 text; kept the first 1 frames" in text, err
    assert "2 computed now" in text
    assert np.array_equal(np.load(out / "poses.npy"), np.load(ref / "poses.npy"))  # icp is bitwise reproducible


def test_a_truncated_run_json_is_repaired_from_the_frames(seq, tmp_path, capsys):
    out = tmp_path / "run"
    assert _track(seq, out, capsys, "--max-frames", "2")[0] == 0
    run_json = out / "run.json"
    run_json.write_bytes(run_json.read_bytes()[:25])
    rc, text, err = _track(seq, out, capsys)
    assert rc == 0 and "run.json: unreadable (cut short or damaged); rewritten from the 2 frames" in text, err
    assert "--overwrite" not in text + err and "1 computed now" in text
    assert json.loads(run_json.read_text())["state"] == "complete"


def test_frames_of_another_run_without_run_json_are_refused(seq, tmp_path, capsys):
    out = tmp_path / "run"
    assert _track(seq, out, capsys, "--set", "constant_velocity=false", "--max-frames", "2")[0] == 0
    (out / "run.json").unlink()
    rc, text, err = _track(seq, out, capsys)
    assert_one_line_error(rc, err, r"run: run.json is missing and frames.jsonl holds a run with other settings "
                                   r"\(settings hash [0-9a-f]{16}, this run's [0-9a-f]{16}\); use --overwrite")


def test_records_of_another_run_are_never_mixed_in(seq, tmp_path, capsys):
    """Records carrying another settings hash (a second writer, an old folder) are dropped and redone."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert _track(seq, a, capsys)[0] == 0
    assert _track(seq, b, capsys, "--set", "constant_velocity=false")[0] == 0
    lines_a = (a / "frames.jsonl").read_text().splitlines()
    lines_b = (b / "frames.jsonl").read_text().splitlines()
    (a / "frames.jsonl").write_text("\n".join(lines_a[:2] + lines_b[2:]) + "\n")  # frame 2 from run b
    rc, text, err = _track(seq, a, capsys)
    assert rc == 0 and "1 record(s) of another run or out of order; kept the first 2 frames" in text, err
    hashes = {json.loads(ln)["settings_hash"] for ln in (a / "frames.jsonl").read_text().splitlines()}
    assert len(hashes) == 1 and hashes == {json.loads((a / "run.json").read_text())["settings_hash"]}


def test_a_second_writer_is_refused_while_the_first_holds_the_lock(seq, tmp_path):
    from lift_nb.errors import LiftDataError
    from lift_nb.harness import track_sequence
    from lift_nb.io.results import RunLock

    out = tmp_path / "run"
    out.mkdir()
    with RunLock(out):  # the first writer (this process, pid known) holds OUT/.lock
        with pytest.raises(LiftDataError, match=rf"another lift run \(pid {os.getpid()}\) is writing this run folder"):
            track_sequence(seq, out, "icp")
        assert not (out / "frames.jsonl").exists() and not (out / "run.json").exists()
    res = track_sequence(seq, out, "icp")  # released: the next writer goes ahead
    assert res.complete


def test_a_second_writer_in_another_process_is_refused(seq, tmp_path, capsys):
    import subprocess
    import sys

    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from lift_nb.io.results import RunLock\n"
        f"l = RunLock({str(out)!r}).acquire(); print('held', flush=True); sys.stdin.read()")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        rc, text, err = _track(seq, out, capsys)
        assert_one_line_error(rc, err, rf"run: another lift run \(pid {holder.pid}\) is writing this run folder; "
                                       "wait for it to finish or use another --out")
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    assert _track(seq, out, capsys)[0] == 0


# --- frames a method could not track -------------------------------------------------------------------

def test_untracked_frames_are_on_the_console_and_in_metrics(seq, tmp_path, capsys):
    """Depth missing on the object in frame 2 (the rest of the image keeps its depth): icp keeps the
    prediction; that is said on the console and counted in metrics.json, not only in frames.jsonl."""
    d = _read_png(seq / "depth" / "0002.png")
    m = _read_png(seq / "LF_0002" / "masks" / f"{CENTRE:04d}.png") > 0
    d[m] = 0
    _png(seq / "depth" / "0002.png", d)
    rc, text, err = _track(seq, tmp_path / "run", capsys)
    assert rc == 0, err
    assert "frame 2/3:" in text and "NOT TRACKED (too_few_points)" in text
    assert "1 of 2 frames were not tracked (the method kept its prediction): frames 2" in text
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["untracked_frames"] == 1 and metrics["untracked_frame_indices"] == [2]
    assert metrics["flagged_frames"]["too_few_points"] == [2]


# --- depth only for methods that read it -------------------------------------------------------------------

def test_a_broken_depth_png_does_not_stop_a_method_that_never_reads_depth(seq, tmp_path, capsys, monkeypatch):
    from lift_nb.harness import Method
    from lift_nb.harness import registry

    monkeypatch.setattr(registry, "_METHODS", dict(registry._METHODS))  # the test method stays local

    @registry.register_method
    class _StandStill(Method):
        """Keeps the first pose; reads views and masks only (like lift with its default settings)."""

        name = "test-stand-still"
        needs = ("rgb", "mask")

        def init(self, frame, pose0):
            self.pose = pose0
            frame.lightfield()  # every view and mask
            return {}

        def step(self, frame):
            assert frame.depth is None and frame.lightfield().depth is None
            return self.pose, {}

    (seq / "depth" / "0001.png").write_bytes(b"not a png")
    rc, text, err = run_cli(["track", seq, "--out", tmp_path / "still", "--method", "test-stand-still"], capsys)
    assert rc == 0 and "ADD AUC" in text, err
    rc, text, err = _track(seq, tmp_path / "icp", capsys)  # icp reads depth: refused, naming the file
    assert_one_line_error(rc, err, r"depth/0001.png: cannot decode image")


def test_lift_reads_depth_only_when_its_points_come_from_the_sensor():
    from lift_nb.harness import make_method

    assert make_method("icp").reads_depth()
    assert not make_method("lift").reads_depth()
    assert make_method("lift", {"points.source": "sensor"}).reads_depth()


# --- make reports on a clean clone ------------------------------------------------------------------------

def test_reports_on_a_clean_clone_name_the_command_to_run_first(tmp_path, capsys):
    import nbformat

    from lift_nb.errors import LiftDataError
    from lift_nb.reports import run_reports

    nbs, params = tmp_path / "notebooks", tmp_path / "params"
    nbs.mkdir()
    params.mkdir()
    nbformat.write(nbformat.v4.new_notebook(), str(nbs / "07_x.ipynb"))
    (params / "07_x.yaml").write_text("sequence: data/synthetic/no_such_sequence\nruns_dir: reports/bench/runs/nope\n")
    with pytest.raises(LiftDataError, match=r"2 input\(s\) of the full run are missing, first "
                                            r"data/synthetic/no_such_sequence \(notebook 07_x\): run `make data` first "
                                            r".*then `make bench`.*or `make reports-smoke`"):
        run_reports(out=tmp_path / "out", notebooks_dir=nbs, params_dir=params, log=lambda *_: None)
    (params / "07_x.yaml").write_text("runs_dir: reports/bench/runs/nope\n")
    with pytest.raises(LiftDataError, match=r"reports/bench/runs/nope .*run `make bench` first"):
        run_reports(out=tmp_path / "out", notebooks_dir=nbs, params_dir=params, log=lambda *_: None)
    assert not (tmp_path / "out").exists()  # nothing was run


@pytest.mark.parametrize("case_id, extra, pattern", [
    ("max-frames-0", ["--max-frames", "0"], r"--max-frames must be a whole number >= 1, got 0"),
    ("max-frames-negative", ["--max-frames", "-1"], r"--max-frames must be a whole number >= 1, got -1"),
    ("init-pose-in-millimetres", ["--init-pose", "mm"], r"initial pose puts the object .* m from the camera"),
    ("init-pose-behind-the-camera", ["--init-pose", "behind"], r"initial pose puts the object behind the camera"),
    ("init-pose-outside-the-image", ["--init-pose", "aside"], r"initial pose puts the object's origin at pixel .* "
                                                               r"outside the 48x36 centre view"),
], ids=lambda v: v if isinstance(v, str) and "-" in v else None)
def test_bad_track_arguments_are_one_line(case_id, extra, pattern, seq, tmp_path, capsys):
    if "--init-pose" in extra:
        T = np.loadtxt(seq / "object_poses" / "0000.txt")
        T[:3, 3] = {"mm": T[:3, 3] * 1000, "behind": T[:3, 3] * [1, 1, -1], "aside": T[:3, 3] + [T[2, 3], 0, 0]}[extra[1]]
        np.save(tmp_path / "init.npy", T[None])
        extra = ["--init-pose", tmp_path / "init.npy"]
    rc, out, err = run_cli(["track", seq, "--out", tmp_path / "run", "--method", "icp", *extra], capsys)
    assert_one_line_error(rc, err, pattern)


def test_out_inside_the_sequence_is_refused(seq, capsys):
    for out in (seq, seq / "run", seq / "LF_0001" / "run"):
        rc, _, err = run_cli(["track", seq, "--out", out, "--method", "icp"], capsys)
        assert_one_line_error(rc, err, r"is inside the sequence folder .*choose a folder outside it")
        assert not (seq / "run").exists() and not (seq / "run.json").exists()
