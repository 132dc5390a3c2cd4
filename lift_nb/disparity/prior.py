"""Dense priors D_d for the affine fusion: sensor depth, Depth Anything, or the plane sweep.

* ``sensor``: the light field's centre-view depth map (`LightField.depth`, metres; 0/NaN = missing)
  converted to image-space disparity d = f·b/Z − offset (offset = `meta["disparity_offset"]` for a
  sheared rig, else 0). Missing pixels become NaN with confidence 0.
* ``depth-anything``: a monocular Depth Anything model on the centre view. Its output is
  affine-invariant *inverse depth*, i.e. a relative disparity (larger = nearer) with unknown scale
  and shift, which is exactly what the fit D_s ≈ α·D_d + β resolves. Two backends, both offline:
  ``transformers`` (`AutoModelForDepthEstimation.from_pretrained(path, local_files_only=True)`; a
  local folder or a model id already in the Hugging Face cache) and ``onnx`` (an exported
  `model.onnx` run by onnxruntime). Nothing is ever downloaded.
* ``plane-sweep``: :func:`lift_nb.disparity.dense_disparity`, the weight-free default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..lightfield import LightField
from .result import DisparityResult

PRIORS = ("plane-sweep", "sensor", "depth-anything")

# ImageNet statistics used by every Depth Anything checkpoint's preprocessor.
_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
_STD = np.array([0.229, 0.224, 0.225], np.float32)


def disparity_offset(lf: LightField) -> float:
    """The rig's shear f·b/Z0 in px per view step (`meta["disparity_offset"]`), 0 when absent or NaN."""
    off = lf.meta.get("disparity_offset", 0.0)
    try:
        off = float(off)
    except (TypeError, ValueError):
        raise LiftDataError(f"meta['disparity_offset'] must be a number, got {off!r}") from None
    return off if np.isfinite(off) else 0.0


def _check_metric(lf: LightField, what: str) -> None:
    if not (np.isfinite(lf.baseline) and lf.baseline > 0):
        raise LiftDataError(f"{what} needs the light field's baseline (metres), got {lf.baseline!r}")
    if not (np.isfinite(lf.focal) and lf.focal > 0):
        raise LiftDataError(f"{what} needs a positive focal length K[0, 0], got {lf.focal!r}")


def sensor_disparity(lf: LightField, min_valid_share: float = 0.0) -> DisparityResult:
    """Image-space disparity from the light field's depth map: d = f·b / Z − offset.

    Args:
        lf: light field with `depth` (H, W) metres (0 or NaN = missing) and a finite baseline.
        min_valid_share: raise when fewer pixels than this share have a usable depth.

    Returns:
        DisparityResult: NaN disparity and confidence 0 where depth is missing, non-finite or
        non-positive; confidence 1 elsewhere. ``info["valid_share"]`` reports the usable share.

    Raises:
        LiftDataError: no depth map, no baseline, or (almost) no valid depth pixel.
    """
    if lf.depth is None:
        raise LiftDataError("the 'sensor' prior needs a depth map, but this light field has none "
                            f"(source: {lf.meta.get('path', 'in memory')})")
    _check_metric(lf, "the 'sensor' prior")
    Z = np.asarray(lf.depth, dtype=np.float64)
    ok = np.isfinite(Z) & (Z > 0)
    share = float(ok.mean())
    if not ok.any() or share < min_valid_share:
        raise LiftDataError(f"the depth map has {ok.sum()} valid pixels ({100 * share:.1f} %): every value is "
                            f"zero, negative or NaN (source: {lf.meta.get('path', 'in memory')})")
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(ok, lf.focal * lf.baseline / Z - disparity_offset(lf), np.nan)
    return DisparityResult(d.astype(np.float32), ok.astype(np.float32),
                           {"method": "sensor", "valid_share": share, "relative": False})


