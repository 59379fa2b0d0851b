//! `iaplan commonroad FILE.xml`: one planning problem of a CommonRoad file in closed loop,
//! and the files it writes into `--out`:
//!
//! * `trace.csv` — SPEC §9, world coordinates of the file (the ego's status column says
//!   `low-speed` for the low-speed mode's cycles, `low-speed-fallback` where its plan failed
//!   the check and a stop replaced it);
//! * `summary.json` — [`CommonRoadSummary`]: goal, collisions, off-road, the solution's
//!   re-simulation and the §8 metrics;
//! * `solution.xml` — the `CommonRoadSolution` (KS model, vehicle type 2, input vector);
//! * `replay.html` — the browser replay, drawn in the road's frame (station along x, offset
//!   across), which is the frame the planner sees (the player draws straight roads).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;

use crate::commonroad::closed_loop::{LoopSettings, Mode, Outcome};
use crate::commonroad::frame::Pose;
use crate::commonroad::solution::{self, ProblemSolution};
use crate::commonroad::{self as cr, ProblemRun, Scenario};
use crate::geometry::ego_centre_offset;
use crate::planner::PlanStatus;
use crate::replay::{
    self, CarPose, EgoSeries, Frame, ReplayData, ReplayLane, ReplayObstacle, ReplayPlan,
    ReplayRoad, VehicleSize,
};
use crate::sim::metrics::Metrics;
use crate::vehicle;

/// `iaplan commonroad`.
#[derive(Debug, Clone, Args)]
pub struct CommonRoadArgs {
    /// The CommonRoad scenario (2018b or 2020a XML).
    pub file: PathBuf,
    /// The planning problem's id (default: the file's only one).
    #[arg(long)]
    pub problem: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "out/commonroad")]
    pub out: PathBuf,
    /// Desired speed [m/s] (default: inside the goal's speed interval, else the speed
    /// limit, else the initial speed).
    #[arg(long)]
    pub desired_speed: Option<f64>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The solution part of the summary.
#[derive(Debug, Clone, Serialize)]
pub struct SolutionSummary {
    /// File name in the output directory.
    pub file: String,
    /// Its benchmark id.
    pub benchmark_id: String,
    /// Vehicle model and type.
    pub vehicle: String,
    /// Inputs written (one per step of the file).
    pub inputs: usize,
    /// Largest distance of the KS re-simulation from the executed trajectory \[m\].
    pub max_position_error_m: f64,
    /// Largest heading difference \[rad\].
    pub max_heading_error_rad: f64,
    /// Largest speed difference \[m/s\].
    pub max_speed_error_mps: f64,
    /// The re-simulated trajectory reaches the goal (our test of the checker's rule).
    pub goal_reached: bool,
    /// Steps at which its 4.508 m × 1.61 m rectangle overlaps an obstacle.
    pub collision_steps: usize,
    /// Steps at which it is partly off the lanelets.
    pub offroad_steps: usize,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CommonRoadSummary {
    /// The scenario's benchmark id.
    pub scenario: String,
    /// The planning problem.
    pub problem_id: u64,
    /// The file's time step \[s\].
    pub time_step_s: f64,
    /// Goal reached in its interval, no collision, never off the lanelets (the executed run
    /// and the solution's re-simulation alike).
    pub success: bool,
    /// How the executed run ended (goal, collisions, off-road, low-speed mode, fallbacks,
    /// desired speed).
    #[serde(flatten)]
    pub outcome: Outcome,
    /// The planner's frame: `straightened-frenet` (the planner's own road frame) or
    /// `local-projection` (`commonroad::frame::LocalProjection`, for roads with a bend
    /// sharper than that frame accepts).
    pub frame: String,
    /// Largest |curvature| of the frame's reference line over the stations driven \[1/m\].
    pub max_curvature: f64,
    /// The solution file.
    pub solution: SolutionSummary,
    /// SPEC §8 metrics (gaps, TTC and lane changes in the road's frame).
    pub metrics: Metrics,
}

impl CommonRoadSummary {
    /// From a run.
    pub fn new(sc: &Scenario, r: &ProblemRun, solution_file: &str) -> Self {
        let run = &r.run;
        Self {
            scenario: sc.benchmark_id.clone(),
            problem_id: run.problem_id,
            time_step_s: sc.time_step,
            success: r.success(),
            outcome: run.outcome.clone(),
            frame: r.frame.clone(),
            max_curvature: run.max_curvature,
            solution: SolutionSummary {
                file: solution_file.into(),
                benchmark_id: solution::benchmark_id(
                    &sc.benchmark_id,
                    sc.version,
                    &r.ks.vehicle,
                    1,
                ),
                vehicle: format!("KS{} (BMW 320i)", r.ks.vehicle.type_id),
                inputs: r.ks.inputs.len(),
                max_position_error_m: r.ks.max_position_error_m,
                max_heading_error_rad: r.ks.max_heading_error_rad,
                max_speed_error_mps: r.ks.max_speed_error_mps,
                goal_reached: r.ks_goal_reached,
                collision_steps: r.ks_collision_steps,
                offroad_steps: r.ks_offroad_steps,
            },
            metrics: run.metrics.clone(),
        }
    }

