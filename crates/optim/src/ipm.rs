//! Primal–dual interior-point method (Mehrotra predictor–corrector) for the stage-wise QP
//!
//! ```text
//! min Σ_k ½ wₖᵀHₖwₖ + qₖᵀwₖ + Σ_soft ρᵢ sᵢ
//! s.t. x_{k+1} = Aₖxₖ + Bₖuₖ + cₖ,  x₀ = 0
//!      loᵢ − sᵢ ≤ ℓᵢ(w) = g0ᵢ + Gᵢ·w_{k(i)} ≤ hiᵢ + sᵢ,   sᵢ ≥ 0 (sᵢ ≡ 0 for hard rows)
//! ```
//!
//! Each finite side of a row has a slack `t ≥ 0` with multiplier `λ ≥ 0`; a soft row's `s ≥ 0`
//! has multiplier `λ_s`. Eliminating `t`, `λ`, `s` row by row leaves a QP with the same stage
//! structure and Hessian `H + Σ σᵢ GᵢᵀGᵢ`, whose Newton system the [`Riccati`] recursion solves
//! in `O(N)`. Per row, with `D = λ/t` for each side and `D_t = D_lo + D_hi + D_s`:
//!
//! ```text
//! σ   = D_lo + D_hi − (D_lo − D_hi)² / D_t                  (soft rows; D_lo + D_hi if hard)
//! Δs  = (β + (D_hi − D_lo) Δℓ) / D_t,   β = a_lo + a_hi + r_s/s − (ρ − λ_lo − λ_hi − λ_s)
//! a   = r_c/t + D·e     (e: residual of t = ℓ − lo + s, resp. t = hi − ℓ + s)
//! ```
//!
//! Rows are stored sparsely (the columns of `wₖ` they touch): a collision row touches three
//! of ten columns, a box one, so forming `GᵢᵀGᵢ` costs a few flops instead of `nz²`. The
//! caller lists only rows with a finite bound; the row list keeps its capacity across solves.

use crate::dense::{dot, norm_inf};
use crate::riccati::{Dims, Fixed, Riccati, Runtime};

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
    /// Mehrotra's corrector: target σμ plus the affine step's second-order term.
    Corrector(f64),
    /// Pure centring towards σμ (no second-order term).
    Centring(f64),
}

/// Settings of the inner solver, taken from [`crate::SqpSettings`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct IpmSettings {
    pub max_iter: usize,
    pub tol: f64,
    pub warm_floor: f64,
}

/// One row's data and iterates (struct of arrays, one entry per row).
#[derive(Debug, Default)]
pub(crate) struct Rows {
    pub stage: Vec<u32>,
    /// CSR pointers into `cols` / `vals` (`len + 1` entries).
    pub ptr: Vec<u32>,
    pub cols: Vec<u16>,
    pub vals: Vec<f64>,
    pub g0: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub rho: Vec<f64>,
    /// Index of the caller's dense row this row came from (`u32::MAX` for boxes).
    pub src: Vec<u32>,
    pub has_lo: Vec<bool>,
    pub has_hi: Vec<bool>,
}

impl Rows {
    pub(crate) fn clear(&mut self) {
        self.stage.clear();
        self.ptr.clear();
        self.ptr.push(0);
        self.cols.clear();
        self.vals.clear();
        self.g0.clear();
        self.lo.clear();
        self.hi.clear();
        self.rho.clear();
        self.src.clear();
        self.has_lo.clear();
        self.has_hi.clear();
    }

    pub(crate) fn len(&self) -> usize {
        self.stage.len()
    }

    /// Appends a row `lo ≤ g0 + Σ vals·w[cols] ≤ hi` of stage `k`; skipped when both bounds
    /// are infinite. Zero entries of `dense` are left out.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push_dense(
        &mut self,
        k: usize,
        dense: &[f64],
        g0: f64,
        lo: f64,
        hi: f64,
        rho: f64,
        src: u32,
    ) {
        let (has_lo, has_hi) = (lo > f64::NEG_INFINITY, hi < f64::INFINITY);
        if !(has_lo || has_hi) {
            return;
        }
        for (j, &v) in dense.iter().enumerate() {
            if v != 0.0 {
                self.cols.push(j as u16);
                self.vals.push(v);
            }
        }
        self.finish(k, g0, lo, hi, rho, src, has_lo, has_hi);
    }

    /// Appends a box row on column `j` of stage `k`.
    pub(crate) fn push_box(&mut self, k: usize, j: usize, z: f64, lo: f64, hi: f64) {
        let (has_lo, has_hi) = (lo > f64::NEG_INFINITY, hi < f64::INFINITY);
        if !(has_lo || has_hi) {
            return;
        }
        self.cols.push(j as u16);
        self.vals.push(1.0);
        self.finish(k, z, lo, hi, 0.0, u32::MAX, has_lo, has_hi);
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        k: usize,
        g0: f64,
        lo: f64,
        hi: f64,
        rho: f64,
        src: u32,
        has_lo: bool,
        has_hi: bool,
    ) {
        self.stage.push(k as u32);
        self.ptr.push(self.cols.len() as u32);
        self.g0.push(g0);
        self.lo.push(lo);
        self.hi.push(hi);
        self.rho.push(rho);
        self.src.push(src);
        self.has_lo.push(has_lo);
        self.has_hi.push(has_hi);
    }
}