# --- Depth Anything --------------------------------------------------------------------------------
@dataclass
class DepthAnythingConfig(ConfigNode):
    """Where the model is and how it is run.

    Attributes:
        model_path: a local folder saved with `save_pretrained` (transformers backend), a model id in
            the local Hugging Face cache, or a `.onnx` file (onnx backend). Required.
        backend: "transformers", "onnx", or "auto" (onnx for a path ending in .onnx or a folder holding
            model.onnx, else transformers).
        input_size: shorter side fed to the network (Depth Anything uses 518); sides are rounded to
            a multiple of the patch size. Ignored for ONNX models with a fixed input size.
        device: "auto" (CUDA when present), "cpu" or "cuda".
    """

    model_path: str | Path | None = None
    backend: str = "auto"
    input_size: int = 518
    device: str = "auto"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)


def _resolve_backend(cfg: DepthAnythingConfig) -> tuple[str, Path | str]:
    if cfg.model_path is None:
        raise LiftDataError("the 'depth-anything' prior needs a model path (DepthAnythingConfig.model_path / "
                            "--model-path): a save_pretrained folder, a cached model id, or a .onnx file")
    p = Path(cfg.model_path)
    backend = cfg.backend
    if backend not in ("auto", "transformers", "onnx"):
        raise LiftDataError(f"DepthAnythingConfig.backend must be 'auto', 'transformers' or 'onnx', got {backend!r}")
    if backend == "auto":
        backend = "onnx" if (p.suffix == ".onnx" or (p.is_dir() and (p / "model.onnx").is_file())) else "transformers"
    if backend == "onnx":
        onnx_file = p / "model.onnx" if p.is_dir() else p
        if not onnx_file.is_file():
            raise LiftDataError("ONNX model file is missing", onnx_file)
        return backend, onnx_file
    if p.exists() and not (p.is_dir() and (p / "config.json").is_file()):
        raise LiftDataError("not a transformers model folder (config.json missing)", p)
    return backend, (p if p.exists() else str(cfg.model_path))


def _device(name: str):
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise LiftDataError("device 'cuda' requested but CUDA is not available")
    return torch.device(name)


def load_depth_anything(cfg: DepthAnythingConfig):
    """Load (and cache on the config) the model: a torch module or an onnxruntime session.

    Raises:
        LiftDataError: missing files, or a model id that is not in the local cache.
    """
    backend, where = _resolve_backend(cfg)
    key = (backend, str(where))
    if key in cfg._cache:
        return cfg._cache[key]
    if backend == "onnx":
        import onnxruntime as ort

        providers = ["CPUExecutionProvider"]
        if "CUDAExecutionProvider" in ort.get_available_providers() and cfg.device != "cpu":
            providers.insert(0, "CUDAExecutionProvider")
        try:
            model = ort.InferenceSession(str(where), providers=providers)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise LiftDataError(f"onnxruntime cannot load the model ({exc})", where) from None
    else:
        from transformers import AutoModelForDepthEstimation

        try:
            model = AutoModelForDepthEstimation.from_pretrained(str(where), local_files_only=True)
        except OSError as exc:
            raise LiftDataError(f"cannot load a Depth Anything model offline (weights are never downloaded; "
                                f"pass a local folder or a cached model id): {exc}", where) from None
        model = model.to(_device(cfg.device)).eval()
    cfg._cache[key] = (backend, model)
    return backend, model


def _patch_size(model) -> int:
    cfg = getattr(model, "config", None)
    bb = getattr(cfg, "backbone_config", None)
    return int(getattr(bb, "patch_size", None) or getattr(cfg, "patch_size", 14) or 14)


