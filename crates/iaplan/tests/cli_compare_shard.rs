//! Sharded comparisons from the outside: `iaplan compare --shard K/N` runs every N-th seed of
//! `--seeds` (and of `--ablation-seeds`) for every planner, external ones included, and
//! `iaplan merge DIR...` combines the shards' folders into what one `compare` over the whole
//! range writes: the same per-seed metrics, aggregates, table and figures (planning times
//! aside, which are wall-clock; those are checked to be the aggregate of the shards' own
//! per-seed values). Parts of different comparisons are refused, naming folder and field.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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

/// The error of a command that must fail; never a panic.
fn fails(args: &[&str]) -> String {
    let o = iaplan(args);
    assert!(!o.status.success(), "iaplan {args:?} should fail");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json_file(p: &Path) -> Value {
    serde_json::from_str(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Wall-clock fields: every planning time (`plan_p50_ms`, `plan_p99_ms`, `plan_max_ms`) and
/// an external planner's own and round-trip times (`peer_core_p50_ms`, `round_trip_p50_ms`).
fn is_timing(key: &str) -> bool {
    key.ends_with("_ms")
}

/// The value without the wall-clock fields.
fn untimed(v: &Value) -> Value {
    match v {
        Value::Object(m) => Value::Object(
            m.iter()
                .filter(|(k, _)| !is_timing(k))
                .map(|(k, v)| (k.clone(), untimed(v)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(untimed).collect()),
        other => other.clone(),
    }
}

/// Every wall-clock field of `v` with its path; each must be a finite number (a `Stat`'s
/// mean and worst, or a plain number).
fn timings(v: &Value, path: &str, out: &mut Vec<(String, f64)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = format!("{path}.{k}");
                if is_timing(k) {
                    let nums: Vec<(String, &Value)> = match x {
                        Value::Object(s) => {
                            s.iter().map(|(n, y)| (format!("{p}.{n}"), y)).collect()
                        }
                        _ => vec![(p.clone(), x)],
                    };
                    for (p, y) in nums {
                        let f = y
                            .as_f64()
                            .unwrap_or_else(|| panic!("{p} = {y}: not a number"));
                        assert!(f.is_finite(), "{p} = {f}");
                        out.push((p, f));
                    }
                } else {
                    timings(x, &p, out);
                }
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                timings(x, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// The table without its timing rows (`plan p50 [ms]`, `plan p99 [ms]`).
fn untimed_table(t: &str) -> Vec<&str> {
    t.lines().filter(|l| !l.contains("[ms]")).collect()
}

/// The CSV without its timing columns.
fn untimed_csv(t: &str) -> Vec<Vec<String>> {
    let mut lines = t.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..head.len()).filter(|&i| !is_timing(head[i])).collect();
    std::iter::once(head.join(","))
        .chain(lines.map(str::to_string))
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| cells[i].to_string()).collect()
        })
        .collect()
}

fn tempdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_compare_shard_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One run's per-seed values of `key` for planner `i` of a per-seed file, by seed.
fn per_seed_values(file: &Value, i: usize, key: &str) -> BTreeMap<u64, f64> {
    file["planners"][i]["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["seed"].as_u64().unwrap(), r[key].as_f64().unwrap()))
        .collect()
}

#[test]
fn compare_shards_merge_into_the_outputs_of_one_run() {
    let tmp = tempdir("merge");
    // The cheapest planner, one in another process (the planning service as a SPEC §12
    // peer), and the swept-rows ablation on one seed: with three shards, two of them have no
    // ablation seed. The IA planner's instantaneous rows of the ablation run on their own,
    // as it is not among the planners.
    let serve = format!("external:{} serve", env!("CARGO_BIN_EXE_iaplan"));
    let planners = format!("baseline,{serve}");
    let args = |out: &Path, shard: Option<&str>| -> Vec<String> {
        let mut v: Vec<String> = [
            "compare",
            "--seeds",
            "0..6",
            "--ablation-seeds",
            "0..1",
            "--planners",
            &planners,
            "--jobs",
            "1",
            "--json",
            "--out",
            s(out),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        if let Some(k) = shard {
            v.extend(["--shard".to_string(), k.to_string()]);
        }
        v
    };
    let run = |out: &Path, shard: Option<&str>| -> Value {
        let a = args(out, shard);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        serde_json::from_str(&ok(&a)).unwrap()
    };
    let whole = tmp.join("whole");
    let whole_json = run(&whole, None);
    let shards: Vec<PathBuf> = (0..3).map(|k| tmp.join(format!("k{k}"))).collect();
    for (k, dir) in shards.iter().enumerate() {
        let j = run(dir, Some(&format!("{k}/3")));
        assert_eq!(j["shard"], format!("{k}/3"), "{j}");
    }

    // Each shard ran its seeds (positions k, k + 3) for every planner, the ablation's seed 0
    // in shard 0 only, and only shard 0 holds the plot seed's runs; no shard draws figures.
    for (k, dir) in shards.iter().enumerate() {
        let f = json_file(&dir.join("compare_per_seed.json"));
        assert_eq!(f["command"], "compare");
        assert_eq!(f["shard"], format!("{k}/3"));
        for i in 0..2 {
            let seeds: Vec<u64> = per_seed_values(&f, i, "mean_speed").into_keys().collect();
            assert_eq!(seeds, [k as u64, k as u64 + 3], "shard {k}, planner {i}");
        }
        let abl = f["ablation"]["planners"].as_array().unwrap();
        assert_eq!(abl.len(), 2);
        for p in abl {
            assert_eq!(p["runs"].as_array().unwrap().len(), usize::from(k == 0));
        }
        assert_eq!(dir.join("compare_plot_seed.json").exists(), k == 0, "{k}");
        assert!(!dir.join("fig13_lanes.png").exists());
        assert!(!dir.join("distributions.png").exists());
    }

    // Merged in any order: every non-wall-clock field of the JSON, of the summary file and
    // of the per-seed file is the whole run's, and so is the table but for its timing rows.
    let merged = tmp.join("merged");
    let out = ok(&[
        "merge",
        s(&shards[2]),
        s(&shards[0]),
        s(&shards[1]),
        "--out",
        s(&merged),
        "--json",
    ]);
    let merged_json: Value = serde_json::from_str(&out).unwrap();
    assert!(merged_json.get("shard").is_none(), "{merged_json}");
    assert_eq!(untimed(&merged_json), untimed(&whole_json));
    assert_eq!(json_file(&merged.join("compare_summary.json")), merged_json);
    let planners_of = |j: &Value| -> Vec<String> {
        j["planners"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["planner"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(planners_of(&merged_json), ["werling-mpdm", serve.as_str()]);
    for p in merged_json["planners"].as_array().unwrap() {
        assert_eq!(p["seeds"], serde_json::json!([0, 1, 2, 3, 4, 5]), "{p}");
    }
    let abl = merged_json["ablation"].as_array().unwrap();
    assert_eq!(abl.len(), 2);
    assert_eq!(abl[1]["planner"], "iaplan-swept");
    assert_eq!(abl[1]["seeds"], serde_json::json!([0]));
    assert_eq!(
        untimed(&json_file(&merged.join("compare_per_seed.json"))),
        untimed(&json_file(&whole.join("compare_per_seed.json")))
    );
    let (mt, wt) = (
        read(&merged.join("compare_table.md")),
        read(&whole.join("compare_table.md")),
    );
    assert_eq!(untimed_table(&mt), untimed_table(&wt));
    assert!(
        mt.contains("plan p99 [ms]") && mt.contains("Ablation"),
        "{mt}"
    );
    assert_eq!(
        untimed_csv(&read(&merged.join("compare_per_seed.csv"))),
        untimed_csv(&read(&whole.join("compare_per_seed.csv")))
    );
    // Fig. 13 and 14 draw no timing: the merge's are the whole run's, byte for byte.
    for f in [
        "fig13_lanes.png",
        "fig13_lanes.svg",
        "fig14_speed.png",
        "fig14_speed.svg",
    ] {
        assert_eq!(
            std::fs::read(merged.join(f)).unwrap(),
            std::fs::read(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    assert!(merged.join("distributions.png").exists());

    // The timings exist and are finite, and the merged ones are the aggregate of the shards'
    // per-seed values (mean in seed order, worst = largest).
    let mut t = Vec::new();
    timings(&merged_json, "", &mut t);
    for key in ["plan_p50_ms", "plan_p99_ms"] {
        assert!(t.iter().any(|(p, _)| p.contains(key)), "{key}: {t:?}");
    }
    assert!(
        t.iter().any(|(p, _)| p.contains("round_trip_p50_ms")),
        "the external planner's round trip: {t:?}"
    );
    let mut w = Vec::new();
    timings(&whole_json, "", &mut w);
    assert_eq!(
        t.iter().map(|(p, _)| p).collect::<Vec<_>>(),
        w.iter().map(|(p, _)| p).collect::<Vec<_>>()
    );
    for i in 0..2 {
        let mut p99 = BTreeMap::new();
        for d in &shards {
            p99.extend(per_seed_values(
                &json_file(&d.join("compare_per_seed.json")),
                i,
                "plan_p99_ms",
            ));
        }
        let v: Vec<f64> = p99.into_values().collect();
        let agg = &merged_json["planners"][i]["plan_p99_ms"];
        assert_eq!(
            agg["mean"].as_f64().unwrap(),
            v.iter().sum::<f64>() / v.len() as f64
        );
        assert_eq!(
            agg["worst"].as_f64().unwrap(),
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        );
    }

    // Exact, timings included: merging the whole run's own folder rewrites every file it
    // wrote byte for byte.
    let again = tmp.join("again");
    ok(&["merge", s(&whole), "--out", s(&again)]);
    let mut names: Vec<_> = std::fs::read_dir(&whole)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert!(names.len() >= 11, "{names:?}");
    for f in names {
        assert_eq!(
            std::fs::read(again.join(&f)).unwrap(),
            std::fs::read(whole.join(&f)).unwrap(),
            "{f:?}"
        );
    }
}

#[test]
fn parts_of_different_comparisons_are_refused_by_folder_and_field() {
    let tmp = tempdir("bad");
    let dir = |name: &str| tmp.join(name);
    // The cheapest comparison: the baseline alone, no ablation unless `extra` asks for one.
    let compare = |name: &str, extra: &[&str]| {
        let out = dir(name);
        let given = |flag: &str| extra.contains(&flag);
        let mut a = vec!["compare", "--seeds", "0..3"];
        if !given("--planners") {
            a.extend(["--planners", "baseline"]);
        }
        if !given("--ablation-seeds") {
            a.extend(["--ablation-seeds", ""]);
        }
        a.extend(["--jobs", "1", "--json", "--out", s(&out)]);
        a.extend_from_slice(extra);
        ok(&a);
        out
    };
    let k: Vec<PathBuf> = (0..3)
        .map(|i| compare(&format!("k{i}"), &["--shard", &format!("{i}/3")]))
        .collect();
    let (k0, k1, k2) = (s(&k[0]), s(&k[1]), s(&k[2]));
    let m = s(&tmp).to_string() + "/m";
    // The shards alone merge.
    ok(&["merge", k0, k1, k2, "--out", &m]);

    // A missing shard, a shard twice.
    let e = fails(&["merge", k0, k2, "--out", &m]);
    assert!(e.contains("seed 1 of 0..3") && e.contains("missing"), "{e}");
    let e = fails(&["merge", k0, k1, k2, k1, "--out", &m]);
    assert!(e.contains("seed 1") && e.contains(k1), "{e}");

    // Another traffic model, other planners, another plot seed, an ablation in one part only.
    for (name, extra, field, value) in [
        (
            "interactive",
            vec!["--traffic", "interactive", "--shard", "1/3"],
            "`traffic`",
            "interactive",
        ),
        (
            "two",
            vec!["--planners", "baseline,baseline", "--shard", "1/3"],
            "`planners`",
            "[\"werling-mpdm\", \"werling-mpdm\"]",
        ),
        (
            "plot",
            vec!["--plot-seed", "1", "--shard", "1/3"],
            "`plot_seed` is 1",
            "0 in",
        ),
        // Shard 1 of the ablation range 0..1 has no ablation seed: nothing swept to run.
        (
            "ablation",
            vec!["--ablation-seeds", "0..1", "--shard", "1/3"],
            "`ablation`",
            "present",
        ),
    ] {
        let other = compare(name, &extra);
        let e = fails(&["merge", k0, s(&other), k2, "--out", &m]);
        assert!(
            e.contains(s(&other)) && e.contains(field) && e.contains(value) && e.contains(k0),
            "{name}: {e}"
        );
    }

    // An e2 batch with a comparison; a folder holding both.
    let e2 = dir("e2");
    ok(&[
        "e2",
        "--seeds",
        "1",
        "--planner",
        "baseline",
        "--json",
        "--out",
        s(&e2),
    ]);
    let e = fails(&["merge", k0, s(&e2), k2, "--out", &m]);
    assert!(
        e.contains(s(&e2)) && e.contains("`command`") && e.contains("\"e2\""),
        "{e}"
    );
    ok(&[
        "e2",
        "--seeds",
        "1",
        "--planner",
        "baseline",
        "--json",
        "--out",
        k1,
    ]);
    let e = fails(&["merge", k0, k1, k2, "--out", &m]);
    assert!(e.contains(k1) && e.contains("both"), "{e}");
    // … which the per-seed file itself resolves.
    let k1_file = k[1].join("compare_per_seed.json");
    ok(&["merge", k0, s(&k1_file), k2, "--out", &m]);

    // E2 batches are checked the same way: another traffic model, a missing shard.
    let e2_shard = |name: &str, shard: &str, traffic: &str| {
        let out = dir(name);
        ok(&[
            "e2",
            "--seeds",
            "0..2",
            "--shard",
            shard,
            "--planner",
            "baseline",
            "--traffic",
            traffic,
            "--json",
            "--out",
            s(&out),
        ]);
        out
    };
    let (a, b) = (
        e2_shard("a", "0/2", "e2"),
        e2_shard("b", "1/2", "interactive"),
    );
    let e = fails(&["merge", s(&a), s(&b), "--out", &m]);
    assert!(
        e.contains(s(&b)) && e.contains("`traffic`") && e.contains("\"interactive\""),
        "{e}"
    );
    let e = fails(&["merge", s(&a), "--out", &m]);
    assert!(e.contains("seed 1 of 0..2"), "{e}");

    // --shard as `e2 --shard` takes it.
    for (shard, want) in [
        ("3/3", "K must be below N"),
        ("0/0", "N must be at least 1"),
        ("1-3", "expected K/N"),
    ] {
        let e = fails(&["compare", "--seeds", "0..3", "--shard", shard]);
        assert!(e.contains(want) && e.contains(shard), "{e}");
    }
    let e = fails(&["compare", "--seeds", "0..2", "--shard", "2/3"]);
    assert!(
        e.contains("2/3") && e.contains("0..2") && e.contains("no seed"),
        "{e}"
    );
}