/// Per-row iterates and work values.
#[derive(Debug, Default)]
struct RowState {
    t_lo: Vec<f64>,
    t_hi: Vec<f64>,
    l_lo: Vec<f64>,
    l_hi: Vec<f64>,
    s: Vec<f64>,
    l_s: Vec<f64>,
    d_tlo: Vec<f64>,
    d_thi: Vec<f64>,
    d_llo: Vec<f64>,
    d_lhi: Vec<f64>,
    d_s: Vec<f64>,
    d_ls: Vec<f64>,
    e_lo: Vec<f64>,
    e_hi: Vec<f64>,
    r_s: Vec<f64>,
    /// Complementarity targets and β of the last Newton direction.
    tg0: Vec<f64>,
    tg1: Vec<f64>,
    tg2: Vec<f64>,
    beta: Vec<f64>,
    /// Scalings `D_lo`, `D_hi`, `D_s` of the current iterate.
    dlo: Vec<f64>,
    dhi: Vec<f64>,
    ds: Vec<f64>,
    /// The rows' condensed weights `σ`, their values `ℓ` (then `Δℓ`) and the coefficients
    /// of `Gᵀ` in the right-hand side: per-row results passed between the gather, the
    /// element-wise and the scatter loops.
    sigma: Vec<f64>,
    lv: Vec<f64>,
    coef: Vec<f64>,
}

impl RowState {
    fn resize(&mut self, m: usize) {
        for v in [
            &mut self.t_lo,
            &mut self.t_hi,
            &mut self.l_lo,
            &mut self.l_hi,
            &mut self.s,
            &mut self.l_s,
            &mut self.d_tlo,
            &mut self.d_thi,
            &mut self.d_llo,
            &mut self.d_lhi,
            &mut self.d_s,
            &mut self.d_ls,
            &mut self.e_lo,
            &mut self.e_hi,
            &mut self.r_s,
            &mut self.tg0,
            &mut self.tg1,
            &mut self.tg2,
            &mut self.beta,
            &mut self.dlo,
            &mut self.dhi,
            &mut self.ds,
            &mut self.sigma,
            &mut self.lv,
            &mut self.coef,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
    }
}

/// Interior-point workspace. The caller fills `rows`, then calls [`Ipm::solve`]; the solution
/// is in `w`, `pi` and the row multipliers ([`Ipm::multipliers`], [`Ipm::soft_slack`]).
#[derive(Debug, Default)]
pub(crate) struct Ipm {
    n: usize,
    nx: usize,
    nu: usize,
    pub rows: Rows,
    st: RowState,
    /// Row count of the last solve (its iterates are valid for a warm start).
    solved_rows: usize,
    /// Primal solution `(n+1)·nz`.
    pub w: Vec<f64>,
    /// Dynamics multipliers `n·nx`.
    pub pi: Vec<f64>,
    htil: Vec<f64>,
    gtil: Vec<f64>,
    hw: Vec<f64>,
    dw: Vec<f64>,
    pi_new: Vec<f64>,
    bres: Vec<f64>,
    ric: Riccati,
}

impl Ipm {
    /// Sizes the stage workspace; allocates only if the problem grew.
    pub(crate) fn resize(&mut self, n: usize, nx: usize, nu: usize) {
        let nz = nx + nu;
        self.n = n;
        self.nx = nx;
        self.nu = nu;
        self.w.resize((n + 1) * nz, 0.0);
        self.hw.resize((n + 1) * nz, 0.0);
        self.dw.resize((n + 1) * nz, 0.0);
        self.gtil.resize((n + 1) * nz, 0.0);
        self.htil.resize((n + 1) * nz * nz, 0.0);
        self.pi.resize(n * nx, 0.0);
        self.pi_new.resize(n * nx, 0.0);
        self.bres.resize(n * nx, 0.0);
        self.ric.resize(n, nx, nu);
        self.rows.clear();
    }

    /// `(λ_lo, λ_hi)` of row `i`.
    pub(crate) fn multipliers(&self, i: usize) -> (f64, f64) {
        (self.st.l_lo[i], self.st.l_hi[i])
    }

    /// The soft slack `s` of row `i` (the linearised violation the QP pays for).
    pub(crate) fn soft_slack(&self, i: usize) -> f64 {
        self.st.s[i]
    }

    /// Solves the QP from a cold start.
    /// Solves the QP. With `warm`, and the same rows as the previous solve, the slacks and
    /// multipliers start from that solve's, raised to at least `st.warm_floor` (the previous
    /// SQP iteration's QP has nearly the same active set); otherwise from a cold start.
    pub(crate) fn solve(
        &mut self,
        qp: &QpData<'_>,
        st: IpmSettings,
        warm: bool,
    ) -> (QpStatus, usize) {
        match (self.nx, self.nu) {
            (8, 2) => self.solve_in(Fixed::<8, 2>, qp, st, warm),
            (nx, nu) => self.solve_in(Runtime(nx, nu), qp, st, warm),
        }
    }