def preprocess(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W, 3) [0, 1] image → (1, 3, height, width) float32, bicubic resize and ImageNet normalisation."""
    import cv2

    x = cv2.resize(np.asarray(image, np.float32), (width, height), interpolation=cv2.INTER_CUBIC)
    x = (np.clip(x, 0, 1) - _MEAN) / _STD
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)


def network_size(H: int, W: int, input_size: int, multiple: int) -> tuple[int, int]:
    """Keep the aspect ratio, shorter side ≈ input_size, both sides multiples of `multiple`."""
    scale = input_size / min(H, W)
    h = max(multiple, int(round(H * scale / multiple)) * multiple)
    w = max(multiple, int(round(W * scale / multiple)) * multiple)
    return h, w


def run_depth_anything(image: np.ndarray, cfg: DepthAnythingConfig) -> np.ndarray:
    """Relative disparity (affine-invariant inverse depth) of one image.

    Args:
        image: (H, W, 3) float32 RGB in [0, 1].
        cfg: model location and backend.

    Returns:
        (H, W) float32 network output resized (bilinear) to the image size.
    """
    import cv2

    H, W = image.shape[:2]
    backend, model = load_depth_anything(cfg)
    if backend == "onnx":
        inp = model.get_inputs()[0]
        shp = inp.shape
        if len(shp) == 4 and isinstance(shp[2], int) and isinstance(shp[3], int):
            h, w = shp[2], shp[3]
        else:
            h, w = network_size(H, W, cfg.input_size, 14)
        out = model.run(None, {inp.name: preprocess(image, h, w)})[0]
    else:
        import torch

        h, w = network_size(H, W, cfg.input_size, _patch_size(model))
        dev = next(model.parameters()).device
        with torch.no_grad():
            out = model(pixel_values=torch.from_numpy(preprocess(image, h, w)).to(dev)).predicted_depth
        out = out.float().cpu().numpy()
    out = np.asarray(out, np.float32).reshape(out.shape[-2:])
    return cv2.resize(out, (W, H), interpolation=cv2.INTER_LINEAR)


def depth_anything_disparity(lf: LightField, config: DepthAnythingConfig | None = None) -> DisparityResult:
    """Depth Anything on the centre view, as a relative disparity map (needs the affine fit).

    Returns:
        DisparityResult with the network's relative disparity, confidence 1 where finite;
        ``info["relative"] = True`` says its scale and shift are unknown.
    """
    cfg = config or DepthAnythingConfig()
    t0 = time.perf_counter()
    d = run_depth_anything(lf.centre_view(), cfg)
    ok = np.isfinite(d)
    return DisparityResult(np.where(ok, d, np.nan), ok.astype(np.float32),
                           {"method": "depth-anything", "relative": True, "model_path": str(cfg.model_path),
                            "seconds": time.perf_counter() - t0})


def export_depth_anything_onnx(model_dir: str | Path, onnx_path: str | Path, height: int, width: int,
                               opset: int = 18) -> Path:
    """Export a saved transformers Depth Anything model to ONNX with a fixed input size.

    Args:
        model_dir: folder written by `save_pretrained`.
        onnx_path: output file.
        height, width: network input size (multiples of the patch size).

    Returns:
        The ONNX file path (input "pixel_values" (1, 3, height, width), output "predicted_depth").
    """
    import torch
    from transformers import AutoModelForDepthEstimation

    model = AutoModelForDepthEstimation.from_pretrained(str(model_dir), local_files_only=True).eval()

    class _Wrapped(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, pixel_values):
            return self.m(pixel_values=pixel_values).predicted_depth

    onnx_path = Path(onnx_path)
    onnx_path.parent.mkdir(parents=True, exist_ok=True)
    x = torch.zeros(1, 3, height, width)
    import warnings

    with warnings.catch_warnings():
        # The tracer warns that shape arithmetic becomes constant: intended, the input size is fixed.
        warnings.simplefilter("ignore")
        torch.onnx.export(_Wrapped(model), (x,), str(onnx_path), input_names=["pixel_values"],
                          output_names=["predicted_depth"], opset_version=opset, dynamo=False)
    return onnx_path


def dense_prior(lf: LightField, prior: str = "plane-sweep", plane_sweep=None,
                depth_anything: DepthAnythingConfig | None = None) -> DisparityResult:
    """D_d by name: "plane-sweep" (default, weight-free), "sensor" or "depth-anything".

    Args:
        lf: the light field.
        prior: which prior.
        plane_sweep: optional PlaneSweepConfig.
        depth_anything: DepthAnythingConfig (required for "depth-anything").
    """
    if prior == "plane-sweep":
        from .plane_sweep import dense_disparity

        return dense_disparity(lf, plane_sweep)
    if prior == "sensor":
        return sensor_disparity(lf)
    if prior == "depth-anything":
        return depth_anything_disparity(lf, depth_anything)
    raise LiftDataError(f"unknown dense prior {prior!r}; choose one of {', '.join(PRIORS)}")
