//! Primal–dual interior-point method (Mehrotra predictor–corrector) for the stage-wise QP
//!
//! ```text
//! min Σ_k ½ wₖᵀHₖwₖ + qₖᵀwₖ + Σ_soft ρᵢ sᵢ
//! s.t. x_{k+1} = Aₖxₖ + Bₖuₖ + cₖ,  x₀ = 0
//!      loᵢ − sᵢ ≤ ℓᵢ(w) = g0ᵢ + Gᵢ·w_{k(i)} ≤ hiᵢ + sᵢ,   sᵢ ≥ 0 (sᵢ ≡ 0 for hard rows)
//! ```
//!
//! Each side of a row has a slack `t ≥ 0` with multiplier `λ ≥ 0`; a soft row's `s ≥ 0` has
//! multiplier `λ_s`. Eliminating `t`, `λ`, `s` row by row leaves a QP with the same stage
//! structure and Hessian `H + Σ σᵢ GᵢᵀGᵢ`, whose Newton system the [`Riccati`] recursion solves
//! in `O(N)`. Per row, with `D = λ/t` for each side and `D_t = D_lo + D_hi + D_s`:
//!
//! ```text
//! σ   = D_lo + D_hi − (D_lo − D_hi)² / D_t                  (soft rows; D_lo + D_hi if hard)
//! Δs  = (β + (D_hi − D_lo) Δℓ) / D_t,   β = a_lo + a_hi + r_s/s − (ρ − λ_lo − λ_hi − λ_s)
//! a   = r_c/t + D·e     (e: residual of t = ℓ − lo + s, resp. t = hi − ℓ + s)
//! ```
//!
//! Rows are either dense (a row of `G`) or boxes (one column of `w`).

use crate::dense::{dot, norm_inf};
use crate::riccati::Riccati;

/// Stage data of one QP, borrowed from the SQP workspace.
pub(crate) struct QpData<'a> {
    /// `(n+1)·nz²` Hessian blocks (already regularised).
    pub h: &'a [f64],
    /// `(n+1)·nz` gradients.
    pub q: &'a [f64],
    /// `n·nx·nz` dynamics Jacobians `[A B]`.
    pub ab: &'a [f64],
    /// `n·nx` dynamics offsets `c`.
    pub c: &'a [f64],
    /// `Σng·nz` dense row Jacobians.
    pub gmat: &'a [f64],
}

/// How an IPM solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpStatus {
    Converged,
    MaxIter,
    Failed,
}

#[derive(Clone, Copy)]
enum Rc {
    Affine,
    Corrector(f64),
}

/// Interior-point workspace. The caller fills `lo`, `hi`, `rho`, `g0` (one entry per row:
/// first the `Σng` dense rows stage by stage, then `nz` box rows per stage), then calls
/// [`Ipm::solve`]; the solution is in `w`, `pi` and the row multipliers.
#[derive(Debug, Default)]
pub(crate) struct Ipm {
    n: usize,
    nx: usize,
    nu: usize,
    goff: Vec<usize>,
    nd: usize,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub rho: Vec<f64>,
    pub g0: Vec<f64>,
    /// Primal solution `(n+1)·nz`.
    pub w: Vec<f64>,
    /// Dynamics multipliers `n·nx`.
    pub pi: Vec<f64>,
    pub t_lo: Vec<f64>,
    pub t_hi: Vec<f64>,
    pub l_lo: Vec<f64>,
    pub l_hi: Vec<f64>,
    /// Soft-row slacks (the linearised violation the QP pays for).
    pub s: Vec<f64>,
    pub l_s: Vec<f64>,
    ell: Vec<f64>,
    d_tlo: Vec<f64>,
    d_thi: Vec<f64>,
    d_llo: Vec<f64>,
    d_lhi: Vec<f64>,
    d_s: Vec<f64>,
    d_ls: Vec<f64>,
    e_lo: Vec<f64>,
    e_hi: Vec<f64>,
    r_s: Vec<f64>,
    htil: Vec<f64>,
    gtil: Vec<f64>,
    hw: Vec<f64>,
    dw: Vec<f64>,
    pi_new: Vec<f64>,
    bres: Vec<f64>,
    ric: Riccati,
}

