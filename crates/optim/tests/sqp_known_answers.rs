//! The SQP / Riccati-IPM solver against answers computed independently: a second QP solver
//! (Clarabel) on the dense formulation, analytic solutions, perturbation checks.

mod common;

use common::{dense_reference, max_abs_diff, LinearOcp, Rng};
use iaplan_optim::{
    evaluate, Ocp, OcpDims, RowBounds, SolveStatus, SqpSettings, SqpSolver, Trajectory,
};

fn solve(p: &LinearOcp) -> (Trajectory, iaplan_optim::SolveReport) {
    let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
    let mut t = Trajectory::zeros(p.dims());
    let r = s.solve(p, &mut t).unwrap();
    (t, r)
}

#[test]
fn unconstrained_lq_matches_dense_kkt() {
    let p = LinearOcp::double_integrator(20, 3.0);
    let (t, r) = solve(&p);
    assert_eq!(r.status, SolveStatus::Converged);
    let (x, u) = dense_reference(&p, &[]);
    // The problem is flat along some directions: compare points loosely and objectives tightly.
    assert!(
        max_abs_diff(&t.x, &x) < 1e-6,
        "x differs by {}",
        max_abs_diff(&t.x, &x)
    );
    assert!(
        max_abs_diff(&t.u, &u) < 1e-6,
        "u differs by {}",
        max_abs_diff(&t.u, &u)
    );
    let mut reference = t.clone();
    reference.x = x;
    reference.u = u;
    let obj_ref = evaluate(&p, &reference).objective();
    assert!(
        r.objective <= obj_ref * (1.0 + 1e-12),
        "{} vs {}",
        r.objective,
        obj_ref
    );
    // A linear-quadratic problem is solved in one SQP step.
    assert!(r.iterations <= 2, "took {} iterations", r.iterations);
}

#[test]
fn active_input_and_state_boxes_match_clarabel_reference() {
    let mut p = LinearOcp::double_integrator(25, 5.0);
    p.ulo = vec![-1.5];
    p.uhi = vec![1.5];
    p.xhi = vec![f64::INFINITY, 1.2]; // speed limit
    let (t, r) = solve(&p);
    assert_eq!(r.status, SolveStatus::Converged);
    let (x, u) = dense_reference(&p, &[]);
    let du = max_abs_diff(&t.u, &u);
    let dx = max_abs_diff(&t.x, &x);
    assert!(du < 1e-6 && dx < 1e-6, "du {du}, dx {dx}");
    assert!(
        t.u.iter().any(|&v| (v - 1.5).abs() < 1e-6),
        "input bound should be active"
    );
    assert!(
        t.x.chunks(2).any(|s| (s[1] - 1.2).abs() < 1e-6),
        "speed bound should be active"
    );
    assert!(r.max_violation < 1e-8);
}

#[test]
fn general_hard_rows_match_clarabel_reference() {
    // Position must stay below a ramp p_k ≤ 0.1·k, and below 2 at the end: both bind.
    let mut p = LinearOcp::double_integrator(20, 4.0);
    for k in 1..=20 {
        p.add_row(k, &[1.0, 0.0, 0.0], f64::NEG_INFINITY, 0.1 * k as f64, 0.0);
    }
    p.add_row(20, &[1.0, 0.5, 0.0], -1.0, 1.9, 0.0);
    let (t, r) = solve(&p);
    assert_eq!(r.status, SolveStatus::Converged);
    let (x, u) = dense_reference(&p, &[]);
    let (dx, du) = (max_abs_diff(&t.x, &x), max_abs_diff(&t.u, &u));
    assert!(dx < 1e-6 && du < 1e-6, "dx {dx} du {du}");
}

