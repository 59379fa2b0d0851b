//! The SUMO co-simulation against a real `sumo` (Eclipse SUMO 1.28 from PyPI, installed by
//! `bash tools/sumo/setup.sh`): the TraCI client, the errors, SUMO's ghost and its workaround,
//! and a 60 s episode of `iaplan sumo` checked from its files.
//!
//! The tests that need SUMO run when `IAPLAN_SUMO` is set (to the `sumo` binary, or to `1`
//! to find it as `iaplan sumo` does); `.ci/run` installs SUMO and sets it. Without it they
//! say so and pass, so that `cargo test` needs only a Rust toolchain. The tests of the
//! protocol's failure modes that need no SUMO always run.

mod common;

use std::io::Read;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::check::{rect_gap, Rect as CheckRect};
use iaplan::sumo::network::{self, EgoType, Highway};
use iaplan::sumo::process::{find_binary, Sumo, SumoError};
use iaplan::sumo::run::{hold_commands, replacement_commands};
use iaplan::sumo::traci::{self, Connection, Departure, MoveToXy, TraciError};

fn sumo_binary() -> Option<PathBuf> {
    let v = std::env::var("IAPLAN_SUMO").ok()?;
    let given = (v != "1").then(|| PathBuf::from(&v));
    Some(find_binary("sumo", given.as_deref()).expect("IAPLAN_SUMO is set but sumo is not found"))
}

