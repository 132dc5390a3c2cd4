"""Object meshes: PLY read and written by `plyfile` (numpy arrays, no hidden padding), any other
format (OBJ, STL, ...) read by Open3D; every reader gives clear errors naming the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import LiftDataError


def _fan_triangles(faces) -> np.ndarray:
    """(M, 3) int64 triangles of a PLY face list (triangles kept, polygons split into fans)."""
    faces = list(faces)
    if not faces:
        return np.zeros((0, 3), np.int64)
    lengths = np.array([len(f) for f in faces])
    if np.all(lengths == 3):
        return np.stack([np.asarray(f, np.int64) for f in faces])
    tris = [(f[0], f[i], f[i + 1]) for f in faces for i in range(1, len(f) - 1)]
    return np.asarray(tris, np.int64).reshape(-1, 3)


def _read_ply(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices (N, 3) float64, triangles (M, 3) int64, colours (N, 3) float64 in [0, 1] or None) of a
    PLY file. The header is checked first (check_ply_header), so nothing is allocated for a file that
    cannot hold what it declares."""
    import plyfile

    check_ply_header(path)
    try:
        ply = plyfile.PlyData.read(str(path), mmap=False)
    except plyfile.PlyParseError as exc:
        raise LiftDataError(f"PLY cannot be parsed ({exc})", path) from None
    except (ValueError, EOFError, UnicodeDecodeError) as exc:
        raise LiftDataError(f"PLY body does not match its header ({exc})", path) from None
    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise LiftDataError("PLY has no vertex element", path)
    vertex = ply["vertex"].data
    fields = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(fields):
        raise LiftDataError(f"PLY vertices have no x, y, z properties (they have {', '.join(fields)})", path)
    V = np.stack([np.asarray(vertex[c], np.float64) for c in "xyz"], axis=1)
    T = np.zeros((0, 3), np.int64)
    if "face" in names:
        face = ply["face"].data
        key = next((k for k in ("vertex_indices", "vertex_index") if k in (face.dtype.names or ())), None)
        if key is not None:
            T = _fan_triangles(face[key])
            if T.size and (T.min() < 0 or T.max() >= len(V)):
                raise LiftDataError(f"PLY faces index vertex {int(T.max())} of {len(V)}", path)
    colors = None
    if {"red", "green", "blue"} <= set(fields):
        C = np.stack([np.asarray(vertex[c], np.float64) for c in ("red", "green", "blue")], axis=1)
        integer = np.issubdtype(vertex.dtype["red"], np.integer)
        colors = np.clip(C / 255.0 if integer else C, 0.0, 1.0)
    return V, T, colors


