//! Sharded batches from the outside: `iaplan e2 --shard K/N` runs every N-th seed of the
//! range, `iaplan merge DIR...` combines the shards' per-seed outputs into what one run over
//! the whole range writes (the same per-seed metrics and aggregate; planning times aside,
//! which are wall-clock, and exactly, timings included, when the parts are one run's own).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn iaplan(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_iaplan"))
        .args(args)
        .output()
        .expect("iaplan runs")
}

fn ok(args: &[&str]) -> String {
    let o = iaplan(args);
    assert!(
        o.status.success(),
        "iaplan {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const TIMING: [&str; 3] = ["plan_p50_ms", "plan_p99_ms", "plan_max_ms"];

/// The value without the wall-clock fields.
fn untimed(v: &Value) -> Value {
    match v {
        Value::Object(m) => Value::Object(
            m.iter()
                .filter(|(k, _)| !TIMING.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), untimed(v)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(untimed).collect()),
        other => other.clone(),
    }
}

fn per_seed(dir: &Path) -> Value {
    serde_json::from_str(&read(&dir.join("e2_per_seed.json"))).unwrap()
}

#[test]
fn shards_merge_into_the_numbers_of_one_run() {
    let tmp = tempdir("shards");
    let whole = tmp.join("whole");
    let json = ok(&[
        "e2",
        "--seeds",
        "3..6",
        "--json",
        "--out",
        whole.to_str().unwrap(),
    ]);
    let whole_json: Value = serde_json::from_str(&json).unwrap();
    let (a, b) = (tmp.join("k0"), tmp.join("k1"));
    ok(&[
        "e2",
        "--seeds",
        "3..6",
        "--shard",
        "0/2",
        "--json",
        "--out",
        a.to_str().unwrap(),
    ]);
    ok(&[
        "e2",
        "--seeds",
        "3..6",
        "--shard",
        "1/2",
        "--json",
        "--out",
        b.to_str().unwrap(),
    ]);
    let seeds = |d: &Path| -> Vec<u64> {
        per_seed(d)["planners"][0]["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["seed"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(seeds(&a), [3, 5]);
    assert_eq!(seeds(&b), [4]);
    // Merged in either order: the aggregate and the per-seed metrics of the whole run.
    let merged = tmp.join("merged");
    let out = ok(&[
        "merge",
        b.to_str().unwrap(),
        a.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
        "--json",
    ]);
    let merged_json: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(untimed(&merged_json), untimed(&whole_json));
    assert_eq!(
        untimed(&per_seed(&merged)["planners"]),
        untimed(&per_seed(&whole)["planners"])
    );
    assert_eq!(seeds(&merged), [3, 4, 5]);
    // The merge's own numbers are exact: merging one run's own outputs rewrites its files
    // byte for byte, timings included.
    let again = tmp.join("again");
    ok(&[
        "merge",
        whole.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    for f in ["e2_summary.json", "e2_per_seed.csv"] {
        assert_eq!(read(&again.join(f)), read(&whole.join(f)), "{f}");
    }
    // And the merged aggregate is the aggregate of the shards' per-seed values.
    let m: Value = serde_json::from_str(&read(&merged.join("e2_summary.json"))).unwrap();
    let p50: Vec<f64> = [&a, &b]
        .iter()
        .flat_map(|d| {
            per_seed(d)["planners"][0]["runs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| {
                    (
                        r["seed"].as_u64().unwrap(),
                        r["plan_p50_ms"].as_f64().unwrap(),
                    )
                })
                .collect::<Vec<_>>()
        })
        .collect::<std::collections::BTreeMap<_, _>>()
        .into_values()
        .collect();
    let worst = p50.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(
        m["planners"][0]["plan_p50_ms"]["worst"].as_f64().unwrap(),
        worst
    );
}

#[test]
fn bad_shards_and_merges_are_named() {
    let tmp = tempdir("bad");
    for (args, want) in [
        (
            vec!["e2", "--seeds", "0..4", "--shard", "4/4"],
            "K must be below N",
        ),
        (
            vec!["e2", "--seeds", "0..4", "--shard", "0/0"],
            "N must be at least 1",
        ),
        (
            vec!["e2", "--seeds", "0..4", "--shard", "1-4"],
            "expected K/N",
        ),
        (
            vec!["e2", "--seeds", "0..2", "--shard", "3/4"],
            "has no seed",
        ),
        (vec!["merge", "/nonexistent/shard"], "/nonexistent/shard"),
    ] {
        let o = iaplan(&args);
        assert!(!o.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{want:?} in {err:?}");
    }
    let a = tmp.join("a");
    ok(&["e2", "--seeds", "7", "--out", a.to_str().unwrap(), "--json"]);
    let o = iaplan(&[
        "merge",
        a.to_str().unwrap(),
        a.to_str().unwrap(),
        "--out",
        tmp.join("m").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("seed 7"), "{err}");
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_shard_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
