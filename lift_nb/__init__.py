"""lift_nb — a Jupyter-first workbench for light-field 6DoF tracking of previously unobserved objects.

Conventions (axes, units, pose direction, disparity sign): docs/conventions.md.
"""

from __future__ import annotations

from .errors import LiftDataError
from .lightfield import LightField

__version__ = "0.1.0"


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