    /// Human-readable lines.
    pub fn text(&self) -> String {
        let opt =
            |v: Option<f64>, unit: &str| v.map_or("-".to_string(), |x| format!("{x:.2} {unit}"));
        format!(
            "{} problem {}: {}\n  frame: {}\n  goal reached: {} (step {} of {}; time to goal {})\n  collisions: {}, off-road: {:.2} s, min distance: {}, min gap in lane: {}\n  low-speed cycles: {} ({} fallbacks), emergency stops: {}, desired speed {:.2} m/s\n  plan p50 {:.2} ms, p99 {:.2} ms\n  solution {} ({}, {} inputs; re-simulation within {:.3} m, {:.4} rad of the run; goal {}, {} collision steps, {} off-road steps)\n",
            self.scenario,
            self.problem_id,
            if self.success { "success" } else { "FAILED" },
            self.frame,
            self.outcome.goal_reached,
            self.outcome.goal_step.map_or("-".into(), |k| k.to_string()),
            self.outcome.last_step,
            opt(self.outcome.time_to_goal_s, "s"),
            self.outcome.collisions,
            self.outcome.offroad_s,
            opt(self.outcome.min_distance_m, "m"),
            opt(self.metrics.min_gap_m, "m"),
            self.outcome.low_speed_cycles,
            self.outcome.low_speed_fallbacks,
            self.outcome.emergency_stops,
            self.outcome.desired_speed,
            self.metrics.plan_p50_ms,
            self.metrics.plan_p99_ms,
            self.solution.file,
            self.solution.benchmark_id,
            self.solution.inputs,
            self.solution.max_position_error_m,
            self.solution.max_heading_error_rad,
            self.solution.goal_reached,
            self.solution.collision_steps,
            self.solution.offroad_steps,
        )
    }
}

fn status_code(m: Mode) -> u8 {
    match m {
        Mode::Planner(PlanStatus::Optimal) => 0,
        Mode::Planner(PlanStatus::Approximate) | Mode::LowSpeed => 1,
        Mode::Planner(PlanStatus::Fallback) | Mode::LowSpeedFallback => 2,
    }
}

fn r2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// The replay in the road's frame.
pub fn replay_data(
    sc: &Scenario,
    r: &ProblemRun,
    params: &vehicle::VehicleParams,
) -> Result<ReplayData> {
    let net = cr::join(sc)?;
    let pp = sc
        .planning_problem(r.run.problem_id)
        .context("the run's planning problem")?;
    let (frame, _) = cr::planner_frame(sc, &net, pp)?;
    let tracks = cr::closed_loop::tracks(sc)?;
    let start = r.run.ego.first().map_or(0.0, |e| e.frame_xy[0]);
    let (road, _) = frame.planner_road(start);
    let mut vehicles = vec![VehicleSize {
        id: 0,
        length: params.length,
        width: params.width,
    }];
    vehicles.extend(tracks.iter().map(|t| VehicleSize {
        id: t.id,
        length: t.length,
        width: t.width,
    }));
    let mut frames = Vec::with_capacity(r.run.ego.len());
    let mut ego = EgoSeries::default();
    let mut x_max: f64 = 0.0;
    for e in &r.run.ego {
        let ef = frame.to_planner(Pose {
            x: e.rect.cx,
            y: e.rect.cy,
            heading: e.rect.heading,
        });
        let mut cars = vec![CarPose(
            0,
            r2(ef.x),
            r2(ef.y),
            ef.heading,
            r2(e.state[vehicle::VX]),
        )];
        for tr in &tracks {
            if let Some(q) = tr.at(e.t) {
                let f = frame.to_planner(Pose {
                    x: q[0],
                    y: q[1],
                    heading: q[2],
                });
                cars.push(CarPose(tr.id, r2(f.x), r2(f.y), f.heading, r2(q[3])));
                x_max = x_max.max(f.x);
            }
        }
        x_max = x_max.max(ef.x);
        frames.push(Frame { t: e.t, cars });
        ego.speed.push(r2(e.state[vehicle::VX]));
        ego.accel.push((e.accel * 1e3).round() / 1e3);
        ego.status.push(status_code(e.mode));
        ego.target_lane.push(e.target_lane);
    }
    let off = ego_centre_offset(params);
    let t0 = r.run.ego.first().map_or(0.0, |e| e.t);
    let mut plans = Vec::new();
    let mut last_kept = f64::NEG_INFINITY;
    for p in &r.run.plans {
        if p.t < last_kept + replay::PLAN_STRIDE_S - 1e-6 {
            continue;
        }
        last_kept = p.t;
        let frame_idx = (((p.t - t0) / 0.1).round().max(0.0) as usize).min(frames.len() - 1);
        plans.push(ReplayPlan {
            t: p.t,
            frame: frame_idx,
            dt: p.dt,
            status: status_code(p.mode),
            target_lane: p.target_lane,
            path: p
                .frame_states
                .iter()
                .map(|x| {
                    let (s, c) = x[vehicle::THETA].sin_cos();
                    [
                        r2(x[vehicle::X] + off * c),
                        r2(x[vehicle::Y] + off * s),
                        r2(x[vehicle::VX]),
                    ]
                })
                .collect(),
            obstacles: p
                .predictions
                .iter()
                .map(|o| ReplayObstacle {
                    id: o.id,
                    length: o.length,
                    width: o.width,
                    poses: o
                        .poses
                        .iter()
                        .zip(&o.cov)
                        .map(|(q, c)| {
                            let (a, b, ang) = replay::ellipse_95(*c);
                            [r2(q[0]), r2(q[1]), q[2], r2(a), r2(b), ang]
                        })
                        .collect(),
                })
                .collect(),
        });
    }
    Ok(ReplayData {
        format: replay::FORMAT,
        scenario: sc.benchmark_id.clone(),
        seed: r.run.problem_id,
        step_s: 0.1,
        desired_speed: r.run.outcome.desired_speed,
        statuses: [
            PlanStatus::Optimal.as_str(),
            PlanStatus::Approximate.as_str(),
            PlanStatus::Fallback.as_str(),
        ],
        road: ReplayRoad {
            length: x_max + 50.0,
            lanes: road
                .lanes
                .iter()
                .map(|l| ReplayLane {
                    center: l.center,
                    width: l.width,
                })
                .collect(),
            edges: Vec::new(),
        },
        vehicles,
        frames,
        ego,
        plan_stride_s: replay::PLAN_STRIDE_S,
        plans,
    })
}

/// Runs the command and writes its files; returns what to print.
///
/// # Errors
/// The file cannot be read or used (the element named), an option out of range, or an
/// output file cannot be written.
pub fn command(a: &CommonRoadArgs) -> Result<String> {
    let sc = Scenario::load(&a.file)?;
    let pp = match a.problem {
        Some(id) => sc.planning_problem(id).with_context(|| {
            format!(
                "--problem {id}: the file has planning problems {:?}",
                sc.planning_problems
                    .iter()
                    .map(|p| p.id)
                    .collect::<Vec<_>>()
            )
        })?,
        None => match sc.planning_problems.as_slice() {
            [one] => one,
            [] => bail!("{}: the file has no planning problem", a.file.display()),
            many => bail!(
                "{}: the file has {} planning problems ({:?}); choose one with --problem ID",
                a.file.display(),
                many.len(),
                many.iter().map(|p| p.id).collect::<Vec<_>>()
            ),
        },
    };
    if let Some(v) = a.desired_speed {
        if !(v.is_finite() && v > 0.0 && v <= 45.0) {
            bail!("invalid --desired-speed = {v}: must lie in (0, 45] m/s");
        }
    }
    let settings = LoopSettings {
        desired_speed: a.desired_speed,
        keep_plans: true,
        ..LoopSettings::default()
    };
    let run = cr::run_problem(&sc, pp, &settings)?;
    write_outputs(&a.out, &sc, &run, &settings.vehicle)?;
    let summary = CommonRoadSummary::new(&sc, &run, "solution.xml");
    Ok(if a.json {
        serde_json::to_string(&summary)?
    } else {
        let mut t = summary.text();
        t.push_str(&format!("  wrote {}\n", a.out.display()));
        t.trim_end().to_string()
    })
}

/// Writes trace, summary, solution and replay into `out` (each atomically).
///
/// # Errors
/// A file cannot be written.
pub fn write_outputs(
    out: &Path,
    sc: &Scenario,
    run: &ProblemRun,
    params: &vehicle::VehicleParams,
) -> Result<()> {
    let write = |name: &str, bytes: &[u8]| {
        let p = out.join(name);
        crate::io::write_atomic(&p, bytes).with_context(|| format!("writing {}", p.display()))
    };
    write("trace.csv", run.run.trace.as_str().as_bytes())?;
    let pp = sc
        .planning_problem(run.run.problem_id)
        .context("the run's planning problem")?;
    let xml = solution::solution_xml(
        &sc.benchmark_id,
        sc.version,
        &[ProblemSolution {
            problem_id: pp.id,
            initial_time_step: pp.initial.time.nominal().round() as i64,
            ks: run.ks.clone(),
        }],
    );
    write("solution.xml", xml.as_bytes())?;
    let summary = CommonRoadSummary::new(sc, run, "solution.xml");
    write(
        "summary.json",
        (serde_json::to_string_pretty(&summary)? + "\n").as_bytes(),
    )?;
    let data = replay_data(sc, run, params)?;
    let title = format!("{} problem {}", sc.benchmark_id, pp.id);
    replay::write_replay_html(&out.join("replay.html"), &data, &title)
        .with_context(|| format!("writing {}", out.join("replay.html").display()))?;
    Ok(())
}