    #[inline(always)]
    fn solve_in<D: Dims>(
        &mut self,
        dims: D,
        qp: &QpData<'_>,
        st: IpmSettings,
        warm: bool,
    ) -> (QpStatus, usize) {
        let (n, nx, nu) = (self.n, dims.nx(), dims.nu());
        let nz = nx + nu;
        let m = self.rows.len();
        let warm = warm && self.st.t_lo.len() == m && self.solved_rows == m;
        self.solved_rows = m;
        if !warm {
            self.st.resize(m);
        }
        self.w.fill(0.0);
        self.pi.fill(0.0);
        // Soft rows' dual residuals (ρ − λ_lo − λ_hi − λ_s) are measured relative to ρ.
        let scale = 1.0f64.max(norm_inf(qp.q)).max(norm_inf(qp.c));
        let tol = st.tol * scale;

        // Cold start: slacks at max(current value, 1), multipliers 1/slack; soft rows dual
        // feasible in s (λ_lo + λ_hi + λ_s = ρ).
        let mut ncomp = 0usize;
        if warm {
            let (r, s) = (&self.rows, &mut self.st);
            let fl = st.warm_floor;
            for i in 0..m {
                let soft = r.rho[i] > 0.0;
                ncomp += soft as usize + r.has_lo[i] as usize + r.has_hi[i] as usize;
                if soft {
                    s.s[i] = s.s[i].max(fl);
                    s.l_s[i] = s.l_s[i].max(fl);
                }
                if r.has_lo[i] {
                    s.t_lo[i] = s.t_lo[i].max(fl);
                    s.l_lo[i] = s.l_lo[i].max(fl);
                }
                if r.has_hi[i] {
                    s.t_hi[i] = s.t_hi[i].max(fl);
                    s.l_hi[i] = s.l_hi[i].max(fl);
                }
            }
        } else {
            let (r, s) = (&self.rows, &mut self.st);
            for i in 0..m {
                let (has_lo, has_hi, rho, v) = (r.has_lo[i], r.has_hi[i], r.rho[i], r.g0[i]);
                let soft = rho > 0.0;
                let viol = if has_lo { r.lo[i] - v } else { 0.0 }.max(if has_hi {
                    v - r.hi[i]
                } else {
                    0.0
                });
                ncomp += soft as usize + has_lo as usize + has_hi as usize;
                // Each side's slack one above its distance to the bound (and at least 1),
                // with the violation covered by s for a soft row. A side's multiplier is
                // 1/t, so t·λ = 1, as on a hard row; a soft row's weight not taken by its
                // sides goes to λ_s (dual feasible in s: λ_lo + λ_hi + λ_s = ρ), and s is
                // the violation plus 1/λ_s, so s·λ_s = 1 as well (s at most one above the
                // violation). Every pair starts near μ = 1; sharing ρ evenly instead
                // started the soft rows' pairs at ρ/3 times their slack (10³ and more in
                // the planner) and took four more iterations on a cold QP. A side takes at
                // most ρ/3, so λ_s ≥ ρ/3 stays positive for any weight.
                let sv = if soft { viol.max(0.0) + 1.0 } else { 0.0 };
                let mut taken = 0.0;
                if has_lo {
                    s.t_lo[i] = (v - r.lo[i] + sv).max(1.0);
                    let l = 1.0 / s.t_lo[i];
                    s.l_lo[i] = if soft { l.min(rho / 3.0) } else { l };
                    taken += s.l_lo[i];
                }
                if has_hi {
                    s.t_hi[i] = (r.hi[i] - v + sv).max(1.0);
                    let l = 1.0 / s.t_hi[i];
                    s.l_hi[i] = if soft { l.min(rho / 3.0) } else { l };
                    taken += s.l_hi[i];
                }
                if soft {
                    let ls = rho - taken;
                    s.l_s[i] = ls;
                    s.s[i] = viol.max(0.0) + (1.0 / ls).min(1.0);
                } else {
                    s.s[i] = 0.0;
                    s.l_s[i] = 0.0;
                }
            }
        }
        let ncomp = ncomp.max(1) as f64;
        let (mut best_res, mut stall, mut res0) = (f64::INFINITY, 0usize, f64::INFINITY);

        for it in 0..st.max_iter {
            // --- residuals at the current iterate -----------------------------------------
            // H w, and the condensed Hessian's start H, row by row (the rows' part is added
            // below): short copies the compiler keeps in registers instead of one long one.
            for k in 0..=n {
                let hk = &qp.h[k * nz * nz..(k + 1) * nz * nz];
                let htk = &mut self.htil[k * nz * nz..(k + 1) * nz * nz];
                let wk = &self.w[k * nz..(k + 1) * nz];
                for i in 0..nz {
                    let row = &hk[i * nz..(i + 1) * nz];
                    self.hw[k * nz + i] = dot(row, wk);
                    htk[i * nz..(i + 1) * nz].copy_from_slice(row);
                }
            }
            let mut res: f64 = 0.0;
            let mut mu = 0.0;
            // One pass over the rows: primal residuals, complementarity, scalings, the rows'
            // part of the dual residual r_w and of the condensed Hessian H + Σ σᵢGᵢᵀGᵢ.
            for (r, (a, b)) in self.gtil.iter_mut().zip(self.hw.iter().zip(qp.q)) {
                *r = a + b;
            }
            {
                // Every per-row array sliced to the row count once, so that the loops index
                // without bounds checks. Four passes: the rows' values (a sparse gather),
                // the element-wise residuals and scalings (absent sides keep their zeros),
                // then in row order the sums (μ, the residual norm) and the scatter into r_w
                // and H̃ — each sum and each entry takes its terms in the order one pass per
                // row would.
                let r = &self.rows;
                let s = &mut self.st;
                let (stage, ptr, cols, vals) =
                    (&r.stage[..m], &r.ptr[..=m], &r.cols[..], &r.vals[..]);
                let (g0, lo, hi, rho) = (&r.g0[..m], &r.lo[..m], &r.hi[..m], &r.rho[..m]);
                let (has_lo, has_hi) = (&r.has_lo[..m], &r.has_hi[..m]);
                let (t_lo, t_hi, l_lo, l_hi, sv_, l_s) = (
                    &s.t_lo[..m],
                    &s.t_hi[..m],
                    &s.l_lo[..m],
                    &s.l_hi[..m],
                    &s.s[..m],
                    &s.l_s[..m],
                );
                let (e_lo, e_hi, r_s) = (&mut s.e_lo[..m], &mut s.e_hi[..m], &mut s.r_s[..m]);
                let (dlo_, dhi_, ds_) = (&mut s.dlo[..m], &mut s.dhi[..m], &mut s.ds[..m]);
                let (sig_, lv) = (&mut s.sigma[..m], &mut s.lv[..m]);
                let w = &self.w[..];
                for i in 0..m {
                    let base = stage[i] as usize;
                    let (pa, pb) = (ptr[i] as usize, ptr[i + 1] as usize);
                    let wk = &w[base * nz..(base + 1) * nz];
                    lv[i] = g0[i] + sparse_dot(&cols[pa..pb], &vals[pa..pb], wk);
                }
                scalings(
                    lv, sv_, has_lo, has_hi, rho, lo, hi, t_lo, t_hi, l_lo, l_hi, l_s, e_lo, e_hi,
                    r_s, dlo_, dhi_, ds_, sig_,
                );
                // An absent side's product t·λ is 0·0 and a hard row's s·λ_s too: adding
                // them leaves μ as it is.
                for i in 0..m {
                    res = res.max(e_lo[i].abs()).max(e_hi[i].abs());
                    if rho[i] > 0.0 {
                        res = res.max(r_s[i].abs() * scale / rho[i].max(1.0));
                    }
                    mu += t_lo[i] * l_lo[i];
                    mu += t_hi[i] * l_hi[i];
                    mu += sv_[i] * l_s[i];
                }
                let (htil, gtil) = (&mut self.htil[..], &mut self.gtil[..]);
                for i in 0..m {
                    let base = stage[i] as usize;
                    let (pa, pb) = (ptr[i] as usize, ptr[i + 1] as usize);
                    let (rc, rv) = (&cols[pa..pb], &vals[pa..pb]);
                    let (lam, sigma) = (l_hi[i] - l_lo[i], sig_[i]);
                    let hk = &mut htil[base * nz * nz..(base + 1) * nz * nz];
                    let gk = &mut gtil[base * nz..(base + 1) * nz];
                    sparse_outer(rc, rv, (lam, sigma), gk, hk, nz);
                }
            }
            mu /= ncomp;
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
                let rw = &mut self.gtil;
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
                // stage 0's state is fixed: not a free variable
                res = res.max(norm_inf(&rw[nx..]));
            }
            if !(res.is_finite() && mu.is_finite()) {
                return (QpStatus::Failed, it);
            }
            if res <= tol && mu <= tol {
                return (QpStatus::Converged, it);
            }
            if it == 0 {
                res0 = res;
            }
            // Stalled at the rounding floor (the barrier scaling of nearly active rows limits
            // what the factorisation resolves): the iterate is as good as it gets.
            if mu <= tol {
                if res < 0.5 * best_res {
                    best_res = res;
                    stall = 0;
                } else {
                    stall += 1;
                    if stall >= 3 {
                        return (QpStatus::MaxIter, it);
                    }
                }
            }

            // --- factorisation (the condensed Hessian was assembled above) ------------------
            if !self.ric.factor(&self.htil, qp.ab) {
                // Near the solution the barrier scaling can exceed what a Cholesky factor
                // resolves in double precision; a nearly converged iterate is still a step
                // (the SQP line search judges it).
                let nearly = (res <= 1e3 * tol || res <= 1e-6 * res0) && mu <= 1e3 * tol;
                return (
                    if nearly {
                        QpStatus::MaxIter
                    } else {
                        QpStatus::Failed
                    },
                    it,
                );
            }

            // --- predictor ------------------------------------------------------------------
            self.newton_direction(dims, qp, Rc::Affine);
            let alpha_aff = self.max_step();
            // Absent sides contribute (0 + α·0)·(0 + α·0) = 0.
            let mut mu_aff = 0.0;
            {
                let s = &self.st;
                for (t, (dt, (l, dl))) in [
                    (&s.t_lo, &s.d_tlo, &s.l_lo, &s.d_llo),
                    (&s.t_hi, &s.d_thi, &s.l_hi, &s.d_lhi),
                    (&s.s, &s.d_s, &s.l_s, &s.d_ls),
                ]
                .map(|(a, b, c, d)| (&a[..m], (&b[..m], (&c[..m], &d[..m]))))
                {
                    for i in 0..m {
                        mu_aff += (t[i] + alpha_aff * dt[i]) * (l[i] + alpha_aff * dl[i]);
                    }
                }
            }
            mu_aff /= ncomp;
            let sig = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
            // Keep complementarity from collapsing ahead of feasibility: once the slacks hit
            // 1e-20 the barrier scaling is beyond what the factorisation resolves and the
            // residuals stall.
            let target = (sig * mu).max(1e-2 * res.min(mu)).max(1e-3 * tol);
            // --- corrector and step ---------------------------------------------------------
            self.newton_direction(dims, qp, Rc::Corrector(target));
            let mut alpha = (0.995 * self.max_step()).min(1.0);
            if self.mu_after(alpha) > 100.0 * mu.max(target) * ncomp {
                // The step would raise the complementarity a hundredfold: the affine step's
                // second-order term misleads the corrector (it moves a soft row's weight
                // from its slack's multiplier to its side's and back, and the iterates
                // cycle without converging). Take the centred Newton step instead.
                self.newton_direction(dims, qp, Rc::Centring(target));
                alpha = (0.995 * self.max_step()).min(1.0);
            } else if alpha < 0.1 && alpha_aff < 0.1 {
                // Both directions are blocked: the affine step's second-order term misleads
                // the corrector (it then trades multipliers back and forth). Re-centre.
                self.newton_direction(dims, qp, Rc::Centring(mu.max(target)));
                alpha = (0.995 * self.max_step()).min(1.0);
            }
            for (w, d) in self.w.iter_mut().zip(&self.dw) {
                *w += alpha * d;
            }
            for (p, pn) in self.pi.iter_mut().zip(&self.pi_new) {
                *p += alpha * (pn - *p);
            }
            let s = &mut self.st;
            for i in 0..m {
                s.t_lo[i] += alpha * s.d_tlo[i];
                s.t_hi[i] += alpha * s.d_thi[i];
                s.l_lo[i] += alpha * s.d_llo[i];
                s.l_hi[i] += alpha * s.d_lhi[i];
                s.s[i] += alpha * s.d_s[i];
                s.l_s[i] += alpha * s.d_ls[i];
            }
        }
        (QpStatus::MaxIter, st.max_iter)
    }

