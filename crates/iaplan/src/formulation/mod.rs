//! The IA planner's optimisation problem (SPEC §3, paper Sec. III–IV) as an
//! [`iaplan_optim::Ocp`].
//!
//! One [`IaProblem`] is built per planning cycle from a [`PlanRequest`] (ego state, reference
//! speeds, target lane, road edges, obstacle predictions). It owns everything the solver asks
//! for, precomputed so that evaluating it allocates nothing:
//!
//! * [`dynamics`]: the vehicle's discrete map per interval, state augmented with the previous
//!   acceleration so that jerk is a stage-wise quantity;
//! * [`cost`]: the paper's `w1·a² + w2·γ² + w3·(v − v_pre)²` plus our lane-centring, jerk and
//!   terminal terms;
//! * [`constraints`]: slip, rollover, road edges, jerk and the collision rows, instantaneous
//!   (the paper's contribution) or swept (for the ablation), with a chance-constraint back-off
//!   ([`collision`]).
//!
//! Choices where the paper is silent, each configurable in [`FormulationSettings`]:
//! * `v` in the speed term is the longitudinal speed `vx` (`vy` is below 0.1 m/s on a
//!   highway; with `vx` the residual is linear and the Gauss–Newton Hessian exact).
//! * Every constraint that can make a subproblem infeasible (slip, rollover, road, jerk,
//!   collision) is soft with an exact L1 penalty; bounds on inputs, steering angle and speed
//!   are hard boxes. The speed's lower box at step k is `max(vx_min, vx₀ + a_min·t_k − 1)`,
//!   which the acceleration bound implies anyway. Each interval's RK4 substeps are chosen
//!   from the lowest speed it can reach from its own initial speed
//!   ([`IaProblem::discretisation_at`]), so each gets just the substeps it needs to be stable.
//! * Rows that only depend on the fixed initial state are left out (they are constants).

pub mod collision;
mod constraints;
mod cost;
mod dynamics;

use iaplan_optim::{OcpDims, Trajectory};

use crate::predict::ObstaclePrediction;
use crate::scene::RoadEdges;
use crate::vehicle::{self, Discretisation, VehicleParams, NX as VNX};
pub use constraints::{RowKind, RowSpec};

/// Index of the augmented state entry holding the previous stage's acceleration.
pub const A_PREV: usize = VNX;
/// Dimension of the NLP state: the vehicle state plus the previous acceleration.
pub const NX: usize = VNX + 1;
/// Dimension of the NLP input `[γ, a]`.
pub const NU: usize = vehicle::NU;

/// What one cycle's problem is built from.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// Ego state at its centre of gravity (vehicle state order, see [`crate::vehicle`]).
    pub x0: vehicle::State,
    /// Acceleration applied just before this cycle \[m/s²\] (for jerk continuity).
    pub a_prev: f64,
    /// Reference speed `v_pre` at `t_k`, `k = 0..=n` \[m/s\] (from the heuristic).
    pub v_pre: &'a [f64],
    /// Lateral position of the target lane's centre \[m\].
    pub y_target: f64,
    /// Road edges.
    pub road: RoadEdges,
    /// Obstacle predictions, each with `n + 1` poses and covariances.
    pub obstacles: &'a [ObstaclePrediction],
}

/// How obstacles enter the collision rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CollisionMode {
    /// Instantaneous analysis (the paper): ego step k against each obstacle at step k only,
    /// `m_e·m_o` rows per obstacle per step.
    #[default]
    Instantaneous,
    /// Swept space–time analysis (for the ablation): ego step k against each obstacle at every
    /// step, `m_e·m_o·(n+1)` rows per obstacle per step.
    Swept,
}

