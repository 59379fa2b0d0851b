//! The `iaplan bench` command from the outside: spawn the binary, read its JSON back.

use std::process::{Command, Output};

fn iaplan<I: IntoIterator<Item = S>, S: AsRef<std::ffi::OsStr>>(args: I) -> Output {
    Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(args)
        .output()
        .expect("iaplan runs")
}

#[test]
fn bench_json_has_the_documented_rows() {
    let out = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args([
            "bench",
            "--obstacles",
            "0,4",
            "--sequences",
            "1",
            "--cycles",
            "3",
            "--solver",
            "sqp",
            "--json",
        ])
        .output()
        .expect("iaplan runs");
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    let rows = v["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 2);
    for (row, n) in rows.iter().zip([0, 4]) {
        assert_eq!(row["solver"], "iaplan-sqp");
        assert_eq!(row["obstacles"], n);
        let p = |k: &str| {
            row[k]
                .as_f64()
                .unwrap_or_else(|| panic!("{k} missing in {row}"))
        };
        assert!(p("p50_ms") > 0.0 && p("p50_ms") <= p("p95_ms"));
        assert!(p("p95_ms") <= p("p99_ms") && p("p99_ms") <= p("max_ms"));
    }
}

#[test]
fn bench_rejects_bad_arguments_with_a_message() {
    let out = iaplan(["bench", "--obstacles", "500"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--obstacles 500"), "{err}");
    if !cfg!(feature = "ipopt") {
        let out = iaplan(["bench", "--solver", "ipopt"]);
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("--features ipopt"));
    }
}

#[test]
fn bench_out_file_is_written_whole() {
    let dir = std::env::temp_dir().join(format!("iaplan-bench-{}", std::process::id()));
    let path = dir.join("bench.json");
    let p = path.to_str().expect("temp path is UTF-8");
    let out = iaplan([
        "bench",
        "--obstacles",
        "2",
        "--sequences",
        "1",
        "--cycles",
        "2",
        "--solver",
        "sqp",
        "--out",
        p,
    ]);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["rows"][0]["obstacles"], 2);
    // the table went to stdout
    assert!(String::from_utf8_lossy(&out.stdout).contains("p99 ms"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_times_the_whole_planning_cycle() {
    let out = iaplan([
        "bench",
        "--obstacles",
        "6",
        "--sequences",
        "1",
        "--cycles",
        "4",
        "--solver",
        "planner",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let row = &v["rows"][0];
    assert_eq!(row["solver"], "iaplan-planner");
    assert_eq!(row["samples"], 4);
    let (h, p50) = (
        row["heuristic_p50_ms"].as_f64().unwrap(),
        row["p50_ms"].as_f64().unwrap(),
    );
    assert!(
        h > 0.0 && h < p50,
        "the heuristic is part of the cycle: {h} of {p50}"
    );
}

#[test]
fn bench_profile_prints_every_stage_per_obstacle_count() {
    let out = iaplan([
        "bench",
        "--profile",
        "--obstacles",
        "0,6",
        "--sequences",
        "1",
        "--cycles",
        "3",
    ]);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for block in ["0 obstacles", "6 obstacles"] {
        assert!(text.contains(block), "{text}");
    }
    for stage in [
        "prediction",
        "X–T searches + lane choice",
        "NLP build + warm start",
        "SQP 1 sensitivities",
        "SQP 1 QP",
        "SQP 1 line search",
        "check",
        "whole cycle",
    ] {
        // once per block ("check" also heads "check + fallback" when a fallback happened)
        let lines = text.lines().filter(|l| l.trim_start().starts_with(stage));
        assert!(lines.count() >= 2, "{stage}: {text}");
    }
    // p50 and p99 are numbers, p50 ≤ p99.
    for line in text.lines().filter(|l| l.contains("whole cycle")) {
        let f: Vec<f64> = line
            .split_whitespace()
            .rev()
            .take(2)
            .map(|v| v.parse().expect("a number"))
            .collect();
        assert!(f[1] <= f[0], "{line}");
    }
    let both = iaplan(["bench", "--profile", "--json"]);
    assert!(!both.status.success());
}
