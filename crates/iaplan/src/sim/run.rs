//! One closed-loop run (SPEC §5): every simulation step the traffic moves, every planning
//! period the ego perceives the cars in range, predicts them and plans, and every control step
//! the tracking controller follows the latest plan on the plant.
//!
//! ```text
//! each step (0.1 s):   [plan?]  perception (300 m ahead, 100 m behind) -> prediction (GP)
//!                               -> Planner::plan (warm-started)                 every replan period
//!                      control  Tracker::command -> Plant::step                  every control step (10 ms)
//!                      traffic  IDM (+ MOBIL), with the ego as a leader at the step's start
//!                      record   trace rows, metrics on the true states
//! ```
//!
//! Perception is exact (the true rectangles of the cars in range) unless the scenario's
//! `[faults]` say otherwise ([`crate::sim::faults`]: perception noise, dropouts, phantoms,
//! late plans, skipped cycles, a cut-in, a braking leader, low friction); the ego's state
//! estimate is its true state. Collisions and off-road time are judged at every control step,
//! against the cars moved along their traffic step. The run ends at the scenario's duration
//! or when the ego passes `end_x`. On a road with a reference line, lanes that end or a route
//! (SPEC §14) the traffic, perception, faults and metrics work along the road and the planner
//! in the world: [`crate::sim::on_road`].

use crate::geometry::{ego_centre_offset, Rect};
use crate::planner::{MotionPlanner, Plan, PlanError, PlanStatus, Planner, PlannerSettings, Scene};
use crate::predict::{constant_velocity, CvNoise, GpParams, GpParamsError, Predictor};
use crate::sim::faults::{car_between, Faults};
use crate::sim::metrics::{Metrics, MetricsRecorder};
use crate::sim::on_road::{InRoadFrame, OnRoad};
use crate::sim::plant::{Plant, PlantError, PlantSettings, TyreModel};
use crate::sim::scenario::{Scenario, ScenarioError, TyreSpec};
use crate::sim::trace::{Row, Trace};
use crate::sim::traffic::{EgoBody, Traffic};
use crate::tracking::{Reference, Tracker, TrackerError, TrackerSettings};
use crate::vehicle::{self, State, VehicleParams};

/// What to run with.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The planner's settings.
    pub planner: PlannerSettings,
    /// The vehicle (planner and plant).
    pub vehicle: VehicleParams,
    /// How traffic is predicted.
    pub prediction: Prediction,
    /// The tracking controller's settings.
    pub tracking: TrackerSettings,
    /// Keep the trace.
    pub trace: bool,
    /// Keep every plan (for replays and diagnosis).
    pub keep_plans: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            planner: PlannerSettings::default(),
            vehicle: VehicleParams::default(),
            prediction: Prediction::default(),
            tracking: TrackerSettings::default(),
            trace: true,
            keep_plans: false,
        }
    }
}

/// How the ego predicts the traffic it perceives.
#[derive(Debug, Clone, PartialEq)]
pub enum Prediction {
    /// A Gaussian process over each car's observed history (the default, SPEC §5).
    GaussianProcess(GpParams),
    /// Constant velocity with growing uncertainty.
    ConstantVelocity(CvNoise),
}

impl Default for Prediction {
    fn default() -> Self {
        Self::GaussianProcess(GpParams::default())
    }
}

/// The ego at one simulation step (for plots and checks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoSample {
    /// Time \[s\].
    pub t: f64,
    /// CG state.
    pub state: State,
    /// Commanded acceleration \[m/s²\].
    pub accel: f64,
    /// The latest plan's target lane.
    pub target_lane: usize,
    /// The latest plan's status.
    pub status: PlanStatus,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub metrics: Metrics,
    /// The trace, when kept.
    pub trace: Option<Trace>,
    /// The ego at every step.
    pub ego: Vec<EgoSample>,
    /// The first plan of the run (for pictures).
    pub first_plan: Option<Plan>,
    /// Every plan, when [`RunOptions::keep_plans`] is set.
    pub plans: Vec<Plan>,
    /// Every fallback: when, what and why.
    pub fallbacks: Vec<(f64, crate::planner::FallbackInfo)>,
}

