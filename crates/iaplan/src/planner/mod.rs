//! The planner a user calls once per cycle (SPEC §1): heuristic speed and target lane, the
//! NLP, the solve, and always a safe answer.
//!
//! ```text
//! Scene ──► lane choice: X–T search per candidate lane (heuristic) ──► v_pre, target lane
//!       ──► IaProblem (formulation) ──► SqpSolver (warm-started) ──► independent check
//!       ──► Plan { states, inputs, target lane, status, timings }
//!                └─ check failed: previous plan if still collision-free, else emergency stop
//! ```
//!
//! [`Planner::plan`] keeps between calls: the previous solution (shifted by the elapsed time
//! as the next warm start), the solver's workspace and constraint-curvature estimate, the
//! previous plan (for the fallback) and the held target lane.
//!
//! # Statuses
//!
//! * [`PlanStatus::Optimal`]: the solver converged, no soft constraint is violated, and the
//!   independent check ([`check_plan`]) finds no rectangle overlap with any predicted obstacle
//!   and every corner on the road.
//! * [`PlanStatus::Approximate`]: the check passes, but the solver stopped at its iteration
//!   cap (real-time mode) or pays for a soft violation: of the inflated circles (the
//!   rectangles still clear), or of the slip and rollover limits — by at most
//!   [`PlannerSettings::limit_tolerance`] within [`PlannerSettings::near_horizon_s`], by any
//!   amount beyond it (later cycles refine the far part of the plan).
//! * [`PlanStatus::Fallback`]: anything else; [`Plan::fallback`] says what was returned and
//!   why: the gentlest checked in-lane braking ([`comfort_brake`]), else the previous plan,
//!   else the emergency stop. The scene already in collision, or an ego slower than the
//!   model's `vx_min`, go straight to the emergency stop.
//!
//! Invalid input (NaN, negative speeds, an empty road, predictions of the wrong length, …)
//! is an error naming the field and value, not a plan.

mod fallback;
pub mod frame;
mod lane;
mod latency;
pub mod route;

use std::time::Instant;

use iaplan_optim::{Ocp, OptimError, SolveReport, SolveStatus, SqpSettings, SqpSolver, Trajectory};
use thiserror::Error;

pub use fallback::{
    check_plan, comfort_brake, emergency_stop, in_collision, resample_plan, safe_stop_after,
    FallbackSettings, PlanCheck,
};
pub(crate) use fallback::{choose_fallback, early_exit};
pub(crate) use lane::{gap_speed, shorter_gaps, urgency, EgoStation, GapKey, GapSearch};
pub use lane::{LaneChoiceSettings, LaneOption, LaneSelector};

use crate::formulation::{
    validate_obstacles, FormulationError, FormulationSettings, IaProblem, PlanRequest, A_PREV,
};
use crate::geometry::ego_centre_offset;
use crate::heuristic::{XtEgo, XtError, XtParams, XtProfile};
use crate::predict::interaction;
use crate::predict::ObstaclePrediction;
use crate::scene::Road;
use crate::vehicle::{self, Input, State, VehicleError, VehicleParams};

/// The solver settings of a planning cycle run to convergence: the defaults, with the
/// tolerances a plan needs (objective to 1e-6 relative, constraints to 1e-5).
pub fn planner_settings() -> SqpSettings {
    SqpSettings {
        tol_obj: 1e-6,
        tol_feas: 1e-5,
        ..SqpSettings::default()
    }
}

/// The real-time settings: at most `max_iter` SQP iterations per cycle (the next cycle goes on
/// from the warm start, as in real-time iteration schemes), QPs solved to 1e-8 and started
/// from the previous QP's iterate, and a solve ends after the first iteration whose QP
/// converged and whose full step lands on a point that meets every row within 1e-7
/// ([`SqpSettings::stop_after_full_step`]: the next QP would only confirm it, and costs a
/// third of a cycle). A capped solve returns its inputs with the states simulated from them,
/// reported `Approximate` when feasible within 1e-4; so does one ended on a full step, with
/// [`iaplan_optim::SolveReport::full_step`] set.
pub fn realtime_settings(max_iter: usize) -> SqpSettings {
    SqpSettings {
        max_iter,
        max_qp_iter: 15,
        tol_qp: 1e-8,
        warm_qp: true,
        stop_after_full_step: true,
        ..planner_settings()
    }
}

/// Everything the planner can be tuned with.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerSettings {
    /// The NLP (horizon, weights, collision model).
    pub formulation: FormulationSettings,
    /// The solver. Default [`realtime_settings`]`(3)`.
    pub solver: SqpSettings,
    /// The solver of a cycle without a warm start (the first call of an episode, or after an
    /// emergency stop). Default [`planner_settings`] with at most 10 iterations: a cold start
    /// is far from the solution, and no earlier cycle has refined it.
    pub cold_solver: SqpSettings,
    /// The X–T search. Its acceleration limits and ego length are taken from the vehicle.
    /// Default [`XtParams::default`]. Without its comfort band (`w_comfort = 0`) E2 takes
    /// about 2 s less (seeds 0..20: 107.6 s instead of 109.6 s), but the approach to a slower
    /// leader settles later: S1 in closed loop is still at 26.1 m/s behind the 25 m/s car at
    /// 10 s, which the S1 closed-loop check (at most 25 m/s) refuses. A narrower band does not
    /// pass either way: with `comfort_headway` 2.0 S1 is at 25.3 m/s at 10 s (refused, also with
    /// `w_comfort` 3 or 10); with 2.2 it passes (24.8 m/s), but over seeds 0..20 it gains only
    /// 0.3 s on E2, and the 2.0 s it gains in interactive traffic come with 2 hard-brake events
    /// of a car the ego leads (9 m/s²), against 1 (3.8 m/s²) with the default.
    pub xt: XtParams,
    /// Lane scoring and hysteresis.
    pub lanes: LaneChoiceSettings,
    /// The emergency stop and the reuse of the previous plan.
    pub fallback: FallbackSettings,
    /// Slip and rollover may exceed their limits by this fraction in an accepted plan (the
    /// soft rows' L1 penalty lets a capped solve end slightly outside). Default 0.05.
    pub limit_tolerance: f64,
    /// Slip and rollover are required within their limits over this first part of the plan
    /// \[s\]; beyond it a violation makes the plan `approximate`, not unsafe: the car follows
    /// only the plan's start before the next plans refine the rest. Collisions and the road
    /// are checked over the whole horizon. Default 2.
    pub near_horizon_s: f64,
    /// Soft violations up to this size still count as optimal. Default 1e-4.
    pub soft_tolerance: f64,
    /// The largest standard deviation along the road (x) the planner takes from a
    /// prediction \[m\]; larger ones are scaled down to it (correlation kept). Default 3. A
    /// calibrated predictor says that a car 10 s ahead may be anywhere within ±20 m (σ ≈ 12 m
    /// in following traffic); taken at face value, such spreads block every lane change and
    /// most of the road, although the plan's far end is replanned dozens of times before the
    /// car gets there. The near-term uncertainty, which is what the car is committed to, stays
    /// below the cap.
    pub max_position_sigma: f64,
    /// The largest standard deviation across the road (y) the planner takes \[m\]. Default
    /// 0.3. The circles that cover the rectangles leave only 0.76 m between a car centred in
    /// the next lane and the ego centred in its own (4 m lanes, 1.9 m cars); with a GP's
    /// lateral σ of 0.6 m at 5 s the back-off κσ alone exceeds that, and driving beside any
    /// car in the next lane — overtaking, or being overtaken — would count as a collision.
    /// Lane changes of traffic are seen within a few cycles and the lateral mean follows them.
    pub max_lateral_sigma: f64,
    /// Cars behind the ego in its lane follow it ([`crate::predict::interaction`]): they are
    /// left out of the X–T searches and of the NLP's collision rows, and the independent check
    /// predicts them no faster than the checked plan's own speed. Default true.
    pub followers_yield: bool,
    /// The lane choice (the X–T searches, and so the reference speeds) predicts a car that
    /// is faster than its leader no slower than that leader
    /// ([`interaction::floor_at_leaders`]); the NLP and the check keep the predictions as
    /// given. Default true. A car that brakes on closing up to a slower car is otherwise
    /// predicted on far below that car's speed (the GP carries an observed deceleration on
    /// for seconds), and a lane with such a car 180 m ahead looked slower than the other:
    /// E2 seed 3 started a lane change at 10.9 s and turned back at 13.9 s.
    pub leaders_floor: bool,
    /// A time budget for one [`Planner::plan`] call \[ms\], if any. Default `None`: every
    /// stage runs to its end. With a budget the clock is read at the stage boundaries (before
    /// the X–T searches, before the NLP is built, before the solve) and between SQP
    /// iterations; once it has passed, the call returns the best checked plan it has (a solve
    /// stopped between iterations, if its point passes the check), else the previous plan
    /// (the usual reuse rules), else the emergency stop, and [`Plan::deadline`] says where
    /// the clock was found past it. A stage under way is finished first (one X–T search
    /// round, one SQP iteration, the check), so the call overruns the budget by at most that.
    /// Results then depend on the machine's speed and load: a run is reproducible bit for
    /// bit only without a deadline (or with one that is never reached).
    pub deadline_ms: Option<f64>,
    /// The time from the measured state to the moment the plan is applied \[s\], when known
    /// or estimated. Default 0. With a latency the cycle plans from the state the previous
    /// plan leads to by then, at that time, against the predictions seen from then
    /// (`planner/latency.rs`); the returned plan's `t` is that later time.
    pub latency_s: f64,
    /// A solve stopped at its iteration cap whose plan strays further from the target lane's
    /// centre than both the ego now and the rest of the previous plan, by more than this
    /// \[m\], is not followed: the previous plan is (when it may be reused), and the solver goes
    /// on from the stopped iterate in the next cycle. Default 0.1; `f64::INFINITY` follows
    /// every checked plan. A capped iterate is not the optimum of the cycle's problem: on
    /// `e2-curved` seed 42 a reference speed that changed by 0.5 m/s between cycles left 17
    /// solves in a row at the cap, with iterates up to 1.05 m towards the next lane while the
    /// converged plans of the same cycles keep the lane; followed, they took the car 0.61 m
    /// off the lane centre.
    pub detour_tolerance: f64,
    /// Braking beyond the vehicle's planned bound `a_min` when the lane kept is blocked
    /// \[m/s²\, positive\]. Default 4. When the current lane is the one chosen and its X–T
    /// profile is not collision-free (a car ahead is closer than its gap, after a cut-in or
    /// where the ego closed up too fast), that lane is searched again with the acceleration
    /// range reaching down to `−urgent_decel`, and if that profile intrudes less, it is the
    /// reference and the NLP of the cycle may brake that hard. Every other cycle is unchanged.
    /// At or below `−a_min` it is off. Before it the planned braking stopped at 2 m/s² and
    /// the fallback's braking ramped in at 2 m/s³: the soak's scene 288 closed from 24.5 m
    /// at 8.2 m/s to 5 m behind its leader before the leader braked.
    pub urgent_decel: f64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            formulation: FormulationSettings::default(),
            solver: realtime_settings(3),
            cold_solver: SqpSettings {
                max_iter: 10,
                ..planner_settings()
            },
            xt: XtParams::default(),
            lanes: LaneChoiceSettings::default(),
            fallback: FallbackSettings::default(),
            limit_tolerance: 0.05,
            near_horizon_s: 2.0,
            soft_tolerance: 1e-4,
            followers_yield: true,
            leaders_floor: true,
            max_position_sigma: 3.0,
            max_lateral_sigma: 0.3,
            deadline_ms: None,
            latency_s: 0.0,
            detour_tolerance: 0.1,
            urgent_decel: 4.0,
        }
    }
}

