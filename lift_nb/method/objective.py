"""The joint objective that decides between motions: geometry on all points plus photometry on
fixed evaluation views.

Every choice the tracker makes between candidate motions (the coarse hypotheses, coarse against
refined, frame against model, the re-registration seeds) is made by one rule with two terms:

* g: the truncated point-to-plane RMS of the reference frame's full-density cloud moved by the
  motion onto the other frame's surface (lift_nb.register.dense.point_to_plane_residual; τ a
  fraction of the object size), and
* p: the photometric loss on the *selection views* (a fixed, evenly spread set of subviews of both
  frames that the refinement never optimises on): each frame's Gaussians moved by the motion and
  rendered alone into the other frame's views (lift_nb.refine.apart_loss; ``render = "union"``:
  the refinement's joint rasterisation of both sets, lift_nb.refine.joint_loss), or against the
  object model its render into the frame's views (``photometric_fn``).

Geometry guards, photometry decides: a candidate is *admissible* when its g is within
``geometric_tolerance`` of the best g among the candidates (g ≤ (1 + tol) · min g), and the
admissible candidate of lowest p wins; with ``consensus = "blend"`` (the default) the admissible
candidates that the selection views cannot tell apart from the winner are averaged with it, each
weighed by its gap in standard errors of the per-view difference (:func:`blend_weights`,
design.md#knife-edges), those within ``blend_max_deg`` of the winner's rotation only (a tied flip is
another answer, not a noisy copy: design.md#blend-neighbourhood). Without a photometric term (no
Gaussians, the ICP-only ablation, or a predicted rotation above ``coarse.photometric_max_deg``) the
lowest g wins.
With exact depth a pose off by a millimetre has several times the best g and is never admissible,
so the tracker cannot end below ICP on its own points; with light-field depth, whose errors are
smooth and shared by neighbouring points, ICP fits those errors and the pose nearest the truth
need not have the lowest g (measured: jug_glossy_tilt, ICP on the light-field points 1.23° off with
g = 1.28 mm, the constant-velocity prediction 0.04° off with g = 1.52 mm), so within the tolerance
the image decides. Why this form: lift_nb/method/design.md#joint-objective.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..geometry import bounding_box_diagonal, rotation_angle_deg
from ..refine import apart_loss, joint_loss
from ..register.dense import point_to_plane_residual, surface_index
from ..views import ViewSet


@dataclass
class ObjectiveConfig(ConfigNode):
    """The joint objective (node ``objective``).

    Attributes:
        selection_views: subviews per frame held out of the refinement and used to score motions
            (evenly spread over the grid; 0: no photometric term).
        geometric_tolerance: a candidate is admissible when its geometric residual is at most
            (1 + this) × the best one's.
        truncation: τ of the point-to-plane residual, as a fraction of the object size.
        max_points: reference points used for the geometric term (evenly strided; all when fewer).
        gate_refinement: the refined motion replaces the coarse one only when it lowers J.
        consensus: how the photometric term decides among admissible candidates: "blend" weighs
            each by how far its loss is above the best one's in units of the measured noise of that
            difference and averages them (design.md#knife-edges); "argmin" takes the lowest loss.
        blend_max_deg: with "blend", only candidates whose rotation is within this many degrees of
            the winner's are averaged with it: a candidate farther away is another hypothesis (a
            flip of a near-symmetric object), not a noisy copy of the winner's answer, and the
            mean of the two is neither (design.md#blend-neighbourhood).
        render: how two frames' Gaussians score a motion: "apart" (each set moved and rendered
            alone into the other frame's views, lift_nb.refine.apart_loss) or "union" (the
            refinement's joint render G_t ∪ G_{t+1}(ξ), lift_nb.refine.joint_loss). Why:
            design.md#fast-tumbles.
    """

    selection_views: int = 8
    gate_refinement: bool = True
    consensus: str = "blend"
    blend_max_deg: float = 10.0
    render: str = "apart"
    geometric_tolerance: float = 0.5
    truncation: float = 0.05
    max_points: int = 4000

    def check(self) -> None:
        if self.selection_views < 0 or self.max_points < 10:
            raise LiftDataError("objective.selection_views must be >= 0 and objective.max_points >= 10")
        if self.geometric_tolerance < 0 or not self.truncation > 0:
            raise LiftDataError("objective.geometric_tolerance must be >= 0 and objective.truncation > 0")
        if not self.blend_max_deg > 0:
            raise LiftDataError(f"objective.blend_max_deg must be > 0, got {self.blend_max_deg}")
        if self.consensus not in CONSENSUS:
            raise LiftDataError(f"objective.consensus must be one of {CONSENSUS}, got {self.consensus!r}")
        if self.render not in RENDERS:
            raise LiftDataError(f"objective.render must be one of {RENDERS}, got {self.render!r}")


CONSENSUS = ("blend", "argmin")
RENDERS = ("apart", "union")


def blend_weights(losses: dict[str, float], per_view: dict[str, np.ndarray | None]) -> dict[str, float]:
    """Weights of candidates by the photometric term, continuous in the inputs.

    With p_c a candidate's loss, b the lowest one's and d_c,v = p_c,v − p_b,v the per-view
    differences over V views, the difference's standard error is σ_c = std(d_c) / √V (ddof 1) and
    w_c = exp(−½ ((p_c − p_b) / σ_c)²): the best candidate weighs 1, one the views cannot tell from
    it weighs nearly 1, one a few standard errors worse nearly 0. A candidate whose difference has
    no measurable spread (σ_c = 0) weighs 1 when tied and 0 otherwise.

    Args:
        losses: {name: photometric loss}.
        per_view: {name: (V,) each view's loss, or None (no noise estimate: argmin)}.

    Returns:
        {name: weight in [0, 1]}.
    """
    best = min(losses, key=losses.get)
    out = {}
    for name, p in losses.items():
        gap = p - losses[best]
        a, b = per_view.get(name), per_view.get(best)
        if name == best:
            out[name] = 1.0
        elif a is None or b is None or len(a) != len(b) or len(a) < 2:
            out[name] = 1.0 if gap <= 0 else 0.0
        else:
            se = float(np.std(np.asarray(a) - np.asarray(b), ddof=1)) / np.sqrt(len(a))
            out[name] = float(np.exp(-0.5 * (gap / se) ** 2)) if se > 0 else (1.0 if gap <= 0 else 0.0)
    return out


def blend_poses(poses: dict[str, np.ndarray], weights: dict[str, float]) -> np.ndarray:
    """The weighted mean of (4, 4) rigid transforms: translations averaged, rotations by the chordal
    mean (the weighted sum of the rotation matrices projected onto SO(3)). Candidates here differ by
    a few degrees at most, where this equals the geodesic mean to second order."""
    names = [n for n in poses if weights.get(n, 0.0) > 0]
    if not names:
        raise LiftDataError("no candidate with a positive weight to blend")
    w = np.array([weights[n] for n in names], dtype=np.float64)
    w /= w.sum()
    T = np.stack([np.asarray(poses[n], dtype=np.float64) for n in names])
    U, _, Vt = np.linalg.svd(np.einsum("k,kij->ij", w, T[:, :3, :3]))
    out = np.eye(4)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    out[:3, 3] = w @ T[:, :3, 3]
    return out


def spread_rows(n_views: int, n: int) -> np.ndarray:
    """`n` row indices evenly spread over 0 … n_views − 1 (all of them when n ≥ n_views)."""
    if n >= n_views:
        return np.arange(n_views)
    return np.unique(np.linspace(0, n_views - 1, n).round().astype(np.int64))


def selection_rows(n_views: int, n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(the rows the refinement may use, the n fixed selection rows) of n_views views, disjoint.

    With n = 0, or fewer than 2·n views, there are no selection rows (None) and every row is usable.
    """
    if n <= 0 or n_views < 2 * n:
        return np.arange(n_views), None
    rows = spread_rows(n_views, n)
    return np.setdiff1d(np.arange(n_views), rows), rows


def split_selection(views: ViewSet, n: int) -> tuple[ViewSet, ViewSet | None]:
    """(the views the refinement may use, the n fixed selection views), disjoint (:func:`selection_rows`)."""
    rest, rows = selection_rows(len(views), n)
    if rows is None:
        return views, None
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
        photometric_fn: instead of the joint render of two Gaussian sets, any f(motion) -> loss or
            (loss, (V,) per-view losses) (e.g. the object model rendered into the frame's selection
            views, lift_nb.refine.model_pose.model_loss), or None.
    """

    def __init__(self, ref_points: np.ndarray, curr_points: np.ndarray, config: ObjectiveConfig,
                 ref_gaussians=None, curr_gaussians=None, selection=None, refine_config=None, photometric_fn=None):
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
        self.photometric = photometric_fn is not None or (ref_gaussians is not None and curr_gaussians is not None
                                                          and selection is not None)
        self.photometric_fn = photometric_fn
        self.gaussians = (ref_gaussians, curr_gaussians)
        self.selection = selection
        self.refine_config = refine_config
        self._cache: dict = {}

    def terms(self, rel: np.ndarray) -> dict:
        """{"geometric": RMS metres, "overlap": share, "photometric": loss or None} of one motion
        (and "photometric_views": (V,) each selection view's loss, when the term gives them)."""
        rel = np.asarray(rel, dtype=np.float64)
        key = rel.round(12).tobytes()
        if key not in self._cache:
            geo = point_to_plane_residual(self.source, self.surface, rel, self.tau)
            photo = views = None
            if self.photometric_fn is not None:
                photo = self.photometric_fn(rel)
            elif self.photometric:
                score = apart_loss if self.config.render == "apart" else joint_loss
                photo = score(*self.gaussians, *self.selection, rel, self.refine_config, per_view=True)
            if isinstance(photo, tuple):
                photo, views = photo
            self._cache[key] = {"geometric": geo["rms"], "overlap": geo["overlap"],
                                "photometric": None if photo is None else float(photo), "photometric_views": views}
        return self._cache[key]

    def along_ray(self, rel: np.ndarray, iterations: int = 3, ray: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """`rel` moved along the viewing ray to the object so that the reference points lie on the
        other frame's surface: the depth from geometry, the rest of the motion kept.

        The shift s along the unit ray u minimises the point-to-plane residuals r_i + s · (n_i · u)
        of the pairs within τ (least squares, a few re-paired iterations): s = −Σ r_i a_i / Σ a_i²,
        a_i = n_i · u.

        Args:
            rel: (4, 4) motion of the reference points into the other frame.
            iterations: re-pairings.
            ray: (3,) unit direction in the other frame's coordinates; None: from its origin (the
                centre camera) to the moved points' centroid, for an other frame that is a camera frame.

        Returns:
            ((4, 4) the moved motion, the total shift in metres).
        """
        M = np.asarray(rel, dtype=np.float64).copy()
        total = 0.0
        for _ in range(iterations):
            P = self.source @ M[:3, :3].T + M[:3, 3]
            u = P.mean(0) / max(np.linalg.norm(P.mean(0)), 1e-12) if ray is None else np.asarray(ray, dtype=np.float64)
            dist, idx = self.surface.tree.query(P, k=1, distance_upper_bound=self.tau)
            near = np.isfinite(dist)
            if near.sum() < 10:
                break
            n = self.surface.normals[idx[near]]
            r = np.einsum("ij,ij->i", P[near] - self.surface.points[idx[near]], n)
            a = n @ u
            if not np.sum(a * a) > 1e-9:
                break
            step = float(-np.sum(r * a) / np.sum(a * a))
            M[:3, 3] += step * u
            total += step
            if abs(step) < 1e-6:
                break
        return M, total

    def rank(self, candidates: dict[str, np.ndarray], photometric: bool = True) -> tuple[str, dict]:
        """The best candidate by the rule of the module docstring, and every candidate's terms.

        Args:
            candidates: {name: (4, 4) motion}.
            photometric: let the photometric term decide (when this objective has one).

        Returns:
            (name of the winner, {name: {"geometric", "overlap", "photometric", "admissible"}}).
        """
        if not candidates:
            raise LiftDataError("no candidate motions to rank")
        terms = {name: dict(self.terms(rel)) for name, rel in candidates.items()}
        per_view = {name: t.pop("photometric_views") for name, t in terms.items()}
        g_min = min(t["geometric"] for t in terms.values())
        for t in terms.values():
            t["admissible"] = bool(t["geometric"] <= (1 + self.config.geometric_tolerance) * g_min + 1e-12)
        if photometric and self.photometric:
            admissible = [n for n in terms if terms[n]["admissible"]]
            best = min(admissible, key=lambda n: terms[n]["photometric"])
            weights = blend_weights({n: terms[n]["photometric"] for n in admissible}, per_view)
            for n, t in terms.items():
                t["weight"] = weights.get(n, 0.0)
        else:
            best = min(terms, key=lambda n: terms[n]["geometric"])
        return best, terms

    def decide(self, candidates: dict[str, np.ndarray], photometric: bool = True) -> tuple[np.ndarray, str, dict]:
        """The motion the objective settles on: :meth:`rank`'s winner, or with ``consensus = "blend"``
        and a photometric decision the admissible candidates blended by :func:`blend_weights`.

        Returns:
            ((4, 4) motion, the winner's name, every candidate's terms with its "weight").
        """
        return self._settled(candidates, *self.rank(candidates, photometric))

    def decide_poses(self, poses: dict[str, np.ndarray], reference_pose: np.ndarray | None = None,
                     photometric: bool = True) -> tuple[np.ndarray, str, dict]:
        """:meth:`decide` of candidate *poses* (see :meth:`rank_poses`): (the pose, winner, terms).
        Poses are blended as poses (object-frame rotation and camera-frame translation averaged)."""
        return self._settled(poses, *self.rank_poses(poses, reference_pose, photometric))

    def _settled(self, candidates: dict[str, np.ndarray], best: str, terms: dict) -> tuple[np.ndarray, str, dict]:
        """(the winner, or the weighted blend of `candidates` when blending and the image decided)."""
        if self.config.consensus != "blend" or not all("weight" in t for t in terms.values()):
            return np.asarray(candidates[best], dtype=np.float64), best, terms
        R_best = np.asarray(candidates[best], dtype=np.float64)[:3, :3]
        for name, t in terms.items():
            apart = rotation_angle_deg(np.asarray(candidates[name], dtype=np.float64)[:3, :3] @ R_best.T)
            if t["weight"] > 0 and apart > self.config.blend_max_deg:
                t["weight"], t["blend_excluded_deg"] = 0.0, round(float(apart), 2)
        return blend_poses(candidates, {n: t["weight"] for n, t in terms.items()}), best, terms

    def rank_poses(self, poses: dict[str, np.ndarray], reference_pose: np.ndarray | None = None,
                   photometric: bool = True) -> tuple[str, dict]:
        """:meth:`rank` of candidate *poses* (obj_to_cam) of the current frame against a reference.

        The motion scored is the one taking the current camera's points into the reference:
        ``reference_pose · inv(P)``, with `reference_pose` the reference camera's obj_to_cam (a
        keyframe's pose), or None for a reference in the object frame (the model).
        """
        into = np.eye(4) if reference_pose is None else np.asarray(reference_pose, dtype=np.float64)
        return self.rank({name: into @ np.linalg.inv(P) for name, P in poses.items()}, photometric=photometric)


__all__ = ["ObjectiveConfig", "MotionObjective", "blend_poses", "blend_weights", "split_selection", "spread_rows"]