/// Cost weights. The cost is `Σ_k w1·a_k² + w2·γ_k² + w3·(vx_k − v_pre,k)² + …` exactly, no ½.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// Acceleration, paper w1. Default 50.
    pub accel: f64,
    /// Steering rate, paper w2. Default 100.
    pub steer_rate: f64,
    /// Speed tracking of `v_pre`, paper w3. Default 10.
    pub speed: f64,
    /// Lane centring `(y − y_target)²` per step (our extension: the paper's cost has no
    /// lateral term, so without it the car drifts). Default 2.
    pub lane: f64,
    /// Jerk `(a_k − a_{k−1})²` per step (our extension: keeps the acceleration continuous
    /// across steps and cycles). Default 20. The first step's change is from the acceleration
    /// being driven; replanned at 10 Hz, only the first 0.1 s of each plan is driven, and with
    /// 20 each new plan may start a few tenths of m/s² away from the last (E2, 10 seeds: RMS
    /// jerk 3.3 m/s³ at the control rate). 10000 spreads those changes over the plan's steps
    /// (0.52 m/s³, travel time within 0.2 s), but on one of the 50 IPOPT agreement scenes
    /// (seed 21) it makes a lane change a cheaper local minimum that our SQP does not reach
    /// (0.84 % above IPOPT's), so it is not the default.
    pub jerk: f64,
    /// Lateral acceleration `a_y²` per step (our extension: comfort; without it the model's
    /// coupling of lateral and longitudinal motion lets the optimiser weave at the rollover
    /// limit to change speed without paying for acceleration). Default 20: with 2, IPOPT
    /// found such weaving plans (|a_y| at the 6.39 m/s² limit) 0.2–0.4 % cheaper than the
    /// straight ones once the final speed is capped by the reference's, and capped real-time
    /// solves in closed loop drifted into them.
    pub lateral_accel: f64,
    /// Terminal lane centring `(y_N − y_target)²` (our extension). Default 20.
    pub terminal_lane: f64,
    /// Terminal heading and steering `θ_N² + δ_N²` (our extension: the plan ends settled
    /// along the road rather than mid-manoeuvre). Default 200.
    pub terminal_heading: f64,
    /// Terminal speed `(vx_N − v_pre,N)²`, on top of the stage weight (our extension: the
    /// X–T search looks past the horizon, so its end speed is the one that stays safe
    /// behind a slower leader; without it the plan ends a few m/s too fast and leaves the
    /// rest of the braking to later cycles). Default 100.
    pub terminal_speed: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            accel: 50.0,
            steer_rate: 100.0,
            speed: 10.0,
            lane: 2.0,
            jerk: 20.0,
            lateral_accel: 20.0,
            terminal_lane: 20.0,
            terminal_heading: 200.0,
            terminal_speed: 100.0,
        }
    }
}

/// L1 penalty weights of the soft rows (cost per unit of violation). Each must exceed the
/// row's multiplier for the penalty to be exact; the defaults are far above the multipliers
/// seen on feasible scenes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftWeights {
    /// Per metre of intrusion into an obstacle's inflated circle. Default 1e4.
    pub collision: f64,
    /// Per metre beyond a road edge. Default 1e4.
    pub road: f64,
    /// Per radian of slip beyond the limit. Default 1e4.
    pub slip: f64,
    /// Per m/s² of lateral acceleration beyond the rollover limit. Default 1e3.
    pub rollover: f64,
    /// Per m/s² of acceleration change beyond the jerk limit. Default 1e3.
    pub jerk: f64,
}

impl Default for SoftWeights {
    fn default() -> Self {
        Self {
            collision: 1e4,
            road: 1e4,
            slip: 1e4,
            rollover: 1e3,
            jerk: 1e3,
        }
    }
}

