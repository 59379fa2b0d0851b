//! The ego plant: the dynamic bicycle model integrated finely, valid down to standstill.
//!
//! The plant is the "truth" a tracking controller acts on in closed-loop simulation
//! (SPEC §5). It uses the planner's state and input layout ([`State`], [`Input`]) and, with
//! [`TyreModel::Linear`], exactly the planner's equations ([`crate::vehicle`]); with
//! [`TyreModel::Fiala`] the tyres saturate, so the planner's model is no longer the plant's.
//!
//! # What it adds to the planner's model
//!
//! * **Actuator limits.** The command is clamped: `|γ| ≤ γ_max`,
//!   `a ∈ [−a_brake_max, a_max]`, and the steering angle saturates at `|δ| ≤ δ_max` (the
//!   steering rate is zeroed when it would push δ past the limit). There is no actuator lag:
//!   the steering is already an integrator of the commanded rate, and the acceleration acts
//!   instantly.
//! * **Low speed.** The dynamic model divides by vx. Below
//!   [`PlantSettings::v_dynamic`] the derivative is blended (C¹ smoothstep in vx) with a
//!   kinematic bicycle model, which is used alone below [`PlantSettings::v_kinematic`]. In the
//!   kinematic model the yaw rate and lateral velocity follow the steering geometry,
//!   `r = vx·tanδ/L`, `vy = l2·r`; the states are pulled onto those values with the time
//!   constant [`KINEMATIC_RELAXATION_S`] and then move with them exactly.
//! * **Standstill.** vx never goes negative: a braking car stops (when an RK4 substep would
//!   end with vx < 0, the substep is shortened to the stopping instant, found by the secant
//!   rule on vx, and the car is then held with vx = vy = r = 0 until a positive acceleration
//!   is commanded). Only the steering keeps moving.
//!
//! # Integration
//!
//! Classic RK4 at [`PlantSettings::step_s`] (10 ms by default). Each step is split into the
//! smallest number m of equal RK4 substeps with `(h/m)·|λ_max| ≤ 2.0` (the planner's bound
//! [`crate::vehicle::MAX_STEP_EIGEN_PRODUCT`], 72 % of RK4's real-axis stability limit 2.785),
//! with λ_max the stiffest eigenvalue of the linear-tyre lateral subsystem at
//! `max(vx, v_kinematic)`. At 10 ms: one substep above ≈ 4.6 m/s (|λ| ≈ 196 s⁻¹ there,
//! 181 s⁻¹ at 5 m/s), two at 2.3–4.6 m/s, up to five at and below `v_kinematic` = 1 m/s
//! (where the dynamic part has weight zero; the bound is conservative). The Fiala tyre's
//! slope never exceeds the linear stiffness, so the same bound holds for it.

use crate::vehicle::{
    self, Input, State, VehicleError, VehicleParams, ACCEL, DELTA, GAMMA, NX, R, THETA, VX, VY, X,
    Y,
};

/// Time constant with which the kinematic model pulls vy and r onto the kinematic values
/// \[s\] (used only below [`PlantSettings::v_dynamic`]).
pub const KINEMATIC_RELAXATION_S: f64 = 0.05;

/// Lateral tyre force law (per axle; each axle has two tyres of stiffness `c_af` / `c_ar`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TyreModel {
    /// `F_y = C·α` with `C = 2·c_a` per axle: the planner's model.
    Linear,
    /// Fiala's brush model with friction coefficient `mu` and the static axle loads
    /// (`F_zf = m·g·l2/L`, `F_zr = m·g·l1/L`):
    /// `F_y = C·α − C²·|α|·α/(3μF_z) + C³·α³/(27μ²F_z²)` for `|α| < α_sl = 3μF_z/C`, and
    /// `μF_z·sign(α)` beyond. Its slope at α = 0 is C (it equals the linear model for small
    /// slip), it decreases monotonically to zero at α_sl, and `|F_y| ≤ μF_z` everywhere.
    /// (The brush model is written in tan α; we use the planner's small-angle slip α itself,
    /// which differs from tan α by O(α³).)
    Fiala {
        /// Tyre–road friction coefficient (1.0 dry asphalt, ≈ 0.5 wet, ≈ 0.1 ice).
        mu: f64,
    },
}

