"""The planning service through Python against the command line: the SPEC §10 round trip on
S1 byte for byte, malformed requests, and a 30 s closed-loop episode through `Service` and
`iaplan serve` side by side."""

import json
import math
import subprocess
import threading
import time

import pytest

import iaplan
from conftest import assert_timings_present, mask_timing_text, strip_timing


@pytest.fixture(scope="module")
def s1_text(cli):
    return cli("plan", "--s1")


def test_s1_request_is_the_commands(s1_text):
    assert iaplan.s1_request() == json.loads(s1_text)


def test_s1_round_trip_equals_iaplan_plan_byte_for_byte(cli, s1_text, tmp_path):
    path = tmp_path / "s1.json"
    path.write_text(s1_text)
    line = cli("plan", path)
    assert line.endswith("\n") and line.count("\n") == 1
    ours = iaplan.Planner().plan_json(s1_text)
    # Equal bytes once the five wall-clock values (solve_ms and the four stage timings) are
    # set to 0; nothing else is masked.
    (a, na), (b, nb) = mask_timing_text(line.rstrip("\n")), mask_timing_text(ours)
    assert na == nb == 5
    assert a == b
    # The dict interface: the same response as json.loads of the command's line.
    resp = iaplan.Planner().plan(json.loads(s1_text))
    assert strip_timing(resp) == strip_timing(json.loads(line))
    assert_timings_present(resp)
    assert resp["status"] == "optimal" and resp["target_lane"] == 0
    assert len(resp["trajectory"]) == 21
    assert resp["trajectory"][-1]["t"] == pytest.approx(10.0)
    # The merge: ends in the right lane between car1 (23 m/s) and car2 (25 m/s).
    end = resp["trajectory"][-1]
    assert abs(end["y"] - 2.0) < 0.5 and 23.0 <= end["speed"] <= 25.5


def _s1():
    return iaplan.s1_request()


def _with(path, value):
    req = _s1()
    node = req
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return req


MALFORMED = [
    (_with(["ego", "vx"], -3.0), "ego.vx = -3"),
    (_with(["ego", "vx"], "fast"), "ego.vx"),
    (_with(["ego", "vx"], float("nan")), "ego.vx = NaN"),
    (_with(["ego", "heading"], float("inf")), "ego.heading = inf"),
    (_with(["road", "lanes"], []), "road.lanes"),
    (_with(["road", "lanes", 1, "width"], 0.0), "road.lanes[1].width = 0"),
    (_with(["vehicles", 2, "speed"], -1.0), "vehicles[2].speed = -1"),
    (_with(["vehicles", 0, "length"], None), "vehicles[0].length"),
    (_with(["vehicles", 1, "id"], -4), "vehicles[1].id"),
    ({k: v for k, v in _s1().items() if k != "desired_speed"}, "desired_speed"),
    ({k: v for k, v in _s1().items() if k != "ego"}, "ego"),
    (_with(["target_lane"], 7), "target_lane"),
]


@pytest.mark.parametrize("request_, field", MALFORMED, ids=[f for _, f in MALFORMED])
def test_malformed_requests_raise_naming_the_field(request_, field):
    for planner in (iaplan.Planner(), iaplan.Service()):
        with pytest.raises(iaplan.RequestError) as e:
            planner.plan(request_)
        assert field in str(e.value), str(e.value)
    assert issubclass(iaplan.RequestError, ValueError)


def test_non_dict_request_is_a_type_error():
    with pytest.raises(TypeError, match="dict"):
        iaplan.Planner().plan([1, 2, 3])


