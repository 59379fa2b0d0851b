//! The files and summaries of one closed-loop run (`iaplan sim`) and of an E2 batch
//! (`iaplan e2`).

use std::path::Path;

use super::merge::{PerSeedRuns, PlannerRuns, E2_FILE};
use super::{write_file, ReportError};
use crate::sim::batch::{
    aggregate, parse_seeds, per_seed_csv, run_seed_list_with, Aggregate, Shard, Stat,
};
use crate::sim::metrics::Metrics;
use crate::sim::run::{RunOptions, RunResult};
use crate::sim::scenario::Scenario;

/// Writes one run's `summary.json` (SPEC §8 metrics), `scenario.toml` and, when kept,
/// `trace.csv` (SPEC §9) into `out`.
pub fn write_run(out: &Path, scenario: &Scenario, result: &RunResult) -> Result<(), ReportError> {
    let summary = serde_json::to_string_pretty(&result.metrics)?;
    write_file(&out.join("summary.json"), format!("{summary}\n").as_bytes())?;
    scenario.save(&out.join("scenario.toml"))?;
    if let Some(tr) = &result.trace {
        write_file(&out.join("trace.csv"), tr.as_str().as_bytes())?;
    }
    Ok(())
}

/// What [`write_e2`] ran and wrote.
#[derive(Debug, Clone)]
pub struct E2Output {
    /// Per seed.
    pub metrics: Vec<Metrics>,
    /// Over the seeds.
    pub aggregate: Aggregate,
    /// The JSON object of `e2 --json` and `e2_summary.json`: `{"planners": [aggregate]}`.
    pub json: serde_json::Value,
    /// The seeded built-in scenario the runs are of (`None`: E2).
    pub builtin: Option<String>,
}

impl E2Output {
    /// The table `iaplan e2` prints ([`e2_table_of`] for its built-in).
    pub fn table(&self) -> String {
        e2_table_of(&self.aggregate, &self.metrics, self.builtin.as_deref())
    }
}

