//! IPOPT as a reference solver for the identical NLP (cargo feature `ipopt`).
//!
//! [`solve`] hands IPOPT exactly the problem that [`crate::Ocp`] documents, with these
//! variables, stage by stage:
//!
//! ```text
//! z = [x_0 u_0 | x_1 u_1 | … | x_{N-1} u_{N-1} | x_N | s_1 … s_m]
//! ```
//!
//! where `s_1 … s_m ≥ 0` are one slack per soft row (weight `> 0`), in stage order and, within
//! a stage, in row order. The objective is `Σ ½‖r_k‖² + Σ ρ_j·s_j`; the constraints are
//!
//! * `x_0 − x̄_0 = 0` (`nx` equality rows, so that a box on `x_0` stays part of the problem),
//! * `f_k(x_k, u_k) − x_{k+1} = 0` for `k < N`,
//! * a hard row `lo ≤ g ≤ hi` as one two-sided row (left out if both bounds are infinite),
//! * a soft row as `g + s ≥ lo` (if `lo` is finite) and `g − s ≤ hi` (if `hi` is finite), so
//!   that at the optimum `s = max(lo − g, g − hi, 0)`, the violation the penalty pays for,
//! * state and input boxes as variable bounds, `s ≥ 0` likewise.
//!
//! The Jacobian is sparse, assembled from the dense stage blocks the [`Ocp`] returns (every
//! entry of a block is a structural non-zero); its structure is computed once per solve.
//!
//! This is a reference, not the production path: it allocates, and it does not exploit the
//! stage structure beyond sparsity.

use std::any::Any;
use std::cell::RefCell;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::{Mutex, PoisonError};
use std::time::Instant;

use ipopt::{BasicProblem, ConstrainedProblem, Index, IntermediateCallbackData, Ipopt, Number};

use crate::{evaluate, Ocp, OptimError, RowBounds, SolveReport, SolveStatus, Trajectory};

/// How IPOPT gets second derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum HessianMode {
    /// Limited-memory quasi-Newton (L-BFGS) approximation of the Lagrangian Hessian: the
    /// [`Ocp`] interface provides first derivatives only. Converges to the KKT point of the
    /// exact NLP.
    LimitedMemory,
    /// The Gauss–Newton matrix `Σ J_rᵀ J_r` of the least-squares cost, ignoring the curvature
    /// of the dynamics and rows. Same KKT point as the exact NLP (the Hessian only changes the
    /// steps); exact for linear-quadratic problems, usually much faster than L-BFGS when the
    /// constraints are mildly nonlinear.
    #[default]
    GaussNewton,
}

/// Settings of [`solve`]. Every field's default is in its doc.
#[derive(Debug, Clone, PartialEq)]
pub struct IpoptSettings {
    /// IPOPT's `tol` (scaled KKT error) and `constr_viol_tol` (absolute constraint violation).
    /// Default 1e-8.
    pub tol: f64,
    /// IPOPT's `max_iter`. Default 3000.
    pub max_iter: usize,
    /// IPOPT's `print_level`, 0 (silent) to 12. Default 0.
    pub print_level: i32,
    /// Second-derivative information. Default [`HessianMode::GaussNewton`]: on the IA
    /// formulation's scenes L-BFGS stalls next to the optimum and IPOPT ends in its restoration
    /// phase (`RestorationFailed` after 900–2100 iterations), where the Gauss–Newton matrix
    /// converges (`SolveSucceeded`) in 12–18 iterations to a slightly lower objective.
    pub hessian: HessianMode,
}

impl Default for IpoptSettings {
    fn default() -> Self {
        Self {
            tol: 1e-8,
            max_iter: 3000,
            print_level: 0,
            hessian: HessianMode::GaussNewton,
        }
    }
}