/// Settings of the inner solver, taken from [`crate::SqpSettings`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct IpmSettings {
    pub max_iter: usize,
    pub tol: f64,
}

impl Ipm {
    /// Sizes the workspace; allocates only if the problem grew.
    pub(crate) fn resize(&mut self, n: usize, nx: usize, nu: usize, ng: &[usize]) {
        let nz = nx + nu;
        self.n = n;
        self.nx = nx;
        self.nu = nu;
        self.goff.clear();
        self.goff.push(0);
        for &g in ng {
            let last = *self.goff.last().unwrap_or(&0);
            self.goff.push(last + g);
        }
        self.nd = self.goff[n + 1];
        let nrow = self.nd + (n + 1) * nz;
        for v in [
            &mut self.lo,
            &mut self.hi,
            &mut self.rho,
            &mut self.g0,
            &mut self.t_lo,
            &mut self.t_hi,
            &mut self.l_lo,
            &mut self.l_hi,
            &mut self.s,
            &mut self.l_s,
            &mut self.ell,
            &mut self.d_tlo,
            &mut self.d_thi,
            &mut self.d_llo,
            &mut self.d_lhi,
            &mut self.d_s,
            &mut self.d_ls,
            &mut self.e_lo,
            &mut self.e_hi,
            &mut self.r_s,
        ] {
            v.resize(nrow, 0.0);
        }
        self.w.resize((n + 1) * nz, 0.0);
        self.hw.resize((n + 1) * nz, 0.0);
        self.dw.resize((n + 1) * nz, 0.0);
        self.gtil.resize((n + 1) * nz, 0.0);
        self.htil.resize((n + 1) * nz * nz, 0.0);
        self.pi.resize(n * nx, 0.0);
        self.pi_new.resize(n * nx, 0.0);
        self.bres.resize(n * nx, 0.0);
        self.ric.resize(n, nx, nu);
    }

    /// Number of dense rows before the box rows.
    pub(crate) fn n_dense(&self) -> usize {
        self.nd
    }

    fn nz(&self) -> usize {
        self.nx + self.nu
    }

    /// `Gᵢ · v_k` for row `i` of stage `k`, `v` a full `(n+1)·nz` vector.
    #[inline]
    fn row_dot(&self, gmat: &[f64], i: usize, k: usize, v: &[f64]) -> f64 {
        let nz = self.nz();
        if i < self.nd {
            dot(&gmat[i * nz..(i + 1) * nz], &v[k * nz..(k + 1) * nz])
        } else {
            v[k * nz + (i - self.nd) % nz]
        }
    }

    /// Calls `f(i, k)` for every row that has a finite bound.
    #[inline]
    fn for_rows(&self, mut f: impl FnMut(usize, usize)) {
        let nz = self.nz();
        for k in 0..=self.n {
            for i in self.goff[k]..self.goff[k + 1] {
                if self.lo[i] > f64::NEG_INFINITY || self.hi[i] < f64::INFINITY {
                    f(i, k);
                }
            }
            let b0 = self.nd + k * nz;
            for i in b0..b0 + nz {
                if self.lo[i] > f64::NEG_INFINITY || self.hi[i] < f64::INFINITY {
                    f(i, k);
                }
            }
        }
    }

    /// `y_k += a · Gᵢᵀ` (dense row or unit column).
    #[inline]
    fn add_row_t(nd: usize, nz: usize, gmat: &[f64], i: usize, a: f64, yk: &mut [f64]) {
        if i < nd {
            for (y, g) in yk.iter_mut().zip(&gmat[i * nz..(i + 1) * nz]) {
                *y += a * g;
            }
        } else {
            yk[(i - nd) % nz] += a;
        }
    }

