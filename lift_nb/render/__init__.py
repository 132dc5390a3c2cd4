"""Differentiable Gaussian-splat rendering of light-field subviews (3DGS EWA splatting).

``render(gaussians, cam_to_world, K, width, height, ...)`` renders one Gaussian set into C cameras
with one of three backends: ``cpu`` (numba, hand-derived backward; the default on CPU), ``torch``
(pure-torch reference) and ``gsplat`` (CUDA). The model, conventions and backend contract are in
lift_nb/render/design.md.
"""

from .api import BACKENDS, RenderOutput, render, resolve_backend
from .projection import ProjectedGaussians, RasterSettings, project_gaussians, rigid_inverse, view_colors

__all__ = [
    "BACKENDS",
    "ProjectedGaussians",
    "RasterSettings",
    "RenderOutput",
    "project_gaussians",
    "render",
    "resolve_backend",
    "rigid_inverse",
    "view_colors",
]
