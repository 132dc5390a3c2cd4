"""Synthetic light-field sequences with ground truth (see generate.py and suite.py).

CPU ray casting with Open3D, shading written for this package (textured diffuse albedo, GGX
highlights and clear coats that change across the subviews, reflections, soft shadows, ambient
occlusion, edge supersampling), and a simulated active-stereo depth sensor for `depth/`.

The public names load their modules on first use (numba, open3d and cv2 stay unloaded until a
sequence is actually generated).
"""

from __future__ import annotations

import importlib

_NAMES = {"PRESETS": "generate", "SequenceSpec": "generate", "generate_sequence": "generate",
          "parse_scene": "generate", "scene_names": "generate", "SUITE": "suite", "generate_suite": "suite"}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
