//! The paper's Fig. 15 experiment (E3, SPEC §7): planning time per cycle versus the number of
//! obstacles in range, over warm-started receding-horizon sequences on seeded dense two-lane
//! scenes.
//!
//! One sequence: a [`dense_two_lane`] scene with `count` cars; every cycle predicts each car
//! at constant velocity, builds the car-following reference `v_pre` for the ego's lane,
//! builds the [`IaProblem`] and solves it warm-started from the previous plan shifted by one
//! step. The ego then moves to the plan's first step (the cycle period is the planning step
//! Δt, so the shift is exact) and the traffic moves on at constant speed. Traffic that leaves
//! the window −60 … +250 m around the ego re-enters at its other end, so `count` cars stay in
//! perception range throughout. The planning time of a cycle is the time to build the
//! problem (prediction, reference, formulation) plus the solve.
//!
//! With the `ipopt` feature the same problems are also solved by IPOPT, warm-started from its
//! own previous solution, in the same run.
//!
//! The `iaplan-planner` rows time the whole planning cycle of [`Planner::plan`] on the same
//! scenes: X–T searches for the candidate lanes and the lane choice, the NLP, the solve and
//! the independent check. The planner chooses its own lanes, so the ego's path (and with it
//! the traffic) differs from the solver-only rows after the first cycle.

use std::time::Instant;

use iaplan_optim::{SqpSettings, SqpSolver, Trajectory};
use serde::Serialize;

pub use crate::planner::{planner_settings, realtime_settings};

use crate::formulation::{FormulationSettings, IaProblem, PlanRequest};
use crate::heuristic::{follow_lane, reference_idm};
use crate::planner::{PlanStatus, Planner, PlannerSettings, Scene};
use crate::predict::ObstaclePrediction;
use crate::predict::{constant_velocity, CvNoise};
use crate::scene::generate::{dense_two_lane, DenseScene};
use crate::stats::percentile;
use crate::vehicle::{self, VehicleParams};

/// Which solvers to time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchSolver {
    /// The pure-Rust SQP / Riccati interior-point solver.
    Sqp,
    /// IPOPT on the identical NLP (feature `ipopt`).
    Ipopt,
    /// The whole planning cycle ([`Planner::plan`]): heuristic, lane choice, NLP, check.
    Planner,
}

impl BenchSolver {
    /// Name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sqp => "iaplan-sqp",
            Self::Ipopt => "ipopt",
            Self::Planner => "iaplan-planner",
        }
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Obstacle counts, one table row each. Default 0, 2, 4, 6, 8, 10, 15, 20, 30 (Fig. 15).
    pub obstacles: Vec<usize>,
    /// Sequences (scene seeds) per count. Default 5.
    pub sequences: usize,
    /// Cycles per sequence. Default 40 (20 s of driving).
    pub cycles: usize,
    /// Seed of the first sequence. Default 0.
    pub seed: u64,
    /// Solvers to time. Default: ours, plus IPOPT when built with it.
    pub solvers: Vec<BenchSolver>,
    /// Formulation settings.
    pub formulation: FormulationSettings,
    /// Our solver's settings. Default: [`realtime_settings`]`(3)`.
    pub sqp: SqpSettings,
    /// The planner rows' [`PlannerSettings::deadline_ms`]. Default `None`.
    pub deadline_ms: Option<f64>,
}

impl Default for BenchConfig {
    fn default() -> Self {
        let mut solvers = vec![BenchSolver::Sqp, BenchSolver::Planner];
        if cfg!(feature = "ipopt") {
            solvers.push(BenchSolver::Ipopt);
        }
        Self {
            obstacles: vec![0, 2, 4, 6, 8, 10, 15, 20, 30],
            sequences: 5,
            cycles: 40,
            seed: 0,
            solvers,
            formulation: FormulationSettings::default(),
            sqp: realtime_settings(3),
            deadline_ms: None,
        }
    }
}

/// The most cars [`dense_two_lane`] places in the benchmark's 310 m two-lane window.
pub const MAX_CARS: usize = 60;