    /// Solves the QP from a cold start.
    pub(crate) fn solve(&mut self, qp: &QpData<'_>, st: IpmSettings) -> (QpStatus, usize) {
        let (n, nx, nu) = (self.n, self.nx, self.nu);
        let nz = nx + nu;
        let nd = self.nd;
        self.w.fill(0.0);
        self.pi.fill(0.0);
        // Residuals carry multipliers up to the largest soft weight: scale by it too.
        let scale = 1.0f64
            .max(norm_inf(qp.q))
            .max(norm_inf(qp.c))
            .max(norm_inf(&self.rho));
        let tol = st.tol * scale;

        // Cold start: slacks at max(current value, 1), multipliers 1/slack.
        let mut ncomp = 0usize;
        {
            let (lo, hi, rho, g0) = (&self.lo, &self.hi, &self.rho, &self.g0);
            let nrow = lo.len();
            for i in 0..nrow {
                let has_lo = lo[i] > f64::NEG_INFINITY;
                let has_hi = hi[i] < f64::INFINITY;
                let soft = rho[i] > 0.0 && (has_lo || has_hi);
                let v = g0[i];
                let viol =
                    if has_lo { lo[i] - v } else { 0.0 }.max(if has_hi { v - hi[i] } else { 0.0 });
                let s = if soft { viol.max(0.0) + 1.0 } else { 0.0 };
                // Soft rows start dual feasible in s: λ_lo + λ_hi + λ_s = ρ.
                let sides = has_lo as usize + has_hi as usize;
                let lam0 = |t: f64| {
                    if soft {
                        rho[i] / (sides as f64 + 1.0)
                    } else {
                        1.0 / t
                    }
                };
                self.s[i] = s;
                self.l_s[i] = if soft {
                    rho[i] / (sides as f64 + 1.0)
                } else {
                    0.0
                };
                if soft {
                    ncomp += 1;
                }
                if has_lo {
                    self.t_lo[i] = (v - lo[i] + s).max(1.0);
                    self.l_lo[i] = lam0(self.t_lo[i]);
                    ncomp += 1;
                } else {
                    self.t_lo[i] = 0.0;
                    self.l_lo[i] = 0.0;
                }
                if has_hi {
                    self.t_hi[i] = (hi[i] - v + s).max(1.0);
                    self.l_hi[i] = lam0(self.t_hi[i]);
                    ncomp += 1;
                } else {
                    self.t_hi[i] = 0.0;
                    self.l_hi[i] = 0.0;
                }
            }
        }
        let ncomp = ncomp.max(1) as f64;

        for it in 0..st.max_iter {
            // --- residuals at the current iterate -----------------------------------------
            for k in 0..=n {
                let hk = &qp.h[k * nz * nz..(k + 1) * nz * nz];
                let wk = &self.w[k * nz..(k + 1) * nz];
                for i in 0..nz {
                    self.hw[k * nz + i] = dot(&hk[i * nz..(i + 1) * nz], wk);
                }
            }
            let mut res: f64 = 0.0;
            let mut mu = 0.0;
            {
                let mut ell = std::mem::take(&mut self.ell);
                let mut e_lo = std::mem::take(&mut self.e_lo);
                let mut e_hi = std::mem::take(&mut self.e_hi);
                let mut r_s = std::mem::take(&mut self.r_s);
                self.for_rows(|i, k| {
                    let l = self.g0[i] + self.row_dot(qp.gmat, i, k, &self.w);
                    ell[i] = l;
                    let s = self.s[i];
                    if self.lo[i] > f64::NEG_INFINITY {
                        e_lo[i] = self.t_lo[i] - (l - self.lo[i] + s);
                        res = res.max(e_lo[i].abs());
                        mu += self.t_lo[i] * self.l_lo[i];
                    }
                    if self.hi[i] < f64::INFINITY {
                        e_hi[i] = self.t_hi[i] - (self.hi[i] - l + s);
                        res = res.max(e_hi[i].abs());
                        mu += self.t_hi[i] * self.l_hi[i];
                    }
                    if self.rho[i] > 0.0 {
                        r_s[i] = self.rho[i] - self.l_lo[i] - self.l_hi[i] - self.l_s[i];
                        res = res.max(r_s[i].abs());
                        mu += s * self.l_s[i];
                    }
                });
                self.ell = ell;
                self.e_lo = e_lo;
                self.e_hi = e_hi;
                self.r_s = r_s;
            }
            mu /= ncomp;
            // dynamics residual and dual residual
            for k in 0..n {
                let abk = &qp.ab[k * nx * nz..(k + 1) * nx * nz];
                for i in 0..nx {
                    let v = qp.c[k * nx + i]
                        + dot(&abk[i * nz..(i + 1) * nz], &self.w[k * nz..(k + 1) * nz])
                        - self.w[(k + 1) * nz + i];
                    self.bres[k * nx + i] = v;
                    res = res.max(v.abs());
                }
            }
            {
                // r_w = H w + q + Gᵀ(λ_hi − λ_lo) + [A B]ᵀπ_k − [π_{k−1}; 0]
                let mut rw = std::mem::take(&mut self.gtil);
                for (r, (a, b)) in rw.iter_mut().zip(self.hw.iter().zip(qp.q)) {
                    *r = a + b;
                }
                self.for_rows(|i, k| {
                    let a = self.l_hi[i] - self.l_lo[i];
                    Self::add_row_t(nd, nz, qp.gmat, i, a, &mut rw[k * nz..(k + 1) * nz]);
                });
                for k in 0..n {
                    let abk = &qp.ab[k * nx * nz..(k + 1) * nx * nz];
                    crate::dense::matvec_t_add(
                        abk,
                        &self.pi[k * nx..(k + 1) * nx],
                        &mut rw[k * nz..(k + 1) * nz],
                        nx,
                        nz,
                    );
                    for i in 0..nx {
                        rw[(k + 1) * nz + i] -= self.pi[k * nx + i];
                    }
                }
                // stage 0's state is fixed and stage N has no input: not free variables
                res = res.max(norm_inf(&rw[nx..]));
                self.gtil = rw;
            }
            if !(res.is_finite() && mu.is_finite()) {
                return (QpStatus::Failed, it);
            }
            if res <= tol && mu <= tol {
                return (QpStatus::Converged, it);
            }

            // --- scaling and factorisation --------------------------------------------------
            self.htil.copy_from_slice(qp.h);
            {
                let mut htil = std::mem::take(&mut self.htil);
                self.for_rows(|i, k| {
                    let sigma = self.sigma(i);
                    let hk = &mut htil[k * nz * nz..(k + 1) * nz * nz];
                    if i < nd {
                        crate::dense::rank1_add(hk, &qp.gmat[i * nz..(i + 1) * nz], sigma, nz);
                    } else {
                        let j = (i - nd) % nz;
                        hk[j * nz + j] += sigma;
                    }
                });
                self.htil = htil;
            }
            if !self.ric.factor(&self.htil, qp.ab) {
                // Near the solution the barrier scaling can exceed what a Cholesky factor
                // resolves in double precision; an almost converged iterate is still a step.
                let nearly = res <= 1e3 * tol && mu <= 1e3 * tol;
                return (if nearly { QpStatus::MaxIter } else { QpStatus::Failed }, it);
            }

            // --- predictor ------------------------------------------------------------------
            self.newton_direction(qp, Rc::Affine);
            let alpha_aff = self.max_step();
            let mut mu_aff = 0.0;
            self.for_rows(|i, _| {
                if self.lo[i] > f64::NEG_INFINITY {
                    mu_aff += (self.t_lo[i] + alpha_aff * self.d_tlo[i])
                        * (self.l_lo[i] + alpha_aff * self.d_llo[i]);
                }
                if self.hi[i] < f64::INFINITY {
                    mu_aff += (self.t_hi[i] + alpha_aff * self.d_thi[i])
                        * (self.l_hi[i] + alpha_aff * self.d_lhi[i]);
                }
                if self.rho[i] > 0.0 {
                    mu_aff += (self.s[i] + alpha_aff * self.d_s[i])
                        * (self.l_s[i] + alpha_aff * self.d_ls[i]);
                }
            });
            mu_aff /= ncomp;
            let sig = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
            // A tiny affine step makes its second-order term meaningless (and huge): then
            // take a pure centring step instead.
            if alpha_aff < 0.1 {
                for v in [
                    &mut self.d_tlo,
                    &mut self.d_thi,
                    &mut self.d_llo,
                    &mut self.d_lhi,
                    &mut self.d_s,
                    &mut self.d_ls,
                ] {
                    v.fill(0.0);
                }
            }

            // --- corrector and step ---------------------------------------------------------
            self.newton_direction(qp, Rc::Corrector(sig * mu));
            let alpha = (0.995 * self.max_step()).min(1.0);
            for (w, d) in self.w.iter_mut().zip(&self.dw) {
                *w += alpha * d;
            }
            for (p, pn) in self.pi.iter_mut().zip(&self.pi_new) {
                *p += alpha * (pn - *p);
            }
            let nrow = self.lo.len();
            for i in 0..nrow {
                self.t_lo[i] += alpha * self.d_tlo[i];
                self.t_hi[i] += alpha * self.d_thi[i];
                self.l_lo[i] += alpha * self.d_llo[i];
                self.l_hi[i] += alpha * self.d_lhi[i];
                self.s[i] += alpha * self.d_s[i];
                self.l_s[i] += alpha * self.d_ls[i];
            }
        }
        (QpStatus::MaxIter, st.max_iter)
    }

