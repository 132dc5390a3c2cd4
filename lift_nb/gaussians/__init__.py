"""Gaussian splats: the container, SH colour, rotations, rigid transforms and PLY files.

Pure functions on torch tensors (differentiable); the `Gaussians` dataclass only holds them.
Conventions: docs/conventions.md ("Gaussians and spherical harmonics").
"""

from .container import PARAMETER_NAMES, Gaussians
from .covariance import quat_scale_to_covariance, quat_scale_to_matrix
from .ply import load_ply, ply_property_names, save_ply
from .quaternion import normalize_quat, quat_multiply, quat_to_rotmat, rotmat_to_quat
from .sh import (
    C0,
    MAX_SH_DEGREE,
    eval_sh,
    num_sh_bases,
    rgb_to_sh_dc,
    sh_basis,
    sh_dc_to_rgb,
    sh_degree_from_bases,
    sh_to_rgb,
)
from .sh_rotation import rotate_sh, wigner_d_real
from .transform import transform

__all__ = [
    "C0",
    "MAX_SH_DEGREE",
    "PARAMETER_NAMES",
    "Gaussians",
    "eval_sh",
    "load_ply",
    "normalize_quat",
    "num_sh_bases",
    "ply_property_names",
    "quat_multiply",
    "quat_scale_to_covariance",
    "quat_scale_to_matrix",
    "quat_to_rotmat",
    "rgb_to_sh_dc",
    "rotate_sh",
    "rotmat_to_quat",
    "save_ply",
    "sh_basis",
    "sh_dc_to_rgb",
    "sh_degree_from_bases",
    "sh_to_rgb",
    "transform",
    "wigner_d_real",
]