/// E2 over the seed range `seeds` (`A..B`) with the IA planner, at most `jobs` runs at a time;
/// writes `e2_per_seed.csv`, `e2_per_seed.json` and `e2_summary.json` into `out`.
pub fn write_e2(
    seeds: &str,
    jobs: usize,
    out: &Path,
    opts: &RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<E2Output, ReportError> {
    write_e2_with(
        &super::PlannerKind::Ia,
        crate::sim::traffic_model::TrafficModel::Paper,
        seeds,
        Shard::WHOLE,
        jobs,
        out,
        opts,
        progress,
    )
}

/// [`write_e2`] with the planner `kind` on the traffic model `traffic`, over one shard of the
/// range: every `shard.count`-th seed from the `shard.index`-th (`iaplan e2 --shard K/N`);
/// `iaplan merge` combines the shards' folders.
pub fn write_e2_with(
    kind: &super::PlannerKind,
    traffic: crate::sim::traffic_model::TrafficModel,
    seeds: &str,
    shard: Shard,
    jobs: usize,
    out: &Path,
    opts: &RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<E2Output, ReportError> {
    write_builtin_with(kind, "e2", traffic, seeds, shard, jobs, out, opts, progress)
}

/// [`write_e2_with`] on the seeded built-in scenario `builtin` (`e2`, `e2-curved`,
/// `e2-3lane`, `exit`; [`Scenario::builtin`]).
#[allow(clippy::too_many_arguments)]
pub fn write_builtin_with(
    kind: &super::PlannerKind,
    builtin: &str,
    traffic: crate::sim::traffic_model::TrafficModel,
    seeds: &str,
    shard: Shard,
    jobs: usize,
    out: &Path,
    opts: &RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<E2Output, ReportError> {
    let list = shard.seeds(parse_seeds(seeds)?)?;
    let scenario = move |seed: u64| traffic.builtin(builtin, seed);
    let make = |o: &RunOptions| kind.planner(o);
    let metrics = run_seed_list_with(&make, &list, &scenario, opts, jobs, progress)?;
    let shard = (shard != Shard::WHOLE).then(|| shard.to_string());
    let traffic = Some(traffic.as_str().to_string());
    let builtin = (builtin != "e2").then(|| builtin.to_string());
    write_e2_files(out, &kind.name(), seeds, shard, traffic, builtin, metrics)
}

/// Writes the files of an E2 batch of the planner `name` over `metrics` (one per seed, in seed
/// order) on the traffic model `traffic` and the built-in scenario `builtin` (`None`: E2)
/// into `out`: `e2_per_seed.csv`, `e2_summary.json`
/// (`{"planners": [aggregate]}`, also what `e2 --json` prints) and `e2_per_seed.json`, the
/// exact per-seed metrics `iaplan merge` reads back.
pub fn write_e2_files(
    out: &Path,
    name: &str,
    seeds: &str,
    shard: Option<String>,
    traffic: Option<String>,
    builtin: Option<String>,
    metrics: Vec<Metrics>,
) -> Result<E2Output, ReportError> {
    let agg = aggregate(name, &metrics);
    write_file(
        &out.join("e2_per_seed.csv"),
        per_seed_csv(name, &metrics).as_bytes(),
    )?;
    let runs = PerSeedRuns {
        command: "e2".into(),
        seeds: seeds.into(),
        shard,
        traffic,
        builtin,
        planners: vec![PlannerRuns {
            planner: name.into(),
            runs: metrics,
        }],
        ablation: None,
        plot_seed: None,
    };
    write_file(
        &out.join(E2_FILE),
        serde_json::to_string_pretty(&runs)?.as_bytes(),
    )?;
    let json = serde_json::json!({ "planners": [agg] });
    write_file(
        &out.join("e2_summary.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    let builtin = runs.builtin.clone();
    let metrics = runs
        .planners
        .into_iter()
        .next()
        .map(|p| p.runs)
        .unwrap_or_default();
    Ok(E2Output {
        metrics,
        aggregate: agg,
        json,
        builtin,
    })
}

/// The text `iaplan sim` prints for one run whose files went to `out`.
pub fn run_summary(m: &Metrics, out: &Path) -> String {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    let mut s = String::new();
    s.push_str(&format!(
        "{} (seed {}): {:.1} s simulated, {:.0} m driven\n",
        m.scenario, m.seed, m.duration_s, m.distance_m
    ));
    s.push_str(&format!(
        "  travel time {} s, mean speed {:.2} m/s (std {:.2})\n",
        opt(m.travel_time_s),
        m.mean_speed,
        m.speed_std
    ));
    s.push_str(&format!(
        "  collisions {}, off-road {:.2} s, smallest gap {} m, smallest TTC {} s\n",
        m.collisions,
        m.offroad_s,
        opt(m.min_gap_m),
        opt(m.min_ttc_s)
    ));
    s.push_str(&format!(
        "  lane changes {}, decision switches {}, RMS jerk {:.2} m/s³, max |a_y| {:.2} m/s²\n",
        m.lane_changes, m.decision_switches, m.rms_jerk, m.max_abs_lat_accel
    ));
    s.push_str(&format!(
        "  plans {}: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; fallbacks {}\n",
        m.plans, m.plan_p50_ms, m.plan_p99_ms, m.plan_max_ms, m.fallbacks
    ));
    s.push_str(&format!(
        "  wrote {}/{{trace.csv, summary.json, scenario.toml}}\n",
        out.display()
    ));
    s
}

/// The table `iaplan e2` prints on E2: the aggregate (mean and worst per metric), then one
/// line per seed.
pub fn e2_table(agg: &Aggregate, m: &[Metrics]) -> String {
    e2_table_of(agg, m, None)
}

/// [`e2_table`] of the runs on the seeded built-in `builtin` (`None` or `e2`: E2): its first
/// line names the built-in and its finish as `compare` does (`reached station 2600 m of
/// exit`; `reached x = 3000 m` on E2).
pub fn e2_table_of(agg: &Aggregate, m: &[Metrics], builtin: Option<&str>) -> String {
    let builtin = builtin.unwrap_or("e2");
    let (title, finish) = if builtin == "e2" {
        ("E2".to_string(), super::compare::finish_label("e2"))
    } else {
        (builtin.to_string(), super::compare::finish_label(builtin))
    };
    let rows: [(&str, &Stat); 12] = [
        ("travel time [s]", &agg.travel_time_s),
        ("mean speed [m/s]", &agg.mean_speed),
        ("speed std [m/s]", &agg.speed_std),
        ("lane changes", &agg.lane_changes),
        ("decision switches", &agg.decision_switches),
        ("RMS jerk [m/s³]", &agg.rms_jerk),
        ("max |a_y| [m/s²]", &agg.max_abs_lat_accel),
        ("min gap [m]", &agg.min_gap_m),
        ("min TTC [s]", &agg.min_ttc_s),
        ("plan p50 [ms]", &agg.plan_p50_ms),
        ("plan p99 [ms]", &agg.plan_p99_ms),
        ("fallbacks", &agg.fallbacks),
    ];
    let mut s = format!(
        "{title}, {} seeds: {} collisions, {} of {} reached {finish}, off-road worst {:.2} s\n",
        m.len(),
        agg.collisions,
        agg.reached_end,
        m.len(),
        agg.offroad_s.worst
    );
    s.push_str(&format!(
        "{:<20} {:>10} {:>10}\n",
        "metric", "mean", "worst"
    ));
    for (name, st) in rows {
        s.push_str(&format!(
            "{name:<20} {:>10.2} {:>10.2}\n",
            st.mean, st.worst
        ));
    }
    s.push_str(&format!(
        "{:>5} {:>8} {:>8} {:>6} {:>6} {:>8} {:>8} {:>9}\n",
        "seed", "travel", "speed", "lanes", "coll", "gap", "p99 ms", "fallback"
    ));
    for x in m {
        s.push_str(&format!(
            "{:>5} {:>8} {:>8.2} {:>6} {:>6} {:>8} {:>8.2} {:>9}\n",
            x.seed,
            x.travel_time_s.map_or("-".into(), |v| format!("{v:.1}")),
            x.mean_speed,
            x.lane_changes,
            x.collisions,
            x.min_gap_m.map_or("-".into(), |v| format!("{v:.1}")),
            x.plan_p99_ms,
            x.fallbacks
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::batch::aggregate;

    #[test]
    fn the_e2_table_names_the_built_in_and_its_finish() {
        let agg = aggregate("iaplan", &[]);
        let e2 = e2_table_of(&agg, &[], None);
        assert!(
            e2.starts_with("E2, 0 seeds: 0 collisions, 0 of 0 reached x = 3000 m,"),
            "{e2}"
        );
        assert_eq!(e2, e2_table(&agg, &[]));
        let exit = e2_table_of(&agg, &[], Some("exit"));
        assert!(
            exit.starts_with("exit, 0 seeds: 0 collisions, 0 of 0 reached station 2600 m of exit,"),
            "{exit}"
        );
        let curved = e2_table_of(&agg, &[], Some("e2-curved"));
        assert!(
            curved.contains("reached station 3000 m of e2-curved"),
            "{curved}"
        );
    }
}
