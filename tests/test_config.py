"""The config tree: one validation rule, presets and ablations as data, dotted overrides, seeds."""

from __future__ import annotations

import dataclasses
import json

import pytest

from lift_nb.cli import main
from lift_nb.config import ConfigNode, all_paths, describe, parse_assignments, walk
from lift_nb.errors import LiftDataError
from lift_nb.method import ABLATIONS, PRESETS, LiftConfig, build_config


def _nodes(node):
    yield node
    for f in dataclasses.fields(node):
        v = getattr(node, f.name)
        if isinstance(v, ConfigNode):
            yield from _nodes(v)


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("ablation", sorted(ABLATIONS))
def test_every_preset_and_ablation_round_trips(preset, ablation):
    raw = build_config(preset, ablation)
    cfg = raw.resolved()
    again = LiftConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg and again.resolved() == cfg
    for path, value in {**PRESETS[preset], **ABLATIONS[ablation]}.items():
        assert raw.flat()[path] == value, path


def test_every_leaf_override_round_trips_as_a_string():
    """Each leaf set from the string a command line would carry comes back as the same value."""
    base = LiftConfig().resolved()
    for path, value, _tp, _doc in walk(base):
        if isinstance(value, ConfigNode) or value is None:
            continue
        text = ",".join(map(str, value)) if isinstance(value, tuple) else str(value)
        got = base.with_overrides({path: text}).flat()[path]
        assert got == value, (path, text, got)


def test_overrides_are_typed_and_validated():
    cfg = build_config(overrides=parse_assignments(["refine.views_per_step=4", "refine.max_side=none",
                                                    "coarse.hypotheses=prediction,local",
                                                    "tracking.constant_velocity=false"]))
    assert cfg.refine.views_per_step == 4 and cfg.refine.max_side is None
    assert cfg.coarse.hypotheses == ("prediction", "local") and cfg.tracking.constant_velocity is False
    # an optional sub-tree comes to life when one of its fields is set
    da = build_config(overrides={"points.lightfield.depth_anything.model_path": "/models/da"})
    assert da.points.lightfield.depth_anything.model_path == "/models/da"
    with pytest.raises(LiftDataError, match="refine.views_per_step must be int"):
        build_config(overrides={"refine.views_per_step": "four"})
    with pytest.raises(LiftDataError, match="must be >= 1"):  # the node's own check runs
        build_config(overrides={"refine.views_per_step": 0})
    with pytest.raises(LiftDataError, match="is a section"):
        build_config(overrides={"refine": 3})
    with pytest.raises(LiftDataError, match="did you mean refine.views_per_step"):
        build_config(overrides={"refine.view_per_step": 4})
    with pytest.raises(LiftDataError, match="PATH=VALUE"):
        parse_assignments(["refine.steps"])


def test_each_node_validates_the_same_way():
    """validate() walks the tree: a bad value deep inside is caught from the root."""
    cfg = LiftConfig()
    cfg.segment.lf_grabcut.refine = "sideways"
    with pytest.raises(LiftDataError, match="refine"):
        cfg.validate()
    cfg = LiftConfig()
    cfg.points.lightfield.fusion.method = "guess"
    with pytest.raises(LiftDataError, match="method"):
        cfg.validate()
    assert sum(1 for _ in _nodes(LiftConfig())) > 15  # the walk reaches every node of the tree


def _numeric_leaves(cfg):
    for path, value, tp, _ in walk(cfg):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            yield path, value


@pytest.mark.parametrize("bad", ["nan", "inf", "-1"])
def test_no_number_setting_takes_nan_inf_or_a_minus_sign(bad):
    """The shared rule of ConfigNode.validate, on every numeric leaf of the tree (issue 24: ``--set
    gaussians.train.lr_means=nan`` ran with a worse loss)."""
    paths = list(_numeric_leaves(LiftConfig()))
    assert len(paths) > 100
    for path, value in paths:
        if bad != "-1" and isinstance(value, int):
            continue  # an int setting does not parse "nan" at all (a conversion error, also one line)
        with pytest.raises(LiftDataError, match=path.replace(".", r"\.")):
            build_config(overrides={path: bad})


def test_a_signed_setting_keeps_its_sign():
    from lift_nb.disparity.structure_tensor import StructureTensorConfig

    assert StructureTensorConfig(disparity_range=(-2.0, 2.0)).validate().disparity_range == (-2.0, 2.0)
    with pytest.raises(LiftDataError, match="disparity_range must be a finite number"):
        StructureTensorConfig(disparity_range=(float("nan"), 2.0)).validate()


