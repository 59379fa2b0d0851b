//! Lateral LQR: the path-error model, its exact discretisation, the discrete-time Riccati
//! equation and a gain table over speed. Small fixed-size matrix code, written out by hand.
//!
//! # Error model
//!
//! State `ξ = [e_y, ė_y, e_ψ, ė_ψ, δ̃]`, input `γ̃`: lateral offset of the CG from the
//! reference path and its rate, heading error and its rate, steering-angle error, and the
//! steering-rate deviation from the plan's (Rajamani, *Vehicle Dynamics and Control*,
//! §2.5, with the steering angle appended as a state because the car's input is the steering
//! rate). With axle stiffnesses `Cf = 2·c_af`, `Cr = 2·c_ar`:
//!
//! ```text
//! ë_y = −(Cf+Cr)/(m·vx)·ė_y + (Cf+Cr)/m·e_ψ + (Cr·l2 − Cf·l1)/(m·vx)·ė_ψ + Cf/m·δ̃
//! ë_ψ = (Cr·l2 − Cf·l1)/(Iz·vx)·ė_y + (Cf·l1 − Cr·l2)/Iz·e_ψ
//!       − (Cf·l1² + Cr·l2²)/(Iz·vx)·ė_ψ + Cf·l1/Iz·δ̃
//! δ̃̇ = γ̃
//! ```
//!
//! The errors are measured against the plan's own states (heading, yaw rate, steering) at
//! the closest point, not against the path tangent, so a plan that satisfies the model makes
//! the error dynamics homogeneous (no curvature disturbance term); the plan's steering and
//! steering rate are the feed-forward.

use crate::vehicle::VehicleParams;

/// Dimension of the lateral error state.
pub const NE: usize = 5;
/// A square matrix of the error-state size.
pub type Mat = [[f64; NE]; NE];
/// A vector of the error-state size (also a gain row).
pub type Vec5 = [f64; NE];

/// Continuous-time error model `(A, B)` at speed `vx` (see the module documentation).
pub fn error_model(p: &VehicleParams, vx: f64) -> (Mat, Vec5) {
    let cf = 2.0 * p.c_af;
    let cr = 2.0 * p.c_ar;
    let (m, iz, l1, l2) = (p.mass, p.iz, p.l1, p.l2);
    let mut a = [[0.0; NE]; NE];
    a[0][1] = 1.0;
    a[1][1] = -(cf + cr) / (m * vx);
    a[1][2] = (cf + cr) / m;
    a[1][3] = (cr * l2 - cf * l1) / (m * vx);
    a[1][4] = cf / m;
    a[2][3] = 1.0;
    a[3][1] = (cr * l2 - cf * l1) / (iz * vx);
    a[3][2] = (cf * l1 - cr * l2) / iz;
    a[3][3] = -(cf * l1 * l1 + cr * l2 * l2) / (iz * vx);
    a[3][4] = cf * l1 / iz;
    let mut b = [0.0; NE];
    b[4] = 1.0;
    (a, b)
}

