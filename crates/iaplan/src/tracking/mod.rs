//! Tracking control: follows a plan's CG trajectory with the car's inputs `[γ, a]` (SPEC §5).
//!
//! # Reference
//!
//! A [`Reference`] is a plan: CG states at `t0 + k·dt` and the inputs held over each interval.
//! Between knots it is interpolated by cubic Hermite polynomials in time on the whole state,
//! with the model's derivatives at the knots as slopes (so δ is reproduced exactly and the
//! position is C¹; the interpolation error on the S1 plan is 0.5 mm in position, `tests/tracking.rs`).
//! Before the plan the reference stands at its first state; after it, it coasts on straight
//! at the last velocity.
//!
//! # Lateral control: LQR with feed-forward
//!
//! The reference point is the point of the path closest to the car's CG (Newton on the Hermite
//! curve, started at the current time). At it the errors are `e_y` (signed lateral offset,
//! left positive), `ė_y` (the car's world velocity projected on the path normal, exact),
//! `e_ψ = θ − θ_ref`, `ė_ψ = r − r_ref`, `δ̃ = δ − δ_ref`, with `θ_ref`, `r_ref`, `δ_ref` the
//! plan's own states there. The command is
//!
//! ```text
//! γ = γ_ref − K(vx)·[e_y, ė_y, e_ψ, ė_ψ, δ̃],   clamped to ±γ_max,
//! ```
//!
//! with `γ_ref` the plan's steering rate (δ_ref, part of the error, is the steering
//! feed-forward) and K the discrete-time LQR gain of the error model of [`lqr`] (Rajamani's
//! dynamic error model with δ appended as a state and γ as the input), discretised exactly
//! at the control step. K comes from a table over speed built once in [`Tracker::new`]
//! (every [`TrackerSettings::gain_table_step_mps`] from 2 m/s to `vx_max + 5`, each Riccati
//! iteration warm-started from the neighbouring speed) and is interpolated linearly in the
//! car's vx: the gain changes by under 1 % per 0.5 m/s, and a call costs no Riccati work.
//!
//! # Longitudinal control: dual-loop PID with feed-forward
//!
//! Outer loop on the station error `e_s` = arc length along the path from the car's closest
//! point to the reference's position at time t (positive = the car is behind), giving a speed
//! correction (clamped to ±[`TrackerSettings::max_speed_correction`]); inner loop on
//! `v_ref(t) + correction − vx`, giving an acceleration correction added to the plan's
//! acceleration `a_ref(t)`. Output clamped to `[−a_brake_max, a_max]` (a tracking controller
//! may brake harder than the planner's comfortable `a_min`). Anti-windup: conditional
//! integration in both loops (the outer loop also stops integrating while the inner output is
//! saturated), and each integral term is bounded.
//!
//! # Replacing the reference
//!
//! [`Tracker::command`] takes the reference on every call and keeps no memory of it: the
//! closest point is searched afresh from the current time, and the only state carried between
//! calls is the two integrators and the time of the previous call. A new plan that agrees with
//! the old one where the car is therefore gives the same command (no jump); the integrators
//! carry over unchanged. Call [`Tracker::reset`] when the car is repositioned.
//!
//! # Use
//!
//! ```no_run
//! use iaplan::sim::plant::{Plant, PlantSettings};
//! use iaplan::tracking::{Reference, Tracker, TrackerSettings};
//! use iaplan::vehicle::{AccelProfile, VehicleParams};
//! # fn plan() -> (f64, f64, Vec<iaplan::vehicle::State>, Vec<iaplan::vehicle::Input>) { unimplemented!() }
//! let p = VehicleParams::default();
//! let plant = Plant::new(p, PlantSettings::default()).unwrap();
//! let mut tracker = Tracker::new(&p, TrackerSettings::default()).unwrap();
//! let (t0, dt, states, inputs) = plan();
//! let r = Reference { t0, dt, states: &states, inputs: &inputs, accel: AccelProfile::Held };
//! let mut x = states[0];
//! for k in 0..1000 {
//!     let t = t0 + k as f64 * 0.01;
//!     let u = tracker.command(t, &x, &r);
//!     x = plant.step(&x, &u, 0.01);
//! }
//! ```

