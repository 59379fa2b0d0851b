//! Planners on identical traffic (the paper's Fig. 13–14 comparison, over many seeds): the
//! same E2 scenario per seed for every planner, the metrics of SPEC §8 per seed and
//! aggregated, the pictures for one seed and the distributions over all seeds, and the
//! ablation of instantaneous against swept collision rows.

use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{run_figure, write_file, PlannerKind, ReportError};
use crate::plot::{Distribution, RunSeries};
use crate::sim::batch::{aggregate, parse_seeds, per_seed_csv, run_seeds_with, Aggregate, Stat};
use crate::sim::metrics::Metrics;
use crate::sim::run::{run_with, RunOptions, RunResult, SimError};
use crate::sim::scenario::Scenario;

/// Every planner's per-seed metrics.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Per planner, in the order asked.
    pub planners: Vec<(PlannerKind, Vec<Metrics>)>,
}

impl Comparison {
    /// The aggregates (SPEC §11's names).
    pub fn aggregates(&self) -> Vec<Aggregate> {
        self.planners
            .iter()
            .map(|(k, m)| aggregate(&k.name(), m))
            .collect()
    }

    /// All per-seed rows as one CSV.
    pub fn csv(&self) -> String {
        let mut out = String::new();
        for (i, (k, m)) in self.planners.iter().enumerate() {
            let text = per_seed_csv(&k.name(), m);
            if i == 0 {
                out.push_str(&text);
            } else {
                out.extend(text.lines().skip(1).map(|l| format!("{l}\n")));
            }
        }
        out
    }

    /// A Markdown table: one row per metric, a column per planner (mean, with the worst
    /// seed in brackets).
    pub fn markdown(&self) -> String {
        let aggs = self.aggregates();
        let mut s = String::from("| metric |");
        for a in &aggs {
            s.push_str(&format!(" {} |", a.planner));
        }
        s.push_str("\n|---|");
        s.push_str(&"---:|".repeat(aggs.len()));
        s.push('\n');
        let row = |s: &mut String, name: &str, f: &dyn Fn(&Aggregate) -> String| {
            s.push_str(&format!("| {name} |"));
            for a in &aggs {
                s.push_str(&format!(" {} |", f(a)));
            }
            s.push('\n');
        };
        let stat = |st: &Stat, d: usize| format!("{:.d$} ({:.d$})", st.mean, st.worst);
        row(&mut s, "seeds", &|a| a.seeds.len().to_string());
        row(&mut s, "collisions (total)", &|a| a.collisions.to_string());
        row(&mut s, "reached x = 3000 m", &|a| a.reached_end.to_string());
        row(&mut s, "off-road [s]", &|a| stat(&a.offroad_s, 2));
        row(&mut s, "travel time [s]", &|a| stat(&a.travel_time_s, 1));
        row(&mut s, "mean speed [m/s]", &|a| stat(&a.mean_speed, 2));
        row(&mut s, "lane changes", &|a| stat(&a.lane_changes, 2));
        row(&mut s, "decision switches", &|a| {
            stat(&a.decision_switches, 2)
        });
        row(&mut s, "speed std [m/s]", &|a| stat(&a.speed_std, 2));
        row(&mut s, "RMS jerk, plant [m/s³]", &|a| stat(&a.rms_jerk, 2));
        row(&mut s, "max jerk, plant [m/s³]", &|a| {
            stat(&a.max_abs_jerk, 1)
        });
        row(&mut s, "RMS jerk, executed plan [m/s³]", &|a| {
            stat(&a.plan_rms_jerk, 2)
        });
        row(&mut s, "max follower brake [m/s²]", &|a| {
            stat(&a.max_follower_brake_mps2, 2)
        });
        row(&mut s, "hard-brake events (total)", &|a| {
            a.hard_brake_events.to_string()
        });
        row(&mut s, "min gap [m]", &|a| stat(&a.min_gap_m, 1));
        row(&mut s, "min TTC [s]", &|a| stat(&a.min_ttc_s, 1));
        row(&mut s, "plan p50 [ms]", &|a| stat(&a.plan_p50_ms, 2));
        row(&mut s, "plan p99 [ms]", &|a| stat(&a.plan_p99_ms, 2));
        row(&mut s, "fallbacks", &|a| stat(&a.fallbacks, 2));
        s.push_str("\nMean over seeds, the worst seed in brackets (worst = largest, or smallest for speed, gap and TTC).\n");
        s
    }