/// What one cycle plans from.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Time of the observation \[s\]; increasing within an episode. A time not after the
    /// previous call's starts a new episode (no warm start).
    pub t: f64,
    /// The road.
    pub road: &'a Road,
    /// Ego state at its centre of gravity.
    pub ego: State,
    /// Acceleration applied just before this cycle \[m/s²\].
    pub a_prev: f64,
    /// Obstacles with `n + 1` predicted poses and covariances at `t + k·Δt`.
    pub obstacles: &'a [ObstaclePrediction],
    /// Desired speed \[m/s\].
    pub desired_speed: f64,
    /// A lane the route demands (index from the right), if any.
    pub route_lane: Option<usize>,
}

/// The three statuses of SPEC §10.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlanStatus {
    /// Converged and checked.
    Optimal,
    /// Checked, but capped or with a small soft violation.
    Approximate,
    /// The optimiser gave no safe plan; see [`Plan::fallback`].
    Fallback,
}

impl PlanStatus {
    /// The name used on the wire (SPEC §10).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Optimal => "optimal",
            Self::Approximate => "approximate",
            Self::Fallback => "fallback",
        }
    }
}

/// Which fallback was returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FallbackKind {
    /// The previous plan, shifted to now; still collision-free against this cycle's
    /// predictions.
    PreviousPlan,
    /// A lane-keeping emergency stop ([`emergency_stop`]).
    EmergencyStop,
    /// Lane-keeping braking as hard as needed, up to
    /// [`FallbackSettings::comfort_decel`], with a continuous acceleration
    /// ([`comfort_brake`]); it passed the same check as a plan.
    Brake,
}

/// Why the optimiser's plan was not used.
#[derive(Debug, Clone, PartialEq)]
pub enum FallbackReason {
    /// The ego already overlaps an obstacle.
    InCollision,
    /// The ego is slower than the model's `vx_min`.
    TooSlow,
    /// The solver ended without a usable point.
    Solver(SolveStatus),
    /// The solver's plan failed the independent check.
    Unsafe(PlanCheck),
    /// The solver's plan passed the check (given) but leaves no way out: the stop at
    /// `a_brake_max` from its state one step on would come within
    /// [`FallbackSettings::stop_margin_m`] of a car ahead ([`safe_stop_after`]).
    NoWayOut(PlanCheck),
    /// The NLP could not be built (e.g. the ego's steering angle is beyond `δ_max`).
    Formulation(FormulationError),
    /// The solver refused the problem it was given (a bug in the formulation, not a failed
    /// solve).
    SolverInput(OptimError),
    /// A planner in another process failed or fell back (SPEC §12), in its words.
    External(String),
    /// [`PlannerSettings::deadline_ms`] had passed at this stage boundary, before the solver
    /// gave a point to check.
    Deadline(DeadlineStage),
    /// The solve stopped at its cap with a checked plan that strays `deviation` \[m\] from the
    /// target lane's centre, more than the ego and the previous plan (`previous`) by over
    /// [`PlannerSettings::detour_tolerance`].
    Detour {
        /// The plan's largest distance from the target lane's centre \[m\].
        deviation: f64,
        /// The larger of the ego's and the rest of the previous plan's \[m\].
        previous: f64,
    },
}

/// Where a cycle found the clock past [`PlannerSettings::deadline_ms`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeadlineStage {
    /// Before the X–T searches (after the validation and the early exits).
    BeforeHeuristic,
    /// After the lane choice, before the NLP was built.
    BeforeFormulation,
    /// After the NLP was built, before the solve.
    BeforeSolve,
    /// When the solve returned: it was stopped between SQP iterations (or had just ended),
    /// and its point went to the check like any other.
    DuringSolve,
}

impl DeadlineStage {
    /// The name used on the wire (`deadline` of a SPEC §10 response).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::BeforeHeuristic => "before_heuristic",
            Self::BeforeFormulation => "before_formulation",
            Self::BeforeSolve => "before_solve",
            Self::DuringSolve => "during_solve",
        }
    }
}

/// The fallback that was returned, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct FallbackInfo {
    /// What was returned.
    pub kind: FallbackKind,
    /// Why.
    pub reason: FallbackReason,
}

/// Wall-clock time of each stage of the cycle \[ms\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// X–T searches and lane choice.
    pub heuristic_ms: f64,
    /// Building the NLP and its warm start.
    pub formulation_ms: f64,
    /// The solve.
    pub solve_ms: f64,
    /// Checking and, if needed, the fallback.
    pub check_ms: f64,
    /// The whole call.
    pub total_ms: f64,
}

