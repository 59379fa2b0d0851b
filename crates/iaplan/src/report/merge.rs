//! Sharded batches and their merge: `iaplan e2 --shard K/N` and `iaplan compare --shard K/N`
//! run every N-th seed ([`crate::sim::batch::Shard`]); every E2 batch and every comparison
//! writes, beside its table files, its per-seed metrics exactly (`e2_per_seed.json`,
//! `compare_per_seed.json`: every f64 as the shortest text that reads back to the same bits);
//! `iaplan merge DIR...` reads them back, checks that the parts belong to one batch (same
//! command, planners, traffic model, built-in scenario, plot seed and ablation; no seed
//! twice, none missing),
//! puts them in seed order ([`crate::sim::batch::merge_seed_runs`]) and writes the files one
//! run over all their seeds writes, with the same numbers.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::compare::{write_compare_files, CompareOutput, PlotRuns};
use super::runs::{write_e2_files, E2Output};
use super::ReportError;
use crate::sim::batch::{merge_seed_runs, parse_seeds};
use crate::sim::metrics::Metrics;

/// The per-seed file of an `e2` batch.
pub const E2_FILE: &str = "e2_per_seed.json";
/// The per-seed file of a comparison.
pub const COMPARE_FILE: &str = "compare_per_seed.json";
/// The plot seed's runs of a comparison ([`PlotRuns`]), in the folder that ran that seed.
pub const PLOT_FILE: &str = "compare_plot_seed.json";

/// One planner's runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerRuns {
    /// Its report name ([`super::PlannerKind::name`]).
    pub planner: String,
    /// One summary per seed, in seed order.
    pub runs: Vec<Metrics>,
}

/// The swept-rows ablation of a comparison: the IA planner with instantaneous and with swept
/// collision rows on the ablation seeds (a shard's part of them, possibly none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AblationRuns {
    /// The ablation's seed range as given (`A..B`; a merge of different ranges lists them).
    pub seeds: String,
    /// `iaplan`, then `iaplan-swept`.
    pub planners: Vec<PlannerRuns>,
}

/// The exact per-seed metrics of a batch, a shard of one, or a merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerSeedRuns {
    /// The command that ran it: `e2` or `compare`.
    pub command: String,
    /// The seed range as given (`A..B`; a merge of different ranges lists them).
    pub seeds: String,
    /// The shard (`K/N`), or null.
    #[serde(default)]
    pub shard: Option<String>,
    /// The traffic model (`e2` or `interactive`); absent in files written before it was
    /// recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traffic: Option<String>,
    /// The seeded built-in scenario (`--builtin`: `e2-curved`, `e2-3lane`, `exit`); absent
    /// for E2 (and in files written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub builtin: Option<String>,
    /// Per planner (one for `e2`).
    pub planners: Vec<PlannerRuns>,
    /// A comparison's ablation, when it was asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ablation: Option<AblationRuns>,
    /// A comparison's plot seed (Fig. 13 and 14).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plot_seed: Option<u64>,
}

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No folder given.
    #[error("nothing to merge: give the output folders of the shards")]
    Empty,
    /// A folder without a per-seed file.
    #[error("{}: no {E2_FILE} or {COMPARE_FILE} in it (the output folder of `iaplan e2` or `iaplan compare`)", .0.display())]
    Missing(PathBuf),
    /// A folder with both per-seed files.
    #[error("{}: holds both {E2_FILE} and {COMPARE_FILE}; give the file to merge instead of the folder", .0.display())]
    Ambiguous(PathBuf),
    /// A per-seed file that does not read.
    #[error("{}: {message}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A field of a per-seed record that cannot be used.
    #[error("field `{field}`: {message}")]
    Field {
        /// The field.
        field: String,
        /// Why.
        message: String,
    },
    /// Parts of different batches.
    #[error("{}: `{field}` is {later_value}, but {first_value} in {} (the parts of one batch must agree)", later.display(), first.display())]
    Mismatch {
        /// The field that differs.
        field: &'static str,
        /// Its value in the first folder.
        first_value: String,
        /// Its value in the folder that differs.
        later_value: String,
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
    /// Seeds of the parts' ranges that no part ran.
    #[error("{group}: {} of {range} {} in none of the folders given (is a shard missing?)", list(.seeds), if .seeds.len() == 1 { "is" } else { "are" })]
    MissingSeeds {
        /// Whose runs (a planner, or the ablation's).
        group: String,
        /// The parts' seed ranges.
        range: String,
        /// The seeds no part has.
        seeds: Vec<u64>,
    },
    /// No part holds the plot seed's runs.
    #[error("no folder holds {file} for plot seed {seed} (the shard that runs seed {seed} writes it, or shard 0 when the seed is outside --seeds)")]
    NoPlot {
        /// The plot seed.
        seed: u64,
        /// The file looked for.
        file: &'static str,
    },
    /// A command whose outputs this build cannot merge.
    #[error("{}: outputs of `{command}`, which cannot be merged (only `e2`'s and `compare`'s)", path.display())]
    Command {
        /// The folder.
        path: PathBuf,
        /// The command.
        command: String,
    },
}

