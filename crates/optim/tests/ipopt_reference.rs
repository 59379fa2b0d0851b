//! IPOPT reference solver on problems whose answers are known independently.
#![cfg(feature = "ipopt")]

use iaplan_optim::ipopt::{self, HessianMode, IpoptSettings};
use iaplan_optim::{evaluate, Ocp, OcpDims, OptimError, RowBounds, SolveStatus, Trajectory};
use nalgebra::{DMatrix, DVector};

/// Agreement with the independently computed answers (IPOPT runs with `tol = 1e-8`).
const TOL_SOLUTION: f64 = 1e-6;
/// Largest hard violation accepted at a converged point.
const TOL_FEAS: f64 = 1e-7;

/// Double integrator `p⁺ = p + dt·v + ½dt²·u`, `v⁺ = v + dt·u`, driven from rest at 0 towards
/// `p_ref` with quadratic residuals; optional symmetric input bound.
struct DoubleIntegrator {
    dims: OcpDims,
    x0: [f64; 2],
    dt: f64,
    p_ref: f64,
    w_p: f64,
    w_v: f64,
    w_u: f64,
    w_n: f64,
    u_max: f64,
}

impl DoubleIntegrator {
    fn new(n: usize, u_max: f64) -> Self {
        let mut nr = vec![3; n + 1];
        nr[n] = 2;
        Self {
            dims: OcpDims {
                n,
                nx: 2,
                nu: 1,
                nr,
                ng: vec![0; n + 1],
            },
            x0: [0.0, 0.0],
            dt: 0.1,
            p_ref: 1.0,
            w_p: 1.0,
            w_v: 0.5,
            w_u: 0.3,
            w_n: 10.0,
            u_max,
        }
    }

    fn a(&self) -> [[f64; 2]; 2] {
        [[1.0, self.dt], [0.0, 1.0]]
    }

    fn b(&self) -> [f64; 2] {
        [0.5 * self.dt * self.dt, self.dt]
    }
}

impl Ocp for DoubleIntegrator {
    fn dims(&self) -> &OcpDims {
        &self.dims
    }

    fn x0(&self) -> &[f64] {
        &self.x0
    }

    fn dynamics(&self, _k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
        let (a, b) = (self.a(), self.b());
        for i in 0..2 {
            f[i] = a[i][0] * x[0] + a[i][1] * x[1] + b[i] * u[0];
        }
        if let Some(j) = jac {
            j.copy_from_slice(&[a[0][0], a[0][1], b[0], a[1][0], a[1][1], b[1]]);
        }
    }

    fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        if k < self.dims.n {
            r[0] = self.w_p * (x[0] - self.p_ref);
            r[1] = self.w_v * x[1];
            r[2] = self.w_u * u[0];
            if let Some(j) = jac {
                j.fill(0.0);
                j[0] = self.w_p;
                j[3 + 1] = self.w_v;
                j[6 + 2] = self.w_u;
            }
        } else {
            r[0] = self.w_n * (x[0] - self.p_ref);
            r[1] = self.w_n * x[1];
            if let Some(j) = jac {
                j.fill(0.0);
                j[0] = self.w_n;
                j[3 + 1] = self.w_n;
            }
        }
    }

    fn constraints(&self, _: usize, _: &[f64], _: &[f64], _: &mut [f64], _: Option<&mut [f64]>) {}

    fn row_bounds(&self, _: usize, _: RowBounds<'_>) {}

    fn input_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.fill(-self.u_max);
        hi.fill(self.u_max);
    }
}

