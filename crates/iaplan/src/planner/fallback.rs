//! What the planner returns when the optimiser has no safe plan: the previous plan if it is
//! still collision-free, else a lane-keeping emergency stop within the car's limits; and the
//! independent check that decides it.

use iaplan_optim::SolveReport;

use super::{
    check_fields, followers_of, invalid, Allowed, FallbackInfo, FallbackKind, FallbackReason,
    LaneOption, Plan, PlanError, PlanStatus, Scene, Timings,
};
use crate::geometry::Rect;
use crate::predict::interaction::with_followers;
use crate::predict::ObstaclePrediction;
use crate::scene::RoadEdges;
use crate::vehicle::{self, Discretisation, Input, State, VehicleParams};

/// How the emergency stop brakes and steers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallbackSettings {
    /// Deceleration of the emergency stop, a positive magnitude \[m/s²\]. Default 4 (firm,
    /// well inside the default braking capability of 6 m/s²; must not exceed
    /// [`VehicleParams::a_brake_max`]). When the stop at this deceleration is not
    /// collision-free, the stop at `a_brake_max` is used if it keeps a larger gap.
    pub decel: f64,
    /// Rate at which the deceleration builds up \[m/s³\]. Default 8.
    pub jerk: f64,
    /// Look-ahead time of the lane-keeping pure-pursuit law \[s\]. Default 1.5.
    pub lookahead_s: f64,
    /// Shortest look-ahead distance \[m\]. Default 8.
    pub min_lookahead_m: f64,
    /// The previous plan is reused only when the ego is within this distance of where that
    /// plan put it now \[m\]. Default 1.
    pub reuse_position_tol: f64,
    /// … and within this speed of it \[m/s\]. Default 1.
    pub reuse_speed_tol: f64,
    /// The way out a plan must leave ([`safe_stop_after`]): the stop at `a_brake_max` from
    /// the plan's state one step on keeps at least this gap to every car ahead \[m\].
    /// Default 1.
    pub stop_margin_m: f64,
    /// The deceleration a car ahead may brake at, from now on, that the way out must also
    /// survive (a positive magnitude \[m/s²\]; the car keeps to its predicted path but gets
    /// no further than braking at this from its predicted speed takes it). Default 8, a
    /// car's hard braking on a dry road. The predictions alone carry a leader on at its
    /// speed: a plan 0.6 s behind it passes them, and the leader braking hard is then hit
    /// at any deceleration the ego has.
    pub lead_decel: f64,
    /// Whether the way out a plan must leave ([`safe_stop_after`]) must also survive every
    /// car ahead braking at `lead_decel` from now (a responsibility-style following gap).
    /// Default false: the way out is judged against the predictions only, and `lead_decel`
    /// is used by the emergency stop's choice of deceleration. Switched on, the planner
    /// falls back wherever it follows closer than that gap, which dense traffic does at
    /// every cut-in: 18 of 200 dense scenes of `tests/planner_suite.rs` start with such a
    /// car ahead and get the emergency stop instead of a plan.
    pub way_out_leader_braking: bool,
    /// Before the emergency stop, the fallback tries braking in lane at 1, 2, … m/s² up to
    /// this deceleration (a positive magnitude \[m/s²\]; 0 = never), with the acceleration
    /// ramping continuously from the one being driven at [`Self::comfort_jerk`]: the gentlest
    /// of these that passes the same check as a plan (collision-free against the
    /// predictions, within the limits, with a way out) is returned ([`comfort_brake`]).
    /// Default 3. A car that cuts in close ahead while the solver's plan fails the check
    /// then gets a braking plan as hard as needed instead of the stop.
    pub comfort_decel: f64,
    /// Jerk of that braking \[m/s³\]. Default 2.
    pub comfort_jerk: f64,
    /// Whether the braking and the emergency stop may keep to the lane the plan was heading
    /// for when the ego's body is already over the line into it and moving towards it (the
    /// next lane only). Default
    /// true: the one that stays clear of the cars longer is taken, the ego's own lane on a
    /// tie (for the braking: the gentlest that passes, the own lane first). Before, both
    /// always steered back to the lane nearest the ego's centre, which in the middle of a
    /// change away from a stopped car is that car's lane (soak scene 696: back from 1.7 m
    /// across at 14 m/s into the car stopped 14 m ahead).
    pub stop_in_target_lane: bool,
    /// When no braking up to [`Self::comfort_decel`] passes, brake at [`Self::decel`] with
    /// the acceleration ramping continuously at [`Self::jerk`] (the emergency stop's own
    /// figures) and use it if it passes the same check, before the previous plan and the
    /// stop. Default false. The stop holds each interval's acceleration, so its first
    /// interval jumps to `decel` at once: a car cutting in 60 m ahead while braking hard
    /// (predicted on to a stop) met a 3–4 m/s² step, 310 and 400 m/s³ at the 10 ms control
    /// rate (`e2 --traffic interactive`, seeds 56 and 79), where this brake reaches the same
    /// deceleration within the interval: on, the interactive RMS jerk over seeds 0..100 fell
    /// from 0.445 to 0.379 m/s³ (the paper's E2 unchanged), and the soak's scenes 0..1000 had
    /// 22 at-fault scenes against 25; but all 10 000 scenes had 253 against 213. The brake
    /// passes the check against the predictions alone, where the stop it replaces brakes at
    /// `a_brake_max` when a car ahead braking at [`Self::lead_decel`] would catch the firm
    /// stop, which is what the soak's braking leaders do.
    pub firm_brake: bool,
}

impl FallbackSettings {
    /// Checks every field for the vehicle `params` (the deceleration within its braking
    /// capability); the error names the first bad one.
    pub fn validate(&self, params: &VehicleParams) -> Result<(), PlanError> {
        if !(self.decel > 0.0 && self.decel <= params.a_brake_max) {
            return Err(invalid(
                "fallback.decel",
                self.decel,
                format!("must lie in (0, a_brake_max = {}] m/s²", params.a_brake_max),
            ));
        }
        if !(self.comfort_decel >= 0.0 && self.comfort_decel <= params.a_brake_max) {
            return Err(invalid(
                "fallback.comfort_decel",
                self.comfort_decel,
                format!("must lie in [0, a_brake_max = {}] m/s²", params.a_brake_max),
            ));
        }
        check_fields(
            "fallback.",
            Allowed::Positive,
            &[
                ("comfort_jerk", self.comfort_jerk),
                ("stop_margin_m", self.stop_margin_m),
                ("lead_decel", self.lead_decel),
                ("jerk", self.jerk),
                ("lookahead_s", self.lookahead_s),
                ("min_lookahead_m", self.min_lookahead_m),
            ],
        )
    }
}

impl Default for FallbackSettings {
    fn default() -> Self {
        Self {
            decel: 4.0,
            jerk: 8.0,
            lookahead_s: 1.5,
            min_lookahead_m: 8.0,
            reuse_position_tol: 1.0,
            reuse_speed_tol: 1.0,
            stop_margin_m: 1.0,
            lead_decel: 8.0,
            way_out_leader_braking: false,
            comfort_decel: 3.0,
            comfort_jerk: 2.0,
            stop_in_target_lane: true,
            firm_brake: false,
        }
    }
}

/// The independent check of a plan against the predictions it was made for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanCheck {
    /// Every state and input is finite.
    pub finite: bool,
    /// Smallest separating-axis gap between the ego's rectangle and any obstacle's rectangle
    /// at its predicted mean pose, over steps 1..=n \[m\] (negative = overlap; +∞ without
    /// obstacles).
    pub min_gap: f64,
    /// Smallest distance of any ego rectangle corner inside the road edges over steps 1..=n
    /// \[m\] (negative = off the road).
    pub road_margin: f64,
    /// Largest slip angle over the limit's value, over steps 1..=n (≤ 1 = within the limit).
    pub slip_ratio: f64,
    /// Largest lateral acceleration over the rollover limit, over steps 1..=n (≤ 1 = within
    /// the limit).
    pub rollover_ratio: f64,
    /// The larger of the slip and rollover ratios over the near steps 1..=`near_steps` (the
    /// part of the plan the car will follow before the next few plans replace it).
    pub near_limit_ratio: f64,
}