impl TyreModel {
    /// Lateral force of one axle \[N\] for axle cornering stiffness `c_axle` \[N/rad\], axle
    /// load `fz` \[N\] and slip angle `alpha` \[rad\].
    #[inline]
    pub fn lateral_force(&self, c_axle: f64, fz: f64, alpha: f64) -> f64 {
        match *self {
            TyreModel::Linear => c_axle * alpha,
            TyreModel::Fiala { mu } => {
                let fmax = mu * fz;
                let a_sl = 3.0 * fmax / c_axle;
                if alpha.abs() >= a_sl {
                    fmax * alpha.signum()
                } else {
                    let c = c_axle;
                    c * alpha - c * c * alpha.abs() * alpha / (3.0 * fmax)
                        + c * c * c * alpha * alpha * alpha / (27.0 * fmax * fmax)
                }
            }
        }
    }
}

/// How the plant is simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSettings {
    /// Tyre force law. Default [`TyreModel::Linear`].
    pub tyre: TyreModel,
    /// Integration step \[s\]; each is split further when the lateral dynamics are too stiff
    /// for it (module documentation). Default 0.01.
    pub step_s: f64,
    /// Below this speed only the kinematic model is used \[m/s\]. Default 1.0.
    pub v_kinematic: f64,
    /// At and above this speed only the dynamic model is used \[m/s\]; in between the two are
    /// blended. Default 3.0, below the planner's `vx_min` (5 m/s), so that over the planner's
    /// speed range the plant with linear tyres is exactly the planner's model.
    pub v_dynamic: f64,
}

impl Default for PlantSettings {
    fn default() -> Self {
        Self {
            tyre: TyreModel::Linear,
            step_s: 0.01,
            v_kinematic: 1.0,
            v_dynamic: 3.0,
        }
    }
}

