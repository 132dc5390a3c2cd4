"""Presets and ablations as data: rows of dotted overrides applied to the config tree.

Every command with ``--preset`` / ``--ablation`` (``lift track``, ``lift splat``, ``lift segment``,
``lift disparity``, ``lift bench``, ``lift config``) and the notebooks read these two tables through
:func:`build_config`. ``fast`` is the tree's own defaults (the CPU setting); ``paper`` sets the step
counts, view counts and resolutions the paper gives (its other departures are issue 17's switches).
"""

from __future__ import annotations

from ..errors import LiftDataError
from .config import LiftConfig

PRESETS: dict[str, dict] = {
    "fast": {},
    "paper": {
        # Gaussians: 1000 steps on every subview at full resolution, up to 15 000 Gaussians.
        "gaussians.init.max_gaussians": 15_000,
        "gaussians.train.steps": 1000,
        "gaussians.train.views_per_step": None,
        "gaussians.train.crop_to_object": False,
        "gaussians.train.max_side": None,
        "gaussians.train.eval_every": 100,
        # D_s on all views.
        "points.lightfield.sparse.views": "all",
        # Registration at the supplementary's metric distances; hypotheses ranked on every view.
        "coarse.registration.scale_to_object": False,
        "coarse.selection_views": None,
        # Refinement: 400 steps on every full-size view, translation at 0.1x the rotation rate.
        "refine.steps": 400,
        "refine.views_per_step": None,
        "refine.translation_lr_scale": 0.1,
        "refine.max_side": None,
    },
}

ABLATIONS: dict[str, dict] = {
    "full": {},
    "no-online-training": {"gaussians.train.steps": 0},  # SH-initialised Gaussians as they are
    "no-sh-init": {"gaussians.sh_init": False},  # colourless Gaussians trained from scratch
    "icp-only": {"gaussians.enabled": False},  # colored ICP on the raw coloured point clouds
}

ABLATION_HELP = {
    "no-online-training": "ablation: SH-initialised Gaussians without online training",
    "no-sh-init": "ablation: colourless Gaussians trained from scratch (no SH initialisation)",
    "icp-only": "ablation: colored ICP on the raw light-field point clouds (no Gaussians)",
}


def build_config(preset: str = "fast", ablation: str = "full", overrides: dict | None = None) -> LiftConfig:
    """The tree for a preset, then an ablation, then the user's dotted overrides (validated).

    Args:
        preset: a key of PRESETS.
        ablation: a key of ABLATIONS.
        overrides: {dotted path: value}; values may be strings (parsed by the field's type).

    Raises:
        LiftDataError: an unknown preset, ablation or path, or a value of the wrong type.
    """
    if preset not in PRESETS:
        raise LiftDataError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if ablation not in ABLATIONS:
        raise LiftDataError(f"unknown ablation {ablation!r}; choose one of {', '.join(ABLATIONS)}")
    return LiftConfig().with_overrides({**PRESETS[preset], **ABLATIONS[ablation], **(overrides or {})})


__all__ = ["PRESETS", "ABLATIONS", "ABLATION_HELP", "build_config"]