/// Settings of the formulation. Defaults are the paper's where it has one.
#[derive(Debug, Clone, PartialEq)]
pub struct FormulationSettings {
    /// Number of planning steps n. Default 20 (paper).
    pub n: usize,
    /// Step Δt \[s\]. Default 0.5 (paper).
    pub dt: f64,
    /// Cost weights.
    pub weights: Weights,
    /// Soft-row penalty weights.
    pub soft: SoftWeights,
    /// Circles covering the ego. Default 2 (the paper's count, but covering the rectangle).
    pub ego_circles: usize,
    /// Circles covering each obstacle, at the least. Default 2.
    pub obstacle_circles: usize,
    /// Largest radius of an obstacle's covering circles \[m\]: an obstacle whose
    /// [`Self::obstacle_circles`]-circle covering is wider gets more circles (up to 8; see
    /// [`collision::obstacle_circle_covering`]). Default 1.75: with the default ego covering
    /// (1.52 m) and [`Self::margin`] (0.2 m), a lane centre 3.5 m beside the obstacle's stays
    /// free. A 4.8 m × 1.9 m car keeps 2 circles (1.53 m); a 12 m × 2.5 m truck gets 5
    /// (1.73 m), where 2 circles of 3.25 m would close the lanes on both sides of it.
    /// `inf` keeps every obstacle at `obstacle_circles`.
    pub obstacle_circle_radius_max: f64,
    /// Extra clearance between circles \[m\]. Default 0.2.
    pub margin: f64,
    /// Probability that a collision row holds under the obstacle's Gaussian position error
    /// (`κ = Φ⁻¹(p)` standard deviations of back-off). Default 0.95. `0.5` disables it.
    pub probability: f64,
    /// Instantaneous (default) or swept collision rows.
    pub collision_mode: CollisionMode,
    /// Jerk limit `|a_k − a_{k−1}| ≤ jerk_max·Δt` \[m/s³\]. Default 4.
    pub jerk_max: f64,
    /// Drop (obstacle, step) pairs that the ego cannot reach within its acceleration limits,
    /// and in the instantaneous mode each collision row whose obstacle circle is beyond the
    /// reach of its ego circle at that step (see `constraints::row_in_reach`). Default true.
    pub filter_unreachable: bool,
    /// Bound the final speed by the reference's, `vx_N ≤ v_pre,N` (a hard box; our
    /// extension). The heuristic's final speed is the one it found safe to hold beyond the
    /// horizon (its terminal tail keeps the time gap to a slower leader), so a plan that ends
    /// faster leaves a conflict the next cycles may no longer resolve comfortably. Always
    /// feasible: the reference is reachable within the acceleration bounds. Default true.
    pub terminal_speed_cap: bool,
    /// The acceleration ramps linearly over each step from the previous step's value (the
    /// state's `a_prev`; at the first step the acceleration being driven) to the step's input
    /// (first-order hold, [`crate::vehicle::AccelProfile::Ramp`]), instead of being held over
    /// the step (the paper's zero-order hold). The planned acceleration is then continuous,
    /// also from one cycle's plan to the next, and its jerk is the jerk row's `Δa/Δt`, so the
    /// car drives without the acceleration steps that replanning at 10 Hz would otherwise
    /// turn into jerk spikes. Default true.
    pub continuous_accel: bool,
}

impl Default for FormulationSettings {
    fn default() -> Self {
        Self {
            n: 20,
            dt: 0.5,
            weights: Weights::default(),
            soft: SoftWeights::default(),
            ego_circles: 2,
            obstacle_circles: 2,
            obstacle_circle_radius_max: 1.75,
            margin: 0.2,
            probability: 0.95,
            collision_mode: CollisionMode::Instantaneous,
            jerk_max: 4.0,
            filter_unreachable: true,
            terminal_speed_cap: true,
            continuous_accel: true,
        }
    }
}