    /// The per-seed distributions of the headline metrics.
    pub fn distributions(&self) -> Vec<Distribution> {
        let metric = |name: &str, f: &dyn Fn(&Metrics) -> Option<f64>| Distribution {
            metric: name.to_string(),
            planners: self
                .planners
                .iter()
                .map(|(k, m)| (k.name(), m.iter().filter_map(f).collect()))
                .collect(),
        };
        vec![
            metric("travel time [s]", &|m| m.travel_time_s),
            metric("mean speed [m/s]", &|m| Some(m.mean_speed)),
            metric("lane changes", &|m| Some(m.lane_changes as f64)),
            metric("decision switches", &|m| Some(m.decision_switches as f64)),
            metric("RMS jerk [m/s³]", &|m| Some(m.rms_jerk)),
            metric("plan p99 [ms]", &|m| Some(m.plan_p99_ms)),
        ]
    }
}

/// Runs every planner on `scenario(seed)` for every seed.
pub fn compare(
    kinds: &[PlannerKind],
    seeds: Range<u64>,
    scenario: &(dyn Fn(u64) -> Scenario + Sync),
    opts: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(&PlannerKind, usize, usize) + Sync),
) -> Result<Comparison, SimError> {
    let mut planners = Vec::new();
    for k in kinds {
        let make = |o: &RunOptions| k.planner(o);
        let m = run_seeds_with(&make, seeds.clone(), scenario, opts, jobs, &|d, t| {
            progress(k, d, t)
        })?;
        planners.push((k.clone(), m));
    }
    Ok(Comparison { planners })
}

/// The behaviour of the ego at each sample: keeping its lane, or changing to the left or right
/// (its target lane against the lane it is in), as the paper's Fig. 13 bands.
fn behaviour(r: &RunResult, road: &crate::scene::Road) -> Vec<String> {
    r.ego
        .iter()
        .map(|e| {
            let lane = road.nearest_lane(e.state[crate::vehicle::Y]);
            match e.target_lane.cmp(&lane) {
                std::cmp::Ordering::Equal => "keep lane",
                std::cmp::Ordering::Greater => "change left",
                std::cmp::Ordering::Less => "change right",
            }
            .to_string()
        })
        .collect()
}

/// Runs every planner on one scenario with its ego sampled for Fig. 13 and 14, and writes
/// them into `dir`.
pub fn write_seed_figures(
    dir: &Path,
    kinds: &[PlannerKind],
    scenario: &Scenario,
    opts: &RunOptions,
) -> Result<Vec<PathBuf>, ReportError> {
    let road = scenario.road();
    let p = opts.vehicle;
    let mut runs = Vec::new();
    for k in kinds {
        let mut o = opts.clone();
        o.trace = false;
        let mut planner = k.planner(&o)?;
        let r = run_with(scenario, &o, planner.as_mut(), &mut |_| {})?;
        let rects: Vec<_> = r
            .ego
            .iter()
            .map(|e| crate::geometry::Rect::ego(&p, &e.state))
            .collect();
        runs.push(RunSeries {
            label: k.name().to_string(),
            t: r.ego.iter().map(|e| e.t).collect(),
            x: rects.iter().map(|q| q.cx).collect(),
            y: rects.iter().map(|q| q.cy).collect(),
            speed: r.ego.iter().map(|e| e.state[crate::vehicle::VX]).collect(),
            behaviour: behaviour(&r, &road),
        });
    }
    let fig = run_figure(
        format!("{} (seed {})", scenario.name, scenario.seed),
        &road,
        runs,
    );
    Ok(crate::plot::write_run_figures(dir, &fig)?)
}

/// The JSON object of `compare --json`.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// Per-planner aggregates.
    pub planners: Vec<Aggregate>,
    /// The ablation, when run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ablation: Option<Vec<Aggregate>>,
    /// The traffic model (`e2`, the paper's, or `interactive`).
    pub traffic: String,
}

/// What `iaplan compare` runs: seed ranges as typed (they title the tables), the seed drawn
/// in Fig. 13 and 14, the parallel runs and the output folder.
#[derive(Debug, Clone)]
pub struct CompareConfig {
    /// Seeds of the comparison, `A..B` (SPEC §11).
    pub seeds: String,
    /// Seeds of the swept-rows ablation; empty to skip it.
    pub ablation_seeds: String,
    /// The seed drawn in Fig. 13 and 14.
    pub plot_seed: u64,
    /// Parallel runs (0 = one per core).
    pub jobs: usize,
    /// Output folder.
    pub out: PathBuf,
    /// The planners, in table order; `None` is the IA planner and the baseline.
    pub planners: Option<Vec<PlannerKind>>,
    /// The traffic model.
    pub traffic: crate::sim::traffic_model::TrafficModel,
    /// The seeded built-in scenario (`e2`, `e2-curved`, `e2-3lane`, `exit`).
    pub builtin: String,
}

