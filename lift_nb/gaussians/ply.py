"""3DGS PLY files in the INRIA layout, read and written with numpy.

Layout (graphdeco-inria/gaussian-splatting ``save_ply``): binary little-endian, one ``vertex``
element, float32 properties ``x y z nx ny nz f_dc_0..2 f_rest_0..(3·((L+1)²−1)−1) opacity
scale_0..2 rot_0..3``. Values are pre-activation: opacity is a logit, scales are natural logs,
rot is a (w, x, y, z) quaternion. ``f_rest`` is channel-major: the R coefficients 1..K−1, then G,
then B. Normals are written as zeros. The reader finds properties by name, so files without
normals (gsplat ``export_splats``) or with extra properties also load.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..errors import LiftDataError
from .container import Gaussians
from .sh import MAX_SH_DEGREE, num_sh_bases

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def ply_property_names(sh_degree: int) -> list[str]:
    """Vertex property names of the INRIA layout for SH degree `sh_degree`."""
    n_rest = 3 * (num_sh_bases(sh_degree) - 1)
    return (
        ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{i}" for i in range(n_rest)]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    )


def save_ply(path: str | Path, gaussians: Gaussians) -> Path:
    """Write `gaussians` as an INRIA-layout 3DGS PLY (values stored as they are held: logits, log scales)."""
    path = Path(path)
    g = gaussians.detach().to(device="cpu", dtype=torch.float32)
    n, k = len(g), g.sh.shape[1]
    sh = g.sh.numpy()
    columns = [
        g.means.numpy(),
        np.zeros((n, 3), np.float32),
        sh[:, 0, :],
        # channel-major: (N, K-1, 3) -> (N, 3, K-1) -> flat
        np.transpose(sh[:, 1:, :], (0, 2, 1)).reshape(n, 3 * (k - 1)),
        g.opacity_logits.numpy()[:, None],
        g.log_scales.numpy(),
        g.quats.numpy(),
    ]
    data = np.ascontiguousarray(np.concatenate(columns, axis=1), dtype="<f4")
    names = ply_property_names(g.sh_degree)
    assert data.shape[1] == len(names)
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property float {name}" for name in names]
    header += ["end_header"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(data.tobytes())
    return path


def _read_header(f, path: Path):
    first = f.readline()
    if first.strip() != b"ply":
        raise LiftDataError("not a PLY file (first line is not 'ply')", path)
    fmt, elements = None, []  # elements: [name, count, [(prop, dtype)]]
    while True:
        line = f.readline()
        if not line:
            raise LiftDataError("PLY header has no end_header line", path)
        words = line.decode("ascii", errors="replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        if words[0] == "format":
            fmt = words[1] if len(words) > 1 else None
        elif words[0] == "element" and len(words) == 3:
            elements.append([words[1], int(words[2]), []])
        elif words[0] == "property" and elements:
            if words[1] == "list":
                name = elements[-1][0]
                raise LiftDataError(f"PLY element '{name}' has a list property; not a Gaussian splat file", path)
            if words[1] not in _PLY_TYPES:
                raise LiftDataError(f"PLY property type '{words[1]}' is not supported", path)
            elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
        else:
            raise LiftDataError(f"cannot parse PLY header line {line!r}", path)
    if fmt != "binary_little_endian":
        raise LiftDataError(f"PLY format '{fmt}' is not supported (only binary_little_endian)", path)
    if not elements or elements[0][0] != "vertex":
        raise LiftDataError("PLY file has no leading 'vertex' element", path)
    return elements[0]


def load_ply(path: str | Path, dtype: torch.dtype = torch.float32, device=None) -> Gaussians:
    """Read a 3DGS PLY (INRIA layout or gsplat's; properties found by name).

    Args:
        path: the .ply file.
        dtype, device: of the returned tensors.

    Returns:
        Gaussians with the stored (pre-activation) values; the SH degree follows the number of
        ``f_rest_*`` properties (none: degree 0).

    Raises:
        LiftDataError: naming the file, for a missing file, a header that is not a binary
            little-endian Gaussian PLY, missing properties, a bad f_rest count or a short file.
    """
    path = Path(path)
    if not path.is_file():
        raise LiftDataError("PLY file not found", path)
    with open(path, "rb") as f:
        _, count, props = _read_header(f, path)
        record = np.dtype([(name, "<" + code) for name, code in props])
        raw = f.read(record.itemsize * count)
    if len(raw) < record.itemsize * count:
        raise LiftDataError(f"PLY file is truncated: {count} vertices need {record.itemsize * count} bytes of data, "
                            f"found {len(raw)}", path)
    table = np.frombuffer(raw, dtype=record, count=count)
    names = set(record.names)
    required = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
                "rot_0", "rot_1", "rot_2", "rot_3"]  # fmt: skip
    missing = [p for p in required if p not in names]
    if missing:
        raise LiftDataError(f"PLY vertex element lacks Gaussian properties {missing}", path)
    n_rest = sum(1 for p in names if p.startswith("f_rest_"))
    degree = next((d for d in range(MAX_SH_DEGREE + 1) if 3 * (num_sh_bases(d) - 1) == n_rest), None)
    if degree is None or any(f"f_rest_{i}" not in names for i in range(n_rest)):
        raise LiftDataError(f"PLY has {n_rest} f_rest_* properties; expected 0, 9, 24 or 45 numbered from 0", path)

    def cols(keys):
        if not keys:
            return np.zeros((count, 0))
        return np.stack([np.asarray(table[k], dtype=np.float64) for k in keys], axis=1)

    k = num_sh_bases(degree)
    dc = cols(["f_dc_0", "f_dc_1", "f_dc_2"])
    rest = cols([f"f_rest_{i}" for i in range(n_rest)]).reshape(count, 3, k - 1).transpose(0, 2, 1)
    sh = np.concatenate([dc[:, None, :], rest], axis=1)
    arrays = dict(
        means=cols(["x", "y", "z"]),
        quats=cols(["rot_0", "rot_1", "rot_2", "rot_3"]),
        log_scales=cols(["scale_0", "scale_1", "scale_2"]),
        opacity_logits=cols(["opacity"])[:, 0],
        sh=sh,
    )
    return Gaussians(**{name: torch.as_tensor(np.ascontiguousarray(a), dtype=dtype, device=device)
                        for name, a in arrays.items()})