/// Bad input to the formulation. Every message names the field and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FormulationError {
    /// A scalar is out of its valid range.
    #[error("invalid {field} = {value}: {requirement}")]
    Invalid {
        /// Field name (dotted path).
        field: String,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: String,
    },
    /// A sequence has the wrong length for the horizon.
    #[error("{field} has {got} entries, expected {expected} (n + 1 for n = {n} steps)")]
    Horizon {
        /// Field name.
        field: String,
        /// Entries given.
        got: usize,
        /// Entries expected.
        expected: usize,
        /// Planning steps.
        n: usize,
    },
    /// The vehicle parameters are invalid.
    #[error(transparent)]
    Vehicle(#[from] vehicle::VehicleError),
}

fn invalid(
    field: impl Into<String>,
    value: f64,
    requirement: impl Into<String>,
) -> FormulationError {
    FormulationError::Invalid {
        field: field.into(),
        value,
        requirement: requirement.into(),
    }
}

impl FormulationSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), FormulationError> {
        if self.n == 0 || self.n > 200 {
            return Err(invalid("n", self.n as f64, "must be between 1 and 200"));
        }
        if !(self.dt > 0.0 && self.dt <= 2.0) {
            return Err(invalid("dt", self.dt, "must be in (0, 2] seconds"));
        }
        let w = &self.weights;
        for (f, v) in [
            ("weights.accel", w.accel),
            ("weights.steer_rate", w.steer_rate),
            ("weights.speed", w.speed),
            ("weights.lane", w.lane),
            ("weights.jerk", w.jerk),
            ("weights.lateral_accel", w.lateral_accel),
            ("weights.terminal_lane", w.terminal_lane),
            ("weights.terminal_heading", w.terminal_heading),
            ("weights.terminal_speed", w.terminal_speed),
            ("margin", self.margin),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(f, v, "must be finite and non-negative"));
            }
        }
        if !(self.weights.accel > 0.0 && self.weights.steer_rate > 0.0) {
            return Err(invalid(
                "weights.accel / weights.steer_rate",
                self.weights.accel.min(self.weights.steer_rate),
                "must be positive (they make each step's input cost strictly convex)",
            ));
        }
        let s = &self.soft;
        for (f, v) in [
            ("soft.collision", s.collision),
            ("soft.road", s.road),
            ("soft.slip", s.slip),
            ("soft.rollover", s.rollover),
            ("soft.jerk", s.jerk),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(f, v, "must be finite and positive"));
            }
        }
        for (f, v) in [
            ("ego_circles", self.ego_circles),
            ("obstacle_circles", self.obstacle_circles),
        ] {
            if v == 0 || v > 8 {
                return Err(invalid(f, v as f64, "must be between 1 and 8"));
            }
        }
        let r_max = self.obstacle_circle_radius_max;
        if r_max.is_nan() || r_max <= 0.0 {
            return Err(invalid(
                "obstacle_circle_radius_max",
                self.obstacle_circle_radius_max,
                "must be positive (inf: no bound)",
            ));
        }
        if !(self.probability >= 0.5 && self.probability < 1.0) {
            return Err(invalid(
                "probability",
                self.probability,
                "must be in [0.5, 1)",
            ));
        }
        if !(self.jerk_max > 0.0 && self.jerk_max.is_finite()) {
            return Err(invalid(
                "jerk_max",
                self.jerk_max,
                "must be finite and positive",
            ));
        }
        Ok(())
    }
}

/// Counts that describe one built problem.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FormulationStats {
    /// Obstacles in the request.
    pub obstacles: usize,
    /// Obstacles with at least one collision row after reach filtering.
    pub obstacles_in_reach: usize,
    /// Collision rows over the horizon.
    pub collision_rows: usize,
    /// All general rows over the horizon.
    pub rows: usize,
}

/// One cycle's NLP. Implements [`iaplan_optim::Ocp`].
#[derive(Debug, Clone)]
pub struct IaProblem {
    pub(crate) params: VehicleParams,
    pub(crate) settings: FormulationSettings,
    pub(crate) dims: OcpDims,
    pub(crate) x0: [f64; NX],
    pub(crate) disc: Vec<Discretisation>,
    pub(crate) vx_low: Vec<f64>,
    pub(crate) v_pre: Vec<f64>,
    pub(crate) y_target: f64,
    pub(crate) road: RoadEdges,
    pub(crate) rows: Vec<RowSpec>,
    pub(crate) row_off: Vec<usize>,
    pub(crate) ego_offsets: Vec<f64>,
    pub(crate) ego_radius: f64,
    pub(crate) stats: FormulationStats,
}

