//! Seeds of the SUMO co-simulation in parallel, for both drivers (the IA planner and SUMO's
//! own car on the same route, seeds and insertion time), the aggregate per driver and the
//! table; and the `iaplan sumo` command.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use super::network::Highway;
use super::run::{
    run_episode, write_outputs, Driver, SumoOptions, SumoRun, SumoRunError, SumoSummary,
};
use crate::sim::batch::parse_seeds;

/// The aggregate of one driver over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriverAggregate {
    /// Who drove.
    pub driver: Driver,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Runs that reached the end.
    pub reached_end: usize,
    /// Collisions from our rectangles, summed.
    pub collisions: usize,
    /// Collisions of the ego in SUMO's list, summed.
    pub sumo_collisions: usize,
    /// Mean travel time over the runs that reached the end \[s\].
    pub travel_time_s: Option<f64>,
    /// Longest travel time \[s\].
    pub travel_time_worst_s: Option<f64>,
    /// Mean of the mean speeds \[m/s\].
    pub mean_speed: f64,
    /// Mean lane changes.
    pub lane_changes: f64,
    /// Mean RMS jerk \[m/s³\].
    pub rms_jerk: f64,
    /// Smallest gap over all runs \[m\].
    pub min_gap_m: Option<f64>,
    /// Smallest time-to-collision over all runs \[s\].
    pub min_ttc_s: Option<f64>,
    /// Hardest follower braking over all runs \[m/s²\].
    pub max_follower_brake_mps2: f64,
    /// Hard braking events, summed.
    pub hard_brake_events: usize,
    /// Median of the runs' median planning times \[ms\] (IA only).
    pub plan_p50_ms: Option<f64>,
    /// Largest 99th percentile planning time \[ms\] (IA only).
    pub plan_p99_ms: Option<f64>,
    /// Fallbacks, summed.
    pub fallbacks: usize,
    /// Largest placement error \[m\] (IA only).
    pub max_placement_error_m: Option<f64>,
    /// Largest error of SUMO's position of the ego, its front bumper \[m\] (IA only).
    pub max_front_error_m: Option<f64>,
    /// Steps at which the ego was kept on the lane it was leaving, summed.
    pub lane_hold_steps: usize,
    /// Ghost re-placements, summed.
    pub ghost_replacements: usize,
}

fn min_opt(it: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    it.flatten()
        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))))
}

/// The aggregate of `runs` (one driver).
pub fn aggregate(runs: &[SumoSummary]) -> DriverAggregate {
    let n = runs.len().max(1) as f64;
    let tt: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.metrics.travel_time_s)
        .collect();
    let ia = runs.first().is_some_and(|r| r.driver == Driver::Ia);
    let mut p50: Vec<f64> = runs.iter().map(|r| r.metrics.plan_p50_ms).collect();
    p50.sort_by(f64::total_cmp);
    DriverAggregate {
        driver: runs.first().map_or(Driver::Ia, |r| r.driver),
        seeds: runs.iter().map(|r| r.metrics.seed).collect(),
        reached_end: runs.iter().filter(|r| r.metrics.reached_end).count(),
        collisions: runs.iter().map(|r| r.metrics.collisions).sum(),
        sumo_collisions: runs.iter().map(|r| r.sumo_collisions).sum(),
        travel_time_s: (!tt.is_empty()).then(|| tt.iter().sum::<f64>() / tt.len() as f64),
        travel_time_worst_s: tt.iter().copied().reduce(f64::max),
        mean_speed: runs.iter().map(|r| r.metrics.mean_speed).sum::<f64>() / n,
        lane_changes: runs
            .iter()
            .map(|r| r.metrics.lane_changes as f64)
            .sum::<f64>()
            / n,
        rms_jerk: runs.iter().map(|r| r.metrics.rms_jerk).sum::<f64>() / n,
        min_gap_m: min_opt(runs.iter().map(|r| r.metrics.min_gap_m)),
        min_ttc_s: min_opt(runs.iter().map(|r| r.metrics.min_ttc_s)),
        max_follower_brake_mps2: runs
            .iter()
            .map(|r| r.metrics.max_follower_brake_mps2)
            .fold(0.0, f64::max),
        hard_brake_events: runs.iter().map(|r| r.metrics.hard_brake_events).sum(),
        plan_p50_ms: ia.then(|| crate::stats::percentile(&p50, 0.5)),
        plan_p99_ms: ia.then(|| {
            runs.iter()
                .map(|r| r.metrics.plan_p99_ms)
                .fold(0.0, f64::max)
        }),
        fallbacks: runs.iter().map(|r| r.metrics.fallbacks).sum(),
        max_placement_error_m: ia.then(|| {
            runs.iter()
                .map(|r| r.max_placement_error_m)
                .fold(0.0, f64::max)
        }),
        max_front_error_m: ia.then(|| runs.iter().map(|r| r.max_front_error_m).fold(0.0, f64::max)),
        lane_hold_steps: runs.iter().map(|r| r.lane_hold_steps).sum(),
        ghost_replacements: runs.iter().map(|r| r.ghost_replacements).sum(),
    }
}