/// The double integrator's QP written out densely, in its own variable order
/// `w = [x_0 … x_N, u_0 … u_{N-1}]`, and solved through its KKT system with `u_i` fixed at
/// `±u_max` for the inputs in the active set; a primal active-set loop finds that set.
/// Returns `(x, u)`.
fn dense_reference(p: &DoubleIntegrator) -> (Vec<f64>, Vec<f64>) {
    let n = p.dims.n;
    let nw = 2 * (n + 1) + n;
    let xi = |k: usize, i: usize| 2 * k + i;
    let ui = |k: usize| 2 * (n + 1) + k;

    // Least squares ½‖C w − d‖².
    let mut c = DMatrix::<f64>::zeros(3 * n + 2, nw);
    let mut d = DVector::<f64>::zeros(3 * n + 2);
    for k in 0..n {
        c[(3 * k, xi(k, 0))] = p.w_p;
        d[3 * k] = p.w_p * p.p_ref;
        c[(3 * k + 1, xi(k, 1))] = p.w_v;
        c[(3 * k + 2, ui(k))] = p.w_u;
    }
    c[(3 * n, xi(n, 0))] = p.w_n;
    d[3 * n] = p.w_n * p.p_ref;
    c[(3 * n + 1, xi(n, 1))] = p.w_n;

    // Equalities: initial state and dynamics.
    let (a, b) = (p.a(), p.b());
    let mut eq: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    for i in 0..2 {
        eq.push((vec![(xi(0, i), 1.0)], p.x0[i]));
    }
    for k in 0..n {
        for i in 0..2 {
            eq.push((
                vec![
                    (xi(k, 0), a[i][0]),
                    (xi(k, 1), a[i][1]),
                    (ui(k), b[i]),
                    (xi(k + 1, i), -1.0),
                ],
                0.0,
            ));
        }
    }

    let h = c.transpose() * &c;
    let rhs_w = c.transpose() * &d;
    // active[k] = Some(+1.0) for u_k = u_max, Some(-1.0) for u_k = -u_max.
    let mut active: Vec<Option<f64>> = vec![None; n];
    for _ in 0..10 * n + 10 {
        let fixed: Vec<(usize, f64)> = active
            .iter()
            .enumerate()
            .filter_map(|(k, s)| s.map(|s| (k, s)))
            .collect();
        let m = eq.len() + fixed.len();
        let mut kkt = DMatrix::<f64>::zeros(nw + m, nw + m);
        let mut rhs = DVector::<f64>::zeros(nw + m);
        kkt.view_mut((0, 0), (nw, nw)).copy_from(&h);
        rhs.rows_mut(0, nw).copy_from(&rhs_w);
        for (r, (terms, e)) in eq.iter().enumerate() {
            for &(col, v) in terms {
                kkt[(nw + r, col)] = v;
                kkt[(col, nw + r)] = v;
            }
            rhs[nw + r] = *e;
        }
        for (r, &(k, s)) in fixed.iter().enumerate() {
            let row = nw + eq.len() + r;
            kkt[(row, ui(k))] = 1.0;
            kkt[(ui(k), row)] = 1.0;
            rhs[row] = s * p.u_max;
        }
        let sol = kkt.lu().solve(&rhs).expect("KKT matrix is regular");
        // Multiplier sign check: ∇f + λ·e_u = 0 needs λ ≥ 0 at an upper, ≤ 0 at a lower bound.
        let wrong = fixed
            .iter()
            .enumerate()
            .map(|(r, &(k, s))| (k, s * sol[nw + eq.len() + r]))
            .filter(|&(_, signed)| signed < -1e-12)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((k, _)) = wrong {
            active[k] = None;
            continue;
        }
        let violated = (0..n)
            .filter(|&k| active[k].is_none())
            .map(|k| (k, sol[ui(k)].abs() - p.u_max))
            .filter(|&(_, v)| v > 1e-12)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match violated {
            Some((k, _)) => active[k] = Some(sol[ui(k)].signum()),
            None => {
                let x = (0..2 * (n + 1)).map(|i| sol[i]).collect();
                let u = (0..n).map(|k| sol[ui(k)]).collect();
                return (x, u);
            }
        }
    }
    panic!("active-set loop did not terminate");
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn settings(hessian: HessianMode) -> IpoptSettings {
    IpoptSettings {
        hessian,
        ..IpoptSettings::default()
    }
}

#[test]
fn unconstrained_lq_matches_dense_kkt() {
    let p = DoubleIntegrator::new(20, f64::INFINITY);
    let (x_ref, u_ref) = dense_reference(&p);
    for mode in [HessianMode::LimitedMemory, HessianMode::GaussNewton] {
        let mut traj = Trajectory::zeros(&p.dims);
        let report = ipopt::solve(&p, &mut traj, &settings(mode)).unwrap();
        assert_eq!(
            report.status,
            SolveStatus::Converged,
            "{mode:?}: {report:?}"
        );
        assert!(report.max_violation < TOL_FEAS, "{mode:?}: {report:?}");
        assert_eq!(report.qp_iterations, 0);
        assert!(report.iterations > 0);
        let ex = max_abs_diff(&traj.x, &x_ref);
        let eu = max_abs_diff(&traj.u, &u_ref);
        assert!(
            ex < TOL_SOLUTION && eu < TOL_SOLUTION,
            "{mode:?}: x {ex:e}, u {eu:e}"
        );
        let mut reference = Trajectory::zeros(&p.dims);
        reference.x.copy_from_slice(&x_ref);
        reference.u.copy_from_slice(&u_ref);
        let obj_ref = evaluate(&p, &reference).objective();
        assert!((report.objective - obj_ref).abs() < 1e-9 * obj_ref.max(1.0));
    }
}

#[test]
fn active_input_bound_matches_active_set_solution() {
    let free = DoubleIntegrator::new(20, f64::INFINITY);
    let (_, u_free) = dense_reference(&free);
    let u_peak = u_free.iter().map(|u| u.abs()).fold(0.0, f64::max);
    // Half the unconstrained peak, so the bound is certainly active somewhere.
    let p = DoubleIntegrator::new(20, 0.5 * u_peak);
    let (x_ref, u_ref) = dense_reference(&p);
    let n_active = u_ref.iter().filter(|u| u.abs() > p.u_max - 1e-9).count();
    assert!(n_active >= 2, "test problem has {n_active} active bounds");

    for mode in [HessianMode::LimitedMemory, HessianMode::GaussNewton] {
        let mut traj = Trajectory::zeros(&p.dims);
        let report = ipopt::solve(&p, &mut traj, &settings(mode)).unwrap();
        assert_eq!(
            report.status,
            SolveStatus::Converged,
            "{mode:?}: {report:?}"
        );
        assert!(report.max_violation < TOL_FEAS, "{mode:?}: {report:?}");
        let ex = max_abs_diff(&traj.x, &x_ref);
        let eu = max_abs_diff(&traj.u, &u_ref);
        assert!(
            ex < TOL_SOLUTION && eu < TOL_SOLUTION,
            "{mode:?}: x {ex:e}, u {eu:e}"
        );
        // IPOPT honours the original bounds exactly.
        assert!(traj.u.iter().all(|u| u.abs() <= p.u_max));
    }
}

/// `x⁺ = x + dt·tanh(u)`, `|u| ≤ 1`, cost `½·w·u²`, and two soft rows: `u ≤ 2` at every
/// interval (always met) and `4 ≤ x_N² ≤ 9` at the end, which cannot be met since
/// `|x_N| ≤ N·dt·tanh(1) = tanh(1)`. With `2·ρ·dt·x_N·sech²(1) > w` every input goes to its
/// bound, so the answer is `u = 1`, `x_N = tanh 1`, slack `4 − tanh² 1`.
struct SoftReach {
    dims: OcpDims,
    dt: f64,
    w: f64,
    rho: f64,
}

impl SoftReach {
    fn new(n: usize) -> Self {
        let mut nr = vec![1; n + 1];
        nr[n] = 0;
        Self {
            dims: OcpDims {
                n,
                nx: 1,
                nu: 1,
                nr,
                ng: vec![1; n + 1],
            },
            dt: 1.0 / n as f64,
            w: 0.1,
            rho: 10.0,
        }
    }
}

impl Ocp for SoftReach {
    fn dims(&self) -> &OcpDims {
        &self.dims
    }

    fn x0(&self) -> &[f64] {
        &[0.0]
    }

    fn dynamics(&self, _k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
        f[0] = x[0] + self.dt * u[0].tanh();
        if let Some(j) = jac {
            let t = u[0].tanh();
            j[0] = 1.0;
            j[1] = self.dt * (1.0 - t * t);
        }
    }

    fn residuals(&self, k: usize, _x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        if k < self.dims.n {
            r[0] = self.w.sqrt() * u[0];
            if let Some(j) = jac {
                j[0] = 0.0;
                j[1] = self.w.sqrt();
            }
        }
    }

    fn constraints(&self, k: usize, x: &[f64], u: &[f64], g: &mut [f64], jac: Option<&mut [f64]>) {
        if k < self.dims.n {
            g[0] = u[0];
            if let Some(j) = jac {
                j[0] = 0.0;
                j[1] = 1.0;
            }
        } else {
            g[0] = x[0] * x[0];
            if let Some(j) = jac {
                j[0] = 2.0 * x[0];
                j[1] = 0.0;
            }
        }
    }

    fn row_bounds(&self, k: usize, b: RowBounds<'_>) {
        if k < self.dims.n {
            b.lo[0] = f64::NEG_INFINITY;
            b.hi[0] = 2.0;
            b.soft[0] = 1.0;
        } else {
            b.lo[0] = 4.0;
            b.hi[0] = 9.0;
            b.soft[0] = self.rho;
        }
    }

    fn input_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.fill(-1.0);
        hi.fill(1.0);
    }
}

