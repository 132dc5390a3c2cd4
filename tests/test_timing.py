"""Stage timing (lift_nb.timing): exclusive times add up, nesting, counters, nothing without a clock.

The clock reads time through the module's `time`; the tests give it a fake one that advances only when
told to, so every number is exact (no wall-clock bound)."""

import types

import pytest

import lift_nb.timing as timing
from lift_nb.timing import StageClock, count, stage, timed


@pytest.fixture
def fake_time(monkeypatch):
    now = {"wall": 100.0, "cpu": 10.0}

    def spend(wall: float, cpu: float | None = None) -> None:
        now["wall"] += wall
        now["cpu"] += wall if cpu is None else cpu

    monkeypatch.setattr(timing, "time", types.SimpleNamespace(perf_counter=lambda: now["wall"],
                                                              process_time=lambda: now["cpu"]))
    return spend


def test_nested_stages_are_exclusive_and_add_up_to_the_total(fake_time):
    with StageClock() as clock:
        with stage("outer"):
            fake_time(0.02)
            with stage("inner"):
                fake_time(0.03, cpu=0.06)  # two threads busy
        with stage("inner"):
            fake_time(0.01)
    rep = clock.report()
    assert clock.calls == {"outer": 1, "inner": 2}
    assert rep["seconds"]["inner"] == pytest.approx(0.04) and rep["cpu_seconds"]["inner"] == pytest.approx(0.07)
    assert rep["seconds"]["outer"] == pytest.approx(0.02)  # not the inner 0.03 again
    assert rep["cpu_seconds"]["outer"] == pytest.approx(0.02)
    assert rep["seconds"]["total"] == pytest.approx(0.06) and rep["cpu_seconds"]["total"] == pytest.approx(0.09)


def test_the_decorator_and_counters_record_on_the_active_clock_only(fake_time):
    @timed("work")
    def work():
        count("items", 3)
        fake_time(0.5)
        return 7

    assert work() == 7  # no clock: runs, records nothing
    with StageClock() as clock:
        assert work() == 7
        count("items", 2)
    assert clock.calls == {"work": 1} and clock.seconds == {"work": pytest.approx(0.5)}
    assert clock.counters == {"items": 5.0, "items@work": 3.0}
    with StageClock() as outer:
        with StageClock() as inner:
            work()
        work()
    assert inner.calls == {"work": 1} and outer.calls == {"work": 1}  # the innermost clock is the active one
