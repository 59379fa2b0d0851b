//! The reports the command line prints and writes, assembled from the engine's results:
//! which planner drives a run ([`PlannerKind`]), the planners on identical seeds
//! ([`compare`]), the E2 batch and single-run summaries ([`runs`]) and the benchmark's table
//! ([`bench`]). This is the layer that writes files, so the figures are drawn from here.

pub mod bench;
pub mod commonroad;
pub mod compare;
pub mod merge;
pub mod runs;
pub mod sumo;

use crate::plot::{RunFigure, RunSeries};
use crate::scene::Road;

use std::path::{Path, PathBuf};

use crate::baseline::{BaselinePlanner, BaselineSettings};
use crate::formulation::CollisionMode;
use crate::planner::{MotionPlanner, Planner};
use crate::plot::PlotError;
use crate::sim::batch::{SeedRangeError, ShardError};
use crate::sim::run::{RunOptions, SimError};
use crate::sim::scenario::ScenarioError;

/// The planners the closed loop can drive (SPEC §12: `ia`, `baseline`, `ia-swept`,
/// `external:CMD`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum PlannerKind {
    /// The IA planner (instantaneous collision rows), as configured in the options.
    Ia,
    /// The IA planner with swept space–time collision rows (4·m·n² instead of 4·m·n): the
    /// ablation of the paper's contribution.
    IaSwept,
    /// Werling et al.'s Frenet planner under MPDM, the paper's baseline.
    Baseline,
    /// A planner in another process speaking SPEC §10 ([`crate::sim::external`]): the
    /// command line, run with `sh -c` once per run.
    External(String),
}

impl PlannerKind {
    /// Name used in reports.
    pub fn name(&self) -> String {
        match self {
            Self::Ia => "iaplan".into(),
            Self::IaSwept => "iaplan-swept".into(),
            Self::Baseline => "werling-mpdm".into(),
            Self::External(cmd) => format!("external:{cmd}"),
        }
    }

