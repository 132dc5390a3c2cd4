"""lift_nb — a Jupyter-first workbench for light-field 6DoF tracking of previously unobserved objects.

Conventions (axes, units, pose direction, disparity sign): docs/conventions.md.
"""

from __future__ import annotations

import os as _os

# Open3D, imported inside a Jupyter kernel, prints "Enabling Open3D WebVisualizer" and starts its
# WebRTC machinery, which lift_nb never uses (its 3D views are its own); a user who wants it sets
# OPEN3D_DISABLE_WEB_VISUALIZER=false before importing lift_nb.
_os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")

from typing import TYPE_CHECKING

from .errors import LiftDataError

if TYPE_CHECKING:
    from .lightfield import LightField

__version__ = "0.1.0"


def __getattr__(name: str):
    # `import lift_nb` stays light (no numpy): the `lift` command handles Ctrl-C from its first
    # line on, and a notebook's first import is quick
    if name == "LightField":
        from .lightfield import LightField

        return LightField
    raise AttributeError(f"module 'lift_nb' has no attribute {name!r}")


def load_lightfield(path, frame: int = 0, depth_source: str = "sensor") -> LightField:
    """One LightField from any supported input: frame `frame` of a LiFT sequence, an HCI scene, or a
    NAME_RR_CC.png folder (for the latter two `frame` must be 0)."""
    from .io import LiftSequence, open_any

    obj = open_any(path, depth_source=depth_source)
    if isinstance(obj, LiftSequence):
        return obj[frame]
    if frame != 0:
        raise LiftDataError(f"a single light field has only frame 0, asked for {frame}", path)
    return obj


__all__ = ["LiftDataError", "LightField", "load_lightfield", "__version__"]
