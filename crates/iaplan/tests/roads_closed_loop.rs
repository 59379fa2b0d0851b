//! The closed loop on the SPEC §14 built-ins (`e2-curved`, `e2-3lane`, `exit`): both planners
//! over a few seeds — no collision, never off the road, every run finishes, and in `exit` the
//! ego is in the exit lane by station 2500 m; on `e2-curved` lane keeping in the 400 m bends;
//! and from the outside, `iaplan sim --builtin e2-curved` writes a SPEC §9 trace in world
//! coordinates on the curved road.

use std::process::Command;

use iaplan::baseline::{BaselinePlanner, BaselineSettings};
use iaplan::geometry::Rect;
use iaplan::planner::MotionPlanner;
use iaplan::road::builtin;
use iaplan::sim::run::{run_with, RunOptions, RunResult};
use iaplan::sim::scenario::Scenario;
use iaplan::vehicle;

fn run(s: &Scenario, baseline: bool) -> RunResult {
    let opts = RunOptions {
        trace: false,
        ..RunOptions::default()
    };
    let mut planner: Box<dyn MotionPlanner> = if baseline {
        Box::new(BaselinePlanner::new(opts.vehicle, BaselineSettings::default()).unwrap())
    } else {
        iaplan::sim::run::ia_planner(&opts).unwrap()
    };
    run_with(s, &opts, planner.as_mut(), &mut |_| {}).unwrap()
}

/// Every (built-in, seed, planner) of the suite, run two at a time.
fn suite() -> Vec<(String, u64, bool, RunResult)> {
    let mut cases = Vec::new();
    for name in ["e2-curved", "e2-3lane", "exit"] {
        for seed in 0..2 {
            cases.push((name, seed, false));
        }
        cases.push((name, 2, true));
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for _ in 0..2 {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&(name, seed, baseline)) = cases.get(i) else {
                    break;
                };
                let s = Scenario::builtin(name, seed).unwrap();
                let r = run(&s, baseline);
                out.lock()
                    .unwrap()
                    .push((i, name.to_string(), seed, baseline, r));
            });
        }
    });
    let mut v = out.into_inner().unwrap();
    v.sort_by_key(|x| x.0);
    v.into_iter().map(|(_, n, s, b, r)| (n, s, b, r)).collect()
}

