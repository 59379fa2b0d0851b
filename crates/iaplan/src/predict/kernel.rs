//! Markov GP kernels in state-space form and their exact discretisation.
//!
//! A kernel whose process `z(t) ∈ ℝᴺ` obeys the linear SDE `ż = F z + L ξ`, `ξ` white noise
//! of spectral density `q_c` entering the last state (`L = e_N`), is discretised over a step
//! `h` into (Särkkä & Solin 2019, "Applied Stochastic Differential Equations", §6.2)
//!
//! ```text
//! Φ(h) = exp(F h),      Q(h) = q_c ∫₀ʰ Φ(s) L Lᵀ Φ(s)ᵀ ds.
//! ```
//!
//! Both are power series in `h` whose coefficients depend on `F` only, so they are
//! precomputed once: `Φ = Σ_k F^k h^k / k!` and, with `u_i = F^i L / i!`,
//! `Q = q_c Σ_{i,j} u_i u_jᵀ h^{i+j+1} / (i+j+1)`. For `h ≤ h₀ = 0.5/‖F‖∞` the series,
//! truncated after [`TERMS`] terms, is exact to rounding; longer steps are halved until they
//! fit and doubled back with `Φ(2h) = Φ(h)²`, `Q(2h) = Φ(h) Q(h) Φ(h)ᵀ + Q(h)`. A step costs
//! a few hundred flops, with no closed forms to lose digits to cancellation at small `h`.

/// Terms kept of each power series (`0.5¹⁷/17!` ≈ 5·10⁻²⁰).
pub const TERMS: usize = 17;

/// Transition and process noise of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc<const N: usize> {
    /// `Φ(h)`.
    pub phi: [[f64; N]; N],
    /// `Q(h)`, symmetric.
    pub q: [[f64; N]; N],
}

/// A state-space kernel with its precomputed series.
#[derive(Debug, Clone)]
pub struct Kernel<const N: usize> {
    phi_c: [[[f64; N]; N]; TERMS],
    q_c: [[[f64; N]; N]; TERMS],
    h0: f64,
}

