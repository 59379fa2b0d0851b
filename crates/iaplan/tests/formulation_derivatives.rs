//! Every Jacobian the IA formulation hands the solver (dynamics, cost residuals, general rows,
//! for every stage; columns = 8 states then 2 inputs) against central finite differences of
//! the same function, on seeded dense scenes, at the initial guess perturbed by seeded noise.
//! The collision rows are checked in both instantaneous and swept mode.

mod common;

use common::{first_cycle, Rng};
use iaplan::formulation::{CollisionMode, FormulationSettings, IaProblem, RowKind, NU, NX};
use iaplan::vehicle::{X, Y};
use iaplan_optim::{Ocp, Trajectory};

const NZ: usize = NX + NU;
/// Relative and absolute tolerance of a Jacobian entry (scaled by the entry and its row).
const TOL: f64 = 1e-6;

/// A stage function of the `Ocp` trait: `(x, u, out, jacobian)`.
type StageFn<'a> = dyn Fn(&[f64], &[f64], &mut [f64], Option<&mut [f64]>) + 'a;

/// Seeded noise on the guess: position, heading, steering, speeds, yaw rate, a_prev, inputs.
fn perturb(t: &mut Trajectory, rng: &mut Rng) {
    const SX: [f64; NX] = [0.2, 0.2, 0.02, 0.02, 0.3, 0.05, 0.02, 0.2];
    const SU: [f64; NU] = [0.05, 0.3];
    for k in 1..=t.n() {
        for (v, s) in t.xk_mut(k).iter_mut().zip(SX) {
            *v += rng.uniform(-s, s);
        }
    }
    for k in 0..t.n() {
        for (v, s) in t.uk_mut(k).iter_mut().zip(SU) {
            *v += rng.uniform(-s, s);
        }
    }
}

/// Central difference step of column `c` at value `v`: `1e-6·(1 + |v|)`, except for the world
/// position columns, where the magnitude of `v` (a few hundred metres along the road) says
/// nothing about the scale on which the rows vary (they depend on differences of positions,
/// and a collision row between nearly coincident circles curves on the scale of centimetres):
/// there the step is `1e-6` m (round-off in `v ± h` stays below 1e-7 relative, and the step
/// actually taken, `(v + h) − (v − h)`, is what the difference divides by).
fn fd_step(c: usize, v: f64) -> f64 {
    if c == X || c == Y {
        1e-6
    } else {
        1e-6 * (1.0 + v.abs())
    }
}

/// What one check found: the worst entry relative to its tolerance.
#[derive(Debug, Default, Clone, Copy)]
struct Worst {
    ratio: f64,
    err: f64,
    analytic: f64,
    numeric: f64,
    stage: usize,
    row: usize,
    col: usize,
    entries: usize,
}

/// Compares the Jacobian `eval` returns (rows × NZ) with central differences of `eval`'s
/// value at stage `k`, on the columns `cols`. Returns the worst entry and appends every entry
/// beyond tolerance to `failures`.
fn check_stage(
    what: &str,
    k: usize,
    rows: usize,
    x: &[f64],
    u: &[f64],
    cols: usize,
    eval: &StageFn<'_>,
    failures: &mut Vec<String>,
    worst: &mut Worst,
) {
    if rows == 0 {
        return;
    }
    let mut v = vec![0.0; rows];
    let mut jac = vec![f64::NAN; rows * NZ];
    eval(x, u, &mut v, Some(&mut jac));
    // the value with and without the Jacobian must agree
    let mut v2 = vec![0.0; rows];
    eval(x, u, &mut v2, None);
    for i in 0..rows {
        assert!(
            v[i] == v2[i] && v[i].is_finite(),
            "{what} stage {k} row {i}: value {} with Jacobian, {} without",
            v[i],
            v2[i]
        );
    }
    let mut fd = vec![0.0; rows * NZ];
    let (mut vp, mut vm) = (vec![0.0; rows], vec![0.0; rows]);
    for c in 0..cols {
        let (mut xp, mut up) = (x.to_vec(), u.to_vec());
        let (mut xm, mut um) = (x.to_vec(), u.to_vec());
        let z = if c < NX { x[c] } else { u[c - NX] };
        let h = fd_step(c, z);
        let h2 = if c < NX {
            xp[c] += h;
            xm[c] -= h;
            xp[c] - xm[c]
        } else {
            up[c - NX] += h;
            um[c - NX] -= h;
            up[c - NX] - um[c - NX]
        };
        eval(&xp, &up, &mut vp, None);
        eval(&xm, &um, &mut vm, None);
        for i in 0..rows {
            fd[i * NZ + c] = (vp[i] - vm[i]) / h2;
        }
    }
    for i in 0..rows {
        let row_scale = (0..cols)
            .map(|c| jac[i * NZ + c].abs().max(fd[i * NZ + c].abs()))
            .fold(0.0, f64::max);
        for c in 0..cols {
            let (a, n) = (jac[i * NZ + c], fd[i * NZ + c]);
            assert!(a.is_finite(), "{what} stage {k} row {i} col {c}: {a}");
            let err = (a - n).abs();
            // entry-relative plus a small share of the row's largest entry (FD round-off)
            let tol = TOL * (1.0 + a.abs().max(n.abs())) + 1e-3 * TOL * row_scale;
            worst.entries += 1;
            let ratio = err / tol;
            if ratio > worst.ratio {
                *worst = Worst {
                    ratio,
                    err,
                    analytic: a,
                    numeric: n,
                    stage: k,
                    row: i,
                    col: c,
                    entries: worst.entries,
                };
            }
            if err > tol {
                failures.push(format!(
                    "{what} stage {k} row {i} col {c}: analytic {a:.9e}, finite difference {n:.9e}, |diff| {err:.3e} > tol {tol:.3e}"
                ));
            }
        }
    }
}

