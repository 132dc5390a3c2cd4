"""The per-frame Gaussian fit: one Gaussian per object point with SH colour fitted to the light-field rays
(paper eq. 2), then online training against the subviews.

    from lift_nb.fitting import SHInitConfig, TrainConfig, build_gaussians, train_gaussians

    g = build_gaussians(lf, config=SHInitConfig())     # SH initialisation
    res = train_gaussians(lf, g, TrainConfig())        # TrainResult

The method's per-frame stage (both, with the tree's settings) is
:func:`lift_nb.method.pipeline.frame_gaussians`.

Conventions: docs/conventions.md. Deliberate differences to the paper and the authors' code are named
in the config docstrings (lift_nb/fitting/config.py); why, with the measured numbers:
lift_nb/fitting/design.md.
"""

from .config import GaussiansConfig, SHInitConfig, TrainConfig
from .points import PointCloud, depth_point_cloud, object_points, stratified_indices, subsample_indices
from .sh_init import (
    RayObservations,
    SHInitResult,
    bilinear_sample,
    build_gaussians,
    fit_diagnostics,
    fit_sh_coefficients,
    init_gaussians,
    observe_rays,
    point_zbuffers,
    predicted_colors,
    project_to_views,
    ridge_weights,
)
from .train import GaussianOptimizer, TrainResult, masked_psnr, train_gaussians
from .views import heldout_views, prepare_views, split_views

__all__ = [
    "GaussianOptimizer",
    "GaussiansConfig",
    "PointCloud",
    "RayObservations",
    "SHInitConfig",
    "SHInitResult",
    "TrainConfig",
    "TrainResult",
    "bilinear_sample",
    "build_gaussians",
    "depth_point_cloud",
    "fit_diagnostics",
    "fit_sh_coefficients",
    "heldout_views",
    "init_gaussians",
    "masked_psnr",
    "object_points",
    "observe_rays",
    "point_zbuffers",
    "predicted_colors",
    "prepare_views",
    "project_to_views",
    "ridge_weights",
    "split_views",
    "stratified_indices",
    "subsample_indices",
    "train_gaussians",
]