impl IpoptSettings {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), OptimError> {
        if !(self.tol > 0.0 && self.tol.is_finite()) {
            return Err(OptimError::Setting {
                field: "tol",
                value: self.tol,
                why: "must be positive and finite",
            });
        }
        if self.max_iter > i32::MAX as usize {
            return Err(OptimError::Setting {
                field: "max_iter",
                value: self.max_iter as f64,
                why: "must fit in a 32-bit signed integer",
            });
        }
        if !(0..=12).contains(&self.print_level) {
            return Err(OptimError::Setting {
                field: "print_level",
                value: f64::from(self.print_level),
                why: "must be in 0..=12",
            });
        }
        Ok(())
    }

    /// Largest hard violation at which a point that stopped early (iteration or time limit) is
    /// still reported as [`SolveStatus::Approximate`]: `max(100·tol, 1e-6)`.
    pub fn feasibility_tolerance(&self) -> f64 {
        (100.0 * self.tol).max(1e-6)
    }
}

/// Everything [`solve_detailed`] returns: the report plus what only IPOPT knows.
#[derive(Debug, Clone, PartialEq)]
pub struct IpoptOutcome {
    /// The same report [`solve`] returns (objective and violations from [`crate::evaluate`]).
    pub report: SolveReport,
    /// The slacks of the soft rows at the returned point, in stage order and, within a stage,
    /// in row order (one per row whose soft weight is `> 0`).
    pub slacks: Vec<f64>,
    /// The objective as IPOPT computed it, slacks included (equals `report.objective` at a
    /// solution, where every slack equals its row's violation).
    pub ipopt_objective: f64,
    /// IPOPT's own return status, e.g. `"SolveSucceeded"`.
    pub ipopt_status: String,
}

/// Solves the [`Ocp`] with IPOPT from the guess in `traj` and leaves the point IPOPT returns
/// there (the guess is kept if IPOPT returns non-finite values).
///
/// Solves run one at a time per process (the sparse linear solver behind Debian's IPOPT,
/// sequential MUMPS, keeps global state); concurrent calls wait for each other.
///
/// Bad input (dimensions, non-finite guess or data, inverted bounds, invalid settings) is an
/// `Err`; IPOPT failing to converge is a [`SolveStatus`] in the report. A panic inside the
/// problem's callbacks stops IPOPT and is then resumed in the caller's thread.
pub fn solve<P: Ocp + ?Sized>(
    p: &P,
    traj: &mut Trajectory,
    settings: &IpoptSettings,
) -> Result<SolveReport, OptimError> {
    solve_detailed(p, traj, settings).map(|o| o.report)
}

/// [`solve`], also returning the slacks, IPOPT's objective and IPOPT's status.
pub fn solve_detailed<P: Ocp + ?Sized>(
    p: &P,
    traj: &mut Trajectory,
    settings: &IpoptSettings,
) -> Result<IpoptOutcome, OptimError> {
    let start = Instant::now();
    settings.validate()?;
    let nlp = Nlp::new(p, traj, settings.hessian)?;
    let (n_primal, n_slack) = (nlp.n_primal, nlp.soft_weight.len());

    // Debian's IPOPT solves with sequential MUMPS, whose Fortran module state is global:
    // two solves at once in one process crash it. Serialise them.
    let _serial = SOLVE_LOCK.lock().unwrap_or_else(PoisonError::into_inner);
    let mut solver = Ipopt::new(nlp)
        .map_err(|e| OptimError::Reference(format!("cannot create problem: {e}")))?;
    let hessian = match settings.hessian {
        HessianMode::LimitedMemory => "limited-memory",
        HessianMode::GaussNewton => "exact",
    };
    set_option(&mut solver, "sb", "yes")?;
    set_option(&mut solver, "print_level", settings.print_level)?;
    set_option(&mut solver, "tol", settings.tol)?;
    set_option(&mut solver, "constr_viol_tol", settings.tol)?;
    // Checked by `validate` to fit.
    set_option(&mut solver, "max_iter", settings.max_iter as i32)?;
    set_option(&mut solver, "hessian_approximation", hessian)?;
    solver.set_intermediate_callback(Some(Nlp::<P>::intermediate));

    let result = solver.solve();
    let status = result.status;
    let ipopt_objective = result.objective_value;
    let z = result.solver_data.solution.primal_variables;
    let finite = z.len() == n_primal + n_slack && z.iter().all(|v| v.is_finite());
    let nlp = result.solver_data.problem;
    let slacks = if finite {
        nlp.unpack(z, traj);
        z[n_primal..].to_vec()
    } else {
        vec![f64::NAN; n_slack]
    };
    let iterations = nlp.iterations;
    let panic = nlp.panic.take();
    drop(solver);
    drop(_serial);
    if let Some(payload) = panic {
        resume_unwind(payload);
    }

    let ev = evaluate(p, traj);
    let feasible = ev.max_violation() <= settings.feasibility_tolerance();
    use ipopt::SolveStatus as S;
    let status_out = match status {
        S::SolveSucceeded => SolveStatus::Converged,
        S::SolvedToAcceptableLevel => SolveStatus::Approximate,
        // Only reported for square problems (as many equalities as free variables, no
        // inequalities): the feasible point is then the solution.
        S::FeasiblePointFound if feasible => SolveStatus::Converged,
        S::MaximumIterationsExceeded if feasible => SolveStatus::Approximate,
        S::MaximumIterationsExceeded => SolveStatus::MaxIterations,
        S::MaximumCpuTimeExceeded if feasible => SolveStatus::Approximate,
        S::MaximumCpuTimeExceeded => SolveStatus::MaxTime,
        _ => SolveStatus::Failed,
    };
    Ok(IpoptOutcome {
        report: SolveReport {
            status: status_out,
            iterations,
            qp_iterations: 0,
            objective: ev.objective(),
            max_violation: ev.max_violation(),
            max_soft_violation: ev.max_soft,
            solve_time_s: start.elapsed().as_secs_f64(),
            timings: Default::default(),
            full_step: false,
        },
        slacks,
        ipopt_objective,
        ipopt_status: format!("{status:?}"),
    })
}

