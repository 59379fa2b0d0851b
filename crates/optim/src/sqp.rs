//! Gauss–Newton SQP over multiple shooting, globalised by a backtracking line search on the
//! exact L1 merit function `φ(z) = f(z) + Σ ρⱼ·violⱼ(z) + ν·(‖defects‖₁ + Σ hard violations)`.
//!
//! Each iteration linearises the dynamics and rows, takes the Gauss–Newton Hessian `JᵣᵀJᵣ` of
//! the least-squares cost plus, per stage, a damped-BFGS estimate of the curvature the
//! Gauss–Newton term misses (and Levenberg–Marquardt damping after shortened steps), and solves
//! the QP with the interior-point method in [`crate::ipm`]. Box bounds are linear, so the iterate is projected
//! into them once and every step keeps it there. The step is accepted when `φ` decreases by an
//! Armijo fraction of its directional derivative estimate
//! `D = qᵀp + Σ ρⱼ(sⱼ − violⱼ) − ν·L1(z)` (Nocedal & Wright, *Numerical Optimization*, 2nd ed.,
//! eq. 18.29, with the soft rows' exact penalties added).

use std::time::Instant;

use crate::dense::{dot, matmul_tn_add, matvec_t_add, norm_inf};
use crate::ipm::{Ipm, IpmSettings, QpData, QpStatus};
use crate::{
    IterationTiming, Ocp, OcpDims, OptimError, RowBounds, SolveReport, SolveStatus, SolveTimings,
    SqpSettings, Trajectory,
};

/// The default solver: Gauss–Newton SQP with a Riccati interior-point QP solver.
///
/// ```
/// # use iaplan_optim::*;
/// // Steer a scalar integrator x_{k+1} = x_k + u_k from 1 to 0 in 4 steps with cost ½Σu² + ½x_N²·100.
/// struct P(OcpDims);
/// impl Ocp for P {
///     fn dims(&self) -> &OcpDims { &self.0 }
///     fn x0(&self) -> &[f64] { &[1.0] }
///     fn dynamics(&self, _k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
///         f[0] = x[0] + u[0];
///         if let Some(j) = jac { j[0] = 1.0; j[1] = 1.0; }
///     }
///     fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
///         let (v, dx, du) = if k < 4 { (u[0], 0.0, 1.0) } else { (10.0 * x[0], 10.0, 0.0) };
///         r[0] = v;
///         if let Some(j) = jac { j[0] = dx; j[1] = du; }
///     }
///     fn constraints(&self, _: usize, _: &[f64], _: &[f64], _: &mut [f64], _: Option<&mut [f64]>) {}
///     fn row_bounds(&self, _: usize, _: RowBounds<'_>) {}
/// }
/// let p = P(OcpDims { n: 4, nx: 1, nu: 1, nr: vec![1; 5], ng: vec![0; 5] });
/// let mut solver = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
/// let mut traj = Trajectory::zeros(p.dims());
/// let report = solver.solve(&p, &mut traj).unwrap();
/// assert_eq!(report.status, SolveStatus::Converged);
/// // optimum: u_k = −100/(1 + 400) for every k
/// assert!((traj.uk(0)[0] + 100.0 / 401.0).abs() < 1e-6);
/// ```
#[derive(Debug)]
pub struct SqpSolver {
    settings: SqpSettings,
    ws: Workspace,
}

#[derive(Debug, Default)]
struct Workspace {
    dims: Option<OcpDims>,
    goff: Vec<usize>,
    /// Iterate `(n+1)·nz`, stage-major `(x_k, u_k)`; `u_N ≡ 0`.
    z: Vec<f64>,
    ztrial: Vec<f64>,
    h: Vec<f64>,
    q: Vec<f64>,
    ab: Vec<f64>,
    c: Vec<f64>,
    f: Vec<f64>,
    r: Vec<f64>,
    jr: Vec<f64>,
    g: Vec<f64>,
    gmat: Vec<f64>,
    glo: Vec<f64>,
    ghi: Vec<f64>,
    grho: Vec<f64>,
    blo: Vec<f64>,
    bhi: Vec<f64>,
    zero_u: Vec<f64>,
    /// Dynamics defects at the last merit evaluation (`n·nx`).
    dtrial: Vec<f64>,
    /// Second-order-correction offsets (`n·nx`) and the saved full step.
    csoc: Vec<f64>,
    p0: Vec<f64>,
    /// Quasi-Newton curvature blocks `B_k` (`(n+1)·nz²`), the previous iterate, its
    /// Jacobians and multipliers (for the secant pair), and scratch vectors.
    bq: Vec<f64>,
    z_old: Vec<f64>,
    ab_old: Vec<f64>,
    gmat_old: Vec<f64>,
    pi_old: Vec<f64>,
    lam_old: Vec<f64>,
    sv: Vec<f64>,
    yv: Vec<f64>,
    bs: Vec<f64>,
    ipm: Ipm,
}

/// Merit-function ingredients at one point.
#[derive(Debug, Clone, Copy, Default)]
struct Merit {
    cost: f64,
    penalty: f64,
    hard_l1: f64,
    max_hard: f64,
    max_soft: f64,
}

impl Merit {
    fn phi(&self, nu: f64) -> f64 {
        self.cost + self.penalty + nu * self.hard_l1
    }
}