macro_rules! need_sumo {
    () => {
        match sumo_binary() {
            Some(b) => b,
            None => {
                eprintln!(
                    "IAPLAN_SUMO not set: skipping (bash tools/sumo/setup.sh, then IAPLAN_SUMO=1)"
                );
                return;
            }
        }
    };
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("iaplan-sumo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The built-in network without traffic, plus `extra` vehicle types, and SUMO on it.
fn start_empty(sumo: &Path, dir: &Path, extra_types: &str, lc_duration: &str) -> Sumo {
    let netgen = find_binary("netgenerate", Some(sumo)).unwrap();
    let h = Highway {
        density: 0.0,
        ..Highway::default()
    };
    let ego = EgoType::of(&iaplan::vehicle::VehicleParams::default(), 33.3);
    let files = network::write_builtin(&netgen, dir, &h, &ego, 100.0).unwrap();
    // Add the test's types to the route file.
    let routes = std::fs::read_to_string(&files.routes)
        .unwrap()
        .replace("</routes>", &format!("{extra_types}</routes>"));
    std::fs::write(&files.routes, routes).unwrap();
    let args: Vec<String> = [
        "-c",
        files.config.to_str().unwrap(),
        "--step-length",
        "0.1",
        "--lanechange.duration",
        lc_duration,
        "--collision.action",
        "warn",
        "--collision.mingap-factor",
        "0",
        "--no-step-log",
        "true",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    Sumo::start(
        sumo,
        &args,
        0,
        &dir.join("sumo.log"),
        Duration::from_secs(20),
        Duration::from_secs(20),
    )
    .unwrap()
}

fn add(conn: &mut Connection, id: &str, vtype: &str, lane: &str, pos: &str, speed: &str) {
    conn.set(&[traci::add_vehicle(
        id,
        &Departure {
            route: network::EGO_ROUTE,
            vtype,
            depart: "now",
            lane,
            pos,
            speed,
        },
    )])
    .unwrap();
}

fn pos(conn: &mut Connection, id: &str) -> (f64, f64) {
    conn.get(&[traci::get_vehicle(traci::VAR_POSITION, id)])
        .unwrap()[0]
        .as_pos()
        .unwrap()
}

fn accel(conn: &mut Connection, id: &str) -> f64 {
    conn.get(&[traci::get_vehicle(traci::VAR_ACCELERATION, id)])
        .unwrap()[0]
        .as_f64()
        .unwrap()
}

#[test]
fn traci_commands_against_sumo() {
    let bin = need_sumo!();
    let dir = temp_dir("traci");
    let mut s = start_empty(&bin, &dir, "", "3");
    let c = &mut s.conn;
    let (api, id) = c.version().unwrap();
    assert!(api >= 20, "TraCI API {api}");
    assert!(id.contains("1.28"), "{id}");
    c.set_order(1).unwrap();
    // Lanes of the built-in highway: three straight 4 m lanes along +x.
    for (i, y) in [-10.0, -6.0, -2.0].iter().enumerate() {
        let shape = c.lane_shape(&format!("{}_{i}", network::EDGE)).unwrap();
        assert_eq!(shape.len(), 2);
        assert!((shape[0].1 - y).abs() < 1e-9 && (shape[1].0 - 3000.0).abs() < 1e-9);
        assert_eq!(
            c.lane_width(&format!("{}_{i}", network::EDGE)).unwrap(),
            4.0
        );
    }
    add(c, "a", "car", "1", "100", "20");
    add(c, "b", "car", "1", "40", "20");
    c.step(0.0).unwrap();
    let time = c.sim_var(traci::VAR_TIME).unwrap().as_f64().unwrap();
    assert!((time - 0.1).abs() < 1e-9, "{time}");
    let ctx = c
        .subscribe_context("a", 300.0, &[traci::VAR_POSITION, traci::VAR_SPEED])
        .unwrap();
    let mut ids: Vec<&str> = ctx.objects.iter().map(|o| o.id.as_str()).collect();
    ids.sort_unstable();
    assert_eq!(ids, ["a", "b"]);
    let (xa, ya) = pos(c, "a");
    assert!((ya + 6.0).abs() < 1e-9, "lane 1's centre, y = {ya}");
    // Context results come with every step.
    c.step(0.0).unwrap();
    assert_eq!(c.contexts.len(), 1);
    let b = c.contexts[0].objects.iter().find(|o| o.id == "b").unwrap();
    assert!(b.get(traci::VAR_SPEED).unwrap().as_f64().unwrap() > 19.0);
    // moveToXY places the front bumper where told, off the lane centre too.
    let (xa2, _) = pos(c, "a");
    assert!(xa2 > xa);
    c.set(&[traci::move_to_xy(
        "a",
        &MoveToXy {
            edge: "",
            lane: -1,
            x: xa2 + 2.0,
            y: -5.3,
            angle: 90.0,
            keep_route: 2,
            match_threshold: 100.0,
        },
    )])
    .unwrap();
    c.step(0.0).unwrap();
    let (x3, y3) = pos(c, "a");
    assert!(
        (x3 - xa2 - 2.0).abs() < 1e-6 && (y3 + 5.3).abs() < 1e-6,
        "{x3} {y3}"
    );
    // A vehicle moved onto another: SUMO's collision list names both.
    let (xb, yb) = pos(c, "b");
    c.set(&[traci::move_to_xy(
        "a",
        &MoveToXy {
            edge: "",
            lane: -1,
            x: xb + 2.0,
            y: yb,
            angle: 90.0,
            keep_route: 2,
            match_threshold: 100.0,
        },
    )])
    .unwrap();
    c.step(0.0).unwrap();
    let coll = c.collisions().unwrap();
    assert!(
        coll.iter()
            .any(|k| (k.collider == "a" && k.victim == "b")
                || (k.collider == "b" && k.victim == "a")),
        "{coll:?}"
    );
    // A refused command is an error with SUMO's message, and the connection goes on.
    match c.get(&[traci::get_vehicle(traci::VAR_SPEED, "nobody")]) {
        Err(TraciError::Refused { message, .. }) => {
            assert!(message.contains("nobody"), "{message}")
        }
        other => panic!("{other:?}"),
    }
    c.step(0.0).unwrap();
    s.close().unwrap();
}

#[test]
fn missing_sumo_says_how_to_install() {
    let e = find_binary("sumo", Some(Path::new("/nonexistent/sumo"))).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("tools/sumo/setup.sh"), "{msg}");
    assert!(msg.contains("/nonexistent/sumo"), "{msg}");
    // From the command line: a clear error, exit status 1, no panic.
    let out = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(["sumo", "--sumo", "/nonexistent/sumo", "--out"])
        .arg(temp_dir("missing"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("tools/sumo/setup.sh") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn a_bad_obstacle_circle_count_is_a_clear_error() {
    for bad in ["0", "9"] {
        let out = Command::new(env!("CARGO_BIN_EXE_iaplan"))
            .args([
                "sumo",
                "--sumo",
                "/nonexistent/sumo",
                "--obstacle-circles",
                bad,
            ])
            .arg("--out")
            .arg(temp_dir("bad-circles"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("--obstacle-circles = {bad}")) && !err.contains("panicked"),
            "{err}"
        );
    }
}

#[test]
fn a_silent_server_times_out_and_a_closed_one_is_reported() {
    // No SUMO needed: a listener that accepts and never answers.
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        let mut buf = [0; 64];
        let _ = s.read(&mut buf);
        std::thread::sleep(Duration::from_millis(1500));
        // Then close: the next exchange sees the end.
    });
    let stream = std::net::TcpStream::connect(addr).unwrap();
    let mut c = Connection::new(stream, Duration::from_millis(300)).unwrap();
    let t0 = Instant::now();
    let e = c.step(0.0).unwrap_err();
    assert!(matches!(e, TraciError::Timeout(_)), "{e:?}");
    assert!(t0.elapsed() < Duration::from_secs(5));
    handle.join().unwrap();
    let e = c.version().unwrap_err();
    assert!(matches!(e, TraciError::Closed | TraciError::Io(_)), "{e:?}");
}

#[test]
fn port_taken_and_sumo_exiting_mid_run_are_clear_errors() {
    let bin = need_sumo!();
    let dir = temp_dir("errors");
    let busy = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let e = Sumo::start(
        &bin,
        &[],
        port,
        &dir.join("log"),
        Duration::from_secs(5),
        Duration::from_secs(5),
    )
    .unwrap_err();
    assert!(
        matches!(e, SumoError::PortInUse { port: p } if p == port),
        "{e}"
    );
    assert!(e.to_string().contains(&port.to_string()));
    // SUMO without a network exits at once: the error carries its own message.
    let e = Sumo::start(
        &bin,
        &["--net-file".into(), "/nonexistent.net.xml".into()],
        0,
        &dir.join("log2"),
        Duration::from_secs(10),
        Duration::from_secs(5),
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, SumoError::Exited { .. }), "{msg}");
    assert!(msg.contains("nonexistent"), "{msg}");
    // SUMO killed during a run: the next step is an error naming the exit, not a hang.
    let mut s = start_empty(&bin, &dir, "", "3");
    s.conn.step(0.0).unwrap();
    let pid = s.pid();
    Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    let t0 = Instant::now();
    let e = s.conn.step(0.0).unwrap_err();
    let e = s.explain(e, "stepping");
    assert!(t0.elapsed() < Duration::from_secs(10));
    assert!(matches!(e, SumoError::Exited { .. }), "{e}");
    assert!(e.to_string().contains("exited"), "{e}");
}

/// The ego moved to `(x, y)` heading east by `moveToXY(keepRoute = 2)`, at 25 m/s.
fn move_xy_at_25(x: f64, y: f64) -> Vec<traci::Command> {
    vec![
        traci::move_to_xy(
            "ego",
            &MoveToXy {
                edge: "",
                lane: -1,
                x,
                y,
                angle: 90.0,
                keep_route: 2,
                match_threshold: 100.0,
            },
        ),
        traci::set_vehicle_f64(traci::VAR_SPEED, "ego", 25.0),
    ]
}

/// SUMO on the empty network: the ego in lane 1 at 150 m and 25 m/s, and a steady car `f`
/// (no dawdling) in lane 1 at `pos` and `speed`; neither changes lanes by itself.
fn ego_and_follower(bin: &Path, dir: &Path, pos: &str, speed: &str) -> Sumo {
    let types = "  <vType id=\"steady\" length=\"4.8\" width=\"1.9\" maxSpeed=\"30\" sigma=\"0\" lcOvertakeRight=\"1\"/>\n";
    let mut s = start_empty(bin, dir, types, "3");
    let c = &mut s.conn;
    add(c, "ego", network::EGO_TYPE, "1", "150", "25");
    add(c, "f", "steady", "1", pos, speed);
    c.step(0.0).unwrap();
    c.set(&[
        traci::set_vehicle_i32(traci::VAR_SPEEDSETMODE, "ego", 0),
        traci::set_vehicle_i32(traci::VAR_LANECHANGE_MODE, "ego", 0),
        traci::set_vehicle_i32(traci::VAR_LANECHANGE_MODE, "f", 0),
    ])
    .unwrap();
    s
}

/// The ghost: the ego changes from lane 1 to lane `to` by `moveToXY(keepRoute = 2)` at
/// 25 m/s; a car 110 m behind it in lane 1, at 30 m/s with no dawdling, has nobody ahead in
/// its lane after the change. Returns the car's hardest deceleration after the ego's body
/// has left lane 1.
fn ghost_follower_decel(bin: &Path, to: usize, workaround: bool) -> f64 {
    let dir = temp_dir(&format!("ghost-{to}-{workaround}"));
    let mut s = ego_and_follower(bin, &dir, "40", "30");
    let c = &mut s.conn;
    let (mut x, _) = pos(c, "ego");
    let mut y = -6.0;
    let dy = if to == 2 { 4.0 } else { -4.0 };
    let target_y = y + dy;
    let mut worst: f64 = 0.0;
    let mut replaced = false;
    for k in 0..200 {
        let t = k as f64 * 0.1;
        x += 2.5;
        if (2.0..5.0).contains(&t) {
            y += dy / 30.0;
        } else if t >= 5.0 {
            y = target_y;
        }
        let mv = move_xy_at_25(x, y);
        let inside = (y - target_y).abs() < 1e-9;
        if workaround && inside && !replaced {
            c.set(&replacement_commands(
                "ego",
                network::EGO_ROUTE,
                network::EGO_TYPE,
                to,
                x,
                25.0,
                mv,
            ))
            .unwrap();
            replaced = true;
        } else {
            c.set(&mv).unwrap();
        }
        c.step(0.0).unwrap();
        let (px, py) = pos(c, "ego");
        assert!(
            (px - x).abs() < 1e-6 && (py - y).abs() < 1e-6,
            "the ego is where it was put"
        );
        if t >= 5.0 {
            worst = worst.max(-accel(c, "f"));
        }
    }
    let _ = s.close();
    worst
}

#[test]
fn the_ghost_of_move_to_xy_is_detected_and_re_placing_removes_it() {
    let bin = need_sumo!();
    for to in [0, 2] {
        let ghost = ghost_follower_decel(&bin, to, false);
        assert!(
            ghost > 0.3,
            "to lane {to}: SUMO 1.28 keeps a shadow of the ego on lane 1, and the car behind brakes for it (measured {ghost:.3} m/s²)"
        );
        let clean = ghost_follower_decel(&bin, to, true);
        assert!(
            clean < 0.01,
            "to lane {to}: after re-placing, nothing is left to brake for (measured {clean:.3} m/s²)"
        );
    }
}

/// The ego changes from lane 1 to lane 2 (front bumper moved 4 m left over 3 s) 30 m ahead of
/// a car in lane 1; every step, while the ego's body reaches into lane 1: is the ego the
/// car's leader in SUMO? `hold`: the ego is kept on lane 1 (`hold_commands`) while its body
/// is across the line, else always moved by `moveToXY(keepRoute = 2)`. Returns the steps
/// with the body in lane 1 and those of them at which SUMO had the ego ahead of the car.
fn leader_while_in_lane(bin: &Path, hold: bool) -> (usize, usize) {
    let dir = temp_dir(&format!("hold-{hold}"));
    let mut s = ego_and_follower(bin, &dir, "120", "25");
    let c = &mut s.conn;
    let lane1 = c
        .get(&[traci::get_vehicle(traci::VAR_LANE_ID, "ego")])
        .unwrap()[0]
        .as_str()
        .unwrap()
        .to_owned();
    let start = c.lane_shape(&lane1).unwrap()[0].0;
    let width = c
        .get(&[traci::get_vehicle(traci::VAR_WIDTH, "ego")])
        .unwrap()[0]
        .as_f64()
        .unwrap();
    let (mut x, mut y) = pos(c, "ego");
    assert!((y + 6.0).abs() < 1e-9, "lane 1's centre is y = -6 ({y})");
    let (mut in_lane, mut led) = (0, 0);
    for k in 0..80 {
        let t = k as f64 * 0.1;
        x += 2.5;
        if (2.0..5.0).contains(&t) {
            y += 4.0 / 30.0;
        }
        // Lane 1 is y in [-8, -4]; the body's band (heading along the road: the test's
        // rectangle is the lane-aligned one of the front bumper).
        let (lo, hi) = (y - 0.5 * width, y + 0.5 * width);
        let reaches = lo < -4.0 && hi > -8.0;
        let across = reaches && hi > -4.0;
        let cmds = if hold && across {
            hold_commands("ego", &lane1, x - start, y + 6.0, 25.0)
        } else {
            move_xy_at_25(x, y)
        };
        c.set(&cmds).unwrap();
        c.step(0.0).unwrap();
        let (px, py) = pos(c, "ego");
        assert!(
            (px - x).abs() < 1e-6 && (py - y).abs() < 1e-6,
            "t = {t:.1}: the ego is where it was put ({px}, {py} against {x}, {y})"
        );
        if reaches {
            in_lane += 1;
            let mut w = traci::Writer::new();
            w.u8(traci::VAR_LEADER).string("f").typed_f64(200.0);
            let v = c
                .get(&[traci::Command {
                    id: traci::CMD_GET_VEHICLE_VARIABLE,
                    content: w.buf,
                }])
                .unwrap();
            if let Some(traci::Value::Compound(p)) = v.first() {
                if p[0].as_str().unwrap() == "ego" {
                    led += 1;
                }
            }
        }
    }
    let _ = s.close();
    (in_lane, led)
}

#[test]
fn the_ego_stays_on_the_lane_it_leaves_while_its_body_is_in_it() {
    let bin = need_sumo!();
    let (n, led) = leader_while_in_lane(&bin, false);
    assert!(
        n > 30 && led < n,
        "moveToXY alone: SUMO takes the ego off lane 1 once its front crosses the line, though its body is still in it ({led} of {n} steps)"
    );
    let (n, led) = leader_while_in_lane(&bin, true);
    assert!(n > 30 && led == n, "kept on lane 1: {led} of {n} steps");
}

struct TraceRow {
    t: f64,
    id: u64,
    x: f64,
    y: f64,
    heading: f64,
    length: f64,
    width: f64,
    accel: f64,
}

fn read_trace(path: &Path) -> Vec<TraceRow> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("t,id,x,y,heading,speed,length,width"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            TraceRow {
                t: n(0),
                id: f[1].parse().unwrap(),
                x: n(2),
                y: n(3),
                heading: n(4),
                length: n(6),
                width: n(7),
                accel: n(8),
            }
        })
        .collect()
}

