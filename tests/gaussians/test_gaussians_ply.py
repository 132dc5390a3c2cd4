"""3DGS PLY (INRIA layout) writing and reading."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import load_ply, ply_property_names, save_ply
from lift_nb.testing import normal_gaussians


def _random_set(n, degree, seed=0):
    return normal_gaussians(n, degree, seed, log_scale_mean=-4.0, log_scale_std=1.0, dtype=torch.float32)


@pytest.mark.parametrize("degree", [0, 1, 3])
def test_round_trip(tmp_path, degree):
    gs = _random_set(37, degree)
    path = save_ply(tmp_path / "splat.ply", gs)
    back = load_ply(path)
    assert back.sh_degree == degree
    for name, t in gs.parameters().items():
        torch.testing.assert_close(getattr(back, name), t, rtol=0, atol=0)


def test_layout_is_inria(tmp_path):
    gs = _random_set(5, 3)
    path = save_ply(tmp_path / "splat.ply", gs)
    raw = path.read_bytes()
    header, body = raw.split(b"end_header\n", 1)
    lines = header.decode().splitlines()
    assert lines[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 5"]
    names = [ln.split()[2] for ln in lines if ln.startswith("property float ")]
    assert names == ply_property_names(3)
    assert names[:9] == ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    assert names[9:54] == [f"f_rest_{i}" for i in range(45)]
    assert names[54:] == ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    table = np.frombuffer(body, dtype="<f4").reshape(5, len(names))
    sh = gs.sh.numpy()
    np.testing.assert_array_equal(table[:, 3:6], 0.0)  # normals
    np.testing.assert_array_equal(table[:, 6:9], sh[:, 0, :])
    # f_rest is channel-major: the 15 red coefficients, then green, then blue.
    np.testing.assert_array_equal(table[:, 9:24], sh[:, 1:, 0])
    np.testing.assert_array_equal(table[:, 24:39], sh[:, 1:, 1])
    np.testing.assert_array_equal(table[:, 39:54], sh[:, 1:, 2])
    np.testing.assert_array_equal(table[:, 54], gs.opacity_logits.numpy())
    np.testing.assert_array_equal(table[:, 58:62], gs.quats.numpy())


def test_reads_files_without_normals_in_another_order(tmp_path):
    # gsplat's export_splats layout: no normals; properties are found by name.
    gs = _random_set(4, 1)
    names = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2"] + [f"f_rest_{i}" for i in range(9)]
    names += ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    sh = gs.sh.numpy()
    cols = [gs.means.numpy(), sh[:, 0], sh[:, 1:].transpose(0, 2, 1).reshape(4, 9), gs.opacity_logits.numpy()[:, None],
            gs.log_scales.numpy(), gs.quats.numpy()]  # fmt: skip
    data = np.concatenate(cols, 1).astype("<f4")
    header = "ply\nformat binary_little_endian 1.0\ncomment made by a test\nelement vertex 4\n"
    header += "".join(f"property float {n}\n" for n in names) + "end_header\n"
    path = tmp_path / "g.ply"
    path.write_bytes(header.encode() + data.tobytes())
    back = load_ply(path)
    torch.testing.assert_close(back.sh, gs.sh)
    torch.testing.assert_close(back.quats, gs.quats)


def test_bad_files(tmp_path):
    with pytest.raises(LiftDataError, match="not found"):
        load_ply(tmp_path / "missing.ply")
    ascii_file = tmp_path / "ascii.ply"
    ascii_file.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n")
    with pytest.raises(LiftDataError, match="ascii"):
        load_ply(ascii_file)
    mesh = tmp_path / "mesh.ply"
    mesh.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n"
                     b"property float y\nproperty float z\nend_header\n" + np.zeros(3, "<f4").tobytes())
    with pytest.raises(LiftDataError, match="lacks Gaussian properties"):
        load_ply(mesh)
    good = save_ply(tmp_path / "good.ply", _random_set(3, 0))
    truncated = tmp_path / "short.ply"
    truncated.write_bytes(good.read_bytes()[:-10])
    with pytest.raises(LiftDataError, match="truncated"):
        load_ply(truncated)
    not_ply = tmp_path / "x.ply"
    not_ply.write_bytes(b"hello")
    with pytest.raises(LiftDataError, match="not a PLY"):
        load_ply(not_ply)
