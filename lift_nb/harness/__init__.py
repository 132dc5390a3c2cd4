"""Tracking methods behind one command: the registry, the Frame/Method interface and the run loop.

    from lift_nb.harness import track_sequence, available_methods
    track_sequence("data/synthetic/box_diffuse_slide", "runs/icp", method="icp", depth_source="gt")
"""

from .base import Frame, Method, Option
from .registry import (METHOD_PROVIDERS, available_methods, default_method, get_method, make_method,
                       register_method)
from .run import RunResult, track_sequence

__all__ = ["Frame", "Method", "Option", "METHOD_PROVIDERS", "available_methods", "default_method", "get_method",
           "make_method", "register_method", "RunResult", "track_sequence"]
