//! `--deadline-ms` from the outside: `iaplan serve` answers with the SPEC §10 response's
//! optional `deadline` field when its budget has passed (and leaves it out otherwise), a bad
//! value is an error naming `deadline_ms`, and `iaplan bench` counts the cycles over the
//! budget and the plans from the deadline path.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn iaplan(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn s1_line() -> String {
    let out = iaplan(&["plan", "--s1"], "");
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    format!("{}\n", serde_json::to_string(&v).unwrap())
}

fn answers(args: &[&str]) -> Vec<serde_json::Value> {
    let line = s1_line();
    let out = iaplan(args, &line);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn serve_reports_a_passed_deadline_and_only_then() {
    let free = answers(&["serve"]);
    assert_eq!(free.len(), 1);
    assert!(free[0].get("deadline").is_none(), "{}", free[0]);
    assert_ne!(free[0]["status"], "fallback");

    let tight = answers(&["serve", "--deadline-ms", "1e-300"]);
    assert_eq!(tight[0]["deadline"], "before_heuristic", "{}", tight[0]);
    assert_eq!(tight[0]["status"], "fallback");
    // No previous plan on the first cycle, and the gentlest checked braking passes.
    assert_eq!(tight[0]["fallback"]["kind"], "brake");
    let why = tight[0]["fallback"]["reason"].as_str().unwrap();
    assert!(why.contains("deadline"), "{why}");
    assert_eq!(tight[0]["trajectory"].as_array().unwrap().len(), 21);

    // A budget no cycle reaches: the same answer as without one, but for the timings.
    let loose = answers(&["serve", "--deadline-ms", "1e9"]);
    let strip = |v: &serde_json::Value| {
        let mut v = v.clone();
        let o = v.as_object_mut().unwrap();
        o.remove("solve_ms");
        o.remove("timings");
        v
    };
    assert_eq!(strip(&loose[0]), strip(&free[0]));
}

#[test]
fn a_bad_deadline_is_an_error_naming_the_field() {
    for (cmd, bad) in [
        ("serve", "0"),
        ("serve", "-2"),
        ("sim", "NaN"),
        ("e2", "inf"),
    ] {
        let flag = format!("--deadline-ms={bad}");
        let mut args = vec![cmd, flag.as_str()];
        if cmd == "sim" {
            args.extend(["--builtin", "s1"]);
        }
        let out = iaplan(&args, "");
        assert!(!out.status.success(), "{cmd} {bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("deadline_ms"), "{cmd} {bad}: {err}");
    }
}

#[test]
fn bench_counts_the_cycles_over_the_deadline() {
    let out = iaplan(
        &[
            "bench",
            "--obstacles",
            "4",
            "--sequences",
            "1",
            "--cycles",
            "5",
            "--solver",
            "planner",
            "--deadline-ms",
            "1e-300",
        ],
        "",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(
        table.contains(
            "deadline, iaplan-planner at 4 obstacles: 5 of 5 cycles over it, 5 plans from the deadline path"
        ),
        "{table}"
    );
}