#[test]
fn the_road_built_ins_run_safely_to_the_end_and_the_exit_is_reached() {
    let p = vehicle::VehicleParams::default();
    let curved = builtin::e2_curved();
    let mut bend_error = 0.0f64;
    let mut bend_samples = 0;
    for (name, seed, baseline, r) in suite() {
        let m = &r.metrics;
        let who = format!(
            "{name} seed {seed} ({})",
            if baseline { "baseline" } else { "IA" }
        );
        println!(
            "{who}: travel {:?} s, mean speed {:.2} m/s, lane changes {}, collisions {}, off-road {} s, fallbacks {}",
            m.travel_time_s, m.mean_speed, m.lane_changes, m.collisions, m.offroad_s, m.fallbacks
        );
        assert_eq!(m.collisions, 0, "{who}");
        assert_eq!(m.offroad_s, 0.0, "{who}");
        assert!(
            m.reached_end && m.travel_time_s.is_some(),
            "{who} did not finish"
        );
        if name == "exit" {
            // The first sample at or past station 2500 m: the ego's rectangle in lane 0.
            let at = r
                .ego
                .iter()
                .find(|e| Rect::ego(&p, &e.state).cx >= builtin::EXIT_STATION)
                .expect("the ego passes the exit station");
            let rect = Rect::ego(&p, &at.state);
            let (lo, hi) = rect.y_extent();
            assert!(
                lo >= 0.0 && hi <= 4.0,
                "{who}: at station 2500 m the ego spans y {lo:.2}..{hi:.2}, not the exit lane"
            );
        }
        if name == "e2-curved" && !baseline {
            // Lane keeping in the 400 m arcs (stations 300–600 and 1300–1600), while the
            // plan keeps the lane the ego is in.
            for e in &r.ego {
                let f = curved.to_frenet([e.state[vehicle::X], e.state[vehicle::Y]]);
                let k = curved.reference().point(f.s).curvature;
                if (k.abs() - 1.0 / 400.0).abs() > 1e-6 {
                    continue;
                }
                let rect = Rect::ego(&p, &e.state);
                let c = curved.to_frenet([rect.cx, rect.cy]);
                let lane_d = [2.0, 6.0][e.target_lane];
                if (c.d - lane_d).abs() < 1.0 {
                    bend_error = bend_error.max((c.d - lane_d).abs());
                    bend_samples += 1;
                }
            }
        }
    }
    println!(
        "e2-curved, IA: largest offset from the lane centre in the 400 m arcs {bend_error:.3} m over {bend_samples} samples"
    );
    assert!(bend_samples > 100);
    assert!(bend_error < 0.2, "{bend_error}");
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("iaplan-roads-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn sim_on_the_curved_road_writes_a_world_trace_on_the_road() {
    let out = temp_dir("curved");
    let st = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args([
            "sim",
            "--builtin",
            "e2-curved",
            "--seed",
            "1",
            "--json",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(m["collisions"], 0);
    assert_eq!(m["offroad_s"], 0.0);
    let text = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("t,id,x,y,heading,speed,length,width"));
    let road = builtin::e2_curved();
    let (mut ymax, mut rows) = (0.0f64, 0);
    for l in lines {
        let f: Vec<f64> = l.split(',').take(8).map(|v| v.parse().unwrap()).collect();
        let (x, y, heading) = (f[2], f[3], f[4]);
        let fr = road.to_frenet([x, y]);
        if !(0.0..=3000.0).contains(&fr.s) {
            continue;
        }
        rows += 1;
        ymax = ymax.max(y.abs());
        // On the road, heading along it (traffic on its lane, the ego within its lanes).
        assert!(fr.d > 0.0 && fr.d < 8.0, "{l}: d = {}", fr.d);
        let psi = road.reference().point(fr.s).heading;
        assert!(
            (heading - psi).abs() < 0.2,
            "{l}: heading {heading} vs road {psi}"
        );
    }
    assert!(rows > 1000);
    assert!(
        ymax > 100.0,
        "the trace is in world coordinates on the bent road: |y| ≤ {ymax}"
    );
    // The scenario written beside it carries the reference line and loads back.
    let s = Scenario::load(&out.join("scenario.toml")).unwrap();
    assert!(s.road.reference.is_some());
    assert_eq!(s, Scenario::e2_curved(1));
}

/// One `iaplan plan` request on the bent road (SPEC §10 with `road.reference`): the ego in
/// the left lane of the first 400 m bend, a slower car ahead of it; the answer follows the
/// bend in world coordinates and stays on the road.
#[test]
fn a_planning_request_on_the_curved_road_is_answered_along_the_road() {
    let road = builtin::e2_curved();
    let pts = builtin::integrate_curve(builtin::e2_curved_curvature, builtin::LENGTH, 10.0);
    let at = |s: f64, d: f64| road.to_world(iaplan::road::Frenet { s, d });
    let psi = |s: f64| road.reference().point(s).heading;
    let (e, c) = (at(400.0, 6.0), at(440.0, 6.0));
    let req = serde_json::json!({
        "t": 0.0,
        "road": {
            "reference": pts,
            "lanes": [{"center": 2.0, "width": 4.0}, {"center": 6.0, "width": 4.0}]
        },
        "ego": {"x": e[0], "y": e[1], "heading": psi(400.0), "vx": 28.0, "vy": 0.0,
                "yaw_rate": 28.0 / 394.0, "steer": 0.0, "accel": 0.0},
        "vehicles": [{"id": 1, "x": c[0], "y": c[1], "heading": psi(440.0), "speed": 22.0,
                      "length": 4.8, "width": 1.9}],
        "desired_speed": 30.0,
        "target_lane": null
    });
    let dir = temp_dir("plan");
    let file = dir.join("req.json");
    std::fs::write(&file, req.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("plan")
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_ne!(r["status"], "fallback", "{r}");
    let traj = r["trajectory"].as_array().unwrap();
    let last = &traj[traj.len() - 1];
    let (x, y) = (last["x"].as_f64().unwrap(), last["y"].as_f64().unwrap());
    let f = road.to_frenet([x, y]);
    assert!(f.s > 550.0, "it went along the road: s = {}", f.s);
    for p in traj {
        let q = road.to_frenet([p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap()]);
        assert!(q.d > 0.9 && q.d < 7.1, "off its lanes: {p}");
        let h = p["heading"].as_f64().unwrap();
        assert!(
            (h - psi(q.s)).abs() < 0.1,
            "heading {h} vs road {}",
            psi(q.s)
        );
    }
    // A bad reference is named.
    let mut bad = req.clone();
    bad["road"]["reference"] = serde_json::json!([[0.0, 0.0]]);
    std::fs::write(&file, bad.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .arg("plan")
        .arg(&file)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("road.reference"), "{text}");
}

#[test]
fn scenario_road_fields_are_named_when_wrong() {
    let base = Scenario::e2_curved(0);
    let mut s = base.clone();
    s.road.reference = Some(vec![[0.0, 0.0], [0.0, 0.0], [10.0, 0.0]]);
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("road.reference[1]"), "{e}");
    let mut s = base.clone();
    s.road.lanes[0].start = Some(100.0);
    s.road.lanes[0].end = Some(50.0);
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("road.lanes[0].end"), "{e}");
    let mut s = Scenario::exit(0);
    s.road.route = Some(iaplan::road::spec::RouteDemandSpec {
        lane: 0,
        by_station: 2800.0,
    });
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("road.route.by_station"), "{e}");
    // A road the planner's frame refuses (a 100 m radius) is an error of the run, not a panic.
    let mut s = base;
    let tight = builtin::integrate_curve(|x| if x > 100.0 { 0.01 } else { 0.0 }, 600.0, 5.0);
    s.road.reference = Some(tight);
    s.vehicles.clear();
    s.end_x = Some(500.0);
    let opts = RunOptions::default();
    let e = iaplan::sim::run::run(&s, &opts, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("radius"), "{e}");
}

