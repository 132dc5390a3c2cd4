"""Generate a LiFT-format sequence with ground truth: `lift generate SCENE --out DIR`.

A scene name is ``OBJECT_MATERIAL_MOTION`` (for example ``box_shiny_slide``); see
:func:`scene_names`. The output folder holds everything the real dataset has (camera_matrix.txt,
metadata.json, camera_poses/, object_poses/, depth/ from the simulated active-stereo sensor,
gdino_prompt.txt, LF_NNNN/ views and masks/) plus depth_gt/ (exact centre-view depth), object.ply
(the object's mesh in its own frame, metres) and generation.json (settings, timings, statistics).

Frames (docs/conventions.md): base frame z up with the table top at z = 0; the rig's centre camera
sits at CAMERA_POSITION looking at CAMERA_TARGET (CAMERA_TARGETS for some motions); `camera_poses/` = camera-to-base of every subview
(the fixed centre pose times the ideal rig offsets); `object_poses/` = object-to-base.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..lightfield import ideal_rig_poses
from .materials import OBJECT_MATERIALS
from .motion import MOTION_HELP, MOTIONS, motion_metadata
from .objects import OBJECTS
from .render import RenderConfig
from .sensor import SensorConfig

CAMERA_POSITION = (0.0, -0.44, 0.20)
CAMERA_TARGET = (0.0, 0.03, 0.058)
# The throw happens in the air: the rig is aimed a little higher for it (the camera is static within
# a sequence, as in the real dataset, where each sequence has its own camera_poses/).
# The long sequence's tall tea box tips and turns its corners up: aimed 4 mm higher to keep it framed.
CAMERA_TARGETS = {"throw": (0.0, 0.03, 0.085), "long": (0.0, 0.03, 0.062)}
FOCAL_AT_320 = 600.0  # pixels at 320 px width: a 30° horizontal field of view

PRESETS = {
    "default": {"size": (320, 240), "frames": 15, "views": (9, 9)},
    "tiny": {"size": (64, 48), "frames": 4, "views": (5, 5)},
}
# Motions whose sequences need more frames than the default preset's 15 get their own frame count,
# and a smaller view size to keep the cost of a 9x9 sequence down (a 320x240 frame takes ~35 s).
# Used by the default preset only; an explicit --size / --frames still wins.
MOTION_PRESETS = {
    "revisit": {"size": (200, 150), "frames": 41},
    "long": {"size": (200, 150), "frames": 100},
}
MAX_SPACING = 0.2  # metres: a larger view spacing was given in millimetres
# Rendering holds about this many bytes per subview pixel (images, coverage, the empty set's per-view
# states, the light cache; peak 0.78 GB at 128x96 and 1.07 GB at 256x192, 9x9 views, of which ~0.7 GB
# is the interpreter and its libraries): requests that could not fit are refused before they start.
MEMORY_BYTES_PER_PIXEL = 100
MAX_MEMORY_GIB = 8
MAX_SIDE = 8192

_OBJECT_SEEDS = {name: 100 + k for k, name in enumerate(sorted(OBJECTS))}
# Bumped whenever the rendered output changes, so that folders made by older code are regenerated.
GENERATOR_VERSION = 2
# Bumped when one motion's poses change (only that motion's folders are then regenerated).
# tilt 2: it tipped the object about its +x bottom edge the wrong way, into the table (up to ~15 mm
# at the 21° peak of 15 frames); now it lifts the -x side.
MOTION_VERSIONS = {"tilt": 2}


def parse_scene(name: str) -> tuple[str, str, str]:
    """'box_shiny_slide' → ('box', 'shiny', 'slide'), with a clear error for anything else."""
    parts = name.split("_")
    if len(parts) != 3 or parts[0] not in OBJECTS or parts[1] not in OBJECT_MATERIALS or parts[2] not in MOTIONS:
        raise LiftDataError(
            f"unknown scene {name!r}: expected OBJECT_MATERIAL_MOTION with OBJECT in {sorted(OBJECTS)}, "
            f"MATERIAL in {list(OBJECT_MATERIALS)}, MOTION in {sorted(MOTIONS)} (see `lift generate --list`)")
    return parts[0], parts[1], parts[2]


def scene_names() -> list[str]:
    """Every valid scene name."""
    return [f"{o}_{m}_{mo}" for o in sorted(OBJECTS) for m in OBJECT_MATERIALS for mo in sorted(MOTIONS)]


def look_at(position, target) -> np.ndarray:
    """(4, 4) camera-to-base pose (OpenCV axes: x right, y down, z forward) in a z-up base frame."""
    c = np.asarray(position, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - c
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = c
    return T


def intrinsics(size: tuple[int, int]) -> np.ndarray:
    """K for a view of size (W, H): the same field of view at every size, principal point centred."""
    W, H = size
    f = FOCAL_AT_320 * W / 320.0
    return np.array([[f, 0.0, (W - 1) / 2.0], [0.0, f, (H - 1) / 2.0], [0.0, 0.0, 1.0]])


@dataclass
class SequenceSpec:
    """What to generate.

    Attributes:
        scene: OBJECT_MATERIAL_MOTION.
        size: (W, H) pixels per view; frames: number of frames; views: (S, T) grid, any counts (the
            centre camera is view (S // 2, T // 2), for an even count the one just past the middle).
        seed: fixes textures, the set's layout, shadow sampling and noise (the same seed gives the same
            files; material pairs with one seed differ only in the object's material).
        baseline: metres between neighbouring view columns (x_spacing).
        y_spacing: metres between neighbouring view rows; None: the baseline.
        render, sensor: renderer and depth-sensor settings.
        hidden: frames in which the object is out of sight (rendered as the empty set, masks empty;
            its ground-truth pose is still written): occlusion, for the tracker's `lost` state.
    """

    scene: str
    size: tuple = (320, 240)
    frames: int = 15
    views: tuple = (9, 9)
    seed: int = 0
    baseline: float = 0.005
    y_spacing: float | None = None
    render: RenderConfig = field(default_factory=RenderConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    hidden: tuple = ()

    def __post_init__(self):
        parse_scene(self.scene)
        self.size = tuple(int(v) for v in self.size)
        self.views = tuple(int(v) for v in self.views)
        if len(self.size) != 2 or min(self.size) < 16:
            raise LiftDataError(f"--size must be two integers >= 16 (W H), got {self.size}")
        if len(self.views) != 2 or min(self.views) < 1:
            raise LiftDataError(f"--views must be two positive integers (S T), got {self.views}")
        if self.frames < 1:
            raise LiftDataError(f"--frames must be >= 1, got {self.frames}")
        for opt, b in (("--baseline", self.baseline), ("--y-spacing", self.y_spacing)):
            if b is not None and not (np.isfinite(b) and 0 < b <= MAX_SPACING):
                raise LiftDataError(f"{opt} is the spacing between neighbouring views in metres (0 < b <= "
                                    f"{MAX_SPACING}), got {b}" + (": millimetres?" if b > MAX_SPACING else ""))
        if self.y_spacing is not None:
            self.y_spacing = float(self.y_spacing)
        W, H = self.size
        gib = MEMORY_BYTES_PER_PIXEL * W * H * self.views[0] * self.views[1] / 2 ** 30
        if max(self.size) > MAX_SIDE or gib > MAX_MEMORY_GIB:
            raise LiftDataError(f"--size {W} {H} with --views {self.views[0]} {self.views[1]} needs about "
                                f"{gib:.1f} GiB to render (at most {MAX_MEMORY_GIB} GiB and {MAX_SIDE} px a side)")
        self.hidden = tuple(sorted({int(i) for i in self.hidden}))
        if any(i < 1 or i >= self.frames for i in self.hidden):
            raise LiftDataError(f"--hide: frames 1 ... {self.frames - 1} can be hidden (frame 0 shows the "
                                f"object: it starts the track), got {list(self.hidden)}")

    @property
    def spacing(self) -> tuple[float, float]:
        """(y_spacing, x_spacing) in metres."""
        return (self.baseline if self.y_spacing is None else self.y_spacing), self.baseline

    @classmethod
    def preset(cls, scene: str, preset: str = "default", **overrides) -> "SequenceSpec":
        if preset not in PRESETS:
            raise LiftDataError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
        kw = dict(PRESETS[preset])
        if preset == "default":
            kw.update(MOTION_PRESETS.get(parse_scene(scene)[2], {}))
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(scene, **kw)

    def key(self) -> dict:
        """Everything that determines the output (compared to decide whether a folder is up to date)."""
        d = asdict(self)
        if d["y_spacing"] is None:  # the key of a square rig is the one of the code before y_spacing
            del d["y_spacing"]
        if not d["hidden"]:  # likewise a sequence without hidden frames
            del d["hidden"]
        else:
            d["hidden"] = list(d["hidden"])
        d["render"]["lights"] = [asdict(light) for light in self.render.lights]
        d["generator_version"] = GENERATOR_VERSION
        motion = parse_scene(self.scene)[2]
        if motion in MOTION_VERSIONS:
            d["motion_version"] = MOTION_VERSIONS[motion]
        return json.loads(json.dumps(d))


class _SetCache:
    """Builds of the set, room, renderer and sensor, shared by sequences with the same settings
    (the empty set's light field is rendered once for a whole suite)."""

    def __init__(self):
        self._store: dict = {}

    def get(self, spec: SequenceSpec, target=CAMERA_TARGET):
        from .environment import Room
        from .objects import make_set
        from .render import LightFieldRenderer
        from .sensor import StereoSensor

        key = json.dumps([spec.size, spec.views, spec.seed, spec.baseline, spec.y_spacing, asdict(spec.render),
                          asdict(spec.sensor), list(target)], default=str)
        if key not in self._store:
            set_surfaces = make_set(np.random.default_rng([spec.seed, 1]))
            room = Room(seed=spec.seed)
            K = intrinsics(spec.size)
            rig = ideal_rig_poses(*spec.views, spec.baseline, spec.y_spacing)
            cam_to_base = look_at(CAMERA_POSITION, target)
            renderer = LightFieldRenderer(set_surfaces, room, cam_to_base, K, spec.size, rig, spec.render, spec.seed)
            sensor = StereoSensor(K, spec.size, spec.sensor, spec.seed)
            if len(self._store) >= 2:  # each holds a whole empty light field: keep the two latest
                self._store.pop(next(iter(self._store)))
            self._store[key] = (renderer, sensor)
        return self._store[key]


_CACHE = _SetCache()


def trajectory(spec: SequenceSpec, lo: np.ndarray, hi: np.ndarray, vertices: np.ndarray | None = None) -> np.ndarray:
    """(N, 4, 4) object-to-base poses of the spec's motion (vertices: the mesh, for the tilt's pivot)."""
    _, _, motion = parse_scene(spec.scene)
    fn = MOTIONS[motion]
    if motion in ("tilt", "long") and vertices is not None:
        return fn(spec.frames, lo, hi, pivot_x=_bottom_pivot_x(vertices, lo))
    if motion == "zmotion":
        cam = np.asarray(CAMERA_POSITION)[:2] - np.asarray(CAMERA_TARGETS.get(motion, CAMERA_TARGET))[:2]
        return fn(spec.frames, lo, hi, towards=cam / np.linalg.norm(cam))
    return fn(spec.frames, lo, hi)


def _bottom_pivot_x(vertices: np.ndarray, lo: np.ndarray) -> float:
    """The largest x of the mesh's footprint on the table (where a tilt about the +x edge pivots)."""
    foot = vertices[vertices[:, 2] < lo[2] + 2e-3]
    return float(foot[:, 0].max()) if len(foot) else float(vertices[:, 0].max())


def _dedupe_vertices(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge coincident vertices (flat faces carry their own copies for sharp shading normals).

    Returns:
        (unique vertices, re-indexed triangles, index of each unique vertex in V).
    """
    key = np.round(V / 1e-7).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return V[first], inverse.reshape(-1)[F], first


def _is_complete(out: Path, spec: SequenceSpec) -> bool:
    p = out / "generation.json"
    if not p.is_file():
        return False
    try:
        return json.loads(p.read_text()).get("spec") == spec.key()
    except json.JSONDecodeError:
        return False


_STARTED = ".generating.json"  # the spec of a generation in progress (removed when it completes)


def _describe_folder(out: Path) -> str:
    """What an existing output folder holds, for the refusal message."""
    for name in ("generation.json", _STARTED):
        p = out / name
        if p.is_file():
            try:
                k = json.loads(p.read_text())
                k = k.get("spec", k)
                state = "" if name == "generation.json" else ", unfinished"
                return (f"{k.get('scene')}, {k.get('frames')} frames, {k.get('size')} px, {k.get('views')} views, "
                        f"seed {k.get('seed')}, generator v{k.get('generator_version')}{state}")
            except (json.JSONDecodeError, AttributeError, OSError):
                return f"an unreadable {name}"
    return "files that are not a generated sequence"


def _is_generated(out: Path) -> bool:
    """Whether `out` is safe to delete: empty, or made by this generator (a recorded capture, which
    has no generation.json, is never deleted)."""
    if not out.exists():
        return True
    if not out.is_dir():
        return False
    return not any(out.iterdir()) or (out / "generation.json").is_file() or (out / _STARTED).is_file()


def _clear_output(out: Path, spec: SequenceSpec, overwrite: bool, replace_stale: bool) -> None:
    """Make `out` an empty folder for `spec`: nothing of an earlier sequence may survive (a 2-frame run
    over a 4-frame one would otherwise leave frames 2-3 behind)."""
    import shutil

    if out.exists() and not out.is_dir():
        raise LiftDataError("--out is a file, not a folder", out)
    if out.is_dir() and any(out.iterdir()):
        ours = _is_generated(out)
        if not ours:
            raise LiftDataError("holds files that lift generate did not make (no generation.json); give an empty "
                                "or new --out (nothing there is deleted)", out)
        if not (overwrite or replace_stale or _started_with(out, spec)):
            raise LiftDataError(f"holds another sequence ({_describe_folder(out)}); use --overwrite to replace it "
                                "completely, or another --out", out)
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / _STARTED).write_text(json.dumps(spec.key()) + "\n")


def _started_with(out: Path, spec: SequenceSpec) -> bool:
    """An interrupted generation of this very spec (safe to redo without --overwrite)."""
    try:
        return json.loads((out / _STARTED).read_text()) == spec.key()
    except (OSError, json.JSONDecodeError):
        return False


def generate_sequence(spec: SequenceSpec, out: str | Path, overwrite: bool = False, progress=None,
                      replace_stale: bool = False) -> dict:
    """Render and write one sequence; returns (and writes) the generation statistics.

    A folder that already holds this exact spec (generation.json) is left alone unless `overwrite`.
    A folder holding anything else is refused (LiftDataError) unless `overwrite` — or `replace_stale`,
    for scratch folders such as the suite's and the demo's — and is then replaced completely (nothing
    of the old sequence survives). A folder that is not a generated sequence is never deleted. An
    interrupted generation of the same spec is redone.

    Args:
        progress: optional lift_nb.progress callback: "set-up" events while the set is built and its
            background rendered, then a "render" event after each frame.
    """
    from ..io.lift_sequence import LiftSequenceWriter
    from .objects import make_object

    out = Path(out)
    if not overwrite and _is_complete(out, spec):
        return json.loads((out / "generation.json").read_text())
    _clear_output(out, spec, overwrite, replace_stale)
    from ..progress import emit

    obj_name, material, motion = parse_scene(spec.scene)
    emit(progress, "set-up", 0, None, "building the set")
    t_start = time.perf_counter()
    c_start = time.process_time()
    renderer, sensor = _CACHE.get(spec, CAMERA_TARGETS.get(motion, CAMERA_TARGET))
    t_bg0 = time.perf_counter()
    emit(progress, "set-up", 0, None, "rendering the empty set")
    renderer.background()
    t_background = time.perf_counter() - t_bg0
    obj = make_object(obj_name, material, np.random.default_rng([spec.seed, _OBJECT_SEEDS[obj_name]]))
    lo, hi = obj.mesh.bounds()
    poses = trajectory(spec, lo, hi, obj.mesh.vertices)
    cam_to_base = renderer.cam_to_base
    meta = {"generator": "lift_nb.synthetic", "scene": spec.scene, "object": obj_name, "material": material,
            "motion": motion, "motion_help": MOTION_HELP[motion], "seed": spec.seed,
            "image_size": list(spec.size), "depth": "simulated active-stereo sensor (lift_nb.synthetic.sensor)",
            "depth_gt": "exact ray-cast z of the centre view", "centre_view": [spec.views[0] // 2, spec.views[1] // 2],
            **motion_metadata(motion, spec.frames)}
    if spec.hidden:
        meta["hidden_frames"] = list(spec.hidden)
        meta["hidden_help"] = "frames in which the object is out of sight: rendered as the empty set, masks empty"
    writer = LiftSequenceWriter(out, renderer.K, spec.baseline, cam_to_base[None, None] @ renderer.rig_poses,
                                prompt=obj.prompt, extra_metadata=meta, y_spacing=spec.spacing[0])
    V, F, first = _dedupe_vertices(obj.mesh.vertices, obj.mesh.triangles)
    writer.write_mesh(V, F, obj.vertex_colours()[first])
    base_to_cam = np.linalg.inv(cam_to_base)
    frames = []
    for i, P in enumerate(poses):
        t0 = time.perf_counter()
        lf = renderer.render_empty(i) if i in spec.hidden else renderer.render(obj, P, i)
        t1 = time.perf_counter()
        meas = sensor.measure(lf.geometry, np.random.default_rng([spec.seed, 5, i]))
        t2 = time.perf_counter()
        writer.write_frame(i, lf.images, P, lf.masks, meas["depth"], lf.depth_gt)
        t3 = time.perf_counter()
        frames.append(_frame_stats(i, lf, meas["depth"], base_to_cam @ P, renderer.size,
                                   {"render_s": t1 - t0, "sensor_s": t2 - t1, "write_s": t3 - t2}))
        emit(progress, "render", i + 1, len(poses), f"frame {i}/{len(poses)} in {t3 - t0:.1f} s")
    stats = {
        "spec": spec.key(),
        "wall_s": time.perf_counter() - t_start,
        "cpu_s": time.process_time() - c_start,
        "background_s": t_background,
        "frames": frames,
        "summary": _summary(frames),
    }
    (out / "generation.json").write_text(json.dumps(stats, indent=1) + "\n")
    (out / _STARTED).unlink(missing_ok=True)
    return stats


def _frame_stats(i: int, lf, depth: np.ndarray, obj_to_cam: np.ndarray, size, times: dict) -> dict:
    S, T = lf.masks.shape[:2]
    m = lf.masks[S // 2, T // 2]
    W, H = size
    rec = {"frame": i, **times, "object_px": int(m.sum()), **lf.stats}
    if m.any():
        ys, xs = np.nonzero(m)
        rec.update(bbox=[int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())],
                   width_px=int(xs.max() - xs.min() + 1), height_px=int(ys.max() - ys.min() + 1),
                   touches_border=bool(xs.min() == 0 or ys.min() == 0 or xs.max() == W - 1 or ys.max() == H - 1))
        gt = lf.depth_gt[m]
        d = depth[m]
        valid = d > 0
        err = np.abs(d[valid] - gt[valid])
        rec.update(object_depth_m=float(obj_to_cam[2, 3]), sensor_valid_on_object=float(valid.mean()),
                   sensor_abs_err_median_mm=float(np.median(err) * 1000) if err.size else None,
                   sensor_err_over_1cm=float((err > 0.01).mean()) if err.size else None)
    return rec


def _summary(frames: list) -> dict:
    def agg(key, fn):
        v = [f[key] for f in frames if f.get(key) is not None]
        return float(fn(v)) if v else None

    return {"width_px_min": agg("width_px", np.min), "width_px_median": agg("width_px", np.median),
            "height_px_median": agg("height_px", np.median),
            "touches_border_frames": int(sum(bool(f.get("touches_border")) for f in frames)),
            "sensor_valid_on_object_mean": agg("sensor_valid_on_object", np.mean),
            "sensor_err_over_1cm_mean": agg("sensor_err_over_1cm", np.mean),
            "sensor_abs_err_median_mm_mean": agg("sensor_abs_err_median_mm", np.mean),
            "render_s_mean": agg("render_s", np.mean), "sensor_s_mean": agg("sensor_s", np.mean),
            "write_s_mean": agg("write_s", np.mean)}