pub mod lqr;
pub mod path;
pub mod pid;

use crate::vehicle::{
    AccelProfile, Input, State, VehicleError, VehicleParams, ACCEL, DELTA, R, THETA, VX, VY, X, Y,
};
use lqr::{GainTable, Vec5, NE};
use pid::{Pid, PidGains};

/// A plan to follow: CG states at `t0 + k·dt` (k = 0..=n) and inputs held over each interval.
#[derive(Debug, Clone, Copy)]
pub struct Reference<'a> {
    /// Time of `states[0]` \[s\].
    pub t0: f64,
    /// Time between consecutive states \[s\].
    pub dt: f64,
    /// CG states `[x, y, θ, δ, vx, vy, r]` at `t0 + k·dt`.
    pub states: &'a [State],
    /// Inputs `[γ, a]` over `[t0 + k·dt, t0 + (k+1)·dt)`; `states.len() − 1` of them
    /// (missing ones repeat the last; none at all means zero). The steering rate is held; the
    /// acceleration is held or ramps as `accel` says.
    pub inputs: &'a [Input],
    /// How the acceleration varies within each interval (a plan says which).
    pub accel: AccelProfile,
}

/// Gains and options of the [`Tracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSettings {
    /// Control period the LQR is designed for \[s\] (the rate [`Tracker::command`] is called
    /// at). Default 0.01.
    pub control_step_s: f64,
    /// Diagonal of the LQR state weight Q for `[e_y, ė_y, e_ψ, ė_ψ, δ̃]` (units m, m/s, rad,
    /// rad/s, rad). Default `[20, 1, 50, 1, 10]`.
    pub lqr_q: [f64; NE],
    /// LQR weight R on the steering-rate deviation γ̃ \[rad/s\]. Default 1.
    pub lqr_r: f64,
    /// Speed spacing of the gain table \[m/s\]. Default 0.5.
    pub gain_table_step_mps: f64,
    /// Outer (station) loop: station error \[m\] → speed correction \[m/s\].
    /// Default kp 0.5 s⁻¹, ki 0.02 s⁻², kd 0, integral term within ±1 m/s.
    pub station: PidGains,
    /// Bound on the outer loop's speed correction \[m/s\]. Default 3.
    pub max_speed_correction: f64,
    /// Inner (speed) loop: speed error \[m/s\] → acceleration correction \[m/s²\].
    /// Default kp 2.0 s⁻¹, ki 0.2 s⁻², kd 0, integral term within ±1 m/s².
    pub speed: PidGains,
    /// Longest gap between two calls that still integrates \[s\]; a longer gap, or time not
    /// moving forward, skips the integration for that call. Default 0.2.
    pub max_call_gap_s: f64,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            control_step_s: 0.01,
            lqr_q: [20.0, 1.0, 50.0, 1.0, 10.0],
            lqr_r: 1.0,
            gain_table_step_mps: 0.5,
            station: PidGains {
                kp: 0.5,
                ki: 0.02,
                kd: 0.0,
                i_limit: 1.0,
            },
            max_speed_correction: 3.0,
            speed: PidGains {
                kp: 2.0,
                ki: 0.2,
                kd: 0.0,
                i_limit: 1.0,
            },
            max_call_gap_s: 0.2,
        }
    }
}