/// One cycle's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Time of the scene it was planned for \[s\].
    pub t: f64,
    /// Step between the states \[s\].
    pub dt: f64,
    /// CG states at `t + k·Δt`, `k = 0..=n`.
    pub states: Vec<State>,
    /// Inputs over `[t + k·Δt, t + (k+1)·Δt)`, `k = 0..n`: the steering rate is held; the
    /// acceleration is held or ramps to the input's value as [`Plan::accel`] says.
    pub inputs: Vec<Input>,
    /// How the acceleration varies within each interval.
    pub accel: vehicle::AccelProfile,
    /// Target lane handed to the NLP (index from the right).
    pub target_lane: usize,
    /// The reference speeds `v_pre` of the target lane.
    pub v_pre: Vec<f64>,
    /// Every candidate lane with its profile and score.
    pub lanes: Vec<LaneOption>,
    /// How it ended.
    pub status: PlanStatus,
    /// What was returned instead of the optimiser's plan, if anything.
    pub fallback: Option<FallbackInfo>,
    /// The solver's report, when it ran.
    pub solver: Option<SolveReport>,
    /// The independent check of the returned plan.
    pub check: PlanCheck,
    /// The predictions the plan was checked against: the scene's, with the followers'
    /// capped at the plan's speed when [`PlannerSettings::followers_yield`] is set.
    pub predictions: Vec<ObstaclePrediction>,
    /// Stage timings.
    pub timings: Timings,
    /// Where the cycle found the clock past [`PlannerSettings::deadline_ms`], if it did. A
    /// plan stopped during the solve may still be the optimiser's (checked, `approximate`);
    /// one stopped before is a fallback with [`FallbackReason::Deadline`].
    pub deadline: Option<DeadlineStage>,
}

impl Plan {
    /// Planned speed `vx` at each step \[m/s\].
    pub fn speeds(&self) -> Vec<f64> {
        self.states.iter().map(|x| x[vehicle::VX]).collect()
    }

    /// Planned acceleration per interval \[m/s²\]: held over it, or reached at its end when
    /// it ramps ([`Plan::accel`]).
    pub fn accelerations(&self) -> Vec<f64> {
        self.inputs.iter().map(|u| u[vehicle::ACCEL]).collect()
    }

    /// Planned acceleration at time `t` (absolute, like [`Plan::t`]) \[m/s²\].
    pub fn accel_at(&self, t: f64) -> f64 {
        self.accel.at_time(&self.inputs, self.dt, t - self.t)
    }
}

/// Input the planner refuses.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PlanError {
    /// A field is out of range.
    #[error("invalid {field} = {value}: {requirement}")]
    Invalid {
        /// The field.
        field: String,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: String,
    },
    /// The road has no lanes or a lane is malformed.
    #[error("invalid road: {0}")]
    Road(String),
    /// An obstacle prediction or formulation setting is invalid.
    #[error(transparent)]
    Formulation(#[from] FormulationError),
    /// The X–T search refused its input.
    #[error("heuristic: {0}")]
    Heuristic(#[from] XtError),
    /// The vehicle parameters are invalid.
    #[error(transparent)]
    Vehicle(#[from] VehicleError),
    /// The solver settings are invalid.
    #[error("solver settings: {0}")]
    Settings(#[from] OptimError),
}

/// The values a settings field may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Allowed {
    /// Positive and finite.
    Positive,
    /// Non-negative and finite.
    NonNegative,
}

/// The first of `fields` outside `allowed`, as the error naming it (`prefix` + its name).
pub(crate) fn check_fields(
    prefix: &str,
    allowed: Allowed,
    fields: &[(&str, f64)],
) -> Result<(), PlanError> {
    let (ok, requirement): (fn(f64) -> bool, _) = match allowed {
        Allowed::Positive => (|v| v > 0.0 && v.is_finite(), "must be positive and finite"),
        Allowed::NonNegative => (
            |v| v >= 0.0 && v.is_finite(),
            "must be non-negative and finite",
        ),
    };
    match fields.iter().find(|(_, v)| !ok(*v)) {
        Some(&(f, v)) => Err(invalid(&format!("{prefix}{f}"), v, requirement)),
        None => Ok(()),
    }
}

pub(crate) fn invalid(field: &str, value: f64, requirement: impl Into<String>) -> PlanError {
    PlanError::Invalid {
        field: field.into(),
        value,
        requirement: requirement.into(),
    }
}

/// The previous cycle, kept for the warm start and the fallback.
#[derive(Debug, Clone)]
struct Memory {
    /// Time of the previous call.
    t: f64,
    /// The previous NLP solution, when the solver ran, and when it was planned.
    warm: Option<(f64, Trajectory)>,
    /// The previous returned plan (any status) and when it was planned.
    plan: Option<(f64, Vec<State>, Vec<Input>)>,
}

/// Anything that plans one cycle from a [`Scene`] the way [`Planner::plan`] does, so that a
/// closed loop can drive any planner (the IA planner, the baseline) on identical traffic.
pub trait MotionPlanner {
    /// Plans one cycle.
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError>;

    /// Plans one cycle on a route: as [`MotionPlanner::plan`], told what the route needs of
    /// the next lane change (`route`, for the scene's `route_lane`; see
    /// [`route::route_cycle`]). A planner without use for it plans as usual (the default).
    fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<route::RouteCycle>,
    ) -> Result<Plan, PlanError> {
        let _ = route;
        self.plan(sc)
    }

    /// The vehicles perceived at `t`, before the cycle's [`MotionPlanner::plan`] of the same
    /// `t` (a planner that predicts for itself, e.g. one in another process, wants them; ours
    /// plan from the predictions in the scene).
    fn observe(&mut self, _t: f64, _vehicles: &[crate::scene::ObservedVehicle]) {}

    /// What a planner in another process reported over the run (SPEC §12), if it is one.
    fn peer_summary(&self) -> Option<PeerSummary> {
        None
    }
}

/// What a planner in another process reported over a run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PeerSummary {
    /// Its self-description (package, version, settings), as it sent it.
    pub peer: Option<serde_json::Value>,
    /// Its own planning time per answered cycle \[ms\] (`core_ms`).
    pub core_ms: Vec<f64>,
    /// Request to parsed answer per answered cycle \[ms\].
    pub round_trip_ms: Vec<f64>,
    /// Cycles whose answer was late, malformed, an error, or missing.
    pub failures: usize,
}

impl MotionPlanner for Planner {
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        Planner::plan(self, sc)
    }

    fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<route::RouteCycle>,
    ) -> Result<Plan, PlanError> {
        Planner::plan_on_route(self, sc, route)
    }
}

impl PlannerSettings {
    /// Checks every field for the vehicle `params` (the fallback's deceleration must be within
    /// its braking capability); the error names the first bad one.
    pub fn validate(&self, params: &VehicleParams) -> Result<(), PlanError> {
        self.formulation.validate()?;
        for s in [&self.solver, &self.cold_solver] {
            s.validate()?;
        }
        self.fallback.validate(params)?;
        if let Some(d) = self.deadline_ms {
            check_fields("", Allowed::Positive, &[("deadline_ms", d)])?;
        }
        if !(0.0..=2.0).contains(&self.latency_s) {
            return Err(invalid("latency_s", self.latency_s, "must lie in [0, 2] s"));
        }
        if !(self.urgent_decel >= 0.0 && self.urgent_decel <= params.a_brake_max) {
            return Err(invalid(
                "urgent_decel",
                self.urgent_decel,
                format!("must lie in [0, a_brake_max = {}] m/s²", params.a_brake_max),
            ));
        }
        check_fields(
            "",
            Allowed::NonNegative,
            &[
                ("limit_tolerance", self.limit_tolerance),
                ("near_horizon_s", self.near_horizon_s),
                ("max_position_sigma", self.max_position_sigma),
                ("max_lateral_sigma", self.max_lateral_sigma),
                ("soft_tolerance", self.soft_tolerance),
                ("lanes.min_hold_s", self.lanes.min_hold_s),
                ("lanes.switch_persist_s", self.lanes.switch_persist_s),
                ("lanes.commit_fraction", self.lanes.commit_fraction),
                ("lanes.switch_cost", self.lanes.switch_cost),
                ("lanes.merge_window_s", self.lanes.merge_window_s),
                ("lanes.merge_headway_s", self.lanes.merge_headway_s),
                (
                    "lanes.merge_standstill_gap",
                    self.lanes.merge_standstill_gap,
                ),
                ("lanes.merge_commit_brake", self.lanes.merge_commit_brake),
                ("lanes.merge_relax_from_m", self.lanes.merge_relax_from_m),
                ("lanes.merge_relax_full_m", self.lanes.merge_relax_full_m),
                ("lanes.gap_speed_band", self.lanes.gap_speed_band),
                ("lanes.gap_damping_s", self.lanes.gap_damping_s),
                ("lanes.route_cost_urgent", self.lanes.route_cost_urgent),
            ],
        )?;
        check_fields(
            "",
            Allowed::Positive,
            &[("lanes.gap_time_s", self.lanes.gap_time_s)],
        )?;
        let b = self.lanes.merge_follower_brake;
        if b.is_nan() || b < 0.0 {
            return Err(invalid(
                "lanes.merge_follower_brake",
                b,
                "must be non-negative (infinity accepts every merge)",
            ));
        }
        check_fields(
            "lanes.follower_idm.",
            Allowed::Positive,
            &self.lanes.follower_idm.fields(),
        )
    }
}

