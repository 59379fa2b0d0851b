//! Other planners in the same loop (SPEC §12) from the outside: `--planner external:CMD` with
//! tiny scripts that answer garbage, errors or nothing (planner failures, never a crash), with
//! `iaplan serve` itself as a working peer, `--planners` on `compare`, the courtesy and comfort
//! metrics of SPEC §13 in the JSON, and — when `tools/peers/setup.sh` has made its venv — the
//! FISS+ adapter on E2.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn iaplan(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(args)
        .output()
        .expect("iaplan runs")
}

fn json_of(o: &std::process::Output) -> Value {
    assert!(
        o.status.success(),
        "exit {:?}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("iaplan-peers-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sim_s1(planner: &str, name: &str) -> Value {
    let out = temp_dir(name);
    json_of(&iaplan(&[
        "sim",
        "--builtin",
        "s1",
        "--planner",
        planner,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]))
}

#[test]
fn a_peer_that_answers_garbage_errors_or_exits_fails_every_cycle_and_the_run_goes_on() {
    for (name, script) in [
        ("garbage", "while read l; do echo garbage; done"),
        (
            "error",
            r#"while read l; do echo '{"error": "no plan"}'; done"#,
        ),
        ("exit", "exit 3"),
    ] {
        let m = sim_s1(&format!("external:{script}"), name);
        let plans = m["plans"].as_u64().unwrap();
        assert_eq!(plans, 200, "{name}: 20 s at 10 Hz");
        assert_eq!(m["solver_failures"].as_u64().unwrap(), plans, "{name}: {m}");
        assert_eq!(m["fallbacks"].as_u64().unwrap(), plans, "{name}");
        // The emergency stop in lane: no collision, no lane change, slowing down.
        assert_eq!(m["collisions"], 0, "{name}");
        assert_eq!(m["lane_changes"], 0, "{name}");
        assert!(m["mean_speed"].as_f64().unwrap() < 25.0, "{name}: {m}");
        assert_eq!(m["offroad_s"].as_f64().unwrap(), 0.0, "{name}");
    }
}

#[test]
fn iaplan_serve_as_an_external_peer_drives_s1_like_the_planner_itself() {
    let serve = format!("external:{} serve", env!("CARGO_BIN_EXE_iaplan"));
    let m = sim_s1(&serve, "serve");
    assert_eq!(m["collisions"], 0);
    assert_eq!(m["solver_failures"], 0, "{m}");
    assert_eq!(m["plans"], 200);
    // S1's merge right for the exit, done through the line protocol.
    assert_eq!(m["lane_changes"], 1, "{m}");
    for key in [
        "max_follower_brake_mps2",
        "hard_brake_events",
        "rms_jerk",
        "max_abs_jerk",
        "plan_rms_jerk",
        "plan_max_abs_jerk",
    ] {
        assert!(m[key].as_f64().is_some_and(f64::is_finite), "{key}: {m}");
    }
}

#[test]
fn bad_planner_names_are_named() {
    for (arg, needle) in [
        ("warp", "warp"),
        ("external:", "external"),
        ("external:   ", "external"),
    ] {
        let o = iaplan(&["sim", "--builtin", "s1", "--planner", arg]);
        assert!(!o.status.success(), "{arg}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{arg}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = iaplan(&["e2", "--seeds", "0..1", "--traffic", "mobil"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("mobil"));
}

#[test]
fn compare_runs_every_named_planner_on_the_same_seeds_with_the_courtesy_metrics() {
    let out = temp_dir("compare");
    let serve = format!("external:{} serve", env!("CARGO_BIN_EXE_iaplan"));
    let m = json_of(&iaplan(&[
        "compare",
        "--seeds",
        "0..1",
        "--ablation-seeds",
        "",
        "--planners",
        &format!("ia,{serve}"),
        "--traffic",
        "interactive",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    let planners = m["planners"].as_array().unwrap();
    assert_eq!(planners.len(), 2, "{m}");
    assert_eq!(planners[0]["planner"], "iaplan");
    assert!(planners[1]["planner"]
        .as_str()
        .unwrap()
        .starts_with("external:"));
    for p in planners {
        assert_eq!(p["seeds"], serde_json::json!([0]));
        assert_eq!(p["collisions"], 0, "{p}");
        for key in [
            "max_follower_brake_mps2",
            "hard_brake_events",
            "plan_rms_jerk",
            "max_abs_jerk",
        ] {
            assert!(p.get(key).is_some(), "{key} missing: {p}");
        }
    }
    assert_eq!(m["traffic"], "interactive");
    let table = std::fs::read_to_string(out.join("compare_table.md")).unwrap();
    assert!(table.contains("max follower brake"), "{table}");
}

/// The FISS+ adapter (`tools/peers`), when its venv exists (`sh tools/peers/setup.sh`; CI
/// creates it): two E2 seeds in our loop, no collision, every cycle answered, the package's
/// version and its own planning time reported.
#[test]
fn fiss_plus_through_the_adapter_drives_e2() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = root.join("tools/peers/.venv/bin/python");
    if !python.exists() {
        eprintln!(
            "skipped: no {} (run tools/peers/setup.sh)",
            python.display()
        );
        return;
    }
    let adapter = root.join("tools/peers/fiss_adapter.py");
    let planner = format!(
        "external:{} {} --planner fiss_plus",
        python.display(),
        adapter.display()
    );
    let out = temp_dir("fiss");
    let m = json_of(&iaplan(&[
        "e2",
        "--seeds",
        "0..2",
        "--planner",
        &planner,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    let m = &m["planners"][0];
    assert_eq!(m["collisions"], 0, "{m}");
    assert_eq!(m["reached_end"], 2, "{m}");
    let peer = &m["peer"];
    assert_eq!(peer["package"], "fiss-planner", "{m}");
    assert_eq!(peer["version"], "1.0.0");
    assert_eq!(peer["planner"], "fiss_plus");
    assert!(
        m["peer_core_p50_ms"].as_f64().is_some_and(|v| v > 0.0),
        "{m}"
    );
    assert!(
        m["round_trip_p50_ms"].as_f64().is_some_and(|v| v > 0.0),
        "{m}"
    );
}
