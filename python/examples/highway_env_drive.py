"""The IA planner drives the ego of highway-env's `highway-v0`, beside highway-env's own IDM
vehicle on the same seeds.

    python/.venv/bin/python python/examples/highway_env_drive.py --seeds 0..10

Interface: highway-env's *continuous actions* (`ContinuousAction`: acceleration and front
steering angle, held for one policy step). highway-env has no trajectory input, so the example
follows each plan itself: every 0.1 s (policy frequency 10 Hz, simulation 30 Hz) it sends the
scene to an `iaplan.Service` as a SPEC §10 request, then steers towards the plan's position
one second ahead (pure pursuit, converted to highway-env's kinematic bicycle) and commands the
plan's first acceleration.

Frames: highway-env's y axis points to the right of the driving direction (lane 0 is the
leftmost); the request's points to the left with lanes listed from the right, so y and every
angle change sign on the way in and out.

The reference is highway-env's `IDMVehicle` (IDM following, MOBIL lane changes) put in the
ego's place at the start, with the planner's desired speed as its target speed; the traffic is
the same `highway-v0` traffic (same seed). Reported per driver: crashes (highway-env's own
collision check), distance along the road, and speed.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

import gymnasium
import highway_env  # noqa: F401  (registers the environments)
import numpy as np
from highway_env.vehicle.behavior import IDMVehicle

import iaplan

POLICY_HZ = 10
SIM_HZ = 30
ACCEL_RANGE = (-8.0, 8.0)
STEER_RANGE = (-math.pi / 4, math.pi / 4)


def make_env(duration: float, density: float = 1.0):
    config = {
        "vehicles_density": density,
        "action": {
            "type": "ContinuousAction",
            "acceleration_range": list(ACCEL_RANGE),
            "steering_range": list(STEER_RANGE),
        },
        "policy_frequency": POLICY_HZ,
        "simulation_frequency": SIM_HZ,
        "duration": duration,
    }
    return gymnasium.make("highway-v0", config=config)


class Frames:
    """highway-env's frame (y to the right) <-> the request's (y to the left)."""

    def __init__(self, env):
        lanes = env.unwrapped.road.network.lanes_list()
        self.lanes = sorted(
            ({"center": -float(l.position(0.0, 0.0)[1]), "width": float(l.width_at(0.0))}
             for l in lanes),
            key=lambda l: l["center"],
        )

    @staticmethod
    def y(y_he: float) -> float:
        return -float(y_he)


class IaplanDriver:
    """One episode's client of the planning service."""

    def __init__(self, env, desired_speed: float):
        self.env = env.unwrapped
        self.frames = Frames(env)
        self.desired = desired_speed
        self.service = iaplan.Service()
        self.ids: dict[int, int] = {}
        self.steer_plan = 0.0  # the planner's own steering state, from its last plan
        self.accel = 0.0
        self.steer_cmd = 0.0
        self.plan_ms: list[float] = []
        self.statuses: dict[str, int] = {}

    def _id(self, v) -> int:
        return self.ids.setdefault(id(v), len(self.ids) + 1)

    def request(self, t: float, reset: bool) -> dict:
        ego = self.env.vehicle
        x, y = ego.position
        beta = math.atan(0.5 * math.tan(self.steer_cmd))
        vehicles = []
        for v in self.env.road.vehicles:
            if v is ego or not (x - 100.0 <= v.position[0] <= x + 300.0):
                continue
            vehicles.append({
                "id": self._id(v), "x": float(v.position[0]), "y": Frames.y(v.position[1]),
                "heading": -float(v.heading), "speed": max(0.0, float(v.speed)),
                "length": float(v.LENGTH), "width": float(v.WIDTH),
            })
        return {
            "t": t, "reset": reset,
            "road": {"lanes": self.frames.lanes},
            "ego": {
                "x": float(x), "y": Frames.y(y), "heading": -float(ego.heading),
                "vx": max(0.0, float(ego.speed) * math.cos(beta)),
                "vy": -float(ego.speed) * math.sin(beta),
                "yaw_rate": -float(ego.speed) * math.sin(beta) / (ego.LENGTH / 2),
                "steer": self.steer_plan, "accel": self.accel,
                "length": float(ego.LENGTH), "width": float(ego.WIDTH),
            },
            "vehicles": vehicles,
            "desired_speed": self.desired,
            "target_lane": None,
        }

    def act(self, t: float, reset: bool) -> np.ndarray:
        resp = self.service.plan(self.request(t, reset))
        self.plan_ms.append(resp["solve_ms"])
        self.statuses[resp["status"]] = self.statuses.get(resp["status"], 0) + 1
        traj = resp["trajectory"]
        ego = self.env.vehicle
        # Longitudinal: the plan's acceleration over its first step.
        self.accel = float(np.clip(traj[0]["accel"], *ACCEL_RANGE))
        # Lateral: pure pursuit of the plan's point 1 s ahead, in highway-env's frame.
        look = 1.0
        k = min(int(look / (traj[1]["t"] - traj[0]["t"])), len(traj) - 1)
        tx, ty = traj[k]["x"], -traj[k]["y"]
        x, y = ego.position
        beta = math.atan(0.5 * math.tan(self.steer_cmd))
        dist = math.hypot(tx - x, ty - y)
        alpha = math.atan2(ty - y, tx - x) - (ego.heading + beta)
        curvature = 2.0 * math.sin(alpha) / max(dist, 1.0)
        beta_cmd = math.asin(float(np.clip(curvature * ego.LENGTH / 2, -1.0, 1.0)))
        self.steer_cmd = float(np.clip(math.atan(2.0 * math.tan(beta_cmd)), *STEER_RANGE))
        # The planner's own steering state 0.1 s on, for the next request.
        w = (1.0 / POLICY_HZ) / (traj[1]["t"] - traj[0]["t"])
        self.steer_plan = traj[0]["steer"] + w * (traj[1]["steer"] - traj[0]["steer"])
        lo_a, hi_a = ACCEL_RANGE
        lo_s, hi_s = STEER_RANGE
        return np.array([2 * (self.accel - lo_a) / (hi_a - lo_a) - 1,
                         2 * (self.steer_cmd - lo_s) / (hi_s - lo_s) - 1], dtype=np.float32)