/// What the check works in: the followers, a buffer for the plan's speeds, and the answer's
/// vectors to fill again.
struct CheckBuffers<'a> {
    followers: &'a [bool],
    speeds: &'a mut Vec<f64>,
    answer: &'a mut Answer,
}

/// What the heuristic stage chose: the target lane, its reference speeds and every lane it
/// scored.
struct LaneStage {
    target_lane: usize,
    v_pre: Vec<f64>,
    options: Vec<LaneOption>,
    /// The lowest acceleration the NLP may plan: the vehicle's `a_min`, or
    /// `−urgent_decel` ([`PlannerSettings::urgent_decel`]).
    a_min: f64,
}

/// The IA planner: call [`Planner::plan`] once per cycle.
#[derive(Debug)]
pub struct Planner {
    params: VehicleParams,
    settings: PlannerSettings,
    solver: Option<SqpSolver>,
    memory: Option<Memory>,
    lanes: LaneSelector,
    /// Stages the trajectory has moved since the curvature estimate was last shifted.
    curvature_lag: f64,
    /// Prediction buffers kept between cycles (see [`PlanBuffers`]).
    buffers: PlanBuffers,
    /// The warm start before the remembered one: the next warm start is written in its
    /// allocations.
    spare_warm: Option<Trajectory>,
    /// The route's next lane change, for the call under way ([`Self::plan_on_route`]).
    route: Option<route::RouteCycle>,
}

/// The per-cycle copies of the predictions, kept so that a steady cycle reuses their
/// allocations: the predictions with capped uncertainty, those the X–T search sees, and those
/// the lane choice sees.
#[derive(Debug, Default)]
struct PlanBuffers {
    capped: Vec<ObstaclePrediction>,
    xt_obstacles: Vec<ObstaclePrediction>,
    /// The lane choice's predictions ([`PlannerSettings::leaders_floor`]).
    lane_obstacles: Vec<ObstaclePrediction>,
    /// The last cycle's NLP, rebuilt in place by the next ([`IaProblem::rebuild`]).
    problem: Option<IaProblem>,
    /// Which obstacles follow the ego in its lane ([`followers_of`]).
    followers: Vec<bool>,
    /// The plan's speeds, which the followers are capped at for the check.
    speeds: Vec<f64>,
    /// The lane choice's scratch: the predictions with the current lane's cars moved into a
    /// neighbouring lane for the merge window ([`lane::evaluate_lanes`]).
    merged: Vec<ObstaclePrediction>,
    /// X–T profiles whose vectors the next searches fill ([`lane::evaluate_lanes`]).
    profiles: Vec<XtProfile>,
    /// The vectors of the caller's previous answer ([`Planner::plan_into`]), filled again.
    answer: Answer,
}

/// The vectors of a [`Plan`] that a cycle fills again (empty unless given by
/// [`Planner::plan_into`]).
#[derive(Debug, Default)]
struct Answer {
    states: Vec<State>,
    inputs: Vec<Input>,
    v_pre: Vec<f64>,
    predictions: Vec<ObstaclePrediction>,
    /// The scored lanes, whose profiles' vectors the lane choice fills again.
    lanes: Vec<LaneOption>,
}

impl Answer {
    /// Takes `plan`'s vectors.
    fn take_from(&mut self, plan: &mut Plan) {
        self.states = std::mem::take(&mut plan.states);
        self.inputs = std::mem::take(&mut plan.inputs);
        self.v_pre = std::mem::take(&mut plan.v_pre);
        self.predictions = std::mem::take(&mut plan.predictions);
        self.lanes = std::mem::take(&mut plan.lanes);
    }

    /// Gives back to `plan` the vectors not used.
    fn give_back(&mut self, plan: &mut Plan) {
        plan.states = std::mem::take(&mut self.states);
        plan.inputs = std::mem::take(&mut self.inputs);
        plan.v_pre = std::mem::take(&mut self.v_pre);
        plan.predictions = std::mem::take(&mut self.predictions);
        plan.lanes = std::mem::take(&mut self.lanes);
    }
}

/// `dst` becomes a copy of `src`, in `dst`'s allocations.
fn copy_prediction(dst: &mut ObstaclePrediction, src: &ObstaclePrediction) {
    let ObstaclePrediction {
        id,
        length,
        width,
        poses,
        cov,
    } = src;
    dst.id = *id;
    dst.length = *length;
    dst.width = *width;
    dst.poses.clear();
    dst.poses.extend_from_slice(poses);
    dst.cov.clear();
    dst.cov.extend_from_slice(cov);
}

/// `dst` becomes a copy of `src`, reusing its elements' allocations.
fn copy_predictions<'a>(
    dst: &mut Vec<ObstaclePrediction>,
    src: impl IntoIterator<Item = &'a ObstaclePrediction>,
) {
    let mut n = 0;
    for o in src {
        match dst.get_mut(n) {
            Some(d) => copy_prediction(d, o),
            None => dst.push(o.clone()),
        }
        n += 1;
    }
    dst.truncate(n);
}

impl Planner {
    /// A planner for the vehicle `params`. Settings are validated here
    /// ([`PlannerSettings::validate`]).
    pub fn new(params: VehicleParams, settings: PlannerSettings) -> Result<Self, PlanError> {
        params.validate()?;
        settings.validate(&params)?;
        Ok(Self {
            params,
            settings,
            solver: None,
            memory: None,
            lanes: LaneSelector::default(),
            curvature_lag: 0.0,
            buffers: PlanBuffers::default(),
            spare_warm: None,
            route: None,
        })
    }

    /// The vehicle planned for.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The settings.
    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    /// Drops everything kept between cycles (a new episode).
    pub fn reset(&mut self) {
        self.memory = None;
        self.lanes.reset();
        self.curvature_lag = 0.0;
        if let Some(s) = self.solver.as_mut() {
            s.reset_curvature();
        }
    }

