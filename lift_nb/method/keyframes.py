"""Keyframes, the object model fused from them, and the pose graph that keeps them consistent.

The paper registers every frame to the one before it only, so each frame's error stays in every
later pose (its stated limitation). Here the tracker keeps

* **keyframes**: frames whose view of the object differs enough from every earlier keyframe
  (:func:`needs_keyframe`: rotation, viewing direction, or new surface), each with its cloud,
  Gaussians and pose (object → centre camera);
* an **object model** in the object frame (:class:`ObjectModel`): the keyframes' points and
  Gaussians fused by the rule of :func:`fuse` — on a voxel grid of 1/50 of the object size, per
  voxel the sample seen most frontally (|cos| between its normal and its keyframe's viewing ray)
  wins, a newer keyframe winning ties, and the grid coarsens until the cap holds;
* a **pose graph** over the keyframes (:func:`optimise_pose_graph`, Open3D's
  ``global_optimization`` with Levenberg–Marquardt and line-process pruning): odometry edges
  between consecutive keyframes (the chained frame-to-frame motions between them) and loop edges
  where a new keyframe registers directly to an older one nearest in view. Keyframe 0 is fixed
  (the given first pose). Open3D's solver is used because it is the multiway-registration solver of
  the library that already does the registrations, handles uncertain (prunable) loop edges, and
  needs no new dependency.

Conventions: a pose P maps object points into the centre camera frame (obj_to_cam); Open3D's node
pose is camera-at-that-keyframe → object, i.e. inv(P); an edge i → j carries the motion mapping
keyframe-i camera points onto keyframe-j camera points, P_j · inv(P_i). Why: design.md#keyframes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ..errors import LiftDataError
from ..gaussians import Gaussians, transform
from ..geometry import rotation_angle_deg
from ..register.dense import surface_index


def view_change_deg(pose_a: np.ndarray, pose_b: np.ndarray) -> float:
    """How differently the camera sees the object at two poses (obj_to_cam), degrees: the larger of
    the object's relative rotation and the angle between the two viewing directions (camera centre
    seen from the object's origin, in the object frame)."""
    a, b = np.asarray(pose_a, dtype=np.float64), np.asarray(pose_b, dtype=np.float64)
    rot = rotation_angle_deg(a[:3, :3] @ b[:3, :3].T)
    va, vb = -a[:3, :3].T @ a[:3, 3], -b[:3, :3].T @ b[:3, 3]
    na, nb = np.linalg.norm(va), np.linalg.norm(vb)
    if na < 1e-9 or nb < 1e-9:
        return float(rot)
    cos = np.clip(va @ vb / (na * nb), -1.0, 1.0)
    return float(max(rot, np.degrees(np.arccos(cos))))


@dataclass
class Keyframe:
    """One keyframe: frame index, pose (obj_to_cam, (4, 4)), its FrameModel (cloud and Gaussians),
    the loop edges to older keyframes, and, while it is in the mapping window, a few of its subviews
    (lift_nb.views.ViewSet, mapping.keyframe_views) the model is optimised on. The first keyframe's
    pose is the given first pose: the pose graph holds it."""

    frame: int
    pose: np.ndarray
    model: object
    loops: list = field(default_factory=list)  # [(older keyframe frame index, (4, 4) motion older → this)]
    views: object = None


def frontal_confidence(points_cam: np.ndarray) -> np.ndarray:
    """(N,) |cos| between each point's PCA normal and its viewing ray from the camera centre."""
    surf = surface_index(points_cam)
    rays = points_cam / np.linalg.norm(points_cam, axis=1, keepdims=True).clip(1e-12)
    return np.abs(np.einsum("ij,ij->i", surf.normals, rays))


def fuse(samples: list[tuple[np.ndarray, np.ndarray, int]], voxel: float, cap: int) -> np.ndarray:
    """Indices of the samples kept by the fusion rule (see the module docstring).

    Args:
        samples: per keyframe (points (N, 3) object frame, confidence (N,), keyframe order).
        voxel: starting voxel size, metres.
        cap: most samples kept.

    Returns:
        (K,) indices into the concatenation of the samples' points, K ≤ cap.
    """
    pts = np.concatenate([s[0] for s in samples])
    conf = np.concatenate([s[1] for s in samples])
    order = np.concatenate([np.full(len(s[0]), s[2], dtype=np.int64) for s in samples])
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    while True:
        keys = np.floor(pts / voxel).astype(np.int64)
        # sort by voxel, then confidence, then keyframe order: the last of each voxel run wins
        rank = np.lexsort((order, conf, keys[:, 2], keys[:, 1], keys[:, 0]))
        k = keys[rank]
        last = np.ones(len(k), dtype=bool)
        last[:-1] = np.any(k[1:] != k[:-1], axis=1)
        kept = rank[last]
        if len(kept) <= cap:
            return np.sort(kept)
        voxel *= 1.25


