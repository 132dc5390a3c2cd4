"""benchmarks/hostile_inputs.py: the sweep's cases are many and distinct, its verdicts say what came
back, and a few real cases run end to end (the full sweep is a benchmark: reports/hostile_inputs.md)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sweep():
    spec = importlib.util.spec_from_file_location("hostile_inputs", ROOT / "benchmarks" / "hostile_inputs.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["hostile_inputs"] = mod  # dataclasses look the module up by name
    spec.loader.exec_module(mod)
    return mod


def test_at_least_150_distinct_cases(sweep):
    ids = [c.id for c in sweep.cases()]
    assert len(ids) >= 150 and len(set(ids)) == len(ids)
    assert {c.expect for c in sweep.cases()} == {"refuse", "accept"}


@pytest.mark.parametrize("expect, rc, err, outcome", [
    ("refuse", 2, "lift info: error: seq/metadata.json: not JSON\n", "clean error"),
    ("refuse", 0, "", "silently wrong"),
    ("refuse", 1, "Traceback (most recent call last):\n  ...\nValueError: x\n", "traceback"),
    ("refuse", 2, "lift info: error: a\nlift info: error: b\n", "other"),
    ("accept", 2, "lift info: error: seq: refused\n", "refused a valid input"),
    ("accept", 0, "", "accepted"),
])
def test_verdicts(sweep, tmp_path, expect, rc, err, outcome):
    case = sweep.Case("x", "cat", None, "info", expect)
    assert sweep.classify(case, rc, "", err, tmp_path, None)[0] == outcome


def test_a_few_cases_end_to_end(sweep, tmp_path):
    out = tmp_path / "report.md"
    sweep.main(["--only", "metadata-not-json", "view-rgba", "mask-empty-in-frame-0", "--scratch", str(tmp_path / "s"),
                "--out", str(out), "--workers", "1"])
    text = out.read_text()
    assert "**3 cases:** 1 accepted, 2 clean error." in text
    assert "| view-rgba | views | track | accept | accepted |" in text