/// A tracker that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrackerError {
    /// The vehicle parameters are invalid.
    #[error(transparent)]
    Vehicle(#[from] VehicleError),
    /// One setting is out of range.
    #[error("invalid tracker setting {field} = {value}: {requirement}")]
    InvalidSetting {
        /// Name of the field of [`TrackerSettings`].
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The Riccati iteration did not converge for some speed of the gain table.
    #[error("the LQR Riccati iteration did not converge (check the weights)")]
    Riccati,
}

/// What the last [`Tracker::command`] saw and did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Diagnostics {
    /// Time of the closest point of the path \[s\].
    pub tau: f64,
    /// Lateral offset from the path, left positive \[m\].
    pub e_y: f64,
    /// Its rate \[m/s\].
    pub e_y_rate: f64,
    /// Heading error θ − θ_ref \[rad\].
    pub e_psi: f64,
    /// Yaw-rate error \[rad/s\].
    pub e_psi_rate: f64,
    /// Steering-angle error \[rad\].
    pub e_delta: f64,
    /// Station error, positive = behind the reference \[m\].
    pub e_s: f64,
    /// Reference speed at t \[m/s\].
    pub v_ref: f64,
    /// Speed error v_ref − vx \[m/s\].
    pub e_v: f64,
    /// The outer loop's speed correction \[m/s\].
    pub speed_correction: f64,
    /// The LQR gain used.
    pub gain: Vec5,
    /// The command returned.
    pub command: Input,
}

/// LQR lateral + dual-loop PID longitudinal tracking controller (module documentation).
#[derive(Debug, Clone)]
pub struct Tracker {
    p: VehicleParams,
    s: TrackerSettings,
    table: GainTable,
    station: Pid,
    speed: Pid,
    t_prev: Option<f64>,
    inner_saturated: bool,
    last: Diagnostics,
}

/// Lowest speed of the gain table \[m/s\] (the tracker clamps to it below).
const TABLE_V_LO: f64 = 2.0;