    #[inline]
    fn scalings(&self, i: usize) -> (f64, f64, f64) {
        let dlo = if self.lo[i] > f64::NEG_INFINITY {
            self.l_lo[i] / self.t_lo[i]
        } else {
            0.0
        };
        let dhi = if self.hi[i] < f64::INFINITY {
            self.l_hi[i] / self.t_hi[i]
        } else {
            0.0
        };
        let ds = if self.rho[i] > 0.0 {
            self.l_s[i] / self.s[i]
        } else {
            0.0
        };
        (dlo, dhi, ds)
    }

    #[inline]
    fn sigma(&self, i: usize) -> f64 {
        let (dlo, dhi, ds) = self.scalings(i);
        if self.rho[i] > 0.0 {
            let dt = dlo + dhi + ds;
            dlo + dhi - (dlo - dhi) * (dlo - dhi) / dt
        } else {
            dlo + dhi
        }
    }

    /// Complementarity targets `(r_lo, r_hi, r_s)` of row `i`.
    #[inline]
    fn targets(&self, i: usize, rc: Rc) -> (f64, f64, f64) {
        let d = (
            self.d_tlo[i],
            self.d_thi[i],
            self.d_llo[i],
            self.d_lhi[i],
            self.d_s[i],
            self.d_ls[i],
        );
        self.targets_from(i, rc, d)
    }

