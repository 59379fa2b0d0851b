//! Least-squares residuals of the cost (paper Eq. 1a, plus our documented extensions). The
//! stage cost is `½‖r_k‖²`, so each residual carries `√(2w)` and the cost is exactly
//! `Σ w·(…)²`:
//!
//! ```text
//! k < N:  r = [√(2w1)·a, √(2w2)·γ, √(2w_jerk)·(a − a_prev), √(2w3)·(vx − v_pre,k),
//!              √(2w_lane)·(y − y_t), √(2w_lat)·a_y]
//!         (the state terms are zero at k = 0, where the state is fixed)
//! k = N:  r = [√(2(w3 + w_ts))·(vx − v_pre,N), √(2w_tl)·(y − y_t), √(2w_th)·θ, √(2w_th)·δ,
//!              √(2w_lat)·a_y]
//!
//! The lateral acceleration is also paid at the last state: without it the optimiser could
//! end the plan with a swerve at the rollover limit, which brakes for free (the front tyre's
//! lateral force has a longitudinal component) and undercuts the cost of braking.
//! ```

use super::{IaProblem, A_PREV, NU, NX};
use crate::vehicle::{self, ACCEL, DELTA, GAMMA, THETA, VX, Y};

/// Residuals per stage.
pub(super) fn residual_count(k: usize, n: usize) -> usize {
    if k < n {
        6
    } else {
        5
    }
}

pub(super) fn residuals(
    p: &IaProblem,
    k: usize,
    x: &[f64],
    u: &[f64],
    r: &mut [f64],
    jac: Option<&mut [f64]>,
) {
    let w = &p.settings.weights;
    let n = p.dims.n;
    let nz = NX + NU;
    let s = |v: f64| (2.0 * v).sqrt();
    // (residual index, column, coefficient) entries of a linear map plus offsets
    if k < n {
        let state = if k > 0 { 1.0 } else { 0.0 };
        let (wa, wg, wj, wv, wl) = (
            s(w.accel),
            s(w.steer_rate),
            s(w.jerk),
            s(w.speed) * state,
            s(w.lane) * state,
        );
        r[0] = wa * u[ACCEL];
        r[1] = wg * u[GAMMA];
        r[2] = wj * (u[ACCEL] - x[A_PREV]);
        r[3] = wv * (x[VX] - p.v_pre[k]);
        r[4] = wl * (x[Y] - p.y_target);
        let wy = s(w.lateral_accel) * state;
        let mut xv = [0.0; vehicle::NX];
        xv.copy_from_slice(&x[..vehicle::NX]);
        let (ay, day) = vehicle::lateral_accel_gradient(&p.params, &xv);
        r[5] = wy * ay;
        if let Some(j) = jac {
            j.fill(0.0);
            j[NX + ACCEL] = wa;
            j[nz + NX + GAMMA] = wg;
            j[2 * nz + NX + ACCEL] = wj;
            j[2 * nz + A_PREV] = -wj;
            j[3 * nz + VX] = wv;
            j[4 * nz + Y] = wl;
            for (c, d) in j[5 * nz..5 * nz + vehicle::NX].iter_mut().zip(&day) {
                *c = wy * d;
            }
        }
    } else {
        let (wv, wl, wh) = (
            s(w.speed + w.terminal_speed),
            s(w.terminal_lane),
            s(w.terminal_heading),
        );
        r[0] = wv * (x[VX] - p.v_pre[k]);
        r[1] = wl * (x[Y] - p.y_target);
        r[2] = wh * x[THETA];
        r[3] = wh * x[DELTA];
        let wy = s(w.lateral_accel);
        let mut xv = [0.0; vehicle::NX];
        xv.copy_from_slice(&x[..vehicle::NX]);
        let (ay, day) = vehicle::lateral_accel_gradient(&p.params, &xv);
        r[4] = wy * ay;
        if let Some(j) = jac {
            j.fill(0.0);
            j[VX] = wv;
            j[nz + Y] = wl;
            j[2 * nz + THETA] = wh;
            j[3 * nz + DELTA] = wh;
            for (c, d) in j[4 * nz..4 * nz + vehicle::NX].iter_mut().zip(&day) {
                *c = wy * d;
            }
        }
    }
}
