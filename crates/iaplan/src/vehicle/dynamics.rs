//! Continuous-time dynamic bicycle model with linear tyres (SPEC §2).
//!
//! ```text
//! α_f = δ − (vy + l1·r)/vx          α_r = (l2·r − vy)/vx
//! F_yf = 2·Cαf·α_f                  F_yr = 2·Cαr·α_r
//! ẋ = vx·cosθ − vy·sinθ             ẏ = vx·sinθ + vy·cosθ          θ̇ = r        δ̇ = γ
//! v̇x = a + r·vy − F_yf·sinδ/m       v̇y = (F_yf·cosδ + F_yr)/m − r·vx
//! ṙ  = (l1·F_yf·cosδ − l2·F_yr)/Iz
//! a_y = (F_yf·cosδ + F_yr)/m
//! ```
//!
//! Every function here divides by vx; callers must keep vx > 0 (the planner keeps
//! vx ≥ [`VehicleParams::vx_min`]).

use super::params::VehicleParams;
use super::state::{Input, State, ACCEL, DELTA, GAMMA, NU, NX, R, THETA, VX, VY};

/// Jacobian of the continuous dynamics: `J[i][j] = ∂ẋ_i/∂z_j` with `z = [x (7 states), u (2 inputs)]`.
pub type ContinuousJacobian = [[f64; NX + NU]; NX];

/// Quantities shared by the right-hand side and its derivatives.
#[derive(Clone, Copy)]
struct Forces {
    inv_vx: f64,
    cos_d: f64,
    sin_d: f64,
    /// Axle cornering stiffnesses (two tyres each).
    cf: f64,
    cr: f64,
    alpha_f: f64,
    alpha_r: f64,
    f_yf: f64,
    f_yr: f64,
}

#[inline(always)]
fn forces(p: &VehicleParams, x: &State) -> Forces {
    let inv_vx = 1.0 / x[VX];
    let (sin_d, cos_d) = x[DELTA].sin_cos();
    let cf = 2.0 * p.c_af;
    let cr = 2.0 * p.c_ar;
    let alpha_f = x[DELTA] - (x[VY] + p.l1 * x[R]) * inv_vx;
    let alpha_r = (p.l2 * x[R] - x[VY]) * inv_vx;
    Forces {
        inv_vx,
        cos_d,
        sin_d,
        cf,
        cr,
        alpha_f,
        alpha_r,
        f_yf: cf * alpha_f,
        f_yr: cr * alpha_r,
    }
}

/// Partial derivatives of the slip angles w.r.t. (δ, vx, vy, r); ∂α_r/∂δ = 0.
#[derive(Clone, Copy)]
struct SlipPartials {
    af_d: f64,
    af_vx: f64,
    af_vy: f64,
    af_r: f64,
    ar_vx: f64,
    ar_vy: f64,
    ar_r: f64,
}

#[inline(always)]
fn slip_partials(p: &VehicleParams, x: &State, f: &Forces) -> SlipPartials {
    let iv = f.inv_vx;
    SlipPartials {
        af_d: 1.0,
        af_vx: (x[VY] + p.l1 * x[R]) * iv * iv,
        af_vy: -iv,
        af_r: -p.l1 * iv,
        ar_vx: -f.alpha_r * iv,
        ar_vy: -iv,
        ar_r: p.l2 * iv,
    }
}

/// Right-hand side of the state equation, ẋ = f(x, u).
#[inline]
pub fn derivative(p: &VehicleParams, x: &State, u: &Input) -> State {
    let f = forces(p, x);
    rhs(p, x, u, &f)
}

#[inline(always)]
fn rhs(p: &VehicleParams, x: &State, u: &Input, f: &Forces) -> State {
    let (sin_t, cos_t) = x[THETA].sin_cos();
    let (vx, vy, r) = (x[VX], x[VY], x[R]);
    let fyf_c = f.f_yf * f.cos_d;
    [
        vx * cos_t - vy * sin_t,
        vx * sin_t + vy * cos_t,
        r,
        u[GAMMA],
        u[ACCEL] + r * vy - f.f_yf * f.sin_d / p.mass,
        (fyf_c + f.f_yr) / p.mass - r * vx,
        (p.l1 * fyf_c - p.l2 * f.f_yr) / p.iz,
    ]
}

/// Non-zero partial derivatives of the right-hand side (all others are structurally zero,
/// apart from ∂δ̇/∂γ = 1 and ∂v̇x/∂a = 1).
#[derive(Clone, Copy)]
pub(crate) struct Partials {
    /// ∂ẋ/∂θ, ∂ẋ/∂vx, ∂ẋ/∂vy.
    pub x_th: f64,
    pub x_vx: f64,
    pub x_vy: f64,
    /// ∂ẏ/∂θ, ∂ẏ/∂vx, ∂ẏ/∂vy.
    pub y_th: f64,
    pub y_vx: f64,
    pub y_vy: f64,
    /// ∂v̇x/∂(δ, vx, vy, r).
    pub vx_d: f64,
    pub vx_vx: f64,
    pub vx_vy: f64,
    pub vx_r: f64,
    /// ∂v̇y/∂(δ, vx, vy, r).
    pub vy_d: f64,
    pub vy_vx: f64,
    pub vy_vy: f64,
    pub vy_r: f64,
    /// ∂ṙ/∂(δ, vx, vy, r).
    pub r_d: f64,
    pub r_vx: f64,
    pub r_vy: f64,
    pub r_r: f64,
}