    /// `(ρ̃, β)` of row `i` for the given targets.
    #[inline]
    fn row_rhs(&self, i: usize, r: (f64, f64, f64)) -> (f64, f64) {
        let (dlo, dhi, ds) = self.scalings(i);
        let a_lo = if self.lo[i] > f64::NEG_INFINITY {
            r.0 / self.t_lo[i] + dlo * self.e_lo[i]
        } else {
            0.0
        };
        let a_hi = if self.hi[i] < f64::INFINITY {
            r.1 / self.t_hi[i] + dhi * self.e_hi[i]
        } else {
            0.0
        };
        if self.rho[i] > 0.0 {
            let dt = dlo + dhi + ds;
            let beta = a_lo + a_hi + r.2 / self.s[i] - self.r_s[i];
            (a_hi - a_lo + (dlo - dhi) * beta / dt, beta)
        } else {
            (a_hi - a_lo, 0.0)
        }
    }

    /// Solves the Newton system for the given complementarity targets and writes every
    /// direction (`dw`, `pi_new` and the row deltas).
    fn newton_direction(&mut self, qp: &QpData<'_>, rc: Rc) {
        let nz = self.nz();
        let nd = self.nd;
        // g̃ = H w + q + Gᵀ(λ_hi − λ_lo + ρ̃)
        let mut gtil = std::mem::take(&mut self.gtil);
        for (g, (a, b)) in gtil.iter_mut().zip(self.hw.iter().zip(qp.q)) {
            *g = a + b;
        }
        self.for_rows(|i, k| {
            let (rt, _) = self.row_rhs(i, self.targets(i, rc));
            let a = self.l_hi[i] - self.l_lo[i] + rt;
            Self::add_row_t(nd, nz, qp.gmat, i, a, &mut gtil[k * nz..(k + 1) * nz]);
        });
        self.ric
            .solve(qp.ab, &gtil, &self.bres, &mut self.dw, &mut self.pi_new);
        self.gtil = gtil;
        // Row deltas. The targets use the previous (affine) deltas, so compute before writing.
        let mut out = std::mem::take(&mut self.d_tlo);
        let mut out_thi = std::mem::take(&mut self.d_thi);
        let mut out_llo = std::mem::take(&mut self.d_llo);
        let mut out_lhi = std::mem::take(&mut self.d_lhi);
        let mut out_s = std::mem::take(&mut self.d_s);
        let mut out_ls = std::mem::take(&mut self.d_ls);
        // `targets` reads the deltas of the row being processed only, so restore them per row.
        let this = &*self;
        this.for_rows(|i, k| {
            let d = (
                out[i], out_thi[i], out_llo[i], out_lhi[i], out_s[i], out_ls[i],
            );
            let r = this.targets_from(i, rc, d);
            let (dlo, dhi, ds) = this.scalings(i);
            let (_, beta) = this.row_rhs(i, r);
            let dl = this.row_dot(qp.gmat, i, k, &this.dw);
            let dsv = if this.rho[i] > 0.0 {
                (beta + (dhi - dlo) * dl) / (dlo + dhi + ds)
            } else {
                0.0
            };
            out_s[i] = dsv;
            out_ls[i] = if this.rho[i] > 0.0 {
                (r.2 - this.l_s[i] * dsv) / this.s[i]
            } else {
                0.0
            };
            if this.lo[i] > f64::NEG_INFINITY {
                let dt = dl + dsv - this.e_lo[i];
                out[i] = dt;
                out_llo[i] = (r.0 - this.l_lo[i] * dt) / this.t_lo[i];
            } else {
                out[i] = 0.0;
                out_llo[i] = 0.0;
            }
            if this.hi[i] < f64::INFINITY {
                let dt = -dl + dsv - this.e_hi[i];
                out_thi[i] = dt;
                out_lhi[i] = (r.1 - this.l_hi[i] * dt) / this.t_hi[i];
            } else {
                out_thi[i] = 0.0;
                out_lhi[i] = 0.0;
            }
        });
        self.d_tlo = out;
        self.d_thi = out_thi;
        self.d_llo = out_llo;
        self.d_lhi = out_lhi;
        self.d_s = out_s;
        self.d_ls = out_ls;
    }