/// What else to write for one episode into its directory (the replay page, written by a
/// higher layer); an error message when it could not.
pub type ExtraOutput = dyn Fn(&SumoRun, &Path) -> Result<(), String> + Sync;

/// Runs every seed with `driver`, at most `jobs` SUMO processes at a time (0: one per core);
/// each episode's files go to `work/seed-N-DRIVER/` (when `write`, with `extra`'s too).
/// Results in seed order.
pub fn run_seeds(
    base: &SumoOptions,
    driver: Driver,
    seeds: Range<u64>,
    jobs: usize,
    write: bool,
    extra: &ExtraOutput,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<SumoSummary>, SumoRunError> {
    let total = (seeds.end - seeds.start) as usize;
    let done = AtomicUsize::new(0);
    let work = || {
        seeds
            .clone()
            .into_par_iter()
            .map(|seed| {
                let mut o = base.clone();
                o.seed = seed;
                o.driver = driver;
                o.work_dir = base
                    .work_dir
                    .join(format!("seed-{seed}-{}", driver.as_str()));
                let r = run_episode(&o, &mut |_| {}).and_then(|run| {
                    if write {
                        write_outputs(&run, &o.work_dir)?;
                        extra(&run, &o.work_dir).map_err(SumoRunError::Invalid)?;
                    }
                    Ok(run.summary)
                });
                progress(done.fetch_add(1, Ordering::SeqCst) + 1, total);
                r
            })
            .collect::<Result<Vec<_>, _>>()
    };
    if jobs == 0 {
        work()
    } else {
        rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| SumoRunError::Invalid(format!("thread pool: {e}")))?
            .install(work)
    }
}

fn f(v: Option<f64>, d: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.d$}"))
}

/// The Markdown table of the aggregates.
pub fn table(aggs: &[DriverAggregate]) -> String {
    let mut s = String::from(
        "| driver | runs reaching the end | collisions (ours / SUMO's) | travel time mean / worst [s] | mean speed [m/s] | lane changes | min gap [m] | min TTC [s] | max follower brake [m/s²] | hard brakes | RMS jerk [m/s³] | plan p50 / p99 [ms] | placement error, front / centre [m] |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for a in aggs {
        let name = match a.driver {
            Driver::Ia => "IA planner",
            Driver::Sumo => "SUMO car (Krauss, LC2013), the ego's limits",
            Driver::SumoDefault => "SUMO car (Krauss, LC2013), SUMO's default limits",
        };
        s.push_str(&format!(
            "| {name} | {} / {} | {} / {} | {} / {} | {:.1} | {:.1} | {} | {} | {:.2} | {} | {:.2} | {} | {} |\n",
            a.reached_end,
            a.seeds.len(),
            a.collisions,
            a.sumo_collisions,
            f(a.travel_time_s, 1),
            f(a.travel_time_worst_s, 1),
            a.mean_speed,
            a.lane_changes,
            f(a.min_gap_m, 1),
            f(a.min_ttc_s, 1),
            a.max_follower_brake_mps2,
            a.hard_brake_events,
            a.rms_jerk,
            match (a.plan_p50_ms, a.plan_p99_ms) {
                (Some(p), Some(q)) => format!("{p:.2} / {q:.2}"),
                _ => "–".into(),
            },
            match (a.max_front_error_m, a.max_placement_error_m) {
                (Some(p), Some(q)) => format!("{p:.4} / {q:.4}"),
                _ => "–".into(),
            },
        ));
    }
    s
}

