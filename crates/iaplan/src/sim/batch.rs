//! Seeded batches of closed-loop runs (E2 over many seeds) in parallel, and their aggregate:
//! per metric the mean over seeds and the worst seed's value.

use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use super::metrics::Metrics;
use super::run::{ia_planner, run_with, RunOptions, SimError};
use crate::planner::MotionPlanner;

use super::scenario::Scenario;

/// A seed range that [`parse_seeds`] refuses; each names the text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SeedRangeError {
    /// Neither `A..B` nor one number.
    #[error("seed range {0:?}: expected A..B (half-open, e.g. 0..20) or one seed")]
    Syntax(String),
    /// `A..B` with `B <= A`.
    #[error("seed range {0:?} is empty (the end is excluded)")]
    Empty(String),
    /// More seeds than a batch runs.
    #[error("seed range {0:?}: at most 10000 seeds")]
    TooMany(String),
}

/// Parses a half-open seed range `A..B` (SPEC §11); a single number `A` is `A..A+1`.
pub fn parse_seeds(text: &str) -> Result<Range<u64>, SeedRangeError> {
    let bad = || SeedRangeError::Syntax(text.to_string());
    let range = match text.split_once("..") {
        Some((a, b)) => {
            let a: u64 = a.trim().parse().map_err(|_| bad())?;
            let b: u64 = b.trim().parse().map_err(|_| bad())?;
            a..b
        }
        None => {
            let a: u64 = text.trim().parse().map_err(|_| bad())?;
            a..a + 1
        }
    };
    if range.is_empty() {
        return Err(SeedRangeError::Empty(text.to_string()));
    }
    if range.end - range.start > 10_000 {
        return Err(SeedRangeError::TooMany(text.to_string()));
    }
    Ok(range)
}

/// Makes a fresh planner for one run from the run's options.
pub type PlannerFactory<'a> =
    dyn Fn(&RunOptions) -> Result<Box<dyn MotionPlanner>, SimError> + Sync + 'a;

