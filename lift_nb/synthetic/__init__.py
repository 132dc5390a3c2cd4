"""Synthetic light-field sequences with ground truth (see generate.py and suite.py).

CPU ray casting with Open3D, shading written for this package (textured diffuse albedo, GGX
highlights and clear coats that change across the subviews, reflections, soft shadows, ambient
occlusion, edge supersampling), and a simulated active-stereo depth sensor for `depth/`.

Heavy imports (open3d, numba, cv2) happen inside the functions that need them.
"""

from __future__ import annotations

from .generate import PRESETS, SequenceSpec, generate_sequence, parse_scene, scene_names
from .suite import SUITE, generate_suite

__all__ = ["PRESETS", "SUITE", "SequenceSpec", "generate_sequence", "generate_suite", "parse_scene", "scene_names"]
