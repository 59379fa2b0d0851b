//! Riccati recursion for the equality-constrained stage-wise QP
//!
//! ```text
//! min Σ_k ½ wₖᵀ Hₖ wₖ + gₖᵀ wₖ     wₖ = (Δxₖ, Δuₖ),  w_N = Δx_N
//! s.t. Δx_{k+1} = Aₖ Δxₖ + Bₖ Δuₖ + bₖ,   Δx₀ = 0
//! ```
//!
//! `factor` runs the matrix recursion once per Hessian; `solve` runs the vector recursion and
//! the forward roll-out for a right-hand side, so a predictor–corrector interior-point step
//! factorises once and solves twice. The value function is `Vₖ(Δx) = ½ΔxᵀPₖΔx + pₖᵀΔx`, and the
//! dynamics multipliers come out as `π_{k+1} = P_{k+1}Δx_{k+1} + p_{k+1}`.

use crate::dense::{cholesky, cholesky_solve, matmul, matmul_tn_add, matvec, matvec_t_add};

/// Stage dimensions, known at compile time for the common sizes (the loops over them then
/// unroll and lose their bounds checks) or at run time. The arithmetic is the same, in the
/// same order, either way.
pub(crate) trait Dims: Copy {
    fn nx(self) -> usize;
    fn nu(self) -> usize;
}

/// Dimensions fixed at compile time.
#[derive(Clone, Copy)]
pub(crate) struct Fixed<const NX: usize, const NU: usize>;

impl<const NX: usize, const NU: usize> Dims for Fixed<NX, NU> {
    #[inline(always)]
    fn nx(self) -> usize {
        NX
    }
    #[inline(always)]
    fn nu(self) -> usize {
        NU
    }
}

/// Dimensions known at run time.
#[derive(Clone, Copy)]
pub(crate) struct Runtime(pub usize, pub usize);

impl Dims for Runtime {
    #[inline(always)]
    fn nx(self) -> usize {
        self.0
    }
    #[inline(always)]
    fn nu(self) -> usize {
        self.1
    }
}

/// Scratch of one factorisation step (`P[A B]`, `H + [A B]ᵀP[A B]`, one column of `K`).
pub(crate) struct Scratch<'a> {
    m: &'a mut [f64],
    htot: &'a mut [f64],
    col: &'a mut [f64],
}

/// Workspace of the recursion; sized by [`Riccati::resize`].
#[derive(Debug, Default)]
pub(crate) struct Riccati {
    n: usize,
    nx: usize,
    nu: usize,
    /// `Pₖ`, `(n+1)·nx²`.
    p_mat: Vec<f64>,
    /// `Kₖ`, `n·nu·nx`.
    k_mat: Vec<f64>,
    /// Cholesky factor of `R̃ₖ`, `n·nu²`.
    l_mat: Vec<f64>,
    /// `pₖ`, `(n+1)·nx`.
    p_vec: Vec<f64>,
    /// Feed-forward `kₖ`, `n·nu`.
    k_ff: Vec<f64>,
    /// Scratch: `P[A B]` (`nx·nz`), `H + [A B]ᵀP[A B]` (`nz²`), vectors (`nx`, `nz`).
    m: Vec<f64>,
    htot: Vec<f64>,
    pbar: Vec<f64>,
    gtot: Vec<f64>,
    col: Vec<f64>,
}

impl Riccati {
    pub(crate) fn resize(&mut self, n: usize, nx: usize, nu: usize) {
        let nz = nx + nu;
        self.n = n;
        self.nx = nx;
        self.nu = nu;
        self.p_mat.resize((n + 1) * nx * nx, 0.0);
        self.k_mat.resize(n * nu * nx, 0.0);
        self.l_mat.resize(n * nu * nu, 0.0);
        self.p_vec.resize((n + 1) * nx, 0.0);
        self.k_ff.resize(n * nu, 0.0);
        self.m.resize(nx * nz, 0.0);
        self.htot.resize(nz * nz, 0.0);
        self.pbar.resize(nx, 0.0);
        self.gtot.resize(nz, 0.0);
        self.col.resize(nu, 0.0);
    }