    /// Plans one cycle. Returns an error only for invalid input; otherwise always a plan,
    /// with finite values, whose status says whether it is the optimiser's.
    ///
    /// The stages: the early exits (already in collision, too slow), the heuristic and lane
    /// choice ([`Self::choose_lane`]), the formulation and warm start ([`Self::formulate`]),
    /// the solve ([`Self::solve`]) and the independent check with its fallback
    /// ([`Self::check`]).
    pub fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        let mut buffers = std::mem::take(&mut self.buffers);
        let plan = self.plan_in(sc, &mut buffers);
        self.buffers = buffers;
        plan
    }

    /// [`Self::plan`] written into `out`, a previous answer: its vectors of states,
    /// inputs, reference speeds and checked predictions are filled again in their
    /// allocations, so that a steady cycle of a caller that keeps one `Plan` allocates less.
    /// The plan is the one [`Self::plan`] returns, bit for bit. On an error `out` is as it
    /// was, except that some of those vectors may be empty.
    pub fn plan_into(&mut self, sc: &Scene<'_>, out: &mut Plan) -> Result<(), PlanError> {
        self.buffers.answer.take_from(out);
        let plan = self.plan(sc);
        match plan {
            Ok(plan) => {
                *out = plan;
                Ok(())
            }
            Err(e) => {
                self.buffers.answer.give_back(out);
                Err(e)
            }
        }
    }

    /// [`Self::plan`] on a route: `route` is what the route needs of the next lane change
    /// towards the scene's `route_lane` (the road left for it). With it the lane choice seeks
    /// a gap in the next lane while that lane is not safe to enter, and accepts shorter gaps
    /// as the road runs out (`planner/lane.rs`, "Routes"); without it (or for another lane
    /// than the scene's) this is [`Self::plan`].
    pub fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<route::RouteCycle>,
    ) -> Result<Plan, PlanError> {
        self.route = route.filter(|r| sc.route_lane == Some(r.lane));
        let plan = self.plan(sc);
        self.route = None;
        plan
    }

    /// [`Self::plan`] with the prediction copies in `buffers`.
    fn plan_in(&mut self, sc: &Scene<'_>, buffers: &mut PlanBuffers) -> Result<Plan, PlanError> {
        let start = Instant::now();
        validate_scene(&self.params, self.settings.formulation.n, sc)?;
        let PlanBuffers {
            capped,
            xt_obstacles,
            lane_obstacles,
            problem: spare_problem,
            followers,
            speeds,
            merged,
            profiles,
            answer,
        } = buffers;
        cap_uncertainty(
            sc.obstacles,
            self.settings.max_position_sigma,
            self.settings.max_lateral_sigma,
            sc.road,
            self.settings.formulation.dt,
            capped,
        );
        // Latency compensation: plan from where the car will be when the plan is applied.
        // The first cycle of an episode is applied at once (nothing else is being followed);
        // the later ones plan from `t + latency`, from the measured state if the previous
        // plan does not reach that far.
        let latency = self.settings.latency_s;
        let later = self
            .memory
            .as_ref()
            .filter(|m| latency > 0.0 && sc.t + latency > m.t);
        let ahead = later.and_then(|m| m.plan.as_ref()).and_then(|(tp, xs, _)| {
            let dt = self.settings.formulation.dt;
            latency::predicted_ego(&self.params, &sc.ego, sc.t, latency, (*tp, xs), dt)
        });
        let shift = later.is_some();
        if shift {
            latency::shift_predictions(capped, latency, self.settings.formulation.dt);
        }
        let sc = &Scene {
            obstacles: capped,
            t: if shift { sc.t + latency } else { sc.t },
            ego: ahead.unwrap_or(sc.ego),
            ..*sc
        };
        // A new episode when time does not advance.
        if self.memory.as_ref().is_some_and(|m| sc.t <= m.t) {
            self.reset();
        }
        let current = sc.road.nearest_lane(sc.ego[vehicle::Y]);
        let mut timings = Timings::default();

        if let Some(reason) = early_exit(&self.params, sc) {
            let lane = self.lanes.held().unwrap_or(current);
            let plan = self.fallback(sc, reason, lane, Vec::new(), Vec::new(), None, start);
            return Ok(self.remember(sc.t, None, plan));
        }
        followers_into(
            &self.params,
            sc,
            current,
            self.settings.followers_yield,
            followers,
        );
        copy_predictions(
            xt_obstacles,
            sc.obstacles
                .iter()
                .zip(followers.iter())
                .filter(|(_, &f)| !f)
                .map(|(o, _)| o),
        );
        let xt_obstacles = &xt_obstacles[..];

        let deadline = self
            .settings
            .deadline_ms
            .map(|d| start + std::time::Duration::from_secs_f64(d * 1e-3));
        let passed = || deadline.is_some_and(|d| Instant::now() >= d);
        if passed() {
            let lane = self.lanes.held().unwrap_or(current);
            let stage = LaneStage {
                target_lane: lane,
                v_pre: Vec::new(),
                options: Vec::new(),
                a_min: self.params.a_min,
            };
            let stop = DeadlineStage::BeforeHeuristic;
            return Ok(self.deadline_fallback(sc, stop, stage, timings, start));
        }

        let t0 = Instant::now();
        let choice = if self.settings.leaders_floor {
            copy_predictions(lane_obstacles, xt_obstacles);
            let dt = self.settings.formulation.dt;
            interaction::floor_at_leaders(lane_obstacles, sc.road, dt);
            self.choose_lane(sc, current, lane_obstacles, merged, profiles, answer)?
        } else {
            self.choose_lane(sc, current, xt_obstacles, merged, profiles, answer)?
        };
        timings.heuristic_ms = ms(t0);
        if passed() {
            let stop = DeadlineStage::BeforeFormulation;
            return Ok(self.deadline_fallback(sc, stop, choice, timings, start));
        }

        let t1 = Instant::now();
        let spare_warm = self.spare_warm.take();
        let formulated =
            self.formulate(sc, &choice, xt_obstacles, spare_problem.take(), spare_warm);
        let (problem, mut traj, warm) = match formulated {
            Ok(f) => f,
            Err(e) => {
                let reason = FallbackReason::Formulation(e);
                let LaneStage {
                    target_lane,
                    v_pre,
                    options,
                    ..
                } = choice;
                let plan = self.fallback(sc, reason, target_lane, v_pre, options, None, start);
                return Ok(self.remember(sc.t, None, plan));
            }
        };
        timings.formulation_ms = ms(t1);
        if passed() {
            let stop = DeadlineStage::BeforeSolve;
            return Ok(self.deadline_fallback(sc, stop, choice, timings, start));
        }

        let t2 = Instant::now();
        // A full step may end the solve only in a calm cycle: the lane aimed at has a
        // collision-free X–T profile and no harder braking was called for.
        let calm = choice.a_min >= self.params.a_min
            && choice
                .options
                .iter()
                .any(|o| o.lane == choice.target_lane && o.profile.collision_free);
        let report = self.solve(&problem, &mut traj, warm, calm, deadline)?;
        timings.solve_ms = ms(t2);
        *spare_problem = Some(problem);
        let stopped = passed().then_some(DeadlineStage::DuringSolve);

        let cycle = CheckBuffers {
            followers,
            speeds,
            answer,
        };
        let mut plan = self.check(sc, choice, cycle, traj, report, timings, start);
        plan.deadline = stopped;
        Ok(plan)
    }

    /// The fallback of a cycle whose deadline passed at `stage`, before the solver gave a
    /// point: the previous plan if it may be reused, else the emergency stop. The warm start
    /// is kept as after any fallback to the previous plan.
    fn deadline_fallback(
        &mut self,
        sc: &Scene<'_>,
        stage: DeadlineStage,
        choice: LaneStage,
        timings: Timings,
        start: Instant,
    ) -> Plan {
        let LaneStage {
            target_lane,
            v_pre,
            options,
            ..
        } = choice;
        let reason = FallbackReason::Deadline(stage);
        let mut plan = self.fallback(sc, reason, target_lane, v_pre, options, None, start);
        plan.timings = Timings {
            total_ms: plan.timings.total_ms,
            ..timings
        };
        plan.deadline = Some(stage);
        self.remember_fallback(sc.t, plan)
    }

    /// The heuristic: the X–T search for the current and neighbouring lanes, then the held
    /// lane choice, and the chosen lane's reference speeds within the model's speed range.
    fn choose_lane(
        &mut self,
        sc: &Scene<'_>,
        current: usize,
        xt_obstacles: &[ObstaclePrediction],
        merged: &mut Vec<ObstaclePrediction>,
        profiles: &mut Vec<XtProfile>,
        answer: &mut Answer,
    ) -> Result<LaneStage, PlanError> {
        let (n, dt) = (self.settings.formulation.n, self.settings.formulation.dt);
        let p = self.params;
        let (sn, cs) = sc.ego[vehicle::THETA].sin_cos();
        let off = ego_centre_offset(&p);
        let station = lane::EgoStation {
            s0: sc.ego[vehicle::X] + (off + 0.5 * p.length) * cs,
            v0: sc.ego[vehicle::VX],
            a0: sc.a_prev.clamp(p.a_min, p.a_max),
            y: sc.ego[vehicle::Y] + off * sn,
        };
        let desired = sc.desired_speed.min(p.vx_max);
        let ls = lane::LaneSearch {
            obstacles: xt_obstacles,
            n,
            dt,
            xt_ego: &XtEgo::of(&p),
            xt: &self.settings.xt,
            settings: &self.settings.lanes,
        };
        let mut options = std::mem::take(&mut answer.lanes);
        lane::evaluate_lanes(
            sc.road,
            station,
            desired,
            sc.route_lane,
            self.route,
            self.lanes.held(),
            self.lanes.gap_mut(),
            &ls,
            merged,
            &mut options,
            profiles,
        )?;
        let chosen = self
            .lanes
            .choose_on(sc.t, sc.road, station.y, &options, &self.settings.lanes);
        let target_lane = options[chosen].lane;
        // The lane kept is blocked: search it again with harder braking allowed.
        let mut a_min = p.a_min;
        let urgent = -self.settings.urgent_decel;
        if target_lane == current && !options[chosen].profile.collision_free && urgent < p.a_min {
            let lane = sc.road.lanes[current];
            let mut again = profiles.pop().unwrap_or_default();
            let xt_ego = XtEgo {
                a_min: urgent,
                ..XtEgo::of(&p)
            };
            crate::heuristic::search_lane_into(
                station.s0,
                station.v0,
                station.a0,
                desired,
                lane.center,
                lane.width,
                xt_obstacles,
                n,
                dt,
                &xt_ego,
                &self.settings.xt,
                &mut again,
            )?;
            if again.violation < options[chosen].profile.violation {
                std::mem::swap(&mut options[chosen].profile, &mut again);
                a_min = urgent;
            }
            profiles.push(again);
        }
        let mut v_pre = std::mem::take(&mut answer.v_pre);
        v_pre.clear();
        v_pre.extend(
            options[chosen]
                .profile
                .v
                .iter()
                .map(|v| v.clamp(p.vx_min, p.vx_max)),
        );
        Ok(LaneStage {
            target_lane,
            v_pre,
            options,
            a_min,
        })
    }

    /// The formulation: the NLP towards the chosen lane (built in `spare`'s allocations when
    /// given), and its start — the previous solution shifted by the elapsed time (with the
    /// shift in steps), or a cold initial guess (`None`) — written in `spare_warm`'s when
    /// given.
    fn formulate(
        &self,
        sc: &Scene<'_>,
        choice: &LaneStage,
        xt_obstacles: &[ObstaclePrediction],
        spare: Option<IaProblem>,
        spare_warm: Option<Trajectory>,
    ) -> Result<(IaProblem, Trajectory, Option<f64>), FormulationError> {
        let (n, dt) = (self.settings.formulation.n, self.settings.formulation.dt);
        let target_lane = choice.target_lane;
        let req = PlanRequest {
            x0: sc.ego,
            a_prev: sc.a_prev,
            v_pre: &choice.v_pre,
            y_target: sc.road.lanes[target_lane].center,
            road: sc.road.edges(),
            obstacles: xt_obstacles,
        };
        let params = VehicleParams {
            a_min: choice.a_min,
            ..self.params
        };
        let problem = match spare {
            Some(mut p) => {
                p.rebuild(&params, &self.settings.formulation, &req)?;
                p
            }
            None => IaProblem::new(&params, &self.settings.formulation, &req)?,
        };
        // A previous solution that ends in another lane than the target (the target has just
        // changed) is a poor start for a capped solve: it would keep the old manoeuvre for
        // several cycles. Start cold instead.
        let lane_w = sc.road.lanes[target_lane].width;
        let y_target = sc.road.lanes[target_lane].center;
        let warm = self
            .memory
            .as_ref()
            .and_then(|m| m.warm.as_ref())
            .filter(|(_, prev)| {
                prev.n() == n && (prev.xk(n)[vehicle::Y] - y_target).abs() < 0.5 * lane_w
            });
        // Without a spare the start gets its own allocation (the `_into` calls fill any
        // trajectory of the wrong size anew).
        let mut traj = spare_warm.unwrap_or_else(|| Trajectory::zeros(problem.dims()));
        let shift = match warm {
            Some((tw, prev)) => {
                let shift_steps = (sc.t - tw) / dt;
                problem.warm_start_shifted_into(prev, shift_steps, &mut traj);
                Some(shift_steps)
            }
            None => {
                problem.initial_guess_into(&mut traj);
                None
            }
        };
        Ok((problem, traj, shift))
    }

    /// The solve: the curvature estimate shifted with the warm start (`warm` is its shift in
    /// steps; `None` for a cold start, which uses the converging `cold_solver` settings and
    /// drops the learned curvature), then the SQP solver on `traj` in place. Outside a `calm`
    /// cycle a full step does not end the solve ([`SqpSettings::stop_after_full_step`]): when
    /// the lane is blocked the next iterations still move the plan.
    fn solve(
        &mut self,
        problem: &IaProblem,
        traj: &mut Trajectory,
        warm: Option<f64>,
        calm: bool,
        deadline: Option<Instant>,
    ) -> Result<Result<SolveReport, OptimError>, PlanError> {
        let n = self.settings.formulation.n;
        let cold = warm.is_none();
        // The curvature estimate moves by whole stages: the fractional shifts of fast
        // replanning accumulate until they make one.
        self.curvature_lag += warm.unwrap_or(0.0);
        let solver = match self.solver.as_mut() {
            Some(s) => {
                let mut moved = 0;
                while self.curvature_lag >= 0.5 && moved < n {
                    s.shift_curvature();
                    self.curvature_lag -= 1.0;
                    moved += 1;
                }
                if moved == n {
                    self.curvature_lag = 0.0;
                }
                s
            }
            None => self.solver.insert(SqpSolver::new(
                problem.dims(),
                self.settings.solver.clone(),
            )?),
        };
        if cold {
            // A cold start's trajectory has nothing to do with the learned curvature.
            solver.reset_curvature();
            self.curvature_lag = 0.0;
        }
        let mut wanted = if cold {
            self.settings.cold_solver.clone()
        } else {
            self.settings.solver.clone()
        };
        wanted.stop_after_full_step &= calm;
        if solver.settings() != &wanted {
            solver.set_settings(wanted)?;
        }
        Ok(solver.solve_until(problem, traj, deadline))
    }

    /// The check: the solution against the predictions (followers at the plan's own speed),
    /// the road and the limits; a usable, safe solution is the plan, anything else the
    /// fallback.
    #[allow(clippy::too_many_arguments)]
    fn check(
        &mut self,
        sc: &Scene<'_>,
        choice: LaneStage,
        cycle: CheckBuffers<'_>,
        traj: Trajectory,
        report: Result<SolveReport, OptimError>,
        mut timings: Timings,
        start: Instant,
    ) -> Plan {
        let (n, dt) = (self.settings.formulation.n, self.settings.formulation.dt);
        let p = self.params;
        let LaneStage {
            target_lane,
            v_pre,
            options,
            ..
        } = choice;
        let t3 = Instant::now();
        let CheckBuffers {
            followers,
            speeds,
            answer,
        } = cycle;
        let mut states = std::mem::take(&mut answer.states);
        let mut inputs = std::mem::take(&mut answer.inputs);
        split_into(&traj, n, &mut states, &mut inputs);
        speeds.clear();
        speeds.extend(states.iter().map(|x| x[vehicle::VX]));
        // The scene's predictions with the followers' capped at the plan's speeds
        // (`with_followers`), in the answer's allocations.
        let mut predictions = std::mem::take(&mut answer.predictions);
        predictions.reserve_exact(sc.obstacles.len().saturating_sub(predictions.len()));
        copy_predictions(&mut predictions, sc.obstacles);
        for (o, _) in predictions
            .iter_mut()
            .zip(followers.iter())
            .filter(|(_, &f)| f)
        {
            interaction::yield_to_leader(o, speeds, dt);
        }
        let lim = 1.0 + self.settings.limit_tolerance;
        let near = ((self.settings.near_horizon_s / dt).round() as usize).max(1);
        let check = check_plan(&p, &states, &inputs, &predictions, sc.road.edges(), near);
        let verdict = match &report {
            Ok(r) if !r.status.is_usable() => Err(FallbackReason::Solver(r.status)),
            Err(e) => Err(FallbackReason::SolverInput(e.clone())),
            Ok(r) => {
                let lanes_y = [
                    sc.road.lanes[sc.road.nearest_lane(states[1][vehicle::Y])].center,
                    sc.road.lanes[target_lane].center,
                ];
                if !(check.collision_free() && check.near_limit_ratio <= lim) {
                    Err(FallbackReason::Unsafe(check))
                } else if !safe_stop_after(
                    &p,
                    &self.settings.fallback,
                    &states,
                    &inputs,
                    sc.obstacles,
                    &lanes_y,
                    dt,
                ) {
                    Err(FallbackReason::NoWayOut(check))
                } else {
                    Ok(*r)
                }
            }
        };
        let verdict = match verdict {
            Ok(r) => {
                let optimal = r.status == SolveStatus::Converged
                    && r.max_soft_violation <= self.settings.soft_tolerance;
                // Only a capped (not optimal) solve can be a detour; one that ended on a
                // full step of a converged QP is at that QP's optimum, not cut short.
                let found = (!optimal && !r.full_step)
                    .then(|| {
                        let previous = self
                            .memory
                            .as_ref()
                            .and_then(|m| m.plan.as_ref())
                            .map(|(tp, xs, _)| (*tp, xs.as_slice()));
                        let y_target = sc.road.lanes[target_lane].center;
                        let tol = self.settings.detour_tolerance;
                        detour(&states, &sc.ego, previous, sc.t, dt, y_target, tol)
                    })
                    .flatten();
                match found {
                    Some(reason) => {
                        let plan = self.fallback(
                            sc,
                            reason,
                            target_lane,
                            v_pre.clone(),
                            options.clone(),
                            Some(r),
                            start,
                        );
                        match plan.fallback.as_ref().map(|f| f.kind) {
                            Some(FallbackKind::PreviousPlan) => Err(plan),
                            _ => Ok((r, optimal)),
                        }
                    }
                    None => Ok((r, optimal)),
                }
            }
            Err(reason) => Err(self.fallback(
                sc,
                reason,
                target_lane,
                v_pre.clone(),
                options.clone(),
                report.ok(),
                start,
            )),
        };
        match verdict {
            Ok((r, optimal)) => {
                let status = if optimal {
                    PlanStatus::Optimal
                } else {
                    PlanStatus::Approximate
                };
                timings.check_ms = ms(t3);
                timings.total_ms = ms(start);
                let accel = if self.settings.formulation.continuous_accel {
                    vehicle::AccelProfile::Ramp {
                        start: traj.xk(0)[A_PREV],
                    }
                } else {
                    vehicle::AccelProfile::Held
                };
                let plan = Plan {
                    t: sc.t,
                    dt,
                    states,
                    inputs,
                    accel,
                    target_lane,
                    v_pre,
                    lanes: options,
                    status,
                    fallback: None,
                    solver: Some(r),
                    check,
                    predictions,
                    timings,
                    deadline: None,
                };
                self.remember(sc.t, Some(traj), plan)
            }
            Err(mut plan) => {
                plan.timings.heuristic_ms = timings.heuristic_ms;
                plan.timings.formulation_ms = timings.formulation_ms;
                plan.timings.solve_ms = timings.solve_ms;
                plan.timings.check_ms = ms(t3);
                if matches!(
                    plan.fallback.as_ref().map(|f| &f.reason),
                    Some(FallbackReason::Detour { .. })
                ) {
                    // The stopped iterate is the next cycle's start: real-time iterations go
                    // on refining it while the car follows the previous plan, its acceleration
                    // ramped from the applied one as the solver's plans are.
                    if self.settings.formulation.continuous_accel {
                        plan.accel = vehicle::AccelProfile::Ramp {
                            start: sc.a_prev.clamp(p.a_min, p.a_max),
                        };
                    }
                    self.remember(sc.t, Some(traj), plan)
                } else {
                    self.remember_fallback(sc.t, plan)
                }
            }
        }
    }

    /// Remembers a fallback `plan`: a failed solve is not a warm start; a plan reused from
    /// before keeps its own.
    fn remember_fallback(&mut self, t: f64, plan: Plan) -> Plan {
        let keep = match plan.fallback.as_ref().map(|f| f.kind) {
            Some(FallbackKind::PreviousPlan) => self.memory.as_mut().and_then(|m| m.warm.take()),
            _ => None,
        };
        let m = self.remember(t, None, plan);
        if let (Some(mem), Some(w)) = (self.memory.as_mut(), keep) {
            mem.warm = Some(w);
        }
        m
    }

    /// The previous plan if it is still collision-free and the ego is where it said, else the
    /// emergency stop.
    #[allow(clippy::too_many_arguments)]
    fn fallback(
        &self,
        sc: &Scene<'_>,
        reason: FallbackReason,
        target_lane: usize,
        v_pre: Vec<f64>,
        lanes: Vec<LaneOption>,
        solver: Option<SolveReport>,
        start: Instant,
    ) -> Plan {
        let dt = self.settings.formulation.dt;
        let near = ((self.settings.near_horizon_s / dt).round() as usize).max(1);
        let previous = self
            .memory
            .as_ref()
            .and_then(|m| m.plan.as_ref())
            .map(|(tp, xs, us)| (*tp, xs.as_slice(), us.as_slice()));
        choose_fallback(
            &self.params,
            &self.settings.fallback,
            sc,
            &reason,
            previous,
            target_lane,
            self.settings.followers_yield,
            (self.settings.formulation.n, dt, near),
            1.0 + self.settings.limit_tolerance,
        )
        .into_plan(
            sc.t,
            dt,
            reason,
            target_lane,
            v_pre,
            lanes,
            solver,
            Timings {
                total_ms: ms(start),
                ..Timings::default()
            },
        )
    }

    /// Remembers `plan` and the warm start `warm` as of `t`, in the allocations of what was
    /// remembered before (the warm start replaced becomes the spare for the next).
    fn remember(&mut self, t: f64, warm: Option<Trajectory>, plan: Plan) -> Plan {
        let mut m = self.memory.take().unwrap_or(Memory {
            t,
            warm: None,
            plan: None,
        });
        m.t = t;
        if let Some((_, old)) = std::mem::replace(&mut m.warm, warm.map(|w| (t, w))) {
            self.spare_warm = Some(old);
        }
        // A reused previous plan is that plan, resampled from the ego's state: the plan is
        // kept as it was made, so that the next reuse resamples it (not its resample, whose
        // first state is the ego's) and its position test measures how far the ego has left
        // it since it was made. Resampling the resample again and again moved each first
        // state to the ego while the rest stayed: the test passed while the plan's stop fell
        // behind the ego.
        let reused = matches!(
            plan.fallback.as_ref().map(|f| f.kind),
            Some(FallbackKind::PreviousPlan)
        );
        match m.plan.as_mut() {
            Some(_) if reused => {}
            Some((tp, xs, us)) => {
                *tp = t;
                xs.clone_from(&plan.states);
                us.clone_from(&plan.inputs);
            }
            None => m.plan = Some((t, plan.states.clone(), plan.inputs.clone())),
        }
        self.memory = Some(m);
        plan
    }
}

