"""Roads beyond the straight two-lane one (SPEC §14) through Python: a request on a bent
road with ``road.reference``, lanes with ``start``/``end`` and a ``route`` is answered along
the road, and the same as ``iaplan plan``; bad road fields raise ``RequestError`` naming
them; the type stubs document every road field of the request."""

import ast
import json
import math

import pytest

import iaplan
from conftest import PYTHON_DIR, strip_timing

R = 600.0  # radius of the bend [m]


def _bend(s0=200.0, arc=300.0, step=10.0):
    """A straight along +x for ``s0`` metres, then a left bend of radius R, every ``step`` m."""
    pts = [[s, 0.0] for s in range(0, int(s0) + 1, int(step))]
    n = int(arc / step)
    for i in range(1, n + 1):
        a = i * step / R
        pts.append([s0 + R * math.sin(a), R * (1.0 - math.cos(a))])
    return pts


def _at(s, d, s0=200.0):
    """World point and heading at station ``s`` (inside the bend), offset ``d`` to the left."""
    a = (s - s0) / R
    x = s0 + (R - d) * math.sin(a)
    y = R - (R - d) * math.cos(a)
    return x, y, a


def _request():
    x, y, psi = _at(260.0, 6.0)
    cx, cy, cpsi = _at(300.0, 6.0)
    return {
        "t": 0.0,
        "reset": True,
        "road": {
            "reference": _bend(),
            "lanes": [
                {"center": 2.0, "width": 4.0, "end": 450.0},
                {"center": 6.0, "width": 4.0},
            ],
            "route": {"lane": 1, "by_station": 400.0},
        },
        "ego": {"x": x, "y": y, "heading": psi, "vx": 25.0, "vy": 0.0, "yaw_rate": 25.0 / R,
                "steer": 0.0, "accel": 0.0},
        "vehicles": [{"id": 3, "x": cx, "y": cy, "heading": cpsi, "speed": 20.0,
                      "length": 4.8, "width": 1.9}],
        "desired_speed": 25.0,
        "target_lane": None,
    }


def test_a_request_on_a_bent_road_is_answered_along_it(cli, tmp_path):
    req = _request()
    resp = iaplan.Planner().plan(req)
    assert resp["status"] in ("optimal", "approximate"), resp["status"]
    traj = resp["trajectory"]
    assert len(traj) > 2
    for p in traj:
        # Distance from the bend's centre (200, R): the point stays between the road's edges
        # (offsets 0 and 8 m to the left of the line, radius R - d).
        r = math.hypot(p["x"] - 200.0, p["y"] - R)
        if p["x"] > 200.0:
            assert R - 8.0 <= r <= R, p
    # The heading turns with the road.
    assert traj[-1]["heading"] > traj[0]["heading"] + 0.05
    # The same answer as the command line.
    path = tmp_path / "bent.json"
    path.write_text(json.dumps(req))
    line = json.loads(cli("plan", path))
    assert strip_timing(line) == strip_timing(resp)


@pytest.mark.parametrize("path, value, field", [
    (("road", "reference"), [[0.0, 0.0]], "road.reference"),
    (("road", "reference"), [[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [20.0, 0.0]],
     "road.reference[2]"),
    (("road", "lanes", 0, "width"), 0.0, "road.lanes[0].width"),
    (("road", "route", "lane"), 7, "road.route.lane"),
    # Lane 0 ends at 450 m: it cannot be demanded by 900 m.
    (("road", "route"), {"lane": 0, "by_station": 900.0}, "road.route.by_station"),
])
def test_bad_road_fields_are_named(path, value, field):
    req = _request()
    node = req
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(iaplan.RequestError) as e:
        iaplan.Planner().plan(req)
    assert field in str(e.value), str(e.value)


def _stub_classes():
    tree = ast.parse((PYTHON_DIR / "pysrc" / "iaplan" / "_iaplan.pyi").read_text())
    out = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            out[node.name] = {
                "fields": {s.target.id for s in node.body if isinstance(s, ast.AnnAssign)},
                "bases": [b.id for b in node.bases if isinstance(b, ast.Name)],
                "doc": ast.get_docstring(node) or "",
            }
    return out


def test_the_stubs_document_the_road_fields():
    c = _stub_classes()

    def fields(name):
        own = set(c[name]["fields"])
        for b in c[name]["bases"]:
            if b in c:
                own |= fields(b)
        return own

    assert fields("Lane") == {"center", "width", "start", "end"}
    assert fields("Route") == {"lane", "by_station"}
    assert fields("Road") == {"lanes", "reference", "route"}
    for name in ("Lane", "Route", "Road"):
        assert c[name]["doc"], name
    # The request's documentation names them, and they are what the service accepts: a
    # request built from exactly these keys is answered (above).
    req = _request()
    assert set(req["road"]) == fields("Road")
    assert set(req["road"]["lanes"][0]) <= fields("Lane")
    assert set(req["road"]["route"]) == fields("Route")
