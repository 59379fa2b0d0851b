//! Discrete-time vehicle map `x_{k+1} = F(x_k, u_k)` over one planning interval Δt, with the
//! input held constant over the interval (zero-order hold), or with the acceleration ramping
//! linearly from a given start value to `u_k`'s (first-order hold, [`step_ramp`]).
//!
//! The map is `substeps` equal steps of classic RK4. The lateral (vy, r) dynamics are stiff at
//! low speed (|λ| ≈ 180 s⁻¹ at 5 m/s), so the number of substeps is chosen from the lowest
//! speed expected in the interval by [`substeps_for`]. See the module documentation of
//! [`crate::vehicle`] for the measurements behind the rule.

use super::dynamics::{derivative, derivative_partials, lateral_eigen_magnitude, Partials};
use super::params::VehicleParams;
use super::state::{Input, State, ACCEL, DELTA, GAMMA, NU, NX, R, THETA, VX, VY, X, Y};

/// Jacobian of the discrete map: `J[i][j] = ∂F_i/∂z_j`, `z = [x_k (7 states), u_k (2 inputs)]`.
pub type DiscreteJacobian = [[f64; NX + NU]; NX];

/// How one planning interval is integrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretisation {
    /// Interval length Δt \[s\] (0.5 s in the paper).
    pub dt: f64,
    /// Number of equal RK4 substeps per interval (≥ 1).
    pub substeps: usize,
}

impl Discretisation {
    /// Planning interval of the paper, Δt = 0.5 s.
    pub const DEFAULT_DT: f64 = 0.5;

    /// Discretisation of an interval of length `dt` that is stable and accurate for every
    /// speed ≥ `vx_low` (see [`substeps_for`]).
    pub fn for_speed(p: &VehicleParams, vx_low: f64, dt: f64) -> Self {
        Self {
            dt,
            substeps: substeps_for(p, vx_low, dt),
        }
    }
}

/// Bound on `h·|λ_max|` for one RK4 substep of length h, where λ_max is the stiffest
/// eigenvalue of the lateral (vy, r) subsystem.
///
/// RK4's stability interval on the negative real axis ends at −2.785. Stability, not
/// accuracy, is the binding requirement: once stable, the position error on the test
/// manoeuvre is ≤ 1e-5 m, three orders below the 1 cm target (table in [`crate::vehicle`]).
/// The bound 2.0 (72 % of the real-axis limit) keeps `|R(hλ)| < 0.7` for both eigenvalues at
/// every speed (R = RK4 stability polynomial; the eigenvalues are complex above ≈ 17 m/s) and
/// leaves margin for the speed to fall within the interval: the step stays stable down to
/// about 0.72·`vx_low`, e.g. 3.6 m/s when planned at 5 m/s — more than the 1 m/s lost in one
/// 0.5 s interval at the planned braking bound −2 m/s².
pub const MAX_STEP_EIGEN_PRODUCT: f64 = 2.0;

/// Smallest number of RK4 substeps for an interval of length `dt` with speeds ≥ `vx_low`.
///
/// `vx_low` is clamped to at least `p.vx_min`; the stiffest eigenvalue λ_max of the linearised
/// (vy, r) subsystem is evaluated analytically at that speed (it grows roughly like 1/vx), and
/// the result is the smallest m with `(dt/m)·|λ_max| ≤` [`MAX_STEP_EIGEN_PRODUCT`].
/// Defaults, Δt = 0.5 s: 46 substeps at 5 m/s, 22 at 10, 10 at 20, 7 at 30, 6 at 40, 5 at 45.
pub fn substeps_for(p: &VehicleParams, vx_low: f64, dt: f64) -> usize {
    let vx = if vx_low.is_nan() {
        p.vx_min
    } else {
        vx_low.max(p.vx_min)
    };
    let lam = lateral_eigen_magnitude(p, vx);
    let m = (dt.abs() * lam / MAX_STEP_EIGEN_PRODUCT).ceil();
    if m.is_finite() && m >= 1.0 {
        m as usize
    } else {
        1
    }
}

/// RK4 stage nodes c_i and weights b_i.
const C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
const B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];

/// Discrete map: the state after `d.dt` seconds from `x` with `u` held constant.
pub fn step(p: &VehicleParams, d: &Discretisation, x: &State, u: &Input) -> State {
    step_impl(p, d, x, u, None)
}

