//! `iaplan commonroad` from the outside: both shared scenarios in closed loop (goal reached in
//! its time interval, no collision, never off the lanelets, the solution file readable and
//! complete, the run deterministic), errors, and — with `IAPLAN_COMMONROAD_CHECKER` set — the
//! official CommonRoad checker's own verdict on both solutions.

use std::path::{Path, PathBuf};
use std::process::Command;

use iaplan::commonroad::solution::parse_solution;
use iaplan::commonroad::Scenario;

const SCENARIOS: [&str; 2] = ["USA_US101-3_3_T-1", "DEU_A9-3_1_T-1"];

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/commonroad")
        .join(format!("{name}.xml"))
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("iaplan-commonroad-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(name: &str, out: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("commonroad")
        .arg(data(name))
        .arg("--out")
        .arg(out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn both_scenarios_reach_the_goal_without_collision() {
    for name in SCENARIOS {
        let out = out_dir(name);
        let s = run(name, &out);
        let sc = Scenario::load(&data(name)).unwrap();
        let pp = &sc.planning_problems[0];
        assert_eq!(s["scenario"], name);
        assert_eq!(s["problem_id"], pp.id);
        assert_eq!(s["goal_reached"], true, "{name}: {s}");
        assert_eq!(s["collisions"], 0, "{name}: {s}");
        assert_eq!(s["offroad_s"], 0.0, "{name}: {s}");
        assert_eq!(s["success"], true, "{name}: {s}");
        // The goal step lies in the goal's time interval.
        let k = s["goal_step"].as_i64().unwrap();
        assert!(
            pp.goals.iter().any(|g| g.time.0 <= k && k <= g.time.1),
            "{name}: goal step {k}"
        );
        // The re-simulated solution reaches it too, without collision or leaving the road.
        let sol = &s["solution"];
        assert_eq!(sol["goal_reached"], true, "{name}: {sol}");
        assert_eq!(sol["collision_steps"], 0, "{name}: {sol}");
        assert_eq!(sol["offroad_steps"], 0, "{name}: {sol}");
        // Within the 0.13 m by which the planner's rectangle covers the checker's.
        assert!(
            sol["max_position_error_m"].as_f64().unwrap() < 0.13,
            "{name}: {sol}"
        );

        // The files.
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary, s);
        let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
        assert!(trace.starts_with("t,id,x,y,heading,speed,length,width"));
        // Hand-overs between the planner and the low-speed mode (US-101's at 0.4 s) are
        // blended; the low-speed plans keep clear of the predictions.
        assert_handovers_blend(&trace);
        if let Some(g) = s["low_speed_min_planned_gap_m"].as_f64() {
            assert!(g > 0.0, "{name}: planned gap {g} m");
        }
        // In the ego's lane nothing comes closer than the low-speed mode's 2 m jam
        // distance (US-101 measures 4.9 m, A9 44.2 m).
        let gap = s["metrics"]["min_gap_m"].as_f64().unwrap();
        assert!(gap >= 2.0, "{name}: in-lane gap {gap} m");
        let ego_rows = trace
            .lines()
            .filter(|l| l.split(',').nth(1) == Some("0"))
            .count();
        let last = s["last_step"].as_i64().unwrap();
        let steps = ((last as f64 * sc.time_step) / 0.1).round() as usize;
        assert_eq!(ego_rows, steps + 1, "{name}: one ego row per 0.1 s");
        let html = std::fs::read_to_string(out.join("replay.html")).unwrap();
        assert!(html.contains("iaplan-replay/1"));

        // The solution parses and has one input per step of the file from the initial one.
        let xml = std::fs::read_to_string(out.join("solution.xml")).unwrap();
        let parsed = parse_solution(&xml).unwrap();
        let version = match sc.version {
            iaplan::commonroad::Version::V2018b => "2018b",
            iaplan::commonroad::Version::V2020a => "2020a",
        };
        assert_eq!(parsed.benchmark_id, format!("KS2:TR1:{name}:{version}"));
        assert_eq!(parsed.problems.len(), 1);
        let (id, inputs) = &parsed.problems[0];
        assert_eq!(*id, pp.id);
        let k0 = pp.initial.time.nominal() as i64;
        assert_eq!(inputs.len() as i64, last - k0);
        for (j, (t, sv, a)) in inputs.iter().enumerate() {
            assert_eq!(*t, k0 + j as i64);
            // Vehicle type 2's bounds, as the checker compares them.
            assert!(sv.abs() <= 0.4 && a.abs() <= 11.5, "{name}: input {j}");
        }
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn the_same_file_gives_the_same_trace_and_solution() {
    let name = SCENARIOS[0];
    let (a, b) = (out_dir("det-a"), out_dir("det-b"));
    run(name, &a);
    run(name, &b);
    for f in ["trace.csv", "solution.xml"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn errors_name_what_is_wrong() {
    let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("commonroad")
        .arg(data(SCENARIOS[1]))
        .args(["--problem", "999", "--out"])
        .arg(out_dir("err"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--problem 999") && e.contains("[1]"), "{e}");

    let bad = std::env::temp_dir().join(format!("iaplan-cr-bad-{}.xml", std::process::id()));
    std::fs::write(
        &bad,
        "<commonRoad commonRoadVersion=\"2018b\"><lanelet id=\"1\">",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("commonroad")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("XML"), "{e}");
    let _ = std::fs::remove_file(&bad);
}

/// The official checker (`valid_solution` of commonroad-drivability-checker 2025.4.0 with
/// commonroad-io 2024.3) on both solutions. Needs `bash tools/commonroad/setup.sh`; runs when
/// `IAPLAN_COMMONROAD_CHECKER` is set (`.ci/run` sets it after the setup).
#[test]
fn the_official_checker_accepts_both_solutions() {
    if std::env::var_os("IAPLAN_COMMONROAD_CHECKER").is_none() {
        eprintln!(
            "SKIPPED: the official CommonRoad checker did not run (set IAPLAN_COMMONROAD_CHECKER=1 \
             after bash tools/commonroad/setup.sh)"
        );
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = root.join("tools/commonroad/.venv/bin/python");
    assert!(
        python.exists(),
        "IAPLAN_COMMONROAD_CHECKER is set but {} is missing: run bash tools/commonroad/setup.sh",
        python.display()
    );
    for name in SCENARIOS {
        let out = out_dir(&format!("check-{name}"));
        run(name, &out);
        let o = Command::new(&python)
            .arg(root.join("tools/commonroad/check.py"))
            .arg(data(name))
            .arg(out.join("solution.xml"))
            .arg("--json")
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| {
            panic!(
                "{name}: checker output {text:?} ({e}); stderr {}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
        eprintln!(
            "{name}: the checker says {}",
            if v["valid"] == true {
                "VALID"
            } else {
                "INVALID"
            }
        );
        assert_eq!(v["valid"], true, "{name}: {v}");
        assert!(o.status.success());
        for c in v["checks"].as_array().unwrap() {
            assert_eq!(c["passed"], true, "{name}: {c}");
        }
        assert_eq!(v["versions"]["commonroad-drivability-checker"], "2025.4.0");
        // The same solution steering hard left all the way leaves the road: the script
        // reports the checker's rejection and exits 1.
        let xml = std::fs::read_to_string(out.join("solution.xml")).unwrap();
        let mut bent = String::new();
        for l in xml.lines() {
            if l.trim_start().starts_with("<steeringAngleSpeed>") {
                bent.push_str("      <steeringAngleSpeed>0.39</steeringAngleSpeed>\n");
            } else {
                bent.push_str(l);
                bent.push('\n');
            }
        }
        std::fs::write(out.join("bent.xml"), bent).unwrap();
        let o = Command::new(&python)
            .arg(root.join("tools/commonroad/check.py"))
            .arg(data(name))
            .arg(out.join("bent.xml"))
            .arg("--json")
            .output()
            .unwrap();
        let v: serde_json::Value =
            serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
        assert_eq!(v["valid"], false, "{name}: {v}");
        assert_eq!(o.status.code(), Some(1));
        let failed: Vec<&str> = v["checks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|c| c["passed"] == false)
            .map(|c| c["name"].as_str().unwrap())
            .collect();
        assert!(failed.contains(&"boundary_collision"), "{name}: {v}");
        let _ = std::fs::remove_dir_all(&out);
    }
}

/// The comfort jerk the hand-overs between the planner and the low-speed mode stay within
/// \[m/s³\], and the tracking tolerance on a 0.1 s change of the commanded acceleration.
const COMFORT_JERK: f64 = 4.0;
const JERK_TOLERANCE: f64 = 0.05;

/// Asserts that within 1 s of every switch between the planner and the low-speed mode in
/// `trace` the ego's commanded acceleration changes by at most `COMFORT_JERK`·0.1 s (plus
/// the tolerance) from one 0.1 s row to the next; returns the number of switches.
fn assert_handovers_blend(trace: &str) -> usize {
    let ego: Vec<(f64, f64, bool)> = trace
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some("0"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[8].parse().unwrap(),
                f[10].starts_with("low-speed"),
            )
        })
        .collect();
    assert!(trace.starts_with("t,id,x,y,heading,speed,length,width,accel,target_lane,status"));
    let mut n = 0;
    for k in 1..ego.len() {
        if ego[k].2 == ego[k - 1].2 {
            continue;
        }
        n += 1;
        for j in k.saturating_sub(10).max(1)..(k + 10).min(ego.len()) {
            let da = ego[j].1 - ego[j - 1].1;
            assert!(
                da.abs() <= COMFORT_JERK * 0.1 + JERK_TOLERANCE,
                "hand-over at {} s: acceleration {} -> {} at {} s",
                ego[k].0,
                ego[j - 1].1,
                ego[j].1,
                ego[j].0
            );
        }
    }
    n
}

fn point(x: f64, y: f64) -> String {
    format!("<point><x>{x}</x><y>{y}</y></point>")
}

fn state(tag: &str, k: usize, x: f64, y: f64, v: f64) -> String {
    format!(
        "<{tag}><position>{}</position><orientation><exact>0</exact></orientation><time><exact>{k}</exact></time><velocity><exact>{v}</exact></velocity></{tag}>",
        point(x, y)
    )
}

/// Writes `xml` into a fresh directory for `tag`, runs `iaplan commonroad` on it at the
/// desired speed `v` with `--out DIR/out`; the directory and the printed summary.
fn run_generated(tag: &str, xml: &str, v: f64) -> (PathBuf, serde_json::Value) {
    let dir = out_dir(tag);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("scenario.xml");
    std::fs::write(&file, xml).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("commonroad")
        .arg(&file)
        .args(["--desired-speed", &v.to_string(), "--json", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (dir, serde_json::from_slice(&o.stdout).unwrap())
}

/// A CommonRoad file of a straight two-lane road along +x from 0 to `length` m (lanes
/// y ∈ [0, 4] and [4, 8]) with one 4.5 m × 1.8 m car (its states, the initial one first),
/// and a planning problem from the ego's initial state `ego` (no slip, no yaw rate) with
/// the goal anywhere on the road during the time steps `goal`.
fn two_lane_xml(id: &str, length: f64, car: &[String], ego: &str, goal: (usize, usize)) -> String {
    let bound = |y: f64| {
        (0..=8)
            .map(|i| point(length / 8.0 * i as f64, y))
            .collect::<String>()
    };
    let traj: String = car[1..].concat();
    format!(
        r#"<commonRoad timeStepSize="0.1" commonRoadVersion="2018b" benchmarkID="{id}">
<lanelet id="1"><leftBound>{}</leftBound><rightBound>{}</rightBound><adjacentLeft ref="2" drivingDir="same"/></lanelet>
<lanelet id="2"><leftBound>{}</leftBound><rightBound>{}</rightBound><adjacentRight ref="1" drivingDir="same"/></lanelet>
<obstacle id="10"><role>dynamic</role><type>car</type><shape><rectangle><length>4.5</length><width>1.8</width></rectangle></shape>{}<trajectory>{traj}</trajectory></obstacle>
<planningProblem id="1">{}<goalState><position><lanelet ref="1"/><lanelet ref="2"/></position><time><intervalStart>{}</intervalStart><intervalEnd>{}</intervalEnd></time></goalState></planningProblem>
</commonRoad>"#,
        bound(4.0),
        bound(0.0),
        bound(8.0),
        bound(4.0),
        car[0],
        ego.replace(
            "<time>",
            "<yawRate><exact>0</exact></yawRate><slipAngle><exact>0</exact></slipAngle><time>"
        ),
        goal.0,
        goal.1,
    )
}

/// A straight two-lane road (x from 0 to 800 m, lanes y ∈ [0, 4] and [4, 8]); a car 15 m
/// ahead of the ego in its lane stands for 3 s, drives off at 1 m/s² to 12 m/s, brakes at
/// 2 m/s² to a stop at t = 20 s, stands 3 s and drives off again; the ego starts at rest.
fn stop_and_go_xml() -> String {
    let dt = 0.1;
    let mut leader = Vec::new();
    let (mut x, mut v) = (20.0_f64, 0.0_f64);
    for k in 0..=300 {
        let t = k as f64 * dt;
        leader.push(state(
            if k == 0 { "initialState" } else { "state" },
            k,
            x,
            2.0,
            v,
        ));
        let a: f64 = if t < 3.0 {
            0.0
        } else if t < 14.0 {
            1.0
        } else if t < 20.0 {
            -2.0
        } else if t < 23.0 {
            0.0
        } else {
            1.0
        };
        let v1 = (v + a * dt).clamp(0.0, 12.0);
        x += 0.5 * (v + v1) * dt;
        v = v1;
    }
    two_lane_xml(
        "ZAM_StopAndGo-1_1_T-1",
        800.0,
        &leader,
        &state("initialState", 0, 2.5, 2.0, 0.0),
        (250, 300),
    )
}

#[test]
fn from_standstill_behind_a_queue_that_stops_and_starts() {
    let (dir, s) = run_generated("stopgo", &stop_and_go_xml(), 15.0);
    let out = dir.join("out");
    assert_eq!(s["collisions"], 0, "{s}");
    assert_eq!(s["offroad_s"], 0.0, "{s}");
    assert_eq!(s["goal_reached"], true, "{s}");
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let ego: Vec<(f64, f64, String)> = trace
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some("0"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[5].parse().unwrap(),
                f[10].to_string(),
            )
        })
        .collect();
    // It starts in the low-speed mode, the planner takes over once the queue moves, and the
    // low-speed mode drives again when it stops.
    assert_eq!(ego[0].2, "low-speed");
    let planner_at = ego.iter().position(|e| e.2 != "low-speed").unwrap();
    assert!(ego[planner_at].1 > 6.0, "{:?}", ego[planner_at]);
    assert!(ego[planner_at..].iter().any(|e| e.2 == "low-speed"));
    let v_max = ego.iter().map(|e| e.1).fold(0.0, f64::max);
    // The planner drives it beyond the hand-over speed (vx_min + 1.5 = 6.5 m/s); measured
    // 8.87 m/s while the leader reaches 12 m/s.
    assert!(v_max > 7.5, "the ego follows the queue up to {v_max} m/s");
    // The planner never needs its emergency stop: the low-speed mode takes over when the
    // queue ahead is predicted to slow below what the planner can drive.
    assert_eq!(s["emergency_stops"], 0, "{s}");
    // The low-speed mode's plans are checked as the planner's are (rectangles against the
    // predicted means, in the world): none plans an overlap, none needs its fallback.
    let planned = s["low_speed_min_planned_gap_m"].as_f64().unwrap();
    assert!(planned > 0.0, "planned gap {planned} m");
    assert_eq!(s["low_speed_fallbacks"], 0, "{s}");
    assert!(ego.iter().all(|e| e.2 != "low-speed-fallback"));
    // Both hand-overs blend: the commanded acceleration changes by at most the comfort
    // jerk (4 m/s³, the planner's jerk_max) per 0.1 s within 1 s of each.
    let handovers = assert_handovers_blend(&trace);
    assert!(handovers >= 2, "{handovers} hand-overs");
    let low = s["low_speed_cycles"].as_u64().unwrap();
    eprintln!(
        "stop-and-go: {low} low-speed cycles, {} emergency stops, fallbacks {}, min gap {}, top speed {v_max}, planned gap {planned}, largest jerk {} m/s³",
        s["emergency_stops"], s["fallbacks"], s["metrics"]["min_gap_m"], s["metrics"]["max_abs_jerk"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The straight two-lane road of `stop_and_go_xml`; the ego at 3 m/s in the right lane, a
/// car 12 m ahead (centre to centre) in the left lane at 3 m/s, which from t = 1 s brakes at
/// 1 m/s² and cuts into the ego's lane at 1.5 m/s sideways.
fn cut_in_xml() -> String {
    let dt = 0.1;
    let mut car = Vec::new();
    let (mut x, mut y, mut v) = (14.5_f64, 6.0_f64, 3.0_f64);
    for k in 0..=100 {
        let t = k as f64 * dt;
        let lat = if t >= 1.0 && y > 2.0 { -1.5 } else { 0.0 };
        let tag = if k == 0 { "initialState" } else { "state" };
        car.push(state(tag, k, x, y, v.hypot(lat)).replace(
            "<exact>0</exact></orientation>",
            &format!("<exact>{}</exact></orientation>", lat.atan2(v)),
        ));
        let a = if t >= 1.0 { -1.0 } else { 0.0 };
        let v1 = (v + a * dt).max(0.5);
        x += 0.5 * (v + v1) * dt;
        v = v1;
        y = (y + lat * dt).max(2.0);
    }
    two_lane_xml(
        "ZAM_CutIn-1_1_T-1",
        400.0,
        &car,
        &state("initialState", 0, 2.5, 2.0, 3.0),
        (80, 100),
    )
}

#[test]
fn a_low_speed_plan_that_fails_its_check_falls_back_to_a_stop() {
    // The low-speed mode's IDM, jerk-limited, reacts to the cut-in only once the car is
    // predicted in the lane and would run into it (measured without the check: a
    // collision, planned overlaps of 2.7 m); its plans fail the rectangle check, and the
    // stop that replaces them keeps the ego clear.
    let (dir, s) = run_generated("cutin", &cut_in_xml(), 8.0);
    let out = dir.join("out");
    assert_eq!(s["collisions"], 0, "{s}");
    let fallbacks = s["low_speed_fallbacks"].as_u64().unwrap();
    assert!(fallbacks >= 1, "{s}");
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let flagged = trace
        .lines()
        .filter(|l| l.split(',').nth(1) == Some("0") && l.ends_with(",low-speed-fallback"))
        .count();
    assert_eq!(
        flagged as u64, fallbacks,
        "one trace status per fallback cycle"
    );
    assert_eq!(
        s["metrics"]["fallbacks"].as_u64().unwrap(),
        fallbacks,
        "{s}"
    );
    eprintln!(
        "cut-in: {fallbacks} low-speed fallbacks, min distance {} m, planned gap {} m",
        s["min_distance_m"], s["low_speed_min_planned_gap_m"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
