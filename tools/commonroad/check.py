#!/usr/bin/env python3
"""Runs the official CommonRoad solution checker on one solution.

    tools/commonroad/.venv/bin/python tools/commonroad/check.py SCENARIO.xml SOLUTION.xml [--json]

`commonroad_dc.feasibility.solution_checker.valid_solution` decides: every planning problem
solved, the goal reached, the trajectory starting at the planning problem's initial state
(time step for input vectors), no collision with the scenario's obstacles, none with the road
boundary, none between ego vehicles, and every trajectory feasible for its vehicle model and
type. The checks are also run one by one first, so that a rejected solution says which check
rejected it and why.

Prints one line per check and the verdict (`VALID` or `INVALID`), or with --json one object
{"valid": bool, "checks": [{"name", "passed", "reason"}], "versions": {...}}.
Exit status: 0 valid, 1 invalid, 2 the files cannot be read.
"""

import argparse
import json
import sys
import traceback
import warnings
from importlib.metadata import version


def _reason(ex: BaseException) -> str:
    """The exception's message followed by its causes' messages."""
    parts = []
    while ex is not None:
        text = str(ex).strip() or type(ex).__name__
        parts.append(f"{type(ex).__name__}: {text}")
        ex = ex.__cause__ or ex.__context__
        if len(parts) > 4:
            break
    return " <- ".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("solution")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()

    warnings.simplefilter("ignore")
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad.common.solution import CommonRoadSolutionReader
    import commonroad_dc.feasibility.solution_checker as sc

    versions = {
        "commonroad-io": version("commonroad-io"),
        "commonroad-drivability-checker": version("commonroad-drivability-checker"),
    }
    try:
        scenario, problems = CommonRoadFileReader(args.scenario).open()
    except Exception as ex:  # the reader raises many kinds
        print(f"error: cannot read the scenario {args.scenario}: {_reason(ex)}", file=sys.stderr)
        return 2
    try:
        solution = CommonRoadSolutionReader.open(args.solution)
    except Exception as ex:
        print(f"error: cannot read the solution {args.solution}: {_reason(ex)}", file=sys.stderr)
        return 2

    checks = []

    def run(name, fn, want):
        try:
            got = fn()
            passed = bool(got) == want
            checks.append({"name": name, "passed": passed,
                           "reason": "" if passed else f"returned {got!r}"})
        except Exception as ex:
            checks.append({"name": name, "passed": False, "reason": _reason(ex)})

    run("solved_all_problems", lambda: sc.solved_all_problems(problems, solution), True)
    run("goal_reached", lambda: sc.goal_reached(scenario, problems, solution), True)
    run("starts_at_correct_state", lambda: sc.starts_at_correct_state(solution, problems), True)
    run("obstacle_collision", lambda: sc.obstacle_collision(scenario, problems, solution), False)
    run("boundary_collision", lambda: sc.boundary_collision(scenario, problems, solution), False)
    run("ego_collision", lambda: sc.ego_collision(scenario, problems, solution), False)

    def feasible():
        results = sc.solution_feasible(solution, scenario.dt, problems)
        bad = [pp for pp, r in results.items() if not r[0]]
        if bad:
            raise sc.SolutionCheckerException(f"infeasible planning problem solutions {bad}")
        return True

    run("solution_feasible", feasible, True)

    # The verdict is valid_solution's own.
    try:
        valid, _ = sc.valid_solution(scenario, problems, solution)
        verdict_reason = "" if valid else "valid_solution returned False"
    except Exception as ex:
        valid, verdict_reason = False, _reason(ex)
    if valid and not all(c["passed"] for c in checks):
        # Cannot happen with checker 2025.4; say so rather than hide it.
        verdict_reason = "valid_solution accepted, but a check run alone failed"

    if args.json:
        print(json.dumps({
            "scenario": str(scenario.scenario_id),
            "benchmark_id": solution.benchmark_id,
            "valid": bool(valid),
            "reason": verdict_reason,
            "checks": checks,
            "versions": versions,
        }))
    else:
        print(f"scenario {scenario.scenario_id}, solution {solution.benchmark_id} "
              f"(commonroad-drivability-checker {versions['commonroad-drivability-checker']}, "
              f"commonroad-io {versions['commonroad-io']})")
        for c in checks:
            mark = "ok  " if c["passed"] else "FAIL"
            print(f"  {mark} {c['name']}" + (f": {c['reason']}" if c["reason"] else ""))
        print("VALID" if valid else f"INVALID: {verdict_reason}")
    return 0 if valid else 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except SystemExit:
        raise
    except BaseException:
        traceback.print_exc()
        sys.exit(2)