/// Held for the whole of an IPOPT solve; see [`solve_detailed`].
static SOLVE_LOCK: Mutex<()> = Mutex::new(());

fn set_option<'a, P, O>(solver: &mut Ipopt<P>, name: &str, value: O) -> Result<(), OptimError>
where
    P: BasicProblem,
    O: Into<ipopt::IpoptOption<'a>>,
{
    match solver.set_option(name, value) {
        Some(_) => Ok(()),
        None => Err(OptimError::Reference(format!(
            "IPOPT rejected option {name}"
        ))),
    }
}

/// One emitted general row: stage row `j` as NLP row `row`, with an optional slack column and
/// its sign (`+1` for `g + s ≥ lo`, `−1` for `g − s ≤ hi`).
#[derive(Debug, Clone, Copy)]
struct GenRow {
    j: usize,
    row: usize,
    slack: Option<(usize, f64)>,
}

/// Evaluation buffers.
#[derive(Debug)]
struct Scratch {
    f: Vec<f64>,
    v: Vec<f64>,
    jac: Vec<f64>,
    zero_u: Vec<f64>,
}

/// The [`Ocp`] seen as a flat NLP.
struct Nlp<'a, P: ?Sized> {
    p: &'a P,
    n: usize,
    nx: usize,
    nu: usize,
    nr: Vec<usize>,
    ng: Vec<usize>,
    x0: Vec<f64>,
    hessian: HessianMode,
    /// Number of `x`/`u` variables, `N·(nx+nu) + nx`; slacks follow.
    n_primal: usize,
    z_lo: Vec<f64>,
    z_hi: Vec<f64>,
    z_init: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    soft_weight: Vec<f64>,
    /// First dynamics row of interval `k`.
    dyn_row: Vec<usize>,
    /// Emitted general rows per stage.
    gen_rows: Vec<Vec<GenRow>>,
    jac_rows: Vec<Index>,
    jac_cols: Vec<Index>,
    hess_rows: Vec<Index>,
    hess_cols: Vec<Index>,
    scratch: RefCell<Scratch>,
    iterations: usize,
    panic: RefCell<Option<Box<dyn Any + Send>>>,
}

fn check_finite(what: &'static str, stage: usize, v: &[f64]) -> Result<(), OptimError> {
    match v.iter().position(|a| !a.is_finite()) {
        Some(index) => Err(OptimError::NonFinite { what, stage, index }),
        None => Ok(()),
    }
}