    /// Targets with explicitly given affine deltas `(Δt_lo, Δt_hi, Δλ_lo, Δλ_hi, Δs, Δλ_s)`.
    #[inline]
    fn targets_from(&self, i: usize, rc: Rc, d: (f64, f64, f64, f64, f64, f64)) -> (f64, f64, f64) {
        match rc {
            Rc::Affine => (
                -self.t_lo[i] * self.l_lo[i],
                -self.t_hi[i] * self.l_hi[i],
                -self.s[i] * self.l_s[i],
            ),
            Rc::Corrector(smu) => (
                smu - self.t_lo[i] * self.l_lo[i] - d.0 * d.2,
                smu - self.t_hi[i] * self.l_hi[i] - d.1 * d.3,
                smu - self.s[i] * self.l_s[i] - d.4 * d.5,
            ),
        }
    }

    /// Largest step in `(0, 1/0.995]`-ish keeping every slack and multiplier positive.
    fn max_step(&self) -> f64 {
        let mut a: f64 = 1.0 / 0.995;
        let mut upd = |v: f64, d: f64| {
            if d < 0.0 {
                a = a.min(-v / d);
            }
        };
        self.for_rows(|i, _| {
            if self.lo[i] > f64::NEG_INFINITY {
                upd(self.t_lo[i], self.d_tlo[i]);
                upd(self.l_lo[i], self.d_llo[i]);
            }
            if self.hi[i] < f64::INFINITY {
                upd(self.t_hi[i], self.d_thi[i]);
                upd(self.l_hi[i], self.d_lhi[i]);
            }
            if self.rho[i] > 0.0 {
                upd(self.s[i], self.d_s[i]);
                upd(self.l_s[i], self.d_ls[i]);
            }
        });
        a
    }
}