/// Right-hand side and its non-zero partial derivatives.
#[inline(always)]
pub(crate) fn derivative_partials(p: &VehicleParams, x: &State, u: &Input) -> (State, Partials) {
    let f = forces(p, x);
    let xd = rhs(p, x, u, &f);
    let s = slip_partials(p, x, &f);
    let (sin_t, cos_t) = x[THETA].sin_cos();
    let (vx, vy, r) = (x[VX], x[VY], x[R]);

    // Derivatives of the two force combinations F_yf·cosδ and F_yr.
    let cfc = f.cf * f.cos_d;
    let g_d = cfc * s.af_d - f.f_yf * f.sin_d; // ∂(F_yf cosδ)/∂δ
    let g_vx = cfc * s.af_vx;
    let g_vy = cfc * s.af_vy;
    let g_r = cfc * s.af_r;
    let h_vx = f.cr * s.ar_vx; // ∂F_yr/∂vx
    let h_vy = f.cr * s.ar_vy;
    let h_r = f.cr * s.ar_r;
    let im = 1.0 / p.mass;
    let ii = 1.0 / p.iz;
    let d = Partials {
        x_th: -vx * sin_t - vy * cos_t,
        x_vx: cos_t,
        x_vy: -sin_t,
        y_th: vx * cos_t - vy * sin_t,
        y_vx: sin_t,
        y_vy: cos_t,
        // v̇x = a + r·vy − F_yf·sinδ/m
        vx_d: -(f.cf * s.af_d * f.sin_d + f.f_yf * f.cos_d) * im,
        vx_vx: -f.cf * s.af_vx * f.sin_d * im,
        vx_vy: r - f.cf * s.af_vy * f.sin_d * im,
        vx_r: vy - f.cf * s.af_r * f.sin_d * im,
        vy_d: g_d * im,
        vy_vx: (g_vx + h_vx) * im - r,
        vy_vy: (g_vy + h_vy) * im,
        vy_r: (g_r + h_r) * im - vx,
        r_d: p.l1 * g_d * ii,
        r_vx: (p.l1 * g_vx - p.l2 * h_vx) * ii,
        r_vy: (p.l1 * g_vy - p.l2 * h_vy) * ii,
        r_r: (p.l1 * g_r - p.l2 * h_r) * ii,
    };
    (xd, d)
}

/// Right-hand side and its analytic Jacobian.
///
/// Column `j < NX` is `∂ẋ/∂x_j`; columns `NX + GAMMA` and `NX + ACCEL` are the input
/// derivatives. Columns `X` and `Y` are identically zero (the dynamics are invariant under
/// translation).
#[inline]
pub fn derivative_jacobian(p: &VehicleParams, x: &State, u: &Input) -> (State, ContinuousJacobian) {
    let (xd, d) = derivative_partials(p, x, u);
    let mut j = [[0.0; NX + NU]; NX];
    j[0][THETA] = d.x_th;
    j[0][VX] = d.x_vx;
    j[0][VY] = d.x_vy;
    j[1][THETA] = d.y_th;
    j[1][VX] = d.y_vx;
    j[1][VY] = d.y_vy;
    j[2][R] = 1.0;
    j[3][NX + GAMMA] = 1.0;
    j[4][DELTA] = d.vx_d;
    j[4][VX] = d.vx_vx;
    j[4][VY] = d.vx_vy;
    j[4][R] = d.vx_r;
    j[4][NX + ACCEL] = 1.0;
    j[5][DELTA] = d.vy_d;
    j[5][VX] = d.vy_vx;
    j[5][VY] = d.vy_vy;
    j[5][R] = d.vy_r;
    j[6][DELTA] = d.r_d;
    j[6][VX] = d.r_vx;
    j[6][VY] = d.r_vy;
    j[6][R] = d.r_r;
    (xd, j)
}

/// Front and rear slip angles `[α_f, α_r]` \[rad\].
#[inline]
pub fn slip_angles(p: &VehicleParams, x: &State) -> [f64; 2] {
    let f = forces(p, x);
    [f.alpha_f, f.alpha_r]
}

/// Slip angles and their gradients w.r.t. the state (`jac[0]` = ∇α_f, `jac[1]` = ∇α_r).
#[inline]
pub fn slip_angles_jacobian(p: &VehicleParams, x: &State) -> ([f64; 2], [[f64; NX]; 2]) {
    let f = forces(p, x);
    let s = slip_partials(p, x, &f);
    let mut jac = [[0.0; NX]; 2];
    jac[0][DELTA] = s.af_d;
    jac[0][VX] = s.af_vx;
    jac[0][VY] = s.af_vy;
    jac[0][R] = s.af_r;
    jac[1][VX] = s.ar_vx;
    jac[1][VY] = s.ar_vy;
    jac[1][R] = s.ar_r;
    ([f.alpha_f, f.alpha_r], jac)
}

