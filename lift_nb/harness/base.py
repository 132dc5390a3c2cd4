"""What a tracking method sees (a Frame) and what it must implement (Method).

A method is a small stateful object: ``init(frame0, pose0)`` once, then ``step(frame) -> (pose,
info)`` for every later frame, where poses are obj_to_cam (4, 4), metres, centre camera
(docs/conventions.md) and ``info`` is a JSON-able dict logged per frame. Frames load lazily: the
peers only touch the centre view, depth and mask; a light-field method calls ``frame.lightfield()``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..errors import LiftDataError
from ..lightfield import LightField


@dataclass
class Frame:
    """One frame of a sequence, as the run loop hands it to a method.

    Attributes:
        index: frame position in the sequence.
        rgb: (H, W, 3) float32 centre view in [0, 1].
        depth: (H, W) float32 centre-view depth in metres (0 = missing) from the chosen source, or None.
        mask: (H, W) bool object mask of the centre view, or None.
        K: (3, 3) intrinsics.
        depth_source: "sensor" (depth/) or "gt" (depth_gt/).
    """

    index: int
    rgb: np.ndarray
    depth: np.ndarray | None
    mask: np.ndarray | None
    K: np.ndarray
    depth_source: str = "sensor"
    _sequence: Any = field(default=None, repr=False)
    _lf: LightField | None = field(default=None, repr=False)
    # wall and CPU seconds spent reading (and, on a perturbed copy, perturbing) the light field on
    # first use: input, not tracking, so the run loop books them as the frame's load time
    lazy_load_s: float = field(default=0.0, repr=False)
    lazy_load_cpu_s: float = field(default=0.0, repr=False)

    @property
    def size(self) -> tuple[int, int]:
        """(W, H)."""
        return self.rgb.shape[1], self.rgb.shape[0]

    def lightfield(self) -> LightField:
        """The frame's full light field (all subviews, masks, and the chosen depth), loaded on first use."""
        if self._lf is None:
            if self._sequence is None:
                raise LiftDataError("this frame was built without its sequence: no light field to load")
            t0, c0 = time.perf_counter(), time.process_time()
            lf = self._sequence.load(self.index, depth=False)  # the depth is the frame's own (source, if read)
            self.lazy_load_s += time.perf_counter() - t0
            self.lazy_load_cpu_s += time.process_time() - c0
            self._lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=lf.masks, depth=self.depth,
                                  meta={**lf.meta, "depth_source": self.depth_source})
        return self._lf

    @staticmethod
    def from_sequence(seq, i: int, depth_source: str = "sensor", with_depth: bool = True) -> "Frame":
        """Read frame i of a LiftSequence: centre view, centre mask (if any, checked by the sequence:
        size, empty, all foreground, inverted) and, with_depth, the chosen depth map (checked too;
        without, no depth PNG is opened and `depth` is None)."""
        i = seq._check_index(i)
        k = seq.centre_index
        rgb = seq.read_view(i, k)
        mask = seq.read_mask(i, k)
        depth = seq.read_depth(i, depth_source) if with_depth else None
        return Frame(i, rgb, depth, mask, seq.K, depth_source, seq)


@dataclass(frozen=True)
class Option:
    """A command-line option of a method: argparse flags and keyword arguments."""

    flags: tuple[str, ...]
    kwargs: dict