impl IaProblem {
    /// Builds the problem, validating every input.
    pub fn new(
        params: &VehicleParams,
        settings: &FormulationSettings,
        req: &PlanRequest<'_>,
    ) -> Result<Self, FormulationError> {
        let mut p = Self {
            params: *params,
            settings: settings.clone(),
            dims: OcpDims {
                n: settings.n,
                nx: NX,
                nu: NU,
                nr: Vec::new(),
                ng: Vec::new(),
            },
            x0: [0.0; NX],
            disc: Vec::new(),
            vx_low: Vec::new(),
            v_pre: Vec::new(),
            y_target: req.y_target,
            road: req.road,
            rows: Vec::new(),
            row_off: Vec::new(),
            ego_offsets: Vec::new(),
            ego_radius: 0.0,
            stats: FormulationStats::default(),
        };
        p.rebuild(params, settings, req)?;
        Ok(p)
    }

    /// [`IaProblem::new`] in this problem's allocations: the next cycle's problem built where
    /// the last one was, so that a steady planning cycle allocates nothing for it. The result
    /// is the problem `new` builds, bit for bit. The input is validated first: on an error
    /// the problem is left as it was.
    pub fn rebuild(
        &mut self,
        params: &VehicleParams,
        settings: &FormulationSettings,
        req: &PlanRequest<'_>,
    ) -> Result<(), FormulationError> {
        params.validate()?;
        settings.validate()?;
        validate_request(params, settings, req)?;
        let n = settings.n;
        let dt = settings.dt;
        let mut x0 = [0.0; NX];
        x0[..VNX].copy_from_slice(&req.x0);
        x0[A_PREV] = req.a_prev.clamp(params.a_min, params.a_max);
        // Lowest reachable speed at each step (the acceleration bound implies it).
        self.vx_low.clear();
        self.vx_low.extend((0..=n).map(|k| {
            (req.x0[vehicle::VX] + params.a_min * dt * k as f64 - 1.0).max(params.vx_min)
        }));
        self.disc.clear();
        let vx_low = &self.vx_low;
        self.disc
            .extend((0..n).map(|k| Discretisation::for_speed(params, vx_low[k + 1], dt)));
        let (rect_offsets, count, ego_radius) =
            collision::covering_of(params.length, params.width, settings.ego_circles);
        // Rectangle centre relative to the CG: midway between the axles (equal overhangs).
        let centre = 0.5 * (params.l1 - params.l2);
        self.ego_offsets.clear();
        self.ego_offsets
            .extend(rect_offsets[..count].iter().map(|o| o + centre));
        self.params = *params;
        self.settings.clone_from(settings);
        self.dims.n = n;
        self.dims.nx = NX;
        self.dims.nu = NU;
        self.x0 = x0;
        self.v_pre.clear();
        self.v_pre.extend_from_slice(req.v_pre);
        self.y_target = req.y_target;
        self.road = req.road;
        self.ego_radius = ego_radius;
        self.stats = FormulationStats::default();
        self.dims.nr.clear();
        self.dims
            .nr
            .extend((0..=n).map(|k| cost::residual_count(k, n)));
        constraints::build_rows(self, req);
        self.dims.ng.clear();
        let row_off = &self.row_off;
        self.dims
            .ng
            .extend((0..=n).map(|k| row_off[k + 1] - row_off[k]));
        Ok(())
    }

    /// Counts describing the problem (rows, obstacles kept after filtering).
    pub fn stats(&self) -> FormulationStats {
        self.stats
    }

