//! `iaplan plan` and `iaplan demo` from the outside: spawn the binary, read what it wrote.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn iaplan(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("iaplan runs");
    if let Some(s) = stdin {
        child.stdin.take().unwrap().write_all(s.as_bytes()).unwrap();
    }
    drop(child.stdin.take());
    child.wait_with_output().unwrap()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("iaplan-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn plan_answers_the_s1_request_with_a_merge() {
    let req = iaplan(&["plan", "--s1"], None);
    assert!(req.status.success());
    let dir = temp_dir("plan");
    let file = dir.join("s1.json");
    std::fs::write(&file, &req.stdout).unwrap();
    let out_file = dir.join("answer.json");
    let out = iaplan(
        &[
            "plan",
            file.to_str().unwrap(),
            "--out",
            out_file.to_str().unwrap(),
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one response line");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["target_lane"], 0);
    assert!(
        v["status"] == "optimal" || v["status"] == "approximate",
        "{}",
        v["status"]
    );
    let traj = v["trajectory"].as_array().unwrap();
    assert_eq!(traj.len(), 21);
    for key in ["t", "x", "y", "heading", "speed", "accel", "steer"] {
        assert!(traj[5][key].is_f64(), "{key}");
    }
    assert!(v["solve_ms"].as_f64().unwrap() > 0.0);
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    assert_eq!(saved["trajectory"], v["trajectory"]);
    // The same request on stdin gives the same trajectory.
    let again = iaplan(
        &["plan", "-"],
        Some(std::str::from_utf8(&req.stdout).unwrap()),
    );
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(w["trajectory"], v["trajectory"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn plan_names_what_is_wrong_with_a_request() {
    let req = String::from_utf8(iaplan(&["plan", "--s1"], None).stdout).unwrap();
    let cases = [
        (req.replace("\"vx\": 30.0", "\"vx\": -3.0"), "ego.vx"),
        (req[..req.len() / 2].to_string(), "malformed request"),
        (
            req.replace("\"width\": 4.0", "\"width\": 0.0"),
            "road.lanes[0].width",
        ),
        (
            req.replace("\"speed\": 23.0", "\"speed\": -1.0"),
            "vehicles[0].speed",
        ),
    ];
    for (text, field) in cases {
        let out = iaplan(&["plan", "-"], Some(&text));
        assert!(
            !out.status.success(),
            "accepted a request with a bad {field}"
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(field), "{field}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn demo_writes_the_plan_and_the_pictures() {
    let dir = temp_dir("demo");
    let out = iaplan(&["demo", "--out", dir.to_str().unwrap(), "--json"], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["s1"]["target_lane"], 0);
    assert!((v["s1"]["y_end_m"].as_f64().unwrap() - 2.0).abs() < 0.3);
    assert_eq!(v["e2"]["collisions"], 0);
    assert_eq!(v["e2"]["reached_end"], true);
    let files: Vec<String> = v["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    for name in [
        "s1_request.json",
        "s1_response.json",
        "fig9_top_view.svg",
        "fig9_top_view.png",
        "fig10_speed_accel.svg",
        "fig10_speed_accel.png",
        "fig11_distances.svg",
        "fig11_distances.png",
        "e2_trace.csv",
        "e2_summary.json",
        "e2_scenario.toml",
        "e2_replay.html",
    ] {
        let path = dir.join(name);
        assert!(
            files.iter().any(|f| f.ends_with(name)),
            "{name} not reported"
        );
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        if name.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}");
        } else if name.ends_with(".svg") {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"), "{name}");
        } else if name.ends_with(".csv") {
            assert!(bytes.starts_with(b"t,id,x,y,heading,speed,length,width"));
        } else if name.ends_with(".html") {
            let html = String::from_utf8_lossy(&bytes);
            assert!(html.contains("iaplan-replay/1") && !html.contains("https://"));
        } else if name.ends_with(".toml") {
            iaplan::sim::scenario::Scenario::from_toml(std::str::from_utf8(&bytes).unwrap())
                .unwrap();
        } else {
            serde_json::from_slice::<serde_json::Value>(&bytes).unwrap();
        }
    }
    // The written request answers to the written response.
    let answer = iaplan(
        &["plan", dir.join("s1_request.json").to_str().unwrap()],
        None,
    );
    let a: serde_json::Value = serde_json::from_slice(&answer.stdout).unwrap();
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("s1_response.json")).unwrap()).unwrap();
    assert_eq!(a["trajectory"], r["trajectory"]);
    std::fs::remove_dir_all(&dir).unwrap();
}