/// Zero-order-hold discretisation over `t` seconds: `A_d = e^{A·t}`, `B_d = ∫₀ᵗ e^{A·τ}dτ·B`,
/// from the exponential of the augmented 6×6 matrix `[[A, B], [0, 0]]·t` (scaling and
/// squaring with a degree-12 Taylor polynomial).
pub fn discretise(a: &Mat, b: &Vec5, t: f64) -> (Mat, Vec5) {
    const M: usize = NE + 1;
    let mut z = [[0.0; M]; M];
    for i in 0..NE {
        for j in 0..NE {
            z[i][j] = a[i][j] * t;
        }
        z[i][NE] = b[i] * t;
    }
    let norm = z
        .iter()
        .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.25 {
        scale *= 0.5;
        squarings += 1;
    }
    for row in z.iter_mut() {
        for v in row.iter_mut() {
            *v *= scale;
        }
    }
    // Taylor: E = I + Z + Z²/2! + … + Z¹²/12!.
    let mut e = [[0.0; M]; M];
    let mut term = [[0.0; M]; M];
    for i in 0..M {
        e[i][i] = 1.0;
        term[i][i] = 1.0;
    }
    for k in 1..=12 {
        term = mul6(&term, &z);
        for row in term.iter_mut() {
            for v in row.iter_mut() {
                *v /= k as f64;
            }
        }
        for i in 0..M {
            for j in 0..M {
                e[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        e = mul6(&e, &e);
    }
    let mut ad = [[0.0; NE]; NE];
    let mut bd = [0.0; NE];
    for i in 0..NE {
        for j in 0..NE {
            ad[i][j] = e[i][j];
        }
        bd[i] = e[i][NE];
    }
    (ad, bd)
}

fn mul6(a: &[[f64; NE + 1]; NE + 1], b: &[[f64; NE + 1]; NE + 1]) -> [[f64; NE + 1]; NE + 1] {
    let mut c = [[0.0; NE + 1]; NE + 1];
    for i in 0..NE + 1 {
        for k in 0..NE + 1 {
            let aik = a[i][k];
            if aik != 0.0 {
                for j in 0..NE + 1 {
                    c[i][j] += aik * b[k][j];
                }
            }
        }
    }
    c
}

/// Result of [`solve_dare`].
#[derive(Debug, Clone, Copy)]
pub struct DareSolution {
    /// The stabilising solution P (symmetric).
    pub p: Mat,
    /// The gain row K of `u = −K·ξ`.
    pub k: Vec5,
    /// Riccati iterations used.
    pub iterations: usize,
    /// Whether the relative change fell below the tolerance.
    pub converged: bool,
}

/// Solves the discrete-time algebraic Riccati equation for a single-input system,
/// `P = Q + AᵀPA − AᵀPB·(R + BᵀPB)⁻¹·BᵀPA` with diagonal `Q = diag(q)` and scalar `R = r`, by
/// iterating the Riccati recursion from `p0` (warm start; the zero matrix is a valid cold
/// start) until the largest entry change is below `tol` times the largest entry, or
/// `max_iter` iterations.
pub fn solve_dare(
    a: &Mat,
    b: &Vec5,
    q: &Vec5,
    r: f64,
    p0: &Mat,
    tol: f64,
    max_iter: usize,
) -> DareSolution {
    let mut p = *p0;
    let mut k = [0.0; NE];
    for it in 1..=max_iter {
        // PA = P·A, PB = P·B.
        let pa = mul(&p, a);
        let pb = mat_vec(&p, b);
        // BᵀPA (row), BᵀPB (scalar).
        let mut bpa = [0.0; NE];
        for j in 0..NE {
            for i in 0..NE {
                bpa[j] += b[i] * pa[i][j];
            }
        }
        let bpb: f64 = (0..NE).map(|i| b[i] * pb[i]).sum();
        let s = r + bpb;
        for j in 0..NE {
            k[j] = bpa[j] / s;
        }
        // P⁺ = Q + AᵀPA − (BᵀPA)ᵀ·K.
        let mut next = [[0.0; NE]; NE];
        let mut change: f64 = 0.0;
        let mut big: f64 = 0.0;
        for i in 0..NE {
            for j in i..NE {
                let mut v = if i == j { q[i] } else { 0.0 };
                for l in 0..NE {
                    v += a[l][i] * pa[l][j];
                }
                v -= bpa[i] * k[j];
                next[i][j] = v;
                next[j][i] = v;
                change = change.max((v - p[i][j]).abs());
                big = big.max(v.abs());
            }
        }
        p = next;
        if change <= tol * big {
            return DareSolution {
                p,
                k: gain(&p, a, b, r),
                iterations: it,
                converged: true,
            };
        }
    }
    DareSolution {
        p,
        k: gain(&p, a, b, r),
        iterations: max_iter,
        converged: false,
    }
}

/// `K = (R + BᵀPB)⁻¹·BᵀPA`.
fn gain(p: &Mat, a: &Mat, b: &Vec5, r: f64) -> Vec5 {
    let pa = mul(p, a);
    let pb = mat_vec(p, b);
    let s = r + (0..NE).map(|i| b[i] * pb[i]).sum::<f64>();
    let mut k = [0.0; NE];
    for j in 0..NE {
        for i in 0..NE {
            k[j] += b[i] * pa[i][j];
        }
        k[j] /= s;
    }
    k
}

fn mul(a: &Mat, b: &Mat) -> Mat {
    let mut c = [[0.0; NE]; NE];
    for i in 0..NE {
        for k in 0..NE {
            let aik = a[i][k];
            if aik != 0.0 {
                for j in 0..NE {
                    c[i][j] += aik * b[k][j];
                }
            }
        }
    }
    c
}

fn mat_vec(a: &Mat, x: &Vec5) -> Vec5 {
    let mut y = [0.0; NE];
    for i in 0..NE {
        for j in 0..NE {
            y[i] += a[i][j] * x[j];
        }
    }
    y
}

/// LQR gains tabulated over speed, interpolated linearly in between.
#[derive(Debug, Clone)]
pub struct GainTable {
    v0: f64,
    dv: f64,
    gains: Vec<Vec5>,
    /// Total Riccati iterations spent building the table.
    pub iterations: usize,
}

impl GainTable {
    /// Gains for speeds `v_lo, v_lo + dv, …` up to at least `v_hi`, for the error model
    /// discretised at the control step `t`, weights `q` (diagonal of Q) and `r`. Each speed's
    /// Riccati iteration starts from the previous speed's solution. Returns `None` when a
    /// solution does not converge or is not finite.
    pub fn build(
        p: &VehicleParams,
        q: &Vec5,
        r: f64,
        t: f64,
        v_lo: f64,
        v_hi: f64,
        dv: f64,
    ) -> Option<Self> {
        let n = ((v_hi - v_lo) / dv).ceil().max(0.0) as usize + 1;
        let mut gains = Vec::with_capacity(n);
        let mut prev = [[0.0; NE]; NE];
        let mut iterations = 0;
        // Start at the highest speed (slowest dynamics, the best-conditioned cold start).
        for i in (0..n).rev() {
            let v = v_lo + i as f64 * dv;
            let (a, b) = error_model(p, v);
            let (ad, bd) = discretise(&a, &b, t);
            let sol = solve_dare(&ad, &bd, q, r, &prev, 1e-11, 200_000);
            iterations += sol.iterations;
            if !sol.converged || sol.k.iter().any(|k| !k.is_finite()) {
                return None;
            }
            prev = sol.p;
            gains.push(sol.k);
        }
        gains.reverse();
        Some(Self {
            v0: v_lo,
            dv,
            gains,
            iterations,
        })
    }

    /// The gain row at speed `v` (clamped to the table's range).
    #[inline]
    pub fn gain(&self, v: f64) -> Vec5 {
        let last = self.gains.len() - 1;
        let f = ((v - self.v0) / self.dv).clamp(0.0, last as f64);
        let f = if f.is_nan() { 0.0 } else { f };
        let i = (f.floor() as usize).min(last.saturating_sub(1));
        if last == 0 {
            return self.gains[0];
        }
        let w = f - i as f64;
        let (g0, g1) = (&self.gains[i], &self.gains[i + 1]);
        let mut g = [0.0; NE];
        for j in 0..NE {
            g[j] = g0[j] + w * (g1[j] - g0[j]);
        }
        g
    }

    /// Number of tabulated speeds.
    pub fn len(&self) -> usize {
        self.gains.len()
    }

    /// Whether the table is empty (never, once built).
    pub fn is_empty(&self) -> bool {
        self.gains.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_discretise_matches_euler_for_tiny_step() {
        let p = VehicleParams::default();
        let (a, b) = error_model(&p, 20.0);
        let t = 1e-9;
        let (ad, bd) = discretise(&a, &b, t);
        for i in 0..NE {
            for j in 0..NE {
                let expect = if i == j { 1.0 } else { 0.0 } + a[i][j] * t;
                assert!((ad[i][j] - expect).abs() < 1e-12, "{i},{j}");
            }
            assert!((bd[i] - b[i] * t).abs() < 1e-15);
        }
    }

    #[test]
    fn tracking_discretise_composes() {
        // e^{A·2t} = (e^{A·t})².
        let p = VehicleParams::default();
        let (a, b) = error_model(&p, 5.0);
        let (a1, _) = discretise(&a, &b, 0.01);
        let (a2, _) = discretise(&a, &b, 0.02);
        let sq = mul(&a1, &a1);
        for i in 0..NE {
            for j in 0..NE {
                assert!((sq[i][j] - a2[i][j]).abs() < 1e-10 * (1.0 + a2[i][j].abs()));
            }
        }
    }

    #[test]
    fn tracking_lqr_closed_loop_is_stable_and_satisfies_the_dare() {
        let p = VehicleParams::default();
        let q = [10.0, 1.0, 10.0, 1.0, 1.0];
        let r = 1.0;
        for v in [3.0, 10.0, 30.0, 45.0] {
            let (a, b) = error_model(&p, v);
            let (ad, bd) = discretise(&a, &b, 0.01);
            let sol = solve_dare(&ad, &bd, &q, r, &[[0.0; NE]; NE], 1e-12, 500_000);
            assert!(sol.converged, "{v}");
            // Residual of the DARE.
            let pa = mul(&sol.p, &ad);
            let pb = mat_vec(&sol.p, &bd);
            let s = r + (0..NE).map(|i| bd[i] * pb[i]).sum::<f64>();
            let mut bpa = [0.0; NE];
            for j in 0..NE {
                for i in 0..NE {
                    bpa[j] += bd[i] * pa[i][j];
                }
            }
            let big = sol.p.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
            for i in 0..NE {
                for j in 0..NE {
                    let mut v2 = if i == j { q[i] } else { 0.0 };
                    for l in 0..NE {
                        v2 += ad[l][i] * pa[l][j];
                    }
                    v2 -= bpa[i] * bpa[j] / s;
                    assert!((v2 - sol.p[i][j]).abs() < 1e-8 * big, "{v}: {i},{j}");
                }
            }
            // Closed loop decays.
            let mut acl = ad;
            for i in 0..NE {
                for j in 0..NE {
                    acl[i][j] -= bd[i] * sol.k[j];
                }
            }
            let mut x = [1.0, 0.0, 0.1, 0.0, 0.0];
            for _ in 0..3000 {
                x = mat_vec(&acl, &x);
            }
            assert!(x.iter().all(|e| e.abs() < 1e-6), "{v}: {x:?}");
        }
    }

    #[test]
    fn tracking_gain_table_interpolates() {
        let p = VehicleParams::default();
        let q = [10.0, 1.0, 10.0, 1.0, 1.0];
        let t = GainTable::build(&p, &q, 1.0, 0.01, 5.0, 7.0, 1.0).unwrap();
        assert_eq!(t.len(), 3);
        let g5 = t.gain(5.0);
        let g6 = t.gain(6.0);
        let g55 = t.gain(5.5);
        for j in 0..NE {
            assert!((g55[j] - 0.5 * (g5[j] + g6[j])).abs() < 1e-12);
        }
        assert_eq!(t.gain(0.0), g5);
        assert_eq!(t.gain(100.0), t.gain(7.0));
    }
}
