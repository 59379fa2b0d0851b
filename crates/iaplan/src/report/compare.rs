//! Planners on identical traffic (the paper's Fig. 13–14 comparison, over many seeds): the
//! same E2 scenario per seed for every planner, the metrics of SPEC §8 per seed and
//! aggregated, the pictures for one seed and the distributions over all seeds, and the
//! ablation of instantaneous against swept collision rows.
//!
//! A comparison can run as shards (`iaplan compare --shard K/N`, the convention of
//! `iaplan e2 --shard`): shard K runs the seeds at positions K, K + N, … of `--seeds` for every
//! planner, and of `--ablation-seeds` for the ablation (positions in that range, so a shard may
//! have no ablation seed). Every comparison writes its exact per-seed metrics
//! (`compare_per_seed.json`) and the ego samples of `--plot-seed` when it ran that seed
//! (`compare_plot_seed.json`; the shard that runs it, or shard 0 when it is outside `--seeds`);
//! `iaplan merge` reads them back ([`super::merge`]) and [`write_compare_files`] writes what one
//! run over all the seeds writes.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::merge::{AblationRuns, MergeError, PerSeedRuns, PlannerRuns, COMPARE_FILE, PLOT_FILE};
use super::{run_figure_on, write_file, PlannerKind, ReportError};
use crate::plot::{Distribution, RunSeries};
use crate::sim::batch::{
    aggregate, parse_seeds, per_seed_csv, run_seed_list_inspect, run_seeds_with, Aggregate, Shard,
    Stat,
};
use crate::sim::metrics::Metrics;
use crate::sim::run::{run_with, RunOptions, RunResult, SimError};
use crate::sim::scenario::Scenario;
use crate::sim::traffic_model::TrafficModel;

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
    /// seed in brackets); the finish is E2's, `x = 3000 m`.
    pub fn markdown(&self) -> String {
        self.markdown_to("x = 3000 m")
    }

    /// [`Comparison::markdown`] with the finish named `finish` in the "reached" row (a
    /// built-in road's `station 2600 m`).
    pub fn markdown_to(&self, finish: &str) -> String {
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
        let reached = format!("reached {finish}");
        row(&mut s, &reached, &|a| a.reached_end.to_string());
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
/// (its target lane against the lane it is in), as the paper's Fig. 13 bands. On a road along
/// a reference line (`general`) the lane it is in is the nearest present at its station.
fn behaviour(
    r: &RunResult,
    road: &crate::scene::Road,
    general: Option<&crate::road::Road>,
) -> Vec<String> {
    r.ego
        .iter()
        .map(|e| {
            let (x, y) = (e.state[crate::vehicle::X], e.state[crate::vehicle::Y]);
            let lane = match general {
                None => road.nearest_lane(y),
                Some(g) => {
                    let f = g.to_frenet([x, y]);
                    g.nearest_lane(f.s, f.d)
                        .unwrap_or_else(|| road.nearest_lane(f.d))
                }
            };
            match e.target_lane.cmp(&lane) {
                std::cmp::Ordering::Equal => "keep lane",
                std::cmp::Ordering::Greater => "change left",
                std::cmp::Ordering::Less => "change right",
            }
            .to_string()
        })
        .collect()
}

/// One planner's run of `scenario` as Fig. 13 and 14 draw it: the ego's rectangle centre,
/// speed and behaviour at every step.
fn series(label: String, r: &RunResult, scenario: &Scenario, opts: &RunOptions) -> RunSeries {
    let road = scenario.road();
    let general = if scenario.road.is_plain() {
        None
    } else {
        scenario.road.geometry().ok()
    };
    let rects: Vec<_> = r
        .ego
        .iter()
        .map(|e| crate::geometry::Rect::ego(&opts.vehicle, &e.state))
        .collect();
    RunSeries {
        label,
        t: r.ego.iter().map(|e| e.t).collect(),
        x: rects.iter().map(|q| q.cx).collect(),
        y: rects.iter().map(|q| q.cy).collect(),
        speed: r.ego.iter().map(|e| e.state[crate::vehicle::VX]).collect(),
        behaviour: behaviour(
            r,
            &road,
            general.as_ref().map(|g: &(crate::road::Road, _)| &g.0),
        ),
    }
}

/// Runs `kind` on `scenario` as a batch does and returns its Fig. 13/14 series.
fn seed_series(
    kind: &PlannerKind,
    scenario: &Scenario,
    opts: &RunOptions,
) -> Result<RunSeries, ReportError> {
    let mut o = opts.clone();
    o.trace = false;
    let mut planner = kind.planner(&o)?;
    let r = run_with(scenario, &o, planner.as_mut(), &mut |_| {})?;
    Ok(series(kind.name(), &r, scenario, &o))
}

/// Fig. 13 and 14 of the runs `runs` of `scenario`, into `dir`.
fn write_series_figures(
    dir: &Path,
    scenario: &Scenario,
    runs: Vec<RunSeries>,
) -> Result<Vec<PathBuf>, ReportError> {
    let fig = run_figure_on(
        format!("{} (seed {})", scenario.name, scenario.seed),
        scenario,
        runs,
    )?;
    Ok(crate::plot::write_run_figures(dir, &fig)?)
}

/// Runs every planner on one scenario with its ego sampled for Fig. 13 and 14, and writes
/// them into `dir`.
pub fn write_seed_figures(
    dir: &Path,
    kinds: &[PlannerKind],
    scenario: &Scenario,
    opts: &RunOptions,
) -> Result<Vec<PathBuf>, ReportError> {
    let runs = kinds
        .iter()
        .map(|k| seed_series(k, scenario, opts))
        .collect::<Result<Vec<_>, _>>()?;
    write_series_figures(dir, scenario, runs)
}

/// One planner's Fig. 13/14 series as `compare_plot_seed.json` holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesRecord {
    /// The planner's report name.
    pub label: String,
    /// Sample times \[s\].
    pub t: Vec<f64>,
    /// Rectangle centre along the road \[m\].
    pub x: Vec<f64>,
    /// Rectangle centre across the road \[m\].
    pub y: Vec<f64>,
    /// Speed \[m/s\].
    pub speed: Vec<f64>,
    /// Keep lane / change left / change right, per sample.
    pub behaviour: Vec<String>,
}

