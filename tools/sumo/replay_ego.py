"""Replays the ego of one `iaplan sumo` episode in SUMO and prints what SUMO's cars saw.

    tools/sumo/.venv/bin/python tools/sumo/replay_ego.py out/sumo-0 --from 29.5 --to 32.5 \
        --watch traffic.159,traffic.155 [--remove traffic.155@29.0] [--replace-at-crossing]

It starts SUMO on the episode's own files (highway.sumocfg, written by `iaplan sumo` for the
built-in highway), with the same options and seed, warms up, inserts the ego as `iaplan sumo`
does, and moves it along the trace's ego rows with the same TraCI commands (moveToXY with
keepRoute = 2 and setSpeed; while its body straddles a lane line, moveTo on the lane it is
leaving and setLateralLanePosition, unless the episode ran with `--no-lane-hold` and so
does the replay; the re-placement once its body is wholly inside a new lane).
Unchanged, it reproduces the episode: it says so by comparing every car's acceleration with
the trace's. For the watched SUMO ids it prints, every step of the window, the lane, speed,
acceleration, SUMO's leader (getLeader) and the LC2013 lane-change state to the right and to
the left (bit names of SUMO's LaneChangeAction). `--remove ID@T` takes a car out at episode
time T; `--replace-at-crossing` also re-places the ego when its centre crosses a lane line
(what-if experiments: the ego still drives the recorded path, the traffic then differs).
"""

import argparse
import csv
import glob
import json
import math
import os
import sys
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
TOOLS = glob.glob(os.path.join(HERE, ".venv", "lib", "python*", "site-packages", "sumo", "tools"))
if not TOOLS:
    sys.exit("no SUMO in tools/sumo/.venv: run bash tools/sumo/setup.sh")
sys.path.insert(0, TOOLS[0])
import traci  # noqa: E402

STEP = 0.1
LCA = [
    (1, "STAY"), (2, "LEFT"), (4, "RIGHT"), (8, "STRATEGIC"), (16, "COOPERATIVE"),
    (32, "SPEEDGAIN"), (64, "KEEPRIGHT"), (128, "TRACI"), (256, "URGENT"),
    (512, "BLOCKED_BY_LEFT_LEADER"), (1024, "BLOCKED_BY_LEFT_FOLLOWER"),
    (2048, "BLOCKED_BY_RIGHT_LEADER"), (4096, "BLOCKED_BY_RIGHT_FOLLOWER"),
    (8192, "OVERLAPPING"), (16384, "INSUFFICIENT_SPACE"), (1 << 30, "NO_LANE"),
]