fn rect(r: &TraceRow) -> CheckRect {
    CheckRect {
        cx: r.x,
        cy: r.y,
        th: r.heading,
        hl: 0.5 * r.length,
        hw: 0.5 * r.width,
    }
}

/// The highest and lowest y of a rectangle.
fn y_band(r: &TraceRow) -> (f64, f64) {
    let (s, c) = r.heading.sin_cos();
    let h = 0.5 * (r.length * s.abs() + r.width * c.abs());
    (r.y - h, r.y + h)
}

/// The data block of a replay page.
fn replay_json(dir: &Path) -> serde_json::Value {
    let html = std::fs::read_to_string(dir.join("replay.html")).expect("replay.html written");
    let open = r#"<script type="application/json" id="replay-data">"#;
    let start = html.find(open).expect("the data block") + open.len();
    let len = html[start..].find("</script>").expect("its end");
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "the page loads nothing"
    );
    serde_json::from_str(&html[start..start + len]).expect("the data block is JSON")
}

/// The replay page of an episode shows the trace: one frame per ego row holding exactly the
/// trace's vehicles there (to the page's 1 cm), SUMO's three lanes of the 3 km road, and,
/// when the planner drove, plans that start where the ego was.
fn check_replay(dir: &Path, rows: &[TraceRow], with_plans: bool) {
    let d = replay_json(dir);
    assert_eq!(d["format"], "iaplan-replay/1");
    assert_eq!(d["step_s"], 0.1);
    let lanes: Vec<(f64, f64)> = d["road"]["lanes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| (l["center"].as_f64().unwrap(), l["width"].as_f64().unwrap()))
        .collect();
    assert_eq!(lanes, vec![(2.0, 4.0), (6.0, 4.0), (10.0, 4.0)]);
    assert!((d["road"]["length"].as_f64().unwrap() - 3000.0).abs() < 1.0);
    let frames = d["frames"].as_array().unwrap();
    let mut by_t: std::collections::BTreeMap<i64, Vec<&TraceRow>> = Default::default();
    for r in rows {
        by_t.entry((r.t * 10.0).round() as i64).or_default().push(r);
    }
    assert_eq!(frames.len(), by_t.len(), "one frame per step");
    let mut ids = std::collections::BTreeSet::new();
    for (f, (k, rs)) in frames.iter().zip(&by_t) {
        assert!((f["t"].as_f64().unwrap() * 10.0 - *k as f64).abs() < 1e-6);
        let cars = f["cars"].as_array().unwrap();
        assert_eq!(
            cars.len(),
            rs.len(),
            "t = {}: every vehicle of the trace",
            f["t"]
        );
        assert_eq!(cars[0][0], 0, "the ego first");
        for (c, r) in cars.iter().zip(rs) {
            assert_eq!(c[0].as_u64().unwrap(), r.id);
            assert!(
                (c[1].as_f64().unwrap() - r.x).abs() <= 0.0051,
                "x of {}",
                r.id
            );
            assert!(
                (c[2].as_f64().unwrap() - r.y).abs() <= 0.0051,
                "y of {}",
                r.id
            );
            ids.insert(r.id);
        }
    }
    let sizes: std::collections::BTreeSet<u64> = d["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["id"].as_u64().unwrap())
        .collect();
    assert_eq!(sizes, ids, "a size for every vehicle drawn");
    for key in ["speed", "accel", "status", "target_lane"] {
        assert_eq!(
            d["ego"][key].as_array().unwrap().len(),
            frames.len(),
            "{key}"
        );
    }
    let plans = d["plans"].as_array().unwrap();
    if !with_plans {
        assert!(plans.is_empty(), "SUMO's own car has no plans");
        return;
    }
    // Planning every 0.1 s, kept every 0.5 s (and at fallbacks).
    assert!(plans.len() >= frames.len() / 5 - 1, "{} plans", plans.len());
    for p in plans {
        let k = p["frame"].as_u64().unwrap() as usize;
        let ego = &frames[k]["cars"][0];
        let start = &p["path"][0];
        for i in 0..2 {
            let (a, b) = (start[i].as_f64().unwrap(), ego[i + 1].as_f64().unwrap());
            assert!(
                (a - b).abs() <= 0.011,
                "plan at frame {k} starts at {a}, the ego at {b}"
            );
        }
        assert!(
            !p["obstacles"].as_array().unwrap().is_empty(),
            "its predictions"
        );
    }
}

#[test]
fn the_reference_car_has_a_replay_too() {
    let bin = need_sumo!();
    let out = temp_dir("reference-replay");
    let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args([
            "sumo",
            "--seed",
            "2",
            "--duration",
            "20",
            "--driver",
            "sumo",
            "--sumo",
        ])
        .arg(&bin)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = read_trace(&out.join("trace.csv"));
    assert_eq!(rows.iter().filter(|r| r.id == 0).count(), 201);
    check_replay(&out, &rows, false);
}

#[test]
fn a_sixty_second_episode_in_sumo() {
    let bin = need_sumo!();
    let run = |name: &str| {
        let out = temp_dir(name);
        let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
            .args([
                "sumo",
                "--seed",
                "1",
                "--duration",
                "60",
                "--json",
                "--sumo",
            ])
            .arg(&bin)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (out, summary)
    };
    let (out, summary) = run("episode");
    assert_eq!(summary["collisions"], 0, "{summary}");
    // The planner's own covering: 2 circles at the least, more for the trucks (their radius
    // bounded by `obstacle_circle_radius_max`, so that a lane's centre beside one stays free).
    assert_eq!(summary["obstacle_circles"], 2, "{summary}");
    assert_eq!(summary["sumo_collisions"], 0, "{summary}");
    assert_eq!(
        summary["sumo_version"].as_str().map(|s| s.contains("1.28")),
        Some(true)
    );
    // Every listed hard braking is one of SPEC §13's (harder than 3 m/s², counted in the
    // maximum), names SUMO's own leader of the braking car, and none is listed without one.
    let max_brake = summary["max_follower_brake_mps2"].as_f64().unwrap();
    let hard = summary["hard_brakes"]
        .as_array()
        .expect("hard_brakes is a list");
    for h in hard {
        let b = h["brake_mps2"].as_f64().unwrap();
        assert!(b > 3.0 && b <= max_brake + 1e-9, "{h} (max {max_brake})");
        assert!(h["follower"].as_str().is_some_and(|f| !f.is_empty()), "{h}");
        assert!(h["sumo_leader"].is_string(), "{h}");
        assert!(h["ego_overlap_m"].as_f64().is_some_and(|o| o > 0.0), "{h}");
    }
    if max_brake <= 3.0 {
        assert!(hard.is_empty(), "{summary}");
    }
    let rows = read_trace(&out.join("trace.csv"));
    let last_t = rows.last().unwrap().t;
    assert!(last_t >= 59.9, "the episode lasted {last_t} s");
    // The ego drove: at least 1 km in 60 s.
    let ego: Vec<&TraceRow> = rows.iter().filter(|r| r.id == 0).collect();
    assert!(ego.last().unwrap().x - ego[0].x > 1000.0);
    assert_eq!(ego.len(), 601);
    // Rectangles never overlap (checked with the independent geometry of tests/common).
    let mut by_t: std::collections::BTreeMap<i64, Vec<&TraceRow>> = Default::default();
    for r in &rows {
        by_t.entry((r.t * 10.0).round() as i64).or_default().push(r);
    }
    let mut cars_seen = 0;
    for rs in by_t.values() {
        let e = rs.iter().find(|r| r.id == 0).unwrap();
        for c in rs.iter().filter(|r| r.id != 0) {
            cars_seen += 1;
            let g = rect_gap(&rect(e), &rect(c));
            assert!(
                g > 0.0,
                "t = {}: the ego overlaps car {} (gap {g})",
                e.t,
                c.id
            );
        }
    }
    assert!(
        cars_seen > 6000,
        "dense traffic around the ego: {cars_seen} car rows"
    );
    // SUMO put the ego where the plan said, within 0.1 m, every step: its position (the front
    // bumper), and the centre from its pose too unless the ego was kept on the lane it was
    // leaving (SUMO then gives it its lane's heading), which happens only while the plan's
    // rectangle straddles a lane line.
    let checks = std::fs::read_to_string(out.join("ego_check.csv")).unwrap();
    let ego_at: std::collections::HashMap<i64, &TraceRow> = rows
        .iter()
        .filter(|r| r.id == 0)
        .map(|r| ((r.t * 10.0).round() as i64, r))
        .collect();
    let mut n = 0;
    for l in checks.lines().skip(1) {
        let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(f.len(), 13, "{l}");
        let front = ((f[9] - f[11]).powi(2) + (f[10] - f[12]).powi(2)).sqrt();
        assert!(
            front <= 0.1,
            "t = {}: SUMO has the ego's front bumper {front} m from its plan's",
            f[0]
        );
        let err = ((f[1] - f[3]).powi(2) + (f[2] - f[4]).powi(2)).sqrt();
        if f[8] == 0.0 {
            assert!(
                err <= 0.1,
                "t = {}: SUMO has the ego {err} m from its plan",
                f[0]
            );
        } else {
            let (lo, hi) = y_band(ego_at[&((f[0] * 10.0).round() as i64)]);
            let inside = [0.0, 4.0, 8.0].iter().any(|&e| lo >= e && hi <= e + 4.0);
            assert!(!inside, "t = {}: held though inside one lane", f[0]);
        }
        assert!(
            (f[6] - f[7]).abs() < 1e-6,
            "t = {}: speed {} against {}",
            f[0],
            f[6],
            f[7]
        );
        n += 1;
    }
    assert_eq!(n, 600);
    // No ghost braking: every traffic car behind the ego (within 150 m, where a shadow of the
    // ego would be ahead of it) that brakes harder than 1.5 m/s² for three steps in a row
    // (0.3 s) has a vehicle ahead within 100 m in its lane, or is itself between lanes. A
    // phantom leader holds a car's braking; SUMO's dawdling (σ = 0.5) does not: it draws each
    // step's speed anew, and single steps of it reach 2 m/s² (seen here: −1.74, then +0.83).
    let accel_at: std::collections::HashMap<(u64, i64), f64> = by_t
        .iter()
        .flat_map(|(&k, rs)| rs.iter().map(move |r| ((r.id, k), r.accel)))
        .collect();
    let held =
        |id: u64, k: i64| (0..3).all(|d| accel_at.get(&(id, k - d)).is_some_and(|&a| a < -1.5));
    let lanes = [2.0, 6.0, 10.0];
    let mut hard = 0;
    for (&k, rs) in &by_t {
        let ex = rs.iter().find(|r| r.id == 0).unwrap().x;
        for c in rs
            .iter()
            .filter(|r| r.id != 0 && r.x < ex && ex - r.x < 150.0 && held(r.id, k))
        {
            hard += 1;
            let lane = lanes
                .iter()
                .copied()
                .min_by(|a, b| (a - c.y).abs().total_cmp(&(b - c.y).abs()))
                .unwrap();
            if (c.y - lane).abs() > 0.3 {
                continue;
            }
            let (lo, hi) = (lane - 2.0, lane + 2.0);
            let explained = rs.iter().any(|o| {
                let (olo, ohi) = y_band(o);
                o.id != c.id && o.x > c.x && o.x - c.x < 100.0 && ohi.min(hi) - olo.max(lo) > 0.3
            });
            assert!(
                explained,
                "t = {}: car {} brakes at {:.2} m/s² in lane y = {lane} with nobody ahead in it (a ghost)",
                c.t, c.id, -c.accel
            );
        }
    }
    eprintln!(
        "{hard} follower rows braking harder than 1.5 m/s² for 0.3 s, each for a real vehicle"
    );
    check_replay(&out, &rows, true);
    // Same seed, same SUMO: the byte-identical trace.
    let (out2, _) = run("episode-again");
    assert_eq!(
        std::fs::read(out.join("trace.csv")).unwrap(),
        std::fs::read(out2.join("trace.csv")).unwrap(),
        "the co-simulation is deterministic"
    );
}

/// The replay page of a SUMO episode plays in headless Chromium (with `IAPLAN_CHROMIUM`
/// pointing to one, as `.ci/chromium-test.sh` sets it) and its self-test passes, with no
/// error on the page.
#[test]
fn the_replay_page_plays_in_chromium() {
    let bin = need_sumo!();
    let Some(chromium) = std::env::var_os("IAPLAN_CHROMIUM") else {
        eprintln!("IAPLAN_CHROMIUM not set: the SUMO replay page was NOT tested in a browser");
        return;
    };
    let out = temp_dir("replay-chromium");
    let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(["sumo", "--seed", "1", "--duration", "20", "--sumo"])
        .arg(&bin)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("replay.html");
    let profile = out.join("chromium-profile");
    let dom = Command::new(chromium)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-extensions",
            "--disable-background-networking",
            "--virtual-time-budget=8000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("file://{}?selftest=1", page.display()))
        .output()
        .unwrap();
    assert!(
        dom.status.success(),
        "{}",
        String::from_utf8_lossy(&dom.stderr)
    );
    let dom = String::from_utf8_lossy(&dom.stdout);
    let open = dom.find("<pre id=\"state\"").expect("the state element");
    let body = &dom[open..];
    let text = &body[body.find('>').unwrap() + 1..body.find("</pre>").unwrap()];
    let state: serde_json::Value =
        serde_json::from_str(&text.replace("&quot;", "\"")).expect("the state is JSON");
    assert_eq!(state["errors"], 0, "{state}");
    assert_eq!(state["selftest"], "ok", "{state}");
    assert_eq!(state["frames"], 201, "{state}");
    assert!(state["frames_drawn"].as_u64().unwrap() > 1, "{state}");
}