    /// The rows of stage `k` (what each general constraint is).
    pub fn rows(&self, k: usize) -> &[RowSpec] {
        &self.rows[self.row_off[k]..self.row_off[k + 1]]
    }

    /// Ego circle offsets from the CG along the heading, and their radius.
    pub fn ego_circles(&self) -> (&[f64], f64) {
        (&self.ego_offsets, self.ego_radius)
    }

    /// The discretisation of interval `k` at its lowest reachable speed: the most substeps
    /// the interval ever takes.
    pub fn discretisation(&self, k: usize) -> Discretisation {
        self.disc[k]
    }

    /// The discretisation the dynamics use for interval `k` when it starts at speed `vx`:
    /// the substeps [`vehicle::substeps_for`] asks for at the lowest speed the interval can
    /// reach from `vx` (braking at `a_min` for `Δt`, less 1 m/s for the tyre forces' share,
    /// as [`Self::discretisation`] assumes from `x_0`), and never below the interval's lowest
    /// reachable speed. Once the planned speed is known this is far fewer substeps than
    /// [`Self::discretisation`] late in the horizon, whose lowest speed assumes braking flat
    /// out from the start.
    pub fn discretisation_at(&self, k: usize, vx: f64) -> Discretisation {
        let dt = self.settings.dt;
        let lowest = (vx + self.params.a_min * dt - 1.0).max(self.vx_low[k + 1]);
        Discretisation::for_speed(&self.params, lowest, dt)
    }

    /// The previous cycle's solution as this cycle's initial guess (paper Sec. V-D): shifted
    /// by one step, the freed last interval filled by holding the last input, and `x_0` set to
    /// this cycle's initial state. Falls back to [`IaProblem::initial_guess`] when the
    /// horizon changed.
    pub fn warm_start(&self, previous: &Trajectory) -> Trajectory {
        if !previous.matches(&self.dims) {
            return self.initial_guess();
        }
        let mut t = previous.clone();
        t.shift();
        let n = self.dims.n;
        t.xk_mut(0).copy_from_slice(&self.x0);
        if n >= 1 {
            let x: [f64; NX] = t.xk(n - 1).try_into().unwrap_or(self.x0);
            let u = [t.uk(n - 1)[0], t.uk(n - 1)[1]];
            let mut f = [0.0; NX];
            dynamics::step(self, n - 1, &x, &u, &mut f, None);
            t.xk_mut(n).copy_from_slice(&f);
        }
        t
    }

    /// Warm start from a previous solution planned `shift` steps ago (`shift = elapsed / Δt`,
    /// any non-negative real; [`Self::warm_start`] is `shift = 1`). States are interpolated
    /// linearly at `t_k + shift·Δt`, inputs taken from the interval containing that time;
    /// the first state is this cycle's, and every state whose time lies beyond the previous
    /// horizon is simulated from the one before with the repeated last input. A previous
    /// solution with other dimensions, a negative or non-finite shift, or one past the
    /// previous horizon gives [`Self::initial_guess`].
    pub fn warm_start_shifted(&self, previous: &Trajectory, shift: f64) -> Trajectory {
        let mut t = Trajectory::zeros(&self.dims);
        self.warm_start_shifted_into(previous, shift, &mut t);
        t
    }