def _read_other(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The same triple for a non-PLY mesh (Open3D's readers); a file with points but no faces gives
    its points as vertices."""
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    V = np.asarray(mesh.vertices, dtype=np.float64)
    if V.shape[0] == 0:
        V = np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=np.float64)
    T = np.asarray(mesh.triangles, dtype=np.int64).reshape(-1, 3)
    colors = np.asarray(mesh.vertex_colors, dtype=np.float64) if mesh.has_vertex_colors() else None
    return V, T, colors


def _read_checked(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices, triangles, colours or None) of a mesh file, after the checks every reader shares."""
    path = Path(path)
    if not path.is_file():
        raise LiftDataError("mesh file is missing", path)
    is_ply = path.suffix.lower() == ".ply"
    if not is_ply:
        with open(path, "rb") as fh:
            is_ply = fh.read(3) == b"ply"
    V, T, colors = _read_ply(path) if is_ply else _read_other(path)
    if V.shape[0] == 0:
        raise LiftDataError("mesh has no vertices (empty or unreadable file)", path)
    if not np.all(np.isfinite(V)):
        raise LiftDataError("mesh vertices contain NaN or infinite values", path)
    return V, T, colors


# A mesh is read whole to score ADD on its vertices: larger ones are refused before any
# allocation (100 M vertices would be 2.4 GB of float64 alone; the suite's meshes have < 10 k).
MAX_MESH_VERTICES = 20_000_000

_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def check_ply_header(path: str | Path) -> int:
    """Check a PLY file without decoding it (cheap, done when a sequence is opened): the magic line,
    a known format, an `element vertex N` with N > 0, and for binary files enough bytes for the N
    vertices. Returns N. LiftDataError naming the path and the problem otherwise."""
    from .files import os_problem

    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
            size = path.stat().st_size
    except OSError as exc:
        raise LiftDataError(f"cannot read the mesh ({os_problem(exc)})", path) from None
    if not head.startswith(b"ply"):
        raise LiftDataError("not a PLY file (no 'ply' magic line): write the object mesh as PLY", path)
    end = head.find(b"end_header")
    if end < 0:
        raise LiftDataError("PLY header has no end_header line (truncated or not a PLY file)", path)
    body_start = head.find(b"\n", end) + 1
    try:
        lines = head[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise LiftDataError("PLY header is not ASCII text", path) from None
    fmt, n_vertices, vertex_bytes, element = None, None, 0, None
    counts: dict[str, int] = {}
    for line in lines:
        words = line.split()
        if not words:
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            element = words[1]
            try:
                counts[element] = int(words[2])
            except ValueError:
                raise LiftDataError(f"PLY {element} count {words[2]!r} is not a number", path) from None
            if element == "vertex":
                n_vertices = counts[element]
        elif words[0] == "property" and element == "vertex" and vertex_bytes is not None:
            if words[1] == "list" or words[1] not in _PLY_SIZES:
                vertex_bytes = None  # unusual layout: the reader decides
            else:
                vertex_bytes += _PLY_SIZES[words[1]]
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise LiftDataError(f"PLY format {fmt!r} is not ascii or binary_little/big_endian", path)
    if not n_vertices or n_vertices <= 0:
        raise LiftDataError("PLY has no vertices ('element vertex 0' or none)", path)
    if n_vertices > MAX_MESH_VERTICES:
        raise LiftDataError(f"PLY declares {n_vertices} vertices (at most {MAX_MESH_VERTICES}: an object mesh for "
                            "ADD needs far fewer; decimate it)", path)
    if fmt != "ascii" and vertex_bytes and size < body_start + n_vertices * vertex_bytes:
        raise LiftDataError(f"PLY is truncated: {size} bytes, its {n_vertices} vertices need "
                            f"{body_start + n_vertices * vertex_bytes}", path)
    if fmt == "ascii":
        # an ASCII PLY has one line per element: a header that claims more would be padded with
        # zeros by the reader (or, claiming 1e9, exhaust the memory before any check); one that
        # claims fewer reads faces as vertices
        lines_held = _count_data_lines(path, body_start)
        declared = sum(counts.values())
        if lines_held != declared:
            what = ", ".join(f"{n} {e}" for e, n in counts.items())
            raise LiftDataError(f"PLY header declares {what} ({declared} data lines), but the file holds "
                                f"{lines_held}: the header's counts are wrong", path)
    return n_vertices


def _count_data_lines(path: Path, start: int, chunk: int = 1 << 20) -> int:
    """Non-empty lines of a text file from byte `start` on (streamed: any size, little memory)."""
    n, last = 0, b"\n"
    with open(path, "rb") as fh:
        fh.seek(start)
        while True:
            block = fh.read(chunk)
            if not block:
                break
            n += block.count(b"\n") - block.count(b"\n\n") - block.count(b"\n\r\n")
            last = block[-1:]
    return n + (last != b"\n")


def check_model_points(V: np.ndarray, path: str | Path | None = None) -> np.ndarray:
    """Refuse model points that cannot be an object in metres (their box diagonal outside 1 mm–5 m:
    most likely a mesh in millimetres, or a degenerate one)."""
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    if not 1e-3 <= diag <= 5.0:
        hint = " (is it in millimetres? object meshes are in metres)" if diag > 5.0 else ""
        raise LiftDataError(f"mesh is {diag:.4g} m across{hint}", path)
    return V


def read_mesh_vertices(path: str | Path) -> np.ndarray:
    """(N, 3) float64 vertices of a mesh file (PLY, or anything Open3D reads: OBJ, STL, ...), metres."""
    return _read_checked(path)[0]


def read_mesh(path: str | Path):
    """(vertices (N, 3) float64, triangles (M, 3) int64) of a triangle mesh."""
    V, T, _ = _read_checked(path)
    return V, T


def read_mesh_vertex_colors(path: str | Path) -> np.ndarray | None:
    """(N, 3) float64 vertex colours in [0, 1] of a mesh file, or None when it has none."""
    return _read_checked(path)[2]


def write_mesh_ply(path: str | Path, vertices: np.ndarray, triangles: np.ndarray,
                   colors: np.ndarray | None = None) -> Path:
    """Write a binary little-endian PLY triangle mesh: float64 x, y, z (metres), optional uchar red,
    green, blue from (N, 3) colours in [0, 1], faces as uchar-counted int32 `vertex_indices`."""
    import plyfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(triangles, dtype=np.int32).reshape(-1, 3)
    vdtype = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if colors is not None:
        vdtype += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vert = np.empty(len(V), dtype=vdtype)
    vert["x"], vert["y"], vert["z"] = V.T
    if colors is not None:
        C = np.round(np.clip(np.asarray(colors, dtype=np.float64).reshape(-1, 3), 0, 1) * 255).astype(np.uint8)
        vert["red"], vert["green"], vert["blue"] = C.T
    face = np.empty(len(T), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = T
    elements = [plyfile.PlyElement.describe(vert, "vertex"),
                plyfile.PlyElement.describe(face, "face", len_types={"vertex_indices": "u1"},
                                            val_types={"vertex_indices": "i4"})]
    try:
        plyfile.PlyData(elements, text=False, byte_order="<").write(str(path))
    except OSError as exc:
        from .files import os_problem

        raise LiftDataError(f"cannot write the mesh ({os_problem(exc)})", path) from None
    return path
