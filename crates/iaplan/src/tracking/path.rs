//! Continuous reference from a plan's knots: cubic Hermite interpolation of the whole state
//! in time, with the model's derivatives at the knots.
//!
//! On interval k the plan's state moves under the held input `u_k`, so the slopes at both
//! ends are `f(x_k, u_k)` and `f(x_{k+1}, u_k)` ([`crate::vehicle::derivative`]); when the
//! acceleration ramps ([`crate::vehicle::AccelProfile::Ramp`]) each end's slope takes the
//! acceleration at that knot, and the input at τ the ramp's value. The
//! interpolant is C¹ in position and heading and reproduces δ exactly (δ̇ = γ_k is constant
//! on the interval). Interpolation error on the S1 plan (0.5 s knots), measured against the
//! plan integrated finely with its held inputs: see `tests/tracking.rs`. Outside the plan's
//! time span the position continues along the end's velocity and the other states are held.

use super::Reference;
use crate::vehicle::{derivative, Input, State, VehicleParams, ACCEL, GAMMA, NX, THETA, VX, X, Y};

/// The reference at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Interpolated state.
    pub x: State,
    /// Its time derivative.
    pub dx: State,
    /// Second time derivative of the position `[ẍ, ÿ]`.
    pub ddp: [f64; 2],
    /// The plan's input held at this instant (zero outside the plan's time span).
    pub u: Input,
}

/// Below this knot speed the model's derivative is not used for the slopes (it divides by
/// vx); the secant is used instead \[m/s\].
const SLOPE_MIN_SPEED: f64 = 1.0;

/// Samples `r` at time `tau`. `r.states` must not be empty.
pub fn sample(p: &VehicleParams, r: &Reference<'_>, tau: f64) -> Sample {
    let n = r.states.len() - 1;
    let input = |k: usize| -> Input {
        if r.inputs.is_empty() {
            [0.0, 0.0]
        } else {
            r.inputs[k.min(r.inputs.len() - 1)]
        }
    };
    let t_end = r.t0 + n as f64 * r.dt;
    if n == 0 || tau < r.t0 || tau > t_end {
        let (k, u_end) = if n == 0 || tau < r.t0 {
            (0, input(0))
        } else {
            (n, input(n.saturating_sub(1)))
        };
        let xk = r.states[k];
        let mut dx = slope_or_zero(p, &xk, &u_end);
        // Outside the plan the reference coasts: no acceleration, no steering.
        let u = [0.0, 0.0];
        let dt_out = if k == 0 { tau - r.t0 } else { tau - t_end };
        let mut x = xk;
        x[X] += dx[X] * dt_out;
        x[Y] += dx[Y] * dt_out;
        // Held: only the position moves.
        for i in 2..NX {
            dx[i] = 0.0;
        }
        return Sample {
            x,
            dx,
            ddp: [0.0, 0.0],
            u,
        };
    }
    let f = (tau - r.t0) / r.dt;
    let k = (f.floor() as usize).min(n - 1);
    let s = f - k as f64;
    let u_held = input(k);
    // Inputs at both knots and at tau: the acceleration ramps within the interval when the
    // plan says so (then vx is quadratic in time, which the cubic reproduces exactly).
    let (u0, u1, u) = match r.accel.ramp_start(r.inputs, k) {
        None => (u_held, u_held, u_held),
        Some(a0) => {
            let a1 = u_held[ACCEL];
            (
                [u_held[GAMMA], a0],
                u_held,
                [u_held[GAMMA], a0 + (a1 - a0) * (f - k as f64)],
            )
        }
    };
    let x0 = r.states[k];
    let mut x1 = r.states[k + 1];
    // Keep the heading continuous across a ±π wrap.
    x1[THETA] = x0[THETA] + wrap(x1[THETA] - x0[THETA]);
    let h = r.dt;
    let (m0, m1) = if x0[VX].min(x1[VX]) >= SLOPE_MIN_SPEED {
        (derivative(p, &x0, &u0), derivative(p, &x1, &u1))
    } else {
        let mut sec = [0.0; NX];
        for i in 0..NX {
            sec[i] = (x1[i] - x0[i]) / h;
        }
        (sec, sec)
    };
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    let d00 = 6.0 * s2 - 6.0 * s;
    let d10 = 3.0 * s2 - 4.0 * s + 1.0;
    let d01 = -d00;
    let d11 = 3.0 * s2 - 2.0 * s;
    let dd00 = 12.0 * s - 6.0;
    let dd10 = 6.0 * s - 4.0;
    let dd01 = -dd00;
    let dd11 = 6.0 * s - 2.0;
    let mut x = [0.0; NX];
    let mut dx = [0.0; NX];
    for i in 0..NX {
        x[i] = h00 * x0[i] + h10 * h * m0[i] + h01 * x1[i] + h11 * h * m1[i];
        dx[i] = (d00 * x0[i] + d10 * h * m0[i] + d01 * x1[i] + d11 * h * m1[i]) / h;
    }
    let mut ddp = [0.0; 2];
    for (j, i) in [X, Y].into_iter().enumerate() {
        ddp[j] = (dd00 * x0[i] + dd10 * h * m0[i] + dd01 * x1[i] + dd11 * h * m1[i]) / (h * h);
    }
    Sample { x, dx, ddp, u }
}