/// Runs `scenario(seed)` for every seed with the IA planner, at most `jobs` at a time (0 = one
/// per core); `progress(done, total)` after each. Results are in seed order whatever the
/// scheduling.
pub fn run_seeds(
    seeds: Range<u64>,
    scenario: &(dyn Fn(u64) -> Scenario + Sync),
    opts: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Metrics>, SimError> {
    run_seeds_with(&ia_planner, seeds, scenario, opts, jobs, progress)
}

/// [`run_seeds`] with the planners `make` builds, a fresh one per run.
pub fn run_seeds_with(
    make: &PlannerFactory<'_>,
    seeds: Range<u64>,
    scenario: &(dyn Fn(u64) -> Scenario + Sync),
    opts: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Metrics>, SimError> {
    let total = (seeds.end - seeds.start) as usize;
    let done = AtomicUsize::new(0);
    let work = || {
        seeds
            .clone()
            .into_par_iter()
            .map(|seed| {
                let mut o = opts.clone();
                o.trace = false;
                let r = make(&o)
                    .and_then(|mut p| run_with(&scenario(seed), &o, p.as_mut(), &mut |_| {}));
                progress(done.fetch_add(1, Ordering::SeqCst) + 1, total);
                r.map(|r| r.metrics)
            })
            .collect::<Result<Vec<_>, _>>()
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    pool.install(work)
}

/// Mean over seeds and the worst seed's value of one metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Worst (largest for costs, smallest for margins).
    pub worst: f64,
}

/// The aggregate of a batch, named after SPEC §8's metrics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    /// Which planner.
    pub planner: String,
    /// Seeds covered.
    pub seeds: Vec<u64>,
    /// Collision events, summed over seeds (mean and worst per seed in `collisions_per_seed`).
    pub collisions: usize,
    /// Per seed.
    pub collisions_per_seed: Stat,
    /// Off-road time \[s\].
    pub offroad_s: Stat,
    /// Seeds that reached the end.
    pub reached_end: usize,
    /// Travel time over the seeds that reached the end \[s\].
    pub travel_time_s: Stat,
    /// Mean speed \[m/s\] (worst = slowest).
    pub mean_speed: Stat,
    /// Completed lane changes.
    pub lane_changes: Stat,
    /// Decision switches.
    pub decision_switches: Stat,
    /// Speed standard deviation \[m/s\].
    pub speed_std: Stat,
    /// RMS jerk \[m/s³\].
    pub rms_jerk: Stat,
    /// Largest |longitudinal acceleration| \[m/s²\].
    pub max_abs_accel: Stat,
    /// Largest |lateral acceleration| \[m/s²\].
    pub max_abs_lat_accel: Stat,
    /// Smallest bumper gap \[m\] (worst = smallest).
    pub min_gap_m: Stat,
    /// Smallest time-to-collision \[s\] (worst = smallest).
    pub min_ttc_s: Stat,
    /// Median planning time \[ms\].
    pub plan_p50_ms: Stat,
    /// 99th percentile planning time \[ms\].
    pub plan_p99_ms: Stat,
    /// Fallback plans.
    pub fallbacks: Stat,
}

fn stat(values: impl Iterator<Item = f64>, worst_is_max: bool) -> Stat {
    let v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return Stat {
            mean: f64::NAN,
            worst: f64::NAN,
        };
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let worst = if worst_is_max {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    } else {
        v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    Stat { mean, worst }
}

/// Aggregates per-seed metrics.
pub fn aggregate(planner: &str, m: &[Metrics]) -> Aggregate {
    let hi = |f: &dyn Fn(&Metrics) -> f64| stat(m.iter().map(f), true);
    let lo = |f: &dyn Fn(&Metrics) -> f64| stat(m.iter().map(f), false);
    Aggregate {
        planner: planner.to_string(),
        seeds: m.iter().map(|x| x.seed).collect(),
        collisions: m.iter().map(|x| x.collisions).sum(),
        collisions_per_seed: hi(&|x| x.collisions as f64),
        offroad_s: hi(&|x| x.offroad_s),
        reached_end: m.iter().filter(|x| x.reached_end).count(),
        travel_time_s: hi(&|x| x.travel_time_s.unwrap_or(f64::NAN)),
        mean_speed: lo(&|x| x.mean_speed),
        lane_changes: hi(&|x| x.lane_changes as f64),
        decision_switches: hi(&|x| x.decision_switches as f64),
        speed_std: hi(&|x| x.speed_std),
        rms_jerk: hi(&|x| x.rms_jerk),
        max_abs_accel: hi(&|x| x.max_abs_accel),
        max_abs_lat_accel: hi(&|x| x.max_abs_lat_accel),
        min_gap_m: lo(&|x| x.min_gap_m.unwrap_or(f64::NAN)),
        min_ttc_s: lo(&|x| x.min_ttc_s.unwrap_or(f64::NAN)),
        plan_p50_ms: hi(&|x| x.plan_p50_ms),
        plan_p99_ms: hi(&|x| x.plan_p99_ms),
        fallbacks: hi(&|x| x.fallbacks as f64),
    }
}

/// The per-seed rows as CSV.
pub fn per_seed_csv(planner: &str, m: &[Metrics]) -> String {
    let mut s = String::from(
        "planner,seed,reached_end,travel_time_s,mean_speed,speed_std,lane_changes,decision_switches,rms_accel,max_abs_accel,rms_jerk,max_abs_lat_accel,min_gap_m,min_ttc_s,collisions,offroad_s,plans,plan_p50_ms,plan_p99_ms,plan_max_ms,solver_failures,fallbacks\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for x in m {
        s.push_str(&format!(
            "{planner},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            x.seed,
            x.reached_end,
            opt(x.travel_time_s),
            x.mean_speed,
            x.speed_std,
            x.lane_changes,
            x.decision_switches,
            x.rms_accel,
            x.max_abs_accel,
            x.rms_jerk,
            x.max_abs_lat_accel,
            opt(x.min_gap_m),
            opt(x.min_ttc_s),
            x.collisions,
            x.offroad_s,
            x.plans,
            x.plan_p50_ms,
            x.plan_p99_ms,
            x.plan_max_ms,
            x.solver_failures,
            x.fallbacks
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_are_half_open() {
        assert_eq!(parse_seeds("0..20").unwrap(), 0..20);
        assert_eq!(parse_seeds("7").unwrap(), 7..8);
        assert!(parse_seeds("5..5")
            .unwrap_err()
            .to_string()
            .contains("empty"));
        assert!(parse_seeds("a..3")
            .unwrap_err()
            .to_string()
            .contains("expected A..B"));
    }
}