impl Tracker {
    /// A tracker for the vehicle `params` with settings `s`; builds the LQR gain table.
    pub fn new(params: &VehicleParams, s: TrackerSettings) -> Result<Self, TrackerError> {
        params.validate()?;
        let bad = |field, value, requirement| {
            Err(TrackerError::InvalidSetting {
                field,
                value,
                requirement,
            })
        };
        const POS: &str = "must be positive and finite";
        const NONNEG: &str = "must be non-negative and finite";
        for (field, v) in [
            ("control_step_s", s.control_step_s),
            ("lqr_r", s.lqr_r),
            ("gain_table_step_mps", s.gain_table_step_mps),
            ("max_speed_correction", s.max_speed_correction),
            ("max_call_gap_s", s.max_call_gap_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, POS);
            }
        }
        for (field, v) in [
            ("lqr_q[0]", s.lqr_q[0]),
            ("lqr_q[1]", s.lqr_q[1]),
            ("lqr_q[2]", s.lqr_q[2]),
            ("lqr_q[3]", s.lqr_q[3]),
            ("lqr_q[4]", s.lqr_q[4]),
            ("station.kp", s.station.kp),
            ("station.ki", s.station.ki),
            ("station.kd", s.station.kd),
            ("station.i_limit", s.station.i_limit),
            ("speed.kp", s.speed.kp),
            ("speed.ki", s.speed.ki),
            ("speed.kd", s.speed.kd),
            ("speed.i_limit", s.speed.i_limit),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, NONNEG);
            }
        }
        if s.lqr_q[0] <= 0.0 {
            return bad(
                "lqr_q[0]",
                s.lqr_q[0],
                "must be positive (the offset must be weighted)",
            );
        }
        let table = GainTable::build(
            params,
            &s.lqr_q,
            s.lqr_r,
            s.control_step_s,
            TABLE_V_LO,
            params.vx_max + 5.0,
            s.gain_table_step_mps,
        )
        .ok_or(TrackerError::Riccati)?;
        Ok(Self {
            p: *params,
            s,
            table,
            station: Pid::new(s.station),
            speed: Pid::new(s.speed),
            t_prev: None,
            inner_saturated: false,
            last: Diagnostics::default(),
        })
    }

    /// Clears the integrators and the memory of the previous call.
    pub fn reset(&mut self) {
        self.station.reset();
        self.speed.reset();
        self.t_prev = None;
        self.inner_saturated = false;
    }

    /// The settings.
    pub fn settings(&self) -> &TrackerSettings {
        &self.s
    }

    /// The LQR gain row at speed `vx` (from the table).
    pub fn lqr_gain(&self, vx: f64) -> Vec5 {
        self.table.gain(vx)
    }

    /// Riccati iterations spent building the gain table, and its number of speeds.
    pub fn gain_table_cost(&self) -> (usize, usize) {
        (self.table.iterations, self.table.len())
    }

    /// What the last call saw and did.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.last
    }

    /// The command `[γ, a]` at time `t` for the true state `x`, following `r` (module
    /// documentation). An empty reference gives `[0, a_min]` (hold the steering, brake
    /// comfortably).
    pub fn command(&mut self, t: f64, x: &State, r: &Reference<'_>) -> Input {
        let dt = match self.t_prev {
            Some(tp) if t > tp && t - tp <= self.s.max_call_gap_s => t - tp,
            _ => 0.0,
        };
        self.t_prev = Some(t);
        if r.states.is_empty() || r.dt.is_nan() || r.dt <= 0.0 {
            let u = [0.0, self.p.a_min];
            self.last.command = u;
            return u;
        }
        let p = &self.p;

        // Lateral: closest point, errors, LQR.
        let (tau, c) = path::closest(p, r, x[X], x[Y], t, r.dt);
        let (cvx, cvy) = (c.dx[X], c.dx[Y]);
        let phi = if cvx.hypot(cvy) > 1e-6 {
            cvy.atan2(cvx)
        } else {
            c.x[THETA]
        };
        let (sn, cs) = phi.sin_cos();
        let (nx, ny) = (-sn, cs);
        let e_y = (x[X] - c.x[X]) * nx + (x[Y] - c.x[Y]) * ny;
        let (st, ct) = x[THETA].sin_cos();
        let wvx = x[VX] * ct - x[VY] * st;
        let wvy = x[VX] * st + x[VY] * ct;
        let e_y_rate = wvx * nx + wvy * ny;
        let e_psi = path::wrap(x[THETA] - c.x[THETA]);
        let e_psi_rate = x[R] - c.x[R];
        let e_delta = x[DELTA] - c.x[DELTA];
        let xi = [e_y, e_y_rate, e_psi, e_psi_rate, e_delta];
        let k = self.table.gain(x[VX]);
        let fb: f64 = (0..NE).map(|i| k[i] * xi[i]).sum();
        let gamma_ff = c.dx[DELTA];
        let gamma = (gamma_ff - fb).clamp(-p.gamma_max, p.gamma_max);
        let gamma = if gamma.is_finite() { gamma } else { 0.0 };

        // Longitudinal: station loop → speed loop, plus the plan's acceleration.
        let now = path::sample(p, r, t);
        let v_ref = now.x[VX];
        let a_ff = now.u[ACCEL];
        let e_s = path::arc_length(p, r, tau, t);
        let v_corr = self.station.update(
            e_s,
            dt,
            -self.s.max_speed_correction,
            self.s.max_speed_correction,
            !self.inner_saturated,
        );
        let e_v = v_ref + v_corr - x[VX];
        let (a_lo, a_hi) = (-p.a_brake_max, p.a_max);
        let a_fb = self.speed.update(e_v, dt, a_lo - a_ff, a_hi - a_ff, true);
        let a = (a_ff + a_fb).clamp(a_lo, a_hi);
        let a = if a.is_finite() { a } else { 0.0 };
        self.inner_saturated = a <= a_lo || a >= a_hi;

        let u = [gamma, a];
        self.last = Diagnostics {
            tau,
            e_y,
            e_y_rate,
            e_psi,
            e_psi_rate,
            e_delta,
            e_s,
            v_ref,
            e_v: v_ref - x[VX],
            speed_correction: v_corr,
            gain: k,
            command: u,
        };
        u
    }
}