fn check_bounds(
    what: &'static str,
    stage: usize,
    lo: &[f64],
    hi: &[f64],
) -> Result<(), OptimError> {
    for (index, (&l, &h)) in lo.iter().zip(hi).enumerate() {
        if l.is_nan() || h.is_nan() {
            return Err(OptimError::NonFinite { what, stage, index });
        }
        if l > h || l == f64::INFINITY || h == f64::NEG_INFINITY {
            return Err(OptimError::Bounds {
                what,
                stage,
                index,
                lo: l,
                hi: h,
            });
        }
    }
    Ok(())
}

fn to_index(v: usize) -> Result<Index, OptimError> {
    Index::try_from(v)
        .map_err(|_| OptimError::Reference(format!("problem too large for IPOPT ({v})")))
}

impl<'a, P: Ocp + ?Sized> Nlp<'a, P> {
    /// Checks the input and sets up bounds, the initial point and the sparsity structure.
    fn new(p: &'a P, traj: &Trajectory, hessian: HessianMode) -> Result<Self, OptimError> {
        let d = p.dims();
        d.validate()?;
        let (n, nx, nu, nz) = (d.n, d.nx, d.nu, d.nz());
        for (what, expected, got) in [
            ("x0", nx, p.x0().len()),
            ("trajectory nx", nx, traj.nx()),
            ("trajectory nu", nu, traj.nu()),
            ("trajectory x", (n + 1) * nx, traj.x.len()),
            ("trajectory u", n * nu, traj.u.len()),
        ] {
            if expected != got {
                return Err(OptimError::Dimension {
                    what,
                    expected,
                    got,
                });
            }
        }
        check_finite("x0", 0, p.x0())?;
        for k in 0..=n {
            check_finite("trajectory x", k, traj.xk(k))?;
            if k < n {
                check_finite("trajectory u", k, traj.uk(k))?;
            }
        }

        let n_primal = n * nz + nx;
        let off = |k: usize| k * nz;
        let mut z_lo = vec![f64::NEG_INFINITY; n_primal];
        let mut z_hi = vec![f64::INFINITY; n_primal];
        let mut z_init = vec![0.0; n_primal];
        for k in 0..=n {
            let o = off(k);
            p.state_bounds(k, &mut z_lo[o..o + nx], &mut z_hi[o..o + nx]);
            check_bounds("state bounds", k, &z_lo[o..o + nx], &z_hi[o..o + nx])?;
            z_init[o..o + nx].copy_from_slice(traj.xk(k));
            if k < n {
                let ou = o + nx;
                p.input_bounds(k, &mut z_lo[ou..ou + nu], &mut z_hi[ou..ou + nu]);
                check_bounds("input bounds", k, &z_lo[ou..ou + nu], &z_hi[ou..ou + nu])?;
                z_init[ou..ou + nu].copy_from_slice(traj.uk(k));
            }
        }

        let nr_max = d.nr.iter().copied().max().unwrap_or(0);
        let ng_max = d.ng.iter().copied().max().unwrap_or(0);
        let mut scratch = Scratch {
            f: vec![0.0; nx],
            v: vec![0.0; nr_max.max(ng_max).max(nx)],
            jac: vec![0.0; nr_max.max(ng_max).max(nx) * nz],
            zero_u: vec![0.0; nu],
        };

        // Rows: x_0 = x̄_0, then per stage the dynamics (k < N) and the general rows.
        let mut g_lo = vec![0.0; nx];
        let mut g_hi = vec![0.0; nx];
        let mut soft_weight = Vec::new();
        let mut slack_init = Vec::new();
        let mut dyn_row = Vec::with_capacity(n);
        let mut gen_rows = Vec::with_capacity(n + 1);
        for k in 0..=n {
            if k < n {
                dyn_row.push(g_lo.len());
                g_lo.extend(std::iter::repeat_n(0.0, nx));
                g_hi.extend(std::iter::repeat_n(0.0, nx));
            }
            let ng = d.ng[k];
            let (mut lo, mut hi, mut soft) = (vec![0.0; ng], vec![0.0; ng], vec![0.0; ng]);
            p.row_bounds(
                k,
                RowBounds {
                    lo: &mut lo,
                    hi: &mut hi,
                    soft: &mut soft,
                },
            );
            check_bounds("row bounds", k, &lo, &hi)?;
            check_finite("row soft weights", k, &soft)?;
            if let Some(j) = soft.iter().position(|&w| w < 0.0) {
                return Err(OptimError::Setting {
                    field: "row soft weight",
                    value: soft[j],
                    why: "must be >= 0 (0 = hard row)",
                });
            }
            // The current row values, for the slacks' starting point.
            let u = if k < n {
                traj.uk(k)
            } else {
                &scratch.zero_u[..]
            };
            let g = &mut scratch.v[..ng];
            p.constraints(k, traj.xk(k), u, g, None);
            let mut rows = Vec::new();
            for j in 0..ng {
                let (l, h) = (lo[j], hi[j]);
                if soft[j] > 0.0 {
                    let s = n_primal + soft_weight.len();
                    soft_weight.push(soft[j]);
                    let viol = (l - g[j]).max(g[j] - h).max(0.0);
                    slack_init.push(if viol.is_finite() { viol } else { 0.0 });
                    if l.is_finite() {
                        rows.push(GenRow {
                            j,
                            row: g_lo.len(),
                            slack: Some((s, 1.0)),
                        });
                        g_lo.push(l);
                        g_hi.push(f64::INFINITY);
                    }
                    if h.is_finite() {
                        rows.push(GenRow {
                            j,
                            row: g_lo.len(),
                            slack: Some((s, -1.0)),
                        });
                        g_lo.push(f64::NEG_INFINITY);
                        g_hi.push(h);
                    }
                } else if l.is_finite() || h.is_finite() {
                    rows.push(GenRow {
                        j,
                        row: g_lo.len(),
                        slack: None,
                    });
                    g_lo.push(l);
                    g_hi.push(h);
                }
            }
            gen_rows.push(rows);
        }
        z_lo.extend(std::iter::repeat_n(0.0, soft_weight.len()));
        z_hi.extend(std::iter::repeat_n(f64::INFINITY, soft_weight.len()));
        z_init.extend(slack_init);
        to_index(z_init.len())?;
        to_index(g_lo.len())?;

        // Jacobian structure, in exactly the order `constraint_jacobian_values` fills it.
        let mut jac_rows = Vec::new();
        let mut jac_cols = Vec::new();
        let mut push = |r: usize, c: usize| {
            jac_rows.push(r as Index);
            jac_cols.push(c as Index);
        };
        for i in 0..nx {
            push(i, i);
        }
        for k in 0..=n {
            let ncols = if k < n { nz } else { nx };
            if k < n {
                for i in 0..nx {
                    for c in 0..nz {
                        push(dyn_row[k] + i, off(k) + c);
                    }
                    push(dyn_row[k] + i, off(k + 1) + i);
                }
            }
            for r in &gen_rows[k] {
                for c in 0..ncols {
                    push(r.row, off(k) + c);
                }
                if let Some((s, _)) = r.slack {
                    push(r.row, s);
                }
            }
        }
        to_index(jac_rows.len())?;

        // Gauss–Newton Hessian structure: lower triangle of each stage's block.
        let (mut hess_rows, mut hess_cols) = (Vec::new(), Vec::new());
        if hessian == HessianMode::GaussNewton {
            for k in 0..=n {
                let ncols = if k < n { nz } else { nx };
                for a in 0..ncols {
                    for b in 0..=a {
                        hess_rows.push((off(k) + a) as Index);
                        hess_cols.push((off(k) + b) as Index);
                    }
                }
            }
            to_index(hess_rows.len())?;
        }

        Ok(Self {
            p,
            n,
            nx,
            nu,
            nr: d.nr.clone(),
            ng: d.ng.clone(),
            x0: p.x0().to_vec(),
            hessian,
            n_primal,
            z_lo,
            z_hi,
            z_init,
            g_lo,
            g_hi,
            soft_weight,
            dyn_row,
            gen_rows,
            jac_rows,
            jac_cols,
            hess_rows,
            hess_cols,
            scratch: RefCell::new(scratch),
            iterations: 0,
            panic: RefCell::new(None),
        })
    }

