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