def test_error_lines_are_the_services(iaplan_bin, s1_text):
    good = json.dumps(json.loads(s1_text))
    lines = [good[: len(good) // 2], "[1, 2, 3]", '{"t": 1.0}',
             good.replace('"vx": 30.0', '"vx": -5.0')]
    assert '"vx": -5.0' in lines[-1]
    out = subprocess.run([str(iaplan_bin), "serve"], input="\n".join(lines) + "\n",
                         capture_output=True, text=True, check=True).stdout.splitlines()
    service = iaplan.Service()
    ours = [service.handle_line(l) for l in lines]
    assert ours == out
    assert all("error" in json.loads(l) for l in ours)
    assert "ego.vx = -5" in ours[-1]
    with pytest.raises(iaplan.RequestError, match="malformed request"):
        service.plan_json(lines[0])


def test_settings_are_checked_by_name():
    with pytest.raises(iaplan.SettingsError, match="max_iterz"):
        iaplan.Planner({"max_iterz": 3})
    with pytest.raises(iaplan.SettingsError, match="dt = -1"):
        iaplan.Service({"dt": -1.0})
    with pytest.raises(iaplan.SettingsError, match="collision_mode"):
        iaplan.Planner({"collision_mode": "circles"})
    # A setting that changes the plan: a shorter horizon gives a shorter trajectory.
    resp = iaplan.Planner({"horizon_steps": 10}).plan(_s1())
    assert len(resp["trajectory"]) == 11


def rect_gap(a, b):
    """Separation of two oriented rectangles (cx, cy, heading, half length, half width) along
    the best of their four axes (the separating-axis measure of tests/common/check.rs):
    positive when apart, negative when they overlap."""
    def axes(r):
        c, s = math.cos(r[2]), math.sin(r[2])
        return [(c, s), (-s, c)]

    def radius(r, ax, n):
        return (r[3] * abs(ax[0][0] * n[0] + ax[0][1] * n[1])
                + r[4] * abs(ax[1][0] * n[0] + ax[1][1] * n[1]))

    aa, ba = axes(a), axes(b)
    dx, dy = b[0] - a[0], b[1] - a[1]
    return max(abs(dx * n[0] + dy * n[1]) - radius(a, aa, n) - radius(b, ba, n)
               for n in aa + ba)


def test_rect_gap_known_answers():
    assert rect_gap((0, 0, 0, 2.4, 0.95), (10, 0, 0, 2.4, 0.95)) == pytest.approx(5.2)
    assert rect_gap((0, 0, 0, 2.4, 0.95), (0, 4, 0, 2.4, 0.95)) == pytest.approx(2.1)
    assert rect_gap((0, 0, 0, 2.4, 0.95), (1, 0.5, 0.3, 2.4, 0.95)) < 0.0


def _request(t, ego, cars, reset):
    x, y, heading, speed, steer, accel = ego
    return {
        "t": t, "reset": reset,
        "road": {"lanes": [{"center": 2.0, "width": 4.0}, {"center": 6.0, "width": 4.0}]},
        "ego": {"x": x, "y": y, "heading": heading, "vx": speed, "vy": 0.0, "yaw_rate": 0.0,
                "steer": steer, "accel": accel},
        "vehicles": [{"id": c["id"], "x": c["x"], "y": c["y"], "heading": 0.0,
                      "speed": c["speed"], "length": 4.8, "width": 1.9} for c in cars],
        "desired_speed": 33.3,
        "target_lane": None,
    }


def test_a_30_s_episode_through_the_service_as_through_iaplan_serve(iaplan_bin):
    """tests/cli_serve.rs's episode (E2 seed 3 traffic, a client plant that follows each plan
    exactly), through `iaplan.Service` and `iaplan serve` at once: every answer equal but for
    the timings, the ego never touches a car, progresses, and falls back at most 6 times."""
    serve = subprocess.Popen([str(iaplan_bin), "serve"], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    service = iaplan.Service()
    scenario = iaplan.scenario("e2", 3)
    scenario["road"]["length"] = 1e4
    traffic = iaplan.Traffic(scenario)
    ego = [0.0, 2.0, 0.0, 25.0, 0.0, 0.0]
    statuses, min_gap = {}, math.inf
    try:
        for i in range(300):
            t = 0.1 * i
            cars = traffic.observe(ego[0], 300.0, 100.0)
            req = _request(t, ego, cars, i == 0)
            serve.stdin.write(json.dumps(req) + "\n")
            serve.stdin.flush()
            theirs = json.loads(serve.stdout.readline())
            r = service.plan(req)
            assert strip_timing(r) == strip_timing(theirs), f"t = {t}"
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            p0, p1 = r["trajectory"][0], r["trajectory"][1]
            lerp = lambda k: p0[k] + 0.2 * (p1[k] - p0[k])
            body = {"x": ego[0], "y": ego[1], "heading": ego[2], "speed": ego[3],
                    "length": 4.8, "width": 1.875}
            ego = [lerp("x"), lerp("y"), lerp("heading"), lerp("speed"), lerp("steer"),
                   p0["accel"]]
            traffic.step(t, 0.1, body)
            er = (ego[0], ego[1], ego[2], 2.4, 0.9375)
            for c in traffic.cars:
                min_gap = min(min_gap, rect_gap(er, (c["x"], c["y"], c["heading"], 2.4, 0.95)))
    finally:
        serve.stdin.close()
        assert serve.wait(timeout=30) == 0
    print(f"30 s through the service: statuses {statuses}, smallest gap {min_gap:.2f} m, "
          f"ego at x = {ego[0]:.0f} m")
    assert min_gap > 0.0
    assert ego[0] > 600.0
    assert statuses.get("fallback", 0) <= 6, statuses


def test_the_gil_is_released_while_simulating():
    """A Python thread keeps running while another is inside one long native call."""
    done = threading.Event()
    result = {}

    def work():
        result["summary"] = iaplan.run(iaplan.scenario("s1"))
        done.set()

    th = threading.Thread(target=work)
    ticks = 0
    th.start()
    time.sleep(0.05)
    while not done.is_set():
        ticks += 1
    th.join()
    assert result["summary"]["plans"] > 100
    # Held for the whole call, the GIL would have let this loop run only before and after it.
    assert ticks > 10_000, ticks