/// A consistent guess with `u = 0.5` (on the `x_N > 0` side of the symmetric problem).
fn soft_reach_guess(p: &SoftReach) -> Trajectory {
    let mut traj = Trajectory::zeros(&p.dims);
    for k in 0..p.dims.n {
        traj.uk_mut(k)[0] = 0.5;
        let next = traj.xk(k)[0] + p.dt * 0.5f64.tanh();
        traj.xk_mut(k + 1)[0] = next;
    }
    traj
}

#[test]
fn unmeetable_soft_row_pays_its_violation() {
    let p = SoftReach::new(10);
    let n = p.dims.n;
    let x_n = 1.0f64.tanh();
    let viol = 4.0 - x_n * x_n;
    let objective = 0.5 * p.w * n as f64 + p.rho * viol;

    for mode in [HessianMode::LimitedMemory, HessianMode::GaussNewton] {
        let mut traj = soft_reach_guess(&p);
        let out = ipopt::solve_detailed(&p, &mut traj, &settings(mode)).unwrap();
        let r = out.report;
        assert_eq!(r.status, SolveStatus::Converged, "{mode:?}: {out:?}");
        assert!(r.max_violation < TOL_FEAS, "{mode:?}: {r:?}");
        assert!(
            max_abs_diff(&traj.u, &vec![1.0; n]) < TOL_SOLUTION,
            "{mode:?}: {:?}",
            traj.u
        );
        assert!((traj.xk(n)[0] - x_n).abs() < TOL_SOLUTION);

        // One slack per soft row: the N always-met ones are zero, the last is the violation.
        assert_eq!(out.slacks.len(), n + 1);
        assert!(out.slacks[..n].iter().all(|s| s.abs() < TOL_SOLUTION));
        assert!(
            (out.slacks[n] - viol).abs() < TOL_SOLUTION,
            "{:?}",
            out.slacks
        );

        // The penalty is reported, through `evaluate`, and agrees with IPOPT's objective.
        assert!((r.max_soft_violation - viol).abs() < TOL_SOLUTION);
        assert!(
            (r.objective - objective).abs() < 1e-5,
            "{} vs {objective}",
            r.objective
        );
        assert!((out.ipopt_objective - r.objective).abs() < 1e-5);
        let ev = evaluate(&p, &traj);
        assert!((ev.penalty - p.rho * viol).abs() < 1e-5);
    }
}