/// A plant that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// The vehicle parameters are invalid.
    #[error(transparent)]
    Vehicle(#[from] VehicleError),
    /// One setting is out of range.
    #[error("invalid plant setting {field} = {value}: {requirement}")]
    InvalidSetting {
        /// Name of the field of [`PlantSettings`].
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
}

/// The simulated ego car. Stateless: [`Plant::step`] maps a state to a later state.
#[derive(Debug, Clone)]
pub struct Plant {
    p: VehicleParams,
    s: PlantSettings,
    /// Static axle loads \[N\].
    fz_front: f64,
    fz_rear: f64,
}

/// Inputs after clamping, as the dynamics see them.
#[derive(Clone, Copy)]
struct Applied {
    gamma: f64,
    accel: f64,
}

impl Plant {
    /// A plant for the vehicle `params` simulated with `s`.
    pub fn new(params: VehicleParams, s: PlantSettings) -> Result<Self, PlantError> {
        params.validate()?;
        let bad = |field, value, requirement| {
            Err(PlantError::InvalidSetting {
                field,
                value,
                requirement,
            })
        };
        if !(s.step_s.is_finite() && s.step_s > 0.0) {
            return bad("step_s", s.step_s, "must be positive and finite");
        }
        if !(s.v_kinematic.is_finite() && s.v_kinematic > 0.0) {
            return bad("v_kinematic", s.v_kinematic, "must be positive and finite");
        }
        if !(s.v_dynamic.is_finite() && s.v_dynamic > s.v_kinematic) {
            return bad(
                "v_dynamic",
                s.v_dynamic,
                "must be finite and above v_kinematic",
            );
        }
        if let TyreModel::Fiala { mu } = s.tyre {
            if !(mu.is_finite() && mu > 0.0) {
                return bad("tyre.mu", mu, "must be positive and finite");
            }
        }
        let l = params.wheelbase();
        let w = params.mass * params.gravity;
        Ok(Self {
            p: params,
            s,
            fz_front: w * params.l2 / l,
            fz_rear: w * params.l1 / l,
        })
    }

    /// The vehicle parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.p
    }

    /// The settings.
    pub fn settings(&self) -> &PlantSettings {
        &self.s
    }

    /// Static axle loads `[front, rear]` \[N\].
    pub fn axle_loads(&self) -> [f64; 2] {
        [self.fz_front, self.fz_rear]
    }

    /// The command actually applied for `u`: `[clamp(γ, ±γ_max), clamp(a, −a_brake_max, a_max)]`
    /// (NaN components become 0). The steering-angle limit acts on top of this, in the state.
    pub fn clamp_input(&self, u: &Input) -> Input {
        let g = if u[GAMMA].is_nan() { 0.0 } else { u[GAMMA] };
        let a = if u[ACCEL].is_nan() { 0.0 } else { u[ACCEL] };
        [
            g.clamp(-self.p.gamma_max, self.p.gamma_max),
            a.clamp(-self.p.a_brake_max, self.p.a_max),
        ]
    }

    /// Advances the true state `x` by `duration` seconds holding the command `u` (clamped to
    /// the actuator limits, see [`Plant::clamp_input`]). The time is covered by whole steps
    /// of `step_s` and one shorter last step for any remainder. `duration ≤ 0` (or NaN)
    /// returns `x` with only the state limits applied (δ within ±δ_max, vx ≥ 0).
    pub fn step(&self, x: &State, u: &Input, duration: f64) -> State {
        let uc = self.clamp_input(u);
        let u = Applied {
            gamma: uc[GAMMA],
            accel: uc[ACCEL],
        };
        let mut s = *x;
        s[DELTA] = s[DELTA].clamp(-self.p.delta_max, self.p.delta_max);
        if s[VX] <= 0.0 {
            s[VX] = 0.0;
        }
        if duration.is_nan() || duration <= 0.0 {
            return s;
        }
        let h = self.s.step_s;
        let full = (duration / h).floor();
        let mut rem = duration - full * h;
        let mut steps = full as u64;
        // A remainder within rounding of a whole step is one; a tiny one is dropped.
        if rem > h * (1.0 - 1e-9) {
            steps += 1;
            rem = 0.0;
        } else if rem < h * 1e-9 {
            rem = 0.0;
        }
        for _ in 0..steps {
            s = self.macro_step(&s, u, h);
        }
        if rem > 0.0 {
            s = self.macro_step(&s, u, rem);
        }
        s
    }

    /// Number of RK4 substeps for a step of `h` seconds starting at speed `vx`.
    pub fn substeps(&self, vx: f64, h: f64) -> usize {
        let v = vx.max(self.s.v_kinematic);
        let lam = vehicle::lateral_eigen_magnitude(&self.p, v);
        let m = (h * lam / vehicle::MAX_STEP_EIGEN_PRODUCT).ceil();
        if m.is_finite() && m >= 1.0 {
            m as usize
        } else {
            1
        }
    }

    fn macro_step(&self, x: &State, u: Applied, h: f64) -> State {
        let m = self.substeps(x[VX], h);
        let hs = h / m as f64;
        let mut s = *x;
        for _ in 0..m {
            s = self.substep(&s, u, hs);
        }
        s
    }

    /// One RK4 substep with the standstill and steering-limit logic.
    fn substep(&self, x: &State, u: Applied, h: f64) -> State {
        if x[VX] <= 0.0 && u.accel <= 0.0 {
            return self.standstill(x, u, h);
        }
        let next = self.rk4(x, u, h);
        if next[VX] >= 0.0 {
            return self.limit_delta(next);
        }
        // Stopped within the substep: shorten it to the stopping instant (secant on vx),
        // then hold.
        let frac = (x[VX] / (x[VX] - next[VX])).clamp(0.0, 1.0);
        let mut s = self.limit_delta(self.rk4(x, u, frac * h));
        s[VX] = 0.0;
        s[VY] = 0.0;
        s[R] = 0.0;
        self.standstill(&s, u, (1.0 - frac) * h)
    }

    fn standstill(&self, x: &State, u: Applied, h: f64) -> State {
        let mut s = *x;
        s[VX] = 0.0;
        s[VY] = 0.0;
        s[R] = 0.0;
        s[DELTA] += u.gamma * h;
        self.limit_delta(s)
    }

    #[inline]
    fn limit_delta(&self, mut s: State) -> State {
        s[DELTA] = s[DELTA].clamp(-self.p.delta_max, self.p.delta_max);
        s
    }

    #[inline]
    fn rk4(&self, x: &State, u: Applied, h: f64) -> State {
        let k1 = self.rhs(x, u);
        let k2 = self.rhs(&add(x, 0.5 * h, &k1), u);
        let k3 = self.rhs(&add(x, 0.5 * h, &k2), u);
        let k4 = self.rhs(&add(x, h, &k3), u);
        let mut out = *x;
        for i in 0..NX {
            out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out
    }

    /// Lateral acceleration of the state `x` from the plant's own tyre forces,
    /// `(F_yf·cos δ + F_yr) / m` \[m/s²\]: with [`TyreModel::Linear`] exactly
    /// [`vehicle::lateral_accel`], with [`TyreModel::Fiala`] the saturating forces, so
    /// `|a_y| ≤ μ·g`. The dynamic model's quantity: meaningful at and above
    /// [`PlantSettings::v_dynamic`]; 0 at standstill.
    pub fn lateral_accel(&self, x: &State) -> f64 {
        let p = &self.p;
        if x[VX] <= 0.0 {
            return 0.0;
        }
        let inv_vx = 1.0 / x[VX];
        let alpha_f = x[DELTA] - (x[VY] + p.l1 * x[R]) * inv_vx;
        let alpha_r = (p.l2 * x[R] - x[VY]) * inv_vx;
        let f_yf = self
            .s
            .tyre
            .lateral_force(2.0 * p.c_af, self.fz_front, alpha_f);
        let f_yr = self
            .s
            .tyre
            .lateral_force(2.0 * p.c_ar, self.fz_rear, alpha_r);
        (f_yf * x[DELTA].cos() + f_yr) / p.mass
    }

    /// Time derivative of the true state (blended dynamic / kinematic model).
    pub fn derivative(&self, x: &State, u: &Input) -> State {
        let uc = self.clamp_input(u);
        self.rhs(
            x,
            Applied {
                gamma: uc[GAMMA],
                accel: uc[ACCEL],
            },
        )
    }

    fn rhs(&self, x: &State, u: Applied) -> State {
        let p = &self.p;
        let vx = x[VX].max(0.0);
        let (vy, r, d) = (x[VY], x[R], x[DELTA]);
        let (sin_t, cos_t) = x[THETA].sin_cos();
        // The steering stops at its limit.
        let gamma = if (d >= p.delta_max && u.gamma > 0.0) || (d <= -p.delta_max && u.gamma < 0.0) {
            0.0
        } else {
            u.gamma
        };
        let w = blend_weight(vx, self.s.v_kinematic, self.s.v_dynamic);
        let (mut dvx, mut dvy, mut dr) = (0.0, 0.0, 0.0);
        if w > 0.0 {
            let inv_vx = 1.0 / vx;
            let (sin_d, cos_d) = d.sin_cos();
            let alpha_f = d - (vy + p.l1 * r) * inv_vx;
            let alpha_r = (p.l2 * r - vy) * inv_vx;
            let f_yf = self
                .s
                .tyre
                .lateral_force(2.0 * p.c_af, self.fz_front, alpha_f);
            let f_yr = self
                .s
                .tyre
                .lateral_force(2.0 * p.c_ar, self.fz_rear, alpha_r);
            let fyf_c = f_yf * cos_d;
            dvx += w * (u.accel + r * vy - f_yf * sin_d / p.mass);
            dvy += w * ((fyf_c + f_yr) / p.mass - r * vx);
            dr += w * ((p.l1 * fyf_c - p.l2 * f_yr) / p.iz);
        }
        if w < 1.0 {
            let l = p.wheelbase();
            let (tan_d, cos_d) = (d.tan(), d.cos());
            let r_k = vx * tan_d / l;
            let vy_k = p.l2 * r_k;
            let dr_k = (u.accel * tan_d + vx * gamma / (cos_d * cos_d)) / l;
            let k = 1.0 - w;
            dvx += k * u.accel;
            dr += k * (dr_k + (r_k - r) / KINEMATIC_RELAXATION_S);
            dvy += k * (p.l2 * dr_k + (vy_k - vy) / KINEMATIC_RELAXATION_S);
        }
        let mut out = [0.0; NX];
        out[X] = vx * cos_t - vy * sin_t;
        out[Y] = vx * sin_t + vy * cos_t;
        out[THETA] = r;
        out[DELTA] = gamma;
        out[VX] = dvx;
        out[VY] = dvy;
        out[R] = dr;
        out
    }
}

/// Weight of the dynamic model at speed `vx`: 0 below `lo`, 1 above `hi`, smoothstep between.
#[inline]
fn blend_weight(vx: f64, lo: f64, hi: f64) -> f64 {
    if vx >= hi {
        1.0
    } else if vx <= lo {
        0.0
    } else {
        let s = (vx - lo) / (hi - lo);
        s * s * (3.0 - 2.0 * s)
    }
}

#[inline(always)]
fn add(x: &State, h: f64, k: &State) -> State {
    let mut out = *x;
    for i in 0..NX {
        out[i] += h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_blend_weight_is_monotone_and_bounded() {
        let mut prev = 0.0;
        for i in 0..=40 {
            let v = i as f64 * 0.1;
            let w = blend_weight(v, 1.0, 3.0);
            assert!((0.0..=1.0).contains(&w) && w >= prev, "{v}: {w}");
            prev = w;
        }
        assert_eq!(blend_weight(3.0, 1.0, 3.0), 1.0);
        assert_eq!(blend_weight(1.0, 1.0, 3.0), 0.0);
    }

    #[test]
    fn sim_substeps_keep_rk4_stable() {
        let p = VehicleParams::default();
        let plant = Plant::new(p, PlantSettings::default()).unwrap();
        assert_eq!(plant.substeps(30.0, 0.01), 1);
        assert_eq!(plant.substeps(5.0, 0.01), 1);
        assert_eq!(plant.substeps(3.0, 0.01), 2);
        assert!(plant.substeps(0.0, 0.01) <= 5);
        for i in 0..100 {
            let v = 0.5 * i as f64;
            let h = 0.01 / plant.substeps(v, 0.01) as f64;
            let lam = vehicle::lateral_eigen_magnitude(&p, v.max(1.0));
            assert!(h * lam <= 2.0 + 1e-12, "{v}");
        }
    }

    #[test]
    fn sim_lateral_accel_uses_the_plants_tyres() {
        let p = VehicleParams::default();
        let linear = Plant::new(p, PlantSettings::default()).unwrap();
        let fiala = Plant::new(
            p,
            PlantSettings {
                tyre: TyreModel::Fiala { mu: 0.5 },
                ..PlantSettings::default()
            },
        )
        .unwrap();
        // Small slip: both equal the planner's formula (Fiala's slope at 0 is C).
        let small = [0.0, 0.0, 0.0, 0.0002, 25.0, 0.0, 0.0];
        let lin = vehicle::lateral_accel(&p, &small);
        assert_eq!(linear.lateral_accel(&small), lin);
        assert!(
            (fiala.lateral_accel(&small) - lin).abs() < 0.02 * lin.abs(),
            "{lin}"
        );
        // Large slip on both axles: the linear formula goes past μg, Fiala's forces saturate
        // at μ·F_z per axle, so a_y = μ·g·(F_zf·cos δ + F_zr)/(m·g).
        let big = [0.0, 0.0, 0.0, 0.2, 25.0, -3.0, 0.0];
        assert!(vehicle::lateral_accel(&p, &big) > 20.0);
        let [fzf, fzr] = fiala.axle_loads();
        let want = 0.5 * (fzf * 0.2f64.cos() + fzr) / p.mass;
        assert!((fiala.lateral_accel(&big) - want).abs() < 1e-9);
        assert!(fiala.lateral_accel(&big) <= 0.5 * p.gravity + 1e-9);
        assert_eq!(fiala.lateral_accel(&[0.0; 7]), 0.0);
    }

    #[test]
    fn sim_kinematic_limit_matches_geometry() {
        // Below v_kinematic the yaw rate settles on vx·tanδ/L.
        let p = VehicleParams::default();
        let plant = Plant::new(p, PlantSettings::default()).unwrap();
        let x = [0.0, 0.0, 0.0, 0.2, 0.8, 0.0, 0.0];
        let s = plant.step(&x, &[0.0, 0.0], 1.0);
        let r_k = 0.8 * 0.2f64.tan() / p.wheelbase();
        assert!((s[R] - r_k).abs() < 1e-6, "{} vs {r_k}", s[R]);
        assert!((s[VY] - p.l2 * r_k).abs() < 1e-6);
    }
}