impl Workspace {
    fn resize(&mut self, d: &OcpDims) {
        if self.dims.as_ref() == Some(d) {
            return;
        }
        let (n, nx, nu) = (d.n, d.nx, d.nu);
        let nz = nx + nu;
        self.goff.clear();
        self.goff.push(0);
        for &g in &d.ng {
            let last = *self.goff.last().unwrap_or(&0);
            self.goff.push(last + g);
        }
        let nd = self.goff[n + 1];
        let nr_max = d.nr.iter().copied().max().unwrap_or(0);
        self.z.resize((n + 1) * nz, 0.0);
        self.ztrial.resize((n + 1) * nz, 0.0);
        self.h.resize((n + 1) * nz * nz, 0.0);
        self.q.resize((n + 1) * nz, 0.0);
        self.ab.resize(n * nx * nz, 0.0);
        self.c.resize(n * nx, 0.0);
        self.f.resize(nx, 0.0);
        self.r.resize(nr_max, 0.0);
        self.jr.resize(nr_max * nz, 0.0);
        self.g.resize(nd, 0.0);
        self.gmat.resize(nd * nz, 0.0);
        self.glo.resize(nd, 0.0);
        self.ghi.resize(nd, 0.0);
        self.grho.resize(nd, 0.0);
        self.blo.resize((n + 1) * nz, 0.0);
        self.bhi.resize((n + 1) * nz, 0.0);
        self.zero_u.resize(nu, 0.0);
        self.dtrial.resize(n * nx, 0.0);
        self.csoc.resize(n * nx, 0.0);
        self.p0.resize((n + 1) * nz, 0.0);
        let nb = (n + 1) * nz * nz;
        if self.bq.len() != nb {
            self.bq.clear();
            self.bq.resize(nb, 0.0);
        }
        self.z_old.resize((n + 1) * nz, 0.0);
        self.ab_old.resize(n * nx * nz, 0.0);
        self.gmat_old.resize(nd * nz, 0.0);
        self.pi_old.resize(n * nx, 0.0);
        self.lam_old.resize(nd, 0.0);
        self.sv.resize(nz, 0.0);
        self.yv.resize(nz, 0.0);
        self.bs.resize(nz, 0.0);
        self.ipm.resize(n, nx, nu);
        // In the old dimensions' allocations: the row counts change from one receding-horizon
        // problem to the next.
        match &mut self.dims {
            Some(old) => {
                old.n = d.n;
                old.nx = d.nx;
                old.nu = d.nu;
                old.nr.clone_from(&d.nr);
                old.ng.clone_from(&d.ng);
            }
            None => self.dims = Some(d.clone()),
        }
    }
}

impl SqpSolver {
    /// A solver with its workspace sized for `dims`. Solving a problem with other dimensions
    /// later is allowed: the workspace is resized then (and only then allocates).
    pub fn new(dims: &OcpDims, settings: SqpSettings) -> Result<Self, OptimError> {
        dims.validate()?;
        settings.validate()?;
        let mut ws = Workspace::default();
        ws.resize(dims);
        Ok(Self { settings, ws })
    }

    /// The settings in use.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }

    /// Replaces the settings for the next solves, keeping the workspace and the learned
    /// curvature (e.g. a solve without a warm start may run to convergence, the real-time
    /// cycles after it are capped). Invalid settings are refused and the old ones kept.
    pub fn set_settings(&mut self, settings: SqpSettings) -> Result<(), OptimError> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// Shifts the learned curvature by one stage, as [`Trajectory::shift`] does the guess, so
    /// that a receding-horizon solve starts with the previous solve's curvature estimate.
    pub fn shift_curvature(&mut self) {
        if let Some(d) = &self.ws.dims {
            let nz2 = d.nz() * d.nz();
            if self.ws.bq.len() > nz2 {
                self.ws.bq.copy_within(nz2.., 0);
            }
        }
    }

    /// Forgets the learned curvature (for a new, unrelated problem).
    pub fn reset_curvature(&mut self) {
        self.ws.bq.fill(0.0);
    }

    /// Solves from the initial guess in `traj` (for receding horizon: the previous solution
    /// after [`Trajectory::shift`]) and leaves the best point found there. `x_0` is set to the
    /// problem's initial state and the guess is projected into the box bounds first.
    ///
    /// Each iteration is two stages: [`Self::direction`] (linearise, build and solve the QP)
    /// and [`Self::line_search`] (convergence test, backtracking on the merit function); the
    /// report's [`SolveTimings`] times each.
    pub fn solve<P: Ocp + ?Sized>(
        &mut self,
        p: &P,
        traj: &mut Trajectory,
    ) -> Result<SolveReport, OptimError> {
        self.solve_until(p, traj, None)
    }

