//! Sharded batches and their merge: `iaplan e2 --shard K/N` runs every N-th seed
//! ([`crate::sim::batch::Shard`]); every E2 batch writes, beside its table files, its
//! per-seed metrics exactly (`e2_per_seed.json`: every f64 as the shortest text that reads
//! back to the same bits); `iaplan merge DIR...` reads them back, puts them in seed order
//! ([`crate::sim::batch::merge_seed_runs`]) and writes the files one run over all their seeds
//! writes, with the same numbers.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::runs::{write_e2_files, E2Output};
use super::ReportError;
use crate::sim::batch::merge_seed_runs;
use crate::sim::metrics::Metrics;

/// The per-seed file of an `e2` batch.
pub const E2_FILE: &str = "e2_per_seed.json";

/// One planner's runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerRuns {
    /// Its report name ([`PlannerKind::name`]).
    pub planner: String,
    /// One summary per seed, in seed order.
    pub runs: Vec<Metrics>,
}

/// The exact per-seed metrics of a batch, a shard of one, or a merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerSeedRuns {
    /// The command that ran it: `e2`.
    pub command: String,
    /// The seed range as given (`A..B`; a merge of different ranges lists them).
    pub seeds: String,
    /// The shard (`K/N`), or null.
    #[serde(default)]
    pub shard: Option<String>,
    /// Per planner (one for `e2`).
    pub planners: Vec<PlannerRuns>,
}

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No folder given.
    #[error("nothing to merge: give the output folders of the shards")]
    Empty,
    /// A folder without a per-seed file.
    #[error("{}: no {E2_FILE} in it (the output folder of `iaplan e2`)", .0.display())]
    Missing(PathBuf),
    /// A per-seed file that does not read.
    #[error("{}: {message}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Parts of different batches.
    #[error("{}: {what} differs from {}'s", later.display(), first.display())]
    Mismatch {
        /// What differs.
        what: &'static str,
        /// The first folder.
        first: PathBuf,
        /// The folder that differs.
        later: PathBuf,
    },
    /// A seed in two parts.
    #[error("seed {seed} of {planner} is in {} and in {}", first.display(), second.display())]
    Duplicate {
        /// The seed.
        seed: u64,
        /// Whose run.
        planner: String,
        /// One folder.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// A command whose outputs this build cannot merge.
    #[error("{}: outputs of `{command}`, which cannot be merged (only `e2`'s)", path.display())]
    Command {
        /// The folder.
        path: PathBuf,
        /// The command.
        command: String,
    },
}

/// Reads the per-seed file in `dir` (or `dir` itself when it is one).
pub fn read_per_seed(dir: &Path) -> Result<PerSeedRuns, MergeError> {
    let path = if dir.is_file() {
        dir.to_path_buf()
    } else {
        let p = dir.join(E2_FILE);
        if !p.is_file() {
            return Err(MergeError::Missing(dir.to_path_buf()));
        }
        p
    };
    let unreadable = |message: String| MergeError::Unreadable {
        path: path.clone(),
        message,
    };
    let text = std::fs::read_to_string(&path).map_err(|e| unreadable(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| unreadable(e.to_string()))
}

/// Merges the parts of one batch (shards in any order) into the per-seed runs of one run over
/// all their seeds.
pub fn merge_parts(parts: &[(PathBuf, PerSeedRuns)]) -> Result<PerSeedRuns, MergeError> {
    let (first_dir, first) = parts.first().ok_or(MergeError::Empty)?;
    let names = |r: &[PlannerRuns]| r.iter().map(|p| p.planner.clone()).collect::<Vec<_>>();
    for (dir, p) in &parts[1..] {
        let mismatch = |what| MergeError::Mismatch {
            what,
            first: first_dir.clone(),
            later: dir.clone(),
        };
        if p.command != first.command {
            return Err(mismatch("the command"));
        }
        if names(&p.planners) != names(&first.planners) {
            return Err(mismatch("the list of planners"));
        }
    }
    let merge_group =
        |pick: &dyn Fn(&PerSeedRuns) -> &Vec<PlannerRuns>| -> Result<Vec<PlannerRuns>, MergeError> {
            (0..pick(first).len())
                .map(|i| {
                    let planner = pick(first)[i].planner.clone();
                    let runs = parts.iter().map(|(_, p)| pick(p)[i].runs.clone()).collect();
                    let runs = merge_seed_runs(runs).map_err(|d| MergeError::Duplicate {
                        seed: d.seed,
                        planner: planner.clone(),
                        first: parts[d.first].0.clone(),
                        second: parts[d.second].0.clone(),
                    })?;
                    Ok(PlannerRuns { planner, runs })
                })
                .collect()
        };
    let distinct = |f: &dyn Fn(&PerSeedRuns) -> &String| {
        let mut v: Vec<&String> = Vec::new();
        for (_, p) in parts {
            if !v.contains(&f(p)) {
                v.push(f(p));
            }
        }
        v.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
    };
    Ok(PerSeedRuns {
        command: first.command.clone(),
        seeds: distinct(&|p| &p.seeds),
        shard: None,
        planners: merge_group(&|p| &p.planners)?,
    })
}

/// Reads the shards' folders, merges them and writes the merged batch's files into `out`:
/// those of `iaplan e2` over all their seeds.
pub fn merge_dirs(dirs: &[PathBuf], out: &Path) -> Result<E2Output, ReportError> {
    let parts = dirs
        .iter()
        .map(|d| read_per_seed(d).map(|p| (d.clone(), p)))
        .collect::<Result<Vec<_>, _>>()?;
    for (dir, p) in &parts {
        if p.command != "e2" {
            return Err(MergeError::Command {
                path: dir.clone(),
                command: p.command.clone(),
            }
            .into());
        }
    }
    let merged = merge_parts(&parts)?;
    let runs = merged
        .planners
        .into_iter()
        .next()
        .map(|p| p.runs)
        .unwrap_or_default();
    write_e2_files(out, &merged.seeds, None, runs)
}
