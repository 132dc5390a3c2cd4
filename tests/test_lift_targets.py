"""benchmarks/lift_targets.py: a target holds only beyond the noise seeds' spread (twice the
standard error), orderings judged on paired per-seed differences; a single-seed bench says so."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lift_nb.harness.bench import COLUMNS, aggregate_rows, write_run_rows, write_tables
from lift_nb.testing import load_benchmark

def _module():
    return load_benchmark("lift_targets")


def _bench(folder: Path, adds: dict, seeds: bool = True) -> None:
    """A bench folder written by the bench's own writers: adds {(sequence, method): [ADD AUC per seed]}."""
    runs = []
    for (seq, method), values in adds.items():
        for k, v in enumerate(values, start=1):
            row = {"sequence": seq, "method": method, "frames": 5, **{c[0]: None for c in COLUMNS}}
            row.update(add_auc=v, adds_auc=v, t_abs_cm=0.1, cpu_s_per_frame=1.0)
            runs.append({**row, "noise_seed": k} if seeds else row)
    methods = list(dict.fromkeys(m for _, m in adds))
    if seeds:
        write_run_rows(runs, folder, "sensor")
        rows = aggregate_rows(runs, methods)
    else:
        from lift_nb.harness.bench import _mean_rows

        rows = runs + _mean_rows(runs, methods)
    write_tables(rows, folder, "sensor")


def _line(text: str, start: str) -> str:
    return next(ln for ln in text.splitlines() if ln.startswith(start))


def test_a_bound_is_met_beyond_the_spread_and_undecided_within_it(tmp_path):
    lt = _module()
    tight, loose = tmp_path / "tight", tmp_path / "loose"
    _bench(tight, {("box_slide", "lift"): [0.950, 0.951, 0.949], ("jug_tilt", "lift"): [0.950, 0.952, 0.948]})
    _bench(loose, {("box_slide", "lift"): [0.90, 0.96, 0.99], ("jug_tilt", "lift"): [0.90, 0.96, 0.99]})
    assert _line(lt.check(tight), "| mean ADD AUC ≥ 0.93 |").endswith("| met |")
    # the same mean 0.95 with a standard error of 0.026: 0.93 lies inside mean ± 2·SE
    assert _line(lt.check(loose), "| mean ADD AUC ≥ 0.93 |").endswith("| **within the spread** |")
    a = np.array([0.90, 0.96, 0.99])
    assert abs(a.mean() - 0.93) < 2 * a.std(ddof=1) / np.sqrt(3)  # the verdict's premise, computed here


def test_an_ordering_is_judged_on_the_paired_difference(tmp_path):
    """lift is 0.002 above icp on every seed while both move by ±0.03 with the noise: paired, that is
    beyond the spread; unpaired (means and their own errors) it would not be."""
    lt = _module()
    base = [0.90, 0.96, 0.93]
    _bench(tmp_path, {("box_slide", "lift"): [v + 0.002 for v in base], ("box_slide", "icp"): base})
    line = _line(lt.check(tmp_path), "| mean ADD AUC above point-to-plane ICP")
    assert line.endswith("| met |") and "0.002 ± 0.000" in line
    se_unpaired = np.sqrt(2) * np.std(base, ddof=1) / np.sqrt(3)
    assert 0.002 < 2 * se_unpaired


def test_a_single_seed_bench_compares_plainly_and_says_it(tmp_path):
    lt = _module()
    _bench(tmp_path, {("box_slide", "lift"): [0.95], ("box_slide", "icp"): [0.96]}, seeds=False)
    text = lt.check(tmp_path)
    assert _line(text, "| mean ADD AUC ≥ 0.93 |").endswith("| met (1 seed) |")
    assert _line(text, "| mean ADD AUC above point-to-plane ICP").endswith("| **missed** (1 seed) |")
    assert "A single-seed bench" in text


def test_a_single_seed_table_against_a_noise_seed_one_compares_the_means_and_says_it(tmp_path):
    lt = _module()
    a, b = {1: 0.95, 2: 0.96, 3: 0.97}, {0: 0.90}
    d = lt.difference(a, b)
    assert list(d) == [0] and abs(d[0] - 0.06) < 1e-12
    assert lt.at_least(d, 0.0) == "met (1 seed)"
    assert lt.difference(a, {}) == {}
