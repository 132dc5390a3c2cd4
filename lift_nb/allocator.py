"""Large arrays without page faults: glibc's allocator told to keep freed memory for reuse.

glibc serves an allocation above its mmap threshold (it adapts, but never beyond 32 MB) with fresh
pages from the kernel and hands them back on free, so every light-field-sized temporary — 81 views
of 320×240×3 float32 are 75 MB, and a frame makes several — is page-faulted in again on every
frame. With the threshold raised to 1 GiB and trimming off, freed blocks stay in the process's heap
and the next frame's arrays reuse them. Nothing computed changes (the same bytes, tested); the
process keeps its peak heap instead of returning it. Measured: lift_nb/method/design.md#allocator.

Linux with glibc only; elsewhere, or with ``LIFT_MALLOC=default`` in the environment, nothing is
changed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
MMAP_THRESHOLD = 1 << 30  # blocks below 1 GiB come from the heap (a whole light field is ~75 MB)
TRIM_THRESHOLD = 2**31 - 1  # the heap is never trimmed: freed blocks wait for the next frame
_done: bool | None = None


def keep_freed_memory() -> bool:
    """Tell glibc to serve large arrays from the heap and keep freed ones there (once per process).

    Returns:
        True when the allocator was (or had already been) set, False where it cannot be (not glibc,
        or ``LIFT_MALLOC=default``).
    """
    global _done
    if _done is not None:
        return _done
    _done = False
    if os.environ.get("LIFT_MALLOC", "").strip().lower() == "default":
        return _done
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (macOS, musl): nothing to tune
        return _done
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # mallopt returns 1 on success; both must hold, or freed blocks would still be trimmed away
    _done = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _done


__all__ = ["keep_freed_memory", "MMAP_THRESHOLD", "TRIM_THRESHOLD"]