/// The detour of a capped solve's `states` (see [`PlannerSettings::detour_tolerance`]): their
/// largest distance from `y_target`, when it exceeds the `ego`'s and that of the rest of the
/// `previous` plan (planned at its time, `dt` apart, seen at `t`) by more than `tol`. Without a
/// previous plan there is nothing to prefer, and no detour.
fn detour(
    states: &[State],
    ego: &State,
    previous: Option<(f64, &[State])>,
    t: f64,
    dt: f64,
    y_target: f64,
    tol: f64,
) -> Option<FallbackReason> {
    let off = |x: &State| (x[vehicle::Y] - y_target).abs();
    let deviation = states.iter().map(off).fold(0.0, f64::max);
    let ego = off(ego);
    if deviation <= ego + tol {
        return None;
    }
    let (tp, xs) = previous?;
    let skip = ((t - tp) / dt).floor().max(0.0) as usize;
    let previous = xs.iter().skip(skip).map(off).fold(ego, f64::max);
    (deviation > previous + tol).then_some(FallbackReason::Detour {
        deviation,
        previous,
    })
}

/// Checks a scene as both planners need it (the IA planner and the baseline): finite time,
/// a road with valid lanes, a finite ego state with `0 ≤ vx ≤ vx_max`, a finite previous
/// acceleration, a desired speed in (0, 100] m/s, a route lane on the road, and obstacle
/// predictions of `n + 1` steps.
pub(crate) fn validate_scene(
    params: &VehicleParams,
    n: usize,
    sc: &Scene<'_>,
) -> Result<(), PlanError> {
    if !sc.t.is_finite() {
        return Err(invalid("t", sc.t, "must be finite"));
    }
    if sc.road.lanes.is_empty() {
        return Err(PlanError::Road("the road has no lanes".into()));
    }
    for (i, l) in sc.road.lanes.iter().enumerate() {
        if !(l.center.is_finite() && l.width > 0.0 && l.width.is_finite()) {
            return Err(PlanError::Road(format!(
                "lane {i} has centre {} and width {}; both must be finite, the width positive",
                l.center, l.width
            )));
        }
    }
    const NAMES: [&str; vehicle::NX] = ["x", "y", "heading", "steer", "vx", "vy", "yaw_rate"];
    for (i, &v) in sc.ego.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(&format!("ego.{}", NAMES[i]), v, "must be finite"));
        }
    }
    let vx = sc.ego[vehicle::VX];
    if !(0.0..=params.vx_max).contains(&vx) {
        return Err(invalid(
            "ego.vx",
            vx,
            format!("must lie in [0, vx_max = {}] m/s", params.vx_max),
        ));
    }
    if !sc.a_prev.is_finite() {
        return Err(invalid("a_prev", sc.a_prev, "must be finite"));
    }
    if !(sc.desired_speed > 0.0 && sc.desired_speed <= 100.0) {
        return Err(invalid(
            "desired_speed",
            sc.desired_speed,
            "must lie in (0, 100] m/s",
        ));
    }
    if let Some(r) = sc.route_lane {
        if r >= sc.road.lanes.len() {
            return Err(invalid(
                "target_lane",
                r as f64,
                format!("must be a lane index below {}", sc.road.lanes.len()),
            ));
        }
    }
    validate_obstacles(sc.obstacles, n)?;
    Ok(())
}