class Method:
    """Base class of a tracking method (see the module docstring).

    Subclasses set ``name`` and ``help``, optionally ``config_class`` (a ConfigNode dataclass: every
    field, nested ones by dotted path, is an option) and ``options`` (command-line shortcuts), and
    implement ``init`` and ``step``. ``resume`` restarts a method from a logged pose; the default
    re-runs ``init`` on the previous frame and restores the constant-velocity state from the logged
    motion. A method whose info dicts carry ``"state"`` (see ``state_dict``) gets it back in ``resume``.
    """

    name: ClassVar[str] = ""
    help: ClassVar[str] = ""
    config_class: ClassVar[type | None] = None
    options: ClassVar[tuple[Option, ...]] = ()
    needs: ClassVar[tuple[str, ...]] = ("rgb", "depth", "mask")  # what init/step read from a Frame

    def __init__(self, config: Any = None):
        if config is None and self.config_class is not None:
            config = self.config_class()
        self.config = config

    # --- construction from options ---------------------------------------------------------------
    @classmethod
    def from_options(cls, options: dict | None = None) -> "Method":
        """Build from {dotted path: value} overrides of the config (strings are parsed by type;
        an unknown path raises LiftDataError naming the closest ones)."""
        options = dict(options or {})
        if cls.config_class is None:
            if options:
                raise LiftDataError(f"method {cls.name!r} takes no options, got {sorted(options)}")
            return cls()
        try:
            return cls(cls.config_class().with_overrides(options))
        except LiftDataError as exc:
            raise LiftDataError(f"method {cls.name!r}: {exc}") from None

    @classmethod
    def knows(cls, path: str) -> bool:
        """Whether `path` is an option of this method (used to route a bench's --set to its methods)."""
        from ..config import all_paths

        return cls.config_class is not None and path in all_paths(cls.config_class())

    @classmethod
    def options_from_args(cls, args: argparse.Namespace) -> dict:
        """The method's options out of parsed command-line shortcuts (those that were given)."""
        out = {}
        for opt in cls.options:
            dest = opt.kwargs.get("dest") or opt.flags[0].lstrip("-").replace("-", "_")
            value = getattr(args, dest, None)
            if value is not None:
                out[dest] = value
        return out

    def reads_depth(self) -> bool:
        """Whether init/step read the frames' depth maps: the run loop opens depth PNGs only then
        (so a broken depth file cannot stop a method that never looks at it). True when "depth" is
        in `needs`; a method whose settings decide it overrides this."""
        return "depth" in self.needs

    def describe(self) -> dict:
        """JSON-able settings recorded in run.json (a resumed run must match them)."""
        return {"method": self.name, "config": self.config.to_dict() if hasattr(self.config, "to_dict") else None}

    # --- tracking ------------------------------------------------------------------------------------
    def init(self, frame: Frame, pose0: np.ndarray) -> dict:
        """Start on frame 0 at pose0 (4, 4) obj_to_cam; returns an info dict."""
        raise NotImplementedError

    def step(self, frame: Frame) -> tuple[np.ndarray, dict]:
        """Track into the next frame: (obj_to_cam (4, 4), info)."""
        raise NotImplementedError

    # Whether init(frame, None) works: the method then defines the object frame from frame 0 and
    # returns that pose as info["init_pose"] (obj_to_cam, 16 numbers).
    defines_object_frame = False

    def state_dict(self) -> dict:
        """Small JSON-able state a resumed run needs besides the pose (logged as info["state"])."""
        return {}

    def checkpoint(self) -> bytes | None:
        """The method's whole state after its last frame, as bytes the run loop saves beside the log,
        or None (the default: a resume then restarts from the logged pose, ``resume``). A method
        that returns bytes must continue after ``restore`` exactly as it would have without the
        interruption."""
        return None

    def restore(self, frame: Frame, blob: bytes) -> None:
        """Continue after `frame` from the bytes ``checkpoint`` returned after it."""
        raise NotImplementedError(f"method {self.name!r} saves no state")

    def resume(self, frame: Frame, pose: np.ndarray, last_rel: np.ndarray | None, state: dict | None = None) -> None:
        """Continue after `frame`, whose logged pose is `pose`, logged motion into it `last_rel`, and
        logged info["state"] `state`."""
        self.init(frame, pose)
        if last_rel is not None:
            self.set_velocity(np.asarray(last_rel, dtype=np.float64))

    def set_velocity(self, rel: np.ndarray) -> None:
        """Restore the constant-velocity state (the last frame-to-frame motion in the camera frame)."""
        if hasattr(self, "last_rel"):
            self.last_rel = rel