    /// [`Self::warm_start_shifted`] written into `t`, in its allocations when it has this
    /// problem's dimensions.
    pub fn warm_start_shifted_into(&self, previous: &Trajectory, shift: f64, t: &mut Trajectory) {
        let n = self.dims.n;
        if !previous.matches(&self.dims) || !(0.0..(n as f64)).contains(&shift) {
            self.initial_guess_into(t);
            return;
        }
        if t.matches(&self.dims) {
            t.x.copy_from_slice(&previous.x);
            t.u.copy_from_slice(&previous.u);
        } else {
            *t = previous.clone();
        }
        let last_u = n.saturating_sub(1);
        for k in 0..=n {
            let src = k as f64 + shift;
            if k < n {
                let i = (src.floor() as usize).min(last_u);
                t.uk_mut(k).copy_from_slice(previous.uk(i));
            }
            if src <= n as f64 {
                let i = (src.floor() as usize).min(n);
                let j = (i + 1).min(n);
                let w = src - i as f64;
                let (a, b) = (previous.xk(i), previous.xk(j));
                for (m, x) in t.xk_mut(k).iter_mut().enumerate() {
                    *x = a[m] + w * (b[m] - a[m]);
                }
            } else if k > 0 {
                let x: [f64; NX] = t.xk(k - 1).try_into().unwrap_or(self.x0);
                let u = [t.uk(k - 1)[0], t.uk(k - 1)[1]];
                let mut f = [0.0; NX];
                dynamics::step(self, k - 1, &x, &u, &mut f, None);
                t.xk_mut(k).copy_from_slice(&f);
            }
            if k == 0 {
                t.xk_mut(0).copy_from_slice(&self.x0);
            }
        }
    }

    /// A dynamically consistent initial guess: stay straight in the current lane and track
    /// `v_pre` with a saturated proportional speed controller.
    pub fn initial_guess(&self) -> Trajectory {
        let mut t = Trajectory::zeros(&self.dims);
        self.initial_guess_into(&mut t);
        t
    }

    /// [`Self::initial_guess`] written into `t`, in its allocations when it has this
    /// problem's dimensions.
    pub fn initial_guess_into(&self, t: &mut Trajectory) {
        if t.matches(&self.dims) {
            t.x.fill(0.0);
            t.u.fill(0.0);
        } else {
            *t = Trajectory::zeros(&self.dims);
        }
        t.xk_mut(0).copy_from_slice(&self.x0);
        let mut f = [0.0; NX];
        for k in 0..self.dims.n {
            let x: [f64; NX] = t.xk(k).try_into().unwrap_or([0.0; NX]);
            let dv = self.v_pre[k + 1] - x[vehicle::VX];
            let a = (dv / self.settings.dt).clamp(self.params.a_min, self.params.a_max);
            let u = [0.0, a];
            t.uk_mut(k).copy_from_slice(&u);
            dynamics::step(self, k, &x, &u, &mut f, None);
            t.xk_mut(k + 1).copy_from_slice(&f);
        }
    }
}

fn validate_request(
    p: &VehicleParams,
    s: &FormulationSettings,
    r: &PlanRequest<'_>,
) -> Result<(), FormulationError> {
    const NAMES: [&str; VNX] = ["x", "y", "heading", "steer", "vx", "vy", "yaw_rate"];
    for (i, &v) in r.x0.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(format!("ego.{}", NAMES[i]), v, "must be finite"));
        }
    }
    let vx = r.x0[vehicle::VX];
    if vx < p.vx_min || vx > p.vx_max {
        return Err(invalid(
            "ego.vx",
            vx,
            format!(
                "must lie in [vx_min, vx_max] = [{}, {}] m/s",
                p.vx_min, p.vx_max
            ),
        ));
    }
    let steer = r.x0[vehicle::DELTA];
    if steer.abs() > p.delta_max {
        return Err(invalid(
            "ego.steer",
            steer,
            format!("must lie within ±delta_max = {} rad", p.delta_max),
        ));
    }
    if !r.a_prev.is_finite() {
        return Err(invalid("a_prev", r.a_prev, "must be finite"));
    }
    if !r.y_target.is_finite() {
        return Err(invalid("y_target", r.y_target, "must be finite"));
    }
    let n = s.n;
    if r.v_pre.len() != n + 1 {
        return Err(FormulationError::Horizon {
            field: "v_pre".into(),
            got: r.v_pre.len(),
            expected: n + 1,
            n,
        });
    }
    for (k, &v) in r.v_pre.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(
                format!("v_pre[{k}]"),
                v,
                "must be finite and non-negative",
            ));
        }
    }
    if !(r.road.y_min.is_finite() && r.road.y_max.is_finite() && r.road.y_max > r.road.y_min) {
        return Err(invalid(
            "road.y_max",
            r.road.y_max,
            format!("must be finite and above road.y_min = {}", r.road.y_min),
        ));
    }
    validate_obstacles(r.obstacles, n)
}

