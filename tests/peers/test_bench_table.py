"""`lift bench` on a tiny suite: runs land where documented, the table holds their metrics, reruns reuse them."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lift_nb.harness.bench import find_sequences, run_bench
from lift_nb.errors import LiftDataError
from lift_nb.synthetic import SequenceSpec, generate_sequence


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    root = tmp_path_factory.mktemp("suite")
    for name in ("box_shiny_slide", "box_diffuse_slide"):
        generate_sequence(SequenceSpec(name, size=(96, 72), frames=3, views=(1, 1), seed=1), root / name)
    (root / "not_a_sequence").mkdir()
    return root


def test_bench_table_matches_the_runs(suite, tmp_path):
    out = tmp_path / "bench"
    res = run_bench(suite, ["icp", "cv-odometry"], out, depth_source="gt")
    # Suite order (diffuse before shiny), the folder without metadata.json skipped.
    assert [p.name for p in find_sequences(suite)] == ["box_diffuse_slide", "box_shiny_slide"]
    per_seq = [r for r in res.rows if r["sequence"] != "mean"]
    assert [(r["sequence"], r["method"]) for r in per_seq] == [
        ("box_diffuse_slide", "icp"), ("box_diffuse_slide", "cv-odometry"),
        ("box_shiny_slide", "icp"), ("box_shiny_slide", "cv-odometry")]
    for r in per_seq:
        m = json.loads((out / "runs" / "gt" / r["method"] / r["sequence"] / "metrics.json").read_text())
        assert r["add_auc"] == pytest.approx(m["ADD_AUC"]) and r["adds_auc"] == pytest.approx(m["ADDS_AUC"])
        assert r["t_abs_cm"] == pytest.approx(100 * m["t_abs_m"]) and r["t_rel_mm"] == pytest.approx(1000 * m["t_rel_m"])
        assert r["r_rel_deg"] == pytest.approx(m["R_rel_deg"]) and r["s_per_frame"] == pytest.approx(m["seconds_per_frame"])
    for method in ("icp", "cv-odometry"):
        mean = next(r for r in res.rows if r["sequence"] == "mean" and r["method"] == method)
        mine = [r for r in per_seq if r["method"] == method]
        assert mean["add_auc"] == pytest.approx(np.mean([r["add_auc"] for r in mine]))
        assert mean["r_abs_deg"] == pytest.approx(np.mean([r["r_abs_deg"] for r in mine]))
    md = res.md_path.read_text()
    assert res.md_path.name == "bench_gt.md" and "fp101" in md and "| **mean** | icp |" in md
    assert md.count("\n| box_") == 4
    with open(res.csv_path) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and rows[0]["auc_variant"] == "fp101" and rows[0]["depth_source"] == "gt"
    assert float(rows[0]["add_auc"]) == pytest.approx(per_seq[0]["add_auc"], rel=1e-5)
    # A rerun reuses the finished runs: nothing is tracked again.
    stamp = (out / "runs" / "gt" / "icp" / "box_diffuse_slide" / "frames.jsonl").read_text()
    lines = []
    run_bench(suite, ["icp", "cv-odometry"], out, depth_source="gt", log=lines.append)
    assert all("(0 frames computed" in s for s in lines if "ADD AUC" in s) and len(lines) == 4
    assert (out / "runs" / "gt" / "icp" / "box_diffuse_slide" / "frames.jsonl").read_text() == stamp


def test_cli_bench_sensor_depth(suite, tmp_path, capsys):
    from lift_nb.cli import main

    out = tmp_path / "b"
    assert main(["bench", str(suite), "--methods", "colored-icp", "--out", str(out), "--depth-source", "sensor",
                 "--only", "box_shiny_slide"]) == 0
    assert "Trackers on the synthetic suite" in capsys.readouterr().out
    assert (out / "bench_sensor.md").is_file() and (out / "runs" / "sensor" / "colored-icp" / "box_shiny_slide").is_dir()
    with pytest.raises(LiftDataError, match="not in the suite"):
        run_bench(suite, ["icp"], out, sequences=["nope"])
    with pytest.raises(LiftDataError, match="unknown method"):
        run_bench(suite, ["icpp"], out)