/// The right lane ends at 800 m (a merge; no route): the ego, starting in it, leaves it in
/// time, behind or ahead of E2's left-lane traffic, and never leaves the road.
#[test]
fn a_lane_that_ends_is_left_in_time() {
    let p = vehicle::VehicleParams::default();
    let mut s = Scenario::e2(0);
    s.name = "merge".into();
    s.road.lanes[0].end = Some(800.0);
    s.vehicles.retain(|v| v.y == 6.0);
    s.end_x = Some(1200.0);
    s.duration_s = 100.0;
    for baseline in [false, true] {
        let r = run(&s, baseline);
        let m = &r.metrics;
        assert_eq!(m.collisions, 0, "baseline {baseline}");
        assert_eq!(m.offroad_s, 0.0, "baseline {baseline}");
        assert!(m.reached_end, "baseline {baseline}");
        let at = r
            .ego
            .iter()
            .find(|e| Rect::ego(&p, &e.state).cx >= 780.0)
            .unwrap();
        let (lo, _) = Rect::ego(&p, &at.state).y_extent();
        assert!(
            lo >= 4.0,
            "baseline {baseline}: at 780 m the ego is not in the left lane: {lo}"
        );
    }
}

/// A measurement over many seeds, not a test (ignored; run it by hand):
///
/// ```sh
/// IAPLAN_ROADS_BUILTIN=exit IAPLAN_ROADS_SEEDS=0..50 IAPLAN_ROADS_PLANNERS=ia,baseline \
///   cargo test --release -p iaplan --test roads_closed_loop -- --ignored --nocapture measure
/// ```
///
/// Prints one line per (planner, seed) — finished, travel time, collisions, off-road time,
/// on `exit` whether the ego was in the exit lane by station 2500 m and the station where it
/// entered it for good (`exit_lane_entry_m`, the rectangle centre's), on `e2-curved` the
/// largest offset of the ego's rectangle centre from its target lane's centre in the 400 m
/// arcs wherever that target has held for 10 s (lane keeping, not lane changes) — and
/// a total per planner. `IAPLAN_ROADS_JOBS` (default 2) runs that many at a time; with
/// `IAPLAN_ROADS_OUT=FILE` the lines also go to FILE as JSON (a relative FILE from the
/// repository's root).
#[test]
#[ignore = "a measurement over many seeds; see its documentation"]
fn measure() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let name = env("IAPLAN_ROADS_BUILTIN", "e2-curved");
    let seeds = iaplan::sim::batch::parse_seeds(&env("IAPLAN_ROADS_SEEDS", "0..2")).unwrap();
    let planners: Vec<bool> = env("IAPLAN_ROADS_PLANNERS", "ia,baseline")
        .split(',')
        .map(|p| match p.trim() {
            "ia" => false,
            "baseline" => true,
            other => panic!("IAPLAN_ROADS_PLANNERS: unknown planner {other:?} (ia, baseline)"),
        })
        .collect();
    let jobs: usize = env("IAPLAN_ROADS_JOBS", "2").parse().unwrap();
    let mut cases = Vec::new();
    for &b in &planners {
        for seed in seeds.clone() {
            cases.push((seed, b));
        }
    }
    let p = vehicle::VehicleParams::default();
    let curved = builtin::e2_curved();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for _ in 0..jobs.max(1) {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&(seed, baseline)) = cases.get(i) else {
                    break;
                };
                let s = Scenario::builtin(&name, seed).expect("a seeded built-in");
                let r = run(&s, baseline);
                let m = &r.metrics;
                // In the exit lane by station 2500 m: the ego's rectangle within lane 0 at
                // the first sample at or past it.
                let exit_ok = (name == "exit").then(|| {
                    r.ego
                        .iter()
                        .find(|e| Rect::ego(&p, &e.state).cx >= builtin::EXIT_STATION)
                        .is_some_and(|e| {
                            let (lo, hi) = Rect::ego(&p, &e.state).y_extent();
                            lo >= 0.0 && hi <= 4.0
                        })
                });
                // Where the ego entered the exit lane for good before station 2500 m: the
                // rectangle centre's station at the first sample of the last stretch within
                // lane 0 (none if it was not in the lane at 2500 m).
                let exit_entry = (name == "exit").then(|| {
                    let mut entry: Option<f64> = None;
                    for e in &r.ego {
                        let rect = Rect::ego(&p, &e.state);
                        if rect.cx >= builtin::EXIT_STATION {
                            break;
                        }
                        let (lo, hi) = rect.y_extent();
                        if lo >= 0.0 && hi <= 4.0 {
                            entry.get_or_insert(rect.cx);
                        } else {
                            entry = None;
                        }
                    }
                    entry
                });
                // Lane keeping in the 400 m arcs: the ego's rectangle centre against the centre
                // of its target lane, at samples where that target has not changed for
                // KEEP_S (a lane change, or one begun and given up, is not lane keeping).
                const KEEP_S: f64 = 10.0;
                let bend = (name == "e2-curved").then(|| {
                    let mut worst = 0.0f64;
                    let mut since = f64::NEG_INFINITY;
                    let mut last: Option<usize> = None;
                    for e in &r.ego {
                        if last != Some(e.target_lane) {
                            since = e.t;
                            last = Some(e.target_lane);
                        }
                        let f = curved.to_frenet([e.state[vehicle::X], e.state[vehicle::Y]]);
                        let k = curved.reference().point(f.s).curvature;
                        if (k.abs() - 1.0 / 400.0).abs() > 1e-6 || e.t - since < KEEP_S {
                            continue;
                        }
                        let rect = Rect::ego(&p, &e.state);
                        let c = curved.to_frenet([rect.cx, rect.cy]);
                        let lane_d = [2.0, 6.0][e.target_lane];
                        worst = worst.max((c.d - lane_d).abs());
                    }
                    worst
                });
                let line = serde_json::json!({
                    "builtin": name, "seed": seed,
                    "planner": if baseline { "baseline" } else { "ia" },
                    "reached_end": m.reached_end, "travel_time_s": m.travel_time_s,
                    "collisions": m.collisions, "offroad_s": m.offroad_s,
                    "lane_changes": m.lane_changes, "fallbacks": m.fallbacks,
                    "exit_lane_by_2500": exit_ok, "exit_lane_entry_m": exit_entry.flatten(),
                    "bend_max_offset_m": bend,
                });
                println!("{line}");
                out.lock().unwrap().push((i, line));
            });
        }
    });
    let mut v = out.into_inner().unwrap();
    v.sort_by_key(|x| x.0);
    let lines: Vec<serde_json::Value> = v.into_iter().map(|x| x.1).collect();
    for planner in ["ia", "baseline"] {
        let of: Vec<&serde_json::Value> =
            lines.iter().filter(|l| l["planner"] == planner).collect();
        if of.is_empty() {
            continue;
        }
        let n = of.len();
        let finished = of.iter().filter(|l| l["reached_end"] == true).count();
        let coll: u64 = of.iter().map(|l| l["collisions"].as_u64().unwrap()).sum();
        let off: f64 = of.iter().map(|l| l["offroad_s"].as_f64().unwrap()).sum();
        let tt: Vec<f64> = of
            .iter()
            .filter_map(|l| l["travel_time_s"].as_f64())
            .collect();
        let mean = tt.iter().sum::<f64>() / tt.len().max(1) as f64;
        let exits = of.iter().filter(|l| l["exit_lane_by_2500"] == true).count();
        let bend = of
            .iter()
            .filter_map(|l| l["bend_max_offset_m"].as_f64())
            .fold(0.0f64, f64::max);
        let latest_entry = of
            .iter()
            .filter_map(|l| l["exit_lane_entry_m"].as_f64())
            .fold(f64::NEG_INFINITY, f64::max);
        println!(
            "{name} {planner}: {n} seeds, {finished} finished, {coll} collisions, {off:.2} s off-road, mean travel {mean:.2} s, exit lane by 2500 m in {exits} (latest entry at station {latest_entry:.0} m), largest offset in the 400 m arcs {bend:.3} m"
        );
    }
    if let Ok(path) = std::env::var("IAPLAN_ROADS_OUT") {
        // Tests run in crates/iaplan: a relative path is taken from the repository's root.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(path);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).unwrap_or_else(|e| {
                panic!("IAPLAN_ROADS_OUT: cannot create {}: {e}", dir.display())
            });
        }
        std::fs::write(&path, serde_json::to_string_pretty(&lines).unwrap())
            .unwrap_or_else(|e| panic!("IAPLAN_ROADS_OUT: cannot write {}: {e}", path.display()));
    }
}