impl PlanCheck {
    /// No rectangle overlap and every corner on the road.
    pub fn collision_free(&self) -> bool {
        self.finite && self.min_gap > 0.0 && self.road_margin >= 0.0
    }
}

/// Checks `states` (CG states at `t_k`, `k = 0..=n`) against the obstacles' predicted mean
/// rectangles at the same steps, the road edges, and the slip and rollover limits (over the
/// whole plan and over its first `near_steps` steps). Uses the rectangle geometry only,
/// nothing of the optimiser.
pub fn check_plan(
    p: &VehicleParams,
    states: &[State],
    inputs: &[Input],
    obstacles: &[ObstaclePrediction],
    road: RoadEdges,
    near_steps: usize,
) -> PlanCheck {
    let finite = states
        .iter()
        .flatten()
        .chain(inputs.iter().flatten())
        .all(|v| v.is_finite());
    let mut c = PlanCheck {
        finite,
        min_gap: f64::INFINITY,
        road_margin: f64::INFINITY,
        slip_ratio: 0.0,
        rollover_ratio: 0.0,
        near_limit_ratio: 0.0,
    };
    if !finite {
        c.min_gap = f64::NEG_INFINITY;
        c.road_margin = f64::NEG_INFINITY;
        c.near_limit_ratio = f64::INFINITY;
        return c;
    }
    // Step 0 is the measured state, not planned: only the steps after it are judged.
    for (k, x) in states.iter().enumerate().skip(1) {
        if x[vehicle::VX] >= p.vx_min {
            let [af, ar] = vehicle::slip_angles(p, x);
            c.slip_ratio = c
                .slip_ratio
                .max(af.abs() / p.alpha_f_max)
                .max(ar.abs() / p.alpha_r_max);
            let roll = vehicle::lateral_accel(p, x).abs() / p.rollover_limit();
            let slip = (af.abs() / p.alpha_f_max).max(ar.abs() / p.alpha_r_max);
            c.rollover_ratio = c.rollover_ratio.max(roll);
            if k <= near_steps {
                c.near_limit_ratio = c.near_limit_ratio.max(roll).max(slip);
            }
        }
        let _ = k;
        let ego = Rect::ego(p, x);
        let (lo, hi) = ego.y_extent();
        c.road_margin = c.road_margin.min(lo - road.y_min).min(road.y_max - hi);
        for o in obstacles {
            if let Some(r) = rect_at(o, k) {
                c.min_gap = c.min_gap.min(ego.gap(&r));
            }
        }
    }
    c
}

/// Whether the ego rectangle at `x` overlaps any obstacle at its current (k = 0) pose.
pub fn in_collision(p: &VehicleParams, x: &State, obstacles: &[ObstaclePrediction]) -> bool {
    let ego = Rect::ego(p, x);
    obstacles
        .iter()
        .any(|o| rect_at(o, 0).is_some_and(|r| ego.overlaps(&r)))
}

/// The rectangle of `o` at its pose `[x, y, θ]`.
fn rect_of(o: &ObstaclePrediction, [cx, cy, heading]: [f64; 3]) -> Rect {
    Rect {
        cx,
        cy,
        heading,
        length: o.length,
        width: o.width,
    }
}

/// The rectangle of `o` at its step `k` pose, if the prediction reaches it.
fn rect_at(o: &ObstaclePrediction, k: usize) -> Option<Rect> {
    o.poses.get(k).map(|&pose| rect_of(o, pose))
}

/// A lane-keeping emergency stop from `x0`: the deceleration builds up from `a_prev` at
/// [`FallbackSettings::jerk`] to [`FallbackSettings::decel`] and is held until standstill;
/// the steering follows a pure-pursuit law towards the centre line `lane_y` (look-ahead
/// `max(min_lookahead_m, lookahead_s·v)`), rate-limited by `γ_max` and bounded by `δ_max`.
///
/// Above `vx_min + 1` the dynamic model is integrated (with the substeps its speed needs);
/// below it the model is not valid, and the car is continued kinematically straight along
/// its heading with the steering, lateral velocity and yaw rate set to zero. Returns the
/// `n + 1` states and `n` inputs; every value is finite for finite input.
pub fn emergency_stop(
    p: &VehicleParams,
    x0: &State,
    a_prev: f64,
    lane_y: f64,
    n: usize,
    dt: f64,
    s: &FallbackSettings,
) -> (Vec<State>, Vec<Input>) {
    stop_plan(p, x0, a_prev, lane_y, n, dt, s, false)
}

/// The states and inputs of [`stop_steps`] with or without the `ramp`, collected.
#[allow(clippy::too_many_arguments)]
fn stop_plan(
    p: &VehicleParams,
    x0: &State,
    a_prev: f64,
    lane_y: f64,
    n: usize,
    dt: f64,
    s: &FallbackSettings,
    ramp: bool,
) -> (Vec<State>, Vec<Input>) {
    let mut states = Vec::with_capacity(n + 1);
    let mut inputs = Vec::with_capacity(n);
    states.push(*x0);
    stop_steps(p, x0, a_prev, lane_y, n, dt, s, ramp, |_, u, x| {
        inputs.push(*u);
        states.push(*x);
        true
    });
    (states, inputs)
}

/// A lane-keeping brake from `x0` at up to `decel` \[m/s²\]: the acceleration ramps
/// continuously (first-order hold, [`vehicle::AccelProfile::Ramp`] from `a_prev`) towards
/// `−decel` at `jerk` \[m/s³\] and is then held, down to standstill at most; the steering
/// as in [`emergency_stop`]. Input `k` is the acceleration at the end of interval `k`.
/// Returns the `n + 1` states and `n` inputs.
#[allow(clippy::too_many_arguments)]
pub fn comfort_brake(
    p: &VehicleParams,
    x0: &State,
    a_prev: f64,
    lane_y: f64,
    n: usize,
    dt: f64,
    decel: f64,
    jerk: f64,
    s: &FallbackSettings,
) -> (Vec<State>, Vec<Input>) {
    let s = FallbackSettings { decel, jerk, ..*s };
    stop_plan(p, x0, a_prev, lane_y, n, dt, &s, true)
}

/// One step of `dt` straight along the heading of `x` from speed `v` at acceleration `a`,
/// wheels straight and no sideways motion: how a stop continues below the speeds the dynamic
/// model handles.
fn straight_step(x: &State, v: f64, a: f64, dt: f64) -> State {
    let mut y = *x;
    let (sn, cs) = x[vehicle::THETA].sin_cos();
    let ds = v * dt + 0.5 * a * dt * dt;
    y[vehicle::X] += ds * cs;
    y[vehicle::Y] += ds * sn;
    y[vehicle::DELTA] = 0.0;
    y[vehicle::VX] = (v + a * dt).max(0.0);
    y[vehicle::VY] = 0.0;
    y[vehicle::R] = 0.0;
    y
}