/// A [`BenchConfig`] the benchmark cannot run (named by the `iaplan bench` flags, which are
/// the fields' names).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BenchError {
    /// No sequences, no cycles or no obstacle counts.
    #[error("--sequences, --cycles and --obstacles must be non-empty and positive")]
    Empty,
    /// More cars than fit the window.
    #[error("--obstacles {0}: at most {MAX_CARS} cars fit the benchmark's 310 m two-lane window")]
    TooManyCars(usize),
}

impl BenchConfig {
    /// Checks what the benchmark needs: sequences, cycles and obstacle counts, and at most
    /// [`MAX_CARS`] cars.
    pub fn validate(&self) -> Result<(), BenchError> {
        if self.sequences == 0 || self.cycles == 0 || self.obstacles.is_empty() {
            return Err(BenchError::Empty);
        }
        match self.obstacles.iter().find(|&&c| c > MAX_CARS) {
            Some(&big) => Err(BenchError::TooManyCars(big)),
            None => Ok(()),
        }
    }
}

/// One row of the table: a solver at one obstacle count.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRow {
    /// Solver name.
    pub solver: String,
    /// Obstacles in range.
    pub obstacles: usize,
    /// Cycles timed.
    pub samples: usize,
    /// Median planning time \[ms\].
    pub p50_ms: f64,
    /// 95th percentile \[ms\].
    pub p95_ms: f64,
    /// 99th percentile \[ms\].
    pub p99_ms: f64,
    /// Maximum \[ms\].
    pub max_ms: f64,
    /// Mean outer iterations per cycle.
    pub mean_iterations: f64,
    /// Cycles whose status was not usable (neither converged nor approximate).
    pub failures: usize,
    /// Cycles whose plan pays for a soft-constraint violation above 1e-4 (an intrusion into
    /// an obstacle's inflated circle, the road edge, slip, rollover or jerk limits).
    pub soft_violations: usize,
    /// Cycles that ended converged, or on a full step of a converged QP that lands feasible
    /// ([`iaplan_optim::SqpSettings::stop_after_full_step`], the real-time mode; the rest hit
    /// the iteration cap or stopped early).
    pub converged: usize,
    /// Median time of the X–T searches and lane choice \[ms\] (planner rows only).
    pub heuristic_p50_ms: Option<f64>,
    /// Planner rows run with a deadline: cycles whose [`Planner::plan`] call took longer
    /// than it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_deadline: Option<usize>,
    /// Planner rows run with a deadline: cycles whose plan came from the deadline path
    /// ([`crate::planner::Plan::deadline`] set: stopped between SQP iterations, or a
    /// fallback at a stage boundary).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_plans: Option<usize>,
}

#[derive(Default)]
struct Samples {
    ms: Vec<f64>,
    heuristic_ms: Vec<f64>,
    iterations: usize,
    failures: usize,
    soft_violations: usize,
    converged: usize,
    /// With a deadline: (cycles over it, plans from the deadline path).
    deadline: Option<(usize, usize)>,
}

impl Samples {
    fn row(mut self, solver: BenchSolver, obstacles: usize) -> BenchRow {
        self.ms.sort_by(f64::total_cmp);
        let n = self.ms.len();
        BenchRow {
            solver: solver.name().to_string(),
            obstacles,
            samples: n,
            p50_ms: percentile(&self.ms, 0.5),
            p95_ms: percentile(&self.ms, 0.95),
            p99_ms: percentile(&self.ms, 0.99),
            max_ms: self.ms.last().copied().unwrap_or(f64::NAN),
            mean_iterations: self.iterations as f64 / n.max(1) as f64,
            failures: self.failures,
            soft_violations: self.soft_violations,
            converged: self.converged,
            heuristic_p50_ms: (!self.heuristic_ms.is_empty()).then(|| {
                self.heuristic_ms.sort_by(f64::total_cmp);
                percentile(&self.heuristic_ms, 0.5)
            }),
            over_deadline: self.deadline.map(|d| d.0),
            deadline_plans: self.deadline.map(|d| d.1),
        }
    }
}