    /// Matrix recursion. `h` holds `n+1` blocks of `nz²` (the last one's `u` rows and columns
    /// are ignored), `ab` holds `n` blocks `[Aₖ Bₖ]` of `nx·nz`. Returns `false` if some `R̃ₖ`
    /// is not positive definite.
    pub(crate) fn factor(&mut self, h: &[f64], ab: &[f64]) -> bool {
        match (self.nx, self.nu) {
            // Scratch on the stack for the common size: the compiler then knows it does not
            // alias the factors and keeps it in registers or L1 (same arithmetic either way).
            (8, 2) => {
                let mut sc = Scratch {
                    m: &mut [0.0; 80],
                    htot: &mut [0.0; 100],
                    col: &mut [0.0; 2],
                };
                self.factor_in(Fixed::<8, 2>, h, ab, &mut sc)
            }
            (nx, nu) => {
                let (mut m, mut htot, mut col) = (
                    std::mem::take(&mut self.m),
                    std::mem::take(&mut self.htot),
                    std::mem::take(&mut self.col),
                );
                let ok = self.factor_in(
                    Runtime(nx, nu),
                    h,
                    ab,
                    &mut Scratch {
                        m: &mut m,
                        htot: &mut htot,
                        col: &mut col,
                    },
                );
                (self.m, self.htot, self.col) = (m, htot, col);
                ok
            }
        }
    }

    #[inline(always)]
    fn factor_in<D: Dims>(&mut self, dims: D, h: &[f64], ab: &[f64], sc: &mut Scratch<'_>) -> bool {
        let (n, nx, nu) = (self.n, dims.nx(), dims.nu());
        let nz = nx + nu;
        // P_N = Q_N
        {
            let hn = &h[n * nz * nz..(n + 1) * nz * nz];
            let pn = &mut self.p_mat[n * nx * nx..(n + 1) * nx * nx];
            for i in 0..nx {
                pn[i * nx..(i + 1) * nx].copy_from_slice(&hn[i * nz..i * nz + nx]);
            }
        }
        for k in (0..n).rev() {
            let abk = &ab[k * nx * nz..(k + 1) * nx * nz];
            let (p_lo, p_hi) = self.p_mat.split_at_mut((k + 1) * nx * nx);
            let p_next = &p_hi[..nx * nx];
            // M = P_{k+1} [A B];  Htot = H + [A B]ᵀ M
            matmul(p_next, abk, sc.m, nx, nx, nz);
            sc.htot.copy_from_slice(&h[k * nz * nz..(k + 1) * nz * nz]);
            matmul_tn_add(abk, sc.m, sc.htot, nx, nz, nz);
            // R̃ = Htot[u,u] → L
            let l = &mut self.l_mat[k * nu * nu..(k + 1) * nu * nu];
            // R̃ is positive definite in exact arithmetic; when rounding (huge barrier
            // scalings) spoils that, shift its diagonal a little and retry.
            let diag = (0..nu).fold(0.0f64, |m, i| m.max(sc.htot[(nx + i) * nz + nx + i].abs()));
            let mut shift = 0.0;
            let mut ok = false;
            for _ in 0..6 {
                for i in 0..nu {
                    for j in 0..nu {
                        l[i * nu + j] = 0.5
                            * (sc.htot[(nx + i) * nz + nx + j] + sc.htot[(nx + j) * nz + nx + i]);
                    }
                    l[i * nu + i] += shift;
                }
                if cholesky(l, nu) {
                    ok = true;
                    break;
                }
                shift = if shift == 0.0 {
                    1e-12 * (1.0 + diag)
                } else {
                    shift * 100.0
                };
            }
            if !ok {
                return false;
            }
            // K = −R̃⁻¹ S̃ with S̃ = Htot[u,x], column by column
            let kk = &mut self.k_mat[k * nu * nx..(k + 1) * nu * nx];
            for j in 0..nx {
                for i in 0..nu {
                    sc.col[i] = -sc.htot[(nx + i) * nz + j];
                }
                cholesky_solve(l, sc.col, nu);
                for i in 0..nu {
                    kk[i * nx + j] = sc.col[i];
                }
            }
            // P_k = Q̃ + S̃ᵀ K, symmetrised
            let pk = &mut p_lo[k * nx * nx..];
            for i in 0..nx {
                for j in 0..nx {
                    let mut v = sc.htot[i * nz + j];
                    for l2 in 0..nu {
                        v += sc.htot[(nx + l2) * nz + i] * kk[l2 * nx + j];
                    }
                    pk[i * nx + j] = v;
                }
            }
            for i in 0..nx {
                for j in 0..i {
                    let s = 0.5 * (pk[i * nx + j] + pk[j * nx + i]);
                    pk[i * nx + j] = s;
                    pk[j * nx + i] = s;
                }
            }
        }
        true
    }

