"""The tracker's state as bytes, and back: what a resumed run needs to continue exactly as an
uninterrupted one (keyframes with their clouds, Gaussians and views, the model, the pose graph's
poses, the motion prior, the last tracked frame).

What is left out is what can be had again bit for bit: the last frame's subview images (the run loop
reloads that frame from the sequence; its masks are kept, packed, since a computed segmentation
cannot be read back) and the downsampled clouds of the ICP caches (Open3D objects, rebuilt from the
same points by the same deterministic calls). The format is a pickle of plain numpy / torch objects,
versioned; it is a run folder's private file, read only by the lift_nb that wrote it.
"""

from __future__ import annotations

import io
import pickle
from dataclasses import replace

import numpy as np

from ..errors import LiftDataError
from ..lightfield import LightField
from .pipeline import FrameModel

STATE_VERSION = 1


def _portable(model: FrameModel, keep_masks: bool) -> FrameModel:
    """The frame model without its images and without Open3D caches (masks packed when kept)."""
    cache = {k: v for k, v in model.cache.items() if k != "icp"}
    masks = None
    if keep_masks and model.lf is not None and model.lf.masks is not None:
        masks = (model.lf.masks.shape, np.packbits(model.lf.masks.astype(bool).reshape(-1)))
    out = replace(model, lf=None, cache=cache)
    out.info = {"_packed_masks": masks} if keep_masks else {}
    return out


def dumps(state) -> bytes:
    """The TrackerState (lift_nb.method.tracker) as bytes."""
    kfs = [replace(kf, model=_portable(kf.model, keep_masks=False)) for kf in state.keyframes]
    keyframe_lfs = [kf.model.lf for kf in state.keyframes]  # each keyframe's one-view stub (K, rig, meta)
    payload = {"version": STATE_VERSION, "state": replace(state, keyframes=kfs,
                                                          prev=_portable(state.prev, keep_masks=True)),
               "keyframe_lfs": [(lf.images, lf.K, lf.baseline, lf.poses, lf.meta) for lf in keyframe_lfs]}
    buf = io.BytesIO()
    pickle.dump(payload, buf, protocol=pickle.HIGHEST_PROTOCOL)
    return buf.getvalue()


def loads(blob: bytes, last_frame: LightField):
    """A TrackerState from :func:`dumps`, its last frame's light field re-attached.

    Args:
        blob: the bytes.
        last_frame: the light field of the state's last tracked frame, as the sequence holds it (its
            images; the masks the tracker used are restored from the state).

    Raises:
        LiftDataError: bytes of another format or version, or a light field of another size.
    """
    try:
        payload = pickle.loads(blob)
    except Exception as exc:  # noqa: BLE001 (any unpickling failure means the same: not our state)
        raise LiftDataError(f"the saved tracker state cannot be read ({type(exc).__name__}: {exc})") from None
    if not isinstance(payload, dict) or payload.get("version") != STATE_VERSION:
        raise LiftDataError(f"the saved tracker state is not version {STATE_VERSION} of lift_nb's format")
    state = payload["state"]
    for kf, (images, K, baseline, poses, meta) in zip(state.keyframes, payload["keyframe_lfs"]):
        kf.model.lf = LightField(images, K, baseline, poses, meta=meta)
    packed = state.prev.info.pop("_packed_masks", None)
    masks = last_frame.masks
    if packed is not None:
        shape, bits = packed
        if tuple(shape) != tuple(last_frame.images.shape[:4]):
            raise LiftDataError(f"the saved tracker state is of frames {tuple(shape)}, the sequence's are "
                                f"{tuple(last_frame.images.shape[:4])}")
        masks = np.unpackbits(bits, count=int(np.prod(shape))).astype(bool).reshape(shape)
    lf = last_frame
    state.prev.lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
    return state


__all__ = ["STATE_VERSION", "dumps", "loads"]