/// The benchmark's result as `bench --json` prints it: the rows and what they were run with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// One per solver and obstacle count.
    pub rows: Vec<BenchRow>,
    /// Sequences per count.
    pub sequences: usize,
    /// Cycles per sequence.
    pub cycles: usize,
    /// Seed of the first sequence.
    pub seed: u64,
    /// Our solver's iteration cap.
    pub max_sqp_iterations: usize,
    /// Horizon steps.
    pub horizon_steps: usize,
    /// Planning step \[s\].
    pub dt_s: f64,
    /// The planner rows' deadline per cycle \[ms\], when one was set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_ms: Option<f64>,
}

impl BenchReport {
    /// The report of `rows` run with `cfg`.
    pub fn new(cfg: &BenchConfig, rows: Vec<BenchRow>) -> Self {
        Self {
            rows,
            sequences: cfg.sequences,
            cycles: cfg.cycles,
            seed: cfg.seed,
            max_sqp_iterations: cfg.sqp.max_iter,
            horizon_steps: cfg.formulation.n,
            dt_s: cfg.formulation.dt,
            deadline_ms: cfg.deadline_ms,
        }
    }
}

/// Runs the benchmark; `progress(done, total)` is called after every sequence.
pub fn run(cfg: &BenchConfig, progress: &mut dyn FnMut(usize, usize)) -> Vec<BenchRow> {
    let total = cfg.obstacles.len() * cfg.sequences;
    let mut done = 0;
    let mut rows = Vec::new();
    for &count in &cfg.obstacles {
        let mut per: Vec<Samples> = cfg.solvers.iter().map(|_| Samples::default()).collect();
        for seq in 0..cfg.sequences {
            run_sequence(cfg, cfg.seed + seq as u64, count, &mut per);
            if let Some(i) = cfg.solvers.iter().position(|s| *s == BenchSolver::Planner) {
                run_planner_sequence(cfg, cfg.seed + seq as u64, count, &mut per[i]);
            }
            done += 1;
            progress(done, total);
        }
        for (s, samples) in cfg.solvers.iter().zip(per) {
            rows.push(samples.row(*s, count));
        }
    }
    rows
}

fn run_sequence(cfg: &BenchConfig, seed: u64, count: usize, per: &mut [Samples]) {
    let params = VehicleParams::default();
    let fs = &cfg.formulation;
    let dt = fs.dt;
    let mut scene = dense_two_lane(seed, count);
    let desired: Vec<f64> = scene.vehicles.iter().map(|v| v.speed).collect();
    let mut ego = scene.ego;
    let mut a_prev = 0.0;
    let mut warm: Vec<Option<Trajectory>> = cfg.solvers.iter().map(|_| None).collect();
    let mut sqp: Option<SqpSolver> = None;
    let road = scene.road.clone();
    let lane = road.nearest_lane(ego[vehicle::Y]);
    for _cycle in 0..cfg.cycles {
        keep_in_window(&mut scene, ego[vehicle::X]);
        let mut plan_x1 = None;
        for (si, &solver) in cfg.solvers.iter().enumerate() {
            if solver == BenchSolver::Planner {
                continue;
            }
            let start = Instant::now();
            let (preds, v_pre) = cycle_inputs(&scene, &ego, lane, fs, &params);
            let lane_c = road.lanes[lane];
            let req = PlanRequest {
                x0: ego,
                a_prev,
                v_pre: &v_pre,
                y_target: lane_c.center,
                road: road.edges(),
                obstacles: &preds,
            };
            let Ok(problem) = IaProblem::new(&params, fs, &req) else {
                per[si].failures += 1;
                continue;
            };
            let mut traj = match warm[si].take() {
                Some(t) => problem.warm_start(&t),
                None => problem.initial_guess(),
            };
            let report = match solver {
                BenchSolver::Sqp => {
                    let dims = iaplan_optim::Ocp::dims(&problem);
                    let s = match sqp.as_mut() {
                        Some(s) => {
                            s.shift_curvature();
                            s
                        }
                        None => sqp
                            .insert(SqpSolver::new(dims, cfg.sqp.clone()).expect("valid settings")),
                    };
                    s.solve(&problem, &mut traj)
                }
                BenchSolver::Ipopt | BenchSolver::Planner => solve_ipopt(&problem, &mut traj),
            };
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let samples = &mut per[si];
            samples.ms.push(ms);
            match report {
                Ok(r) => {
                    samples.iterations += r.iterations;
                    if !r.status.is_usable() {
                        samples.failures += 1;
                    }
                    if r.max_soft_violation > 1e-4 {
                        samples.soft_violations += 1;
                    }
                    if r.status == iaplan_optim::SolveStatus::Converged || r.full_step {
                        samples.converged += 1;
                    }
                }
                Err(_) => samples.failures += 1,
            }
            if si == 0 {
                plan_x1 = Some((
                    traj.xk(1)[..vehicle::NX].to_vec(),
                    traj.uk(0)[vehicle::ACCEL],
                ));
            }
            warm[si] = Some(traj);
        }
        // Advance: the ego to the first plan's next state, traffic at constant speed.
        if let Some((x1, a0)) = plan_x1 {
            ego.copy_from_slice(&x1);
            ego[vehicle::VX] = ego[vehicle::VX].clamp(params.vx_min, params.vx_max);
            a_prev = a0;
        }
        advance_traffic(&mut scene, &desired, &ego, dt);
    }
}