/// Checks every Jacobian of `p` at `t`; returns (dynamics, residuals, constraints) worst.
fn check_problem(p: &IaProblem, t: &Trajectory, label: &str) -> [Worst; 3] {
    let d = p.dims().clone();
    let zero_u = [0.0; NU];
    let mut failures = Vec::new();
    let mut worst = [Worst::default(); 3];
    for k in 0..=d.n {
        let x = t.xk(k);
        let (u, cols) = if k < d.n {
            (t.uk(k), NZ)
        } else {
            // stage N has no input: the solver ignores the u columns there
            (&zero_u[..], NX)
        };
        if k < d.n {
            check_stage(
                &format!("{label} dynamics"),
                k,
                NX,
                x,
                u,
                cols,
                &|x, u, f, j| p.dynamics(k, x, u, f, j),
                &mut failures,
                &mut worst[0],
            );
        }
        check_stage(
            &format!("{label} residuals"),
            k,
            d.nr[k],
            x,
            u,
            cols,
            &|x, u, r, j| p.residuals(k, x, u, r, j),
            &mut failures,
            &mut worst[1],
        );
        check_stage(
            &format!("{label} constraints"),
            k,
            d.ng[k],
            x,
            u,
            cols,
            &|x, u, g, j| p.constraints(k, x, u, g, j),
            &mut failures,
            &mut worst[2],
        );
    }
    if !failures.is_empty() {
        let shown: Vec<_> = failures.iter().take(20).cloned().collect();
        panic!(
            "{} Jacobian entries beyond tolerance, first ones:\n{}",
            failures.len(),
            shown.join("\n")
        );
    }
    worst
}

fn collision_rows(p: &IaProblem) -> usize {
    (0..=p.dims().n)
        .map(|k| {
            p.rows(k)
                .iter()
                .filter(|r| matches!(r.kind, RowKind::Collision { .. }))
                .count()
        })
        .sum()
}

fn run(mode: CollisionMode, seeds: std::ops::Range<u64>) -> usize {
    let fs = FormulationSettings {
        collision_mode: mode,
        ..FormulationSettings::default()
    };
    let mut total_collision_rows = 0;
    let mut overall = [Worst::default(); 3];
    for seed in seeds {
        let c = first_cycle(seed, 10, &fs);
        let p = &c.problem;
        let mut t = p.initial_guess();
        let mut rng = Rng(0xD1FF ^ seed.wrapping_mul(0x9E37_79B9));
        perturb(&mut t, &mut rng);
        let w = check_problem(p, &t, &format!("{mode:?} seed {seed}"));
        for (o, w) in overall.iter_mut().zip(w) {
            if w.ratio > o.ratio {
                *o = w;
            }
        }
        total_collision_rows += collision_rows(p);
    }
    for (name, w) in ["dynamics", "residuals", "constraints"].iter().zip(overall) {
        eprintln!(
            "{mode:?} {name}: worst |diff|/tol = {:.3} (|diff| {:.2e}, analytic {:.6e}, fd {:.6e}, stage {} row {} col {})",
            w.ratio, w.err, w.analytic, w.numeric, w.stage, w.row, w.col
        );
    }
    total_collision_rows
}

#[test]
fn instantaneous_jacobians_match_finite_differences() {
    let rows = run(CollisionMode::Instantaneous, 0..8);
    assert!(rows > 0, "the scenes must produce collision rows");
}

#[test]
fn swept_collision_jacobians_match_finite_differences() {
    let rows_swept = run(CollisionMode::Swept, 0..4);
    let rows_inst: usize = (0..4)
        .map(|s| collision_rows(&first_cycle(s, 10, &FormulationSettings::default()).problem))
        .sum();
    assert!(
        rows_swept > rows_inst,
        "swept mode must have more collision rows ({rows_swept}) than instantaneous ({rows_inst})"
    );
}

#[test]
fn every_row_kind_is_exercised() {
    // The scenes above must contain each kind of row, or the checks would miss one.
    let c = first_cycle(0, 10, &FormulationSettings::default());
    let p = &c.problem;
    let mut seen = [false; 6];
    for k in 0..=p.dims().n {
        for r in p.rows(k) {
            let i = match r.kind {
                RowKind::SlipFront => 0,
                RowKind::SlipRear => 1,
                RowKind::Rollover => 2,
                RowKind::Road { .. } => 3,
                RowKind::Jerk => 4,
                RowKind::Collision { .. } => 5,
            };
            seen[i] = true;
        }
    }
    assert!(seen.iter().all(|&s| s), "row kinds seen: {seen:?}");
}