    /// [`Self::solve`], stopping after the first iteration that ends at or after `deadline`
    /// (the clock is read between iterations, so a solve overruns it by at most one
    /// iteration and the finish). A solve stopped there ends as one stopped at the time
    /// limit: [`SolveStatus::Approximate`] when feasible within
    /// [`SqpSettings::tol_feas_approx`], else [`SolveStatus::MaxTime`]. `None` is
    /// [`Self::solve`], bit for bit.
    pub fn solve_until<P: Ocp + ?Sized>(
        &mut self,
        p: &P,
        traj: &mut Trajectory,
        deadline: Option<Instant>,
    ) -> Result<SolveReport, OptimError> {
        let start = Instant::now();
        self.load_guess(p, traj)?;
        let st = &self.settings;
        let ipm_st = IpmSettings {
            max_iter: st.max_qp_iter,
            tol: st.tol_qp,
            warm_floor: st.warm_qp_floor,
        };
        let (max_iter, max_time_s, tol_feas_approx) =
            (st.max_iter, st.max_time_s, st.tol_feas_approx);
        let (stop_after_full_step, full_step_tol) = (st.stop_after_full_step, st.full_step_tol);
        let mut pr = Progress {
            cur: merit(p, &mut self.ws, false),
            damping: 0.0,
            use_curvature: st.quasi_newton,
            iters: 0,
            qp_iters: 0,
            qp_converged: false,
            full_step: false,
        };
        let mut timings = SolveTimings {
            setup_s: start.elapsed().as_secs_f64(),
            ..SolveTimings::default()
        };
        let mut status = None;
        let mut full_step = false;
        while pr.iters < max_iter {
            let mut it = IterationTiming::default();
            let stop = match self.direction(p, &mut pr, ipm_st, &mut it) {
                Err(s) => Some(s),
                Ok(()) => {
                    let t = Instant::now();
                    let stop = self.line_search(p, &mut pr, ipm_st);
                    it.line_search_s = t.elapsed().as_secs_f64();
                    stop
                }
            };
            timings.record(pr.iters, &it);
            if stop.is_some() {
                status = stop;
                break;
            }
            if stop_after_full_step
                && pr.full_step
                && pr.cur.max_hard <= full_step_tol
                && pr.cur.max_soft <= full_step_tol
            {
                full_step = true;
                status = Some(SolveStatus::Approximate);
                break;
            }
            if start.elapsed().as_secs_f64() > max_time_s
                || deadline.is_some_and(|d| Instant::now() >= d)
            {
                status = Some(if pr.cur.max_hard <= tol_feas_approx {
                    SolveStatus::Approximate
                } else {
                    SolveStatus::MaxTime
                });
                break;
            }
        }
        let t = Instant::now();
        let status = status.unwrap_or(if pr.cur.max_hard <= tol_feas_approx {
            SolveStatus::Approximate
        } else {
            SolveStatus::MaxIterations
        });
        let (status, cur) = self.finish(p, traj, status, pr.cur);
        timings.finish_s = t.elapsed().as_secs_f64();
        let max_box = box_violation(&self.ws, p.dims().nx);
        Ok(SolveReport {
            status,
            iterations: pr.iters,
            qp_iterations: pr.qp_iters,
            objective: cur.cost + cur.penalty,
            max_violation: cur.max_hard.max(max_box),
            max_soft_violation: cur.max_soft,
            solve_time_s: start.elapsed().as_secs_f64(),
            timings,
            full_step,
        })
    }

    /// Checks the problem and the guess, loads the guess into the iterate (with `x_0` the
    /// problem's), reads the bounds and projects the iterate into its boxes.
    fn load_guess<P: Ocp + ?Sized>(&mut self, p: &P, traj: &Trajectory) -> Result<(), OptimError> {
        let d = p.dims();
        d.validate()?;
        if !traj.matches(d) {
            return Err(OptimError::Dimension {
                what: "initial guess length",
                expected: (d.n + 1) * d.nx + d.n * d.nu,
                got: traj.x.len() + traj.u.len(),
            });
        }
        if p.x0().len() != d.nx {
            return Err(OptimError::Dimension {
                what: "x0",
                expected: d.nx,
                got: p.x0().len(),
            });
        }
        self.ws.resize(d);
        let (n, nx, nu) = (d.n, d.nx, d.nu);
        let nz = nx + nu;
        let ws = &mut self.ws;
        for k in 0..=n {
            for (j, &v) in traj.xk(k).iter().enumerate() {
                if !v.is_finite() {
                    return Err(OptimError::NonFinite {
                        what: "initial guess x",
                        stage: k,
                        index: j,
                    });
                }
                ws.z[k * nz + j] = v;
            }
            for j in 0..nu {
                let v = if k < n { traj.uk(k)[j] } else { 0.0 };
                if !v.is_finite() {
                    return Err(OptimError::NonFinite {
                        what: "initial guess u",
                        stage: k,
                        index: j,
                    });
                }
                ws.z[k * nz + nx + j] = v;
            }
        }
        for (j, &v) in p.x0().iter().enumerate() {
            if !v.is_finite() {
                return Err(OptimError::NonFinite {
                    what: "x0",
                    stage: 0,
                    index: j,
                });
            }
            ws.z[j] = v;
        }
        fetch_bounds(p, ws)?;
        // Project into the boxes (x_0 is fixed and exempt).
        for (i, z) in ws.z.iter_mut().enumerate() {
            if i >= nx {
                *z = z.max(ws.blo[i]).min(ws.bhi[i]);
            }
        }
        Ok(())
    }

