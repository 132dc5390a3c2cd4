"""The joint objective that decides between motions: geometry on all points plus photometry on
fixed evaluation views.

Every choice the tracker makes between candidate motions (the coarse hypotheses, coarse against
refined, frame-to-frame against keyframe, the re-registration seeds) is made with one objective:

    J(rel) = w_g · g(rel) / min_c g(c)  +  w_p · p(rel) / min_c p(c)

over the candidates c being compared, with

* g: the truncated point-to-plane RMS of the reference frame's full-density cloud moved by rel onto
  the other frame's surface (lift_nb.register.dense.point_to_plane_residual; τ a fraction of the
  object size), and
* p: the refinement's joint rasterisation loss (lift_nb.refine.joint_loss) on the *selection views*:
  a fixed, evenly spread set of subviews of both frames that the refinement never optimises on.

Each term is divided by its best value among the candidates, so J is free of units and scales
and a candidate that is best on both terms scores w_g + w_p. Without Gaussians (the ICP-only
ablation) or for large predicted rotations (``coarse.photometric_max_deg``) p is left out.
Why this form: lift_nb/method/design.md#joint-objective.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..geometry import bounding_box_diagonal
from ..refine import joint_loss
from ..register.dense import point_to_plane_residual, surface_index
from ..views import ViewSet


@dataclass
class ObjectiveConfig(ConfigNode):
    """The joint objective (node ``objective``).

    Attributes:
        selection_views: subviews per frame held out of the refinement and used to score motions
            (evenly spread over the grid; 0: no photometric term).
        geometric_weight: w_g.
        photometric_weight: w_p.
        truncation: τ of the point-to-plane residual, as a fraction of the object size.
        max_points: reference points used for the geometric term (evenly strided; all when fewer).
        gate_refinement: the refined motion replaces the coarse one only when it lowers J.
    """

    selection_views: int = 8
    gate_refinement: bool = True
    geometric_weight: float = 1.0
    photometric_weight: float = 1.0
    truncation: float = 0.05
    max_points: int = 4000

    def check(self) -> None:
        if self.selection_views < 0 or self.max_points < 10:
            raise LiftDataError("objective.selection_views must be >= 0 and objective.max_points >= 10")
        if self.geometric_weight < 0 or self.photometric_weight < 0 or not self.truncation > 0:
            raise LiftDataError("objective weights must be >= 0 and objective.truncation > 0")


def spread_rows(n_views: int, n: int) -> np.ndarray:
    """`n` row indices evenly spread over 0 … n_views − 1 (all of them when n ≥ n_views)."""
    if n >= n_views:
        return np.arange(n_views)
    return np.unique(np.linspace(0, n_views - 1, n).round().astype(np.int64))


def split_selection(views: ViewSet, n: int) -> tuple[ViewSet, ViewSet | None]:
    """(the views the refinement may use, the n fixed selection views), disjoint.

    With n = 0, or fewer than 2·n views, there is no selection set (None) and every view is usable.
    """
    if n <= 0 or len(views) < 2 * n:
        return views, None
    rows = spread_rows(len(views), n)
    rest = np.setdiff1d(np.arange(len(views)), rows)
    return views.subset(rest), views.subset(rows)


class MotionObjective:
    """Scores motions from a reference frame to the current one (see the module docstring).

    Args:
        ref_points: (N, 3) the reference frame's full-density points (centre camera frame, metres).
        curr_points: (M, 3) the current frame's points.
        config: the objective's settings.
        ref_gaussians, curr_gaussians: the two frames' Gaussians, or None (no photometric term).
        selection: (reference views, current views) fixed selection views, or None.
        refine_config: the refinement settings (loss weights, supervision, backend).
    """

    def __init__(self, ref_points: np.ndarray, curr_points: np.ndarray, config: ObjectiveConfig,
                 ref_gaussians=None, curr_gaussians=None, selection=None, refine_config=None):
        ref = np.asarray(ref_points, dtype=np.float64)
        if len(ref) < 10 or len(curr_points) < 10:
            raise LiftDataError(f"the objective needs at least 10 points per frame, got {len(ref)} and "
                                f"{len(curr_points)}")
        stride = max(1, int(np.ceil(len(ref) / config.max_points)))
        self.source = ref[::stride]
        self.surface = surface_index(np.asarray(curr_points, dtype=np.float64))
        self.size = bounding_box_diagonal(ref, trim_percent=5)
        self.tau = config.truncation * self.size
        self.config = config
        self.photometric = (ref_gaussians is not None and curr_gaussians is not None and selection is not None
                            and config.photometric_weight > 0)
        self.gaussians = (ref_gaussians, curr_gaussians)
        self.selection = selection
        self.refine_config = refine_config
        self._cache: dict = {}

    def terms(self, rel: np.ndarray) -> dict:
        """{"geometric": RMS metres, "overlap": share, "photometric": loss or None} of one motion."""
        rel = np.asarray(rel, dtype=np.float64)
        key = rel.round(12).tobytes()
        if key not in self._cache:
            geo = point_to_plane_residual(self.source, self.surface, rel, self.tau)
            photo = None
            if self.photometric:
                photo = joint_loss(*self.gaussians, *self.selection, rel, self.refine_config)
            self._cache[key] = {"geometric": geo["rms"], "overlap": geo["overlap"], "photometric": photo}
        return self._cache[key]

    def rank(self, candidates: dict[str, np.ndarray], photometric: bool = True) -> tuple[str, dict]:
        """The best candidate and every candidate's terms and J.

        Args:
            candidates: {name: (4, 4) motion}.
            photometric: include the photometric term (when this objective has one).

        Returns:
            (name of the lowest J, {name: {"geometric", "overlap", "photometric", "J"}}).
        """
        if not candidates:
            raise LiftDataError("no candidate motions to rank")
        terms = {name: dict(self.terms(rel)) for name, rel in candidates.items()}
        g_min = max(min(t["geometric"] for t in terms.values()), 1e-12)
        use_p = photometric and self.photometric
        p_min = max(min(t["photometric"] for t in terms.values()), 1e-12) if use_p else 1.0
        for t in terms.values():
            t["J"] = self.config.geometric_weight * t["geometric"] / g_min
            if use_p:
                t["J"] += self.config.photometric_weight * t["photometric"] / p_min
        best = min(terms, key=lambda n: terms[n]["J"])
        return best, terms


__all__ = ["ObjectiveConfig", "MotionObjective", "split_selection", "spread_rows"]
