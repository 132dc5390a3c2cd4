"""Presets, departures and ablations as data: rows of dotted overrides applied to the config tree.

Every command with ``--preset`` / ``--ablation`` (``lift track``, ``lift splat``, ``lift segment``,
``lift disparity``, ``lift bench``, ``lift config``) and the notebooks read these tables through
:func:`build_config`.

* ``fast`` is the tree's own defaults: the CPU setting, with every measured departure from the paper.
* ``paper`` is the paper: its budget (:data:`PAPER_BUDGET`) and every departure switched back
  (:data:`DEPARTURES`; where the paper is silent, the authors' code's value; their bugs stay out).
* Each row of :data:`DEPARTURES` is one named switch: what ``fast`` sets against the paper. The table
  with the paper's text, the reason and the measured effect is docs/departures.md
  (benchmarks/departures.py measures it).
"""

from __future__ import annotations

from ..errors import LiftDataError
from ..refine import RefineConfig
from .config import LiftConfig

# The paper's compute budget: 1000 training steps on every subview at full resolution, 400 refinement
# steps on every full-size view (StepLR x0.1 every 20 steps), no object crops.
PAPER_BUDGET: dict = {
    "gaussians.init.max_gaussians": 15_000,  # the authors' config (their code applies no cap)
    "gaussians.train.steps": 1000,
    "gaussians.train.views_per_step": None,
    "gaussians.train.crop_to_object": False,
    "gaussians.train.max_side": None,
    "gaussians.train.eval_every": 100,
    "coarse.selection_views": None,
    "refine.steps": RefineConfig().steps,  # the stage's own default is the paper's 400
    "refine.views_per_step": None,
    "refine.max_side": None,
}

# Departure name -> (the paper's values, fast's values). `fast` = the tree's defaults = every second entry.
DEPARTURES: dict[str, tuple[dict, dict]] = {
    "register-on-initial": ({"coarse.register_on": "trained"}, {"coarse.register_on": "initial"}),
    "rgb-colour-features": ({"coarse.colour": "dc-minmax"}, {"coarse.colour": "rgb"}),
    "object-scaled-distances": ({"coarse.registration.scale_to_object": False},
                                {"coarse.registration.scale_to_object": True}),
    "icp-iteration-cap": ({"coarse.registration.icp_max_iterations": 100},
                          {"coarse.registration.icp_max_iterations": 30}),
    "motion-prior": ({"tracking.constant_velocity": False}, {"tracking.constant_velocity": True}),
    "ranked-hypotheses": ({"coarse.selection": "global"}, {"coarse.selection": "objective"}),
    "gated-refinement": ({"objective.selection_views": 0, "objective.gate_refinement": False},
                         {"objective.selection_views": 8, "objective.gate_refinement": True}),
    "depth-from-geometry": ({"refine.ray_translation_scale": 1.0}, {"refine.ray_translation_scale": 0.0}),
    "keyframes": ({"tracking.keyframes": False, "tracking.mode": "frame"},
                  {"tracking.keyframes": True, "tracking.mode": "model"}),
    "both-frame-supervision": ({"refine.supervision": "t"}, {"refine.supervision": "both"}),
    "translation-rate": ({"refine.translation_lr_scale": 0.1}, {"refine.translation_lr_scale": 0.3}),
    "unpenalised-dc-ridge": ({"gaussians.init.dc_ridge_weight": 1.0, "gaussians.init.ridge_lambda": 1e-4},
                             {"gaussians.init.dc_ridge_weight": 0.0, "gaussians.init.ridge_lambda": 1e-2}),
    "tuned-opacity-and-colour-rates": (
        {"gaussians.init.init_opacity": 0.1, "gaussians.train.lr_sh_dc": 1e-4, "gaussians.train.lr_sh_rest": 1e-4},
        {"gaussians.init.init_opacity": 0.7, "gaussians.train.lr_sh_dc": 1e-2, "gaussians.train.lr_sh_rest": 5e-4}),
    "plane-sweep-prior": ({"points.lightfield.prior": "auto"}, {"points.lightfield.prior": "plane-sweep"}),
    "unit-scale-fusion": ({"points.lightfield.fusion.scale": "affine"}, {"points.lightfield.fusion.scale": "auto"}),
    "disparity-window": ({"tracking.disparity_window": 0.0}, {"tracking.disparity_window": 0.25}),
    "view-black-levels": ({"response.black_level": "off"}, {"response.black_level": "estimate"}),
    "reflection-depth-band": ({"points.lightfield.depth_band": 0.0}, {"points.lightfield.depth_band": 0.75}),
}


def paper_values() -> dict:
    """Every departure switched back to the paper (one dict of overrides)."""
    out: dict = {}
    for paper, _fast in DEPARTURES.values():
        out.update(paper)
    return out


PRESETS: dict[str, dict] = {
    "fast": {},
    "paper": {**PAPER_BUDGET, **paper_values()},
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


def departure_row(name: str, base: str = "paper") -> dict:
    """The overrides that switch one departure to its `fast` value (base "paper") or back to the
    paper's (base "fast")."""
    if name not in DEPARTURES:
        raise LiftDataError(f"unknown departure {name!r}; choose one of {', '.join(DEPARTURES)}")
    paper, fast = DEPARTURES[name]
    return dict(fast if base == "paper" else paper)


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


__all__ = ["PRESETS", "ABLATIONS", "ABLATION_HELP", "DEPARTURES", "PAPER_BUDGET", "build_config", "departure_row",
           "paper_values"]