impl From<RunSeries> for SeriesRecord {
    fn from(r: RunSeries) -> Self {
        Self {
            label: r.label,
            t: r.t,
            x: r.x,
            y: r.y,
            speed: r.speed,
            behaviour: r.behaviour,
        }
    }
}

impl From<SeriesRecord> for RunSeries {
    fn from(r: SeriesRecord) -> Self {
        Self {
            label: r.label,
            t: r.t,
            x: r.x,
            y: r.y,
            speed: r.speed,
            behaviour: r.behaviour,
        }
    }
}

/// `compare_plot_seed.json`: every planner's run of the plot seed, exactly, so that a merge
/// draws Fig. 13 and 14 without running anything.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlotRuns {
    /// The seed drawn.
    pub seed: u64,
    /// Per planner, in table order.
    pub runs: Vec<SeriesRecord>,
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
    /// The seeded built-in scenario when it is not E2 (`--builtin`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub builtin: Option<String>,
    /// The shard (`K/N`) when this is one; absent for a whole run or a merge.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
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
    pub traffic: TrafficModel,
    /// The seeded built-in scenario (`e2`, `e2-curved`, `e2-3lane`, `exit`).
    pub builtin: String,
    /// The part of the seeds (and of the ablation seeds) to run: [`Shard::WHOLE`], or one
    /// shard of a job array (`--shard K/N`).
    pub shard: Shard,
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

/// The seeds of a shard of the ablation range: the same K/N by position in that range, and
/// possibly none (a short ablation range over many shards).
fn ablation_shard_seeds(shard: Shard, range: Range<u64>) -> Vec<u64> {
    shard.seeds(range).unwrap_or_default()
}

/// The planners named in a per-seed file, as [`PlannerKind`]s.
fn kinds_of(runs: &[PlannerRuns]) -> Result<Vec<(PlannerKind, Vec<Metrics>)>, MergeError> {
    runs.iter()
        .enumerate()
        .map(|(i, p)| {
            PlannerKind::parse(&p.planner)
                .map(|k| (k, p.runs.clone()))
                .map_err(|message| MergeError::Field {
                    field: format!("planners[{i}].planner"),
                    message,
                })
        })
        .collect()
}