/// One sequence driven by the planner: every cycle predicts the traffic at constant velocity
/// and calls [`Planner::plan`]; the ego moves to the plan's next state.
fn run_planner_sequence(cfg: &BenchConfig, seed: u64, count: usize, samples: &mut Samples) {
    run_planner_cycles(cfg, seed, count, samples, &mut |_, _, _| {});
}

/// [`run_planner_sequence`], handing each cycle's prediction time, whole-cycle time and
/// plan (when there is one) to `each`.
fn run_planner_cycles(
    cfg: &BenchConfig,
    seed: u64,
    count: usize,
    samples: &mut Samples,
    each: &mut dyn FnMut(f64, f64, Option<&crate::planner::Plan>),
) {
    let params = VehicleParams::default();
    let settings = PlannerSettings {
        formulation: cfg.formulation.clone(),
        solver: cfg.sqp.clone(),
        deadline_ms: cfg.deadline_ms,
        ..PlannerSettings::default()
    };
    if cfg.deadline_ms.is_some() {
        samples.deadline.get_or_insert((0, 0));
    }
    let Ok(mut planner) = Planner::new(params, settings) else {
        samples.failures += cfg.cycles;
        return;
    };
    let (n, dt) = (cfg.formulation.n, cfg.formulation.dt);
    let mut scene = dense_two_lane(seed, count);
    let desired: Vec<f64> = scene.vehicles.iter().map(|v| v.speed).collect();
    let mut ego = scene.ego;
    let mut a_prev = 0.0;
    for cycle in 0..cfg.cycles {
        keep_in_window(&mut scene, ego[vehicle::X]);
        let start = Instant::now();
        let preds: Vec<_> = scene
            .vehicles
            .iter()
            .map(|v| constant_velocity(v, n, dt, CvNoise::default()))
            .collect();
        let pred_ms = start.elapsed().as_secs_f64() * 1e3;
        let call = Instant::now();
        let plan = planner.plan(&Scene {
            t: cycle as f64 * dt,
            road: &scene.road,
            ego,
            a_prev,
            obstacles: &preds,
            desired_speed: scene.desired_speed,
            route_lane: None,
        });
        let call_ms = call.elapsed().as_secs_f64() * 1e3;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        samples.ms.push(ms);
        each(pred_ms, ms, plan.as_ref().ok());
        if let (Some(d), Some(limit)) = (samples.deadline.as_mut(), cfg.deadline_ms) {
            d.0 += usize::from(call_ms > limit);
            d.1 += usize::from(plan.as_ref().is_ok_and(|p| p.deadline.is_some()));
        }
        let Ok(plan) = plan else {
            samples.failures += 1;
            continue;
        };
        samples.heuristic_ms.push(plan.timings.heuristic_ms);
        if let Some(r) = plan.solver {
            samples.iterations += r.iterations;
            if r.max_soft_violation > 1e-4 {
                samples.soft_violations += 1;
            }
        }
        let full_step = plan.solver.is_some_and(|r| r.full_step);
        match plan.status {
            PlanStatus::Optimal => samples.converged += 1,
            PlanStatus::Fallback => samples.failures += 1,
            PlanStatus::Approximate if full_step => samples.converged += 1,
            PlanStatus::Approximate => {}
        }
        ego = plan.states[1];
        ego[vehicle::VX] = ego[vehicle::VX].clamp(params.vx_min, params.vx_max);
        a_prev = plan.inputs[0][vehicle::ACCEL];
        advance_traffic(&mut scene, &desired, &ego, dt);
    }
}

