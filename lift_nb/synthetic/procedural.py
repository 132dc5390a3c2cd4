"""A tiny procedural light field, built in code with exact ground truth (nothing downloaded).

An asymmetric textured box in front of a textured background plane, seen by an ideal S×T rig.
Every subview is ray cast exactly (Lambertian colours are a function of the 3D surface point, so
all views agree), which gives exact masks, depth and disparity. Used by `make demo`, the notebooks'
smoke mode and the tests; the richer generator (materials, sensor simulation) is `lift_nb.synthetic`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import invert_rigid, make_pose, rotvec_to_matrix, unproject
from ..lightfield import LightField, ideal_rig_poses


@dataclass
class ProceduralScene:
    """Scene and camera of the procedural light field.

    Attributes:
        size: (W, H) pixels per subview.
        views: (S, T) grid (any counts; the centre view is (S // 2, T // 2)).
        baseline: metres between neighbouring view columns; y_spacing: between rows (None: baseline).
        fov_deg: horizontal field of view of every subview.
        box_size: (3,) box edge lengths, metres, object frame.
        background_z: depth of the background plane, metres.
        supersample: rays per pixel side (anti-aliasing).
    """

    size: tuple[int, int] = (96, 72)
    views: tuple[int, int] = (9, 9)
    baseline: float = 0.005
    y_spacing: float | None = None
    fov_deg: float = 30.0
    box_size: tuple[float, float, float] = (0.10, 0.07, 0.05)
    background_z: float = 0.9
    supersample: int = 2
    texture_seed: int = 0
    _tex: dict = field(default_factory=dict, repr=False)

    @property
    def K(self) -> np.ndarray:
        W, H = self.size
        f = 0.5 * W / np.tan(np.radians(self.fov_deg) / 2)
        return np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]])

    def box_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(8, 3) vertices and (12, 3) triangles of the box in its own frame (centred), metres."""
        h = np.asarray(self.box_size) / 2
        V = np.array([[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (-h[2], h[2])])
        F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        return V, F

    def _texture_params(self):
        if not self._tex:
            r = np.random.default_rng(self.texture_seed)
            self._tex["box"] = (r.normal(0, 1, (6, 3)) * np.array([60, 80, 100]), r.uniform(0, 2 * np.pi, (6,)),
                                r.uniform(0.2, 0.8, (6, 3)))
            self._tex["bg"] = (r.normal(0, 1, (5, 2)) * 25, r.uniform(0, 2 * np.pi, (5,)), r.uniform(0.2, 0.8, (5, 3)))
        return self._tex

    def _box_colour(self, P: np.ndarray) -> np.ndarray:
        freq, phase, amp = self._texture_params()["box"]
        c = 0.5 + 1.1 * (np.sin(P @ freq.T + phase) @ amp / amp.sum(0))
        # A bright corner patch breaks the box's remaining symmetries in colour.
        h = np.asarray(self.box_size) / 2
        corner = np.all(P > h * 0.4, axis=-1)
        c[corner] = [0.95, 0.2, 0.1]
        return np.clip(c, 0, 1)

    def _bg_colour(self, xy: np.ndarray) -> np.ndarray:
        freq, phase, amp = self._texture_params()["bg"]
        c = 0.45 + 0.4 * np.sin(xy @ freq.T + phase) @ amp / amp.sum(0)
        checker = (np.floor(xy[..., 0] / 0.04) + np.floor(xy[..., 1] / 0.04)) % 2
        return np.clip(c * (0.75 + 0.25 * checker[..., None]), 0, 1)

    def _cast(self, cam_to_obj: np.ndarray, o: np.ndarray, dirs: np.ndarray):
        """Cast rays o + z·dirs (dirs with unit z, so z is depth). Returns (box hit, depth, colour)."""
        h = np.asarray(self.box_size) / 2
        o_obj = cam_to_obj[:3, :3] @ o + cam_to_obj[:3, 3]
        d_obj = dirs @ cam_to_obj[:3, :3].T
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-h - o_obj) / d_obj
            t2 = (h - o_obj) / d_obj
        tnear = np.nanmax(np.minimum(t1, t2), axis=-1)
        tfar = np.nanmin(np.maximum(t1, t2), axis=-1)
        hit = (tnear <= tfar) & (tnear > 0)
        z_box = np.where(hit, tnear, np.inf)
        z_bg = self.background_z - o[2]
        use_box = z_box < z_bg
        P_obj = o_obj + d_obj * np.where(use_box, z_box, 0)[..., None]
        bg_xy = (o + dirs * z_bg)[..., :2]
        col = np.where(use_box[..., None], self._box_colour(P_obj), self._bg_colour(bg_xy))
        return use_box, np.where(use_box, z_box, z_bg), col

    def render(self, obj_to_cam: np.ndarray) -> LightField:
        """Ray cast every subview for one object pose.

        Args:
            obj_to_cam: (4, 4) pose of the box in the centre camera frame, metres.

        Returns:
            LightField with images, exact masks and exact centre-view depth (metres).
        """
        S, T = self.views
        W, H = self.size
        K = self.K
        poses = ideal_rig_poses(S, T, self.baseline, self.y_spacing)
        ss = self.supersample
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
        sx = (xs[..., None, None] + offs[None, None, None, :]).reshape(H, W, -1)
        sy = (ys[..., None, None] + offs[None, None, :, None]).reshape(H, W, -1)
        sx, sy = np.broadcast_arrays(sx, sy)
        dirs = unproject(np.stack([sx, sy], -1), 1.0, K)  # z = 1
        centre_dirs = unproject(np.stack([xs, ys], -1), 1.0, K)[:, :, None]
        cam_to_obj = invert_rigid(obj_to_cam)
        images = np.zeros((S, T, H, W, 3), np.float32)
        masks = np.zeros((S, T, H, W), bool)
        for s in range(S):
            for t in range(T):
                use_box, _, col = self._cast(cam_to_obj, poses[s, t, :3, 3], dirs)
                images[s, t] = col.mean(axis=2)
                masks[s, t] = use_box.mean(axis=2) >= 0.5
        _, z_centre, _ = self._cast(cam_to_obj, poses[S // 2, T // 2, :3, 3], centre_dirs)
        depth = z_centre[..., 0].astype(np.float32)
        return LightField(images=images, K=K, baseline=self.baseline, poses=poses, masks=masks, depth=depth,
                          meta={"format": "procedural"})


    def render_empty(self) -> LightField:
        """The light field without the box (out of sight: behind the rig); its masks are empty."""
        return self.render(make_pose(np.eye(3), [0.0, 0.0, -100.0]))


def default_pose(z: float = 0.5) -> np.ndarray:
    """A three-quarter view of the box (so three faces are visible), z metres in front of the rig."""
    return make_pose(rotvec_to_matrix(np.array([0.5, -0.6, 0.15])), [0.0, 0.0, z])


def procedural_lightfield(scene: ProceduralScene | None = None, obj_to_cam: np.ndarray | None = None) -> LightField:
    """One procedural light field (default scene and pose)."""
    scene = scene or ProceduralScene()
    return scene.render(default_pose() if obj_to_cam is None else obj_to_cam)


def procedural_trajectory(n_frames: int, step_t=(0.004, 0.0, 0.0), step_rotvec=(0.0, 0.03, 0.0),
                          start: np.ndarray | None = None) -> np.ndarray:
    """(N, 4, 4) obj_to_cam poses: a constant motion per frame (rotation about the object's centre)."""
    P = default_pose() if start is None else start
    rel = make_pose(rotvec_to_matrix(np.asarray(step_rotvec)), step_t)
    out = [P]
    for _ in range(n_frames - 1):
        cur = out[-1]
        nxt = np.eye(4)
        nxt[:3, :3] = rel[:3, :3] @ cur[:3, :3]
        nxt[:3, 3] = cur[:3, 3] + rel[:3, 3]
        out.append(nxt)
    return np.stack(out)


def write_procedural_sequence(root, n_frames: int = 3, scene: ProceduralScene | None = None,
                              poses: np.ndarray | None = None, hidden=()):
    """Write a small procedural LiFT sequence (masks, exact depth as depth/ and depth_gt/, object.ply);
    in the frames listed in `hidden` the box is out of sight (empty masks; its true pose is written)."""
    from ..io.lift_sequence import LiftSequenceWriter

    scene = scene or ProceduralScene()
    poses = procedural_trajectory(n_frames) if poses is None else poses
    first = None
    for i, P in enumerate(poses):
        lf = scene.render_empty() if i in hidden else scene.render(P)
        if first is None:
            first = LiftSequenceWriter(root, lf.K, lf.baseline, lf.poses, prompt="box",
                                       extra_metadata={"generator": "lift_nb.synthetic.procedural"})
            V, F = scene.box_mesh()
            first.write_mesh(V, F)
        first.write_frame(i, lf.images, P, lf.masks, lf.depth, lf.depth)
    return root
