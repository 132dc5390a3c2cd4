"""Stage timing (lift_nb.timing): exclusive times add up, nesting, counters, nothing without a clock."""

import time

import pytest

from lift_nb.timing import StageClock, count, stage, timed


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_nested_stages_are_exclusive_and_add_up_to_the_total():
    with StageClock() as clock:
        with stage("outer"):
            _spin(0.02)
            with stage("inner"):
                _spin(0.03)
        with stage("inner"):
            _spin(0.01)
    rep = clock.report()
    assert clock.calls == {"outer": 1, "inner": 2}
    assert rep["seconds"]["inner"] == pytest.approx(0.04, abs=0.015)
    assert rep["seconds"]["outer"] == pytest.approx(0.02, abs=0.015)  # not the inner 0.03 again
    assert rep["seconds"]["total"] == pytest.approx(rep["seconds"]["inner"] + rep["seconds"]["outer"])
    assert set(rep["cpu_seconds"]) == set(rep["seconds"])


def test_the_decorator_and_counters_record_on_the_active_clock_only():
    @timed("work")
    def work():
        count("items", 3)
        return 7

    assert work() == 7  # no clock: runs, records nothing
    with StageClock() as clock:
        assert work() == 7
        count("items", 2)
    assert clock.calls == {"work": 1}
    assert clock.counters == {"items": 5.0, "items@work": 3.0}
    with StageClock() as outer:
        with StageClock() as inner:
            work()
        work()
    assert inner.calls == {"work": 1} and outer.calls == {"work": 1}  # the innermost clock is the active one