/// One stage's times over a profile's cycles.
#[derive(Debug, Clone, PartialEq)]
pub struct StageStat {
    /// What was timed.
    pub stage: String,
    /// Cycles in which the stage ran.
    pub samples: usize,
    /// Median \[ms\].
    pub p50_ms: f64,
    /// 99th percentile \[ms\].
    pub p99_ms: f64,
}

/// The stage times of the planner's cycles at one obstacle count.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileRow {
    /// Obstacles in range.
    pub obstacles: usize,
    /// Stages in pipeline order; SQP iterations by number.
    pub stages: Vec<StageStat>,
}

/// Samples per stage; the key orders the stages as the pipeline runs them.
#[derive(Default)]
struct StageSamples {
    stages: Vec<(usize, String, Vec<f64>)>,
}

impl StageSamples {
    fn push(&mut self, key: usize, stage: &str, ms: f64) {
        match self.stages.iter_mut().find(|s| s.0 == key) {
            Some(s) => s.2.push(ms),
            None => self.stages.push((key, stage.to_string(), vec![ms])),
        }
    }

    fn row(mut self, obstacles: usize) -> ProfileRow {
        self.stages.sort_by_key(|s| s.0);
        let stages = self
            .stages
            .into_iter()
            .map(|(_, stage, mut ms)| {
                ms.sort_by(f64::total_cmp);
                StageStat {
                    stage,
                    samples: ms.len(),
                    p50_ms: percentile(&ms, 0.5),
                    p99_ms: percentile(&ms, 0.99),
                }
            })
            .collect();
        ProfileRow { obstacles, stages }
    }
}

/// Times the stages of the planner's cycles on the benchmark's sequences (those of the
/// `iaplan-planner` rows): the constant-velocity prediction, the X–T searches with the lane
/// choice, building the NLP and its warm start, the solve (its setup, each SQP iteration split
/// into sensitivities, QP and line search, and its finish), the check (with the fallback in
/// the cycles that needed one) and the whole cycle. `progress(done, total)` is called after
/// every sequence.
pub fn profile(cfg: &BenchConfig, progress: &mut dyn FnMut(usize, usize)) -> Vec<ProfileRow> {
    let total = cfg.obstacles.len() * cfg.sequences;
    let mut done = 0;
    let mut rows = Vec::new();
    for &count in &cfg.obstacles {
        let mut st = StageSamples::default();
        for seq in 0..cfg.sequences {
            let mut samples = Samples::default();
            run_planner_cycles(
                cfg,
                cfg.seed + seq as u64,
                count,
                &mut samples,
                &mut |pred_ms, total_ms, plan| {
                    st.push(0, "prediction", pred_ms);
                    let Some(plan) = plan else { return };
                    let t = &plan.timings;
                    st.push(10, "X–T searches + lane choice", t.heuristic_ms);
                    st.push(20, "NLP build + warm start", t.formulation_ms);
                    st.push(30, "solve", t.solve_ms);
                    if let Some(r) = plan.solver {
                        let tm = &r.timings;
                        st.push(31, "  solve setup", tm.setup_s * 1e3);
                        let timed = r.iterations.min(iaplan_optim::TIMED_ITERATIONS);
                        for (i, it) in tm.iterations[..timed].iter().enumerate() {
                            st.push(
                                40 + 3 * i,
                                &format!("  SQP {} sensitivities", i + 1),
                                it.sensitivities_s * 1e3,
                            );
                            st.push(41 + 3 * i, &format!("  SQP {} QP", i + 1), it.qp_s * 1e3);
                            st.push(
                                42 + 3 * i,
                                &format!("  SQP {} line search", i + 1),
                                it.line_search_s * 1e3,
                            );
                        }
                        st.push(900, "  solve finish", tm.finish_s * 1e3);
                    }
                    if plan.fallback.is_some() {
                        st.push(911, "check + fallback", t.check_ms);
                    } else {
                        st.push(910, "check", t.check_ms);
                    }
                    st.push(1000, "whole cycle", total_ms);
                },
            );
            done += 1;
            progress(done, total);
        }
        rows.push(st.row(count));
    }
    rows
}