#[test]
fn iteration_limit_is_a_status_not_an_error() {
    let p = SoftReach::new(10);
    let mut traj = soft_reach_guess(&p);
    let s = IpoptSettings {
        max_iter: 1,
        ..IpoptSettings::default()
    };
    let r = ipopt::solve(&p, &mut traj, &s).unwrap();
    assert!(
        matches!(
            r.status,
            SolveStatus::MaxIterations | SolveStatus::Approximate
        ),
        "{r:?}"
    );
    assert!(r.iterations <= 1);
    assert!(traj.x.iter().chain(&traj.u).all(|v| v.is_finite()));
}

#[test]
fn malformed_input_is_an_error() {
    let p = DoubleIntegrator::new(5, 1.0);
    let s = IpoptSettings::default();

    let mut wrong_n = Trajectory::zeros(&DoubleIntegrator::new(4, 1.0).dims);
    assert!(matches!(
        ipopt::solve(&p, &mut wrong_n, &s),
        Err(OptimError::Dimension { .. })
    ));

    let mut short = Trajectory::zeros(&p.dims);
    short.u.pop();
    assert!(matches!(
        ipopt::solve(&p, &mut short, &s),
        Err(OptimError::Dimension { .. })
    ));

    let mut nan = Trajectory::zeros(&p.dims);
    nan.xk_mut(3)[1] = f64::NAN;
    assert_eq!(
        ipopt::solve(&p, &mut nan, &s),
        Err(OptimError::NonFinite {
            what: "trajectory x",
            stage: 3,
            index: 1
        })
    );

    let mut traj = Trajectory::zeros(&p.dims);
    let inverted = DoubleIntegrator::new(5, -1.0);
    assert!(matches!(
        ipopt::solve(&inverted, &mut traj, &s),
        Err(OptimError::Bounds { .. })
    ));

    for bad in [
        IpoptSettings {
            tol: 0.0,
            ..IpoptSettings::default()
        },
        IpoptSettings {
            print_level: 13,
            ..IpoptSettings::default()
        },
    ] {
        assert!(matches!(
            ipopt::solve(&p, &mut traj, &bad),
            Err(OptimError::Setting { .. })
        ));
    }
    // Nothing was touched.
    assert_eq!(traj, Trajectory::zeros(&p.dims));
}