#[test]
fn seeded_random_lq_problems_match_reference() {
    let mut rng = Rng(7);
    for _ in 0..20 {
        let n = 5 + (rng.next_u64() % 20) as usize;
        let mut p = LinearOcp::double_integrator(n, rng.uniform(-5.0, 5.0));
        p.x0 = vec![rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
        let umax = rng.uniform(0.3, 3.0);
        p.ulo = vec![-umax];
        p.uhi = vec![umax];
        // Rows p + a·v ≤ ub, each left slack along the full-braking trajectory (so feasible).
        let (mut pos, mut vel) = (p.x0[0], p.x0[1]);
        for k in 1..=n {
            pos += 0.2 * vel - 0.5 * 0.04 * umax;
            vel -= 0.2 * umax;
            if rng.uniform(0.0, 1.0) < 0.3 {
                let a = rng.uniform(-1.0, 1.0);
                let ub = pos + a * vel + rng.uniform(0.05, 2.0);
                p.add_row(k, &[1.0, a, 0.0], f64::NEG_INFINITY, ub, 0.0);
            }
        }
        let (t, r) = solve(&p);
        assert_eq!(r.status, SolveStatus::Converged, "{r:?} {p:?}");
        let (x, u) = dense_reference(&p, &[]);
        let (dx, du) = (max_abs_diff(&t.x, &x), max_abs_diff(&t.u, &u));
        assert!(dx < 1e-5 && du < 1e-5, "dx {dx} du {du}");
    }
}

#[test]
fn infeasible_soft_row_pays_exact_l1_penalty() {
    // x_N ≥ 10 is out of reach with |u| ≤ 0.5 in 10 steps of 0.2 s: soft with weight 2.
    let n = 10;
    let mut p = LinearOcp::double_integrator(n, 0.0);
    p.ulo = vec![-0.5];
    p.uhi = vec![0.5];
    let rho = 2.0;
    p.add_row(n, &[1.0, 0.0, 0.0], 10.0, f64::INFINITY, rho);
    let (t, r) = solve(&p);
    assert!(r.status.is_usable(), "{:?}", r.status);
    // While violated, the penalty is the linear cost −ρ·x_N: same optimum as the reference with it.
    let (x, u) = dense_reference(&p.without_rows(), &[(n, vec![-rho, 0.0])]);
    let (dx, du) = (max_abs_diff(&t.x, &x), max_abs_diff(&t.u, &u));
    assert!(dx < 1e-6 && du < 1e-6, "dx {dx} du {du}");
    let viol = 10.0 - t.xk(n)[0];
    assert!(viol > 1.0);
    assert!((r.max_soft_violation - viol).abs() < 1e-8);
    let e = evaluate(&p, &t);
    assert!((e.penalty - rho * viol).abs() < 1e-8);
    assert!((r.objective - e.objective()).abs() < 1e-9);
}

#[test]
fn reachable_soft_row_is_met_exactly() {
    // With a weight above the row's multiplier the exact penalty meets the row.
    let n = 15;
    let mut p = LinearOcp::double_integrator(n, 3.0);
    p.add_row(n, &[1.0, 0.0, 0.0], f64::NEG_INFINITY, 2.0, 1e3);
    let (t, r) = solve(&p);
    assert_eq!(r.status, SolveStatus::Converged);
    // Every QP converged well inside its iteration cap: an interior-point method whose
    // corrector trades the row's weight between its side and its slack cycles to the cap
    // here and stops short of the solution.
    let cap = SqpSettings::default().max_qp_iter;
    assert!(
        r.qp_iterations <= r.iterations * cap / 2,
        "{} QP iterations in {} SQP iterations",
        r.qp_iterations,
        r.iterations
    );
    let mut hard = p.clone();
    hard.gsoft[n][0] = 0.0;
    let (x, _) = dense_reference(&hard, &[]);
    assert!(max_abs_diff(&t.x, &x) < 1e-6, "{}", max_abs_diff(&t.x, &x));
    assert!(r.max_soft_violation < 1e-8);
}

impl LinearOcp {
    fn without_rows(&self) -> LinearOcp {
        let mut q = self.clone();
        let n = q.dims.n;
        q.dims.ng = vec![0; n + 1];
        q.gm = vec![Vec::new(); n + 1];
        q.glo = vec![Vec::new(); n + 1];
        q.ghi = vec![Vec::new(); n + 1];
        q.gsoft = vec![Vec::new(); n + 1];
        q
    }
}

/// A unicycle that must pass a round obstacle: nonlinear dynamics and a nonconvex row.
struct Unicycle {
    dims: OcpDims,
    x0: [f64; 3],
    obs: (f64, f64, f64),
}

impl Unicycle {
    /// `n` steps from `(0, y0)` heading along x, past the obstacle of radius 0.8 at (3, 0.1).
    fn around_the_obstacle(n: usize, y0: f64) -> Self {
        Self {
            dims: OcpDims {
                n,
                nx: 3,
                nu: 1,
                nr: vec![3; n + 1],
                ng: vec![1; n + 1],
            },
            x0: [0.0, y0, 0.0],
            obs: (3.0, 0.1, 0.8),
        }
    }
}

impl Ocp for Unicycle {
    fn dims(&self) -> &OcpDims {
        &self.dims
    }
    fn x0(&self) -> &[f64] {
        &self.x0
    }
    // x = (px, py, θ), u = (ω) at unit speed, dt = 0.25
    fn dynamics(&self, _k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
        let dt = 0.25;
        let th = x[2] + 0.5 * dt * u[0];
        f[0] = x[0] + dt * th.cos();
        f[1] = x[1] + dt * th.sin();
        f[2] = x[2] + dt * u[0];
        if let Some(j) = jac {
            j.fill(0.0);
            j[0] = 1.0;
            j[2] = -dt * th.sin();
            j[3] = -dt * th.sin() * 0.5 * dt;
            j[4 + 1] = 1.0;
            j[4 + 2] = dt * th.cos();
            j[4 + 3] = dt * th.cos() * 0.5 * dt;
            j[8 + 2] = 1.0;
            j[8 + 3] = dt;
        }
    }
    fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        // ½(ω² + 4·(py)²)  + terminal heading
        let last = k == self.dims.n;
        r[0] = if last { 0.0 } else { u[0] };
        r[1] = 2.0 * x[1];
        r[2] = if last { 3.0 * x[2] } else { 0.0 };
        if let Some(j) = jac {
            j.fill(0.0);
            if !last {
                j[3] = 1.0;
            }
            j[4 + 1] = 2.0;
            if last {
                j[8 + 2] = 3.0;
            }
        }
    }
    fn constraints(
        &self,
        _k: usize,
        x: &[f64],
        _u: &[f64],
        g: &mut [f64],
        jac: Option<&mut [f64]>,
    ) {
        let (ox, oy, _) = self.obs;
        g[0] = (x[0] - ox).powi(2) + (x[1] - oy).powi(2);
        if let Some(j) = jac {
            j.fill(0.0);
            j[0] = 2.0 * (x[0] - ox);
            j[1] = 2.0 * (x[1] - oy);
        }
    }
    fn row_bounds(&self, _k: usize, b: RowBounds<'_>) {
        b.lo[0] = self.obs.2 * self.obs.2;
        b.hi[0] = f64::INFINITY;
        b.soft[0] = 100.0;
    }
    fn input_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo[0] = -1.5;
        hi[0] = 1.5;
    }
}

