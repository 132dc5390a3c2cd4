"""The splat stage: one Gaussian per object point with SH colour fitted to the light-field rays
(paper eq. 2), then online training against the subviews.

    from lift_nb.splat import SplatConfig, build_gaussians, train_gaussians, splat_frame

    g = build_gaussians(lf, config=SplatConfig.preset("fast"))    # SH initialisation
    res = train_gaussians(lf, g, SplatConfig.preset("fast"))      # TrainResult
    g, report = splat_frame(lf)                                   # both, held-out PSNR in report

Conventions: docs/conventions.md. Deliberate differences to the authors' code are listed in the
config docstrings (lift_nb/splat/config.py).
"""

from .config import PRESETS, SHInitConfig, SplatConfig, TrainConfig
from .pipeline import SplatReport, splat_frame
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
    "PRESETS",
    "GaussianOptimizer",
    "PointCloud",
    "RayObservations",
    "SHInitConfig",
    "SHInitResult",
    "SplatConfig",
    "SplatReport",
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
    "splat_frame",
    "split_views",
    "stratified_indices",
    "subsample_indices",
    "train_gaussians",
]