fn slope_or_zero(p: &VehicleParams, x: &State, u: &Input) -> State {
    if x[VX] >= SLOPE_MIN_SPEED {
        derivative(p, x, u)
    } else {
        let mut d = [0.0; NX];
        let (s, c) = x[THETA].sin_cos();
        d[X] = x[VX].max(0.0) * c;
        d[Y] = x[VX].max(0.0) * s;
        d
    }
}

/// Angle wrapped to (−π, π].
#[inline]
pub fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut w = a % TAU;
    if w > PI {
        w -= TAU;
    } else if w <= -PI {
        w += TAU;
    }
    w
}

/// Time of the point of the path closest to `(px, py)`, by safeguarded Newton iterations on
/// `g(τ) = (c(τ) − p)·ċ(τ)` from `tau0`. Returns the time and the sample there.
pub fn closest(
    p: &VehicleParams,
    r: &Reference<'_>,
    px: f64,
    py: f64,
    tau0: f64,
    max_step: f64,
) -> (f64, Sample) {
    let mut tau = tau0;
    let mut smp = sample(p, r, tau);
    for _ in 0..6 {
        let (dx, dy) = (smp.x[X] - px, smp.x[Y] - py);
        let (vx, vy) = (smp.dx[X], smp.dx[Y]);
        let v2 = vx * vx + vy * vy;
        if v2 < 1e-9 {
            break;
        }
        let g = dx * vx + dy * vy;
        let gp = v2 + dx * smp.ddp[0] + dy * smp.ddp[1];
        // Newton where the curvature term keeps it a descent step, else a Gauss–Newton step.
        let step = if gp > 0.1 * v2 { -g / gp } else { -g / v2 };
        let step = step.clamp(-max_step, max_step);
        tau += step;
        smp = sample(p, r, tau);
        if step.abs() < 1e-7 {
            break;
        }
    }
    (tau, smp)
}

/// Arc length of the path from `a` to `b` (negative if `b < a`), by 3-point Gauss–Legendre
/// quadrature of the speed on each piece between knots.
pub fn arc_length(p: &VehicleParams, r: &Reference<'_>, a: f64, b: f64) -> f64 {
    if a == b {
        return 0.0;
    }
    let (lo, hi, sign) = if a < b { (a, b, 1.0) } else { (b, a, -1.0) };
    const NODES: [f64; 3] = [-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4];
    const WEIGHTS: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let mut total = 0.0;
    let mut t = lo;
    let mut pieces = 0;
    while t < hi && pieces < 10_000 {
        // Next knot after t (pieces outside the plan are straight lines: one piece).
        let f = ((t - r.t0) / r.dt).floor() + 1.0;
        let knot = r.t0 + f * r.dt;
        let end = if knot > t { knot.min(hi) } else { hi };
        let (mid, half) = (0.5 * (t + end), 0.5 * (end - t));
        for (xi, w) in NODES.iter().zip(WEIGHTS) {
            let s = sample(p, r, mid + half * xi);
            total += w * half * s.dx[X].hypot(s.dx[Y]);
        }
        t = end;
        pieces += 1;
    }
    sign * total
}