/// The steps of [`emergency_stop`] (held inputs) or, with `ramp`, of [`comfort_brake`]
/// (ramped inputs) without storing them: `visit(k, u_k, x_{k+1})` for `k = 0..n`, stopping
/// early when it returns false. Allocates nothing.
#[allow(clippy::too_many_arguments)]
fn stop_steps(
    p: &VehicleParams,
    x0: &State,
    a_prev: f64,
    lane_y: f64,
    n: usize,
    dt: f64,
    s: &FallbackSettings,
    ramp: bool,
    mut visit: impl FnMut(usize, &Input, &State) -> bool,
) {
    let decel = s.decel.min(p.a_brake_max).max(0.0);
    let mut x = *x0;
    // A measured steering angle beyond the car's limit (a request may carry up to π/2) is
    // held at the limit: integrated at speed it made the stop's states overflow to NaN.
    x[vehicle::DELTA] = x[vehicle::DELTA].clamp(-p.delta_max, p.delta_max);
    let mut a = if ramp {
        a_prev.clamp(-p.a_brake_max, p.a_max)
    } else {
        a_prev.clamp(-decel, p.a_max)
    };
    for k in 0..n {
        let v = x[vehicle::VX].max(0.0);
        let a_start = a;
        // The mean acceleration over the interval, which sets the speed at its end.
        let mean = if ramp {
            // Towards −decel from either side at the jerk, then held.
            a += (-decel - a).clamp(-s.jerk * dt, s.jerk * dt);
            if v + 0.5 * (a_start + a) * dt < 0.0 {
                a = (-2.0 * v / dt - a_start).clamp(-p.a_brake_max, 0.0);
            }
            0.5 * (a_start + a)
        } else {
            a = (a - s.jerk * dt).max(-decel);
            if v + a * dt < 0.0 {
                a = -v / dt;
            }
            a
        };
        let dynamic = v > p.vx_min + 1.0 && v + mean * dt >= p.vx_min;
        let gamma = if dynamic {
            let look = (s.lookahead_s * v).max(s.min_lookahead_m);
            let (sn, cs) = x[vehicle::THETA].sin_cos();
            let ly = -look * sn + (lane_y - x[vehicle::Y]) * cs;
            let kappa = 2.0 * ly / (look * look);
            let delta_d = (p.wheelbase() * kappa)
                .atan()
                .clamp(-p.delta_max, p.delta_max);
            ((delta_d - x[vehicle::DELTA]) / dt).clamp(-p.gamma_max, p.gamma_max)
        } else {
            0.0
        };
        let u = [gamma, a];
        x = if dynamic {
            let d = Discretisation::for_speed(p, v + mean.min(a) * dt - 1.0, dt);
            if ramp {
                vehicle::step_ramp(p, &d, &x, &u, a_start)
            } else {
                vehicle::step(p, &d, &x, &u)
            }
        } else {
            straight_step(&x, v, mean, dt)
        };
        if !visit(k, &u, &x) {
            return;
        }
    }
}

/// The pose of `o` at step `j` (steps of `dt`) had it started braking at `decel` at step 0:
/// on its predicted path, but no further along it than braking from the speed of its first
/// predicted interval takes it (the predicted pose itself when that is nearer). Allocates
/// nothing.
fn braked_pose(o: &ObstaclePrediction, j: usize, dt: f64, decel: f64) -> Option<[f64; 3]> {
    let poses = &o.poses;
    let last = *poses.get(j)?;
    if j == 0 || !(decel > 0.0 && dt > 0.0) {
        return Some(last);
    }
    let dist = |a: &[f64; 3], b: &[f64; 3]| (b[0] - a[0]).hypot(b[1] - a[1]);
    let v0 = dist(&poses[0], &poses[1]) / dt;
    let t = j as f64 * dt;
    let reach = if t < v0 / decel {
        v0 * t - 0.5 * decel * t * t
    } else {
        0.5 * v0 * v0 / decel
    };
    let mut s = 0.0;
    for w in poses[..=j].windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let seg = dist(a, b);
        if s + seg >= reach {
            let f = if seg > 0.0 { (reach - s) / seg } else { 0.0 };
            return Some([
                a[0] + f * (b[0] - a[0]),
                a[1] + f * (b[1] - a[1]),
                a[2] + f * (b[2] - a[2]),
            ]);
        }
        s += seg;
    }
    Some(last)
}

/// The smaller gap of the ego rectangle `ego` at step `j` to `o`, at its predicted pose and
/// at its pose had it braked at `lead_decel` from step 0 ([`braked_pose`]); +∞ past the
/// prediction.
fn gap_to_braking(ego: &Rect, o: &ObstaclePrediction, j: usize, dt: f64, lead_decel: f64) -> f64 {
    match (o.poses.get(j), braked_pose(o, j, dt, lead_decel)) {
        (Some(&pose), Some(braked)) => ego.gap(&rect_of(o, pose)).min(ego.gap(&rect_of(o, braked))),
        _ => f64::INFINITY,
    }
}

/// Whether obstacle `o` is ahead of the ego state `x` at its step `j` pose: its centre ahead of
/// the ego's centre along the ego's heading.
fn is_ahead(x: &State, o: &ObstaclePrediction, j: usize) -> bool {
    let (sn, cs) = x[vehicle::THETA].sin_cos();
    o.poses
        .get(j)
        .is_some_and(|&[ox, oy, _]| (ox - x[vehicle::X]) * cs + (oy - x[vehicle::Y]) * sn > 0.0)
}

/// How the stop `states` (at steps of `dt` from the predictions' start) fares against the
/// cars: the first step (of `1..states.len()`, else `states.len()`) at which it touches a car
/// where `predictions` have it, or comes within `margin` of one that is ahead of its first
/// state where `obstacles` have it or had it braked at `lead_decel` from now
/// ([`gap_to_braking`]); and its smallest gap to those cars ahead at that step (at its last
/// step when it never falls short; +∞ without any car ahead). A stop that falls short later,
/// or as late with a larger gap to the cars ahead there, is the better one: the gap of an
/// overlap is bounded by the cars' widths (the smallest gap over a whole stop that runs into
/// a car is about the same at 4 m/s² and 6), and the smallest gap to any car is often one
/// alongside in the next lane, the same for every stop.
fn stop_outcome(
    p: &VehicleParams,
    states: &[State],
    predictions: &[ObstaclePrediction],
    obstacles: &[ObstaclePrediction],
    dt: f64,
    lead_decel: f64,
    margin: f64,
) -> (usize, f64) {
    let Some(x0) = states.first() else {
        return (0, f64::INFINITY);
    };
    let mut gap_there = f64::INFINITY;
    for (k, x) in states.iter().enumerate().skip(1) {
        let ego = Rect::ego(p, x);
        let hits = predictions
            .iter()
            .any(|o| rect_at(o, k).is_some_and(|r| ego.overlaps(&r)));
        gap_there = obstacles
            .iter()
            .filter(|o| is_ahead(x0, o, 0))
            .map(|o| gap_to_braking(&ego, o, k, dt, lead_decel))
            .fold(f64::INFINITY, f64::min);
        if hits || gap_there < margin {
            return (k, gap_there);
        }
    }
    (states.len(), gap_there)
}

/// Whether the plan `states`/`inputs` (on the grid `dt`, made for `obstacles`' predictions)
/// leaves a way out: the emergency stop at `a_brake_max` that starts from the plan's state
/// one step on (after its first input) and steers to one of `lanes_y` keeps at least
/// [`FallbackSettings::stop_margin_m`] to every obstacle ahead of the ego, over the rest of
/// the horizon, where it is predicted (and, with
/// [`FallbackSettings::way_out_leader_braking`], also where it would be had it started
/// braking at [`FallbackSettings::lead_decel`] now). A plan that is collision-free over its horizon may
/// still end too fast and too close to a car that the predictions have stopping, or follow a
/// car too closely to stop when it brakes: the next cycles could then no longer stop short.
/// Only the obstacles ahead of the ego where the stop starts count (centre ahead of the ego's
/// centre along its heading): one that comes from behind or beside into the stopping ego is
/// not the ego's doing, and whether it brakes is not modelled. Allocates nothing.
pub fn safe_stop_after(
    p: &VehicleParams,
    fs: &FallbackSettings,
    states: &[State],
    inputs: &[Input],
    obstacles: &[ObstaclePrediction],
    lanes_y: &[f64],
    dt: f64,
) -> bool {
    let n = inputs.len();
    if n < 2 || states.len() != n + 1 {
        return true;
    }
    let hard = FallbackSettings {
        decel: p.a_brake_max,
        ..*fs
    };
    let x1 = states[1];
    let a1 = inputs[0][vehicle::ACCEL];
    // No deceleration: the car stays where it is predicted ([`braked_pose`]).
    let lead_decel = if fs.way_out_leader_braking {
        fs.lead_decel
    } else {
        0.0
    };
    lanes_y.iter().any(|&lane_y| {
        let mut clear = true;
        stop_steps(p, &x1, a1, lane_y, n - 1, dt, &hard, false, |k, _, x| {
            let ego = Rect::ego(p, x);
            clear = obstacles.iter().all(|o| {
                !is_ahead(&x1, o, 1)
                    || gap_to_braking(&ego, o, k + 2, dt, lead_decel) >= fs.stop_margin_m
            });
            clear
        });
        clear
    })
}

