//! `iaplan soak` and `iaplan sim --faults` from the outside: spawn the binary, read the
//! output and the files back.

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

fn json(o: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

#[test]
fn soak_reports_its_scenes_and_one_scene_reruns_alone_to_the_same_numbers() {
    let dir = temp_dir("soak");
    let o = iaplan(&[
        "soak",
        "--scenes",
        "4",
        "--jobs",
        "2",
        "--duration",
        "4",
        "--json",
    ]);
    let r = json(&o);
    assert_eq!(r["scenes"], 4);
    assert_eq!(
        (r["scenes_e2"].as_u64(), r["scenes_interactive"].as_u64()),
        (Some(2), Some(2))
    );
    let failures = r["failures"].as_array().unwrap();
    for key in [
        "collisions_at_fault",
        "collisions_not_at_fault",
        "panics",
        "errors",
        "fallbacks",
        "plans",
    ] {
        assert!(r[key].as_u64().is_some(), "{key}: {r}");
    }
    let plans = r["plans"].as_u64().unwrap();
    assert!(
        plans <= 4 * 40 && plans > 4 * 30,
        "4 s at 10 Hz, less skipped cycles: {r}"
    );
    assert_eq!(
        o.status.success(),
        r["collisions_at_fault"] == 0 && r["panics"] == 0 && r["errors"] == 0
    );
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains('\r'),
        "no progress off a terminal"
    );
    // Scene 1 alone: the same numbers, its files, and its scenario file runs to the same
    // summary with `iaplan sim`.
    let one = dir.join("scene-1");
    let o1 = iaplan(&[
        "soak",
        "--first",
        "1",
        "--scenes",
        "1",
        "--duration",
        "4",
        "--out",
        one.to_str().unwrap(),
        "--json",
    ]);
    let r1 = json(&o1);
    assert_eq!(r1["scenes_interactive"], 1);
    assert_eq!(r1["first"], 1);
    let mine: Vec<&serde_json::Value> = failures.iter().filter(|f| f["index"] == 1).collect();
    assert_eq!(r1["failures"].as_array().unwrap().len(), mine.len());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["plans"], r1["plans"]);
    assert_eq!(summary["fallbacks"], r1["fallbacks"]);
    let scenario = std::fs::read_to_string(one.join("scenario.toml")).unwrap();
    assert!(scenario.contains("mobil = true"), "interactive traffic");
    assert!(std::fs::metadata(one.join("trace.csv")).unwrap().len() > 1000);
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("soak.json")).unwrap()).unwrap();
    assert_eq!(saved, r1);
    let again = dir.join("again");
    let o2 = iaplan(&[
        "sim",
        one.join("scenario.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--json",
    ]);
    let untimed = |mut v: serde_json::Value| {
        for k in ["plan_p50_ms", "plan_p99_ms", "plan_max_ms"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(
        untimed(json(&o2)),
        untimed(summary),
        "the scene's file reproduces it"
    );
    // The text report lists the counts.
    let o3 = iaplan(&[
        "soak",
        "--scenes",
        "2",
        "--duration",
        "2",
        "--traffic",
        "e2",
    ]);
    let text = String::from_utf8_lossy(&o3.stdout);
    for want in [
        "2 scenes (2 e2, 0 interactive)",
        "collisions at fault:",
        "collisions not at fault:",
        "panics: 0, errors: 0",
        "fallbacks:",
        "worst min gap:",
    ] {
        assert!(text.contains(want), "want {want:?} in\n{text}");
    }
}

#[test]
fn bad_soak_and_fault_arguments_are_named() {
    let o = iaplan(&["soak", "--traffic", "mobil"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("mobil") && e.contains("both"), "{e}");
    let o = iaplan(&["soak", "--duration", "0", "--scenes", "1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--duration = 0"));
    let o = iaplan(&["soak", "--scenes", "1", "--with-faults", "brake,rain"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--with-faults") && e.contains("\"rain\"") && e.contains("low-mu"),
        "{e}"
    );
    let o = iaplan(&["sim", "--builtin", "s1", "--faults", "noise,rain", "--json"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("\"rain\"") && e.contains("latency"), "{e}");
}

#[test]
fn sim_faults_presets_are_in_the_summary_and_the_written_scenario() {
    let dir = temp_dir("sim-faults");
    let out = dir.join("run");
    let o = iaplan(&[
        "sim",
        "--builtin",
        "s1",
        "--faults",
        "dropout,brake",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let m = json(&o);
    assert!(m["faults"]["dropouts"].as_u64().unwrap() > 0, "{m}");
    assert_eq!(m["faults"]["leader_brake_t_s"], 4.0);
    assert_eq!(
        m["collisions"].as_u64().unwrap(),
        m["collisions_at_fault"].as_u64().unwrap() + m["collisions_not_at_fault"].as_u64().unwrap()
    );
    let scenario = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(scenario.contains("[faults.dropout]") && scenario.contains("[faults.leader_brake]"));
    let plain = iaplan(&[
        "sim",
        "--builtin",
        "s1",
        "--out",
        dir.join("plain").to_str().unwrap(),
        "--json",
    ]);
    assert!(
        json(&plain).get("faults").is_none(),
        "absent without faults"
    );
}

#[test]
fn the_fault_filters_run_only_the_scenes_with_and_without_the_given_faults() {
    // Scenes 0..30 (1 s each): the ones with a braking leader and no cut-in, then the rest.
    let run = |filter: &[&str]| {
        let mut args = vec![
            "soak",
            "--scenes",
            "30",
            "--duration",
            "1",
            "--jobs",
            "2",
            "--json",
        ];
        args.extend_from_slice(filter);
        json(&iaplan(&args))
    };
    let count = |r: &serde_json::Value, fault: &str| {
        r["fault_scenes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e[0] == fault)
            .unwrap()[1]
            .as_u64()
            .unwrap()
    };
    let all = run(&[]);
    let only = run(&["--with-faults", "brake", "--without-faults", "cut-in"]);
    let scenes = only["scenes"].as_u64().unwrap();
    assert!(scenes > 0 && scenes < 30, "{only}");
    assert_eq!(count(&only, "brake"), scenes, "every scene has the brake");
    assert_eq!(count(&only, "cut-in"), 0, "none has the cut-in");
    assert_eq!(only["with_faults"], serde_json::json!(["brake"]));
    assert_eq!(only["end"], 30);
    let rest = run(&["--without-faults", "brake"]);
    assert_eq!(count(&rest, "brake"), 0);
    assert_eq!(
        rest["scenes"].as_u64().unwrap() + count(&all, "brake"),
        30,
        "the scenes without the brake and the ones with it are all 30"
    );
}