    /// Solves the Newton system for the given complementarity targets and writes every
    /// direction (`dw`, `pi_new` and the row deltas). With `Rc::Corrector(σμ)` the targets
    /// include Mehrotra's second-order term from the affine deltas still stored in the delta
    /// arrays.
    fn newton_direction<D: Dims>(&mut self, dims: D, qp: &QpData<'_>, rc: Rc) {
        let nz = dims.nx() + dims.nu();
        let m = self.rows.len();
        let (smu, second) = match rc {
            Rc::Affine => (0.0, 0.0),
            Rc::Corrector(smu) => (smu, 1.0),
            Rc::Centring(smu) => (smu, 0.0),
        };
        // g̃ = H w + q + Gᵀ(λ_hi − λ_lo + ρ̃)
        for (g, (a, b)) in self.gtil.iter_mut().zip(self.hw.iter().zip(qp.q)) {
            *g = a + b;
        }
        let r = &self.rows;
        let (stage, ptr, cols, vals) = (&r.stage[..m], &r.ptr[..=m], &r.cols[..], &r.vals[..]);
        let (has_lo, has_hi, rho) = (&r.has_lo[..m], &r.has_hi[..m], &r.rho[..m]);
        {
            // Element-wise, then the scatter in row order.
            let s = &mut self.st;
            let (t_lo, t_hi, l_lo, l_hi, sv, l_s) = (
                &s.t_lo[..m],
                &s.t_hi[..m],
                &s.l_lo[..m],
                &s.l_hi[..m],
                &s.s[..m],
                &s.l_s[..m],
            );
            let (dlo, dhi, ds) = (&s.dlo[..m], &s.dhi[..m], &s.ds[..m]);
            let (e_lo, e_hi, r_s) = (&s.e_lo[..m], &s.e_hi[..m], &s.r_s[..m]);
            let (d_tlo, d_thi, d_llo, d_lhi, d_s, d_ls) = (
                &s.d_tlo[..m],
                &s.d_thi[..m],
                &s.d_llo[..m],
                &s.d_lhi[..m],
                &s.d_s[..m],
                &s.d_ls[..m],
            );
            let (tg0, tg1, tg2, bet, coef) = (
                &mut s.tg0[..m],
                &mut s.tg1[..m],
                &mut s.tg2[..m],
                &mut s.beta[..m],
                &mut s.coef[..m],
            );
            // The affine direction's targets have no second-order term: `0·Δt·Δλ` is `±0`
            // for the finite deltas a step leaves (a non-finite one ends the solve first), and
            // subtracting it leaves the target as it is, so the term is not formed.
            let fill = if matches!(rc, Rc::Affine) {
                targets::<false>
            } else {
                targets::<true>
            };
            fill(
                (smu, second),
                has_lo,
                has_hi,
                rho,
                t_lo,
                t_hi,
                l_lo,
                l_hi,
                sv,
                l_s,
                dlo,
                dhi,
                ds,
                e_lo,
                e_hi,
                r_s,
                d_tlo,
                d_thi,
                d_llo,
                d_lhi,
                d_s,
                d_ls,
                tg0,
                tg1,
                tg2,
                bet,
                coef,
            );
            let g = &mut self.gtil[..];
            for i in 0..m {
                let base = stage[i] as usize * nz;
                let (a, gk) = (coef[i], &mut g[base..base + nz]);
                let (pa, pb) = (ptr[i] as usize, ptr[i + 1] as usize);
                sparse_axpy(&cols[pa..pb], &vals[pa..pb], a, gk);
            }
        }
        self.ric.solve(
            qp.ab,
            &self.gtil,
            &self.bres,
            &mut self.dw,
            &mut self.pi_new,
        );
        // Row deltas: the gather Δℓ = G·Δw, then element-wise (every array sliced to the
        // row count once: no bounds checks).
        let s = &mut self.st;
        let (dlo_, dhi_, ds_, beta) = (&s.dlo[..m], &s.dhi[..m], &s.ds[..m], &s.beta[..m]);
        let (tg0, tg1, tg2) = (&s.tg0[..m], &s.tg1[..m], &s.tg2[..m]);
        let (t_lo, t_hi, l_lo, l_hi, sv, l_s) = (
            &s.t_lo[..m],
            &s.t_hi[..m],
            &s.l_lo[..m],
            &s.l_hi[..m],
            &s.s[..m],
            &s.l_s[..m],
        );
        let (e_lo, e_hi) = (&s.e_lo[..m], &s.e_hi[..m]);
        let (d_s, d_ls) = (&mut s.d_s[..m], &mut s.d_ls[..m]);
        let (d_tlo, d_llo) = (&mut s.d_tlo[..m], &mut s.d_llo[..m]);
        let (d_thi, d_lhi) = (&mut s.d_thi[..m], &mut s.d_lhi[..m]);
        let lv = &mut s.lv[..m];
        let dw = &self.dw[..];
        for i in 0..m {
            let base = stage[i] as usize * nz;
            let (pa, pb) = (ptr[i] as usize, ptr[i + 1] as usize);
            lv[i] = sparse_dot(&cols[pa..pb], &vals[pa..pb], &dw[base..base + nz]);
        }
        deltas(
            lv, has_lo, has_hi, rho, dlo_, dhi_, ds_, beta, tg0, tg1, tg2, t_lo, t_hi, l_lo, l_hi,
            sv, l_s, e_lo, e_hi, d_s, d_ls, d_tlo, d_llo, d_thi, d_lhi,
        );
    }