    /// Vector recursion and roll-out after [`Riccati::factor`]. `g` holds `n+1` gradient
    /// blocks of `nz`, `b` `n` dynamics offsets of `nx`. Writes `Δw` (`(n+1)·nz`, the last
    /// block's `u` part zero) and `π` (`n` blocks of `nx`: the multiplier of interval `k`).
    pub(crate) fn solve(
        &mut self,
        ab: &[f64],
        g: &[f64],
        b: &[f64],
        dw: &mut [f64],
        pi: &mut [f64],
    ) {
        match (self.nx, self.nu) {
            (8, 2) => self.solve_in(
                Fixed::<8, 2>,
                ab,
                g,
                b,
                dw,
                pi,
                (&mut [0.0; 8], &mut [0.0; 10]),
            ),
            (nx, nu) => {
                let (mut pbar, mut gtot) = (
                    std::mem::take(&mut self.pbar),
                    std::mem::take(&mut self.gtot),
                );
                self.solve_in(Runtime(nx, nu), ab, g, b, dw, pi, (&mut pbar, &mut gtot));
                (self.pbar, self.gtot) = (pbar, gtot);
            }
        }
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn solve_in<D: Dims>(
        &mut self,
        dims: D,
        ab: &[f64],
        g: &[f64],
        b: &[f64],
        dw: &mut [f64],
        pi: &mut [f64],
        (pbar, gtot): (&mut [f64], &mut [f64]),
    ) {
        let (n, nx, nu) = (self.n, dims.nx(), dims.nu());
        let nz = nx + nu;
        self.p_vec[n * nx..(n + 1) * nx].copy_from_slice(&g[n * nz..n * nz + nx]);
        for k in (0..n).rev() {
            let abk = &ab[k * nx * nz..(k + 1) * nx * nz];
            let p_next = &self.p_mat[(k + 1) * nx * nx..(k + 2) * nx * nx];
            // p̄ = P_{k+1} b + p_{k+1}
            matvec(p_next, &b[k * nx..(k + 1) * nx], pbar, nx, nx);
            for i in 0..nx {
                pbar[i] += self.p_vec[(k + 1) * nx + i];
            }
            // gtot = g + [A B]ᵀ p̄
            gtot.copy_from_slice(&g[k * nz..(k + 1) * nz]);
            matvec_t_add(abk, pbar, gtot, nx, nz);
            // k_ff = −R̃⁻¹ r̃ ;  p_k = q̃ + Kᵀ r̃
            let kff = &mut self.k_ff[k * nu..(k + 1) * nu];
            for i in 0..nu {
                kff[i] = -gtot[nx + i];
            }
            cholesky_solve(&self.l_mat[k * nu * nu..(k + 1) * nu * nu], kff, nu);
            let kk = &self.k_mat[k * nu * nx..(k + 1) * nu * nx];
            for j in 0..nx {
                let mut v = gtot[j];
                for i in 0..nu {
                    v += kk[i * nx + j] * gtot[nx + i];
                }
                self.p_vec[k * nx + j] = v;
            }
        }
        // Forward roll-out from Δx₀ = 0.
        dw[..nx].fill(0.0);
        for k in 0..n {
            let kk = &self.k_mat[k * nu * nx..(k + 1) * nu * nx];
            let (cur, next) = dw.split_at_mut((k + 1) * nz);
            let wk = &mut cur[k * nz..];
            for i in 0..nu {
                let mut v = self.k_ff[k * nu + i];
                for j in 0..nx {
                    v += kk[i * nx + j] * wk[j];
                }
                wk[nx + i] = v;
            }
            let abk = &ab[k * nx * nz..(k + 1) * nx * nz];
            let xn = &mut next[..nx];
            matvec(abk, wk, xn, nx, nz);
            for i in 0..nx {
                xn[i] += b[k * nx + i];
            }
            let p_next = &self.p_mat[(k + 1) * nx * nx..(k + 2) * nx * nx];
            let pik = &mut pi[k * nx..(k + 1) * nx];
            matvec(p_next, xn, pik, nx, nx);
            for i in 0..nx {
                pik[i] += self.p_vec[(k + 1) * nx + i];
            }
        }
        dw[n * nz + nx..(n + 1) * nz].fill(0.0);
    }
}
