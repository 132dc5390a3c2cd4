"""`splat_frame`: one frame's Gaussians end to end — point cloud → SH initialisation → online training."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import LiftDataError
from ..gaussians.container import Gaussians
from ..lightfield import LightField
from .config import SplatConfig
from .points import centre_mask_or_raise
from .sh_init import init_gaussians
from .train import train_gaussians
from .views import split_views


@dataclass
class SplatReport:
    """What `splat_frame` did, JSON-friendly (`to_dict`).

    Attributes:
        preset: the config's name.
        point_source: "depth", "disparity" or "given".
        n_points: points in the (outlier-filtered) cloud; n_gaussians_init: after the cap and
            dropping unseen points; n_gaussians: after training (pruning).
        heldout_views: flat indices of the held-out views.
        heldout_psnr_init, heldout_psnr: masked PSNR (dB) of the held-out views before / after
            training, rendered like the training views (cropped, resized to the preset's max_side).
        heldout_psnr_native_init, heldout_psnr_native: the same at the input's native resolution.
        dc_share_median: median share of a constant colour that the SH fit puts into DC.
        visible_views_median: median number of rays per point with non-zero weight.
        init_seconds, train_seconds, total_seconds: wall clock (train: the steps only).
        history: the training history (see TrainResult).
    """

    preset: str
    point_source: str
    n_points: int
    n_gaussians_init: int
    n_gaussians: int
    heldout_views: list[int]
    heldout_psnr_init: float
    heldout_psnr: float
    heldout_psnr_native_init: float
    heldout_psnr_native: float
    dc_share_median: float
    visible_views_median: float
    init_seconds: float
    train_seconds: float
    total_seconds: float
    history: dict = field(default_factory=dict, repr=False)

    def to_dict(self, with_history: bool = False) -> dict:
        d = asdict(self)
        if not with_history:
            d.pop("history")
        return d


def splat_frame(
    lf: LightField,
    config: SplatConfig | None = None,
    mask: np.ndarray | None = None,
    points=None,
    callback=None,
) -> tuple[Gaussians, SplatReport]:
    """Build and train one frame's Gaussians with the weight-free defaults.

    The held-out views (``config.train.n_heldout``) are excluded from the SH fit as well as from
    training, so the reported held-out PSNR is a fair test of unseen directions.

    Args:
        lf: the frame's light field; needs masks for every view.
        config: SplatConfig; default ``SplatConfig.preset("fast")``.
        mask: (H, W) centre-view mask (default ``lf.masks`` at the centre).
        points: optional point cloud (else ``config.init.point_source``).
        callback: passed to :func:`lift_nb.splat.train_gaussians`.

    Returns:
        (trained Gaussians (CPU, float32), SplatReport).
    """
    cfg = (config or SplatConfig.preset("fast")).validate()
    if lf.masks is None:
        raise LiftDataError("splat_frame needs object masks for every subview (lf.masks is None)")
    mask = centre_mask_or_raise(lf, mask)
    t0 = time.perf_counter()
    train_views, held = split_views(lf, cfg.train.n_heldout)
    init = init_gaussians(lf, mask, points, cfg.init, views=train_views)
    diag = init.diagnostics()
    t1 = time.perf_counter()
    result = train_gaussians(lf, init.gaussians, cfg.train, callback=callback)
    t2 = time.perf_counter()
    report = SplatReport(
        preset=cfg.name,
        point_source=init.cloud.source,
        n_points=len(init.cloud),
        n_gaussians_init=len(init.gaussians),
        n_gaussians=len(result.gaussians),
        heldout_views=[int(v) for v in held],
        heldout_psnr_init=float(result.heldout_psnr_init),
        heldout_psnr=float(result.heldout_psnr),
        heldout_psnr_native_init=float(result.heldout_psnr_native_init),
        heldout_psnr_native=float(result.heldout_psnr_native),
        dc_share_median=float(np.median(diag["dc_share"])),
        visible_views_median=float(np.median(init.rays.n_visible)),
        init_seconds=t1 - t0,
        train_seconds=float(result.seconds),
        total_seconds=t2 - t0,
        history=result.history,
    )
    return result.gaussians, report