/// The previous plan (`states`, `inputs` at steps of `dt`) seen `elapsed` seconds later:
/// states interpolated linearly at `elapsed + k·dt`, each input the mean of the previous
/// inputs over its interval `[elapsed + k·dt, elapsed + (k+1)·dt]`; beyond the previous horizon the car is simulated on with zero steering rate and
/// no acceleration above zero. Returns `None` when `elapsed` is negative or not within the
/// previous horizon.
pub fn resample_plan(
    p: &VehicleParams,
    states: &[State],
    inputs: &[Input],
    dt: f64,
    elapsed: f64,
) -> Option<(Vec<State>, Vec<Input>)> {
    let n = inputs.len();
    if n == 0 || states.len() != n + 1 || !(0.0..n as f64 * dt).contains(&elapsed) {
        return None;
    }
    let shift = elapsed / dt;
    let mut xs: Vec<State> = Vec::with_capacity(n + 1);
    let mut us: Vec<Input> = Vec::with_capacity(n);
    for k in 0..=n {
        let src = k as f64 + shift;
        if src <= n as f64 {
            let i = (src.floor() as usize).min(n);
            let j = (i + 1).min(n);
            let w = src - i as f64;
            let mut x = states[i];
            for (m, v) in x.iter_mut().enumerate() {
                *v += w * (states[j][m] - states[i][m]);
            }
            xs.push(x);
        } else {
            let prev = xs[k - 1];
            let u = us[k - 1];
            let v = prev[vehicle::VX].max(0.0);
            let a = u[vehicle::ACCEL].min(0.0).max(-v / dt);
            if v > p.vx_min + 1.0 && v + a * dt >= p.vx_min {
                let d = Discretisation::for_speed(p, v + a * dt - 1.0, dt);
                xs.push(vehicle::step(p, &d, &prev, &u));
            } else {
                // Below the dynamic model's speeds (a previous stop ends at standstill, where
                // the model divides by zero): on straight along the heading, as the
                // emergency stop continues.
                xs.push(straight_step(&prev, v, a, dt));
            }
        }
        if k < n {
            // The mean of the previous inputs over the new interval `[src, src + 1]`: the
            // input of the interval containing `src` alone would never move on when a plan
            // is resampled again every cycle (0.1 s is a fifth of an interval), and a stop
            // that ramps to a harder braking would be followed at its first acceleration.
            let at = |i: usize| {
                if i < n {
                    inputs[i]
                } else {
                    [0.0, inputs[n - 1][vehicle::ACCEL].min(0.0)]
                }
            };
            let i = src.floor() as usize;
            let w = src - i as f64;
            let (a, b) = (at(i), at(i + 1));
            us.push([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]);
        }
    }
    Some((xs, us))
}

/// What [`choose_fallback`] returns: the kind, the plan, its check and the predictions it
/// was checked against.
#[derive(Debug, Clone)]
pub(crate) struct FallbackChoice {
    pub kind: FallbackKind,
    pub accel: vehicle::AccelProfile,
    pub states: Vec<State>,
    pub inputs: Vec<Input>,
    pub check: PlanCheck,
    pub predictions: Vec<ObstaclePrediction>,
}

impl FallbackChoice {
    /// The fallback [`Plan`] of a cycle at `t` on the grid `dt`: status
    /// [`PlanStatus::Fallback`], with why (`reason`), what the stages before had found (the
    /// target lane, `v_pre`, the lanes scored and the solver's report) and the timings.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn into_plan(
        self,
        t: f64,
        dt: f64,
        reason: FallbackReason,
        target_lane: usize,
        v_pre: Vec<f64>,
        lanes: Vec<LaneOption>,
        solver: Option<SolveReport>,
        timings: Timings,
    ) -> Plan {
        Plan {
            t,
            dt,
            states: self.states,
            inputs: self.inputs,
            accel: self.accel,
            target_lane,
            v_pre,
            lanes,
            status: PlanStatus::Fallback,
            fallback: Some(FallbackInfo {
                kind: self.kind,
                reason,
            }),
            solver,
            check: self.check,
            predictions: self.predictions,
            timings,
            deadline: None,
        }
    }
}

/// Why a cycle goes straight to the fallback, before any search: the ego already overlaps a
/// car, or is slower than the model's `vx_min`.
pub(crate) fn early_exit(p: &VehicleParams, sc: &Scene<'_>) -> Option<FallbackReason> {
    if in_collision(p, &sc.ego, sc.obstacles) {
        Some(FallbackReason::InCollision)
    } else if sc.ego[vehicle::VX] < p.vx_min {
        Some(FallbackReason::TooSlow)
    } else {
        None
    }
}

