"""Closed-loop runs and E2 batches through Python against `iaplan sim` and `iaplan e2`."""

import json

import pytest

import iaplan
from conftest import assert_timings_present, strip_timing


def test_run_s1_equals_iaplan_sim(cli_json, tmp_path):
    ours = iaplan.run(iaplan.scenario("s1"))
    theirs = cli_json("sim", "--builtin", "s1", "--json", "--out", tmp_path / "sim")
    assert strip_timing(ours) == strip_timing(theirs)
    assert_timings_present(ours)
    assert ours["collisions"] == 0 and ours["plans"] > 150
    # A scenario file gives the same run as its dict.
    path = tmp_path / "sim" / "scenario.toml"
    assert strip_timing(iaplan.run(path)) == strip_timing(ours)
    assert strip_timing(iaplan.run(str(path))) == strip_timing(ours)


def test_bad_scenarios_raise_naming_the_field(tmp_path):
    s = iaplan.scenario("e2", 0)
    s["ego"]["speed"] = -2.0
    with pytest.raises(iaplan.ScenarioError, match="ego.speed"):
        iaplan.run(s)
    with pytest.raises(iaplan.ScenarioError, match="nope.toml"):
        iaplan.run(tmp_path / "nope.toml")
    with pytest.raises(TypeError):
        iaplan.run(42)
    with pytest.raises(ValueError, match="built-in"):
        iaplan.scenario("e9")


def test_e2_and_aggregate_equal_iaplan_e2(cli_json, tmp_path):
    theirs = cli_json("e2", "--seeds", "0..2", "--json", "--out", tmp_path / "e2")
    per_seed = iaplan.e2(range(0, 2), jobs=1)
    assert [m["seed"] for m in per_seed] == [0, 1]
    # Shards in any order merge to the same aggregate, timings aside.
    merged = iaplan.aggregate(list(reversed(per_seed)))
    assert strip_timing({"planners": [merged]}) == strip_timing(theirs)
    assert merged["seeds"] == [0, 1] and merged["collisions"] == 0
    # A seed alone runs as it does in a batch.
    assert strip_timing(iaplan.e2([1], jobs=1)) == strip_timing(per_seed[1:])
    with pytest.raises(ValueError, match="seed 1 appears twice"):
        iaplan.aggregate(per_seed + per_seed[1:])
    with pytest.raises(ValueError, match=r"summaries\[0\]"):
        iaplan.aggregate([{"seed": 0}])
    with pytest.raises(ValueError, match="no seed"):
        iaplan.e2([])