def episode(seed: int, driver: str, duration: float, desired: float, density: float) -> dict:
    env = make_env(duration, density)
    env.reset(seed=seed)
    u = env.unwrapped
    ego = u.vehicle
    if driver == "idm":
        ref = IDMVehicle(u.road, ego.position, ego.heading, ego.speed, target_speed=desired)
        u.road.vehicles[u.road.vehicles.index(ego)] = ref
        u.controlled_vehicles = [ref]
        ego, client = ref, None
    else:
        client = IaplanDriver(env, desired)
    x0 = float(ego.position[0])
    speeds, crashed, offroad_steps, steps = [], False, 0, 0
    t0 = time.perf_counter()
    for i in range(int(round(duration * POLICY_HZ))):
        action = client.act(i / POLICY_HZ, i == 0) if client else None
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        speeds.append(float(u.vehicle.speed))
        offroad_steps += 0 if u.vehicle.on_road else 1
        if info.get("crashed") or u.vehicle.crashed:
            crashed = True
            break
        if terminated or truncated:
            break
    wall = time.perf_counter() - t0
    env.close()
    row = {
        "seed": seed, "driver": driver, "crashed": crashed,
        "simulated_s": steps / POLICY_HZ,
        "distance_m": float(u.vehicle.position[0]) - x0,
        "mean_speed": statistics.fmean(speeds), "min_speed": min(speeds),
        "offroad_s": offroad_steps / POLICY_HZ, "wall_s": wall,
    }
    if client:
        ms = sorted(client.plan_ms)
        row.update({
            "plans": len(ms), "plan_p50_ms": ms[len(ms) // 2],
            "plan_p99_ms": ms[min(len(ms) - 1, int(0.99 * len(ms)))],
            "fallbacks": client.statuses.get("fallback", 0),
        })
    return row


def parse_seeds(text: str) -> range:
    a, _, b = text.partition("..")
    return range(int(a), int(b)) if b else range(int(a), int(a) + 1)


def summarise(rows: list[dict], driver: str) -> dict:
    r = [x for x in rows if x["driver"] == driver]
    out = {
        "episodes": len(r),
        "crashes": sum(x["crashed"] for x in r),
        "distance_m_mean": statistics.fmean(x["distance_m"] for x in r),
        "distance_m_min": min(x["distance_m"] for x in r),
        "mean_speed": statistics.fmean(x["mean_speed"] for x in r),
        "min_speed": min(x["min_speed"] for x in r),
        "offroad_s": sum(x["offroad_s"] for x in r),
    }
    if driver == "iaplan":
        out["fallbacks"] = sum(x["fallbacks"] for x in r)
        out["plan_p50_ms_median"] = statistics.median(x["plan_p50_ms"] for x in r)
        out["plan_p99_ms_max"] = max(x["plan_p99_ms"] for x in r)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0..10", help="half-open seed range A..B (default 0..10)")
    ap.add_argument("--duration", type=float, default=40.0, help="episode length [s] (default 40)")
    ap.add_argument("--desired-speed", type=float, default=30.0,
                    help="the planner's desired speed and the IDM's target speed [m/s]")
    ap.add_argument("--density", type=float, default=1.0,
                    help="highway-v0's vehicles_density (default 1, the environment's own)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    seeds = parse_seeds(a.seeds)
    rows = []
    for seed in seeds:
        for driver in ("iaplan", "idm"):
            rows.append(episode(seed, driver, a.duration, a.desired_speed, a.density))
            if not a.json:
                r = rows[-1]
                print(f"  seed {seed:3d} {driver:7s} crashed {str(r['crashed']):5s} "
                      f"distance {r['distance_m']:7.1f} m  mean speed {r['mean_speed']:5.2f} m/s",
                      file=sys.stderr)
    result = {
        "env": "highway-v0", "seeds": list(seeds), "duration_s": a.duration,
        "desired_speed": a.desired_speed, "vehicles_density": a.density, "policy_hz": POLICY_HZ, "simulation_hz": SIM_HZ,
        "drivers": {d: summarise(rows, d) for d in ("iaplan", "idm")},
        "per_seed": rows,
    }
    if a.json:
        print(json.dumps(result))
        return 0
    ia, idm = result["drivers"]["iaplan"], result["drivers"]["idm"]
    print(f"highway-env highway-v0 (vehicles_density {a.density:g}), seeds {a.seeds}, "
          f"{a.duration:.0f} s each, desired speed {a.desired_speed:.0f} m/s "
          f"(continuous actions, {POLICY_HZ} Hz)")
    print("| driver | crashes | distance mean [m] | distance min [m] | mean speed [m/s] | min speed [m/s] |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, s in (("iaplan (IA planner)", ia), ("highway-env IDMVehicle", idm)):
        print(f"| {name} | {s['crashes']}/{s['episodes']} | {s['distance_m_mean']:.1f} | "
              f"{s['distance_m_min']:.1f} | {s['mean_speed']:.2f} | {s['min_speed']:.2f} |")
    print(f"iaplan: {ia['fallbacks']} fallbacks; plan p50 {ia['plan_p50_ms_median']:.2f} ms "
          f"(median over episodes), p99 worst {ia['plan_p99_ms_max']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