/// Checks obstacle predictions as [`IaProblem::new`] does: positive finite sizes below
/// 100 m, `n + 1` finite poses and positive semi-definite covariances. Errors name the
/// obstacle by id, the field and the value.
pub fn validate_obstacles(
    obstacles: &[ObstaclePrediction],
    n: usize,
) -> Result<(), FormulationError> {
    for o in obstacles {
        let name = |f: &str| format!("obstacle {}.{f}", o.id);
        for (f, v) in [("length", o.length), ("width", o.width)] {
            if !(v > 0.0 && v.is_finite() && v < 100.0) {
                return Err(invalid(
                    name(f),
                    v,
                    "must be positive, finite and below 100 m",
                ));
            }
        }
        for (f, len) in [("poses", o.poses.len()), ("cov", o.cov.len())] {
            if len != n + 1 {
                return Err(FormulationError::Horizon {
                    field: name(f),
                    got: len,
                    expected: n + 1,
                    n,
                });
            }
        }
        for (k, q) in o.poses.iter().enumerate() {
            if let Some(v) = q.iter().find(|v| !v.is_finite()) {
                return Err(invalid(name(&format!("poses[{k}]")), *v, "must be finite"));
            }
        }
        for (k, c) in o.cov.iter().enumerate() {
            let psd = c[0] >= 0.0 && c[2] >= 0.0 && c[0] * c[2] >= c[1] * c[1] - 1e-12;
            if !(c.iter().all(|v| v.is_finite()) && psd) {
                return Err(invalid(
                    name(&format!("cov[{k}]")),
                    c[1],
                    "must be a finite positive semi-definite [sxx, sxy, syy]",
                ));
            }
        }
    }
    Ok(())
}

impl iaplan_optim::Ocp for IaProblem {
    fn dims(&self) -> &OcpDims {
        &self.dims
    }

    fn x0(&self) -> &[f64] {
        &self.x0
    }

    fn dynamics(&self, k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
        dynamics::step(self, k, x, u, f, jac);
    }

    fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        cost::residuals(self, k, x, u, r, jac);
    }

    fn constraints(&self, k: usize, x: &[f64], u: &[f64], g: &mut [f64], jac: Option<&mut [f64]>) {
        constraints::evaluate(self, k, x, u, g, jac);
    }

    fn row_bounds(&self, k: usize, b: iaplan_optim::RowBounds<'_>) {
        for (j, r) in self.rows(k).iter().enumerate() {
            b.lo[j] = r.lo;
            b.hi[j] = r.hi;
            b.soft[j] = r.soft;
        }
    }

    fn state_bounds(&self, k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.fill(f64::NEG_INFINITY);
        hi.fill(f64::INFINITY);
        lo[vehicle::DELTA] = -self.params.delta_max;
        hi[vehicle::DELTA] = self.params.delta_max;
        lo[vehicle::VX] = self.vx_low[k];
        hi[vehicle::VX] = self.params.vx_max;
        if k == self.dims.n && self.settings.terminal_speed_cap {
            hi[vehicle::VX] = self.v_pre[k].clamp(self.vx_low[k], self.params.vx_max);
        }
    }

    fn input_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo[vehicle::GAMMA] = -self.params.gamma_max;
        hi[vehicle::GAMMA] = self.params.gamma_max;
        lo[vehicle::ACCEL] = self.params.a_min;
        hi[vehicle::ACCEL] = self.params.a_max;
    }
}