/// Which obstacles of the scene follow the ego in `lane` (all false unless `enabled`).
pub(crate) fn followers_of(
    params: &VehicleParams,
    sc: &Scene<'_>,
    lane: usize,
    enabled: bool,
) -> Vec<bool> {
    let mut dst = Vec::with_capacity(sc.obstacles.len());
    followers_into(params, sc, lane, enabled, &mut dst);
    dst
}

/// [`followers_of`] written into `dst`, in its allocation.
fn followers_into(
    params: &VehicleParams,
    sc: &Scene<'_>,
    lane: usize,
    enabled: bool,
    dst: &mut Vec<bool>,
) {
    let ego_x = crate::geometry::Rect::ego(params, &sc.ego).cx;
    interaction::followers_into(sc.obstacles, sc.road.lanes[lane], ego_x, enabled, dst);
}

/// How far ahead a prediction's position decides the lane a car is going to \[s\] (see
/// [`cap_uncertainty`]).
pub const LANE_OF_ARRIVAL_S: f64 = 2.0;

/// The obstacles with each position covariance scaled down so that σx ≤ `cap_x` and
/// σy ≤ `cap_y` (σxy scaled with them, so it stays positive semi-definite).
///
/// The lateral mean is also kept between where the car is now and the centre of the lane it
/// is predicted to be in [`LANE_OF_ARRIVAL_S`] from now: traffic ends its lane changes in a
/// lane, and a prediction that carries a lateral speed on past that lane's centre puts the car
/// in the next lane or beside the road. Two cases it fixes: a car cutting in from the left,
/// predicted on towards the right edge, left the ego no room but the shoulder (interactive E2
/// seed 4); a car finishing its change into the middle lane with its heading still 0.02 rad
/// off was predicted on into the ego's lane behind it, and the plan swerved across two lanes
/// to let it pass (SUMO seed 3). A car that starts a lane change is predicted into the new
/// lane once its predicted position at that time is nearer to the new lane's centre.
/// Written into `out` (its allocations reused).
fn cap_uncertainty(
    obstacles: &[ObstaclePrediction],
    cap_x: f64,
    cap_y: f64,
    road: &Road,
    dt: f64,
    out: &mut Vec<ObstaclePrediction>,
) {
    let (cx2, cy2) = (cap_x * cap_x, cap_y * cap_y);
    copy_predictions(out, obstacles);
    out.iter_mut().for_each(|o| {
        let n = o.poses.len();
        if n > 1 {
            let y0 = o.poses[0][1];
            let k = ((LANE_OF_ARRIVAL_S / dt).round() as usize).clamp(1, n - 1);
            let c = road.lanes[road.nearest_lane(o.poses[k][1])].center;
            let (lo, hi) = (y0.min(c), y0.max(c));
            for q in &mut o.poses[1..] {
                q[1] = q[1].clamp(lo, hi);
            }
        }
        for c in &mut o.cov {
            let (sx, sy) = (c[0].min(cx2), c[2].min(cy2));
            let scale = if c[0] > 0.0 && c[2] > 0.0 {
                ((sx * sy) / (c[0] * c[2])).sqrt()
            } else {
                1.0
            };
            *c = [sx, c[1] * scale, sy];
        }
    });
}