#[test]
fn nonlinear_obstacle_problem_converges_to_a_kkt_point_that_finite_perturbations_cannot_improve() {
    let n = 24;
    let p = Unicycle::around_the_obstacle(n, 0.0);
    let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
    let mut t = Trajectory::zeros(p.dims());
    // Initial guess: rolled-out straight line (passes through the obstacle).
    for k in 0..n {
        let x = t.xk(k).to_vec();
        let mut f = [0.0; 3];
        p.dynamics(k, &x, &[0.0], &mut f, None);
        t.xk_mut(k + 1).copy_from_slice(&f);
    }
    let r = s.solve(&p, &mut t).unwrap();
    assert_eq!(r.status, SolveStatus::Converged, "{r:?}");
    assert!(
        r.max_violation < 1e-6 && r.max_soft_violation < 1e-6,
        "{r:?}"
    );
    // Feasible single-shooting perturbations of the inputs never do better (local optimality).
    let obj = |u: &[f64]| -> Option<f64> {
        let mut tt = Trajectory::zeros(p.dims());
        tt.u.copy_from_slice(u);
        for k in 0..n {
            let x = tt.xk(k).to_vec();
            let mut f = [0.0; 3];
            p.dynamics(k, &x, &u[k..k + 1], &mut f, None);
            tt.xk_mut(k + 1).copy_from_slice(&f);
        }
        let e = evaluate(&p, &tt);
        (e.max_soft < 1e-12 && e.max_box <= 0.0).then_some(e.objective())
    };
    let best = obj(&t.u).expect("solution is feasible");
    let mut rng = Rng(3);
    for _ in 0..300 {
        let u: Vec<f64> =
            t.u.iter()
                .map(|v| (v + rng.uniform(-1e-3, 1e-3)).clamp(-1.5, 1.5))
                .collect();
        if let Some(o) = obj(&u) {
            assert!(o >= best - 1e-9, "perturbation improved {best} to {o}");
        }
    }
}