    /// Parses one name of `--planner` / `--planners`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        match t {
            "ia" | "iaplan" => Ok(Self::Ia),
            "ia-swept" | "iaplan-swept" => Ok(Self::IaSwept),
            "baseline" | "werling-mpdm" => Ok(Self::Baseline),
            _ => match t.strip_prefix("external:") {
                Some(cmd) if !cmd.trim().is_empty() => Ok(Self::External(cmd.trim().to_string())),
                Some(_) => Err(format!(
                    "invalid planner {text:?}: external: needs a command (external:CMD)"
                )),
                None => Err(format!(
                    "invalid planner {text:?}: expected ia, baseline, ia-swept or external:CMD"
                )),
            },
        }
    }

    /// Parses a comma-separated `--planners` list. A command containing commas is not
    /// supported there (give it to `--planner`, or wrap it in a script).
    pub fn parse_list(text: &str) -> Result<Vec<Self>, String> {
        let v: Vec<Self> = text
            .split(',')
            .filter(|s| !s.trim().is_empty())
            .map(Self::parse)
            .collect::<Result<_, _>>()?;
        if v.is_empty() {
            return Err(format!("invalid --planners {text:?}: no planner named"));
        }
        Ok(v)
    }

    /// A fresh planner of this kind.
    pub fn planner(&self, opts: &RunOptions) -> Result<Box<dyn MotionPlanner>, SimError> {
        Ok(match self {
            Self::Ia => Box::new(
                Planner::new(opts.vehicle, opts.planner.clone()).map_err(SimError::Planner)?,
            ),
            Self::IaSwept => {
                let mut s = opts.planner.clone();
                s.formulation.collision_mode = CollisionMode::Swept;
                Box::new(Planner::new(opts.vehicle, s).map_err(SimError::Planner)?)
            }
            Self::Baseline => Box::new(
                BaselinePlanner::new(opts.vehicle, BaselineSettings::default())
                    .map_err(SimError::Planner)?,
            ),
            Self::External(cmd) => Box::new(
                crate::sim::external::ExternalPlanner::start(
                    opts.vehicle,
                    crate::sim::external::ExternalSettings::new(cmd.clone()),
                )
                .map_err(SimError::Planner)?,
            ),
        })
    }
}

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A run failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A seed range is malformed.
    #[error(transparent)]
    Seeds(#[from] SeedRangeError),
    /// A shard is malformed or empty.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// Shards could not be merged.
    #[error(transparent)]
    Merge(#[from] merge::MergeError),
    /// A scenario could not be written.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// JSON could not be written.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A file could not be written.
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Writes `bytes` to `path` atomically ([`crate::io::write_atomic`]), naming the file in the
/// error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    crate::io::write_atomic(path, bytes).map_err(|source| ReportError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Fig. 13/14's data for `runs` on `road`: its lane centres and edges.
pub fn run_figure(title: String, road: &Road, runs: Vec<RunSeries>) -> RunFigure {
    let edges = road.edges();
    RunFigure {
        title,
        lane_centres: road.lanes.iter().map(|l| l.center).collect(),
        road_y: (edges.y_min, edges.y_max),
        runs,
        shape: None,
    }
}

/// Fig. 13/14's data for `runs` (world rectangle centres in `x`, `y`) on `scenario`'s road:
/// [`run_figure`] on the straight road along +x; on a road along a reference line or with
/// lanes that begin or end (SPEC §14) the runs in road coordinates (station, offset) and the
/// road's [`crate::plot::RoadShape`], so that the figures draw the road's markings and
/// `road_world`.
///
/// # Errors
/// The scenario's road is invalid (named `road.…`).
pub fn run_figure_on(
    title: String,
    scenario: &crate::sim::scenario::Scenario,
    mut runs: Vec<RunSeries>,
) -> Result<RunFigure, ReportError> {
    let fig_road = scenario.road();
    if scenario.road.is_plain() {
        return Ok(run_figure(title, &fig_road, runs));
    }
    let (road, _) = scenario.road.geometry()?;
    let mut paths = Vec::with_capacity(runs.len());
    for r in &mut runs {
        paths.push(r.x.iter().zip(&r.y).map(|(&x, &y)| [x, y]).collect());
        let (s, d) = crate::plot::road::to_road_frame(&road, &r.x, &r.y);
        r.x = s;
        r.y = d;
    }
    let shape = crate::plot::RoadShape::of(&road, scenario.road.length, paths);
    // The lanes' offsets; the outer edges where any lane exists.
    let mut fig = run_figure(title, &fig_road, runs);
    let (lo, hi) = shape
        .frenet
        .iter()
        .filter(|m| m.kind == crate::plot::road::MarkingKind::Edge)
        .flat_map(|m| m.points.iter().map(|p| p[1]))
        .fold((fig.road_y.0, fig.road_y.1), |(a, b), d| {
            (a.min(d), b.max(d))
        });
    fig.road_y = (lo, hi);
    fig.shape = Some(shape);
    Ok(fig)
}

/// Fig. 13/14 of traces given as `(label, trace.csv text)`, on the paper's two-lane road,
/// into `out`.
pub fn write_trace_figures(
    out: &Path,
    title: &str,
    traces: &[(String, String)],
) -> Result<Vec<PathBuf>, ReportError> {
    let runs = traces
        .iter()
        .map(|(label, text)| crate::plot::run_series_from_trace(label, text))
        .collect::<Result<Vec<_>, _>>()?;
    let fig = run_figure(title.to_string(), &Road::two_lane(), runs);
    Ok(crate::plot::write_run_figures(out, &fig)?)
}

/// [`write_trace_figures`] on `scenario`'s road ([`run_figure_on`]: a road along a reference
/// line is drawn with its markings, in road coordinates and in the world); `None` is the
/// paper's two-lane road.
pub fn write_trace_figures_on(
    out: &Path,
    title: &str,
    traces: &[(String, String)],
    scenario: Option<&crate::sim::scenario::Scenario>,
) -> Result<Vec<PathBuf>, ReportError> {
    let Some(scenario) = scenario else {
        return write_trace_figures(out, title, traces);
    };
    let runs = traces
        .iter()
        .map(|(label, text)| crate::plot::run_series_from_trace(label, text))
        .collect::<Result<Vec<_>, _>>()?;
    let fig = run_figure_on(title.to_string(), scenario, runs)?;
    Ok(crate::plot::write_run_figures(out, &fig)?)
}

/// Fig. 15 of a `bench --json` object, into `out`.
pub fn write_bench_figure(
    out: &Path,
    bench: &serde_json::Value,
) -> Result<Vec<PathBuf>, ReportError> {
    let series = crate::plot::bench_series_from_json(bench)?;
    Ok(crate::plot::write_bench_figure(out, "Fig. 15", &series)?)
}
