//! Seeded batches of closed-loop runs (E2 over many seeds) in parallel, and their aggregate:
//! per metric the mean over seeds and the worst seed's value.

use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use super::metrics::Metrics;
use super::run::{ia_planner, run_with, RunOptions, RunResult, SimError};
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
    let seeds: Vec<u64> = seeds.collect();
    run_seed_list_with(make, &seeds, scenario, opts, jobs, progress)
}

/// One of `count` parts of a seed range for a scheduler (`--shard K/N`): the seeds at
/// positions `index`, `index + count`, `index + 2·count`, … of the range, so the parts are
/// disjoint, cover the range and take turns through it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K, counted from 0.
    pub index: u64,
    /// N.
    pub count: u64,
}

/// A `--shard` argument that [`Shard::parse`] refuses, or a shard without seeds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// Not `K/N` with `K < N`.
    #[error("shard {text:?}: {why}")]
    Syntax {
        /// As given.
        text: String,
        /// What is wrong.
        why: &'static str,
    },
    /// The shard of the range is empty.
    #[error("shard {shard} of seeds {seeds} has no seed (the range has fewer than {} seeds)", .shard.index + 1)]
    Empty {
        /// `K/N`.
        shard: Shard,
        /// The range, `A..B`.
        seeds: String,
    },
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// The whole range: `0/1`.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` (K from 0 to N − 1, as a Slurm array index).
    pub fn parse(text: &str) -> Result<Self, ShardError> {
        let err = |why| ShardError::Syntax {
            text: text.to_string(),
            why,
        };
        let syntax = "expected K/N with 0 <= K < N, e.g. 0/4";
        let (k, n) = text.split_once('/').ok_or_else(|| err(syntax))?;
        let index: u64 = k.trim().parse().map_err(|_| err(syntax))?;
        let count: u64 = n.trim().parse().map_err(|_| err(syntax))?;
        if count == 0 {
            return Err(err("N must be at least 1"));
        }
        if index >= count {
            return Err(err("K must be below N (K counts from 0)"));
        }
        Ok(Self { index, count })
    }

    /// This shard's seeds of `range`, ascending; an error when there are none.
    pub fn seeds(&self, range: Range<u64>) -> Result<Vec<u64>, ShardError> {
        let text = format!("{}..{}", range.start, range.end);
        let v: Vec<u64> = range
            .skip(self.index as usize)
            .step_by(self.count as usize)
            .collect();
        if v.is_empty() {
            return Err(ShardError::Empty {
                shard: *self,
                seeds: text,
            });
        }
        Ok(v)
    }
}

