"""Stage timing: wall and CPU seconds per named stage of a frame, recorded where the stage runs.

    clock = StageClock()
    with clock:                          # the active clock of this thread
        with stage("points"):            # or @timed("points") on a function
            ...
    clock.seconds, clock.cpu_seconds     # {"points": ...}, exclusive of nested stages

Times are *exclusive*: a stage nested in another is not counted again in its parent, so the
stages of a frame add up to the frame's total. CPU is process time (all threads). Without an active
clock `stage` costs two counter reads and records nothing, so the pipeline's functions can be timed
wherever they are called from (the tracker, ``lift splat``, a notebook, benchmarks/frame_cost.py).
"""

from __future__ import annotations

import functools
import threading
import time
from contextlib import contextmanager

_active = threading.local()


class StageClock:
    """Exclusive wall / CPU seconds and call counts per stage name (see the module docstring)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.cpu_seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.counters: dict[str, float] = {}  # e.g. the rasterizer's calls, pixels, Gaussians (count())
        self._stack: list[list] = []  # per open stage: [name, its children's wall, their cpu]
        self._outer = None

    def __enter__(self) -> "StageClock":
        self._outer = getattr(_active, "clock", None)
        _active.clock = self
        return self

    def __exit__(self, *exc) -> None:
        _active.clock = self._outer

    def add(self, name: str, wall: float, cpu: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + wall
        self.cpu_seconds[name] = self.cpu_seconds.get(name, 0.0) + cpu
        self.calls[name] = self.calls.get(name, 0) + 1

    def report(self) -> dict:
        """{"seconds", "cpu_seconds" (with "total", the sum of the stages), "counters"} (JSON-plain)."""
        wall = {k: float(v) for k, v in self.seconds.items()}
        cpu = {k: float(v) for k, v in self.cpu_seconds.items()}
        wall["total"], cpu["total"] = float(sum(self.seconds.values())), float(sum(self.cpu_seconds.values()))
        return {"seconds": wall, "cpu_seconds": cpu, "counters": {k: float(v) for k, v in self.counters.items()}}


def count(name: str, value: float = 1.0) -> None:
    """Add `value` to counter `name` of the active clock, and to ``name@stage`` for the innermost
    open stage (nothing without a clock)."""
    clock = active_clock()
    if clock is not None:
        clock.counters[name] = clock.counters.get(name, 0.0) + value
        if clock._stack:
            key = f"{name}@{clock._stack[-1][0]}"
            clock.counters[key] = clock.counters.get(key, 0.0) + value


def active_clock() -> StageClock | None:
    """The clock of this thread's innermost ``with StageClock()``, or None."""
    return getattr(_active, "clock", None)


@contextmanager
def stage(name: str):
    """Time the block as stage `name` on the active clock (nothing without one)."""
    clock = active_clock()
    if clock is None:
        yield
        return
    t0, c0 = time.perf_counter(), time.process_time()
    clock._stack.append([name, 0.0, 0.0])
    try:
        yield
    finally:
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        _, child_wall, child_cpu = clock._stack.pop()
        clock.add(name, wall - child_wall, cpu - child_cpu)
        if clock._stack:  # the parent does not count this stage's time again
            clock._stack[-1][1] += wall
            clock._stack[-1][2] += cpu


def timed(name: str):
    """Decorator: every call of the function is timed as stage `name`."""

    def wrap(fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            with stage(name):
                return fn(*args, **kwargs)

        return inner

    return wrap


__all__ = ["StageClock", "active_clock", "count", "stage", "timed"]
