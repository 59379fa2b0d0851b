"""The tables of docs/roads.md from the files the commands there write.

    python3 docs/roads_tables.py OUT

reads OUT/cmp-<builtin>/compare_per_seed.json (``iaplan compare --builtin <builtin> --out
OUT/cmp-<builtin>``, for e2, e2-curved and e2-3lane; any missing one is skipped) and
OUT/measure-<builtin>.json (the ignored ``measure`` test of tests/roads_closed_loop.rs with
IAPLAN_ROADS_OUT, for exit and e2-curved) and prints the Markdown tables; without compare's
folders, e2-curved's travel times are compared with OUT/e2-ia and OUT/e2-baseline
(``iaplan e2 --planner P --seeds 0..50 --out OUT/e2-P``). Standard library only.
"""

import json
import sys
from pathlib import Path

NAMES = {"iaplan": "IA planner", "ia": "IA planner",
         "werling-mpdm": "Werling + MPDM", "baseline": "Werling + MPDM"}


def load_compare(out, builtin):
    path = out / f"cmp-{builtin}" / "compare_per_seed.json"
    if not path.exists():
        return None
    d = json.loads(path.read_text())
    return {NAMES[p["planner"]]: p["runs"] for p in d["planners"]}


def load_measure(out, builtin):
    path = out / f"measure-{builtin}.json"
    if not path.exists():
        return None
    runs = {}
    for line in json.loads(path.read_text()):
        runs.setdefault(NAMES[line["planner"]], []).append(line)
    return runs


def row(builtin, planner, runs, extra=""):
    n = len(runs)
    coll = sum(r["collisions"] for r in runs)
    off = sum(r["offroad_s"] for r in runs)
    fin = sum(1 for r in runs if r["reached_end"])
    tt = [r["travel_time_s"] for r in runs if r["travel_time_s"] is not None]
    mean = sum(tt) / len(tt) if tt else float("nan")
    worst = max(tt) if tt else float("nan")
    return (f"| {builtin} | {planner} | {n} | {coll} | {off:.2f} | {fin} of {n} | "
            f"{mean:.1f} ({worst:.1f}) |{extra}")


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/roads")
    print("| road | planner | seeds | collisions | off-road [s] | finished | "
          "travel time [s], mean (worst) | exit lane by 2500 m |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for b in ["e2", "e2-curved", "e2-3lane"]:
        c = load_compare(out, b)
        if c is None:
            continue
        for planner, runs in c.items():
            print(row(b, planner, runs, " – |"))
    m = load_measure(out, "exit")
    if m is not None:
        for planner, runs in m.items():
            ok = sum(1 for r in runs if r["exit_lane_by_2500"])
            print(row("exit", planner, runs, f" {ok} of {len(runs)} |"))
    print()
    if m is not None:
        for planner, runs in m.items():
            entries = [(r["exit_lane_entry_m"], r["seed"]) for r in runs
                       if r.get("exit_lane_entry_m") is not None]
            if entries:
                late = max(entries)
                print(f"exit, {planner}: the ego entered the exit lane for good at station "
                      f"{min(entries)[0]:.0f}–{late[0]:.0f} m, latest on seed {late[1]}.")
        print()
    # e2-curved against straight E2, seed by seed.
    straight, curved = load_compare(out, "e2"), load_compare(out, "e2-curved")
    if straight and curved:
        print("| planner | seeds | mean travel E2 [s] | mean travel e2-curved [s] | "
              "ratio of means | per seed: mean ratio | per seed: largest ratio (seed) |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for planner in curved:
            a = {r["seed"]: r["travel_time_s"] for r in straight.get(planner, [])}
            b = {r["seed"]: r["travel_time_s"] for r in curved[planner]}
            seeds = sorted(s for s in b if s in a and a[s] and b[s])
            if not seeds:
                continue
            ratios = [(b[s] / a[s], s) for s in seeds]
            ma = sum(a[s] for s in seeds) / len(seeds)
            mb = sum(b[s] for s in seeds) / len(seeds)
            mr = sum(r for r, _ in ratios) / len(ratios)
            worst = max(ratios)
            print(f"| {planner} | {len(seeds)} | {ma:.2f} | {mb:.2f} | {mb / ma:.4f} | "
                  f"{mr:.4f} | {worst[0]:.4f} ({worst[1]}) |")
        print()
    m = load_measure(out, "e2-curved")
    if m is not None:
        for planner, runs in m.items():
            worst = max(runs, key=lambda r: r["bend_max_offset_m"] or 0.0)
            offs = [r["bend_max_offset_m"] or 0.0 for r in runs]
            above = sum(1 for o in offs if o > 0.2)
            print(f"Lane keeping in the 400 m arcs of e2-curved, {planner}, {len(runs)} seeds "
                  f"(where the target lane has held for 10 s): largest offset of the ego's "
                  f"rectangle centre from the lane centre {worst['bend_max_offset_m']:.3f} m "
                  f"(seed {worst['seed']}), mean of the per-seed largest "
                  f"{sum(offs) / len(offs):.3f} m, {above} seeds above 0.2 m.")
        # Straight E2 from `iaplan e2 --planner P --seeds 0..50 --out OUT/e2-P` against the
        # measurement's e2-curved runs, seed by seed (when compare's folders are absent).
        for planner, runs in m.items():
            key = next(k for k, v in NAMES.items() if v == planner and k in ("ia", "baseline"))
            path = out / f"e2-{key}" / "e2_per_seed.json"
            if curved or not path.exists():
                continue
            e2 = json.loads(path.read_text())["planners"][0]["runs"]
            a = {r["seed"]: r["travel_time_s"] for r in e2}
            b = {r["seed"]: r["travel_time_s"] for r in runs}
            seeds = sorted(s for s in b if a.get(s) and b[s])
            if not seeds:
                continue
            ratios = [(b[s] / a[s], s) for s in seeds]
            ma = sum(a[s] for s in seeds) / len(seeds)
            mb = sum(b[s] for s in seeds) / len(seeds)
            print(f"Travel time, {planner}, {len(seeds)} seeds: E2 {ma:.2f} s, e2-curved "
                  f"{mb:.2f} s, ratio of means {mb / ma:.4f}, per seed mean "
                  f"{sum(r for r, _ in ratios) / len(ratios):.4f}, largest "
                  f"{max(ratios)[0]:.4f} (seed {max(ratios)[1]}).")
        # The measurement's runs are compare's runs (same scenario, planner and options).
        if curved:
            ia = {r["seed"]: r["travel_time_s"] for r in curved.get("IA planner", [])}
            same = all(ia.get(r["seed"]) == r["travel_time_s"] for r in m.get("IA planner", []))
            print(f"Travel times equal to compare's on every seed: {same}.")


if __name__ == "__main__":
    main()
