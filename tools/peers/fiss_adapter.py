#!/usr/bin/env python3
"""FISS+ / FISS / FOP (the PyPI package `fiss-planner`) behind iaplan's planning service
protocol (SPEC §10): one JSON request per line on stdin, one JSON response per line on
stdout, flushed after each; state is kept between the requests of an episode.

    tools/peers/.venv/bin/python tools/peers/fiss_adapter.py [--planner fiss_plus|fiss|fop|fop_plus]
                                                             [--set SECTION.FIELD=VALUE ...]

The package's planner runs with its own defaults (`fp.LocalPlannerConfig()`: sampling,
costs, safety envelope, stitching, lane-following prediction as in the package's own
closed loops). What this adapter sets, and why:

* the vehicle (`fp.VehicleParams`) describes the car that is simulated: length 4.8 m, width
  1.875 m, wheelbase 2.95 m, rear axle 1.475 m behind the rectangle's centre, steering limit
  0.5 rad, acceleration limit 2 m/s² (the plant's tracker clamps to it), braking 6 m/s² (the
  package's default, equal to the plant's), top speed 45 m/s (the package's 30 m/s would
  keep it below the 33.3 m/s desired speed);
* the desired speed is the request's `desired_speed`;
* the road becomes a `fp.RoadMap` of the request's straight lanes in 100 m segments (a lane
  of several kilometres in one piece costs the package tens of milliseconds per cycle to
  build its corridor; segments are what a real lane map looks like), with lane changes
  allowed between neighbours; the route is the request's `target_lane` when it names one;
* every perceived vehicle is predicted by the package's `predict_lane_following` over
  `sampling.max_t + 0.5` s at 0.1 s, as the package's CARLA and CommonRoad loops do.

`--set` changes a field of `fp.LocalPlannerConfig` (e.g.
`--set planner.collision.ignore_rear_in_lane=true`); every changed field is listed in each
response's `peer.settings`, so a table can name it.

The response holds SPEC §10's fields (`status`, `target_lane`, `trajectory`, `solve_ms`) with
the trajectory at the package's own 0.1 s sampling (51 points over 5 s; its acceleration is
continuous, so interpolating between points drives what was planned, and the response says
so with `accel_continuous: true`), plus `core_ms` (the
package's own timing of its planner, `stats.time_ms`), `step_ms` (the whole
`LocalPlanner.step`: corridor, stitching, planner, fail-safes), `fallback` when the package
fell back, and `peer` (package, version, planner, changed settings). `solve_ms` is the
adapter's whole handling of the line (parsing, prediction, step, conversion).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

import fiss_planner as fp

SEGMENT_M = 100.0
MAP_BEHIND_M = 500.0
MAP_AHEAD_M = 10000.0
PRED_DT = 0.1

# The simulated car (iaplan's VehicleParams defaults).
VEHICLE = {
    "length": 4.8,
    "width": 1.875,
    "wheelbase": 2.95,
    "rear_axle_to_center": 1.475,
    "max_steer": 0.5,
    "max_accel": 2.0,
    "max_decel": 6.0,
    "max_speed": 45.0,
}


class RequestError(Exception):
    pass


def need(obj, key, where):
    if not isinstance(obj, dict) or key not in obj:
        raise RequestError(f"missing field {where}{key}")
    return obj[key]


def number(obj, key, where, default=None):
    if default is not None and (not isinstance(obj, dict) or key not in obj or obj[key] is None):
        return float(default)
    v = need(obj, key, where)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise RequestError(f"invalid {where}{key} = {v!r}: must be a finite number")
    return float(v)


def parse_value(text):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        return float(text)


def apply_setting(cfg, assignment):
    path, _, value = assignment.partition("=")
    if not value:
        raise SystemExit(f"--set {assignment!r}: expected SECTION.FIELD=VALUE")
    obj = cfg
    parts = path.split(".")
    for p in parts[:-1]:
        if not hasattr(obj, p):
            raise SystemExit(f"--set {assignment!r}: no field {p!r}")
        obj = getattr(obj, p)
    if not hasattr(obj, parts[-1]):
        raise SystemExit(f"--set {assignment!r}: no field {parts[-1]!r}")
    setattr(obj, parts[-1], parse_value(value))
    return path, getattr(obj, parts[-1])


class Episode:
    """One LocalPlanner on one road map."""

    def __init__(self, args, lanes, x0, route_lane):
        self.lanes = lanes
        self.route_lane = route_lane
        self.x_min = x0 - MAP_BEHIND_M
        self.nseg = int(math.ceil((MAP_BEHIND_M + MAP_AHEAD_M) / SEGMENT_M))
        self.x_max = self.x_min + self.nseg * SEGMENT_M
        self.road = fp.RoadMap()
        for s in range(self.nseg):
            xs = np.linspace(self.x_min + s * SEGMENT_M, self.x_min + (s + 1) * SEGMENT_M, 11)
            for i, (c, w) in enumerate(lanes):
                ln = fp.MapLane()
                ln.id = self.lane_id(s, i)
                ln.centerline = np.column_stack([xs, np.full_like(xs, c)])
                ln.left = np.column_stack([xs, np.full_like(xs, c + 0.5 * w)])
                ln.right = np.column_stack([xs, np.full_like(xs, c - 0.5 * w)])
                if i > 0:
                    ln.right_neighbor = self.lane_id(s, i - 1)
                    ln.can_change_right = True
                if i + 1 < len(lanes):
                    ln.left_neighbor = self.lane_id(s, i + 1)
                    ln.can_change_left = True
                if s + 1 < self.nseg:
                    ln.successors = [self.lane_id(s + 1, i)]
                if s > 0:
                    ln.predecessors = [self.lane_id(s - 1, i)]
                self.road.add_lane(ln)
        self.road.finalize()
        vehicle = fp.VehicleParams()
        for k, v in VEHICLE.items():
            setattr(vehicle, k, v)
        self.vehicle = vehicle
        cfg = fp.LocalPlannerConfig()
        cfg.planner.type = fp.planner_type_from_string(args.planner)
        for a in args.set:
            apply_setting(cfg, a)
        self.cfg = cfg
        self.planner = fp.LocalPlanner(cfg, vehicle)
        route = [] if route_lane is None else [self.lane_id(s, route_lane) for s in range(self.nseg)]
        self.planner.set_map(self.road, route)
        self.horizon = cfg.planner.sampling.max_t + 0.5
        self.last_t = None

    def lane_id(self, seg, lane):
        return seg * len(self.lanes) + lane + 1

    def lane_index(self, lane_id):
        return (lane_id - 1) % len(self.lanes)

    def fits(self, lanes, x, route_lane):
        return lanes == self.lanes and route_lane == self.route_lane and self.x_min + 200.0 < x < self.x_max - 500.0


class Adapter:
    def __init__(self, args):
        self.args = args
        self.episode = None
        # Fields changed from the package's defaults (validated once here).
        cfg = fp.LocalPlannerConfig()
        self.changed = dict(apply_setting(cfg, a) for a in args.set)
        self.peer = {
            "package": "fiss-planner",
            "version": fp.__version__,
            "planner": args.planner,
            "settings": self.changed,
        }

    def handle(self, line):
        start = time.perf_counter()
        try:
            req = json.loads(line)
        except json.JSONDecodeError as e:
            raise RequestError(f"not JSON: {e}") from e
        if not isinstance(req, dict):
            raise RequestError("a request is a JSON object")
        t = number(req, "t", "")
        road = need(req, "road", "")
        lanes_msg = need(road, "lanes", "road.")
        if not isinstance(lanes_msg, list) or not lanes_msg:
            raise RequestError("invalid road.lanes: at least one lane")
        lanes = []
        for i, ln in enumerate(lanes_msg):
            c = number(ln, "center", f"road.lanes[{i}].")
            w = number(ln, "width", f"road.lanes[{i}].")
            if w <= 0.0:
                raise RequestError(f"invalid road.lanes[{i}].width = {w}: must be positive")
            lanes.append((c, w))
        ego = need(req, "ego", "")
        ex, ey = number(ego, "x", "ego."), number(ego, "y", "ego.")
        heading = number(ego, "heading", "ego.")
        vx = number(ego, "vx", "ego.")
        yaw_rate = number(ego, "yaw_rate", "ego.", 0.0)
        accel = number(ego, "accel", "ego.", 0.0)
        desired = number(req, "desired_speed", "")
        route_lane = req.get("target_lane")
        if route_lane is not None and (
            isinstance(route_lane, bool) or not isinstance(route_lane, int) or not 0 <= route_lane < len(lanes)
        ):
            raise RequestError(f"invalid target_lane = {route_lane!r}: must be null or a lane index")
        vehicles = req.get("vehicles", [])
        if not isinstance(vehicles, list):
            raise RequestError("invalid vehicles: must be a list")

        ep = self.episode
        if (
            ep is None
            or req.get("reset", False)
            or (ep.last_t is not None and t <= ep.last_t)
            or not ep.fits(lanes, ex, route_lane)
        ):
            ep = self.episode = Episode(self.args, lanes, ex, route_lane)
        ep.last_t = t

        obstacles = []
        for j, v in enumerate(vehicles):
            w = f"vehicles[{j}]."
            vid = need(v, "id", w)
            if isinstance(vid, bool) or not isinstance(vid, int) or vid < 0:
                raise RequestError(f"invalid {w}id = {vid!r}: must be a non-negative integer")
            obstacles.append(
                fp.predict_lane_following(
                    ep.road,
                    vid,
                    number(v, "x", w),
                    number(v, "y", w),
                    number(v, "heading", w),
                    number(v, "speed", w),
                    number(v, "length", w),
                    number(v, "width", w),
                    ep.horizon,
                    PRED_DT,
                )
            )
        kappa = yaw_rate / vx if vx > 1.0 else 0.0
        state = fp.EgoState(ex, ey, heading, vx, accel, kappa)
        t_step = time.perf_counter()
        out = ep.planner.step(t, state, obstacles, desired)
        step_ms = 1000.0 * (time.perf_counter() - t_step)

        tr = out.trajectory
        current = ep.lane_index(out.ego_lane) if out.ego_lane > 0 else min(
            range(len(lanes)), key=lambda i: abs(lanes[i][0] - ey)
        )
        points = []
        if len(tr.t) >= 2:
            ts, xs, ys, yaws = (np.asarray(a, dtype=float) for a in (tr.t, tr.x, tr.y, tr.yaw))
            vs, as_, ks = (np.asarray(a, dtype=float) for a in (tr.v, tr.a, tr.kappa))
            t0 = ts[0]
            wb = ep.vehicle.wheelbase
            for k in range(len(ts)):
                points.append(
                    {
                        "t": float(ts[k] - t0),
                        "x": float(xs[k]),
                        "y": float(ys[k]),
                        "heading": float(yaws[k]),
                        "speed": float(vs[k]),
                        "accel": float(as_[k]),
                        "steer": float(math.atan(wb * ks[k])),
                    }
                )
        end_y = points[-1]["y"] if points else ey
        target = min(range(len(lanes)), key=lambda i: abs(lanes[i][0] - end_y))
        fell_back = out.fallback or out.emergency or not out.success
        resp = {
            "status": "fallback" if fell_back else ("approximate" if out.degraded else "optimal"),
            "target_lane": target,
            "trajectory": points,
            "solve_ms": 0.0,
            "core_ms": float(out.stats.time_ms),
            "step_ms": step_ms,
            "current_lane": current,
            "accel_continuous": True,
            "peer": self.peer,
        }
        if fell_back:
            kind = "emergency_stop" if out.emergency else "previous_plan"
            if not out.success and not out.emergency and not out.fallback:
                kind = "none"
            rej = {k: v for k, v in out.stats.rejections.items() if v}
            resp["fallback"] = {"kind": kind, "reason": f"package fail-safe; rejections {rej}"}
        resp["solve_ms"] = 1000.0 * (time.perf_counter() - start)
        return resp


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--planner", default="fiss_plus", choices=["fiss_plus", "fiss", "fop", "fop_plus"])
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE")
    args = ap.parse_args(argv)
    adapter = Adapter(args)
    out = sys.stdout
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            resp = adapter.handle(line)
        except RequestError as e:
            resp = {"error": str(e)}
        except Exception as e:  # noqa: BLE001 - the service answers every line and keeps running
            resp = {"error": f"{type(e).__name__}: {e}"}
        out.write(json.dumps(resp, separators=(",", ":")) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