/// The fallback of every planner: the gentlest [`comfort_brake`] (1, 2, … m/s² up to
/// [`FallbackSettings::comfort_decel`], then [`FallbackSettings::decel`] ramped at
/// [`FallbackSettings::jerk`] if [`FallbackSettings::firm_brake`], off by default) that is collision-free with its near-horizon limit
/// ratio at most `lim` and leaves a way out ([`safe_stop_after`]) — the check a plan must
/// pass; else the `previous` plan `(t, states, inputs)` resampled to the
/// scene's time, if the ego is where it said (within the reuse tolerances) and it passes
/// that check; else the lane-keeping
/// emergency stop at [`FallbackSettings::decel`] — or at the car's `a_brake_max` when the
/// firm stop is not collision-free and the hard one keeps a larger gap. Followers (when `followers_yield`) are checked at the candidate's own
/// speed. A scene already in collision or too slow for the model gets the emergency stop
/// (neither the braking nor the previous plan); a capped solve's detour
/// ([`FallbackReason::Detour`]) is answered by the previous plan, not the braking. The braking
/// comes first because a plan that
/// fails the check is most often one that meets a car cutting in close ahead: braking as
/// hard as needed answers it with a continuous acceleration, where the previous plan made
/// for the scene before the cut-in passes that car by centimetres and ends in the stop a few
/// cycles later. `grid` is `(n, dt, near_steps)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn choose_fallback(
    p: &VehicleParams,
    fs: &FallbackSettings,
    sc: &Scene<'_>,
    reason: &FallbackReason,
    previous: Option<(f64, &[State], &[Input])>,
    target: usize,
    followers_yield: bool,
    grid: (usize, f64, usize),
    lim: f64,
) -> FallbackChoice {
    let (n, dt, near) = grid;
    let road_edges = sc.road.edges();
    let current = sc.road.nearest_lane(sc.ego[vehicle::Y]);
    let lane_y = sc.road.lanes[current].center;
    // Mid-change (the ego's body already over the line into the lane next to its own that
    // the plan was heading for, and moving towards it), the braking and the stop may also
    // keep to that lane.
    let (sn, cs) = sc.ego[vehicle::THETA].sin_cos();
    let lateral = sc.ego[vehicle::VX] * sn + sc.ego[vehicle::VY] * cs;
    let into = sc
        .road
        .lanes
        .get(target)
        .filter(|l| {
            let dy = l.center - sc.ego[vehicle::Y];
            fs.stop_in_target_lane
                && target.abs_diff(current) == 1
                && dy.abs() < 0.5 * (l.width + p.width)
                && dy * lateral > 0.0
        })
        .map(|l| l.center);
    let both = [lane_y, into.unwrap_or(lane_y)];
    let lanes_y = if into.is_some() {
        &both[..]
    } else {
        &both[..1]
    };
    let followers = followers_of(p, sc, current, followers_yield);
    let against = |xs: &[State]| {
        let v: Vec<f64> = xs.iter().map(|x| x[vehicle::VX]).collect();
        with_followers(sc.obstacles, &followers, &v, dt)
    };
    let reusable = !matches!(
        reason,
        FallbackReason::InCollision | FallbackReason::TooSlow
    );
    let reused = previous
        .filter(|_| reusable)
        .and_then(|(tp, xs, us)| resample_plan(p, xs, us, dt, sc.t - tp))
        .filter(|(xs, _)| {
            let (a, b) = (&xs[0], &sc.ego);
            (a[vehicle::X] - b[vehicle::X]).hypot(a[vehicle::Y] - b[vehicle::Y])
                <= fs.reuse_position_tol
                && (a[vehicle::VX] - b[vehicle::VX]).abs() <= fs.reuse_speed_tol
        })
        .map(|(mut xs, us)| {
            xs[0] = sc.ego;
            let preds = against(&xs);
            let c = check_plan(p, &xs, &us, &preds, road_edges, near);
            (xs, us, c, preds)
        })
        .filter(|(xs, us, c, _)| {
            c.collision_free()
                && c.near_limit_ratio <= lim
                && safe_stop_after(p, fs, xs, us, sc.obstacles, &[lane_y], dt)
        });
    // The emergency stop towards the lane centre `lane_y`, and how long it stays clear.
    let stop_towards = |lane_y: f64| {
        let stop = |decel: f64| {
            let settings = FallbackSettings { decel, ..*fs };
            let (xs, us) = emergency_stop(p, &sc.ego, sc.a_prev, lane_y, n, dt, &settings);
            let preds = against(&xs);
            let c = check_plan(p, &xs, &us, &preds, road_edges, near);
            (xs, us, c, preds)
        };
        let firm = stop(fs.decel);
        // How long each stop stays clear of the cars, where they are predicted and, for
        // the ones ahead, had they braked at `lead_decel` from now: the predictions carry
        // a braking leader on at about its speed, so against them alone the firm stop
        // looks clear of a car that is stopping in front of it.
        let outcome = |s: &(Vec<State>, Vec<Input>, PlanCheck, Vec<ObstaclePrediction>)| {
            stop_outcome(
                p,
                &s.0,
                &s.3,
                sc.obstacles,
                dt,
                fs.lead_decel,
                fs.stop_margin_m,
            )
        };
        let firm_outcome = outcome(&firm);
        // The firm stop would hit something, or come within the margin of a car ahead
        // that brakes hard: brake at the car's limit instead, if that stays clear for
        // longer, or as long with a larger gap to the cars ahead (a stopped car ahead
        // needed 6 m/s² where 4 ran into it).
        let short = !firm.2.collision_free() || firm_outcome.0 < firm.0.len();
        if short && fs.decel < p.a_brake_max {
            let hard = stop(p.a_brake_max);
            let (hard_first, hard_gap) = outcome(&hard);
            let (firm_first, firm_gap) = firm_outcome;
            let better = hard_first > firm_first
                || (hard_first == firm_first
                    && (hard_gap > firm_gap
                        || (hard_gap == firm_gap && hard.2.min_gap > firm.2.min_gap)));
            if better {
                (hard, (hard_first, hard_gap))
            } else {
                (firm, firm_outcome)
            }
        } else {
            (firm, firm_outcome)
        }
    };
    // The stop towards the lane where it stays clear longer (or as long with a larger gap
    // to the cars ahead); the ego's own lane on a tie.
    let stop_choice = || {
        let mut best = stop_towards(lanes_y[0]);
        for &y in &lanes_y[1..] {
            let other = stop_towards(y);
            if other.1 .0 > best.1 .0 || (other.1 .0 == best.1 .0 && other.1 .1 > best.1 .1) {
                best = other;
            }
        }
        best.0
    };
    let held = vehicle::AccelProfile::Held;
    // The gentlest in-lane braking that passes the check a plan must pass.
    let braked = || {
        let steps = (fs.comfort_decel + 1e-9).floor() as usize;
        let ladder = (1..=steps).map(|i| (i as f64, fs.comfort_jerk));
        let firm = (fs.firm_brake && fs.decel > steps as f64).then_some((fs.decel, fs.jerk));
        ladder.chain(firm).find_map(|(decel, jerk)| {
            lanes_y.iter().find_map(|&lane_y| {
                let (xs, us) = comfort_brake(p, &sc.ego, sc.a_prev, lane_y, n, dt, decel, jerk, fs);
                let preds = against(&xs);
                let c = check_plan(p, &xs, &us, &preds, road_edges, near);
                (c.collision_free()
                    && c.near_limit_ratio <= lim
                    && safe_stop_after(p, fs, &xs, &us, sc.obstacles, &[lane_y], dt))
                .then_some((xs, us, c, preds))
            })
        })
    };
    let ramp = vehicle::AccelProfile::Ramp { start: sc.a_prev };
    // A capped solve's detour is no hazard ahead: its answer is the previous plan, and the
    // braking would slow a car that needs no slowing.
    let brake_first = reusable && !matches!(reason, FallbackReason::Detour { .. });
    let (kind, accel, (states, inputs, check, predictions)) =
        if let Some(b) = brake_first.then(braked).flatten() {
            (FallbackKind::Brake, ramp, b)
        } else if let Some(r) = reused {
            (FallbackKind::PreviousPlan, held, r)
        } else {
            (FallbackKind::EmergencyStop, held, stop_choice())
        };
    FallbackChoice {
        kind,
        accel,
        states,
        inputs,
        check,
        predictions,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene at t = 0 on `road`: the ego in the right lane at `v`, its desired speed.
    fn scene<'a>(
        road: &'a crate::scene::Road,
        v: f64,
        a_prev: f64,
        obstacles: &'a [ObstaclePrediction],
    ) -> Scene<'a> {
        Scene {
            t: 0.0,
            road,
            ego: ego(2.0, v),
            a_prev,
            obstacles,
            desired_speed: v,
            route_lane: None,
        }
    }

    /// A car standing at `x` in the right lane, known exactly, over `n` steps.
    fn stopped_car(x: f64, n: usize) -> ObstaclePrediction {
        ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: vec![[x, 2.0, 0.0]; n + 1],
            cov: vec![[0.0; 3]; n + 1],
        }
    }

    fn ego(y: f64, v: f64) -> State {
        let mut x = [0.0; vehicle::NX];
        x[vehicle::Y] = y;
        x[vehicle::VX] = v;
        x
    }

    #[test]
    fn the_emergency_stop_brakes_to_standstill_in_its_lane() {
        let p = VehicleParams::default();
        let s = FallbackSettings::default();
        let mut x0 = ego(6.6, 30.0);
        x0[vehicle::THETA] = 0.02;
        let (xs, us) = emergency_stop(&p, &x0, 1.0, 6.0, 40, 0.5, &s);
        assert_eq!((xs.len(), us.len()), (41, 40));
        assert!(xs
            .iter()
            .flatten()
            .chain(us.iter().flatten())
            .all(|v| v.is_finite()));
        let last = xs.last().unwrap();
        assert!(
            last[vehicle::VX].abs() < 1e-9,
            "ends at {}",
            last[vehicle::VX]
        );
        for w in us.windows(2) {
            // Deceleration builds at the stated jerk and never exceeds the stated bound.
            assert!((w[1][1] - w[0][1]).abs() <= s.jerk * 0.5 + 1e-9);
            assert!(w[1][1] >= -s.decel - 1e-12);
        }
        for (k, x) in xs.iter().enumerate() {
            assert!(
                (x[vehicle::Y] - 6.0).abs() <= 1.1,
                "step {k}: y {}",
                x[vehicle::Y]
            );
        }
        // It turns back within the lane and converges towards the centre line.
        assert!((xs[12][vehicle::Y] - 6.0).abs() < 0.3);
        let c = check_plan(
            &p,
            &xs,
            &us,
            &[],
            crate::scene::Road::two_lane().edges(),
            40,
        );
        assert!(
            c.collision_free() && c.slip_ratio <= 1.0 && c.rollover_ratio <= 1.0,
            "{c:?}"
        );
    }

    #[test]
    fn mid_change_the_stop_keeps_to_the_lane_it_was_heading_for_when_that_is_clear() {
        let p = VehicleParams::default();
        let road = crate::scene::Road::two_lane();
        let (n, dt) = (20, 0.25);
        // The ego 2.3 m into the left lane's half (centre 1.7 m from the right lane's), at
        // 14 m/s, changing to the right lane; a car stopped 14 m ahead in the left lane (the
        // one nearest the ego's centre), the right lane free.
        let mut blocker = stopped_car(4.2 + 14.0 + 2.4, n);
        for pose in &mut blocker.poses {
            pose[1] = 6.0;
        }
        let obstacles = [blocker];
        let mut x0 = ego(4.3, 14.0);
        x0[vehicle::THETA] = -0.03;
        let sc = Scene {
            ego: x0,
            ..scene(&road, 14.0, 0.0, &obstacles)
        };
        let reason = FallbackReason::Solver(iaplan_optim::SolveStatus::Failed);
        let choose = |fs: &FallbackSettings, target: usize| {
            choose_fallback(&p, fs, &sc, &reason, None, target, false, (n, dt, 4), 1.0)
        };
        let on = FallbackSettings::default();
        let off = FallbackSettings {
            stop_in_target_lane: false,
            ..on
        };
        let into = choose(&on, 0);
        assert!(into.check.collision_free(), "{:?}", into.check);
        assert!(into.states.last().unwrap()[vehicle::Y] < 3.0);
        // Towards the left lane's centre it runs into the stopped car.
        let back = choose(&off, 0);
        assert!(!back.check.collision_free(), "{:?}", back.check);
        assert!(back.states.last().unwrap()[vehicle::Y] > 5.0);
        // The target lane the ego is in already changes nothing, and neither does a target
        // lane the ego is moving away from.
        assert_eq!(choose(&on, 1).states, back.states);
        let away = Scene {
            ego: ego(4.3, 14.0),
            ..sc
        };
        let mut x1 = away.ego;
        x1[vehicle::THETA] = 0.03;
        let away = Scene { ego: x1, ..away };
        let away_on = choose_fallback(&p, &on, &away, &reason, None, 0, false, (n, dt, 4), 1.0);
        let away_off = choose_fallback(&p, &off, &away, &reason, None, 0, false, (n, dt, 4), 1.0);
        assert_eq!(away_on.states, away_off.states);
    }

    #[test]
    fn the_emergency_stop_brakes_at_the_limit_when_the_firm_stop_would_hit() {
        let p = VehicleParams::default();
        // The stop's own choice of deceleration, without the braking before it.
        let fs = FallbackSettings {
            comfort_decel: 0.0,
            firm_brake: false,
            ..FallbackSettings::default()
        };
        let road = crate::scene::Road::two_lane();
        let (n, dt) = (20, 0.25);
        let stopped = |x: f64| stopped_car(x, n);
        let reason = FallbackReason::Solver(iaplan_optim::SolveStatus::Failed);
        let choose = |obstacles: &[ObstaclePrediction]| {
            let sc = scene(&road, 20.0, 0.0, obstacles);
            choose_fallback(&p, &fs, &sc, &reason, None, 0, false, (n, dt, 4), 1.0)
        };
        let min_accel = |c: &FallbackChoice| {
            c.inputs
                .iter()
                .map(|u| u[vehicle::ACCEL])
                .fold(f64::INFINITY, f64::min)
        };
        // Far ahead: the firm stop (4 m/s²) is collision-free and is kept.
        let far = choose(&[stopped(90.0)]);
        assert!(far.check.collision_free());
        assert!((min_accel(&far) + fs.decel).abs() < 1e-9);
        // 50 m ahead (centre): 4 m/s² from 20 m/s runs into it, a_brake_max stops short.
        let firm = emergency_stop(&p, &ego(2.0, 20.0), 0.0, 2.0, n, dt, &fs);
        let firm_check = check_plan(&p, &firm.0, &firm.1, &[stopped(50.0)], road.edges(), 4);
        assert!(!firm_check.collision_free(), "the case needs the hard stop");
        let near = choose(&[stopped(50.0)]);
        assert_eq!(near.kind, FallbackKind::EmergencyStop);
        assert!(near.check.collision_free(), "{:?}", near.check);
        assert!((min_accel(&near) + p.a_brake_max).abs() < 1e-9);
    }

    #[test]
    fn the_emergency_stop_brakes_at_the_limit_for_a_car_ahead_that_may_brake_hard() {
        let p = VehicleParams::default();
        // The stop's own choice of deceleration, without the braking before it.
        let fs = FallbackSettings {
            comfort_decel: 0.0,
            firm_brake: false,
            ..FallbackSettings::default()
        };
        let road = crate::scene::Road::two_lane();
        let (n, dt) = (20, 0.5);
        let moving = |x0: f64, y: f64, speed: f64| ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: (0..=n)
                .map(|k| [x0 + speed * k as f64 * dt, y, 0.0])
                .collect(),
            cov: vec![[0.0; 3]; n + 1],
        };
        // A car that has just cut in 7 m ahead at 22 m/s, predicted to drive on, and one
        // alongside in the next lane at the ego's 25 m/s (the smallest gap of either stop:
        // about 2 m across, the same for both).
        let obstacles = [moving(12.0, 2.0, 22.0), moving(0.0, 6.0, 25.0)];
        let sc = scene(&road, 25.0, 0.0, &obstacles);
        let reason = FallbackReason::Solver(iaplan_optim::SolveStatus::Failed);
        let firm = emergency_stop(&p, &sc.ego, 0.0, 2.0, n, dt, &fs);
        let firm_check = check_plan(&p, &firm.0, &firm.1, &obstacles, road.edges(), 4);
        assert!(
            firm_check.collision_free(),
            "against the predictions alone the firm stop is clear: {firm_check:?}"
        );
        let c = choose_fallback(&p, &fs, &sc, &reason, None, 0, false, (n, dt, 4), 1.0);
        assert_eq!(c.kind, FallbackKind::EmergencyStop);
        let hardest = c
            .inputs
            .iter()
            .map(|u| u[vehicle::ACCEL])
            .fold(0.0, f64::min);
        assert!(
            (hardest + p.a_brake_max).abs() < 1e-9,
            "a car 7 m ahead may brake at 8 m/s²: the stop brakes at a_brake_max, not {hardest}"
        );
        // Without a car ahead the firm stop is kept.
        let alone = [moving(0.0, 6.0, 25.0)];
        let sc = Scene {
            obstacles: &alone,
            ..sc
        };
        let c = choose_fallback(&p, &fs, &sc, &reason, None, 0, false, (n, dt, 4), 1.0);
        let hardest = c
            .inputs
            .iter()
            .map(|u| u[vehicle::ACCEL])
            .fold(0.0, f64::min);
        assert!((hardest + fs.decel).abs() < 1e-9, "{hardest}");
    }

    #[test]
    fn the_comfortable_brake_ramps_from_the_driven_acceleration_at_its_jerk() {
        let p = VehicleParams::default();
        let s = FallbackSettings::default();
        let (n, dt) = (20, 0.5);
        for a_prev in [1.0, 0.0, -1.0, -3.5] {
            let (xs, us) = comfort_brake(&p, &ego(2.0, 25.0), a_prev, 2.0, n, dt, 2.0, 2.0, &s);
            assert_eq!((xs.len(), us.len()), (n + 1, n));
            assert!(xs.iter().flatten().all(|v| v.is_finite()));
            let mut a = a_prev;
            for (k, u) in us.iter().enumerate() {
                assert!(
                    (u[vehicle::ACCEL] - a).abs() <= 2.0 * dt + 1e-9,
                    "a_prev {a_prev}, step {k}: {a} -> {}",
                    u[vehicle::ACCEL]
                );
                a = u[vehicle::ACCEL];
            }
            // It reaches the deceleration asked for and holds it.
            assert!((a + 2.0).abs() < 1e-9, "a_prev {a_prev}: ends at {a}");
            // The speeds follow the ramped acceleration: the mean of each interval.
            let mut a0 = a_prev.clamp(-p.a_brake_max, p.a_max);
            for k in 0..n {
                let a1 = us[k][vehicle::ACCEL];
                let dv = xs[k + 1][vehicle::VX] - xs[k][vehicle::VX];
                assert!(
                    (dv - 0.5 * (a0 + a1) * dt).abs() < 0.02,
                    "step {k}: dv {dv}"
                );
                a0 = a1;
            }
            for x in &xs {
                assert!(
                    (x[vehicle::Y] - 2.0).abs() < 1e-6,
                    "keeps its lane: {}",
                    x[vehicle::Y]
                );
            }
        }
    }

    #[test]
    fn the_fallback_brakes_only_as_hard_as_the_check_needs() {
        let p = VehicleParams::default();
        let fs = FallbackSettings::default();
        let road = crate::scene::Road::two_lane();
        let (n, dt) = (20, 0.25);
        let stopped = |x: f64| stopped_car(x, n);
        let failed = FallbackReason::Solver(iaplan_optim::SolveStatus::Failed);
        let choose_for =
            |reason: &FallbackReason, obstacles: &[ObstaclePrediction], a_prev: f64| {
                let sc = scene(&road, 20.0, a_prev, obstacles);
                choose_fallback(&p, &fs, &sc, reason, None, 0, false, (n, dt, 4), 1.0)
            };
        let choose =
            |obstacles: &[ObstaclePrediction], a_prev: f64| choose_for(&failed, obstacles, a_prev);
        let x0 = ego(2.0, 20.0);
        let obstacles = [stopped(90.0)];
        // 1 m/s² runs into the car stopped 90 m ahead within the horizon; 2 m/s² does not.
        let (xs, us) = comfort_brake(&p, &x0, 0.5, 2.0, n, dt, 1.0, fs.comfort_jerk, &fs);
        let gentle = check_plan(&p, &xs, &us, &obstacles, road.edges(), 4);
        assert!(!gentle.collision_free(), "the case needs more than 1 m/s²");
        let c = choose(&obstacles, 0.5);
        assert_eq!(c.kind, FallbackKind::Brake);
        assert!(c.check.collision_free(), "{:?}", c.check);
        assert_eq!(c.accel, vehicle::AccelProfile::Ramp { start: 0.5 });
        let hardest = c
            .inputs
            .iter()
            .map(|u| u[vehicle::ACCEL])
            .fold(0.0, f64::min);
        assert!(
            (hardest + 2.0).abs() < 1e-9,
            "brakes at 2 m/s², not {hardest}"
        );
        assert!((c.inputs[0][vehicle::ACCEL] - (0.5 - fs.comfort_jerk * dt)).abs() < 1e-9);
        // 50 m ahead no comfortable braking stops short: the emergency stop at the limit.
        let near = choose(&[stopped(50.0)], 0.0);
        assert_eq!(near.kind, FallbackKind::EmergencyStop);
        assert_eq!(near.accel, vehicle::AccelProfile::Held);
        let hardest = near
            .inputs
            .iter()
            .map(|u| u[vehicle::ACCEL])
            .fold(0.0, f64::min);
        assert!((hardest + p.a_brake_max).abs() < 1e-9, "{hardest}");
        // A scene that is already too slow for the model gets the emergency stop, even where
        // the braking would pass.
        let slow = choose_for(&FallbackReason::TooSlow, &obstacles, 0.5);
        assert_eq!(slow.kind, FallbackKind::EmergencyStop);
        // A scene already in collision gets the emergency stop.
        let hit = choose_for(&FallbackReason::InCollision, &[stopped(3.0)], 0.0);
        assert_eq!(hit.kind, FallbackKind::EmergencyStop);
    }

    #[test]
    fn past_the_comfortable_braking_the_firm_brake_ramps_where_the_stop_would_jump() {
        let p = VehicleParams::default();
        let fs = FallbackSettings {
            firm_brake: true,
            ..FallbackSettings::default()
        };
        let road = crate::scene::Road::two_lane();
        let (n, dt) = (20, 0.5);
        let obstacles = [stopped_car(75.0, n)];
        let failed = FallbackReason::Solver(iaplan_optim::SolveStatus::Failed);
        let a_prev = -0.5;
        let choose = |fs: &FallbackSettings| {
            let sc = scene(&road, 20.0, a_prev, &obstacles);
            choose_fallback(&p, fs, &sc, &failed, None, 0, false, (n, dt, 4), 1.0)
        };
        // The comfortable braking (3 m/s² at 2 m/s³) runs into the car stopped ahead.
        let x0 = ego(2.0, 20.0);
        let (xs, us) = comfort_brake(&p, &x0, a_prev, 2.0, n, dt, 3.0, fs.comfort_jerk, &fs);
        let gentle = check_plan(&p, &xs, &us, &obstacles, road.edges(), 4);
        assert!(
            !gentle.collision_free(),
            "the case needs more than the comfortable braking"
        );
        // Without the firm brake: the stop, its first interval held at 4 m/s² at once.
        let stop = choose(&FallbackSettings {
            firm_brake: false,
            ..fs
        });
        assert_eq!(stop.kind, FallbackKind::EmergencyStop);
        assert_eq!(stop.accel, vehicle::AccelProfile::Held);
        assert!((stop.inputs[0][vehicle::ACCEL] + fs.decel).abs() < 1e-9);
        // With it: the same deceleration, reached by a ramp at the stop's jerk, that passes
        // the check a plan must pass.
        let c = choose(&fs);
        assert_eq!(c.kind, FallbackKind::Brake);
        assert!(c.check.collision_free(), "{:?}", c.check);
        assert_eq!(c.accel, vehicle::AccelProfile::Ramp { start: a_prev });
        let first = c.inputs[0][vehicle::ACCEL];
        assert!((first + fs.decel).abs() < 1e-9, "{first}");
        let mut a = a_prev;
        for u in &c.inputs {
            // Each interval's ramp: at most the stop's jerk.
            assert!((u[vehicle::ACCEL] - a).abs() <= fs.jerk * dt + 1e-9);
            assert!(u[vehicle::ACCEL] >= -fs.decel - 1e-9);
            a = u[vehicle::ACCEL];
        }
        assert!(
            c.states.last().unwrap()[vehicle::VX] < 1e-6,
            "brakes to a stop"
        );
    }

    #[test]
    fn a_detour_is_answered_by_the_previous_plan_where_a_failed_solve_brakes() {
        let p = VehicleParams::default();
        let fs = FallbackSettings::default();
        let road = crate::scene::Road::two_lane();
        let (n, dt) = (20, 0.25);
        let x0 = ego(2.0, 20.0);
        // The previous plan: a gentle braking along the lane, made at this very time.
        let (xs, us) = comfort_brake(&p, &x0, 0.0, 2.0, n, dt, 1.0, fs.comfort_jerk, &fs);
        let sc = scene(&road, 20.0, 0.0, &[]);
        let choose = |reason: &FallbackReason| {
            choose_fallback(
                &p,
                &fs,
                &sc,
                reason,
                Some((0.0, &xs, &us)),
                0,
                false,
                (n, dt, 4),
                1.0,
            )
        };
        let failed = FallbackReason::Solver(iaplan_optim::SolveStatus::Failed);
        assert_eq!(choose(&failed).kind, FallbackKind::Brake);
        let detour = FallbackReason::Detour {
            deviation: 1.0,
            previous: 0.2,
        };
        assert_eq!(choose(&detour).kind, FallbackKind::PreviousPlan);
    }

    #[test]
    fn a_plan_leaves_a_way_out_only_when_braking_from_its_next_step_stops_short() {
        let p = VehicleParams::default();
        let fs = FallbackSettings::default();
        let (n, dt, v) = (20, 0.5, 25.0);
        let cruise: Vec<State> = (0..=n)
            .map(|k| {
                let mut x = ego(2.0, v);
                x[vehicle::X] = v * k as f64 * dt;
                x
            })
            .collect();
        let inputs = vec![[0.0, 0.0]; n];
        let car = |x0: f64, speed: f64| ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: (0..=n)
                .map(|k| [x0 + speed * k as f64 * dt, 2.0, 0.0])
                .collect(),
            cov: vec![[0.0; 3]; n + 1],
        };
        let braking = FallbackSettings {
            way_out_leader_braking: true,
            ..fs
        };
        let way_out = |o: &[ObstaclePrediction]| {
            safe_stop_after(&p, &braking, &cruise, &inputs, o, &[2.0], dt)
        };
        // From 25 m/s at 6 m/s² (after 0.5 s at speed and the jerk's build-up) the stop takes
        // about 70 m from here: a stopped car 120 m ahead leaves room, one 60 m ahead none.
        assert!(way_out(&[car(120.0, 0.0)]));
        assert!(!way_out(&[car(60.0, 0.0)]));
        // A faster car from behind leaves it, and so does one ahead at the ego's speed that
        // could brake at 8 m/s² now: 45 m ahead (1.6 s) the ego, braking at 6 from 0.5 s on,
        // stops behind where it stops (from 25 m/s the ego needs about 69 m, the car 39 m).
        assert!(way_out(&[car(-20.0, 35.0)]));
        assert!(way_out(&[car(45.0, v)]));
        // 30 m ahead (1 s) it does not, though the predictions have the car drive on at the
        // ego's speed: it is the way out only when the car ahead does not brake.
        assert!(!way_out(&[car(30.0, v)]));
        let trusting = FallbackSettings {
            lead_decel: 1e-6,
            ..braking
        };
        assert!(safe_stop_after(
            &p,
            &trusting,
            &cruise,
            &inputs,
            &[car(30.0, v)],
            &[2.0],
            dt
        ));
        // By default the way out is judged against the predictions only.
        assert!(safe_stop_after(
            &p,
            &fs,
            &cruise,
            &inputs,
            &[car(30.0, v)],
            &[2.0],
            dt
        ));
        for o in [car(120.0, 0.0), car(-20.0, 35.0), car(45.0, v)] {
            assert!(safe_stop_after(&p, &fs, &cruise, &inputs, &[o], &[2.0], dt));
        }
        assert!(!safe_stop_after(
            &p,
            &fs,
            &cruise,
            &inputs,
            &[car(60.0, 0.0)],
            &[2.0],
            dt
        ));
    }

    #[test]
    fn a_resampled_plan_is_the_plan_at_whole_steps() {
        let p = VehicleParams::default();
        let (xs, us) = emergency_stop(
            &p,
            &ego(2.0, 30.0),
            0.0,
            2.0,
            20,
            0.5,
            &FallbackSettings::default(),
        );
        let (rs, ru) = resample_plan(&p, &xs, &us, 0.5, 1.0).unwrap();
        assert_eq!(rs[0], xs[2]);
        assert_eq!(rs[18], xs[20]);
        assert_eq!(ru[0], us[2]);
        let (hs, _) = resample_plan(&p, &xs, &us, 0.5, 0.25).unwrap();
        assert!((hs[0][vehicle::X] - 0.5 * (xs[0][0] + xs[1][0])).abs() < 1e-12);
        assert!(resample_plan(&p, &xs, &us, 0.5, 10.0).is_none());
        assert!(resample_plan(&p, &xs, &us, 0.5, -0.1).is_none());
    }

    #[test]
    fn a_plan_resampled_every_cycle_moves_on_to_its_later_inputs() {
        // Interval 0 brakes at 2 m/s², the rest at 6 (a stop ramping to a harder braking).
        let p = VehicleParams::default();
        let n = 20;
        let xs = vec![ego(2.0, 20.0); n + 1];
        let mut us = vec![[0.0, -6.0]; n];
        us[0] = [0.1, -2.0];
        // Half an interval on: the mean over [0.25, 0.75] s.
        let (_, ru) = resample_plan(&p, &xs, &us, 0.5, 0.25).unwrap();
        assert!((ru[0][vehicle::ACCEL] + 4.0).abs() < 1e-12, "{:?}", ru[0]);
        assert!((ru[0][0] - 0.05).abs() < 1e-12, "{:?}", ru[0]);
        assert_eq!(ru[1], us[1]);
        // Resampled again every 0.1 s, as a fallback to the previous plan is, for 1 s: each
        // resample keeps 0.8 of interval 0's input, so 0.8¹⁰ of the −2 is left and the rest
        // is the later −6 (before, the first input stayed at −2 however long the chain).
        let (mut rx, mut ru) = (xs.clone(), us.clone());
        for _ in 0..10 {
            (rx, ru) = resample_plan(&p, &rx, &ru, 0.5, 0.1).unwrap();
        }
        let left = 0.8f64.powi(10);
        assert!(
            (ru[0][vehicle::ACCEL] - (-6.0 + 4.0 * left)).abs() < 1e-9,
            "{:?}",
            ru[0]
        );
        assert!((ru[0][0] - 0.1 * left).abs() < 1e-9, "{:?}", ru[0]);
        // The mean braking over the first second of the chain is the plan's: 2 m/s² for
        // 0.5 s, then 6.
        let mut chain = (xs.clone(), us.clone());
        let mut sum = 0.0;
        for _ in 0..10 {
            sum += chain.1[0][vehicle::ACCEL] * 0.1;
            chain = resample_plan(&p, &chain.0, &chain.1, 0.5, 0.1).unwrap();
        }
        assert!((sum - (-2.0 * 0.5 - 6.0 * 0.5)).abs() < 0.45, "{sum}");
    }

    #[test]
    fn a_resampled_stop_stays_at_standstill_past_the_previous_horizon() {
        let p = VehicleParams::default();
        let (xs, us) = emergency_stop(
            &p,
            &ego(2.0, 8.0),
            0.0,
            2.0,
            20,
            0.5,
            &FallbackSettings::default(),
        );
        assert_eq!(xs[20][vehicle::VX], 0.0, "the stop ends at standstill");
        let (rs, ru) = resample_plan(&p, &xs, &us, 0.5, 1.5).unwrap();
        assert!(rs
            .iter()
            .flatten()
            .chain(ru.iter().flatten())
            .all(|v| v.is_finite()));
        assert_eq!(rs[17], xs[20]);
        for x in &rs[18..] {
            assert_eq!(x[vehicle::VX], 0.0);
            assert!((x[vehicle::X] - xs[20][vehicle::X]).abs() < 1e-12, "{x:?}");
            assert!((x[vehicle::Y] - xs[20][vehicle::Y]).abs() < 1e-12, "{x:?}");
        }
    }

    #[test]
    fn the_check_sees_an_overlap_and_a_road_departure() {
        let p = VehicleParams::default();
        let xs = vec![ego(2.0, 20.0), ego(2.0, 20.0)];
        let us = vec![[0.0, 0.0]];
        let obstacle = |x: f64, y: f64| ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: vec![[x, y, 0.0]; 2],
            cov: vec![[0.0; 3]; 2],
        };
        let road = crate::scene::Road::two_lane().edges();
        assert!(check_plan(&p, &xs, &us, &[obstacle(30.0, 2.0)], road, 1).collision_free());
        let hit = check_plan(&p, &xs, &us, &[obstacle(3.0, 2.5)], road, 1);
        assert!(hit.min_gap < 0.0 && !hit.collision_free());
        let off = check_plan(&p, &[ego(0.5, 20.0), ego(0.5, 20.0)], &us, &[], road, 1);
        assert!(off.road_margin < 0.0 && !off.collision_free());
        let nan = check_plan(&p, &[ego(2.0, f64::NAN); 2], &us, &[], road, 1);
        assert!(!nan.finite && !nan.collision_free());
        assert!(in_collision(&p, &ego(2.0, 20.0), &[obstacle(1.0, 2.0)]));
    }
}