/// The planners on identical traffic, and the swept-rows ablation: runs them (all of
/// `cfg.seeds`, or one shard's part of them) and writes compare_per_seed.csv, compare_table.md,
/// compare_summary.json, compare_per_seed.json (the exact per-seed metrics),
/// compare_plot_seed.json (when this run holds the plot seed) and, for a whole run, the
/// distributions over all seeds and Fig. 13/14 of `plot_seed` into `cfg.out`.
pub fn write_comparison(
    cfg: &CompareConfig,
    opts: &RunOptions,
    progress: &(dyn Fn(&PlannerKind, usize, usize) + Sync),
) -> Result<CompareOutput, ReportError> {
    let range = parse_seeds(&cfg.seeds)?;
    let seeds = cfg.shard.seeds(range.clone())?;
    let ablation = if cfg.ablation_seeds.trim().is_empty() {
        None
    } else {
        Some(ablation_shard_seeds(
            cfg.shard,
            parse_seeds(&cfg.ablation_seeds)?,
        ))
    };
    let kinds = cfg
        .planners
        .clone()
        .unwrap_or_else(|| vec![PlannerKind::Ia, PlannerKind::Baseline]);
    let traffic = cfg.traffic;
    let builtin = cfg.builtin.as_str();
    let scenario = move |seed: u64| traffic.builtin(builtin, seed);
    let plot_scenario = scenario(cfg.plot_seed);
    // The plot seed's runs: kept from the batch when this part runs that seed, run on their
    // own by shard 0 (and by a whole run) when the seed is outside the range.
    let holds_plot =
        seeds.contains(&cfg.plot_seed) || (!range.contains(&cfg.plot_seed) && cfg.shard.index == 0);
    let mut planners = Vec::new();
    let mut plot = Vec::new();
    for k in &kinds {
        let make = |o: &RunOptions| k.planner(o);
        let kept: Mutex<Option<RunSeries>> = Mutex::new(None);
        let keep = |r: &RunResult| {
            if r.metrics.seed == cfg.plot_seed {
                let s = series(k.name(), r, &plot_scenario, opts);
                *kept.lock().unwrap_or_else(|e| e.into_inner()) = Some(s);
            }
        };
        let m = run_seed_list_inspect(
            &make,
            &seeds,
            &scenario,
            opts,
            cfg.jobs,
            &|d, t| progress(k, d, t),
            &keep,
        )?;
        planners.push(PlannerRuns {
            planner: k.name(),
            runs: m,
        });
        if holds_plot {
            let s = kept.into_inner().unwrap_or_else(|e| e.into_inner());
            plot.push(match s {
                Some(s) => s,
                None => seed_series(k, &plot_scenario, opts)?,
            });
        }
    }
    let ablation = match ablation {
        Some(list) => {
            // The instantaneous rows: the IA planner's runs of the comparison where it has
            // them, the others run here.
            let have: Vec<Metrics> = planners
                .iter()
                .zip(&kinds)
                .find(|(_, k)| **k == PlannerKind::Ia)
                .map(|(p, _)| {
                    p.runs
                        .iter()
                        .filter(|m| list.contains(&m.seed))
                        .cloned()
                        .collect()
                })
                .unwrap_or_default();
            let rest: Vec<u64> = list
                .iter()
                .copied()
                .filter(|s| !have.iter().any(|m| m.seed == *s))
                .collect();
            let mut inst = have;
            if !rest.is_empty() {
                let make = |o: &RunOptions| PlannerKind::Ia.planner(o);
                inst.extend(run_seed_list_inspect(
                    &make,
                    &rest,
                    &scenario,
                    opts,
                    cfg.jobs,
                    &|d, t| progress(&PlannerKind::Ia, d, t),
                    &|_| {},
                )?);
                inst.sort_by_key(|m| m.seed);
            }
            let make = |o: &RunOptions| PlannerKind::IaSwept.planner(o);
            let swept = run_seed_list_inspect(
                &make,
                &list,
                &scenario,
                opts,
                cfg.jobs,
                &|d, t| progress(&PlannerKind::IaSwept, d, t),
                &|_| {},
            )?;
            Some(AblationRuns {
                seeds: cfg.ablation_seeds.clone(),
                planners: vec![
                    PlannerRuns {
                        planner: PlannerKind::Ia.name(),
                        runs: inst,
                    },
                    PlannerRuns {
                        planner: PlannerKind::IaSwept.name(),
                        runs: swept,
                    },
                ],
            })
        }
        None => None,
    };
    let record = PerSeedRuns {
        command: "compare".into(),
        seeds: cfg.seeds.clone(),
        shard: (cfg.shard != Shard::WHOLE).then(|| cfg.shard.to_string()),
        traffic: Some(traffic.as_str().to_string()),
        builtin: (builtin != "e2").then(|| builtin.to_string()),
        planners,
        ablation,
        plot_seed: Some(cfg.plot_seed),
    };
    let plot = holds_plot.then(|| PlotRuns {
        seed: cfg.plot_seed,
        runs: plot.into_iter().map(SeriesRecord::from).collect(),
    });
    write_compare_files(&cfg.out, &record, plot.as_ref())
}

/// The finish of a seeded built-in as the tables name it: `x = 3000 m` on E2, else the
/// station where the built-in's runs end, with its road (`station 2600 m of exit`).
pub(crate) fn finish_label(builtin: &str) -> String {
    if builtin == "e2" {
        return "x = 3000 m".into();
    }
    let s = Scenario::builtin(builtin, 0);
    let end = s
        .as_ref()
        .map_or(3000.0, |s| s.end_x.unwrap_or(s.road.length));
    format!("station {end} m of {builtin}")
}