    /// Σ (t + α·Δt)(λ + α·Δλ) over every complementarity pair of the stored directions.
    fn mu_after(&self, alpha: f64) -> f64 {
        let s = &self.st;
        let m = self.rows.len();
        let mut sum = 0.0;
        for (t, dt, l, dl) in [
            (&s.t_lo, &s.d_tlo, &s.l_lo, &s.d_llo),
            (&s.t_hi, &s.d_thi, &s.l_hi, &s.d_lhi),
            (&s.s, &s.d_s, &s.l_s, &s.d_ls),
        ] {
            for i in 0..m {
                sum += (t[i] + alpha * dt[i]) * (l[i] + alpha * dl[i]);
            }
        }
        sum
    }

    /// Largest step (up to 1/0.995) keeping every slack and multiplier positive. Absent
    /// sides and hard rows' soft slacks have zero values and zero deltas, so the scan needs no
    /// branches per row.
    fn max_step(&self) -> f64 {
        let s = &self.st;
        let m = self.rows.len();
        let mut a: f64 = 1.0 / 0.995;
        for (v, d) in [
            (&s.t_lo, &s.d_tlo),
            (&s.t_hi, &s.d_thi),
            (&s.l_lo, &s.d_llo),
            (&s.l_hi, &s.d_lhi),
            (&s.s, &s.d_s),
            (&s.l_s, &s.d_ls),
        ] {
            // v + a·d < 0 ⇔ the step a crosses the boundary (only possible for d < 0);
            // divide only then. Most chunks cross nowhere at the current a: a branch-free
            // test finds those, and only the others are scanned in order (a changes only
            // where a test fires, so the result is the scan's over the whole array).
            const C: usize = 8;
            let (v, d) = (&v[..m], &d[..m]);
            let (vc, dc) = (v.chunks_exact(C), d.chunks_exact(C));
            let (vr, dr) = (vc.remainder(), dc.remainder());
            for (vc, dc) in vc.zip(dc) {
                let (vc, dc): (&[f64; C], &[f64; C]) = (
                    vc.try_into().expect("chunk of C"),
                    dc.try_into().expect("chunk of C"),
                );
                let mut any = 0u8;
                for j in 0..C {
                    any |= (vc[j] + a * dc[j] < 0.0) as u8;
                }
                if any != 0 {
                    for j in 0..C {
                        if vc[j] + a * dc[j] < 0.0 {
                            a = -vc[j] / dc[j];
                        }
                    }
                }
            }
            for (&v, &d) in vr.iter().zip(dr) {
                if v + a * d < 0.0 {
                    a = -v / d;
                }
            }
        }
        a
    }
}