/// Discrete map with the acceleration ramping linearly from `a_start` at the interval's start
/// to `u[ACCEL]` at its end (the steering rate is held): the state after `d.dt` seconds.
/// With `a_start == u[ACCEL]` it is bit for bit [`step`].
pub fn step_ramp(
    p: &VehicleParams,
    d: &Discretisation,
    x: &State,
    u: &Input,
    a_start: f64,
) -> State {
    step_impl(p, d, x, u, Some(a_start))
}

/// The input at time `t` from the interval's start: `u`, with the acceleration
/// `a0 + (a1 − a0)·t/Δt` when ramping from `a0`.
#[inline(always)]
fn input_at(u: &Input, ramp: Option<f64>, t: f64, dt: f64) -> Input {
    match ramp {
        None => *u,
        Some(a0) => [u[GAMMA], a0 + (u[ACCEL] - a0) * (t / dt)],
    }
}

fn step_impl(
    p: &VehicleParams,
    d: &Discretisation,
    x: &State,
    u: &Input,
    ramp: Option<f64>,
) -> State {
    let m = d.substeps.max(1);
    let h = d.dt / m as f64;
    let mut s = *x;
    for sub in 0..m {
        let t0 = sub as f64 * h;
        let mut acc = [0.0; NX];
        let mut k = [0.0; NX];
        for i in 0..4 {
            let mut z = s;
            for n in 0..NX {
                z[n] += C[i] * h * k[n];
            }
            let uz = input_at(u, ramp, t0 + C[i] * h, d.dt);
            k = derivative(p, &z, &uz);
            for n in 0..NX {
                acc[n] += B[i] * k[n];
            }
        }
        for n in 0..NX {
            s[n] += h * acc[n];
        }
    }
    s
}

/// Width of a sensitivity row: derivatives w.r.t. `[θ0, δ0, vx0, vy0, r0, γ, a]`, padded to 8.
///
/// The derivatives w.r.t. x0 and y0 are constant unit vectors (the dynamics do not depend on
/// position) and are not carried; the row of δ is known in closed form,
/// `∂δ/∂δ0 = 1`, `∂δ/∂γ = t`, because δ̇ = γ is integrated exactly by RK4.
const W: usize = 8;
const C_TH: usize = 0;
const C_D: usize = 1;
const C_VX: usize = 2;
const C_VY: usize = 3;
const C_R: usize = 4;
const C_G: usize = 5;
const C_A: usize = 6;
/// The ramp's start acceleration (first-order hold only).
const C_A0: usize = 7;
type Row = [f64; W];

/// Sensitivity rows of the states that feed back into the dynamics.
#[derive(Clone, Copy)]
struct Dyn {
    th: Row,
    vx: Row,
    vy: Row,
    r: Row,
}

/// Sensitivity rows of all propagated states (δ excluded, see [`W`]).
#[derive(Clone, Copy)]
struct Full {
    x: Row,
    y: Row,
    d: Dyn,
}

#[inline(always)]
fn lin3(a: f64, ra: &Row, b: f64, rb: &Row, c: f64, rc: &Row) -> Row {
    let mut o = [0.0; W];
    for q in 0..W {
        o[q] = a * ra[q] + b * rb[q] + c * rc[q];
    }
    o
}

#[inline(always)]
fn add_scaled(acc: &mut Row, w: f64, r: &Row) {
    for q in 0..W {
        acc[q] += w * r[q];
    }
}

/// Stage derivative of the sensitivities: `dk = J·S + ∂f/∂u`, for the state at time `t`
/// from the start of the interval (for the closed-form δ row). `ramp_end` is the weight
/// `t/Δt` of the end acceleration when the acceleration ramps (the start's is `1 − t/Δt`).
#[inline(always)]
fn stage_sens(j: &Partials, sz: &Dyn, t: f64, ramp_end: Option<f64>) -> Full {
    let x = lin3(j.x_th, &sz.th, j.x_vx, &sz.vx, j.x_vy, &sz.vy);
    let y = lin3(j.y_th, &sz.th, j.y_vx, &sz.vx, j.y_vy, &sz.vy);
    let th = sz.r;
    let mut vx = lin3(j.vx_vx, &sz.vx, j.vx_vy, &sz.vy, j.vx_r, &sz.r);
    match ramp_end {
        None => vx[C_A] += 1.0,
        Some(w) => {
            vx[C_A] += w;
            vx[C_A0] += 1.0 - w;
        }
    }
    vx[C_D] += j.vx_d;
    vx[C_G] += j.vx_d * t;
    let mut vy = lin3(j.vy_vx, &sz.vx, j.vy_vy, &sz.vy, j.vy_r, &sz.r);
    vy[C_D] += j.vy_d;
    vy[C_G] += j.vy_d * t;
    let mut r = lin3(j.r_vx, &sz.vx, j.r_vy, &sz.vy, j.r_r, &sz.r);
    r[C_D] += j.r_d;
    r[C_G] += j.r_d * t;
    Full {
        x,
        y,
        d: Dyn { th, vx, vy, r },
    }
}

