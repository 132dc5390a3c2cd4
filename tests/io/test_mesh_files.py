"""Object meshes through plyfile: round trips against an independent reader (Open3D), the file
layouts other tools write (ASCII, polygons, float colours), and files that lie."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.io.mesh import check_ply_header, read_mesh, read_mesh_vertex_colors, read_mesh_vertices, write_mesh_ply


def _mesh(seed=0, n=40, m=30):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * 0.05, rng.integers(0, n, size=(m, 3)), rng.random((n, 3))


def test_binary_round_trip_agrees_with_open3d(tmp_path):
    import open3d as o3d

    V, T, C = _mesh()
    path = write_mesh_ply(tmp_path / "m.ply", V, T, C)
    assert check_ply_header(path) == len(V)
    V2, T2 = read_mesh(path)
    np.testing.assert_array_equal(V2, V)  # float64 on disk: exact
    np.testing.assert_array_equal(T2, T)
    # colours are stored as uchar: within half a step
    assert np.abs(read_mesh_vertex_colors(path) - C).max() <= 0.5 / 255 + 1e-12
    other = o3d.io.read_triangle_mesh(str(path))
    np.testing.assert_array_equal(np.asarray(other.vertices), V)
    np.testing.assert_array_equal(np.asarray(other.triangles), T)
    np.testing.assert_allclose(np.asarray(other.vertex_colors), read_mesh_vertex_colors(path))


def test_ascii_polygons_and_float_colours(tmp_path):
    path = tmp_path / "quad.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                    "property float z\nproperty float red\nproperty float green\nproperty float blue\n"
                    "element face 1\nproperty list uchar int vertex_index\nend_header\n"
                    "0 0 0 1 0 0\n0.1 0 0 0 1 0\n0.1 0.1 0 0 0 1\n0 0.1 0 0.5 0.5 0.5\n4 0 1 2 3\n")
    V, T = read_mesh(path)
    assert V.shape == (4, 3) and V[2].tolist() == pytest.approx([0.1, 0.1, 0.0])
    np.testing.assert_array_equal(T, [[0, 1, 2], [0, 2, 3]])  # the quad as a fan
    np.testing.assert_allclose(read_mesh_vertex_colors(path)[3], [0.5, 0.5, 0.5])


def test_a_point_cloud_ply_gives_its_points(tmp_path):
    path = tmp_path / "cloud.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
                    "property double z\nend_header\n0 0 0\n0.01 0.02 0.03\n")
    np.testing.assert_allclose(read_mesh_vertices(path), [[0, 0, 0], [0.01, 0.02, 0.03]])
    assert read_mesh(path)[1].shape == (0, 3) and read_mesh_vertex_colors(path) is None


@pytest.mark.parametrize("body, needle", [
    ("element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n"
     "property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "faces index vertex 7"),
    ("element vertex 2\nproperty float u\nproperty float v\nend_header\n0 0\n1 1\n", "no x, y, z"),
    ("element vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 1 nan\n",
     "NaN"),
    ("element vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 one 1\n",
     "PLY"),
])
def test_bad_ascii_bodies_name_the_file_and_the_fault(tmp_path, body, needle):
    path = tmp_path / "bad.ply"
    path.write_text("ply\nformat ascii 1.0\n" + body)
    with pytest.raises(LiftDataError) as err:
        read_mesh(path)
    assert needle in str(err.value) and str(path) in str(err.value) and "\n" not in str(err.value)


def test_truncated_binary_is_refused_before_reading(tmp_path):
    V, T, _ = _mesh()
    path = write_mesh_ply(tmp_path / "m.ply", V, T)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(LiftDataError, match="truncated"):
        read_mesh_vertices(path)
