"""What a real light-field rig adds to an ideal render, applied on load by a seed.

A rendered sequence is a perfect rig: every subview exactly where the calibration says, the same
response in every camera, no lens fall-off, no blur, one noise draw. :class:`PerturbedSequence`
wraps a :class:`~lift_nb.io.LiftSequence` and returns, for each frame, the subviews a real rig would
have recorded, while the tracker is still given the nominal calibration and the ground truth stays
exact:

1. **Calibration error**: each non-centre subview's true pose differs from the calibrated one by a
   small rigid motion E_k (translation N(0, σ_t²) per axis, rotation N(0, σ_r²) per axis). The
   centre view is the reference frame of the calibration, so E = I there. The image moves by the
   homography the error induces on a fronto-parallel plane at the object's depth (the frame's ground
   truth object depth, else `reference_depth`), H_k = K (R_e + t_e nᵀ / Z) K⁻¹. Off that plane the
   translation's parallax is not modelled: the object spans a few centimetres of depth, where that
   is below a hundredth of a pixel, but a background at 0.8 m behind an object at 0.5 m is off by
   about 0.05 px per σ at f = 600 px.
2. **Per-view photometric response**: gain per view and channel (1 + N(0, σ_g²)) and a black level
   per view (N(0, σ_b²), display units), fixed for the sequence like a sensor's.
3. **Vignetting**: the linear intensity falls off as 1 − v·(r / r_corner)², v per view around
   `vignetting` (±25 %), fixed for the sequence.
4. **Defocus**: a Gaussian blur of `defocus_px` (σ, px).
5. **Shot and read noise**, per frame: in linear units the signal is `full_well_e` electrons at
   saturation; Poisson shot noise (its Gaussian limit) plus `read_noise_e` electrons of read
   noise; back to sRGB and to 8 bits, as the PNGs were.
6. Optionally **sensor depth noise** for the peers: axial σ_z = `depth_noise_at_1m`·z² (metres)
   on the sensor's depth map (off by default: the suite's sensor depth already comes from a
   simulated active-stereo matcher with its own errors).

Where the numbers come from (the defaults; cite these when you change them):

* calibration: plenoptic / camera-array calibrations report reprojection RMS of 0.1–0.2 px
  (Dansereau, Pizarro, Williams, "Decoding, calibration and rectification for lenselet-based
  plenoptic cameras", CVPR 2013; the same order for multi-camera rigs calibrated with a checkerboard),
  which at f ≈ 300–600 px and 0.5 m is σ_t ≈ 0.1 mm and σ_r ≈ 0.03°;
* gain and black level: the photo-response non-uniformity (PRNU) and dark offset of CMOS sensors
  measured by EMVA 1288 reports are ~1 % PRNU; camera-to-camera gain differences across an array
  without per-camera photometric calibration are a few percent (σ_g = 2 %), black level a few
  digital numbers out of 255 (σ_b = 0.004);
* vignetting: 10–30 % corner fall-off for small wide-aperture lenses (cos⁴ law at a 30° half field
  of view gives 44 %; the lenses of array cameras are corrected to roughly a third of that, v = 0.15);
* defocus: σ ≈ 0.4 px, a lens focused at the working distance with the depth of field of a small
  aperture (the object's extent is within it);
* noise: small-pixel CMOS sensors (1.4–2.2 µm) have full wells of 4 000–10 000 e⁻ and read noise
  of 2–5 e⁻ (EMVA 1288 datasheets of Sony IMX sensors), so `full_well_e` = 6 000, `read_noise_e` = 4;
* sensor depth (when on): Kinect-class structured light σ_z ≈ 1.5 mm·z² (Khoshelham & Elberink,
  Sensors 2012; Nguyen, Izadi, Lovell, 3DIMPVT 2012).

Seeds: the sequence-level draws (E_k, gains, black levels, vignetting) come from (seed, 0), the
noise of view (s, t) of frame i from (seed, 1, i, s, t), so a frame is the same whatever order
frames and views are read in (a resumed run sees what an uninterrupted one saw).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..geometry import rotvec_to_matrix
from .textures import linear_to_srgb, srgb_to_linear


@dataclass
class PerturbConfig(ConfigNode):
    """The perturbation's parameters (see the module docstring for what each is and its source).

    Attributes:
        seed: the noise seed (a different seed is a different rig and different noise).
        pose_translation_mm: σ of each axis of a view's calibration translation error, mm.
        pose_rotation_deg: σ of each axis of a view's calibration rotation error, degrees.
        gain_std: σ of the per-view, per-channel gain (relative).
        black_level_std: σ of the per-view black level (display units, [0, 1] scale).
        vignetting: mean fall-off at the image corner (relative, linear intensity).
        defocus_px: σ of the Gaussian blur, px (0: none).
        full_well_e: electrons at saturation (shot noise; 0: no shot noise).
        read_noise_e: read noise, electrons.
        depth_noise_at_1m: axial σ of the sensor depth noise at 1 m, metres (0: off).
        reference_depth: depth of the calibration error's plane when the frame has no ground-truth
            object pose, metres.
    """

    seed: int = 0
    pose_translation_mm: float = 0.1
    pose_rotation_deg: float = 0.03
    gain_std: float = 0.02
    black_level_std: float = 0.004
    vignetting: float = 0.15
    defocus_px: float = 0.4
    full_well_e: float = 6000.0
    read_noise_e: float = 4.0
    depth_noise_at_1m: float = 0.0
    reference_depth: float = 0.5

    def check(self) -> None:
        if self.reference_depth <= 0:
            raise LiftDataError(f"perturb.reference_depth must be > 0, got {self.reference_depth}")
        if self.vignetting >= 0.8:
            raise LiftDataError(f"perturb.vignetting must be < 0.8 (a fall-off), got {self.vignetting}")
        if self.gain_std >= 0.3:
            raise LiftDataError(f"perturb.gain_std must be < 0.3, got {self.gain_std}")


@dataclass(frozen=True)
class RigErrors:
    """The sequence-level draws: calibration errors (S, T, 4, 4) (identity at the centre view),
    gains (S, T, 3), black levels (S, T), vignetting strengths (S, T)."""

    pose_errors: np.ndarray
    gains: np.ndarray
    black_levels: np.ndarray
    vignetting: np.ndarray


def draw_rig_errors(S: int, T: int, cfg: PerturbConfig) -> RigErrors:
    """The rig's fixed imperfections for seed cfg.seed (independent of the frames)."""
    rng = np.random.default_rng([int(cfg.seed), 0])
    E = np.tile(np.eye(4), (S, T, 1, 1))
    rot = rng.normal(0.0, np.radians(cfg.pose_rotation_deg), (S, T, 3))
    trans = rng.normal(0.0, cfg.pose_translation_mm * 1e-3, (S, T, 3))
    gains = 1.0 + rng.normal(0.0, cfg.gain_std, (S, T, 3))
    black = rng.normal(0.0, cfg.black_level_std, (S, T))
    vig = cfg.vignetting * (1.0 + 0.25 * rng.uniform(-1.0, 1.0, (S, T)))
    for s in range(S):
        for t in range(T):
            E[s, t, :3, :3] = rotvec_to_matrix(rot[s, t])
            E[s, t, :3, 3] = trans[s, t]
    sc, tc = S // 2, T // 2
    E[sc, tc] = np.eye(4)  # the calibration's reference: exact by definition
    return RigErrors(E, gains, black, vig)