/// The profile as a table, one block per obstacle count.
pub fn format_profile(rows: &[ProfileRow]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    for r in rows {
        let _ = writeln!(out, "{} obstacles", r.obstacles);
        let _ = writeln!(
            out,
            "  {:<34} {:>7} {:>9} {:>9}",
            "stage", "cycles", "p50 ms", "p99 ms"
        );
        for s in &r.stages {
            let _ = writeln!(
                out,
                "  {:<34} {:>7} {:>9.4} {:>9.4}",
                s.stage, s.samples, s.p50_ms, s.p99_ms
            );
        }
    }
    out
}

/// Keeps the traffic within −60 … +250 m of the ego at `ego_x`: a car that leaves the window
/// re-enters at its other end, so the number of cars in perception range stays constant.
pub fn keep_in_window(scene: &mut DenseScene, ego_x: f64) {
    for v in &mut scene.vehicles {
        let rel = v.x - ego_x;
        if rel > 250.0 {
            v.x -= 310.0;
        } else if rel < -60.0 {
            v.x += 310.0;
        }
    }
}

/// Moves the traffic on by `dt`: each car drives at its own speed, but not faster than the
/// vehicle ahead of it in its lane (the ego included) when that one is within 50 m — the
/// following mode of SPEC §7, reduced to speed matching. Without it, cars behind a braking ego
/// would drive into it and make the scenes infeasible for any planner.
pub fn advance_traffic(scene: &mut DenseScene, desired: &[f64], ego: &vehicle::State, dt: f64) {
    let n = scene.vehicles.len();
    let mut speeds = Vec::with_capacity(n);
    for (i, v) in scene.vehicles.iter().enumerate() {
        let mut speed = desired[i];
        let same_lane = |y: f64| (y - v.y).abs() < 1.0;
        let ahead = scene
            .vehicles
            .iter()
            .filter(|o| same_lane(o.y) && o.x > v.x)
            .map(|o| (o.x - v.x, o.speed))
            .chain(
                (same_lane(ego[vehicle::Y]) && ego[vehicle::X] > v.x)
                    .then(|| (ego[vehicle::X] - v.x, ego[vehicle::VX])),
            )
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((gap, vl)) = ahead {
            if gap < 50.0 {
                speed = speed.min(vl);
            }
        }
        speeds.push(speed);
    }
    for (v, s) in scene.vehicles.iter_mut().zip(speeds) {
        v.speed = s;
        v.x += s * dt;
    }
}