/// [`run_seeds_with`] over any list of seeds (a shard's, say), in the list's order.
pub fn run_seed_list_with(
    make: &PlannerFactory<'_>,
    seeds: &[u64],
    scenario: &(dyn Fn(u64) -> Scenario + Sync),
    opts: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Metrics>, SimError> {
    run_seed_list_inspect(make, seeds, scenario, opts, jobs, progress, &|_| {})
}

/// [`run_seed_list_with`] that shows every run's whole result to `inspect` (on the worker that
/// ran it, before only its metrics are kept): to keep one seed's ego samples for a figure
/// without running that seed again.
pub fn run_seed_list_inspect(
    make: &PlannerFactory<'_>,
    seeds: &[u64],
    scenario: &(dyn Fn(u64) -> Scenario + Sync),
    opts: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    inspect: &(dyn Fn(&RunResult) + Sync),
) -> Result<Vec<Metrics>, SimError> {
    let total = seeds.len();
    let done = AtomicUsize::new(0);
    let work = || {
        seeds
            .par_iter()
            .map(|&seed| {
                let mut o = opts.clone();
                o.trace = false;
                let r = make(&o)
                    .and_then(|mut p| run_with(&scenario(seed), &o, p.as_mut(), &mut |_| {}));
                if let Ok(r) = &r {
                    inspect(r);
                }
                progress(done.fetch_add(1, Ordering::SeqCst) + 1, total);
                r.map(|r| r.metrics)
            })
            .collect::<Result<Vec<_>, _>>()
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    pool.install(work)
}

/// A seed found in two of the parts [`merge_seed_runs`] was given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("seed {seed} is in part {first} and in part {second}")]
pub struct DuplicateSeed {
    /// The seed.
    pub seed: u64,
    /// Index of the first part holding it.
    pub first: usize,
    /// Index of the other.
    pub second: usize,
}

/// The per-seed metrics of several parts of a batch (shards) as one batch: in seed order, as
/// one run over their seeds returns them, so [`aggregate`] of the result has the numbers of
/// that one run. A seed in two parts is an error.
pub fn merge_seed_runs(parts: Vec<Vec<Metrics>>) -> Result<Vec<Metrics>, DuplicateSeed> {
    let mut all: Vec<(usize, Metrics)> = parts
        .into_iter()
        .enumerate()
        .flat_map(|(i, p)| p.into_iter().map(move |m| (i, m)))
        .collect();
    all.sort_by_key(|(i, m)| (m.seed, *i));
    if let Some(w) = all.windows(2).find(|w| w[0].1.seed == w[1].1.seed) {
        return Err(DuplicateSeed {
            seed: w[0].1.seed,
            first: w[0].0,
            second: w[1].0,
        });
    }
    Ok(all.into_iter().map(|(_, m)| m).collect())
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
    /// Largest |jerk| of the plant \[m/s³\] (SPEC §13).
    pub max_abs_jerk: Stat,
    /// RMS jerk of the executed plan \[m/s³\] (SPEC §13).
    pub plan_rms_jerk: Stat,
    /// Hardest braking of a car behind the ego \[m/s²\] (SPEC §13).
    pub max_follower_brake_mps2: Stat,
    /// Decelerations above 3 m/s² of cars behind the ego, over all seeds (SPEC §13).
    pub hard_brake_events: usize,
    /// A planner in another process: its self-description, from the first run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer: Option<serde_json::Value>,
    /// … its own planning time per cycle, the mean over seeds of each run's median \[ms\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer_core_p50_ms: Option<f64>,
    /// … the round trip of a request, the mean over seeds of each run's median \[ms\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub round_trip_p50_ms: Option<f64>,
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
        max_abs_jerk: hi(&|x| x.max_abs_jerk),
        plan_rms_jerk: hi(&|x| x.plan_rms_jerk),
        max_follower_brake_mps2: hi(&|x| x.max_follower_brake_mps2),
        hard_brake_events: m.iter().map(|x| x.hard_brake_events).sum(),
        peer: m.iter().find_map(|x| x.peer.clone()),
        peer_core_p50_ms: mean_of(m.iter().filter_map(|x| x.peer_core_p50_ms)),
        round_trip_p50_ms: mean_of(m.iter().filter_map(|x| x.round_trip_p50_ms)),
    }
}

fn mean_of(v: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = v.collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The per-seed rows as CSV.
pub fn per_seed_csv(planner: &str, m: &[Metrics]) -> String {
    let mut s = String::from(
        "planner,seed,reached_end,travel_time_s,mean_speed,speed_std,lane_changes,decision_switches,rms_accel,max_abs_accel,rms_jerk,max_abs_lat_accel,min_gap_m,min_ttc_s,collisions,offroad_s,plans,plan_p50_ms,plan_p99_ms,plan_max_ms,solver_failures,fallbacks,max_abs_jerk,plan_rms_jerk,plan_max_abs_jerk,max_follower_brake_mps2,hard_brake_events\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    for x in m {
        s.push_str(&format!(
            "{planner},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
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
            x.fallbacks,
            x.max_abs_jerk,
            x.plan_rms_jerk,
            x.plan_max_abs_jerk,
            x.max_follower_brake_mps2,
            x.hard_brake_events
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

    #[test]
    fn shards_take_turns_through_the_range() {
        let parts: Vec<Vec<u64>> = (0..3)
            .map(|k| Shard { index: k, count: 3 }.seeds(10..17).unwrap())
            .collect();
        assert_eq!(parts, [vec![10, 13, 16], vec![11, 14], vec![12, 15]]);
        assert_eq!(Shard::WHOLE.seeds(4..6).unwrap(), [4, 5]);
        assert_eq!(Shard::parse(" 2/5").unwrap(), Shard { index: 2, count: 5 });
        assert_eq!(Shard::parse("2/5").unwrap().to_string(), "2/5");
        for (text, want) in [
            ("5/5", "K must be below N"),
            ("0/0", "N must be at least 1"),
            ("1-4", "expected K/N"),
            ("a/4", "expected K/N"),
        ] {
            let e = Shard::parse(text).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains(text), "{e}");
        }
        let e = Shard { index: 3, count: 4 }
            .seeds(0..2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("3/4") && e.contains("0..2") && e.contains("no seed"),
            "{e}"
        );
    }

    fn metrics(seed: u64, x: f64) -> Metrics {
        let mut m: Metrics = serde_json::from_value(serde_json::json!({
            "scenario": "e2", "seed": seed, "reached_end": true, "travel_time_s": 100.0,
            "duration_s": 100.0, "distance_m": 3000.0, "mean_speed": 30.0, "speed_std": 1.0,
            "lane_changes": 1, "decision_switches": 1, "rms_accel": 0.1, "max_abs_accel": 1.0,
            "rms_jerk": 1.0, "max_abs_lat_accel": 0.5, "min_gap_m": 20.0, "min_ttc_s": 10.0,
            "collisions": 0, "offroad_s": 0.0, "plans": 1000, "plan_p50_ms": 1.0,
            "plan_p99_ms": 2.0, "plan_max_ms": 3.0, "solver_failures": 0, "fallbacks": 0
        }))
        .unwrap();
        m.mean_speed = x;
        m
    }

    #[test]
    fn merged_parts_aggregate_as_one_batch() {
        // Means depend on the order of summation: the merge restores seed order.
        let speeds = [0.1, 0.7, 0.2, 1e16, 0.3, -1e16];
        let all: Vec<Metrics> = (0..6).map(|s| metrics(s, speeds[s as usize])).collect();
        let odd: Vec<Metrics> = all.iter().filter(|m| m.seed % 2 == 1).cloned().collect();
        let even: Vec<Metrics> = all.iter().filter(|m| m.seed % 2 == 0).cloned().collect();
        let merged = merge_seed_runs(vec![odd.clone(), even.clone()]).unwrap();
        assert_eq!(merged, all);
        assert_eq!(aggregate("x", &merged), aggregate("x", &all));
        let shuffled: Vec<Metrics> = odd.iter().chain(&even).cloned().collect();
        assert_ne!(
            aggregate("x", &shuffled).mean_speed.mean,
            aggregate("x", &all).mean_speed.mean,
            "the check above could not fail"
        );
        let e = merge_seed_runs(vec![even.clone(), odd, even[1..2].to_vec()]).unwrap_err();
        assert_eq!((e.seed, e.first, e.second), (2, 0, 2));
    }
}