fn mat_mul<const N: usize>(a: &[[f64; N]; N], b: &[[f64; N]; N]) -> [[f64; N]; N] {
    let mut c = [[0.0; N]; N];
    for i in 0..N {
        for k in 0..N {
            for j in 0..N {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}

/// `A P Aᵀ + Q`, exactly symmetric.
pub fn congruence<const N: usize>(
    a: &[[f64; N]; N],
    p: &[[f64; N]; N],
    q: &[[f64; N]; N],
) -> [[f64; N]; N] {
    let ap = mat_mul(a, p);
    let mut out = [[0.0; N]; N];
    for i in 0..N {
        for j in i..N {
            let mut s = q[i][j];
            for k in 0..N {
                s += ap[i][k] * a[j][k];
            }
            out[i][j] = s;
            out[j][i] = s;
        }
    }
    out
}

impl<const N: usize> Kernel<N> {
    /// Kernel of `ż = F z + e_N ξ`, `ξ` of spectral density `qc`.
    pub fn new(f: [[f64; N]; N], qc: f64) -> Self {
        let mut phi_c = [[[0.0; N]; N]; TERMS];
        let mut u = [[0.0; N]; TERMS];
        for i in 0..N {
            phi_c[0][i][i] = 1.0;
        }
        u[0][N - 1] = 1.0;
        for k in 1..TERMS {
            let prev = phi_c[k - 1];
            let m = mat_mul(&f, &prev);
            for i in 0..N {
                for j in 0..N {
                    phi_c[k][i][j] = m[i][j] / k as f64;
                }
                u[k][i] = f[i].iter().zip(&u[k - 1]).map(|(a, b)| a * b).sum::<f64>() / k as f64;
            }
        }
        let mut q_c = [[[0.0; N]; N]; TERMS];
        for n in 1..TERMS {
            for i in 0..n {
                let j = n - 1 - i;
                for a in 0..N {
                    for b in 0..N {
                        q_c[n][a][b] += qc * u[i][a] * u[j][b] / n as f64;
                    }
                }
            }
        }
        let norm = f
            .iter()
            .map(|r| r.iter().map(|a| a.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        let h0 = if norm > 0.0 {
            0.5 / norm
        } else {
            f64::INFINITY
        };
        Self { phi_c, q_c, h0 }
    }

    /// `Φ(h)` and `Q(h)` for a step `h ≥ 0` (non-finite entries for absurd `h`).
    pub fn disc(&self, h: f64) -> Disc<N> {
        let h = h.max(0.0);
        let halvings = if h > self.h0 {
            ((h / self.h0).log2().ceil() as i32).clamp(0, 1100)
        } else {
            0
        };
        let hs = h * 0.5f64.powi(halvings);
        let mut d = Disc {
            phi: [[0.0; N]; N],
            q: [[0.0; N]; N],
        };
        for i in 0..N {
            for j in 0..N {
                d.phi[i][j] = self
                    .phi_c
                    .iter()
                    .rev()
                    .fold(0.0, |acc, c| acc * hs + c[i][j]);
            }
            for j in i..N {
                let q = self.q_c.iter().rev().fold(0.0, |acc, c| acc * hs + c[i][j]);
                d.q[i][j] = q;
                d.q[j][i] = q;
            }
        }
        for _ in 0..halvings {
            d.q = congruence(&d.phi, &d.q, &d.q);
            d.phi = mat_mul(&d.phi, &d.phi);
        }
        d
    }
}

/// Longitudinal kernel: position and velocity with flat priors, acceleration a Matérn-3/2
/// process of standard deviation `sigma` and length scale `ell`: state `[p, v, a, ȧ]`,
/// `ä = −λ² a − 2λ ȧ + ξ`, `λ = √3/ℓ`, `q_c = 4λ³σ²` (Särkkä & Solin 2019, §12.3).
pub fn matern32_acceleration(sigma: f64, ell: f64) -> Kernel<4> {
    let lam = 3f64.sqrt() / ell;
    let f = [
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, -lam * lam, -2.0 * lam],
    ];
    Kernel::new(f, 4.0 * lam.powi(3) * sigma * sigma)
}

/// Stationary covariance of the `[a, ȧ]` part of [`matern32_acceleration`]:
/// `diag(σ², λ²σ²)`.
pub fn matern32_stationary(sigma: f64, ell: f64) -> [f64; 2] {
    let lam = 3f64.sqrt() / ell;
    [sigma * sigma, lam * lam * sigma * sigma]
}

/// Lateral kernel: position with a flat prior, velocity an Ornstein–Uhlenbeck process of
/// standard deviation `sigma` and time constant `tau`: state `[y, w]`, `ẇ = −w/τ + ξ`,
/// `q_c = 2σ²/τ`.
pub fn ou_velocity(sigma: f64, tau: f64) -> Kernel<2> {
    Kernel::new([[0.0, 1.0], [0.0, -1.0 / tau]], 2.0 * sigma * sigma / tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The OU-velocity discretisation against its closed form, across the halving switch.
    #[test]
    fn ou_velocity_matches_closed_form() {
        let (sigma, tau) = (0.3, 1.5);
        let k = ou_velocity(sigma, tau);
        let q = 2.0 * sigma * sigma / tau;
        let b = 1.0 / tau;
        for h in [0.0, 1e-6, 0.1, 0.5, 0.9, 3.0, 20.0] {
            let d = k.disc(h);
            let e = (-b * h).exp();
            let phi = [[1.0, (1.0 - e) / b], [0.0, e]];
            let q00 = q / (b * b) * (h - 2.0 * (1.0 - e) / b + (1.0 - e * e) / (2.0 * b));
            let q01 = q / b * ((1.0 - e) / b - (1.0 - e * e) / (2.0 * b));
            let q11 = q * (1.0 - e * e) / (2.0 * b);
            let want_q = [[q00, q01], [q01, q11]];
            for i in 0..2 {
                for j in 0..2 {
                    let tol = |x: f64| 1e-10 * x.abs().max(1e-9);
                    assert!((d.phi[i][j] - phi[i][j]).abs() <= tol(phi[i][j]), "h={h}");
                    assert!(
                        (d.q[i][j] - want_q[i][j]).abs() <= tol(want_q[i][j]) + 1e-14,
                        "h={h} Q[{i}][{j}] {} vs {}",
                        d.q[i][j],
                        want_q[i][j]
                    );
                }
            }
        }
    }

    /// The Matérn-3/2 part keeps its stationary covariance: `Φ P∞ Φᵀ + Q = P∞` on `[a, ȧ]`,
    /// and `Φ` solves `Φ̇ = F Φ` (checked against RK4).
    #[test]
    fn matern32_is_stationary_and_phi_solves_the_ode() {
        let (sigma, ell) = (0.5, 2.5);
        let k = matern32_acceleration(sigma, ell);
        let [s0, s1] = matern32_stationary(sigma, ell);
        let lam = 3f64.sqrt() / ell;
        for h in [0.1, 0.5, 2.0, 10.0] {
            let d = k.disc(h);
            let p_inf = [[s0, 0.0], [0.0, s1]];
            let phi = [[d.phi[2][2], d.phi[2][3]], [d.phi[3][2], d.phi[3][3]]];
            let q = [[d.q[2][2], d.q[2][3]], [d.q[3][2], d.q[3][3]]];
            let p = congruence(&phi, &p_inf, &q);
            for i in 0..2 {
                for j in 0..2 {
                    assert!((p[i][j] - p_inf[i][j]).abs() < 1e-10, "h={h} {p:?}");
                }
            }
            // RK4 of ż = F z from each unit vector.
            let f = |z: [f64; 4]| [z[1], z[2], z[3], -lam * lam * z[2] - 2.0 * lam * z[3]];
            for c in 0..4 {
                let mut z = [0.0; 4];
                z[c] = 1.0;
                let m = 2000;
                let dt = h / m as f64;
                for _ in 0..m {
                    let k1 = f(z);
                    let k2 = f(std::array::from_fn(|i| z[i] + 0.5 * dt * k1[i]));
                    let k3 = f(std::array::from_fn(|i| z[i] + 0.5 * dt * k2[i]));
                    let k4 = f(std::array::from_fn(|i| z[i] + dt * k3[i]));
                    z = std::array::from_fn(|i| {
                        z[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                    });
                }
                for r in 0..4 {
                    assert!(
                        (d.phi[r][c] - z[r]).abs() < 1e-9 * (1.0 + z[r].abs()),
                        "h={h}"
                    );
                }
            }
        }
    }

    /// Composition: one step of `h1 + h2` equals a step of `h1` then one of `h2`.
    #[test]
    fn steps_compose() {
        let k = matern32_acceleration(0.5, 2.5);
        let (d1, d2, d) = (k.disc(0.13), k.disc(0.71), k.disc(0.84));
        let phi = mat_mul(&d2.phi, &d1.phi);
        let q = congruence(&d2.phi, &d1.q, &d2.q);
        for i in 0..4 {
            for j in 0..4 {
                assert!((phi[i][j] - d.phi[i][j]).abs() < 1e-12 * (1.0 + phi[i][j].abs()));
                assert!((q[i][j] - d.q[i][j]).abs() < 1e-10 * (1.0 + q[i][j].abs()));
            }
        }
    }
}