pub(crate) fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The vehicle states and inputs of an NLP trajectory (dropping the augmented entry), written
/// into `states` and `inputs`.
fn split_into(traj: &Trajectory, n: usize, states: &mut Vec<State>, inputs: &mut Vec<Input>) {
    states.clear();
    states.extend((0..=n).map(|k| {
        let mut x = [0.0; vehicle::NX];
        x.copy_from_slice(&traj.xk(k)[..A_PREV]);
        x
    }));
    inputs.clear();
    inputs.extend((0..n).map(|k| [traj.uk(k)[vehicle::GAMMA], traj.uk(k)[vehicle::ACCEL]]));
}

/// A plan at `t` through `states` (0.5 s apart, braking at 1 m/s²), from the optimiser or,
/// with `fallback`, of that kind: for the planners' unit tests.
#[cfg(test)]
pub(crate) fn plan_for_tests(t: f64, states: Vec<State>, fallback: Option<FallbackKind>) -> Plan {
    let inputs = vec![[0.0, -1.0]; states.len().saturating_sub(1)];
    Plan {
        t,
        dt: 0.5,
        states,
        inputs,
        accel: vehicle::AccelProfile::Held,
        target_lane: 0,
        v_pre: Vec::new(),
        lanes: Vec::new(),
        status: if fallback.is_some() {
            PlanStatus::Fallback
        } else {
            PlanStatus::Optimal
        },
        fallback: fallback.map(|kind| FallbackInfo {
            kind,
            reason: FallbackReason::TooSlow,
        }),
        solver: None,
        check: PlanCheck {
            finite: true,
            min_gap: 1.0,
            road_margin: 1.0,
            slip_ratio: 0.0,
            rollover_ratio: 0.0,
            near_limit_ratio: 0.0,
        },
        predictions: Vec::new(),
        timings: Timings::default(),
        deadline: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(ys: &[f64]) -> Vec<State> {
        ys.iter()
            .map(|&y| {
                let mut x = [0.0; vehicle::NX];
                x[vehicle::Y] = y;
                x
            })
            .collect()
    }

    fn plan_at(t: f64, ys: &[f64], fallback: Option<FallbackKind>) -> Plan {
        plan_for_tests(t, path(ys), fallback)
    }

    #[test]
    fn a_reused_previous_plan_is_remembered_as_it_was_made() {
        let mut planner = Planner::new(VehicleParams::default(), PlannerSettings::default())
            .expect("default planner");
        let remembered = |p: &Planner| {
            let (t, xs, _) = p.memory.as_ref().and_then(|m| m.plan.clone()).unwrap();
            (t, xs[1][vehicle::Y])
        };
        planner.remember(0.0, None, plan_at(0.0, &[2.0, 2.1, 2.2], None));
        // Reused twice: the plan made at 0 s stays the one to resample.
        for t in [0.1, 0.2] {
            let reused = plan_at(t, &[2.0, 2.5, 2.6], Some(FallbackKind::PreviousPlan));
            planner.remember_fallback(t, reused);
            assert_eq!(remembered(&planner), (0.0, 2.1), "at {t} s");
            assert_eq!(planner.memory.as_ref().unwrap().t, t);
        }
        // Any other plan replaces it.
        let brake = plan_at(0.3, &[2.0, 2.7, 2.8], Some(FallbackKind::Brake));
        planner.remember_fallback(0.3, brake);
        assert_eq!(remembered(&planner), (0.3, 2.7));
    }

    #[test]
    fn a_capped_plan_that_strays_further_than_the_ego_and_the_previous_plan_is_a_detour() {
        let ego = path(&[1.8])[0];
        let keeping = path(&[1.8, 1.9, 2.0, 2.0]);
        let weaving = path(&[1.8, 2.3, 3.0, 2.0]);
        let previous = (0.0, keeping.as_slice());
        // Back towards the centre: no detour, with or without a previous plan.
        assert!(detour(&keeping, &ego, Some(previous), 0.1, 0.1, 2.0, 0.1).is_none());
        // Out to 1.0 m from the centre against 0.2 m: a detour, with both distances.
        match detour(&weaving, &ego, Some(previous), 0.1, 0.1, 2.0, 0.1) {
            Some(FallbackReason::Detour {
                deviation,
                previous,
            }) => {
                assert!((deviation - 1.0).abs() < 1e-12);
                assert!((previous - 0.2).abs() < 1e-12);
            }
            other => panic!("expected a detour, got {other:?}"),
        }
        // A previous plan that went as far (a manoeuvre under way) allows it; so does none.
        let wide = path(&[1.8, 2.5, 3.0, 2.0]);
        assert!(detour(&weaving, &ego, Some((0.0, &wide)), 0.1, 0.1, 2.0, 0.1).is_none());
        assert!(detour(&weaving, &ego, None, 0.1, 0.1, 2.0, 0.1).is_none());
        // Only the part of the previous plan still ahead counts.
        let passed = path(&[3.0, 2.0, 2.0, 2.0]);
        assert!(detour(&weaving, &ego, Some((0.0, &passed)), 0.1, 0.1, 2.0, 0.1).is_some());
        // The tolerance: within it of the ego's own distance is not a detour.
        let near = path(&[1.8, 1.71, 2.0]);
        assert!(detour(&near, &ego, Some(previous), 0.1, 0.1, 2.0, 0.1).is_none());
    }
}