def test_seed_is_resolved_once_and_explicit_seeds_are_kept():
    cfg = build_config(overrides={"seed": 7, "refine.seed": 3}).resolved()
    seeds = {p: v for p, v in cfg.flat().items() if p.endswith("seed")}
    assert seeds.pop("refine.seed") == 3 and seeds.pop("seed") == 7
    assert seeds and set(seeds.values()) == {7}, seeds


def test_every_path_is_described(capsys):
    text = describe(LiftConfig().resolved())
    leaves = [p for p, *_ in walk(LiftConfig())]
    assert len(text.splitlines()) == len(leaves) > 100
    assert set(leaves) <= set(all_paths(LiftConfig()))
    assert main(["config", "--show", "--preset", "paper", "--set", "refine.steps=7"]) == 0
    out = capsys.readouterr().out
    assert "refine.steps = 7" in out and "gaussians.train.steps = 1000" in out
    assert main(["config", "--json"]) == 0
    assert LiftConfig.from_dict(json.loads(capsys.readouterr().out)) == LiftConfig().resolved()
    assert main(["config", "--set", "refine.stepz=7"]) == 2
    assert "did you mean refine.steps" in capsys.readouterr().err


def test_track_and_bench_route_set_to_the_methods_that_know_it(tmp_path, capsys):
    from argparse import Namespace

    from lift_nb.cli.cmd_track import bench_options

    args = Namespace(set=["refine.steps=2", "constant_velocity=false"], preset="paper")
    opts = bench_options(["lift", "icp"], args)
    assert opts["lift"]["refine.steps"] == "2" and opts["lift"]["preset"] == "paper"
    assert opts["icp"] == {"constant_velocity": "false"}
    with pytest.raises(LiftDataError, match="no method"):
        bench_options(["lift", "icp"], Namespace(set=["refine.stepz=2"]))


def test_departures_are_what_fast_sets_and_paper_undoes():
    """`fast` (the tree's defaults) holds every departure's fast value; `paper` every paper value
    plus the paper's budget; each departure row switches exactly its own settings."""
    from lift_nb.method.presets import DEPARTURES, PAPER_BUDGET, departure_row

    fast, paper = LiftConfig().flat(), build_config("paper").flat()
    for name, (paper_values, fast_values) in DEPARTURES.items():
        assert set(paper_values) == set(fast_values), name
        for path in fast_values:
            assert fast[path] == fast_values[path] and paper[path] == paper_values[path], (name, path)
        one = build_config("paper", overrides=departure_row(name)).flat()
        changed = {p for p in one if one[p] != paper[p]}
        assert changed == {p for p in fast_values if fast_values[p] != paper_values[p]}, name
    for path, value in PAPER_BUDGET.items():
        assert paper[path] == value
    assert build_config("paper").resolved().points.lightfield.prior == "plane-sweep"  # no local weights here
    with_weights = build_config("paper", overrides={"points.lightfield.depth_anything.model_path": "/w"})
    assert with_weights.resolved().points.lightfield.prior == "depth-anything"


def test_departure_benchmark_rows_hold_what_they_are_named_for():
    """Each row of the departures benchmark differs from its base in exactly its own settings; an
    ablation keeps its settings against the reduced budget (no-online-training: no training steps)."""
    from lift_nb.harness.departures import BUDGET, rows
    from lift_nb.method.method import lift_config
    from lift_nb.method.presets import DEPARTURES

    table, same = rows()
    flat = {name: lift_config(opts)[0].flat() for name, opts in table.items()}
    paper = flat["paper"]
    for path, value in BUDGET.items():
        assert paper[path] == value
    for name, (paper_values, fast_values) in DEPARTURES.items():
        if name in same:
            continue
        changed = {p for p in paper if flat[f"paper + {name}"][p] != paper[p]}
        assert changed == {p for p in fast_values if fast_values[p] != paper_values[p]}, name
    for ablation, overrides in ABLATIONS.items():
        for base in ("paper", "fast"):
            if ablation != "full":
                row = flat[f"{base}, {ablation}"]
                assert all(row[p] == v for p, v in overrides.items()), (base, ablation)
    assert flat["paper, no-online-training"]["gaussians.train.steps"] == 0