#[test]
fn a_deadline_already_passed_stops_after_one_iteration_and_none_changes_nothing() {
    let n = 24;
    let p = Unicycle::around_the_obstacle(n, 0.0);
    let run = |deadline: Option<std::time::Instant>| {
        let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
        let mut t = Trajectory::zeros(p.dims());
        let r = s.solve_until(&p, &mut t, deadline).unwrap();
        (t, r)
    };
    let (free, rf) = {
        let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
        let mut t = Trajectory::zeros(p.dims());
        let r = s.solve(&p, &mut t).unwrap();
        (t, r)
    };
    assert!(rf.iterations > 1, "{rf:?}");
    // No deadline, or one no solve reaches: the same iterates bit for bit.
    let far = std::time::Instant::now() + std::time::Duration::from_secs(1_000_000);
    for d in [None, Some(far)] {
        let (t, r) = run(d);
        assert_eq!((t.x, t.u), (free.x.clone(), free.u.clone()));
        assert_eq!(
            (r.iterations, r.status, r.objective),
            (rf.iterations, rf.status, rf.objective)
        );
    }
    // A deadline already passed: the clock is read after the first iteration, which ends it.
    let (t, r) = run(Some(std::time::Instant::now()));
    assert_eq!(r.iterations, 1, "{r:?}");
    assert_ne!(r.status, SolveStatus::Converged);
    assert!(t.x.iter().chain(&t.u).all(|v| v.is_finite()));
}

#[test]
fn warm_start_from_solution_converges_immediately() {
    let mut p = LinearOcp::double_integrator(20, 2.0);
    p.uhi = vec![0.8];
    let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
    let mut t = Trajectory::zeros(p.dims());
    s.solve(&p, &mut t).unwrap();
    let r = s.solve(&p, &mut t).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    assert!(r.iterations <= 1, "{}", r.iterations);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let p = LinearOcp::double_integrator(5, 1.0);
    let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
    let other = LinearOcp::double_integrator(6, 1.0);
    let mut wrong = Trajectory::zeros(other.dims());
    assert!(s.solve(&p, &mut wrong).is_err());
    let mut t = Trajectory::zeros(p.dims());
    t.u[2] = f64::NAN;
    let e = s.solve(&p, &mut t).unwrap_err().to_string();
    assert!(
        e.contains("initial guess u") && e.contains("stage 2"),
        "{e}"
    );
    let mut inverted = p.clone();
    inverted.ulo = vec![1.0];
    inverted.uhi = vec![-1.0];
    let mut t = Trajectory::zeros(p.dims());
    assert!(s
        .solve(&inverted, &mut t)
        .unwrap_err()
        .to_string()
        .contains("lo 1 > hi -1"));
    let bad = SqpSettings {
        tol_feas: -1.0,
        ..SqpSettings::default()
    };
    assert!(SqpSolver::new(p.dims(), bad)
        .unwrap_err()
        .to_string()
        .contains("tol_feas"));
}