/// `iaplan sumo`: the ego in SUMO's traffic.
#[derive(Debug, Clone, Args)]
pub struct SumoArgs {
    /// The `sumo` binary (default: tools/sumo/.venv, then PATH, then $SUMO_HOME/bin).
    #[arg(long)]
    pub sumo: Option<PathBuf>,
    /// TraCI port (0: a free one; with --seeds, each run takes a free one).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// A SUMO configuration to drive in instead of the built-in highway (needs --route).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The edges the ego drives on a --config network, comma-separated (its first edge must
    /// be straight).
    #[arg(long, value_delimiter = ',')]
    pub route: Vec<String>,
    /// Traffic density of the built-in highway [vehicles per km and lane].
    #[arg(long, default_value_t = 12.0)]
    pub density: f64,
    /// SUMO's random seed (arrivals and desired speeds).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A batch over seeds `A..B` (half-open), both drivers, with the aggregate table.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Who drives one run: `ia` (the planner), `sumo` (SUMO's own car with the ego's
    /// acceleration bounds, the reference) or `sumo-default` (SUMO's default passenger limits).
    #[arg(long, default_value = "ia", value_parser = ["ia", "sumo", "sumo-default"])]
    pub driver: String,
    /// Longest episode after the ego's insertion [s].
    #[arg(long, default_value_t = 300.0)]
    pub duration: f64,
    /// Simulated warm-up before the insertion [s] (default: length / 25 m/s + 20 s).
    #[arg(long)]
    pub warmup: Option<f64>,
    /// The ego's desired speed [m/s].
    #[arg(long, default_value_t = 120.0 / 3.6)]
    pub desired_speed: f64,
    /// Turn off the re-placement of the ego after lane changes (shows SUMO's ghost).
    #[arg(long)]
    pub no_ghost_workaround: bool,
    /// Turn off keeping the ego on the lane it leaves while its body still reaches into it
    /// (SUMO then moves it to the lane of its front bumper as soon as that crosses the line).
    #[arg(long)]
    pub no_lane_hold: bool,
    /// Output directory.
    #[arg(long, default_value = "out/sumo")]
    pub out: PathBuf,
    /// Parallel SUMO runs in a batch (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// The gap the planner's lane search keeps between the ego's rear bumper and a car behind
    /// it in another lane [m] (default: the planner's).
    #[arg(long)]
    pub rear_gap: Option<f64>,
    /// Circles covering each obstacle in the planner's collision rows, at the least (default:
    /// the planner's, 2, with more for long vehicles: its built-in 12 m × 2.5 m trucks get 5,
    /// see `FormulationSettings::obstacle_circle_radius_max`).
    #[arg(long)]
    pub obstacle_circles: Option<usize>,
    /// In a batch, drive only the IA planner (no reference rows).
    #[arg(long)]
    pub ia_only: bool,
    /// Also write every planning request to requests.jsonl (replayable with `iaplan serve`).
    #[arg(long)]
    pub write_requests: bool,
}

/// Runs `iaplan sumo` without the replay page; returns what to print.
pub fn command(a: &SumoArgs) -> anyhow::Result<String> {
    command_with(a, false, &|_, _| Ok(()))
}