/// Discrete map and its exact Jacobian (derivative of the RK4 map itself, obtained by
/// propagating forward sensitivities through every stage with the analytic partial
/// derivatives of the continuous model). Columns: 7 states, then the 2 inputs.
///
/// The returned state is bit-for-bit the one [`step`] returns.
pub fn step_jacobian(
    p: &VehicleParams,
    d: &Discretisation,
    x: &State,
    u: &Input,
) -> (State, DiscreteJacobian) {
    let (s, j, _) = step_jacobian_impl(p, d, x, u, None);
    (s, j)
}

/// [`step_ramp`] and its exact Jacobian: the columns of [`step_jacobian`] (the acceleration
/// column is the derivative w.r.t. the end value `u[ACCEL]`) and, separately, the derivative
/// w.r.t. the start value `a_start`. The returned state is bit for bit [`step_ramp`]'s.
pub fn step_jacobian_ramp(
    p: &VehicleParams,
    d: &Discretisation,
    x: &State,
    u: &Input,
    a_start: f64,
) -> (State, DiscreteJacobian, State) {
    step_jacobian_impl(p, d, x, u, Some(a_start))
}

fn step_jacobian_impl(
    p: &VehicleParams,
    d: &Discretisation,
    x: &State,
    u: &Input,
    ramp: Option<f64>,
) -> (State, DiscreteJacobian, State) {
    let m = d.substeps.max(1);
    let h = d.dt / m as f64;
    let mut s = *x;
    let unit = |c: usize| {
        let mut r = [0.0; W];
        r[c] = 1.0;
        r
    };
    let mut sn = Full {
        x: [0.0; W],
        y: [0.0; W],
        d: Dyn {
            th: unit(C_TH),
            vx: unit(C_VX),
            vy: unit(C_VY),
            r: unit(C_R),
        },
    };
    let zero = Full {
        x: [0.0; W],
        y: [0.0; W],
        d: Dyn {
            th: [0.0; W],
            vx: [0.0; W],
            vy: [0.0; W],
            r: [0.0; W],
        },
    };
    for sub in 0..m {
        let t0 = sub as f64 * h;
        let mut acc = [0.0; NX];
        let mut acc_s = zero;
        let mut k = [0.0; NX];
        let mut dk = zero;
        for i in 0..4 {
            let ch = C[i] * h;
            let mut z = s;
            for n in 0..NX {
                z[n] += ch * k[n];
            }
            let mut sz = sn.d;
            add_scaled(&mut sz.th, ch, &dk.d.th);
            add_scaled(&mut sz.vx, ch, &dk.d.vx);
            add_scaled(&mut sz.vy, ch, &dk.d.vy);
            add_scaled(&mut sz.r, ch, &dk.d.r);
            let ts = t0 + ch;
            let uz = input_at(u, ramp, ts, d.dt);
            let (kz, jz) = derivative_partials(p, &z, &uz);
            k = kz;
            dk = stage_sens(&jz, &sz, ts, ramp.map(|_| ts / d.dt));
            for n in 0..NX {
                acc[n] += B[i] * k[n];
            }
            add_scaled(&mut acc_s.x, B[i], &dk.x);
            add_scaled(&mut acc_s.y, B[i], &dk.y);
            add_scaled(&mut acc_s.d.th, B[i], &dk.d.th);
            add_scaled(&mut acc_s.d.vx, B[i], &dk.d.vx);
            add_scaled(&mut acc_s.d.vy, B[i], &dk.d.vy);
            add_scaled(&mut acc_s.d.r, B[i], &dk.d.r);
        }
        for n in 0..NX {
            s[n] += h * acc[n];
        }
        add_scaled(&mut sn.x, h, &acc_s.x);
        add_scaled(&mut sn.y, h, &acc_s.y);
        add_scaled(&mut sn.d.th, h, &acc_s.d.th);
        add_scaled(&mut sn.d.vx, h, &acc_s.d.vx);
        add_scaled(&mut sn.d.vy, h, &acc_s.d.vy);
        add_scaled(&mut sn.d.r, h, &acc_s.d.r);
    }
    // Scatter into the (state, input) column layout.
    let mut jac = [[0.0; NX + NU]; NX];
    let put = |row: &mut [f64; NX + NU], r: &Row| {
        row[THETA] = r[C_TH];
        row[DELTA] = r[C_D];
        row[VX] = r[C_VX];
        row[VY] = r[C_VY];
        row[R] = r[C_R];
        row[NX + GAMMA] = r[C_G];
        row[NX + ACCEL] = r[C_A];
    };
    put(&mut jac[X], &sn.x);
    put(&mut jac[Y], &sn.y);
    put(&mut jac[THETA], &sn.d.th);
    put(&mut jac[VX], &sn.d.vx);
    put(&mut jac[VY], &sn.d.vy);
    put(&mut jac[R], &sn.d.r);
    jac[X][X] += 1.0;
    jac[Y][Y] += 1.0;
    jac[DELTA][DELTA] = 1.0;
    jac[DELTA][NX + GAMMA] = d.dt;
    let mut d_start = [0.0; NX];
    d_start[X] = sn.x[C_A0];
    d_start[Y] = sn.y[C_A0];
    d_start[THETA] = sn.d.th[C_A0];
    d_start[VX] = sn.d.vx[C_A0];
    d_start[VY] = sn.d.vy[C_A0];
    d_start[R] = sn.d.r[C_A0];
    (s, jac, d_start)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::dynamics::lateral_eigenvalues;

    #[test]
    fn substeps_documented_values() {
        let p = VehicleParams::default();
        let got: Vec<usize> = [5.0, 10.0, 20.0, 30.0, 40.0, 45.0]
            .iter()
            .map(|&v| substeps_for(&p, v, 0.5))
            .collect();
        assert_eq!(got, vec![46, 22, 10, 7, 6, 5]);
    }

    #[test]
    fn substeps_clamp_low_speed_and_scale_with_dt() {
        let p = VehicleParams::default();
        let at_min = substeps_for(&p, p.vx_min, 0.5);
        assert_eq!(substeps_for(&p, 0.0, 0.5), at_min);
        assert_eq!(substeps_for(&p, -3.0, 0.5), at_min);
        assert_eq!(substeps_for(&p, f64::NAN, 0.5), at_min);
        assert!(substeps_for(&p, 10.0, 1.0) >= 2 * substeps_for(&p, 10.0, 0.5) - 1);
        assert_eq!(substeps_for(&p, 30.0, 1e-4), 1);
        // Monotone: lower speed never needs fewer substeps.
        let mut prev = usize::MAX;
        let mut v = 5.0;
        while v <= 45.0 {
            let m = substeps_for(&p, v, 0.5);
            assert!(m <= prev, "{v}: {m} > {prev}");
            prev = m;
            v += 0.25;
        }
    }

    #[test]
    fn substep_respects_rk4_stability() {
        // |R(hλ)| < 1 for both lateral eigenvalues at every speed, with margin.
        let p = VehicleParams::default();
        let mut v = 5.0;
        while v <= 45.0 {
            let m = substeps_for(&p, v, 0.5);
            let h = 0.5 / m as f64;
            for (re, im) in lateral_eigenvalues(&p, v) {
                let (zr, zi) = (h * re, h * im);
                // R(z) = 1 + z + z²/2 + z³/6 + z⁴/24, evaluated in complex arithmetic.
                let mut acc = (1.0, 0.0);
                let mut term = (1.0, 0.0);
                for k in 1..=4 {
                    let t = (term.0 * zr - term.1 * zi, term.0 * zi + term.1 * zr);
                    term = (t.0 / k as f64, t.1 / k as f64);
                    acc = (acc.0 + term.0, acc.1 + term.1);
                }
                let mag = acc.0.hypot(acc.1);
                assert!(mag < 0.7, "v = {v}, m = {m}, |R| = {mag}");
            }
            v += 0.5;
        }
    }

    #[test]
    fn ramp_without_change_is_the_held_step() {
        let p = VehicleParams::default();
        let d = Discretisation {
            dt: 0.5,
            substeps: 7,
        };
        let x = [1.0, 2.0, 0.2, 0.03, 25.0, 0.1, 0.05];
        let u = [0.1, -1.0];
        assert_eq!(step_ramp(&p, &d, &x, &u, -1.0), step(&p, &d, &x, &u));
        let (s, j, _) = step_jacobian_ramp(&p, &d, &x, &u, -1.0);
        assert_eq!(s, step(&p, &d, &x, &u));
        assert_eq!(s, step_ramp(&p, &d, &x, &u, -1.0));
        assert_eq!(j.len(), NX);
    }

    #[test]
    fn ramp_speed_is_the_trapezoid_and_matches_a_fine_integration() {
        // Straight driving: vx integrates the ramp exactly, v1 = v0 + (a0 + a1)/2·Δt.
        let p = VehicleParams::default();
        let d = Discretisation::for_speed(&p, 20.0, 0.5);
        let x = [0.0, 0.0, 0.0, 0.0, 25.0, 0.0, 0.0];
        let s = step_ramp(&p, &d, &x, &[0.0, 1.0], -1.0);
        assert!((s[VX] - 25.0).abs() < 1e-12, "{}", s[VX]);
        // distance: v0·Δt + a0·Δt²/2 + (a1 − a0)·Δt²/6
        let want = 25.0 * 0.5 - 0.125 + 2.0 * 0.25 / 6.0;
        assert!((s[X] - want).abs() < 1e-12, "{} vs {want}", s[X]);
        // A turning manoeuvre against the same ramp integrated with 40× finer held steps
        // (each fine step holds the ramp's value at its midpoint).
        let x = [1.0, 2.0, 0.2, 0.03, 22.0, 0.1, 0.05];
        let u = [0.05, 1.5];
        let coarse = step_ramp(&p, &d, &x, &u, -0.5);
        let n = 40 * d.substeps;
        let h = 0.5 / n as f64;
        let mut f = x;
        for i in 0..n {
            let a = -0.5 + (1.5 + 0.5) * ((i as f64 + 0.5) * h / 0.5);
            f = step(&p, &Discretisation { dt: h, substeps: 1 }, &f, &[u[0], a]);
        }
        // The same with the acceleration held, for scale: RK4's own truncation error.
        let held = step(&p, &d, &x, &u);
        let mut fh = x;
        for _ in 0..n {
            fh = step(&p, &Discretisation { dt: h, substeps: 1 }, &fh, &u);
        }
        for i in 0..NX {
            let (e_ramp, e_held) = ((coarse[i] - f[i]).abs(), (held[i] - fh[i]).abs());
            println!("state {i}: ramp error {e_ramp:.2e}, held error {e_held:.2e}");
            assert!(
                e_ramp <= 2.0 * e_held + 1e-9,
                "state {i}: {e_ramp} vs held {e_held}"
            );
        }
    }

    #[test]
    fn ramp_jacobian_matches_central_differences() {
        let p = VehicleParams::default();
        let d = Discretisation {
            dt: 0.5,
            substeps: 7,
        };
        let x = [1.0, 2.0, 0.2, 0.03, 25.0, 0.1, 0.05];
        let u = [0.1, -1.0];
        let a0 = 0.7;
        let (_, j, ja0) = step_jacobian_ramp(&p, &d, &x, &u, a0);
        let eps = 1e-6;
        for c in 0..NX + NU + 1 {
            let eval = |e: f64| {
                let mut xx = x;
                let mut uu = u;
                let mut aa = a0;
                if c < NX {
                    xx[c] += e;
                } else if c < NX + NU {
                    uu[c - NX] += e;
                } else {
                    aa += e;
                }
                step_ramp(&p, &d, &xx, &uu, aa)
            };
            let (fp, fm) = (eval(eps), eval(-eps));
            for i in 0..NX {
                let fd = (fp[i] - fm[i]) / (2.0 * eps);
                let an = if c < NX + NU { j[i][c] } else { ja0[i] };
                assert!(
                    (fd - an).abs() < 1e-6 * (1.0 + fd.abs()),
                    "∂{i}/∂{c}: {an} vs {fd}"
                );
            }
        }
    }

    #[test]
    fn jacobian_value_matches_step() {
        let p = VehicleParams::default();
        let d = Discretisation {
            dt: 0.5,
            substeps: 7,
        };
        let x = [1.0, 2.0, 0.2, 0.03, 25.0, 0.1, 0.05];
        let u = [0.1, -1.0];
        let (s, _) = step_jacobian(&p, &d, &x, &u);
        assert_eq!(s, step(&p, &d, &x, &u));
        assert!((s[DELTA] - (0.03 + 0.05)).abs() < 1e-14);
    }
}
