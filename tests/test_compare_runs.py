"""benchmarks/compare_runs.py: run folders side by side, numbers taken from the runs as they are."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lift_nb.testing import load_benchmark

def _module():
    return load_benchmark("compare_runs")


def _run(folder: Path, add: float, cpu: list[float], keyframes: list[bool]) -> None:
    folder.mkdir(parents=True)
    n = len(cpu) + 1
    (folder / "metrics.json").write_text(json.dumps({"ADD_AUC": add, "per_frame": {"t_abs_m": [0.001] * n,
                                                                                    "R_abs_deg": [0.5] * n}}))
    rows = [{"frame": 0, "step_cpu_s": 99.0, "info": {"keyframe": True}}]  # frame 0 is left out
    rows += [{"frame": i + 1, "step_cpu_s": c, "info": {"keyframe": k}} for i, (c, k) in enumerate(zip(cpu, keyframes))]
    (folder / "frames.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")


def test_the_table_takes_each_runs_numbers_and_means_over_common_sequences(tmp_path):
    _run(tmp_path / "a" / "s1", 0.9, [1.0, 3.0], [False, True])
    _run(tmp_path / "a" / "s2", 0.7, [2.0], [False])
    _run(tmp_path / "b" / "s1", 0.8, [4.0, 6.0], [True, True])  # b has no s2: the mean is over s1 only
    out = tmp_path / "r.md"
    assert _module().main(["--out", str(out), f"a={tmp_path / 'a'}", f"b={tmp_path / 'b'}"]) == 0
    text = out.read_text()
    assert "| s1 | 0.900 · 2.00 s · kf 1 | 0.800 · 5.00 s · kf 2 |" in text
    assert "| s2 | 0.700 · 2.00 s · kf 0 | - |" in text
    assert f"| mean of 1 | **{np.mean([0.9]):.3f} · 2.00 s** | **0.800 · 5.00 s** |" in text


def test_noise_seed_runs_are_shown_as_mean_and_spread(tmp_path):
    _run(tmp_path / "a" / "s1", 0.5, [9.0], [True])  # a run as stored beside the noise runs: left out
    for k, (add, cpu) in enumerate([(0.90, 1.0), (0.94, 3.0), (0.92, 2.0)], start=1):
        _run(tmp_path / "a" / "s1" / f"noise{k}", add, [cpu], [k == 2])
    out = tmp_path / "r.md"
    assert _module().main(["--out", str(out), f"a={tmp_path / 'a'}"]) == 0
    std = np.std([0.90, 0.94, 0.92], ddof=1)
    assert f"| s1 | 0.920 ± {std:.3f} (3) · 2.00 s · kf 0.3 |" in out.read_text()


def test_stage_clock_cpu_can_replace_the_step_time(tmp_path):
    _run(tmp_path / "a" / "s1", 0.9, [5.0, 7.0], [False, False])
    lines = (tmp_path / "a" / "s1" / "frames.jsonl").read_text().splitlines()
    rows = [json.loads(x) for x in lines]
    for r, total in zip(rows[1:], (1.0, 2.0)):
        r["info"]["cpu_seconds"] = {"total": total}
    (tmp_path / "a" / "s1" / "frames.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    out = tmp_path / "r.md"
    assert _module().main(["--out", str(out), "--cpu", "stages", f"a={tmp_path / 'a'}"]) == 0
    assert "| s1 | 0.900 · 1.50 s · kf 0 |" in out.read_text()