    fn nz(&self) -> usize {
        self.nx + self.nu
    }

    /// Columns of stage `k`'s Jacobians that are variables (`u` is absent at stage `N`).
    fn ncols(&self, k: usize) -> usize {
        if k < self.n {
            self.nz()
        } else {
            self.nx
        }
    }

    /// `x_k` and `u_k` (zeros at `k = N`) inside the flat variable vector.
    fn stage<'z>(&self, z: &'z [f64], zero_u: &'z [f64], k: usize) -> (&'z [f64], &'z [f64]) {
        let o = k * self.nz();
        let x = &z[o..o + self.nx];
        let u = if k < self.n {
            &z[o + self.nx..o + self.nz()]
        } else {
            zero_u
        };
        (x, u)
    }

    /// Copies the `x`/`u` part of `z` into `traj`.
    fn unpack(&self, z: &[f64], traj: &mut Trajectory) {
        for k in 0..=self.n {
            let o = k * self.nz();
            traj.xk_mut(k).copy_from_slice(&z[o..o + self.nx]);
            if k < self.n {
                traj.uk_mut(k)
                    .copy_from_slice(&z[o + self.nx..o + self.nz()]);
            }
        }
    }

    /// Runs a callback body, turning a panic into `false` (IPOPT's "evaluation failed") and
    /// keeping the payload to resume after IPOPT has returned. After a panic every callback
    /// fails, and the intermediate callback stops IPOPT.
    fn guard(&self, body: impl FnOnce(&mut Scratch) -> bool) -> bool {
        if self.panic.borrow().is_some() {
            return false;
        }
        match catch_unwind(AssertUnwindSafe(|| body(&mut self.scratch.borrow_mut()))) {
            Ok(ok) => ok,
            Err(payload) => {
                *self.panic.borrow_mut() = Some(payload);
                false
            }
        }
    }

    fn intermediate(nlp: &mut Self, data: IntermediateCallbackData) -> bool {
        nlp.iterations = usize::try_from(data.iter_count).unwrap_or(0);
        nlp.panic.borrow().is_none()
    }
}

