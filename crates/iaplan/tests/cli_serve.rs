//! The planning service from the outside (SPEC §10): spawn `iaplan serve`, drive a 30 s
//! episode of closed-loop traffic through it line by line, interleave malformed lines, and
//! check every answer and that the process stays alive.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

use common::check::{rect_gap, Rect};
use iaplan::geometry::Rect as LibRect;
use iaplan::sim::scenario::Scenario;
use iaplan::sim::traffic::{EgoBody, Traffic};
use serde_json::{json, Value};

struct Serve {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    stdout: BufReader<std::process::ChildStdout>,
}

impl Serve {
    fn start() -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_iaplan"))
            .arg("serve")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("iaplan serve starts");
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Self {
            child,
            stdin,
            stdout,
        }
    }

    /// Sends one line, returns the one answer line parsed.
    fn ask(&mut self, line: &str) -> Value {
        writeln!(self.stdin, "{line}").unwrap();
        self.stdin.flush().unwrap();
        let mut answer = String::new();
        self.stdout.read_line(&mut answer).unwrap();
        assert!(answer.ends_with('\n'), "one line per answer: {answer:?}");
        serde_json::from_str(&answer).unwrap_or_else(|e| panic!("not JSON ({e}): {answer}"))
    }
}

fn request(t: f64, ego: &[f64; 6], cars: &[(u64, f64, f64, f64)], reset: bool) -> Value {
    let [x, y, heading, speed, steer, accel] = *ego;
    json!({
        "t": t,
        "reset": reset,
        "road": {"lanes": [{"center": 2.0, "width": 4.0}, {"center": 6.0, "width": 4.0}]},
        "ego": {"x": x, "y": y, "heading": heading, "vx": speed, "vy": 0.0, "yaw_rate": 0.0,
                "steer": steer, "accel": accel},
        "vehicles": cars.iter().map(|&(id, x, y, v)| json!({
            "id": id, "x": x, "y": y, "heading": 0.0, "speed": v, "length": 4.8, "width": 1.9
        })).collect::<Vec<_>>(),
        "desired_speed": 33.3,
        "target_lane": null
    })
}

fn check_response(r: &Value) {
    let status = r["status"]
        .as_str()
        .unwrap_or_else(|| panic!("no status: {r}"));
    assert!(
        ["optimal", "approximate", "fallback"].contains(&status),
        "{status}"
    );
    let traj = r["trajectory"].as_array().unwrap();
    assert_eq!(traj.len(), 21);
    for (k, p) in traj.iter().enumerate() {
        assert!((p["t"].as_f64().unwrap() - 0.5 * k as f64).abs() < 1e-9);
        for key in ["x", "y", "heading", "speed", "accel", "steer"] {
            assert!(p[key].as_f64().unwrap().is_finite(), "{key} at {k}");
        }
    }
    assert!(r["target_lane"].as_u64().unwrap() < 2);
    assert!(r["solve_ms"].as_f64().unwrap() >= 0.0);
}

