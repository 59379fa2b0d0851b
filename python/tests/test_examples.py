"""The examples, run as a user runs them, with small sizes."""

import json
import subprocess
import sys

from conftest import PYTHON_DIR, strip_timing

EXAMPLES = PYTHON_DIR / "examples"


def run_example(name, *args, timeout=900):
    r = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True,
                       text=True, timeout=timeout, cwd=PYTHON_DIR)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout


def test_highway_env_drive_small():
    """Two seeds of 15 s: the planner drives highway-env's ego without a crash, and both
    drivers are reported on the same seeds."""
    out = json.loads(run_example("highway_env_drive.py", "--seeds", "0..2", "--duration", "15",
                                 "--json"))
    ia, idm = out["drivers"]["iaplan"], out["drivers"]["idm"]
    assert ia["episodes"] == idm["episodes"] == 2
    assert ia["crashes"] == 0, out["per_seed"]
    for row in out["per_seed"]:
        assert row["simulated_s"] == 15.0, row  # no crash ended an episode early
        assert row["offroad_s"] == 0.0, row
    # Driving, not standing: 15 s at highway-env's traffic speeds (about 20 m/s).
    assert ia["distance_m_min"] > 200.0 and idm["distance_m_min"] > 200.0
    assert ia["plan_p50_ms_median"] > 0.0


def test_highway_env_drive_table():
    out = run_example("highway_env_drive.py", "--seeds", "3", "--duration", "3")
    assert "| iaplan (IA planner) | 0/1 |" in out and "| highway-env IDMVehicle |" in out


def test_ray_sweep_equals_iaplan_e2(cli_json, tmp_path):
    """The sweep's aggregate is `iaplan e2`'s, and `iaplan merge` reads its per-seed file
    into the files `iaplan e2` writes for the same seeds."""
    seeds = "0..3"
    out = json.loads(run_example("ray_sweep.py", "--seeds", seeds, "--num-cpus", "2",
                                 "--out", str(tmp_path / "ray"), "--json"))
    theirs = cli_json("e2", "--seeds", seeds, "--json", "--out", tmp_path / "e2")
    assert strip_timing({"planners": out["planners"]}) == strip_timing(theirs)
    assert out["planners"][0]["seeds"] == [0, 1, 2]
    assert out["sweep"]["runs"] == 3 and out["sweep"]["runs_per_hour"] > 0
    written = json.loads((tmp_path / "ray" / "e2_summary.json").read_text())
    assert written == {"planners": out["planners"]}
    merged = cli_json("merge", tmp_path / "ray", "--out", tmp_path / "merged", "--json")
    assert strip_timing(merged) == strip_timing(theirs)
    ours = json.loads((tmp_path / "ray" / "e2_per_seed.json").read_text())
    e2 = json.loads((tmp_path / "e2" / "e2_per_seed.json").read_text())
    assert strip_timing(ours) == strip_timing(e2)
    assert strip_timing(json.loads((tmp_path / "merged" / "e2_per_seed.json").read_text())) \
        == strip_timing(e2)
