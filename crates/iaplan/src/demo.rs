//! The README's main job (`iaplan demo`): the paper's S1 answered through the planning
//! service's own code path, with the plan and its pictures written to an output folder, and
//! one seed of the paper's E2 dense traffic in closed loop with its trace and metrics.

use std::path::{Path, PathBuf};

use crate::planner::{Plan, PlannerSettings};
use crate::scene::scenarios::{s1, Snapshot};
use crate::service::{predict, Request, Response, Service};
use crate::vehicle::{self, VehicleParams};

/// What the S1 demo found and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct S1Report {
    /// The service's answer.
    pub response: Response,
    /// The plan behind it.
    pub plan: Plan,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Why the demo stopped.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The planning service could not be set up (a bug: the defaults are valid).
    #[error("setting up the planning service: {0}")]
    Service(#[from] crate::service::ServiceError),
    /// The service refused S1 (a bug: S1 is valid).
    #[error("planning S1: {0}")]
    Plan(#[from] crate::service::RequestError),
    /// The closed-loop run failed.
    #[error("running E2: {0}")]
    Sim(#[from] crate::sim::run::SimError),
    /// An output could not be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("drawing the figures: {0}")]
    Plot(#[from] crate::plot::PlotError),
}

fn write(path: PathBuf, bytes: &[u8], files: &mut Vec<PathBuf>) -> Result<(), DemoError> {
    crate::io::write_atomic(&path, bytes).map_err(|source| DemoError::Write {
        path: path.clone(),
        source,
    })?;
    files.push(path);
    Ok(())
}

/// Plans S1 once and writes `s1_request.json`, `s1_response.json` and the figures into `out`.
pub fn run_s1(out: &Path) -> Result<S1Report, DemoError> {
    let params = VehicleParams::default();
    let snap = s1(&params);
    let request = Request::from_snapshot(&snap, &params);
    let settings = PlannerSettings::default();
    let mut service = Service::new(params, settings.clone())?;
    let (response, plan) = service.handle_with_plan(&request)?;
    let mut files = Vec::new();
    write(out.join("s1_request.json"), &pretty(&request), &mut files)?;
    write(out.join("s1_response.json"), &pretty(&response), &mut files)?;
    let fig = figure(&snap, &plan, &params, &settings);
    files.extend(crate::plot::write_plan_figures(out, &fig)?);
    Ok(S1Report {
        response,
        plan,
        files,
    })
}

/// What the E2 part of the demo found and wrote.
#[derive(Debug, Clone)]
pub struct E2Report {
    /// The run's metrics.
    pub metrics: crate::sim::metrics::Metrics,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The run itself (for the replay).
    pub result: crate::sim::run::RunResult,
    /// The scenario run.
    pub scenario: crate::sim::scenario::Scenario,
}

/// Runs E2 with `seed` in closed loop and writes `e2_trace.csv`, `e2_summary.json` and
/// `e2_scenario.toml` and the browser replay `e2_replay.html` into `out`; `progress(t)` every simulated second.
pub fn run_e2(out: &Path, seed: u64, progress: &mut dyn FnMut(f64)) -> Result<E2Report, DemoError> {
    let scenario = crate::sim::scenario::Scenario::e2(seed);
    let opts = crate::sim::run::RunOptions {
        keep_plans: true,
        ..Default::default()
    };
    let result = crate::sim::run::run(&scenario, &opts, progress)?;
    let mut files = Vec::new();
    if let Some(tr) = &result.trace {
        write(out.join("e2_trace.csv"), tr.as_str().as_bytes(), &mut files)?;
    }
    write(
        out.join("e2_summary.json"),
        &pretty(&result.metrics),
        &mut files,
    )?;
    write(
        out.join("e2_scenario.toml"),
        scenario.to_toml().as_bytes(),
        &mut files,
    )?;
    let data = crate::replay::replay_data(&scenario, &result, &opts.vehicle);
    let html = crate::replay::replay_html(&data, &format!("E2, seed {seed}: IA planner"));
    write(out.join("e2_replay.html"), html.as_bytes(), &mut files)?;
    Ok(E2Report {
        metrics: result.metrics.clone(),
        files,
        result,
        scenario,
    })
}

/// What `iaplan demo` reports: the S1 plan's outcome, the E2 run's metrics and the files.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoSummary {
    /// The S1 plan.
    pub s1: S1Summary,
    /// The E2 run's metrics.
    pub e2: crate::sim::metrics::Metrics,
    /// Every file written.
    pub files: Vec<String>,
    /// The E2 seed.
    #[serde(skip)]
    pub seed: u64,
}

/// The S1 plan's outcome.
#[derive(Debug, Clone, serde::Serialize)]
pub struct S1Summary {
    /// Its status.
    pub status: &'static str,
    /// Its target lane (0 = right).
    pub target_lane: usize,
    /// The ego's rectangle centre y at the horizon's end \[m\].
    pub y_end_m: f64,
    /// Its speed there \[m/s\].
    pub speed_end_mps: f64,
    /// The smallest gap to any car along the plan \[m\].
    pub min_gap_m: f64,
    /// Planning time \[ms\].
    pub plan_ms: f64,
}

impl DemoSummary {
    /// The summary of the S1 and E2 (`seed`) parts.
    pub fn new(s1: &S1Report, e2: &E2Report, seed: u64) -> Self {
        let plan = &s1.plan;
        let last = plan.states.last().copied().unwrap_or_default();
        let centre = crate::geometry::Rect::ego(&VehicleParams::default(), &last);
        Self {
            s1: S1Summary {
                status: plan.status.as_str(),
                target_lane: plan.target_lane,
                y_end_m: centre.cy,
                speed_end_mps: last[vehicle::VX],
                min_gap_m: plan.check.min_gap,
                plan_ms: plan.timings.total_ms,
            },
            e2: e2.metrics.clone(),
            files: s1
                .files
                .iter()
                .chain(&e2.files)
                .map(|f| f.display().to_string())
                .collect(),
            seed,
        }
    }

    /// The text `iaplan demo` prints.
    pub fn text(&self) -> String {
        let (p, m) = (&self.s1, &self.e2);
        let mut s =
            String::from("S1 (merge right between car1 and car2 for the exit), one plan:\n");
        s.push_str(&format!(
            "  status {}, target lane {} (0 = right), planned in {:.2} ms\n",
            p.status, p.target_lane, p.plan_ms
        ));
        s.push_str(&format!(
            "  at t = 10 s: y = {:.2} m, speed {:.2} m/s; smallest gap to any car {:.2} m\n",
            p.y_end_m, p.speed_end_mps, p.min_gap_m
        ));
        s.push_str(&format!(
            "E2 (3000 m, 40 cars, seed {}), closed loop:\n",
            self.seed
        ));
        s.push_str(&format!(
            "  reached x = 3000 m in {} s at {:.1} m/s mean; {} lane changes; {} collisions; plan p50 {:.2} ms, p99 {:.2} ms\n",
            m.travel_time_s.map_or("-".to_string(), |t| format!("{t:.1}")),
            m.mean_speed,
            m.lane_changes,
            m.collisions,
            m.plan_p50_ms,
            m.plan_p99_ms
        ));
        s.push_str("  wrote:\n");
        for f in &self.files {
            s.push_str(&format!("    {f}\n"));
        }
        s
    }
}

fn pretty<T: serde::Serialize>(v: &T) -> Vec<u8> {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
    s.push('\n');
    s.into_bytes()
}

/// The data of the Fig. 9–11 pictures for a plan made on a snapshot.
pub fn figure(
    snap: &Snapshot,
    plan: &Plan,
    params: &VehicleParams,
    settings: &PlannerSettings,
) -> crate::plot::PlanFigure {
    use crate::plot::{PlanFigure, VehicleTrack};
    let fs = &settings.formulation;
    let preds = predict(&snap.vehicles, fs.n, fs.dt);
    let edges = snap.road.edges();
    let ego_poses = plan
        .states
        .iter()
        .map(|x| {
            let r = crate::geometry::Rect::ego(params, x);
            [r.cx, r.cy, r.heading]
        })
        .collect();
    PlanFigure {
        title: snap.description.to_string(),
        dt: plan.dt,
        lane_centres: snap.road.lanes.iter().map(|l| l.center).collect(),
        road_y: (edges.y_min, edges.y_max),
        ego: VehicleTrack {
            id: 0,
            label: "ego".into(),
            length: params.length,
            width: params.width,
            poses: ego_poses,
        },
        ego_speed: plan.states.iter().map(|x| x[vehicle::VX]).collect(),
        ego_accel: plan.accelerations(),
        accel_limits: (params.a_min, params.a_max),
        obstacles: preds
            .iter()
            .map(|o| VehicleTrack {
                id: o.id,
                label: format!("car{}", o.id),
                length: o.length,
                width: o.width,
                poses: o.poses.clone(),
            })
            .collect(),
    }
}