/// Runs `iaplan sumo`, writing `extra`'s files for every episode (with `keep_plans`, the
/// episodes keep their plans for it); returns what to print.
pub fn command_with(a: &SumoArgs, keep_plans: bool, extra: &ExtraOutput) -> anyhow::Result<String> {
    let mut planner = crate::planner::PlannerSettings::default();
    if let Some(g) = a.rear_gap {
        if !(g.is_finite() && (0.0..=200.0).contains(&g)) {
            anyhow::bail!("invalid --rear-gap = {g}: must lie in [0, 200] m");
        }
        planner.xt.behind_gap = g;
    }
    let highway = Highway {
        density: a.density,
        ..Highway::default()
    };
    if let Some(m) = a.obstacle_circles {
        if !(1..=8).contains(&m) {
            anyhow::bail!("invalid --obstacle-circles = {m}: must lie in 1..=8");
        }
        planner.formulation.obstacle_circles = m;
    }
    let opts = SumoOptions {
        planner,
        sumo: a.sumo.clone(),
        port: a.port,
        config: a.config.clone(),
        route: a.route.clone(),
        highway,
        seed: a.seed,
        driver: match a.driver.as_str() {
            "sumo" => Driver::Sumo,
            "sumo-default" => Driver::SumoDefault,
            _ => Driver::Ia,
        },
        warmup_s: a.warmup,
        duration_s: a.duration,
        desired_speed: a.desired_speed,
        ghost_workaround: !a.no_ghost_workaround,
        hold_lane: !a.no_lane_hold,
        work_dir: a.out.clone(),
        keep_requests: a.write_requests,
        keep_plans,
        ..SumoOptions::default()
    };
    let Some(seeds) = &a.seeds else {
        let run = run_episode(&opts, &mut |_| {})?;
        write_outputs(&run, &a.out)?;
        extra(&run, &a.out).map_err(anyhow::Error::msg)?;
        let s = &run.summary;
        if a.json {
            return Ok(serde_json::to_string(s)?);
        }
        let m = &s.metrics;
        return Ok(format!(
            "SUMO {} ({}), seed {}, driver {}:\n  {} in {} s at {:.1} m/s mean; {} lane changes; collisions {} (ours) / {} (SUMO's); \
             max follower brake {:.2} m/s² ({} hard); min gap {} m; min TTC {} s; plan p50 {:.2} ms, p99 {:.2} ms; \
             placement error {:.4} m (front bumper) / {:.4} m (centre); {} steps kept on the lane left; {} ghost re-placements\n  wrote {}/trace.csv, summary.json, ego_check.csv{}",
            s.sumo_version,
            m.scenario,
            m.seed,
            s.driver.as_str(),
            if m.reached_end { "reached the end" } else { "did NOT reach the end" },
            f(m.travel_time_s, 1),
            m.mean_speed,
            m.lane_changes,
            m.collisions,
            s.sumo_collisions,
            m.max_follower_brake_mps2,
            m.hard_brake_events,
            f(m.min_gap_m, 1),
            f(m.min_ttc_s, 1),
            m.plan_p50_ms,
            m.plan_p99_ms,
            s.max_front_error_m,
            s.max_placement_error_m,
            s.lane_hold_steps,
            s.ghost_replacements,
            a.out.display(),
            if keep_plans { ", replay.html" } else { "" }
        ));
    };
    if a.port != 0 {
        anyhow::bail!("--port cannot be combined with --seeds: every run takes a free port");
    }
    let seeds = parse_seeds(seeds).map_err(anyhow::Error::msg)?;
    let mut aggs = Vec::new();
    let mut per_seed = Vec::new();
    let drivers: &[Driver] = if a.ia_only {
        &[Driver::Ia]
    } else {
        &[Driver::Ia, Driver::Sumo, Driver::SumoDefault]
    };
    for &driver in drivers {
        let label = driver.as_str();
        let runs = run_seeds(
            &opts,
            driver,
            seeds.clone(),
            a.jobs,
            true,
            extra,
            &|d, n| {
                if !a.json {
                    eprint!("\r{label}: {d}/{n} seeds");
                }
            },
        )?;
        if !a.json {
            eprintln!();
        }
        aggs.push(aggregate(&runs));
        per_seed.extend(runs);
    }
    let table = table(&aggs);
    let json = serde_json::json!({ "aggregates": aggs, "runs": per_seed });
    std::fs::create_dir_all(&a.out)?;
    crate::io::write_atomic(
        &a.out.join("sumo_summary.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    crate::io::write_atomic(&a.out.join("sumo_table.md"), table.as_bytes())?;
    let mut csv = String::from(
        "driver,seed,reached_end,travel_time_s,mean_speed,lane_changes,collisions,sumo_collisions,max_follower_brake_mps2,hard_brake_events,min_gap_m,min_ttc_s,plan_p50_ms,plan_p99_ms,fallbacks,max_placement_error_m,ghost_replacements,max_front_error_m,lane_hold_steps\n",
    );
    for r in &per_seed {
        let m = &r.metrics;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.driver.as_str(),
            m.seed,
            m.reached_end,
            f(m.travel_time_s, 2),
            m.mean_speed,
            m.lane_changes,
            m.collisions,
            r.sumo_collisions,
            m.max_follower_brake_mps2,
            m.hard_brake_events,
            f(m.min_gap_m, 2),
            f(m.min_ttc_s, 2),
            m.plan_p50_ms,
            m.plan_p99_ms,
            m.fallbacks,
            r.max_placement_error_m,
            r.ghost_replacements,
            r.max_front_error_m,
            r.lane_hold_steps
        ));
    }
    crate::io::write_atomic(&a.out.join("sumo_per_seed.csv"), csv.as_bytes())?;
    if a.json {
        return Ok(serde_json::to_string(&json)?);
    }
    let mut s = format!(
        "SUMO co-simulation, seeds {}..{} (density {} veh/km/lane; the planner covers each obstacle with at least {} circles of at most {} m radius):\n\n{table}\n",
        seeds.start,
        seeds.end,
        a.density,
        opts.planner.formulation.obstacle_circles,
        opts.planner.formulation.obstacle_circle_radius_max
    );
    let of = |d: Driver| per_seed.iter().filter(move |r| r.driver == d);
    for ((ia, sumo), sd) in of(Driver::Ia)
        .zip(of(Driver::Sumo))
        .zip(of(Driver::SumoDefault))
    {
        s.push_str(&format!(
            "  seed {:>3}: IA {} s, SUMO car {} s (default limits {} s); IA collisions {}/{}, follower brake {:.2} m/s²\n",
            ia.metrics.seed,
            f(ia.metrics.travel_time_s, 1),
            f(sumo.metrics.travel_time_s, 1),
            f(sd.metrics.travel_time_s, 1),
            ia.metrics.collisions,
            ia.sumo_collisions,
            ia.metrics.max_follower_brake_mps2
        ));
    }
    s.push_str(&format!(
        "wrote {0}/sumo_table.md, sumo_per_seed.csv, sumo_summary.json, seed-N-DRIVER/",
        a.out.display()
    ));
    Ok(s)
}