/// A problem whose cost panics once IPOPT moves `u_0` away from the guess.
struct Panicky(DoubleIntegrator);

impl Ocp for Panicky {
    fn dims(&self) -> &OcpDims {
        self.0.dims()
    }
    fn x0(&self) -> &[f64] {
        self.0.x0()
    }
    fn dynamics(&self, k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
        self.0.dynamics(k, x, u, f, jac)
    }
    fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        if k == 0 && u[0] != 0.0 {
            panic!("residual model failed");
        }
        self.0.residuals(k, x, u, r, jac)
    }
    fn constraints(&self, k: usize, x: &[f64], u: &[f64], g: &mut [f64], j: Option<&mut [f64]>) {
        self.0.constraints(k, x, u, g, j)
    }
    fn row_bounds(&self, k: usize, b: RowBounds<'_>) {
        self.0.row_bounds(k, b)
    }
}

#[test]
#[should_panic(expected = "residual model failed")]
fn panic_in_the_problem_reaches_the_caller() {
    let p = Panicky(DoubleIntegrator::new(5, f64::INFINITY));
    let mut traj = Trajectory::zeros(&p.0.dims);
    let _ = ipopt::solve(&p, &mut traj, &IpoptSettings::default());
}

#[test]
fn concurrent_solves_do_not_interfere() {
    let p = DoubleIntegrator::new(20, f64::INFINITY);
    let (x_ref, u_ref) = dense_reference(&p);
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4)
            .map(|_| {
                scope.spawn(|| {
                    for _ in 0..3 {
                        let mut traj = Trajectory::zeros(&p.dims);
                        let r = ipopt::solve(&p, &mut traj, &IpoptSettings::default()).unwrap();
                        assert_eq!(r.status, SolveStatus::Converged);
                        assert!(max_abs_diff(&traj.x, &x_ref) < TOL_SOLUTION);
                        assert!(max_abs_diff(&traj.u, &u_ref) < TOL_SOLUTION);
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().unwrap();
        }
    });
}