/// `seed 4` or `seeds 1, 4, 7` (the first 20).
fn list(seeds: &[u64]) -> String {
    let mut s: Vec<String> = seeds.iter().take(20).map(u64::to_string).collect();
    if seeds.len() > 20 {
        s.push(format!("… ({} in all)", seeds.len()));
    }
    let noun = if seeds.len() == 1 { "seed" } else { "seeds" };
    format!("{noun} {}", s.join(", "))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, MergeError> {
    let unreadable = |message: String| MergeError::Unreadable {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| unreadable(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| unreadable(e.to_string()))
}

/// The per-seed file in `dir` (or `dir` itself when it is one).
fn per_seed_path(dir: &Path) -> Result<PathBuf, MergeError> {
    if dir.is_file() {
        return Ok(dir.to_path_buf());
    }
    let (e2, cmp) = (dir.join(E2_FILE), dir.join(COMPARE_FILE));
    match (e2.is_file(), cmp.is_file()) {
        (true, true) => Err(MergeError::Ambiguous(dir.to_path_buf())),
        (true, false) => Ok(e2),
        (false, true) => Ok(cmp),
        (false, false) => Err(MergeError::Missing(dir.to_path_buf())),
    }
}

/// Reads the per-seed file in `dir` (or `dir` itself when it is one).
pub fn read_per_seed(dir: &Path) -> Result<PerSeedRuns, MergeError> {
    read_json(&per_seed_path(dir)?)
}

/// The seeds of a `seeds` field: `A..B`, a single seed, or a merge's list of them.
fn declared_seeds(text: &str, file: &Path, field: &str) -> Result<BTreeSet<u64>, MergeError> {
    let mut all = BTreeSet::new();
    for part in text.split(',') {
        let r = parse_seeds(part.trim()).map_err(|e| MergeError::Unreadable {
            path: file.to_path_buf(),
            message: format!("field `{field}`: {e}"),
        })?;
        all.extend(r);
    }
    Ok(all)
}

/// The distinct values of `f` over the parts, in order of first appearance, comma-joined.
fn distinct(parts: &[(PathBuf, PerSeedRuns)], f: &dyn Fn(&PerSeedRuns) -> Option<&str>) -> String {
    let mut v: Vec<&str> = Vec::new();
    for (_, p) in parts {
        if let Some(s) = f(p) {
            if !v.contains(&s) {
                v.push(s);
            }
        }
    }
    v.join(", ")
}

/// Merges one group of runs (a planner's, of the comparison or of the ablation) across the
/// parts, and checks that every seed of `range` is there.
fn merge_group(
    parts: &[(PathBuf, PerSeedRuns)],
    planner: &str,
    runs: Vec<Vec<Metrics>>,
    range: &str,
    want: &BTreeSet<u64>,
) -> Result<PlannerRuns, MergeError> {
    let runs = merge_seed_runs(runs).map_err(|d| MergeError::Duplicate {
        seed: d.seed,
        planner: planner.to_string(),
        first: parts[d.first].0.clone(),
        second: parts[d.second].0.clone(),
    })?;
    let have: BTreeSet<u64> = runs.iter().map(|m| m.seed).collect();
    let missing: Vec<u64> = want.difference(&have).copied().collect();
    if !missing.is_empty() {
        return Err(MergeError::MissingSeeds {
            group: planner.to_string(),
            range: range.to_string(),
            seeds: missing,
        });
    }
    Ok(PlannerRuns {
        planner: planner.to_string(),
        runs,
    })
}

/// A field the parts must agree on: its name and its value as the error shows it.
type Field<'a> = (&'static str, &'a dyn Fn(&PerSeedRuns) -> String);

/// Merges the parts of one batch (shards in any order) into the per-seed runs of one run over
/// all their seeds: the parts must agree on the command, the planners, the traffic model, the
/// built-in scenario, the plot seed and whether the ablation ran; no seed may be in two parts, and every seed of the
/// parts' ranges must be in one.
pub fn merge_parts(parts: &[(PathBuf, PerSeedRuns)]) -> Result<PerSeedRuns, MergeError> {
    let (first_dir, first) = parts.first().ok_or(MergeError::Empty)?;
    let names = |r: &[PlannerRuns]| {
        let v: Vec<&str> = r.iter().map(|p| p.planner.as_str()).collect();
        format!("{v:?}")
    };
    let show = |v: Option<String>| v.map_or("absent".to_string(), |s| format!("{s:?}"));
    let fields: [Field<'_>; 6] = [
        ("command", &|p| format!("{:?}", p.command)),
        ("planners", &|p| names(&p.planners)),
        ("traffic", &|p| show(p.traffic.clone())),
        ("builtin", &|p| {
            format!("{:?}", p.builtin.as_deref().unwrap_or("e2"))
        }),
        ("plot_seed", &|p| {
            p.plot_seed.map_or("absent".into(), |s| s.to_string())
        }),
        ("ablation", &|p| {
            if p.ablation.is_some() {
                "present".into()
            } else {
                "absent".into()
            }
        }),
    ];
    for (dir, p) in &parts[1..] {
        for (field, value) in &fields {
            let (a, b) = (value(first), value(p));
            if a != b {
                return Err(MergeError::Mismatch {
                    field,
                    first_value: a,
                    later_value: b,
                    first: first_dir.clone(),
                    later: dir.clone(),
                });
            }
        }
    }
    let want = |f: &dyn Fn(&PerSeedRuns) -> Option<&str>, field: &str| {
        let mut all = BTreeSet::new();
        for (dir, p) in parts {
            if let Some(text) = f(p) {
                all.extend(declared_seeds(text, dir, field)?);
            }
        }
        Ok::<_, MergeError>(all)
    };
    let seeds = distinct(parts, &|p| Some(p.seeds.as_str()));
    let all_seeds = want(&|p| Some(p.seeds.as_str()), "seeds")?;
    let planners = (0..first.planners.len())
        .map(|i| {
            let runs = parts
                .iter()
                .map(|(_, p)| p.planners[i].runs.clone())
                .collect();
            merge_group(parts, &first.planners[i].planner, runs, &seeds, &all_seeds)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let ablation = match &first.ablation {
        None => None,
        Some(a) => {
            fn abl(p: &PerSeedRuns) -> Option<&str> {
                p.ablation.as_ref().map(|a| a.seeds.as_str())
            }
            let range = distinct(parts, &abl);
            let all = want(&abl, "ablation.seeds")?;
            let groups = (0..a.planners.len())
                .map(|i| {
                    let runs = parts
                        .iter()
                        .map(|(dir, p)| {
                            let ab = p.ablation.as_ref().expect("checked present");
                            ab.planners.get(i).map(|g| g.runs.clone()).ok_or_else(|| {
                                MergeError::Unreadable {
                                    path: dir.clone(),
                                    message: format!("field `ablation.planners`: no entry {i}"),
                                }
                            })
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    let name = format!("ablation {}", a.planners[i].planner);
                    merge_group(parts, &name, runs, &range, &all).map(|mut g| {
                        g.planner = a.planners[i].planner.clone();
                        g
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            Some(AblationRuns {
                seeds: range,
                planners: groups,
            })
        }
    };
    Ok(PerSeedRuns {
        command: first.command.clone(),
        seeds,
        shard: None,
        traffic: first.traffic.clone(),
        builtin: first.builtin.clone(),
        planners,
        ablation,
        plot_seed: first.plot_seed,
    })
}

/// What [`merge_dirs`] wrote: an E2 batch's files or a comparison's.
#[derive(Debug, Clone)]
pub enum Merged {
    /// `iaplan e2`'s.
    E2(Box<E2Output>),
    /// `iaplan compare`'s.
    Compare(CompareOutput),
}

/// Reads the per-seed files of the folders (or files) given, with their folders.
pub fn read_parts(dirs: &[PathBuf]) -> Result<Vec<(PathBuf, PerSeedRuns)>, MergeError> {
    if dirs.is_empty() {
        return Err(MergeError::Empty);
    }
    let parts = dirs
        .iter()
        .map(|d| read_per_seed(d).map(|p| (d.clone(), p)))
        .collect::<Result<Vec<_>, _>>()?;
    for (dir, p) in &parts {
        if p.command != "e2" && p.command != "compare" {
            return Err(MergeError::Command {
                path: dir.clone(),
                command: p.command.clone(),
            });
        }
    }
    Ok(parts)
}

/// The plot seed's runs in the first part's folder that has them.
fn find_plot(parts: &[(PathBuf, PerSeedRuns)], seed: u64) -> Result<Option<PlotRuns>, MergeError> {
    for (dir, _) in parts {
        let folder = if dir.is_file() {
            dir.parent().map(Path::to_path_buf).unwrap_or_default()
        } else {
            dir.clone()
        };
        let path = folder.join(PLOT_FILE);
        if path.is_file() {
            let p: PlotRuns = read_json(&path)?;
            if p.seed == seed {
                return Ok(Some(p));
            }
        }
    }
    Ok(None)
}

/// Reads the shards' folders, merges them and writes the merged batch's files into `out`:
/// those of `iaplan e2` or `iaplan compare` over all their seeds.
pub fn merge_dirs(dirs: &[PathBuf], out: &Path) -> Result<Merged, ReportError> {
    merge_read(&read_parts(dirs)?, out)
}

/// [`merge_dirs`] of parts already read ([`read_parts`]).
pub fn merge_read(parts: &[(PathBuf, PerSeedRuns)], out: &Path) -> Result<Merged, ReportError> {
    let merged = merge_parts(parts)?;
    if merged.command == "compare" {
        let seed = merged.plot_seed.unwrap_or(0);
        let plot = find_plot(parts, seed)?.ok_or(MergeError::NoPlot {
            seed,
            file: PLOT_FILE,
        })?;
        return Ok(Merged::Compare(write_compare_files(
            out,
            &merged,
            Some(&plot),
        )?));
    }
    let traffic = merged.traffic.clone();
    let builtin = merged.builtin.clone();
    let (name, runs) = merged
        .planners
        .into_iter()
        .next()
        .map(|p| (p.planner, p.runs))
        .unwrap_or_else(|| ("iaplan".into(), Vec::new()));
    Ok(Merged::E2(Box::new(write_e2_files(
        out,
        &name,
        &merged.seeds,
        None,
        traffic,
        builtin,
        runs,
    )?)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(seed: u64) -> Metrics {
        serde_json::from_value(serde_json::json!({
            "scenario": "e2", "seed": seed, "reached_end": true, "travel_time_s": 100.0,
            "duration_s": 100.0, "distance_m": 3000.0, "mean_speed": 30.0 + seed as f64,
            "speed_std": 1.0, "lane_changes": 1, "decision_switches": 1, "rms_accel": 0.1,
            "max_abs_accel": 1.0, "rms_jerk": 1.0, "max_abs_lat_accel": 0.5, "min_gap_m": 20.0,
            "min_ttc_s": 10.0, "collisions": 0, "offroad_s": 0.0, "plans": 1000,
            "plan_p50_ms": 1.0, "plan_p99_ms": 2.0, "plan_max_ms": 3.0, "solver_failures": 0,
            "fallbacks": 0
        }))
        .unwrap()
    }

    fn part(
        dir: &str,
        seeds: &str,
        runs: &[u64],
        ablation: Option<(&str, &[u64])>,
    ) -> (PathBuf, PerSeedRuns) {
        let group = |name: &str, s: &[u64]| PlannerRuns {
            planner: name.into(),
            runs: s.iter().map(|&x| metrics(x)).collect(),
        };
        (
            PathBuf::from(dir),
            PerSeedRuns {
                command: "compare".into(),
                seeds: seeds.into(),
                shard: None,
                traffic: Some("e2".into()),
                builtin: None,
                planners: vec![group("werling-mpdm", runs)],
                ablation: ablation.map(|(r, s)| AblationRuns {
                    seeds: r.into(),
                    planners: vec![group("iaplan", s), group("iaplan-swept", s)],
                }),
                plot_seed: Some(0),
            },
        )
    }

    #[test]
    fn merges_of_merges_keep_every_range_and_check_every_seed() {
        let a = part("a", "0..2", &[0, 1], Some(("0..1", &[0])));
        let b = part("b", "2..4", &[3, 2], Some(("2..3", &[2])));
        let ab = merge_parts(&[b.clone(), a.clone()]).unwrap();
        assert_eq!(ab.seeds, "2..4, 0..2");
        let seeds: Vec<u64> = ab.planners[0].runs.iter().map(|m| m.seed).collect();
        assert_eq!(seeds, [0, 1, 2, 3]);
        let abl = ab.ablation.as_ref().unwrap();
        assert_eq!(abl.seeds, "2..3, 0..1");
        assert_eq!(abl.planners[1].runs.len(), 2);
        // The merge's own `seeds` list reads back as the union of its ranges.
        let c = part("c", "4", &[4], Some(("4", &[])));
        let e = merge_parts(&[(PathBuf::from("ab"), ab.clone()), c]).unwrap_err();
        assert!(
            e.to_string()
                .contains("ablation iaplan: seed 4 of 2..3, 0..1, 4 is in none"),
            "{e}"
        );
        let c = part("c", "4", &[4], Some(("4", &[4])));
        let abc = merge_parts(&[(PathBuf::from("ab"), ab), c]).unwrap();
        assert_eq!(abc.planners[0].runs.len(), 5);
        // A seed of a range in no part, and a bad range, are named.
        let short = part("d", "0..3", &[0, 1], None);
        let e = merge_parts(&[short]).unwrap_err().to_string();
        assert!(e.contains("werling-mpdm: seed 2 of 0..3"), "{e}");
        let bad = part("e", "0..x", &[0], None);
        let e = merge_parts(&[bad]).unwrap_err().to_string();
        assert!(e.contains("e: field `seeds`") && e.contains("0..x"), "{e}");
    }

    #[test]
    fn parts_on_different_builtin_scenarios_are_refused() {
        let a = part("a", "0..2", &[0, 1], None);
        let (dir, mut b) = part("b", "2..4", &[2, 3], None);
        b.builtin = Some("e2-curved".into());
        let e = merge_parts(&[a.clone(), (dir.clone(), b.clone())])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`builtin` is \"e2-curved\", but \"e2\" in a"),
            "{e}"
        );
        // Two parts on the same built-in scenario merge, and the merge keeps it.
        let (da, mut a) = a;
        a.builtin = Some("e2-curved".into());
        let ab = merge_parts(&[(da, a), (dir, b)]).unwrap();
        assert_eq!(ab.builtin.as_deref(), Some("e2-curved"));
    }
}
