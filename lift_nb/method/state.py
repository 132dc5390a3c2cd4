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

STATE_VERSION = 2  # 2: TrackerState.model_losses


def _without_open3d(model: FrameModel) -> FrameModel:
    """The frame model without the Open3D objects of its ICP cache (they do not pickle)."""
    return replace(model, cache={k: v for k, v in model.cache.items() if k != "icp"})


def dumps(state) -> bytes:
    """The TrackerState (lift_nb.method.tracker) as bytes."""
    prev, masks = _without_open3d(state.prev), state.prev.lf.masks
    prev.lf = None  # the subview images come back from the sequence (loads); the masks the tracker used do not
    packed = None if masks is None else (masks.shape, np.packbits(masks.astype(bool).reshape(-1)))
    kfs = [replace(kf, model=_without_open3d(kf.model)) for kf in state.keyframes]  # their lf is a one-view stub
    payload = {"version": STATE_VERSION, "state": replace(state, keyframes=kfs, prev=prev), "prev_masks": packed}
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
    state, lf, masks = payload["state"], last_frame, last_frame.masks
    if payload["prev_masks"] is not None:
        shape, bits = payload["prev_masks"]
        if tuple(shape) != tuple(lf.images.shape[:4]):
            raise LiftDataError(f"the saved tracker state is of frames {tuple(shape)}, the sequence's are "
                                f"{tuple(lf.images.shape[:4])}")
        masks = np.unpackbits(bits, count=int(np.prod(shape))).astype(bool).reshape(shape)
    state.prev.lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
    return state


__all__ = ["STATE_VERSION", "dumps", "loads"]