impl<P: Ocp + ?Sized> BasicProblem for Nlp<'_, P> {
    fn num_variables(&self) -> usize {
        self.z_init.len()
    }

    fn bounds(&self, x_l: &mut [Number], x_u: &mut [Number]) -> bool {
        x_l.copy_from_slice(&self.z_lo);
        x_u.copy_from_slice(&self.z_hi);
        true
    }

    fn initial_point(&self, x: &mut [Number]) -> bool {
        x.copy_from_slice(&self.z_init);
        true
    }

    fn objective(&self, z: &[Number], _new_x: bool, obj: &mut Number) -> bool {
        self.guard(|s| {
            let mut total = 0.0;
            for k in 0..=self.n {
                let (x, u) = self.stage(z, &s.zero_u, k);
                let r = &mut s.v[..self.nr[k]];
                self.p.residuals(k, x, u, r, None);
                total += 0.5 * r.iter().map(|v| v * v).sum::<f64>();
            }
            let slacks = &z[self.n_primal..];
            total += self
                .soft_weight
                .iter()
                .zip(slacks)
                .map(|(w, s)| w * s)
                .sum::<f64>();
            *obj = total;
            total.is_finite()
        })
    }

    fn objective_grad(&self, z: &[Number], _new_x: bool, grad: &mut [Number]) -> bool {
        self.guard(|s| {
            let nz = self.nz();
            grad.fill(0.0);
            for k in 0..=self.n {
                let (x, u) = self.stage(z, &s.zero_u, k);
                let nr = self.nr[k];
                let (r, jac) = (&mut s.v[..nr], &mut s.jac[..nr * nz]);
                self.p.residuals(k, x, u, r, Some(jac));
                let g = &mut grad[k * nz..k * nz + self.ncols(k)];
                for (i, ri) in r.iter().enumerate() {
                    for (gc, jc) in g.iter_mut().zip(&jac[i * nz..]) {
                        *gc += ri * jc;
                    }
                }
            }
            grad[self.n_primal..].copy_from_slice(&self.soft_weight);
            grad.iter().all(|v| v.is_finite())
        })
    }
}