/// Lateral acceleration of the CG, a_y = (F_yf·cosδ + F_yr)/m \[m/s²\] (positive = to the left).
#[inline]
pub fn lateral_accel(p: &VehicleParams, x: &State) -> f64 {
    let f = forces(p, x);
    (f.f_yf * f.cos_d + f.f_yr) / p.mass
}

/// Lateral acceleration and its gradient w.r.t. the state.
#[inline]
pub fn lateral_accel_gradient(p: &VehicleParams, x: &State) -> (f64, [f64; NX]) {
    let f = forces(p, x);
    let s = slip_partials(p, x, &f);
    let im = 1.0 / p.mass;
    let cfc = f.cf * f.cos_d;
    let mut g = [0.0; NX];
    g[DELTA] = (cfc * s.af_d - f.f_yf * f.sin_d) * im;
    g[VX] = (cfc * s.af_vx + f.cr * s.ar_vx) * im;
    g[VY] = (cfc * s.af_vy + f.cr * s.ar_vy) * im;
    g[R] = (cfc * s.af_r + f.cr * s.ar_r) * im;
    ((f.f_yf * f.cos_d + f.f_yr) / p.mass, g)
}

/// Eigenvalues of the linearised lateral (vy, r) subsystem at speed `vx` and δ = 0, as
/// `(re1, im1, re2, im2)`; `|λ|` of the stiffest one is `max(hypot(re1, im1), hypot(re2, im2))`.
pub(crate) fn lateral_eigenvalues(p: &VehicleParams, vx: f64) -> [(f64, f64); 2] {
    let cf = 2.0 * p.c_af;
    let cr = 2.0 * p.c_ar;
    let a11 = -(cf + cr) / (p.mass * vx);
    let a12 = -(cf * p.l1 - cr * p.l2) / (p.mass * vx) - vx;
    let a21 = -(cf * p.l1 - cr * p.l2) / (p.iz * vx);
    let a22 = -(cf * p.l1 * p.l1 + cr * p.l2 * p.l2) / (p.iz * vx);
    let half_tr = 0.5 * (a11 + a22);
    let disc = 0.25 * (a11 - a22) * (a11 - a22) + a12 * a21;
    if disc >= 0.0 {
        let s = disc.sqrt();
        [(half_tr - s, 0.0), (half_tr + s, 0.0)]
    } else {
        let s = (-disc).sqrt();
        [(half_tr, s), (half_tr, -s)]
    }
}

/// Magnitude of the stiffest eigenvalue of the lateral (vy, r) subsystem at speed `vx` and
/// δ = 0 \[1/s\]: what bounds an explicit integrator's step.
pub fn lateral_eigen_magnitude(p: &VehicleParams, vx: f64) -> f64 {
    lateral_eigenvalues(p, vx)
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_is_an_equilibrium_of_the_lateral_dynamics() {
        let p = VehicleParams::default();
        let x = [3.0, -2.0, 0.3, 0.0, 20.0, 0.0, 0.0];
        let d = derivative(&p, &x, &[0.0, 0.0]);
        assert!((d[0] - 20.0 * 0.3f64.cos()).abs() < 1e-12);
        assert!((d[1] - 20.0 * 0.3f64.sin()).abs() < 1e-12);
        for i in 2..NX {
            assert_eq!(d[i], 0.0, "component {i}");
        }
    }

    #[test]
    fn left_steer_turns_left() {
        let p = VehicleParams::default();
        let x = [0.0, 0.0, 0.0, 0.01, 20.0, 0.0, 0.0];
        let d = derivative(&p, &x, &[0.0, 0.0]);
        assert!(d[VY] > 0.0 && d[R] > 0.0, "{d:?}");
        assert!(lateral_accel(&p, &x) > 0.0);
        let [af, ar] = slip_angles(&p, &x);
        assert_eq!(af, 0.01);
        assert_eq!(ar, 0.0);
    }

    #[test]
    fn lateral_eigenvalues_match_spec_magnitudes() {
        let p = VehicleParams::default();
        // SPEC §2: about −25 s⁻¹ at 30 m/s and −60…−90 s⁻¹ at 10 m/s.
        let e30 = lateral_eigenvalues(&p, 30.0);
        let m30 = e30.iter().map(|(a, b)| a.hypot(*b)).fold(0.0, f64::max);
        assert!((20.0..30.0).contains(&m30), "{e30:?}");
        let e10 = lateral_eigenvalues(&p, 10.0);
        assert_eq!(e10[0].1, 0.0);
        assert!((-95.0..-80.0).contains(&e10[0].0), "{e10:?}");
        assert!((-65.0..-55.0).contains(&e10[1].0), "{e10:?}");
        for (re, _) in e10.iter().chain(e30.iter()) {
            assert!(*re < 0.0);
        }
    }
}
