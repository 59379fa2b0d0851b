"""E2 over a seed range as Ray tasks, merged into the aggregate of `iaplan e2`.

    python/.venv/bin/python python/examples/ray_sweep.py --seeds 0..100
    python/.venv/bin/python python/examples/ray_sweep.py --seeds 0..10000 --address ray://head:10001

Each task runs a chunk of seeds with `iaplan.e2(chunk, jobs=1)` (one closed-loop run per core,
the same code as `iaplan e2`), returns the per-seed summaries, and `iaplan.aggregate` merges
them in seed order, so the aggregate is the one `iaplan e2 --seeds A..B` prints for the same
seeds (all but the planning times, which are wall-clock measurements). Without `--address`
Ray starts on this machine (`ray.init()`); with it, it joins that cluster, whose workers need
the `iaplan` package installed (python/setup.sh, or a wheel built with `maturin build`).

Prints the aggregate table, the wall time and the runs per hour; `--json` prints
`{"planners": [aggregate], "sweep": {...}}` (the first key as `iaplan e2 --json` has it);
`--out DIR` also writes `e2_per_seed.json` (the per-seed file of `iaplan e2 --out`, which
`iaplan merge` reads: command, seed range, shard, traffic model and one summary per seed)
and `e2_summary.json`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import ray

import iaplan


@ray.remote(num_cpus=1)
def run_chunk(seeds: list[int]) -> list[dict]:
    return iaplan.e2(seeds, jobs=1)


def parse_seeds(text: str) -> range:
    a, sep, b = text.partition("..")
    r = range(int(a), int(b)) if sep else range(int(a), int(a) + 1)
    if len(r) == 0:
        raise SystemExit(f"seed range {text!r} is empty (the end is excluded)")
    return r


ROWS = [
    ("travel time [s]", "travel_time_s"), ("mean speed [m/s]", "mean_speed"),
    ("speed std [m/s]", "speed_std"), ("lane changes", "lane_changes"),
    ("decision switches", "decision_switches"), ("RMS jerk [m/s³]", "rms_jerk"),
    ("max |a_y| [m/s²]", "max_abs_lat_accel"), ("min gap [m]", "min_gap_m"),
    ("min TTC [s]", "min_ttc_s"), ("plan p50 [ms]", "plan_p50_ms"),
    ("plan p99 [ms]", "plan_p99_ms"), ("fallbacks", "fallbacks"),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0..20", help="half-open seed range A..B (default 0..20)")
    ap.add_argument("--address", default=None,
                    help="a Ray cluster to join (default: start Ray on this machine)")
    ap.add_argument("--num-cpus", type=int, default=None,
                    help="CPUs of the local Ray instance (default: all)")
    ap.add_argument("--chunk", type=int, default=1, help="seeds per task (default 1)")
    ap.add_argument("--out", default=None, help="folder for e2_per_seed.json and e2_summary.json")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    seeds = list(parse_seeds(a.seeds))
    if a.chunk < 1:
        raise SystemExit("--chunk must be at least 1")

    started = time.perf_counter()
    if a.address:
        ray.init(address=a.address, log_to_driver=False)
    else:
        ray.init(num_cpus=a.num_cpus, include_dashboard=False, log_to_driver=False)
    cpus = int(ray.cluster_resources().get("CPU", 0))
    ready = time.perf_counter()
    chunks = [seeds[i:i + a.chunk] for i in range(0, len(seeds), a.chunk)]
    pending = [run_chunk.remote(c) for c in chunks]
    summaries: list[dict] = []
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        summaries.extend(ray.get(done[0]))
        if not a.json:
            print(f"\r  {len(summaries)}/{len(seeds)} seeds", end="", file=sys.stderr)
    if not a.json:
        print(file=sys.stderr)
    finished = time.perf_counter()
    ray.shutdown()

    agg = iaplan.aggregate(summaries)
    runs_wall = finished - ready
    sweep = {
        "address": a.address or "local",
        "cpus": cpus,
        "tasks": len(chunks),
        "runs": len(seeds),
        "wall_s": finished - started,
        "startup_s": ready - started,
        "runs_wall_s": runs_wall,
        "runs_per_hour": 3600.0 * len(seeds) / (finished - started),
    }
    result = {"planners": [agg], "sweep": sweep}
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        per_seed = {
            "command": "e2",
            "seeds": f"{seeds[0]}..{seeds[-1] + 1}",
            "shard": None,
            "traffic": "e2",
            "planners": [{"planner": "iaplan",
                          "runs": sorted(summaries, key=lambda m: m["seed"])}],
        }
        for name, value in (("e2_per_seed.json", per_seed), ("e2_summary.json", {"planners": [agg]})):
            tmp = os.path.join(a.out, f".{name}.tmp")
            with open(tmp, "w") as f:
                json.dump(value, f, indent=2)
            os.replace(tmp, os.path.join(a.out, name))
    if a.json:
        print(json.dumps(result))
        return 0
    n = len(seeds)
    print(f"E2 on Ray ({sweep['address']}, {cpus} CPUs, {len(chunks)} tasks), {n} seeds: "
          f"{agg['collisions']} collisions, {agg['reached_end']} of {n} reached x = 3000 m, "
          f"off-road worst {agg['offroad_s']['worst']:.2f} s")
    print(f"{'metric':<20} {'mean':>10} {'worst':>10}")
    for label, key in ROWS:
        s = agg[key]
        fmt = lambda v: f"{v:>10.2f}" if v is not None else f"{'-':>10}"
        print(f"{label:<20} {fmt(s['mean'])} {fmt(s['worst'])}")
    print(f"wall time {sweep['wall_s']:.1f} s (Ray start {sweep['startup_s']:.1f} s), "
          f"{sweep['runs_per_hour']:.0f} runs/hour")
    return 0


if __name__ == "__main__":
    sys.exit(main())
