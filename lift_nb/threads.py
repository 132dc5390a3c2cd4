"""How many worker threads the numba kernels use (the rasterizer's and the disparity stage's)."""

from __future__ import annotations

import os


def usable_cores(env_var: str | None = None) -> int:
    """$`env_var` when set (at least 1), else the cores this process may run on."""
    env = os.environ.get(env_var) if env_var else None
    if env:
        return max(1, int(env))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


__all__ = ["usable_cores"]