def calibration_homography(K: np.ndarray, error: np.ndarray, depth: float) -> np.ndarray:
    """(3, 3) homography from a nominal view's pixels to the pixels of the same view displaced by
    `error` (X_true = R_e X_nominal + t_e, camera frame), exact for points on the plane z = depth."""
    K = np.asarray(K, dtype=np.float64)
    R, t = error[:3, :3], error[:3, 3]
    n = np.array([0.0, 0.0, 1.0])
    return K @ (R + np.outer(t, n) / depth) @ np.linalg.inv(K)


def _vignette(H: int, W: int, K: np.ndarray) -> np.ndarray:
    """(H, W) float32 (r / r_corner)² about the principal point (the same for every view of a rig:
    computed once per image size and principal point)."""
    return _vignette_cached(int(H), int(W), float(K[0, 2]), float(K[1, 2]))


@lru_cache(maxsize=8)
def _vignette_cached(H: int, W: int, cx: float, cy: float) -> np.ndarray:
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    r2 = (x - cx) ** 2 + (y - cy) ** 2
    corner = max((cx ** 2 + cy ** 2), ((W - 1 - cx) ** 2 + cy ** 2), (cx ** 2 + (H - 1 - cy) ** 2),
                 ((W - 1 - cx) ** 2 + (H - 1 - cy) ** 2))
    out = (r2 / corner).astype(np.float32)
    out.flags.writeable = False  # shared between calls
    return out


def perturb_view(image: np.ndarray, K: np.ndarray, s: int, t: int, frame: int, cfg: PerturbConfig, rig: RigErrors,
                 depth: float | None = None) -> np.ndarray:
    """Subview (s, t) of frame `frame` as a real rig records it, from the ideal (H, W, 3) float32
    sRGB image in [0, 1]; its noise stream is (seed, 1, frame, s, t), so one view can be read alone.

    Args:
        K: (3, 3) intrinsics, px.
        rig: :func:`draw_rig_errors` for this light field's (S, T) and cfg.
        depth: the plane of the calibration error's homography, metres (default cfg.reference_depth).

    Returns:
        (H, W, 3) float32 in [0, 1], quantised to 8 bits.
    """
    import cv2

    img = np.asarray(image, dtype=np.float32)
    H, W = img.shape[:2]
    z = float(depth if depth is not None and np.isfinite(depth) and depth > 0 else cfg.reference_depth)
    if not np.allclose(rig.pose_errors[s, t], np.eye(4)):
        Hm = calibration_homography(K, rig.pose_errors[s, t], z)
        img = cv2.warpPerspective(img, Hm, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    if cfg.defocus_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), cfg.defocus_px, borderType=cv2.BORDER_REFLECT)
    lin = srgb_to_linear(img) * rig.gains[s, t].astype(np.float32)
    lin = lin * (1.0 - rig.vignetting[s, t] * _vignette(H, W, K))[..., None]
    if cfg.full_well_e > 0:
        rng = np.random.default_rng([int(cfg.seed), 1, int(frame), int(s), int(t)])
        electrons = np.clip(lin, 0, None) * cfg.full_well_e
        sigma = np.sqrt(electrons + cfg.read_noise_e ** 2)
        lin = (electrons + sigma * rng.standard_normal(lin.shape).astype(np.float32)) / cfg.full_well_e
    disp = linear_to_srgb(lin) + np.float32(rig.black_levels[s, t])
    return (np.round(np.clip(disp, 0, 1) * 255) / 255).astype(np.float32)