// A row's sparse products, written out for the short rows (one to four columns, nearly
// every row) so that their loops unroll; the terms are taken in column order either way.

/// `Σⱼ vals[j]·w[cols[j]]`, summed from 0 in column order.
#[inline(always)]
fn sparse_dot(cols: &[u16], vals: &[f64], w: &[f64]) -> f64 {
    #[inline(always)]
    fn of(cols: &[u16], vals: &[f64], w: &[f64]) -> f64 {
        let mut acc = 0.0;
        for (&c, &v) in cols.iter().zip(vals) {
            acc += v * w[c as usize];
        }
        acc
    }
    match cols.len() {
        1 => of(&cols[..1], &vals[..1], w),
        2 => of(&cols[..2], &vals[..2], w),
        3 => of(&cols[..3], &vals[..3], w),
        4 => of(&cols[..4], &vals[..4], w),
        _ => of(cols, vals, w),
    }
}

/// `y[cols[j]] += a·vals[j]` in column order.
#[inline(always)]
fn sparse_axpy(cols: &[u16], vals: &[f64], a: f64, y: &mut [f64]) {
    #[inline(always)]
    fn of(cols: &[u16], vals: &[f64], a: f64, y: &mut [f64]) {
        for (&c, &v) in cols.iter().zip(vals) {
            y[c as usize] += a * v;
        }
    }
    match cols.len() {
        1 => of(&cols[..1], &vals[..1], a, y),
        2 => of(&cols[..2], &vals[..2], a, y),
        3 => of(&cols[..3], &vals[..3], a, y),
        4 => of(&cols[..4], &vals[..4], a, y),
        _ => of(cols, vals, a, y),
    }
}