def lca(state):
    return "|".join(n for b, n in LCA if state & b) or "NONE"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="the episode's output directory")
    ap.add_argument("--from", dest="t0", type=float, default=0.0)
    ap.add_argument("--to", dest="t1", type=float, default=1e9)
    ap.add_argument("--watch", default="", help="SUMO vehicle ids, comma-separated")
    ap.add_argument("--remove", default="", help="ID@T: remove vehicle ID at episode time T")
    ap.add_argument("--replace-at-crossing", action="store_true")
    ap.add_argument("--no-lane-hold", action="store_true",
                    help="the episode ran with --no-lane-hold: always moveToXY")
    a = ap.parse_args()
    summary = json.load(open(os.path.join(a.run, "summary.json")))
    if summary.get("driver") != "ia" or summary.get("scenario") != "sumo-highway":
        sys.exit("needs an IA episode on the built-in highway")
    rows = list(csv.DictReader(open(os.path.join(a.run, "trace.csv"))))
    key = lambda t: int(round(float(t) / STEP))
    ego = {key(r["t"]): r for r in rows if r["id"] == "0"}
    accel = {(key(r["t"]), r["id"]): float(r["accel"]) for r in rows if r["id"] != "0"}
    fronts = {}
    for r in rows:
        if r["id"] != "0":
            h, half = float(r["heading"]), 0.5 * float(r["length"])
            fronts.setdefault(key(r["t"]), {})[(key(r["t"]), r["id"])] = (
                float(r["x"]) + half * math.cos(h), float(r["y"]) + half * math.sin(h))
    # The frame of `sumo::run::road_from_lanes`: lane 0's right edge at y = 0.
    net = ET.parse(os.path.join(a.run, "highway.net.xml"))
    lanes = sorted(
        (int(l.get("index")), l) for l in net.iter("lane") if l.get("id").startswith("A0B0_")
    )
    l0 = lanes[0][1]
    p0 = [tuple(map(float, p.split(","))) for p in l0.get("shape").split()]
    oy = p0[0][1] - 0.5 * float(l0.get("width", "3.2"))
    bands = []
    for _, l in lanes:
        y = float(l.get("shape").split()[0].split(",")[1]) - oy
        w = float(l.get("width", "3.2"))
        bands.append((y - 0.5 * w, y + 0.5 * w))
    sumo = os.path.join(HERE, ".venv", "bin", "sumo")
    traci.start([
        sumo, "-c", os.path.join(a.run, "highway.sumocfg"), "--step-length", "0.1",
        "--seed", str(summary["seed"]), "--lanechange.duration", "3", "--collision.action", "warn",
        "--collision.mingap-factor", "0", "--collision.check-junctions", "true",
        "--time-to-teleport", "-1", "--no-step-log", "true", "--duration-log.disable", "true",
    ], stdout=open(os.devnull, "w"))
    length = float(p0[-1][0] - p0[0][0])
    traci.simulationStep(length / 25.0 + 20.0)
    traci.vehicle.add("ego", "r_ego", typeID="ego", depart="now", departLane="free",
                      departPos="base", departSpeed="max")
    while True:
        traci.simulationStep()
        try:
            traci.vehicle.getRoadID("ego")
            break
        except traci.TraCIException:
            pass
    inserted = traci.simulation.getTime()
    if abs(inserted - summary["inserted_at_s"]) > 1e-6:
        sys.exit(f"inserted at {inserted} s, the episode at {summary['inserted_at_s']} s")
    vmax = 45.0
    for cmd in (lambda: traci.vehicle.setSpeedMode("ego", 0), lambda: traci.vehicle.setLaneChangeMode("ego", 0),
                lambda: traci.vehicle.setMaxSpeed("ego", vmax), lambda: traci.vehicle.setType("ego", "ego_controlled")):
        cmd()
    remove_id, remove_k = None, None
    if a.remove:
        remove_id, t = a.remove.split("@")
        remove_k = key(t)
    ids = {}  # SUMO id -> trace id

    def holding(y, half):
        for i, (lo, hi) in enumerate(bands):
            if y - half >= lo and y + half <= hi:
                return i
        return None

    def lane_of(y):
        return min(range(len(bands)), key=lambda i: abs(0.5 * (bands[i][0] + bands[i][1]) - y))

    clean = None
    prev_front = None
    worst = 0.0
    compared = 0
    k = 0
    while k + 1 in ego:
        nx = ego[k + 1]
        cx, cy, h, length_e = (float(nx[c]) for c in ("x", "y", "heading", "length"))
        fx, fy = cx + 0.5 * length_e * math.cos(h), cy + 0.5 * length_e * math.sin(h) + oy
        ang = (90.0 - math.degrees(h)) % 360.0
        v = max(float(nx["speed"]), 0.0)
        # The rectangle's extent across the road (geometry::Rect::y_extent).
        half = 0.5 * (length_e * abs(math.sin(h)) + float(nx["width"]) * abs(math.cos(h)))
        hold = holding(cy, half)
        held = (not a.no_lane_hold and hold is None and clean is not None and prev_front is not None
                and cy - half < bands[clean][1] and cy + half > bands[clean][0])
        changed = hold is not None and clean is not None and hold != clean
        if hold is not None:
            clean = hold
        crossing = a.replace_at_crossing and lane_of(float(ego[k]["y"])) != lane_of(cy)
        if changed or crossing:
            lane = hold if hold is not None else lane_of(cy)
            traci.vehicle.remove("ego", 3)
            traci.vehicle.add("ego", "r_ego", typeID="ego_controlled", depart="now", departLane=str(lane),
                              departPos=str(max(fx - p0[0][0], length_e)), departSpeed=str(min(v, vmax)))
            traci.vehicle.setMaxSpeed("ego", vmax)
            print(f"{(k + 1) * STEP:.1f} s: the ego re-placed on lane {lane}")
        if held and not (changed or crossing):
            # As `iaplan sumo`: SUMO's lane position now plus the front bumper's advance, less
            # the step SUMO then drives; the front's offset from the held lane's centre.
            pos = traci.vehicle.getLanePosition("ego") + (fx - prev_front)
            traci.vehicle.moveTo("ego", f"A0B0_{clean}", pos - v * STEP)
            traci.vehicle.setLateralLanePosition("ego", (fy - oy) - 0.5 * sum(bands[clean]))
        else:
            traci.vehicle.moveToXY("ego", "", -1, fx, fy, ang, 2, 100)
        traci.vehicle.setSpeed("ego", v)
        prev_front = fx
        if changed or crossing:
            traci.vehicle.setSpeedMode("ego", 0)
            traci.vehicle.setLaneChangeMode("ego", 0)
        if remove_id is not None and k == remove_k:
            traci.vehicle.remove(remove_id, 3)
            print(f"{k * STEP:.1f} s: removed {remove_id}")
        traci.simulationStep()
        k += 1
        t = k * STEP
        ex, ey = traci.vehicle.getPosition("ego")
        if abs(ex - fx) > 1e-6 or abs(ey - fy) > 1e-6:
            print(f"{t:.1f} s: SUMO has the ego {math.hypot(ex - fx, ey - fy):.3g} m from the trace")
        for vid in traci.vehicle.getIDList():
            if vid == "ego":
                continue
            x, y = traci.vehicle.getPosition(vid)
            if vid not in ids:
                # The trace row at this step whose front bumper is where SUMO has this car.
                for (kk, tid), r in fronts.get(k, {}).items():
                    if abs(r[0] - x) < 1e-4 and abs(r[1] - (y - oy)) < 1e-4:
                        ids[vid] = tid
                        break
            tid = ids.get(vid)
            if tid is not None and (k, tid) in accel:
                worst = max(worst, abs(traci.vehicle.getAcceleration(vid) - accel[(k, tid)]))
                compared += 1
        if a.t0 <= t + 1e-9 <= a.t1 + 1e-9:
            line = f"{t:.1f} ego lane {traci.vehicle.getLaneIndex('ego')} y {cy:.2f}"
            for w in filter(None, a.watch.split(",")):
                try:
                    ld = traci.vehicle.getLeader(w, 200.0)
                    right = traci.vehicle.getLaneChangeState(w, -1)[1]
                    left = traci.vehicle.getLaneChangeState(w, 1)[1]
                    lead = f"{ld[0]} at {ld[1]:.1f} m" if ld else "none"
                    line += (f" | {w} (trace id {ids.get(w, '?')}): lane {traci.vehicle.getLaneIndex(w)}"
                             f" v {traci.vehicle.getSpeed(w):.2f} a {traci.vehicle.getAcceleration(w):.2f}"
                             f" leader {lead} right {lca(right)} left {lca(left)}")
                except traci.TraCIException:
                    line += f" | {w}: gone"
            print(line)
    traci.close()
    print(f"compared {compared} accelerations with the trace: largest difference {worst:.3g} m/s²")


if __name__ == "__main__":
    main()