def perturb_views(images: np.ndarray, K: np.ndarray, frame: int, cfg: PerturbConfig, rig: RigErrors,
                  depth: float | None = None) -> np.ndarray:
    """Every subview of a light field, (S, T, H, W, 3) float32 in [0, 1], through :func:`perturb_view`."""
    images = np.asarray(images, dtype=np.float32)
    S, T = images.shape[:2]
    if rig.pose_errors.shape[:2] != (S, T):
        raise LiftDataError(f"rig errors drawn for {rig.pose_errors.shape[:2]} views, light field has {(S, T)}")
    out = np.empty_like(images)
    for s in range(S):
        for t in range(T):
            out[s, t] = perturb_view(images[s, t], K, s, t, frame, cfg, rig, depth)
    return out


def perturb_depth(depth: np.ndarray, frame: int, cfg: PerturbConfig) -> np.ndarray:
    """Sensor depth (H, W) metres (0 = missing) with axial noise σ = depth_noise_at_1m·z²; missing stays missing."""
    d = np.asarray(depth, dtype=np.float32)
    if cfg.depth_noise_at_1m <= 0:
        return d
    rng = np.random.default_rng([int(cfg.seed), 2, int(frame)])
    noisy = d + (cfg.depth_noise_at_1m * d ** 2) * rng.standard_normal(d.shape).astype(np.float32)
    return np.where(d > 0, np.clip(noisy, 1e-4, None), 0).astype(np.float32)


class PerturbedSequence:
    """A LiftSequence whose frames come back perturbed (module docstring); everything else —
    calibration, ground-truth poses, masks, mesh, metadata — is the wrapped sequence's, unchanged.
    The masks stay the ideal render's (not moved with a view's sub-pixel calibration error), and
    the wrapped sequence's own checks (`check`, `check_scales`) look at the stored, clean files.

        seq = PerturbedSequence(LiftSequence("data/synthetic/box_diffuse_slide"), PerturbConfig(seed=1))
        lf = seq.load(0)
    """

    def __init__(self, sequence, cfg: PerturbConfig):
        self._sequence = sequence
        self.perturb = cfg.validate("perturb.")
        self.rig_errors = draw_rig_errors(sequence.S, sequence.T, cfg)

    def __getattr__(self, name):
        # copy and pickle look up dunders (and _sequence) before __init__ has run: no delegation loop
        if name == "_sequence" or (name.startswith("__") and name.endswith("__")):
            raise AttributeError(name)
        return getattr(self._sequence, name)

    def __len__(self) -> int:
        return len(self._sequence)

    def __getitem__(self, i: int):
        return self.load(i)

    def object_depth(self, i: int) -> float | None:
        """The ground-truth object's depth in frame i (the homography plane), or None."""
        poses = getattr(self._sequence, "obj_to_cam", None)
        if poses is None:
            return None
        return float(poses[i % len(self)][2, 3])

    def read_view(self, i: int, k: int) -> np.ndarray:
        s, t = divmod(int(k), self._sequence.T)
        return perturb_view(self._sequence.read_view(i, k), self._sequence.K, s, t, i % len(self), self.perturb,
                            self.rig_errors, self.object_depth(i))

    def read_views(self, i: int) -> np.ndarray:
        views = self._sequence.read_views(i)
        return perturb_views(views, self._sequence.K, i % len(self), self.perturb, self.rig_errors,
                             self.object_depth(i))

    def read_depth(self, i: int, source: str | None = None):
        d = self._sequence.read_depth(i, source)
        src = source or self._sequence.depth_source
        return d if d is None or src != "sensor" else perturb_depth(d, i % len(self), self.perturb)

    def load(self, i: int, depth: bool = True):
        from ..lightfield import LightField

        seq = self._sequence
        i = seq._check_index(i)
        return LightField(images=self.read_views(i), K=seq.K, baseline=seq.baseline, poses=seq.rig_poses,
                          masks=seq.read_masks(i), depth=self.read_depth(i) if depth else None,
                          meta={"format": "lift", "path": str(seq.frames[i].folder), "frame": i,
                                "perturb_seed": int(self.perturb.seed)})