#[test]
fn a_30_s_closed_loop_episode_through_the_service() {
    let mut serve = Serve::start();
    let mut scenario = Scenario::e2(3);
    scenario.road.length = 1e4;
    let mut traffic = Traffic::new(&scenario);
    // Ego: rectangle centre x, y, heading, speed, steer, accel.
    let mut ego = [0.0, 2.0, 0.0, 25.0, 0.0, 0.0];
    let (mut statuses, mut min_gap) = (std::collections::BTreeMap::new(), f64::INFINITY);
    for i in 0..300 {
        let t = 0.1 * i as f64;
        let cars: Vec<_> = traffic
            .observe(ego[0], 300.0, 100.0)
            .iter()
            .map(|v| (v.id, v.x, v.y, v.speed))
            .collect();
        let r = serve.ask(&request(t, &ego, &cars, i == 0).to_string());
        check_response(&r);
        *statuses
            .entry(r["status"].as_str().unwrap().to_string())
            .or_insert(0) += 1;
        // The client's plant follows the plan perfectly: the pose 0.1 s along it.
        let (p0, p1) = (&r["trajectory"][0], &r["trajectory"][1]);
        let w = 0.2;
        let lerp = |k: &str| {
            p0[k].as_f64().unwrap() + w * (p1[k].as_f64().unwrap() - p0[k].as_f64().unwrap())
        };
        let body = EgoBody {
            rect: LibRect {
                cx: ego[0],
                cy: ego[1],
                heading: ego[2],
                length: 4.8,
                width: 1.875,
            },
            speed: ego[3],
        };
        ego = [
            lerp("x"),
            lerp("y"),
            lerp("heading"),
            lerp("speed"),
            lerp("steer"),
            p0["accel"].as_f64().unwrap(),
        ];
        traffic.step(t, 0.1, &body);
        let er = Rect {
            cx: ego[0],
            cy: ego[1],
            th: ego[2],
            hl: 2.4,
            hw: 0.9375,
        };
        for c in &traffic.cars {
            let cr = Rect {
                cx: c.x,
                cy: c.y,
                th: c.heading(),
                hl: 2.4,
                hw: 0.95,
            };
            min_gap = min_gap.min(rect_gap(&er, &cr));
        }
    }
    eprintln!("30 s through the service: statuses {statuses:?}, smallest gap {min_gap:.2} m, ego at x = {:.0} m", ego[0]);
    assert!(min_gap > 0.0, "the ego touched a car");
    assert!(ego[0] > 600.0, "the ego made progress: x = {}", ego[0]);
    assert!(
        statuses.get("fallback").copied().unwrap_or(0) <= 6,
        "{statuses:?}"
    );
    drop(serve.stdin);
    assert!(serve.child.wait().unwrap().success());
}

#[test]
fn malformed_lines_get_an_error_or_a_fallback_and_the_service_lives_on() {
    let mut serve = Serve::start();
    let ego = [20.0, 6.0, 0.0, 30.0, 0.0, 0.0];
    let good = request(0.0, &ego, &[(1, 5.0, 2.0, 23.0)], true);
    check_response(&serve.ask(&good.to_string()));
    let text = good.to_string();
    let mut wrong_type = good.clone();
    wrong_type["ego"]["vx"] = json!("fast");
    let mut unknown = request(0.2, &ego, &[], false);
    unknown["weather"] = json!("rain");
    let errors = [
        (text[..text.len() / 2].to_string(), "malformed request"),
        (wrong_type.to_string(), "malformed request"),
        (
            text.replace("\"vx\":30.0", "\"vx\":NaN"),
            "malformed request",
        ),
        (
            request(0.3, &[20.0, 6.0, 0.0, -5.0, 0.0, 0.0], &[], false).to_string(),
            "ego.vx",
        ),
        (json!({"t": 1.0}).to_string(), "malformed request"),
        ("[1, 2, 3]".to_string(), "malformed request"),
    ];
    for (line, want) in errors {
        let r = serve.ask(&line);
        let e = r["error"]
            .as_str()
            .unwrap_or_else(|| panic!("expected an error for {line}: {r}"));
        assert!(e.contains(want), "{want:?} in {e:?}");
    }
    // Unknown fields: planned, and named in the warnings.
    let r = serve.ask(&unknown.to_string());
    check_response(&r);
    assert!(
        r["warnings"][0].as_str().unwrap().contains("weather"),
        "{r}"
    );
    // An empty vehicle list: a plan.
    check_response(&serve.ask(&request(0.4, &ego, &[], false).to_string()));
    // A vehicle overlapping the ego: an emergency stop, said so.
    let r = serve.ask(&request(0.5, &ego, &[(9, 21.0, 6.2, 30.0)], false).to_string());
    check_response(&r);
    assert_eq!(r["status"], "fallback");
    assert_eq!(r["fallback"]["kind"], "emergency_stop");
    // Still alive and planning.
    check_response(&serve.ask(&request(0.0, &ego, &[], true).to_string()));
    drop(serve.stdin);
    assert!(serve.child.wait().unwrap().success());
}