/// A row's part of the condensed problem: `g += λ·Gᵢᵀ` and `H += σ·GᵢᵀGᵢ` (`H` an `nz × nz`
/// block), entry by entry in column order.
#[inline(always)]
fn sparse_outer(
    cols: &[u16],
    vals: &[f64],
    (lam, sigma): (f64, f64),
    g: &mut [f64],
    h: &mut [f64],
    nz: usize,
) {
    #[inline(always)]
    fn of(
        cols: &[u16],
        vals: &[f64],
        lam: f64,
        sigma: f64,
        g: &mut [f64],
        h: &mut [f64],
        nz: usize,
    ) {
        for (&ca, &va) in cols.iter().zip(vals) {
            let ca = ca as usize;
            g[ca] += lam * va;
            let sva = sigma * va;
            let hrow = &mut h[ca * nz..(ca + 1) * nz];
            for (&cb, &vb) in cols.iter().zip(vals) {
                hrow[cb as usize] += sva * vb;
            }
        }
    }
    match cols.len() {
        1 => of(&cols[..1], &vals[..1], lam, sigma, g, h, nz),
        2 => of(&cols[..2], &vals[..2], lam, sigma, g, h, nz),
        3 => of(&cols[..3], &vals[..3], lam, sigma, g, h, nz),
        4 => of(&cols[..4], &vals[..4], lam, sigma, g, h, nz),
        _ => of(cols, vals, lam, sigma, g, h, nz),
    }
}

// The element-wise passes over the rows. Each is a function of its own so that its slices
// are parameters, which the compiler knows do not overlap (local slices of one workspace it
// cannot tell apart, and it reloads them around every store). On the baseline x86-64 target
// the loops stay scalar: with SSE2 the selects cost more than the compiler's model gains.

/// Residuals `e`, `r_s`, the scalings `D` and the condensed weight `σ` of every row at row
/// values `lv`.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn scalings(
    lv: &[f64],
    sv: &[f64],
    has_lo: &[bool],
    has_hi: &[bool],
    rho: &[f64],
    lo: &[f64],
    hi: &[f64],
    t_lo: &[f64],
    t_hi: &[f64],
    l_lo: &[f64],
    l_hi: &[f64],
    l_s: &[f64],
    e_lo: &mut [f64],
    e_hi: &mut [f64],
    r_s: &mut [f64],
    dlo_: &mut [f64],
    dhi_: &mut [f64],
    ds_: &mut [f64],
    sig_: &mut [f64],
) {
    let m = lv.len();
    let (sv, has_lo, has_hi, rho, lo, hi) = (
        &sv[..m],
        &has_lo[..m],
        &has_hi[..m],
        &rho[..m],
        &lo[..m],
        &hi[..m],
    );
    let (t_lo, t_hi, l_lo, l_hi, l_s) = (&t_lo[..m], &t_hi[..m], &l_lo[..m], &l_hi[..m], &l_s[..m]);
    let (e_lo, e_hi, r_s) = (&mut e_lo[..m], &mut e_hi[..m], &mut r_s[..m]);
    let (dlo_, dhi_, ds_, sig_) = (
        &mut dlo_[..m],
        &mut dhi_[..m],
        &mut ds_[..m],
        &mut sig_[..m],
    );
    for i in 0..m {
        let (l, sv) = (lv[i], sv[i]);
        let (hl, hh, soft) = (has_lo[i], has_hi[i], rho[i] > 0.0);
        e_lo[i] = if hl { t_lo[i] - (l - lo[i] + sv) } else { 0.0 };
        e_hi[i] = if hh { t_hi[i] - (hi[i] - l + sv) } else { 0.0 };
        let dlo = if hl { l_lo[i] / t_lo[i] } else { 0.0 };
        let dhi = if hh { l_hi[i] / t_hi[i] } else { 0.0 };
        dlo_[i] = dlo;
        dhi_[i] = dhi;
        r_s[i] = if soft {
            rho[i] - l_lo[i] - l_hi[i] - l_s[i]
        } else {
            0.0
        };
        let ds = if soft { l_s[i] / sv } else { 0.0 };
        ds_[i] = ds;
        sig_[i] = if soft {
            dlo + dhi - (dlo - dhi) * (dlo - dhi) / (dlo + dhi + ds)
        } else {
            dlo + dhi
        };
    }
}

