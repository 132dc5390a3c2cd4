"""FPFH + RANSAC global registration, then colored ICP (paper §3.3; supplementary values).

Inputs are two coloured point sets in the centre-camera frame (metres); the result maps source
points onto target points: `target ≈ T @ source` (docs/conventions.md). For tracking, source = frame
t, target = frame t+1, so T is the relative motion `rel` with `obj_to_cam[t+1] = rel @ obj_to_cam[t]`.

Where we differ from the reference code (lift6dof-paper-and-code.md §2.7), one line each:
* RANSAC is seeded and repeatable (single-threaded under the seed). Why: lift_nb/register/design.md#seeded-ransac
* RANSAC confidence 0.999, so it can stop early. Why: lift_nb/register/design.md#ransac-confidence
* colours are RGB in [0, 1] as given (not min-max-normalised SH). Why: lift_nb/register/design.md#colours
* distances can scale with the object (`scale_to_object`). Why: lift_nb/register/design.md#scale-to-object
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..config import ConfigNode, seed_of
from ..errors import LiftDataError
from ..geometry import bounding_box_diagonal


@dataclass
class RegistrationConfig(ConfigNode):
    """Distances in metres at the reference object size `reference_diagonal` (supplementary values).

    Departures from the reference code (seeding, confidence, scaling): lift_nb/register/design.md.
    """

    voxel: float = 0.02  # downsampling voxel for FPFH + RANSAC
    normal_radius: float = 0.04  # normals: radius ...
    normal_nn: int = 30  # ... and neighbour cap
    fpfh_radius: float = 0.1  # FPFH: radius ...
    fpfh_nn: int = 100  # ... and neighbour cap
    ransac_n: int = 4  # correspondences per hypothesis
    ransac_distance: float = 0.05  # inlier distance and distance checker
    edge_length_ratio: float = 0.9  # edge-length checker
    ransac_max_iterations: int = 100_000
    ransac_confidence: float = 0.999  # < 1 so RANSAC can stop early
    mutual_filter: bool = True
    icp_distance: float = 0.02  # colored ICP max correspondence distance
    icp_max_iterations: int = 100
    lambda_geometric: float = 0.968  # colored ICP weight of the geometric term
    scale_to_object: bool = False  # multiply every distance by object_diagonal / reference_diagonal
    reference_diagonal: float = 0.2  # object diagonal the metric values above were chosen for
    seed: int | None = None  # RANSAC seed (None: the tree's seed; 0 standalone)
    deterministic: bool = True  # single-threaded and seeded: bit-identical reruns; False = all threads

    def check(self) -> None:
        for name in ("voxel", "normal_radius", "fpfh_radius", "ransac_distance", "icp_distance", "reference_diagonal"):
            if not getattr(self, name) > 0:
                raise LiftDataError(f"registration.{name} must be > 0, got {getattr(self, name)}")
        if self.ransac_n < 3 or self.ransac_max_iterations < 1 or self.icp_max_iterations < 1:
            raise LiftDataError("registration.ransac_n must be >= 3 and the iteration counts >= 1")
        if not 0 < self.ransac_confidence <= 1 or not 0 <= self.lambda_geometric <= 1:
            raise LiftDataError("registration.ransac_confidence must be in (0, 1] and lambda_geometric in [0, 1]")

    def scaled(self, object_diagonal: float | None) -> "RegistrationConfig":
        if not self.scale_to_object or object_diagonal is None:
            return self
        k = float(object_diagonal) / self.reference_diagonal
        d = asdict(self)
        for key in ("voxel", "normal_radius", "fpfh_radius", "ransac_distance", "icp_distance"):
            d[key] *= k
        d["scale_to_object"] = False
        return RegistrationConfig(**d)


@dataclass
class RegistrationResult:
    """transform: (4, 4) source→target. fitness: share of source points with a target point within the
    ICP distance after ICP; inlier_rmse in metres. ransac_*: the same after the global stage."""

    transform: np.ndarray
    fitness: float
    inlier_rmse: float
    ransac_transform: np.ndarray
    ransac_fitness: float
    ransac_inlier_rmse: float
    n_source: int
    n_target: int
    seconds: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    icp_kind: str = "colored"  # which refinement produced `transform` (see _refine_icp)


def _cloud(points, colors, what: str):
    import open3d as o3d

    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise LiftDataError(f"{what} points must be (N, 3), got {P.shape}")
    if len(P) < 10:
        raise LiftDataError(f"{what} has only {len(P)} points; registration needs at least 10")
    if not np.all(np.isfinite(P)):
        raise LiftDataError(f"{what} points contain NaN or infinite values")
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    if colors is not None:
        C = np.asarray(colors, dtype=np.float64)
        if C.shape != P.shape:
            raise LiftDataError(f"{what} colours must be (N, 3) like its points, got {C.shape}")
        pc.colors = o3d.utility.Vector3dVector(np.clip(C, 0, 1))
    return pc


@contextlib.contextmanager
def open3d_threads(n: int):
    """Limit Open3D's TBB threads to n inside the block (process-wide; the previous limit is restored).
    One thread makes RANSAC and ICP bit-reproducible (TBB ignores OMP_NUM_THREADS)."""
    import open3d as o3d

    previous = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(int(n))
    try:
        yield
    finally:
        o3d.utility.set_max_threads(previous)


def object_diagonal(points: np.ndarray) -> float:
    """Length of the axis-aligned bounding-box diagonal, metres (`geometry.bounding_box_diagonal`)."""
    return bounding_box_diagonal(points)


def register_point_clouds(source_points: np.ndarray, target_points: np.ndarray,
                          source_colors: np.ndarray | None = None, target_colors: np.ndarray | None = None,
                          config: RegistrationConfig | None = None, init: np.ndarray | None = None,
                          global_stage: bool = True, prepared: dict | None = None) -> RegistrationResult:
    """FPFH + RANSAC (unless `global_stage=False`), then colored ICP (point-to-plane ICP without colours).

    Args:
        source_points, target_points: (N, 3), (M, 3) metres, same frame.
        source_colors, target_colors: (N, 3), (M, 3) RGB in [0, 1], or None.
        config: distances and iteration limits; scaled to the source's diagonal if `scale_to_object`.
        init: (4, 4) initial guess applied before the global stage (e.g. a constant-velocity
            prediction); RANSAC works on the pre-moved source, and its result is composed with init.
        global_stage: False skips FPFH/RANSAC and refines `init` with ICP only.
        prepared: a dict shared by calls that register the same two clouds (e.g. with and without
            the global stage): the first fills it with the Open3D clouds and their normals, the
            others reuse them (the same normals, not estimated again).

    Returns:
        RegistrationResult with the source→target transform and the fitness of both stages.
    """
    cfg = (config or RegistrationConfig()).scaled(object_diagonal(source_points))
    # Open3D's parallel reductions (RANSAC, normals, ICP) vary in the last bits from run to run.
    with open3d_threads(1) if cfg.deterministic else contextlib.nullcontext():
        return _register(source_points, target_points, source_colors, target_colors, cfg, init, global_stage,
                         {} if prepared is None else prepared)


def _clouds_with_normals(source_points, target_points, source_colors, target_colors, cfg: RegistrationConfig,
                         prepared: dict) -> tuple:
    """(source, target) Open3D clouds with normals, from `prepared` when it holds them for these settings."""
    import open3d as o3d

    use_color = source_colors is not None and target_colors is not None
    # the same arrays (alive in the caller while `prepared` is) with the same normal settings
    key = (cfg.normal_radius, cfg.normal_nn, use_color, id(source_points), id(target_points), id(source_colors),
           id(target_colors))
    if prepared.get("key") != key:
        src = _cloud(source_points, source_colors if use_color else None, "source cloud")
        tgt = _cloud(target_points, target_colors if use_color else None, "target cloud")
        normal_param = o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=cfg.normal_nn)
        for pc in (src, tgt):
            pc.estimate_normals(normal_param)
        prepared.update(key=key, clouds=(src, tgt))
    return prepared["clouds"]


def _register(source_points, target_points, source_colors, target_colors, cfg: RegistrationConfig, init,
              global_stage: bool, prepared: dict) -> RegistrationResult:
    import open3d as o3d

    reg = o3d.pipelines.registration
    use_color = source_colors is not None and target_colors is not None
    T0 = np.eye(4) if init is None else np.asarray(init, dtype=np.float64)
    seconds = {}
    t0 = time.perf_counter()
    src, tgt = _clouds_with_normals(source_points, target_points, source_colors, target_colors, cfg, prepared)
    normal_param = o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=cfg.normal_nn)
    if global_stage:
        src0 = o3d.geometry.PointCloud(src).transform(T0)
        feats = []
        for pc in (src0, tgt):
            down = pc.voxel_down_sample(cfg.voxel)
            if len(down.points) < cfg.ransac_n + 1:
                raise LiftDataError(f"only {len(down.points)} points left after {cfg.voxel * 1000:.1f} mm voxel "
                                    "downsampling; use a smaller voxel (or scale_to_object)")
            down.estimate_normals(normal_param)
            fpfh = reg.compute_fpfh_feature(
                down, o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.fpfh_radius, max_nn=cfg.fpfh_nn))
            feats.append((down, fpfh))
        seconds["features"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        o3d.utility.random.seed(seed_of(cfg.seed))
        r = reg.registration_ransac_based_on_feature_matching(
            feats[0][0], feats[1][0], feats[0][1], feats[1][1], cfg.mutual_filter, cfg.ransac_distance,
            reg.TransformationEstimationPointToPoint(False), cfg.ransac_n,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(cfg.edge_length_ratio),
             reg.CorrespondenceCheckerBasedOnDistance(cfg.ransac_distance)],
            reg.RANSACConvergenceCriteria(cfg.ransac_max_iterations, cfg.ransac_confidence))
        seconds["ransac"] = time.perf_counter() - t1
        T_global = np.asarray(r.transformation) @ T0
    else:
        T_global = T0
    ev = reg.evaluate_registration(src, tgt, cfg.icp_distance, T_global)
    ransac_fitness, ransac_rmse = float(ev.fitness), float(ev.inlier_rmse)
    t2 = time.perf_counter()
    criteria = reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6,
                                          max_iteration=cfg.icp_max_iterations)
    T, fitness, rmse, icp_kind = _refine_icp(reg, src, tgt, cfg, T_global, criteria, use_color)
    seconds["icp"] = time.perf_counter() - t2
    if fitness < 0.5 * ransac_fitness:
        # ICP walked away from a good global estimate (it can lose every correspondence on a cloud
        # with repeated texture): the global estimate is the better answer.
        T, fitness, rmse, icp_kind = T_global, ransac_fitness, ransac_rmse, "none (kept the global estimate)"
    seconds_info = dict(seconds, icp_kind=icp_kind)
    return RegistrationResult(transform=T, fitness=float(fitness), inlier_rmse=float(rmse),
                              ransac_transform=T_global, ransac_fitness=ransac_fitness,
                              ransac_inlier_rmse=ransac_rmse, n_source=len(src.points), n_target=len(tgt.points),
                              seconds={k: v for k, v in seconds_info.items() if k != "icp_kind"},
                              config=asdict(cfg), icp_kind=icp_kind)


def _refine_icp(reg, src, tgt, cfg: RegistrationConfig, T_init: np.ndarray, criteria, use_color: bool):
    """Colored ICP (point-to-plane without colours) from T_init → (T, fitness, rmse, kind).

    Open3D's colored ICP raises once it has no correspondence left; then point-to-plane ICP from the
    same start is tried, and failing that the start is returned with its own fitness.
    """
    if use_color:
        try:
            icp = reg.registration_colored_icp(src, tgt, cfg.icp_distance, T_init,
                                               reg.TransformationEstimationForColoredICP(cfg.lambda_geometric),
                                               criteria)
            if icp.fitness > 0:
                return np.asarray(icp.transformation).copy(), icp.fitness, icp.inlier_rmse, "colored"
        except RuntimeError:
            pass
    try:
        icp = reg.registration_icp(src, tgt, cfg.icp_distance, T_init, reg.TransformationEstimationPointToPlane(),
                                   criteria)
        if icp.fitness > 0:
            return np.asarray(icp.transformation).copy(), icp.fitness, icp.inlier_rmse, "point-to-plane"
    except RuntimeError:
        pass
    ev = reg.evaluate_registration(src, tgt, cfg.icp_distance, T_init)
    return np.asarray(T_init).copy(), ev.fitness, ev.inlier_rmse, "none (no correspondences)"