    /// The step: linearises at the iterate, adds the curvature estimate, solves the QP (its
    /// solution is left in the interior-point workspace) and counts the iteration. A QP that
    /// fails with the curvature estimate is retried once without it, for the rest of the
    /// solve; a QP that fails otherwise ends the solve.
    fn direction<P: Ocp + ?Sized>(
        &mut self,
        p: &P,
        pr: &mut Progress,
        ipm_st: IpmSettings,
        time: &mut IterationTiming,
    ) -> Result<(), SolveStatus> {
        let d = p.dims();
        let (n, nx, nu) = (d.n, d.nx, d.nu);
        let st = &self.settings;
        let ws = &mut self.ws;
        loop {
            let t = Instant::now();
            if !linearize(p, ws, st.reg + pr.damping) {
                time.sensitivities_s += t.elapsed().as_secs_f64();
                return Err(SolveStatus::Failed);
            }
            if pr.use_curvature {
                if pr.iters > 0 {
                    update_curvature(ws, n, nx, nu);
                }
                for (h, b) in ws.h.iter_mut().zip(&ws.bq) {
                    *h += b;
                }
            }
            load_rows(ws, n, nx, nu);
            let t1 = Instant::now();
            time.sensitivities_s += (t1 - t).as_secs_f64();
            let qp = QpData {
                h: &ws.h,
                q: &ws.q,
                ab: &ws.ab,
                c: &ws.c,
            };
            let (qs, it) = ws.ipm.solve(&qp, ipm_st, st.warm_qp && pr.iters > 0);
            time.qp_s += t1.elapsed().as_secs_f64();
            pr.qp_iters += it;
            pr.qp_converged = qs == QpStatus::Converged;
            if qs != QpStatus::Failed {
                break;
            }
            if pr.use_curvature && ws.bq.iter().any(|&b| b != 0.0) {
                // The curvature estimate may have spoilt the QP: forget it and retry
                // without it for the rest of this solve.
                ws.bq.fill(0.0);
                pr.use_curvature = false;
                continue;
            }
            return Err(SolveStatus::Failed);
        }
        pr.iters += 1;
        if pr.use_curvature {
            // Remember the point, its Jacobians and the QP's multipliers for the secant pair.
            let t = Instant::now();
            ws.z_old.copy_from_slice(&ws.z);
            ws.ab_old.copy_from_slice(&ws.ab);
            ws.gmat_old.copy_from_slice(&ws.gmat);
            ws.pi_old.copy_from_slice(&ws.ipm.pi);
            ws.lam_old.fill(0.0);
            for r in 0..ws.ipm.rows.len() {
                let i = ws.ipm.rows.src[r];
                if i != u32::MAX {
                    let (lo, hi) = ws.ipm.multipliers(r);
                    ws.lam_old[i as usize] = hi - lo;
                }
            }
            time.sensitivities_s += t.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// Judges the QP step in `ws.ipm.w`: converged (feasible, and the QP model predicts no
    /// further decrease) ends the solve; otherwise a backtracking line search on the L1 merit
    /// function moves the iterate, with one second-order correction when the full step is
    /// rejected (Nocedal & Wright, Sec. 18.3), and the Levenberg–Marquardt damping follows
    /// the step length. Returns the status when the solve ends here.
    fn line_search<P: Ocp + ?Sized>(
        &mut self,
        p: &P,
        pr: &mut Progress,
        ipm_st: IpmSettings,
    ) -> Option<SolveStatus> {
        let st = &self.settings;
        let ws = &mut self.ws;
        let step = &ws.ipm.w;
        let pnorm = norm_inf(step);
        // Directional derivative estimate of the merit function.
        let mut lam_hard: f64 = norm_inf(&ws.ipm.pi);
        let mut soft_change = 0.0;
        for r in 0..ws.ipm.rows.len() {
            let i = ws.ipm.rows.src[r];
            if i == u32::MAX {
                continue; // boxes stay satisfied: not part of the merit
            }
            let i = i as usize;
            if ws.grho[i] > 0.0 {
                let viol = (ws.glo[i] - ws.g[i]).max(ws.g[i] - ws.ghi[i]).max(0.0);
                soft_change += ws.grho[i] * (ws.ipm.soft_slack(r) - viol);
            } else {
                let (a, b) = ws.ipm.multipliers(r);
                lam_hard = lam_hard.max(a).max(b);
            }
        }
        let qp_lin = dot(&ws.q, step);
        if !(pnorm.is_finite() && lam_hard.is_finite()) {
            return Some(SolveStatus::Failed);
        }
        // The penalty follows the current multipliers (not their running maximum): early
        // iterates with violated soft rows have multipliers at the soft weights, and a
        // penalty stuck there turns the merit into a pure feasibility measure that rejects
        // full steps near the solution (the Maratos effect).
        let nu_pen = 1.1 * lam_hard + 1e-3;
        let cur = pr.cur;
        let phi0 = cur.phi(nu_pen);
        let dphi = qp_lin + soft_change - nu_pen * cur.hard_l1;
        let obj = cur.cost + cur.penalty;
        let feasible = cur.max_hard <= st.tol_feas;
        let zscale = 1.0 + norm_inf(&ws.z);
        // Converged: feasible, and the QP model predicts no further objective decrease.
        let model_decrease = -(qp_lin + soft_change);
        if feasible
            && (pnorm <= st.tol_step * zscale || model_decrease <= st.tol_obj * (1.0 + obj.abs()))
        {
            // Take the last (tiny) step too when it does not worsen the merit: it carries
            // the QP's full accuracy at the cost of one evaluation.
            for ((zt, z), s) in ws.ztrial.iter_mut().zip(&ws.z).zip(&ws.ipm.w) {
                *zt = z + s;
            }
            let trial = merit(p, ws, true);
            if trial.phi(nu_pen) <= phi0 && trial.max_hard <= st.tol_feas {
                std::mem::swap(&mut ws.z, &mut ws.ztrial);
                pr.cur = trial;
            }
            return Some(SolveStatus::Converged);
        }
        // Backtracking, with one second-order correction when the full step is rejected:
        // the QP again with the constraints' constants taken at the trial point, which bends
        // the step back onto the curved constraints instead of shortening it.
        let mut alpha = 1.0;
        let mut accepted = false;
        pr.full_step = false;
        for ls in 0..st.max_line_search {
            if ls == 1 && st.second_order_correction {
                if let Some(trial) = second_order_correction(p, ws, ipm_st, &mut pr.qp_iters) {
                    if trial.phi(nu_pen) <= phi0 + st.armijo * dphi.min(0.0) {
                        std::mem::swap(&mut ws.z, &mut ws.ztrial);
                        pr.cur = trial;
                        accepted = true;
                        alpha = 1.0;
                        break;
                    }
                }
            }
            for ((zt, z), s) in ws.ztrial.iter_mut().zip(&ws.z).zip(&ws.ipm.w) {
                *zt = z + alpha * s;
            }
            let trial = merit(p, ws, true);
            let phi = trial.phi(nu_pen);
            // Near a solution, rounding can make the predicted decrease vanish or change
            // sign; a step that then restores feasibility without costing merit is taken.
            let restores = trial.hard_l1 <= 0.5 * cur.hard_l1 && phi <= phi0 + 1e-9 * phi0.abs();
            if phi.is_finite() && (phi <= phi0 + st.armijo * alpha * dphi.min(0.0) || restores) {
                std::mem::swap(&mut ws.z, &mut ws.ztrial);
                pr.cur = trial;
                accepted = true;
                pr.full_step = ls == 0 && pr.qp_converged;
                break;
            }
            alpha *= 0.5;
        }
        if accepted {
            // Raised after a shortened step (the model overshot: curvature it does not see,
            // e.g. of the dynamics weighted by their multipliers), lowered after a full one.
            let mut damping = if alpha >= 1.0 {
                pr.damping * 0.25
            } else {
                (pr.damping * 4.0).max(st.lm_min)
            }
            .min(st.lm_max);
            if damping < st.lm_min {
                damping = 0.0;
            }
            pr.damping = damping;
        }
        None
    }

    /// Ends the solve: a solve stopped early returns its inputs with the states they
    /// produce (see [`SqpSettings::rollout_on_stop`]); the iterate is copied into `traj`.
    /// Returns the final status and merit.
    fn finish<P: Ocp + ?Sized>(
        &mut self,
        p: &P,
        traj: &mut Trajectory,
        status: SolveStatus,
        cur: Merit,
    ) -> (SolveStatus, Merit) {
        let d = p.dims();
        let (n, nx, nu) = (d.n, d.nx, d.nu);
        let nz = nx + nu;
        let ws = &mut self.ws;
        let (mut status, mut cur) = (status, cur);
        if self.settings.rollout_on_stop
            && status != SolveStatus::Converged
            && status != SolveStatus::Failed
        {
            // Stopped early (iteration or time limit): the inputs are the plan, so return the
            // states they actually produce, simulated from x̄_0 — with their true violations —
            // rather than an iterate whose shooting nodes do not join up.
            rollout(p, ws, n, nx, nu);
            std::mem::swap(&mut ws.z, &mut ws.ztrial);
            // Each state is the dynamics of the one before (the problem is deterministic),
            // so the defects are zero without evaluating the dynamics again; a non-finite
            // rollout takes the full evaluation, which reports it.
            cur = if ws.z.iter().all(|v| v.is_finite()) {
                merit_in(p, ws, false, false)
            } else {
                merit(p, ws, false)
            };
            status = if cur.max_hard.max(box_violation(ws, nx)) <= self.settings.tol_feas_approx {
                SolveStatus::Approximate
            } else {
                SolveStatus::MaxIterations
            };
        }
        for k in 0..=n {
            traj.xk_mut(k).copy_from_slice(&ws.z[k * nz..k * nz + nx]);
            if k < n {
                traj.uk_mut(k)
                    .copy_from_slice(&ws.z[k * nz + nx..(k + 1) * nz]);
            }
        }
        (status, cur)
    }
}

/// What a solve carries from one iteration to the next.
struct Progress {
    /// Merit ingredients at the iterate.
    cur: Merit,
    /// Levenberg–Marquardt damping of the Gauss–Newton Hessian.
    damping: f64,
    /// Whether the curvature estimate is still in use.
    use_curvature: bool,
    /// SQP iterations so far.
    iters: usize,
    /// Interior-point iterations so far.
    qp_iters: usize,
    /// The last QP converged.
    qp_converged: bool,
    /// The last iteration's QP converged and the line search took its full step.
    full_step: bool,
}

impl SolveTimings {
    /// Adds iteration `i`'s (1-based: the count after it) stage times.
    fn record(&mut self, i: usize, t: &IterationTiming) {
        if let Some(slot) = i.checked_sub(1).and_then(|j| self.iterations.get_mut(j)) {
            slot.sensitivities_s += t.sensitivities_s;
            slot.qp_s += t.qp_s;
            slot.line_search_s += t.line_search_s;
        }
        self.total.sensitivities_s += t.sensitivities_s;
        self.total.qp_s += t.qp_s;
        self.total.line_search_s += t.line_search_s;
    }
}

/// Solves the QP again with the constraint constants of the rejected full step `p` (in
/// `ws.ipm.w`, saved to `ws.p0`): dynamics offsets `c(z+p) − J·p`, rows `g(z+p) − G·p`. On
/// success the corrected point is in `ws.ztrial` and its merit is returned; otherwise `p` is
/// restored in `ws.ipm.w`.
fn second_order_correction<P: Ocp + ?Sized>(
    p: &P,
    ws: &mut Workspace,
    ipm_st: IpmSettings,
    qp_iters: &mut usize,
) -> Option<Merit> {
    let d = p.dims();
    let (n, nx, nu) = (d.n, d.nx, d.nu);
    let nz = nx + nu;
    ws.p0.copy_from_slice(&ws.ipm.w);
    // Constants at the full step (the last trial evaluated was α = 1).
    for (zt, (z, s)) in ws.ztrial.iter_mut().zip(ws.z.iter().zip(&ws.p0)) {
        *zt = z + s;
    }
    let _ = merit(p, ws, true);
    for k in 0..n {
        let abk = &ws.ab[k * nx * nz..(k + 1) * nx * nz];
        for i in 0..nx {
            let jp = dot(&abk[i * nz..(i + 1) * nz], &ws.p0[k * nz..(k + 1) * nz])
                - ws.p0[(k + 1) * nz + i];
            ws.csoc[k * nx + i] = ws.dtrial[k * nx + i] - jp;
        }
    }
    let rows = &mut ws.ipm.rows;
    for r in 0..rows.len() {
        let i = rows.src[r];
        if i != u32::MAX {
            let (i, k) = (i as usize, rows.stage[r] as usize);
            let gp = dot(&ws.gmat[i * nz..(i + 1) * nz], &ws.p0[k * nz..(k + 1) * nz]);
            rows.g0[r] = ws.g[i] - gp;
        }
    }
    let qp = QpData {
        h: &ws.h,
        q: &ws.q,
        ab: &ws.ab,
        c: &ws.csoc,
    };
    let (qs, it) = ws.ipm.solve(&qp, ipm_st, false);
    *qp_iters += it;
    let ok = qs != QpStatus::Failed && ws.ipm.w.iter().all(|v| v.is_finite());
    if ok {
        for (zt, (z, s)) in ws.ztrial.iter_mut().zip(ws.z.iter().zip(&ws.ipm.w)) {
            *zt = z + s;
        }
        let m = merit(p, ws, true);
        ws.ipm.w.copy_from_slice(&ws.p0);
        Some(m)
    } else {
        ws.ipm.w.copy_from_slice(&ws.p0);
        None
    }
}

/// Damped BFGS update (Powell 1978) of each stage's curvature block `B_k`, the part of the
/// Lagrangian Hessian the Gauss–Newton term misses (dynamics and rows weighted by their
/// multipliers). Secant pair per stage: `s = z_k − z_k^old`,
/// `y = (J_k − J_k^old)ᵀ·multipliers^old`, so `B_k` learns `Σ μ·∇²c` along the steps taken.
/// The damping keeps every `B_k` positive semi-definite, so the QP stays convex.
fn update_curvature(ws: &mut Workspace, n: usize, nx: usize, nu: usize) {
    let nz = nx + nu;
    for k in 0..=n {
        let w = if k < n { nz } else { nx };
        let mut ss = 0.0;
        for j in 0..nz {
            let v = if j < w {
                ws.z[k * nz + j] - ws.z_old[k * nz + j]
            } else {
                0.0
            };
            ws.sv[j] = v;
            ss += v * v;
        }
        if ss < 1e-20 {
            continue;
        }
        ws.yv.fill(0.0);
        if k < n {
            for i in 0..nx {
                let pi = ws.pi_old[k * nx + i];
                if pi != 0.0 {
                    let (a, b) = (
                        &ws.ab[(k * nx + i) * nz..(k * nx + i + 1) * nz],
                        &ws.ab_old[(k * nx + i) * nz..(k * nx + i + 1) * nz],
                    );
                    for j in 0..nz {
                        ws.yv[j] += (a[j] - b[j]) * pi;
                    }
                }
            }
        }
        for i in ws.goff[k]..ws.goff[k + 1] {
            let lam = ws.lam_old[i];
            if lam != 0.0 {
                let (a, b) = (
                    &ws.gmat[i * nz..(i + 1) * nz],
                    &ws.gmat_old[i * nz..(i + 1) * nz],
                );
                for j in 0..nz {
                    ws.yv[j] += (a[j] - b[j]) * lam;
                }
            }
        }
        if !ws.yv.iter().all(|v| v.is_finite()) {
            continue;
        }
        let bk = &mut ws.bq[k * nz * nz..(k + 1) * nz * nz];
        let mut sbs = 0.0;
        for i in 0..nz {
            ws.bs[i] = dot(&bk[i * nz..(i + 1) * nz], &ws.sv);
            sbs += ws.sv[i] * ws.bs[i];
        }
        let mut sy = dot(&ws.sv, &ws.yv);
        if sbs > 1e-12 * ss {
            if sy < 0.2 * sbs {
                let th = 0.8 * sbs / (sbs - sy);
                for j in 0..nz {
                    ws.yv[j] = th * ws.yv[j] + (1.0 - th) * ws.bs[j];
                }
                sy = dot(&ws.sv, &ws.yv);
            }
            for i in 0..nz {
                for j in 0..nz {
                    bk[i * nz + j] += ws.yv[i] * ws.yv[j] / sy - ws.bs[i] * ws.bs[j] / sbs;
                }
            }
        } else if sy > 1e-8 * ss.sqrt() * norm_inf(&ws.yv) && sy > 0.0 {
            // First curvature seen along this stage: the rank-one secant matrix y yᵀ / sᵀy.
            for i in 0..nz {
                for j in 0..nz {
                    bk[i * nz + j] += ws.yv[i] * ws.yv[j] / sy;
                }
            }
        }
        if !bk.iter().all(|v| v.is_finite()) {
            bk.fill(0.0);
        }
    }
}

/// Reads row bounds and boxes once per solve and checks them.
fn fetch_bounds<P: Ocp + ?Sized>(p: &P, ws: &mut Workspace) -> Result<(), OptimError> {
    let d = p.dims();
    let (n, nx, nu) = (d.n, d.nx, d.nu);
    let nz = nx + nu;
    for k in 0..=n {
        let (a, b) = (ws.goff[k], ws.goff[k + 1]);
        p.row_bounds(
            k,
            RowBounds {
                lo: &mut ws.glo[a..b],
                hi: &mut ws.ghi[a..b],
                soft: &mut ws.grho[a..b],
            },
        );
        for i in a..b {
            check_pair("row bounds", k, i - a, ws.glo[i], ws.ghi[i])?;
            if !(ws.grho[i] >= 0.0 && ws.grho[i].is_finite()) {
                return Err(OptimError::NonFinite {
                    what: "soft weight",
                    stage: k,
                    index: i - a,
                });
            }
        }
        let (lo, hi) = (
            &mut ws.blo[k * nz..(k + 1) * nz],
            &mut ws.bhi[k * nz..(k + 1) * nz],
        );
        p.state_bounds(k, &mut lo[..nx], &mut hi[..nx]);
        if k < n {
            p.input_bounds(k, &mut lo[nx..], &mut hi[nx..]);
        } else {
            lo[nx..].fill(f64::NEG_INFINITY);
            hi[nx..].fill(f64::INFINITY);
        }
        for j in 0..nz {
            check_pair("box bounds", k, j, lo[j], hi[j])?;
        }
    }
    Ok(())
}

fn check_pair(
    what: &'static str,
    stage: usize,
    index: usize,
    lo: f64,
    hi: f64,
) -> Result<(), OptimError> {
    if lo.is_nan() || hi.is_nan() {
        return Err(OptimError::NonFinite { what, stage, index });
    }
    if lo > hi {
        return Err(OptimError::Bounds {
            what,
            stage,
            index,
            lo,
            hi,
        });
    }
    Ok(())
}

/// Evaluates every function and Jacobian at `z` and builds the QP data. Returns `false` on a
/// non-finite value.
fn linearize<P: Ocp + ?Sized>(p: &P, ws: &mut Workspace, reg: f64) -> bool {
    let d = p.dims();
    let (n, nx, nu) = (d.n, d.nx, d.nu);
    let nz = nx + nu;
    let mut ok = true;
    for k in 0..=n {
        let zk = &ws.z[k * nz..(k + 1) * nz];
        let x = &zk[..nx];
        let u = if k < n { &zk[nx..] } else { &ws.zero_u[..] };
        if k < n {
            let abk = &mut ws.ab[k * nx * nz..(k + 1) * nx * nz];
            p.dynamics(k, x, u, &mut ws.f, Some(abk));
            ok &= abk.iter().all(|v| v.is_finite());
            for i in 0..nx {
                ws.c[k * nx + i] = ws.f[i] - ws.z[(k + 1) * nz + i];
            }
            ok &= ws.f.iter().all(|v| v.is_finite());
        }
        let nr = d.nr[k];
        let (r, jr) = (&mut ws.r[..nr], &mut ws.jr[..nr * nz]);
        p.residuals(k, x, u, r, Some(jr));
        let hk = &mut ws.h[k * nz * nz..(k + 1) * nz * nz];
        let qk = &mut ws.q[k * nz..(k + 1) * nz];
        hk.fill(0.0);
        qk.fill(0.0);
        // H = JᵣᵀJᵣ + reg·I,  q = Jᵣᵀr
        matmul_tn_add(jr, jr, hk, nr, nz, nz);
        matvec_t_add(jr, r, qk, nr, nz);
        for i in 0..nz {
            hk[i * nz + i] += reg;
        }
        if k == n {
            for i in 0..nz {
                for j in 0..nz {
                    if i >= nx || j >= nx {
                        hk[i * nz + j] = if i == j { 1.0 } else { 0.0 };
                    }
                }
            }
            qk[nx..].fill(0.0);
        }
        ok &= hk.iter().chain(qk.iter()).all(|v| v.is_finite());
        let (a, b) = (ws.goff[k], ws.goff[k + 1]);
        let (g, gm) = (&mut ws.g[a..b], &mut ws.gmat[a * nz..b * nz]);
        p.constraints(k, x, u, g, Some(gm));
        if k == n {
            for row in gm.chunks_mut(nz) {
                row[nx..].fill(0.0);
            }
        }
        ok &= g.iter().chain(gm.iter()).all(|v| v.is_finite());
    }
    ok
}

/// Lists the linearised rows and the boxes in the interior-point workspace.
fn load_rows(ws: &mut Workspace, n: usize, nx: usize, nu: usize) {
    let nz = nx + nu;
    let rows = &mut ws.ipm.rows;
    rows.clear();
    for k in 0..=n {
        for i in ws.goff[k]..ws.goff[k + 1] {
            rows.push_dense(
                k,
                &ws.gmat[i * nz..(i + 1) * nz],
                ws.g[i],
                ws.glo[i],
                ws.ghi[i],
                ws.grho[i],
                i as u32,
            );
        }
        // x_0 is fixed and u_N does not exist: no boxes there.
        let (j0, j1) = (if k == 0 { nx } else { 0 }, if k == n { nx } else { nz });
        for j in j0..j1 {
            let b = k * nz + j;
            rows.push_box(k, j, ws.z[b], ws.blo[b], ws.bhi[b]);
        }
    }
}

/// Merit ingredients at `z` (or at `ztrial` when `trial`), without Jacobians.
fn merit<P: Ocp + ?Sized>(p: &P, ws: &mut Workspace, trial: bool) -> Merit {
    merit_in(p, ws, trial, true)
}

/// [`merit`], with the dynamics' defects taken as zero unless `dynamics` (for a point whose
/// states are a rollout of its inputs: the same figures, bit for bit, as evaluating them).
fn merit_in<P: Ocp + ?Sized>(p: &P, ws: &mut Workspace, trial: bool, dynamics: bool) -> Merit {
    let d = p.dims();
    let (n, nx, nu) = (d.n, d.nx, d.nu);
    let nz = nx + nu;
    let z = if trial { &ws.ztrial } else { &ws.z };
    let mut m = Merit::default();
    for k in 0..=n {
        let zk = &z[k * nz..(k + 1) * nz];
        let x = &zk[..nx];
        let u = if k < n { &zk[nx..] } else { &ws.zero_u[..] };
        if k < n && !dynamics {
            ws.dtrial[k * nx..(k + 1) * nx].fill(0.0);
        } else if k < n {
            p.dynamics(k, x, u, &mut ws.f, None);
            for i in 0..nx {
                let dv = ws.f[i] - z[(k + 1) * nz + i];
                ws.dtrial[k * nx + i] = dv;
                let e = dv.abs();
                m.hard_l1 += e;
                m.max_hard = m.max_hard.max(e);
            }
        }
        let r = &mut ws.r[..d.nr[k]];
        p.residuals(k, x, u, r, None);
        m.cost += 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        let (a, b) = (ws.goff[k], ws.goff[k + 1]);
        let g = &mut ws.g[a..b];
        p.constraints(k, x, u, g, None);
        for (j, &gv) in g.iter().enumerate() {
            let i = a + j;
            let viol = (ws.glo[i] - gv).max(gv - ws.ghi[i]).max(0.0);
            if ws.grho[i] > 0.0 {
                m.penalty += ws.grho[i] * viol;
                m.max_soft = m.max_soft.max(viol);
            } else {
                m.hard_l1 += viol;
                m.max_hard = m.max_hard.max(viol);
            }
        }
    }
    if !(m.cost.is_finite() && m.penalty.is_finite() && m.hard_l1.is_finite()) {
        m.cost = f64::INFINITY;
    }
    m
}

/// `ws.ztrial ← ` the states simulated from `x̄_0` with the inputs of `ws.z`.
fn rollout<P: Ocp + ?Sized>(p: &P, ws: &mut Workspace, n: usize, nx: usize, nu: usize) {
    let nz = nx + nu;
    ws.ztrial.copy_from_slice(&ws.z);
    for k in 0..n {
        let (cur, next) = ws.ztrial.split_at_mut((k + 1) * nz);
        let zk = &cur[k * nz..];
        p.dynamics(k, &zk[..nx], &zk[nx..nz], &mut next[..nx], None);
    }
}

fn box_violation(ws: &Workspace, nx: usize) -> f64 {
    box_violation_of(&ws.z, ws, nx)
}

fn box_violation_of(z: &[f64], ws: &Workspace, nx: usize) -> f64 {
    let mut v: f64 = 0.0;
    for (i, z) in z.iter().enumerate() {
        if i >= nx {
            v = v.max(ws.blo[i] - z).max(z - ws.bhi[i]);
        }
    }
    v.max(0.0)
}