/// Why a run could not be done.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The planner refused its input (a bug, or settings out of range).
    #[error("planning at t = {t} s: {source}")]
    Plan {
        /// When.
        t: f64,
        /// Why.
        source: PlanError,
    },
    /// The planner refused its settings or the vehicle.
    #[error("setting up the planner: {0}")]
    Planner(#[source] PlanError),
    /// The plant refused its settings.
    #[error("setting up the plant: {0}")]
    Plant(#[from] PlantError),
    /// The tracking controller refused its settings.
    #[error("setting up the tracker: {0}")]
    Tracker(#[from] TrackerError),
    /// The predictor refused its settings.
    #[error("setting up the prediction: {0}")]
    Prediction(#[from] GpParamsError),
    /// The worker threads could not be started.
    #[error("setting up the thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
}

/// The ego's CG state for the scenario's rectangle-centre start.
pub fn initial_state(s: &Scenario, p: &VehicleParams) -> State {
    let off = ego_centre_offset(p);
    let (sn, cs) = s.ego.heading.sin_cos();
    let mut x = [0.0; vehicle::NX];
    x[vehicle::X] = s.ego.x - off * cs;
    x[vehicle::Y] = s.ego.y - off * sn;
    x[vehicle::THETA] = s.ego.heading;
    x[vehicle::VX] = s.ego.speed;
    x
}

/// Runs the scenario; `progress(t)` is called every simulated second.
pub fn run(
    s: &Scenario,
    opts: &RunOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<RunResult, SimError> {
    let mut planner = ia_planner(&with_latency(s, opts))?;
    run_with(s, opts, planner.as_mut(), progress)
}

/// `opts` with the IA planner told the scenario's latency fault's shortest delay as
/// [`PlannerSettings::latency_s`], unless a latency is already set: a car knows its
/// pipeline's latency bounds, not each plan's delay. The shortest, so that no plan is applied
/// before its own start time (before it the tracker holds no feed-forward at all).
pub fn with_latency(s: &Scenario, opts: &RunOptions) -> RunOptions {
    let mut o = opts.clone();
    if let (Some(l), true) = (s.faults.latency, o.planner.latency_s == 0.0) {
        o.planner.latency_s = l.min_s;
    }
    o
}

/// The IA planner as `opts.planner` configures it (the planner of [`run`]).
pub fn ia_planner(opts: &RunOptions) -> Result<Box<dyn MotionPlanner>, SimError> {
    let planner = Planner::new(opts.vehicle, opts.planner.clone()).map_err(SimError::Planner)?;
    Ok(Box::new(planner))
}

/// [`run`] with a given planner (`opts.planner` is then unused, except for the horizon `n`
/// and step `dt` of the predictions, which must match the planner's).
pub fn run_with(
    s: &Scenario,
    opts: &RunOptions,
    planner: &mut dyn MotionPlanner,
    progress: &mut dyn FnMut(f64),
) -> Result<RunResult, SimError> {
    s.validate()?;
    let p = opts.vehicle;
    let road = s.road();
    // A road with a reference line, lane ends or a route (SPEC §14): `crate::sim::on_road`.
    let on_road = OnRoad::of(s).map_err(SimError::Planner)?;
    let mut framed;
    let planner: &mut dyn MotionPlanner = match &on_road {
        None => planner,
        Some(o) => {
            framed = InRoadFrame::new(planner, o.road().clone(), p, &opts.planner)
                .and_then(|f| f.with_route(o.route()))
                .map_err(SimError::Planner)?;
            &mut framed
        }
    };
    let mut ego_s: Option<f64> = None;
    let tyre = match (s.faults.mu(), s.sim.tyre) {
        (Some(mu), _) => TyreModel::Fiala { mu },
        (None, TyreSpec::Linear) => TyreModel::Linear,
        (None, TyreSpec::Fiala) => TyreModel::Fiala { mu: s.sim.mu },
    };
    let mut faults = Faults::new(&s.faults, s.seed);
    let mut before_step: Vec<crate::sim::traffic::Car> = Vec::new();
    let mut between: Vec<crate::sim::traffic::Car> = Vec::new();
    let plant = Plant::new(
        p,
        PlantSettings {
            tyre,
            step_s: s.sim.control_step_s,
            ..PlantSettings::default()
        },
    )?;
    let mut tracker = Tracker::new(&p, opts.tracking)?;
    let mut gp = match &opts.prediction {
        Prediction::GaussianProcess(g) => Some(Predictor::new(*g)?),
        Prediction::ConstantVelocity(_) => None,
    };
    let mut traffic = Traffic::new(s);
    let mut metrics = MetricsRecorder::default();
    let mut trace = opts.trace.then(Trace::new);
    let (n, dt_plan) = (opts.planner.formulation.n, opts.planner.formulation.dt);

    let step = s.sim.step_s;
    let substeps = (step / s.sim.control_step_s).round() as usize;
    let h = step / substeps as f64;
    let replan_every = (s.sim.replan_period_s / step).round() as usize;
    let total_steps = (s.duration_s / step).round() as usize;

    let mut x = initial_state(s, &p);
    let mut a_cmd = 0.0;
    let mut plan: Option<Plan> = None;
    let mut first_plan = None;
    let mut fallbacks = Vec::new();
    let mut plans = Vec::new();
    let mut ego_log = Vec::with_capacity(total_steps + 1);
    let mut next_progress = 1.0;
    let mut led = Vec::new();
    for i in 0..=total_steps {
        let t = i as f64 * step;
        let rect = Rect::ego(&p, &x);
        let road_rect = on_road.as_ref().map(|o| o.rect_on_road(&rect, ego_s));
        ego_s = road_rect.map(|r| r.cx);
        // The ego as traffic, perception and the metrics along the road see it: its rectangle
        // in road coordinates and its station rate (the world rectangle and speed on the plain
        // road).
        let ego_body = match (&on_road, road_rect) {
            (Some(o), Some(r)) => EgoBody {
                rect: r,
                speed: o.station_rate(&x, &r),
            },
            _ => EgoBody {
                rect,
                speed: x[vehicle::VX],
            },
        };
        // Always a plan at step 0, even for a run shorter than half a step (total_steps = 0).
        if i % replan_every == 0
            && (i < total_steps || i == 0)
            && !faults.skip_cycle(plan.is_none())
        {
            let mut observed = traffic.observe(
                ego_body.rect.cx,
                s.sim.perception_ahead_m,
                s.sim.perception_behind_m,
            );
            faults.perceive(t, &ego_body.rect, ego_body.speed, &road, &mut observed);
            let preds: Vec<_> = match (&opts.prediction, gp.as_mut()) {
                (_, Some(gp)) => {
                    gp.observe(t, &observed);
                    gp.predict(n, dt_plan)
                }
                (Prediction::ConstantVelocity(noise), None) => observed
                    .iter()
                    .map(|v| constant_velocity(v, n, dt_plan, *noise))
                    .collect(),
                (Prediction::GaussianProcess(_), None) => unreachable!("set up above"),
            };
            let (preds, observed) = match &on_road {
                None => (preds, observed),
                Some(o) => (
                    o.predictions_to_world(&preds),
                    o.observed_to_world(&observed),
                ),
            };
            planner.observe(t, &observed);
            let new = planner
                .plan(&Scene {
                    t,
                    road: &road,
                    ego: x,
                    a_prev: a_cmd,
                    obstacles: &preds,
                    desired_speed: s.desired_speed,
                    route_lane: s.route_lane,
                })
                .map_err(|source| SimError::Plan { t, source })?;
            let failed = new.solver.is_some_and(|r| !r.status.is_usable());
            metrics.plan(
                new.timings.total_ms,
                new.target_lane,
                new.status == PlanStatus::Fallback,
                failed,
            );
            if let Some(f) = &new.fallback {
                fallbacks.push((t, f.clone()));
            }
            if first_plan.is_none() {
                first_plan = Some(new.clone());
            }
            if opts.keep_plans {
                plans.push(new.clone());
            }
            match faults.delay(t, plan.is_none()) {
                Some(at) => faults.hold(at, new),
                None => plan = Some(new),
            }
        }
        if let Some(late) = faults.due(t) {
            plan = Some(late);
        }
        let current = plan.as_ref().expect("planned at step 0");
        if let Some(tr) = trace.as_mut() {
            tr.push(&Row {
                t,
                id: 0,
                x: rect.cx,
                y: rect.cy,
                heading: x[vehicle::THETA],
                speed: x[vehicle::VX],
                length: p.length,
                width: p.width,
                accel: a_cmd,
                target_lane: Some(current.target_lane),
                status: Some(current.status.as_str()),
            });
            for c in &traffic.cars {
                tr.push(&traffic.world_row(t, c));
            }
        }
        ego_log.push(EgoSample {
            t,
            state: x,
            accel: a_cmd,
            target_lane: current.target_lane,
            status: current.status,
        });
        let ended = s.end_x.is_some_and(|e| ego_body.rect.cx >= e);
        if i == total_steps || ended {
            break;
        }
        // The ego follows the latest plan for one step.
        led.clear();
        crate::sim::courtesy::ego_followers(&road, &traffic.cars, &ego_body.rect, &mut led);
        // Traffic moves with the ego at the step's start; the ego's contacts are judged at
        // every control step against the cars moved along that step.
        faults.traffic_before(t, &ego_body, &road, &mut traffic.cars);
        before_step.clear();
        before_step.extend_from_slice(&traffic.cars);
        traffic.step(t, step, &ego_body);
        faults.traffic_after(t, step, &ego_body, &road, &before_step, &mut traffic.cars);
        for j in 0..substeps {
            let tc = t + j as f64 * h;
            if j > 0 {
                if let Some(late) = faults.due(tc) {
                    plan = Some(late);
                }
            }
            let current = plan.as_ref().expect("planned at step 0");
            let reference = Reference {
                t0: current.t,
                dt: current.dt,
                states: &current.states,
                inputs: &current.inputs,
                accel: current.accel,
            };
            if !current.inputs.is_empty() {
                metrics.planned(current.accel_at(tc), h);
            }
            let u = tracker.command(tc, &x, &reference);
            x = plant.step(&x, &u, h);
            a_cmd = u[vehicle::ACCEL];
            let ay = if x[vehicle::VX] > p.vx_min {
                plant.lateral_accel(&x)
            } else {
                0.0
            };
            metrics.control(a_cmd, ay, h);
            cars_between(
                &before_step,
                &traffic.cars,
                (j + 1) as f64 * h,
                step,
                &mut between,
            );
            let world = Rect::ego(&p, &x);
            match &on_road {
                None => metrics.contact(h, &world, x[vehicle::VX], &between, &road),
                Some(o) => {
                    let r = o.rect_on_road(&world, ego_s);
                    let collides =
                        |c: &crate::sim::traffic::Car| world.overlaps(&traffic.world_rect(c));
                    metrics.contact_on_road(
                        h,
                        &r,
                        o.station_rate(&x, &r),
                        &between,
                        o.offroad(&world, ego_s),
                        &collides,
                    );
                }
            }
        }
        metrics.followers(t, &led, &traffic.cars);
        let t1 = t + step;
        let world = Rect::ego(&p, &x);
        match &on_road {
            None => metrics.motion(t1, &world, x[vehicle::VX], &traffic.cars, &road, s.end_x),
            Some(o) => {
                let r = o.rect_on_road(&world, ego_s);
                metrics.motion(
                    t1,
                    &r,
                    o.station_rate(&x, &r),
                    &traffic.cars,
                    &road,
                    s.end_x,
                );
            }
        }
        if t1 >= next_progress {
            progress(t1);
            next_progress += 1.0;
        }
    }
    if faults.any() {
        metrics.faults(faults.counts());
    }
    let mut metrics = metrics.finish(&s.name, s.seed);
    if let Some(peer) = planner.peer_summary() {
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            (!v.is_empty()).then(|| crate::stats::percentile(&v, 0.5))
        };
        metrics.peer = peer.peer;
        metrics.peer_core_p50_ms = median(&peer.core_ms);
        metrics.round_trip_p50_ms = median(&peer.round_trip_ms);
    }
    Ok(RunResult {
        metrics,
        trace,
        ego: ego_log,
        first_plan,
        plans,
        fallbacks,
    })
}

/// The cars `tau` into a traffic step from `before` to `after` (the same cars in the same
/// order, less the ones that left the road), into `out`.
fn cars_between(
    before: &[crate::sim::traffic::Car],
    after: &[crate::sim::traffic::Car],
    tau: f64,
    dt: f64,
    out: &mut Vec<crate::sim::traffic::Car>,
) {
    out.clear();
    let mut k = 0;
    for b in before {
        if let Some(a) = after.get(k).filter(|a| a.id == b.id) {
            out.push(car_between(b, a, tau, dt));
            k += 1;
        }
    }
}