/// The inputs of one planning cycle on a [`DenseScene`]: constant-velocity predictions of
/// every car (a car behind the ego in its lane capped at the ego's reference speed) and the
/// car-following reference speed in lane `lane`.
pub fn cycle_inputs(
    scene: &DenseScene,
    ego: &vehicle::State,
    lane: usize,
    fs: &FormulationSettings,
    params: &VehicleParams,
) -> (Vec<ObstaclePrediction>, Vec<f64>) {
    let (n, dt) = (fs.n, fs.dt);
    let preds: Vec<_> = scene
        .vehicles
        .iter()
        .map(|v| constant_velocity(v, n, dt, CvNoise::default()))
        .collect();
    let lane_c = scene.road.lanes[lane];
    // the ego's front bumper relative to its CG (rectangle centre midway between the axles)
    let front = params.length / 2.0 + 0.5 * (params.l1 - params.l2);
    let v_pre = follow_lane(
        ego[vehicle::X],
        front,
        ego[vehicle::VX],
        scene.desired_speed,
        lane_c.center,
        lane_c.width,
        &preds,
        n,
        dt,
        params.a_min,
        &reference_idm(params.a_max),
    );
    // Traffic follows whatever leads it in its lane, the ego included (SPEC §7): a car behind
    // the ego in its lane is predicted to drive no faster than the ego's reference speed, so
    // that it does not drive into the ego.
    let mut preds = preds;
    for (p, v) in preds.iter_mut().zip(&scene.vehicles) {
        let same_lane = (v.y - ego[vehicle::Y]).abs() < 0.5 * lane_c.width;
        if same_lane && v.x < ego[vehicle::X] {
            let mut x = v.x;
            for k in 1..=n {
                x += dt * v.speed.min(v_pre[k - 1]);
                p.poses[k][0] = x;
            }
        }
    }
    (preds, v_pre)
}

#[cfg(feature = "ipopt")]
fn solve_ipopt(
    p: &IaProblem,
    traj: &mut Trajectory,
) -> Result<iaplan_optim::SolveReport, iaplan_optim::OptimError> {
    iaplan_optim::ipopt::solve(p, traj, &iaplan_optim::ipopt::IpoptSettings::default())
}

#[cfg(not(feature = "ipopt"))]
fn solve_ipopt(
    _p: &IaProblem,
    _traj: &mut Trajectory,
) -> Result<iaplan_optim::SolveReport, iaplan_optim::OptimError> {
    Err(iaplan_optim::OptimError::Reference(
        "built without the `ipopt` feature".into(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_run_times_every_cycle_and_plans_usably() {
        let cfg = BenchConfig {
            obstacles: vec![0, 6],
            sequences: 2,
            cycles: 6,
            solvers: vec![BenchSolver::Sqp],
            ..BenchConfig::default()
        };
        let mut calls = 0;
        let rows = run(&cfg, &mut |_, _| calls += 1);
        assert_eq!(calls, 4);
        assert_eq!(rows.len(), 2);
        for r in &rows {
            assert_eq!(r.samples, 12);
            assert_eq!(r.failures, 0, "{r:?}");
            assert!(r.p50_ms <= r.p95_ms && r.p95_ms <= r.p99_ms && r.p99_ms <= r.max_ms);
        }
    }

    #[test]
    fn the_profile_times_every_stage_of_every_cycle() {
        let cfg = BenchConfig {
            obstacles: vec![6],
            sequences: 1,
            cycles: 5,
            ..BenchConfig::default()
        };
        let rows = profile(&cfg, &mut |_, _| {});
        assert_eq!(rows.len(), 1);
        let stage = |name: &str| rows[0].stages.iter().find(|s| s.stage == name);
        for name in [
            "prediction",
            "X–T searches + lane choice",
            "NLP build + warm start",
            "solve",
            "  SQP 1 sensitivities",
            "  SQP 1 QP",
            "  SQP 1 line search",
            "whole cycle",
        ] {
            let s = stage(name).unwrap_or_else(|| panic!("no stage {name}: {rows:?}"));
            assert!(s.p50_ms >= 0.0 && s.p50_ms <= s.p99_ms, "{s:?}");
        }
        assert_eq!(stage("whole cycle").unwrap().samples, 5);
        let text = format_profile(&rows);
        assert!(
            text.starts_with("6 obstacles") && text.contains("SQP 1 QP"),
            "{text}"
        );
    }
}
