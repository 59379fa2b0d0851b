//! Bounded work per request (SPEC §10): a request that repeats the same 30 cars fifty times
//! (1500 entries, duplicate ids) is refused naming the repeated entry, and a request with
//! 1500 distinct cars is planned around at most `MAX_VEHICLES_PER_LANE` per lane, the nearest
//! first. The work is asserted as counts (vehicles considered, trajectory points), never as
//! wall-clock time.

use std::io::Write;
use std::process::{Command, Stdio};

use iaplan::planner::PlannerSettings;
use iaplan::scene::generate::dense_two_lane;
use iaplan::service::{Request, Service, MAX_VEHICLES_PER_LANE};
use iaplan::vehicle::VehicleParams;
use serde_json::{json, Value};

/// The request of a seeded 30-car dense scene, its vehicle list repeated `times` times; with
/// `distinct`, each copy gets its own ids and sits 400 m further down the road.
fn repeated_request(times: usize, distinct: bool) -> Value {
    let scene = dense_two_lane(7, 30);
    assert_eq!(scene.vehicles.len(), 30);
    let mut vehicles = Vec::new();
    for copy in 0..times {
        for v in &scene.vehicles {
            let (id, dx) = if distinct {
                (v.id + 1000 * copy as u64, 400.0 * copy as f64)
            } else {
                (v.id, 0.0)
            };
            vehicles.push(json!({
                "id": id, "x": v.x + dx, "y": v.y, "heading": v.heading, "speed": v.speed,
                "length": v.length, "width": v.width
            }));
        }
    }
    let e = scene.ego;
    json!({
        "t": 0.0,
        "road": {"lanes": [{"center": 2.0, "width": 4.0}, {"center": 6.0, "width": 4.0}]},
        "ego": {"x": e[0] - 0.295, "y": e[1], "heading": e[2], "vx": e[4], "vy": 0.0,
                "yaw_rate": 0.0, "steer": 0.0, "accel": 0.0},
        "vehicles": vehicles,
        "desired_speed": 30.0,
        "target_lane": null
    })
}

/// Answers one request through `iaplan serve`, from the outside.
fn serve_one(line: &str) -> Value {
    let mut child = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("serve")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("iaplan serve starts");
    {
        let mut stdin = child.stdin.take().unwrap();
        writeln!(stdin, "{line}").unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one answer line: {text}");
    serde_json::from_str(text.trim()).unwrap()
}

#[test]
fn the_same_30_cars_fifty_times_is_an_error_naming_the_repeated_entry() {
    let req = repeated_request(50, false);
    assert_eq!(req["vehicles"].as_array().unwrap().len(), 1500);
    let answer = serve_one(&req.to_string());
    let err = answer["error"].as_str().expect("an error line");
    assert!(
        err.contains("vehicles[30].id") && err.contains("repeats vehicles[0].id"),
        "{err}"
    );
}

#[test]
fn fifteen_hundred_distinct_cars_are_planned_around_the_nearest_per_lane() {
    let req = repeated_request(50, true);
    let answer = serve_one(&req.to_string());
    assert!(answer.get("error").is_none(), "{answer}");
    let considered = answer["vehicles_considered"].as_u64().unwrap() as usize;
    assert!(
        considered <= 2 * MAX_VEHICLES_PER_LANE,
        "{considered} vehicles considered"
    );
    assert!(considered >= MAX_VEHICLES_PER_LANE, "{considered}");
    let warnings: Vec<&str> = answer["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains(&format!("{} of the 1500 vehicles", 1500 - considered))),
        "{warnings:?}"
    );
    let traj = answer["trajectory"].as_array().unwrap();
    assert_eq!(traj.len(), 21);
    for p in traj {
        for k in ["t", "x", "y", "heading", "speed", "accel", "steer"] {
            assert!(p[k].as_f64().unwrap().is_finite(), "{k}: {p}");
        }
    }
}

#[test]
fn the_cap_keeps_the_nearest_vehicles_of_each_lane() {
    let req = Request::parse(&repeated_request(50, true).to_string()).unwrap();
    req.validate().unwrap();
    let (kept, left_out) = req.considered(MAX_VEHICLES_PER_LANE);
    assert_eq!(kept.len() + left_out, 1500);
    for lane_y in [2.0, 6.0] {
        let dist = |x: f64| (x - req.ego.x).abs();
        let mut all: Vec<f64> = req
            .vehicles
            .iter()
            .filter(|v| v.y == lane_y)
            .map(|v| dist(v.x))
            .collect();
        all.sort_by(f64::total_cmp);
        let mut got: Vec<f64> = kept
            .iter()
            .filter(|v| v.y == lane_y)
            .map(|v| dist(v.x))
            .collect();
        got.sort_by(f64::total_cmp);
        assert_eq!(got.len(), MAX_VEHICLES_PER_LANE.min(all.len()));
        assert_eq!(got, all[..got.len()], "lane at y = {lane_y}");
    }
    // The kept vehicles come in the request's order.
    let ids: Vec<u64> = kept.iter().map(|v| v.id).collect();
    let order: Vec<u64> = req
        .vehicles
        .iter()
        .map(|v| v.id)
        .filter(|id| ids.contains(id))
        .collect();
    assert_eq!(ids, order);
}

#[test]
fn a_request_under_the_cap_is_planned_around_every_vehicle() {
    let p = VehicleParams::default();
    let mut service = Service::new(p, PlannerSettings::default()).unwrap();
    let req = Request::parse(&repeated_request(1, false).to_string()).unwrap();
    let r = service.handle(&req).unwrap();
    assert_eq!(r.vehicles_considered, 30);
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
}