/// What [`write_comparison`] made.
#[derive(Debug, Clone)]
pub struct CompareOutput {
    /// The Markdown tables (comparison, then the ablation when run).
    pub table: String,
    /// The aggregates (`compare --json`, `compare_summary.json`).
    pub report: CompareReport,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// The IA planner against the baseline on identical E2 traffic, and the swept-rows ablation:
/// runs them and writes compare_per_seed.csv, compare_table.md, compare_summary.json, the
/// distributions over all seeds and Fig. 13/14 of `plot_seed` into `cfg.out`.
pub fn write_comparison(
    cfg: &CompareConfig,
    opts: &RunOptions,
    progress: &(dyn Fn(&PlannerKind, usize, usize) + Sync),
) -> Result<CompareOutput, ReportError> {
    let seeds = parse_seeds(&cfg.seeds)?;
    let ablation = if cfg.ablation_seeds.trim().is_empty() {
        None
    } else {
        Some(parse_seeds(&cfg.ablation_seeds)?)
    };
    let kinds = cfg
        .planners
        .clone()
        .unwrap_or_else(|| vec![PlannerKind::Ia, PlannerKind::Baseline]);
    let traffic = cfg.traffic;
    let builtin = cfg.builtin.as_str();
    let scenario = move |seed: u64| traffic.builtin(builtin, seed);
    let cmp = compare(&kinds, seeds, &scenario, opts, cfg.jobs, progress)?;
    let mut files = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> Result<(), ReportError> {
        let path = cfg.out.join(name);
        write_file(&path, bytes)?;
        files.push(path);
        Ok(())
    };
    write("compare_per_seed.csv", cmp.csv().as_bytes())?;
    let mut table = match &cfg.planners {
        None => format!(
            "## IA planner vs Werling + MPDM on E2, seeds {}\n\n",
            cfg.seeds
        ),
        Some(_) => format!(
            "## Planners on identical E2 traffic ({}), seeds {}\n\n",
            cfg.traffic, cfg.seeds
        ),
    };
    if cfg.planners.is_none() && cfg.traffic != crate::sim::traffic_model::TrafficModel::Paper {
        table = format!(
            "## IA planner vs Werling + MPDM on E2 ({}), seeds {}\n\n",
            cfg.traffic, cfg.seeds
        );
    }
    table.push_str(&cmp.markdown());
    let ablation_aggs = match &ablation {
        Some(r) => {
            let swept = compare(
                &[PlannerKind::IaSwept],
                r.clone(),
                &scenario,
                opts,
                cfg.jobs,
                progress,
            )?
            .planners
            .remove(0)
            .1;
            let inst: Vec<_> = cmp.planners[0]
                .1
                .iter()
                .filter(|m| r.contains(&m.seed))
                .cloned()
                .collect();
            let abl = Comparison {
                planners: vec![
                    (PlannerKind::Ia, inst.clone()),
                    (PlannerKind::IaSwept, swept.clone()),
                ],
            };
            table.push_str(&format!(
                "\n## Ablation: instantaneous vs swept collision rows, seeds {}\n\n",
                cfg.ablation_seeds
            ));
            table.push_str(&abl.markdown());
            Some(vec![
                aggregate(&PlannerKind::Ia.name(), &inst),
                aggregate(&PlannerKind::IaSwept.name(), &swept),
            ])
        }
        None => None,
    };
    write("compare_table.md", table.as_bytes())?;
    let report = CompareReport {
        planners: cmp.aggregates(),
        ablation: ablation_aggs,
        traffic: cfg.traffic.as_str().to_string(),
    };
    write(
        "compare_summary.json",
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    files.extend(crate::plot::write_distributions(
        &cfg.out,
        "E2: IA planner vs Werling + MPDM, per seed",
        &cmp.distributions(),
    )?);
    files.extend(write_seed_figures(
        &cfg.out,
        &kinds,
        &cfg.traffic.builtin(&cfg.builtin, cfg.plot_seed),
        opts,
    )?);
    Ok(CompareOutput {
        table,
        report,
        files,
    })
}