@dataclass
class ObjectModel:
    """The fused object: points (N, 3) float64, colours (N, 3), Gaussians, all in the object frame."""

    points: np.ndarray
    colors: np.ndarray
    gaussians: Gaussians | None
    n_keyframes: int

    @staticmethod
    def from_keyframes(keyframes: list[Keyframe], size: float, max_points: int, max_gaussians: int) -> "ObjectModel":
        """Fuse the keyframes' clouds and Gaussians (their poses as they are now)."""
        if not keyframes:
            raise LiftDataError("an object model needs at least one keyframe")
        voxel = max(size / 50, 1e-4)
        samples, colours = [], []
        for order, kf in enumerate(keyframes):
            cam = kf.model.cloud.points.astype(np.float64)
            inv = np.linalg.inv(kf.pose)
            samples.append((cam @ inv[:3, :3].T + inv[:3, 3], frontal_confidence(cam), order))
            colours.append(kf.model.cloud.colors if kf.model.cloud.colors is not None else np.full_like(cam, 0.5))
        keep = fuse(samples, voxel, max_points)
        points = np.concatenate([s[0] for s in samples])[keep]
        colors = np.concatenate(colours).astype(np.float64)[keep]
        gaussians = None
        if all(kf.model.gaussians is not None for kf in keyframes):
            moved, g_samples = [], []
            for order, kf in enumerate(keyframes):
                g = transform(kf.model.gaussians.detach(), torch.as_tensor(np.linalg.inv(kf.pose), dtype=torch.float32))
                cam = kf.model.gaussians.means.detach().double().numpy()
                moved.append(g)
                g_samples.append((g.means.detach().double().numpy(), frontal_confidence(cam), order))
            keep_g = fuse(g_samples, voxel, max_gaussians)
            gaussians = Gaussians.cat(moved)[torch.as_tensor(keep_g)]
        return ObjectModel(points, colors, gaussians, len(keyframes))


def needs_keyframe(pose: np.ndarray, keyframes: list[Keyframe], cloud_cam: np.ndarray, model: ObjectModel | None,
                   max_deg: float, coverage: float, size: float) -> tuple[bool, dict]:
    """Whether a frame at `pose` with points `cloud_cam` (camera frame) becomes a keyframe.

    Yes when its view differs from every keyframe's by more than `max_deg` (view_change_deg), or
    when more than `coverage` of its points lie farther than 1/25 of the object size from the
    model (new surface).

    Returns:
        (decision, {"nearest_deg", "new_surface"}).
    """
    nearest = min(view_change_deg(pose, kf.pose) for kf in keyframes) if keyframes else np.inf
    new = 0.0
    if model is not None and len(model.points) >= 4 and len(cloud_cam):
        from scipy.spatial import cKDTree

        inv = np.linalg.inv(pose)
        obj = cloud_cam.astype(np.float64) @ inv[:3, :3].T + inv[:3, 3]
        d, _ = cKDTree(model.points).query(obj, k=1, distance_upper_bound=size / 25)
        new = float(np.mean(~np.isfinite(d)))
    return bool(nearest > max_deg or new > coverage), {"nearest_deg": float(nearest), "new_surface": new}


def nearest_keyframe(pose: np.ndarray, keyframes: list[Keyframe], exclude: tuple[int, ...] = ()) -> int | None:
    """Position in `keyframes` of the one nearest in view to `pose` (view_change_deg), or None."""
    best, best_deg = None, np.inf
    for i, kf in enumerate(keyframes):
        if i in exclude:
            continue
        d = view_change_deg(pose, kf.pose)
        if d < best_deg:
            best, best_deg = i, d
    return best


def information_matrix(source: np.ndarray, target: np.ndarray, motion: np.ndarray, distance: float) -> np.ndarray:
    """(6, 6) information of a motion source → target from the point pairs within `distance`
    (Open3D's get_information_matrix_from_point_clouds)."""
    import open3d as o3d

    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(source, dtype=np.float64)))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(target, dtype=np.float64)))
    return np.asarray(o3d.pipelines.registration.get_information_matrix_from_point_clouds(
        src, tgt, float(distance), np.asarray(motion, dtype=np.float64)))


def optimise_pose_graph(poses: list[np.ndarray], edges: list[tuple[int, int, np.ndarray, np.ndarray, bool]],
                        max_correspondence: float, fixed: int = 0) -> list[np.ndarray]:
    """Jointly adjust keyframe poses to agree with the measured motions between them.

    Args:
        poses: per keyframe, (4, 4) obj_to_cam (the starting values).
        edges: (i, j, motion (4, 4) mapping keyframe-i camera points to keyframe-j ones, information
            (6, 6), uncertain): odometry edges certain, loop edges uncertain (prunable).
        max_correspondence: Open3D's correspondence distance of the residual (metres).
        fixed: the keyframe whose pose is held.

    Returns:
        The optimised poses (obj_to_cam), the fixed one unchanged.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    graph = reg.PoseGraph()
    for P in poses:
        graph.nodes.append(reg.PoseGraphNode(np.linalg.inv(np.asarray(P, dtype=np.float64))))
    for i, j, motion, info, uncertain in edges:
        # Open3D's edge (s, t, T) says: node_t⁻¹ · node_s ≈ T, with T mapping s-frame points to t-frame ones.
        graph.edges.append(reg.PoseGraphEdge(int(i), int(j), np.asarray(motion, dtype=np.float64),
                                             np.asarray(info, dtype=np.float64), uncertain=bool(uncertain)))
    option = reg.GlobalOptimizationOption(max_correspondence_distance=float(max_correspondence),
                                          edge_prune_threshold=0.25, preference_loop_closure=1.0,
                                          reference_node=int(fixed))
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(),
                                reg.GlobalOptimizationConvergenceCriteria(), option)
    out = [np.linalg.inv(np.asarray(n.pose)) for n in graph.nodes]
    # Open3D holds the reference node in place up to round-off; keep the given pose exactly.
    out[fixed] = np.asarray(poses[fixed], dtype=np.float64).copy()
    return out


__all__ = ["Keyframe", "ObjectModel", "fuse", "frontal_confidence", "needs_keyframe", "nearest_keyframe",
           "information_matrix", "optimise_pose_graph", "view_change_deg"]