/// The complementarity targets `tg`, `β` and the coefficient of `Gᵢᵀ` in the Newton
/// right-hand side of every row, for target `smu` (with the affine deltas' second-order
/// term times `second`).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn targets<const SECOND: bool>(
    (smu, second): (f64, f64),
    has_lo: &[bool],
    has_hi: &[bool],
    rho: &[f64],
    t_lo: &[f64],
    t_hi: &[f64],
    l_lo: &[f64],
    l_hi: &[f64],
    sv: &[f64],
    l_s: &[f64],
    dlo: &[f64],
    dhi: &[f64],
    ds: &[f64],
    e_lo: &[f64],
    e_hi: &[f64],
    r_s: &[f64],
    d_tlo: &[f64],
    d_thi: &[f64],
    d_llo: &[f64],
    d_lhi: &[f64],
    d_s: &[f64],
    d_ls: &[f64],
    tg0: &mut [f64],
    tg1: &mut [f64],
    tg2: &mut [f64],
    bet: &mut [f64],
    coef: &mut [f64],
) {
    let m = coef.len();
    let (has_lo, has_hi, rho) = (&has_lo[..m], &has_hi[..m], &rho[..m]);
    let (t_lo, t_hi, l_lo, l_hi, sv, l_s) = (
        &t_lo[..m],
        &t_hi[..m],
        &l_lo[..m],
        &l_hi[..m],
        &sv[..m],
        &l_s[..m],
    );
    let (dlo, dhi, ds, e_lo, e_hi, r_s) = (
        &dlo[..m],
        &dhi[..m],
        &ds[..m],
        &e_lo[..m],
        &e_hi[..m],
        &r_s[..m],
    );
    let (d_tlo, d_thi, d_llo, d_lhi, d_s, d_ls) = (
        &d_tlo[..m],
        &d_thi[..m],
        &d_llo[..m],
        &d_lhi[..m],
        &d_s[..m],
        &d_ls[..m],
    );
    let (tg0, tg1, tg2, bet) = (&mut tg0[..m], &mut tg1[..m], &mut tg2[..m], &mut bet[..m]);
    for i in 0..m {
        let (mut r0, mut r1, mut r2) = (
            smu - t_lo[i] * l_lo[i],
            smu - t_hi[i] * l_hi[i],
            smu - sv[i] * l_s[i],
        );
        if SECOND {
            r0 -= second * d_tlo[i] * d_llo[i];
            r1 -= second * d_thi[i] * d_lhi[i];
            r2 -= second * d_s[i] * d_ls[i];
        }
        let a_lo = if has_lo[i] {
            r0 / t_lo[i] + dlo[i] * e_lo[i]
        } else {
            0.0
        };
        let a_hi = if has_hi[i] {
            r1 / t_hi[i] + dhi[i] * e_hi[i]
        } else {
            0.0
        };
        let soft = rho[i] > 0.0;
        let beta = a_lo + a_hi + r2 / sv[i] - r_s[i];
        bet[i] = if soft { beta } else { 0.0 };
        let rt = if soft {
            a_hi - a_lo + (dlo[i] - dhi[i]) * beta / (dlo[i] + dhi[i] + ds[i])
        } else {
            a_hi - a_lo
        };
        tg0[i] = r0;
        tg1[i] = r1;
        tg2[i] = r2;
        coef[i] = l_hi[i] - l_lo[i] + rt;
    }
}

/// The slack and multiplier deltas of every row from its `Δℓ` (`lv`).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn deltas(
    lv: &[f64],
    has_lo: &[bool],
    has_hi: &[bool],
    rho: &[f64],
    dlo_: &[f64],
    dhi_: &[f64],
    ds_: &[f64],
    beta: &[f64],
    tg0: &[f64],
    tg1: &[f64],
    tg2: &[f64],
    t_lo: &[f64],
    t_hi: &[f64],
    l_lo: &[f64],
    l_hi: &[f64],
    sv: &[f64],
    l_s: &[f64],
    e_lo: &[f64],
    e_hi: &[f64],
    d_s: &mut [f64],
    d_ls: &mut [f64],
    d_tlo: &mut [f64],
    d_llo: &mut [f64],
    d_thi: &mut [f64],
    d_lhi: &mut [f64],
) {
    let m = lv.len();
    let (has_lo, has_hi, rho) = (&has_lo[..m], &has_hi[..m], &rho[..m]);
    let (dlo_, dhi_, ds_, beta) = (&dlo_[..m], &dhi_[..m], &ds_[..m], &beta[..m]);
    let (tg0, tg1, tg2) = (&tg0[..m], &tg1[..m], &tg2[..m]);
    let (t_lo, t_hi, l_lo, l_hi, sv, l_s) = (
        &t_lo[..m],
        &t_hi[..m],
        &l_lo[..m],
        &l_hi[..m],
        &sv[..m],
        &l_s[..m],
    );
    let (e_lo, e_hi) = (&e_lo[..m], &e_hi[..m]);
    let (d_s, d_ls, d_tlo, d_llo, d_thi, d_lhi) = (
        &mut d_s[..m],
        &mut d_ls[..m],
        &mut d_tlo[..m],
        &mut d_llo[..m],
        &mut d_thi[..m],
        &mut d_lhi[..m],
    );
    for i in 0..m {
        let dl = lv[i];
        let (dlo, dhi) = (dlo_[i], dhi_[i]);
        let soft = rho[i] > 0.0;
        let dsv = if soft {
            (beta[i] + (dhi - dlo) * dl) / (dlo + dhi + ds_[i])
        } else {
            0.0
        };
        d_s[i] = dsv;
        d_ls[i] = if soft {
            (tg2[i] - l_s[i] * dsv) / sv[i]
        } else {
            0.0
        };
        let dt = dl + dsv - e_lo[i];
        d_tlo[i] = if has_lo[i] { dt } else { 0.0 };
        d_llo[i] = if has_lo[i] {
            (tg0[i] - l_lo[i] * dt) / t_lo[i]
        } else {
            0.0
        };
        let dt = -dl + dsv - e_hi[i];
        d_thi[i] = if has_hi[i] { dt } else { 0.0 };
        d_lhi[i] = if has_hi[i] {
            (tg1[i] - l_hi[i] * dt) / t_hi[i]
        } else {
            0.0
        };
    }
}