/// `SqpSettings::stop_after_full_step`: an LQ problem is solved by its first QP, so the solve
/// ends after that one iteration (not two: the second QP would only confirm it) at the same
/// point as the converged solve; a nonlinear problem warm-started from the solution of a
/// nearby one ends on a full, feasible step at the second order of the change from the
/// converged solution (objective within 1e-6); and from a guess far off, the solve ends
/// sooner than the converged one, within 1e-5 of its objective.
#[test]
fn a_full_feasible_step_ends_the_solve_near_the_converged_point() {
    let stop = SqpSettings {
        stop_after_full_step: true,
        ..SqpSettings::default()
    };
    // LQ with an active input box.
    let mut p = LinearOcp::double_integrator(20, 2.0);
    p.uhi = vec![0.8];
    let run = |p: &dyn Ocp, st: &SqpSettings, guess: &Trajectory| {
        let mut s = SqpSolver::new(p.dims(), st.clone()).unwrap();
        let mut t = guess.clone();
        let r = s.solve(p, &mut t).unwrap();
        (t, r)
    };
    let zero = Trajectory::zeros(p.dims());
    let (tc, rc) = run(&p, &SqpSettings::default(), &zero);
    let (ts, rs) = run(&p, &stop, &zero);
    assert_eq!((rc.status, rc.full_step), (SolveStatus::Converged, false));
    assert!(rc.iterations >= 2, "{rc:?}");
    assert_eq!(
        (rs.status, rs.full_step, rs.iterations),
        (SolveStatus::Approximate, true, 1)
    );
    assert!(rs.max_violation <= 1e-6, "{rs:?}");
    let diff = max_abs_diff(&ts.x, &tc.x).max(max_abs_diff(&ts.u, &tc.u));
    assert!(diff < 1e-6, "{diff}");
    // Nonlinear: the unicycle around an obstacle, then started from a slightly moved x0.
    let n = 24;
    let uni = |y0: f64| Unicycle::around_the_obstacle(n, y0);
    let first = uni(0.0);
    let (sol, r0) = run(
        &first,
        &SqpSettings::default(),
        &Trajectory::zeros(first.dims()),
    );
    assert_eq!(r0.status, SolveStatus::Converged);
    let moved = uni(0.01);
    let (tc, rc) = run(&moved, &SqpSettings::default(), &sol);
    let (ts, rs) = run(&moved, &stop, &sol);
    assert_eq!(rc.status, SolveStatus::Converged);
    assert!(
        rs.full_step && rs.status == SolveStatus::Approximate,
        "{rs:?}"
    );
    assert!(rs.iterations < rc.iterations, "{rs:?} {rc:?}");
    assert!(rs.max_violation <= 1e-6, "{rs:?}");
    // One step from the solution of a problem 0.01 away: the distance left is of the second
    // order in that, and the objective is the converged one to the same order.
    let diff = max_abs_diff(&ts.x, &tc.x).max(max_abs_diff(&ts.u, &tc.u));
    assert!(diff < 1e-3, "{diff}");
    let dobj = (rs.objective - rc.objective).abs() / (1.0 + rc.objective.abs());
    eprintln!("distance {diff:.2e}, objective {dobj:.2e}");
    assert!(dobj < 1e-6, "{dobj}");
    // From the zero guess the early steps are shortened or land infeasible; the solve ends on
    // the first full feasible step, sooner than the converged one and within 1e-5 of its
    // objective.
    let (a, ra) = run(&first, &stop, &Trajectory::zeros(first.dims()));
    assert!(
        ra.full_step && ra.iterations < r0.iterations,
        "{ra:?} {r0:?}"
    );
    assert!(ra.max_violation <= 1e-6);
    assert!((ra.objective - r0.objective).abs() < 1e-5 * (1.0 + r0.objective.abs()));
    let diff = max_abs_diff(&a.x, &sol.x).max(max_abs_diff(&a.u, &sol.u));
    assert!(diff < 1e-3, "{diff}");
}

#[test]
fn a_solve_stopped_early_returns_the_rollout_of_its_inputs_with_that_rollouts_figures() {
    let n = 24;
    let p = Unicycle::around_the_obstacle(n, 0.0);
    let mut stopped = 0;
    for max_iter in 1..=6 {
        let settings = SqpSettings {
            max_iter,
            ..SqpSettings::default()
        };
        let mut s = SqpSolver::new(p.dims(), settings).unwrap();
        let mut t = Trajectory::zeros(p.dims());
        let r = s.solve(&p, &mut t).unwrap();
        if r.status == SolveStatus::Converged {
            continue;
        }
        stopped += 1;
        // Every state is the dynamics of the one before, bit for bit.
        for k in 0..n {
            let mut f = [0.0; 3];
            p.dynamics(k, t.xk(k), t.uk(k), &mut f, None);
            assert_eq!(t.xk(k + 1), &f[..], "max_iter {max_iter}, step {k}");
        }
        // The report's figures are those of the returned point, evaluated independently.
        let e = evaluate(&p, &t);
        assert_eq!(e.max_dynamics, 0.0);
        let scale = 1.0 + e.objective().abs();
        assert!(
            (r.objective - e.objective()).abs() <= 1e-12 * scale,
            "max_iter {max_iter}: {} against {}",
            r.objective,
            e.objective()
        );
        assert!(
            (r.max_violation - e.max_violation()).abs() <= 1e-12,
            "{r:?} {e:?}"
        );
        assert!(
            (r.max_soft_violation - e.max_soft).abs() <= 1e-12,
            "{r:?} {e:?}"
        );
    }
    assert!(stopped >= 3, "the case must stop early: {stopped}");
}