impl<P: Ocp + ?Sized> ConstrainedProblem for Nlp<'_, P> {
    fn num_constraints(&self) -> usize {
        self.g_lo.len()
    }

    fn num_constraint_jacobian_non_zeros(&self) -> usize {
        self.jac_rows.len()
    }

    fn constraint_bounds(&self, g_l: &mut [Number], g_u: &mut [Number]) -> bool {
        g_l.copy_from_slice(&self.g_lo);
        g_u.copy_from_slice(&self.g_hi);
        true
    }

    fn constraint(&self, z: &[Number], _new_x: bool, out: &mut [Number]) -> bool {
        self.guard(|s| {
            let nx = self.nx;
            for i in 0..nx {
                out[i] = z[i] - self.x0[i];
            }
            for k in 0..=self.n {
                let (x, u) = self.stage(z, &s.zero_u, k);
                if k < self.n {
                    self.p.dynamics(k, x, u, &mut s.f, None);
                    let next = &z[(k + 1) * self.nz()..(k + 1) * self.nz() + nx];
                    let r0 = self.dyn_row[k];
                    for i in 0..nx {
                        out[r0 + i] = s.f[i] - next[i];
                    }
                }
                let g = &mut s.v[..self.ng[k]];
                self.p.constraints(k, x, u, g, None);
                for r in &self.gen_rows[k] {
                    out[r.row] = g[r.j] + r.slack.map_or(0.0, |(c, sign)| sign * z[c]);
                }
            }
            out.iter().all(|v| v.is_finite())
        })
    }

    fn constraint_jacobian_indices(&self, rows: &mut [Index], cols: &mut [Index]) -> bool {
        rows.copy_from_slice(&self.jac_rows);
        cols.copy_from_slice(&self.jac_cols);
        true
    }

    fn constraint_jacobian_values(&self, z: &[Number], _new_x: bool, vals: &mut [Number]) -> bool {
        self.guard(|s| {
            let (nx, nz) = (self.nx, self.nz());
            let mut at = 0;
            let mut put = |v: f64| {
                vals[at] = v;
                at += 1;
            };
            for _ in 0..nx {
                put(1.0);
            }
            for k in 0..=self.n {
                let (x, u) = self.stage(z, &s.zero_u, k);
                if k < self.n {
                    let jac = &mut s.jac[..nx * nz];
                    self.p.dynamics(k, x, u, &mut s.f, Some(jac));
                    for i in 0..nx {
                        for c in 0..nz {
                            put(jac[i * nz + c]);
                        }
                        put(-1.0);
                    }
                }
                let ng = self.ng[k];
                let (g, jac) = (&mut s.v[..ng], &mut s.jac[..ng * nz]);
                self.p.constraints(k, x, u, g, Some(jac));
                let ncols = self.ncols(k);
                for r in &self.gen_rows[k] {
                    for c in 0..ncols {
                        put(jac[r.j * nz + c]);
                    }
                    if let Some((_, sign)) = r.slack {
                        put(sign);
                    }
                }
            }
            debug_assert_eq!(at, vals.len());
            vals.iter().all(|v| v.is_finite())
        })
    }

    fn num_hessian_non_zeros(&self) -> usize {
        self.hess_rows.len()
    }

    fn hessian_indices(&self, rows: &mut [Index], cols: &mut [Index]) -> bool {
        if self.hessian != HessianMode::GaussNewton {
            return false;
        }
        rows.copy_from_slice(&self.hess_rows);
        cols.copy_from_slice(&self.hess_cols);
        true
    }

    fn hessian_values(
        &self,
        z: &[Number],
        _new_x: bool,
        obj_factor: Number,
        _lambda: &[Number],
        vals: &mut [Number],
    ) -> bool {
        if self.hessian != HessianMode::GaussNewton {
            return false;
        }
        self.guard(|s| {
            let nz = self.nz();
            let mut at = 0;
            for k in 0..=self.n {
                let (x, u) = self.stage(z, &s.zero_u, k);
                let nr = self.nr[k];
                let (r, jac) = (&mut s.v[..nr], &mut s.jac[..nr * nz]);
                self.p.residuals(k, x, u, r, Some(jac));
                for a in 0..self.ncols(k) {
                    for b in 0..=a {
                        let jtj: f64 = (0..nr).map(|i| jac[i * nz + a] * jac[i * nz + b]).sum();
                        vals[at] = obj_factor * jtj;
                        at += 1;
                    }
                }
            }
            vals.iter().all(|v| v.is_finite())
        })
    }
}