/// Writes the files of a comparison from its per-seed record (a run's, a shard's or a
/// merge's) into `out`: compare_per_seed.csv, compare_table.md, compare_summary.json,
/// compare_per_seed.json and, with `plot`, compare_plot_seed.json; unless it is a shard, also
/// the distributions and Fig. 13/14 of the plot seed (which needs `plot`). The same record
/// gives the same files.
pub fn write_compare_files(
    out: &Path,
    record: &PerSeedRuns,
    plot: Option<&PlotRuns>,
) -> Result<CompareOutput, ReportError> {
    let traffic: TrafficModel =
        record
            .traffic
            .as_deref()
            .unwrap_or("e2")
            .parse()
            .map_err(|message| MergeError::Field {
                field: "traffic".into(),
                message,
            })?;
    let builtin = record.builtin.as_deref().unwrap_or("e2");
    if builtin == "s1" || Scenario::builtin(builtin, 0).is_none() {
        return Err(MergeError::Field {
            field: "builtin".into(),
            message: format!(
                "{builtin:?} is not a seeded built-in scenario (e2, e2-curved, e2-3lane, exit)"
            ),
        }
        .into());
    }
    // The scenario as the titles name it: E2, or the built-in's name; and its finish: E2's
    // x = 3000 m, or the built-in road's station where its runs end.
    let on = if builtin == "e2" { "E2" } else { builtin };
    let finish = finish_label(builtin);
    let cmp = Comparison {
        planners: kinds_of(&record.planners)?,
    };
    let mut files = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> Result<(), ReportError> {
        let path = out.join(name);
        write_file(&path, bytes)?;
        files.push(path);
        Ok(())
    };
    write("compare_per_seed.csv", cmp.csv().as_bytes())?;
    let names: Vec<String> = cmp.planners.iter().map(|(k, _)| k.name()).collect();
    let default = names == [PlannerKind::Ia.name(), PlannerKind::Baseline.name()];
    let shard = record
        .shard
        .as_ref()
        .map_or(String::new(), |s| format!(" (shard {s})"));
    let mut table = match (default, traffic) {
        (true, TrafficModel::Paper) => format!(
            "## IA planner vs Werling + MPDM on {on}, seeds {}{shard}\n\n",
            record.seeds
        ),
        (true, _) => format!(
            "## IA planner vs Werling + MPDM on {on} ({traffic}), seeds {}{shard}\n\n",
            record.seeds
        ),
        (false, _) => format!(
            "## Planners on identical {on} traffic ({traffic}), seeds {}{shard}\n\n",
            record.seeds
        ),
    };
    table.push_str(&cmp.markdown_to(&finish));
    let ablation = record
        .ablation
        .as_ref()
        .filter(|a| a.planners.iter().all(|p| !p.runs.is_empty()));
    let ablation_aggs = match ablation {
        Some(a) => {
            let abl = Comparison {
                planners: kinds_of(&a.planners)?,
            };
            table.push_str(&format!(
                "\n## Ablation: instantaneous vs swept collision rows, seeds {}{shard}\n\n",
                a.seeds
            ));
            table.push_str(&abl.markdown_to(&finish));
            Some(abl.aggregates())
        }
        None => None,
    };
    write("compare_table.md", table.as_bytes())?;
    let report = CompareReport {
        planners: cmp.aggregates(),
        ablation: ablation_aggs,
        traffic: traffic.as_str().to_string(),
        builtin: record.builtin.clone(),
        shard: record.shard.clone(),
    };
    write(
        "compare_summary.json",
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    write(
        COMPARE_FILE,
        serde_json::to_string_pretty(record)?.as_bytes(),
    )?;
    if let Some(p) = plot {
        write(PLOT_FILE, serde_json::to_string(p)?.as_bytes())?;
    }
    if record.shard.is_none() {
        files.extend(crate::plot::write_distributions(
            out,
            &format!("{on}: IA planner vs Werling + MPDM, per seed"),
            &cmp.distributions(),
        )?);
        let seed = record.plot_seed.unwrap_or(0);
        let p = plot.filter(|p| p.seed == seed).ok_or(MergeError::NoPlot {
            seed,
            file: PLOT_FILE,
        })?;
        let runs = p.runs.iter().cloned().map(RunSeries::from).collect();
        files.extend(write_series_figures(
            out,
            &traffic.builtin(builtin, seed),
            runs,
        )?);
    }
    Ok(CompareOutput {
        table,
        report,
        files,
    })
}
