//! `iaplan sim` and `iaplan e2` from the outside: spawn the binary, read the files back.

use std::process::Command;

fn iaplan(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(args)
        .output()
        .expect("iaplan runs")
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("iaplan-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn sim_writes_trace_summary_and_scenario_that_reruns_identically() {
    let dir = temp_dir("sim");
    let out = dir.join("run");
    let o = iaplan(&[
        "sim",
        "--builtin",
        "s1",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["collisions"], 0);
    assert_eq!(summary["scenario"], "s1");
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(trace.starts_with("t,id,x,y,heading,speed,length,width"));
    // 20 s at 0.1 s, ego and three cars.
    assert_eq!(trace.lines().count(), 1 + 201 * 4);
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(saved, summary);
    // The scenario it wrote runs to the byte-identical trace.
    let again = dir.join("again");
    let o = iaplan(&[
        "sim",
        out.join("scenario.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(again.join("trace.csv")).unwrap(),
        trace
    );
    // A generated E2 written to a file loads back.
    let e2 = dir.join("e2-4.toml");
    let o = iaplan(&[
        "sim",
        "--builtin",
        "e2",
        "--seed",
        "4",
        "--write-scenario",
        e2.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let text = std::fs::read_to_string(&e2).unwrap();
    assert!(text.contains("name = \"e2-seed4\""));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sim_names_what_is_wrong_with_a_scenario() {
    let dir = temp_dir("bad-scn");
    let good = dir.join("s1.toml");
    assert!(iaplan(&[
        "sim",
        "--builtin",
        "s1",
        "--write-scenario",
        good.to_str().unwrap()
    ])
    .status
    .success());
    let text = std::fs::read_to_string(&good).unwrap();
    for (bad, want) in [
        (
            text.replace("name = \"s1\"", "name = \"s1\"\nspeed_limit = 30"),
            "speed_limit",
        ),
        (
            text.replacen("speed = 23.0", "speed = -23.0", 1),
            "vehicles[0].speed = -23",
        ),
        (text.replacen("x = 100.0", "x = 8.0", 1), "overlaps"),
    ] {
        let path = dir.join("bad.toml");
        std::fs::write(&path, bad).unwrap();
        let o = iaplan(&[
            "sim",
            path.to_str().unwrap(),
            "--out",
            dir.join("o").to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{want}: {err}");
        assert!(!err.contains("panicked"));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn e2_json_has_the_documented_aggregates() {
    let dir = temp_dir("e2");
    let o = iaplan(&[
        "e2",
        "--seeds",
        "0..2",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p = &v["planners"][0];
    assert_eq!(p["planner"], "iaplan");
    assert_eq!(p["seeds"], serde_json::json!([0, 1]));
    for key in [
        "collisions",
        "offroad_s",
        "travel_time_s",
        "mean_speed",
        "lane_changes",
        "decision_switches",
        "rms_jerk",
        "min_gap_m",
        "min_ttc_s",
        "plan_p50_ms",
        "plan_p99_ms",
    ] {
        assert!(!p[key].is_null(), "{key} missing: {p}");
    }
    let csv = std::fs::read_to_string(dir.join("e2_per_seed.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3);
    assert!(iaplan(&["e2", "--seeds", "3..3"])
        .stderr
        .starts_with(b"error: seed range"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_runs_both_planners_on_the_same_seeds() {
    let dir = temp_dir("compare");
    let o = iaplan(&[
        "compare",
        "--seeds",
        "0..2",
        "--ablation-seeds",
        "",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let planners = v["planners"].as_array().unwrap();
    assert_eq!(planners.len(), 2);
    assert_eq!(planners[0]["planner"], "iaplan");
    assert_eq!(planners[1]["planner"], "werling-mpdm");
    for p in planners {
        assert_eq!(p["seeds"], serde_json::json!([0, 1]));
        for key in [
            "collisions",
            "travel_time_s",
            "lane_changes",
            "decision_switches",
            "plan_p99_ms",
        ] {
            assert!(!p[key].is_null(), "{key}");
        }
    }
    for name in [
        "compare_per_seed.csv",
        "compare_table.md",
        "compare_summary.json",
        "distributions.png",
        "fig13_lanes.png",
        "fig14_speed.png",
    ] {
        assert!(dir.join(name).exists(), "{name}");
    }
    let csv = std::fs::read_to_string(dir.join("compare_per_seed.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4);
    std::fs::remove_dir_all(&dir).unwrap();
}
