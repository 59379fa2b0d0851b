//! Test problems with answers computed independently of the solvers under test.
#![allow(dead_code)]

use iaplan_optim::{Ocp, OcpDims, RowBounds};
use nalgebra::{DMatrix, DVector};

/// A linear-quadratic OCP given by its matrices, so a dense reference can be built from the
/// same data: `x+ = A x + B u`, residuals `r_k = J_k (x,u) + r0_k`, linear rows `G_k (x,u)`.
#[derive(Debug, Clone)]
pub struct LinearOcp {
    pub dims: OcpDims,
    pub x0: Vec<f64>,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    /// Per stage: `nr × nz` Jacobian and offset.
    pub jr: Vec<Vec<f64>>,
    pub r0: Vec<Vec<f64>>,
    /// Per stage: `ng × nz` rows and their bounds / soft weights.
    pub gm: Vec<Vec<f64>>,
    pub glo: Vec<Vec<f64>>,
    pub ghi: Vec<Vec<f64>>,
    pub gsoft: Vec<Vec<f64>>,
    pub ulo: Vec<f64>,
    pub uhi: Vec<f64>,
    pub xlo: Vec<f64>,
    pub xhi: Vec<f64>,
}

impl LinearOcp {
    /// Double integrator (position, velocity), `dt`, force input; cost on state deviation
    /// from `target` and on the input, terminal weight ×10.
    pub fn double_integrator(n: usize, target: f64) -> Self {
        let dt = 0.2;
        let (nx, nu) = (2, 1);
        let nz = nx + nu;
        let mut jr = Vec::new();
        let mut r0 = Vec::new();
        for k in 0..=n {
            let w = if k == n { 10.0 } else { 1.0 };
            let mut j = vec![0.0; 3 * nz];
            j[0] = w; // position
            j[nz + 1] = 0.3 * w; // velocity
            if k < n {
                j[2 * nz + 2] = 0.5; // input
            }
            jr.push(j);
            r0.push(vec![-w * target, 0.0, 0.0]);
        }
        Self {
            dims: OcpDims {
                n,
                nx,
                nu,
                nr: vec![3; n + 1],
                ng: vec![0; n + 1],
            },
            x0: vec![0.0, 0.0],
            a: vec![1.0, dt, 0.0, 1.0],
            b: vec![0.5 * dt * dt, dt],
            jr,
            r0,
            gm: vec![Vec::new(); n + 1],
            glo: vec![Vec::new(); n + 1],
            ghi: vec![Vec::new(); n + 1],
            gsoft: vec![Vec::new(); n + 1],
            ulo: vec![f64::NEG_INFINITY],
            uhi: vec![f64::INFINITY],
            xlo: vec![f64::NEG_INFINITY; 2],
            xhi: vec![f64::INFINITY; 2],
        }
    }

    /// Adds a linear row `lo ≤ G·(x_k,u_k) ≤ hi` at stage `k`.
    pub fn add_row(&mut self, k: usize, g: &[f64], lo: f64, hi: f64, soft: f64) {
        self.gm[k].extend_from_slice(g);
        self.glo[k].push(lo);
        self.ghi[k].push(hi);
        self.gsoft[k].push(soft);
        self.dims.ng[k] += 1;
    }
}

impl Ocp for LinearOcp {
    fn dims(&self) -> &OcpDims {
        &self.dims
    }
    fn x0(&self) -> &[f64] {
        &self.x0
    }
    fn dynamics(&self, _k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) {
        let (nx, nu) = (self.dims.nx, self.dims.nu);
        for i in 0..nx {
            f[i] = (0..nx).map(|j| self.a[i * nx + j] * x[j]).sum::<f64>()
                + (0..nu).map(|j| self.b[i * nu + j] * u[j]).sum::<f64>();
        }
        if let Some(jac) = jac {
            for i in 0..nx {
                for j in 0..nx {
                    jac[i * (nx + nu) + j] = self.a[i * nx + j];
                }
                for j in 0..nu {
                    jac[i * (nx + nu) + nx + j] = self.b[i * nu + j];
                }
            }
        }
    }
    fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>) {
        lin_rows(&self.jr[k], &self.r0[k], x, u, r, jac);
    }
    fn constraints(&self, k: usize, x: &[f64], u: &[f64], g: &mut [f64], jac: Option<&mut [f64]>) {
        let zero = vec![0.0; g.len()];
        lin_rows(&self.gm[k], &zero, x, u, g, jac);
    }
    fn row_bounds(&self, k: usize, b: RowBounds<'_>) {
        b.lo.copy_from_slice(&self.glo[k]);
        b.hi.copy_from_slice(&self.ghi[k]);
        b.soft.copy_from_slice(&self.gsoft[k]);
    }
    fn state_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.copy_from_slice(&self.xlo);
        hi.copy_from_slice(&self.xhi);
    }
    fn input_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.copy_from_slice(&self.ulo);
        hi.copy_from_slice(&self.uhi);
    }
}

fn lin_rows(
    m: &[f64],
    off: &[f64],
    x: &[f64],
    u: &[f64],
    out: &mut [f64],
    jac: Option<&mut [f64]>,
) {
    let nz = x.len() + u.len();
    for (i, o) in out.iter_mut().enumerate() {
        let row = &m[i * nz..(i + 1) * nz];
        *o = off[i] + x.iter().chain(u).zip(row).map(|(a, b)| a * b).sum::<f64>();
    }
    if let Some(j) = jac {
        j.copy_from_slice(&m[..out.len() * nz]);
    }
}

/// Dense reference for a [`LinearOcp`] with hard rows and boxes (soft rows given as `extra`
/// linear cost instead), solved by a second solver (Clarabel) on the dense formulation.
/// Variables are `[x_0, u_0, x_1, u_1, …, x_N]`. Returns `(x, u)`.
pub fn dense_reference(p: &LinearOcp, extra_cost: &[(usize, Vec<f64>)]) -> (Vec<f64>, Vec<f64>) {
    let d = &p.dims;
    let (n, nx, nu) = (d.n, d.nx, d.nu);
    let nz = nx + nu;
    let nv = n * nz + nx;
    let col = |k: usize, j: usize| k * nz + j;
    let mut h = DMatrix::<f64>::zeros(nv, nv);
    let mut c = DVector::<f64>::zeros(nv);
    for k in 0..=n {
        let w = if k < n { nz } else { nx };
        let nr = d.nr[k];
        for r in 0..nr {
            for i in 0..w {
                let ji = p.jr[k][r * nz + i];
                c[col(k, i)] += ji * p.r0[k][r];
                for j in 0..w {
                    h[(col(k, i), col(k, j))] += ji * p.jr[k][r * nz + j];
                }
            }
        }
    }
    for (k, g) in extra_cost {
        for i in 0..g.len().min(if *k < n { nz } else { nx }) {
            c[col(*k, i)] += g[i];
        }
    }
    // Equalities: x0 fixed and dynamics.
    let mut eq: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    for i in 0..nx {
        eq.push((vec![(col(0, i), 1.0)], p.x0[i]));
    }
    for k in 0..n {
        for i in 0..nx {
            let mut row = vec![(col(k + 1, i), -1.0)];
            for j in 0..nx {
                row.push((col(k, j), p.a[i * nx + j]));
            }
            for j in 0..nu {
                row.push((col(k, nx + j), p.b[i * nu + j]));
            }
            eq.push((row, 0.0));
        }
    }
    // Inequalities a·z ≤ b.
    let mut ineq: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    for k in 0..=n {
        let w = if k < n { nz } else { nx };
        for r in 0..d.ng[k] {
            let row: Vec<(usize, f64)> = (0..w).map(|i| (col(k, i), p.gm[k][r * nz + i])).collect();
            if p.ghi[k][r].is_finite() {
                ineq.push((row.clone(), p.ghi[k][r]));
            }
            if p.glo[k][r].is_finite() {
                ineq.push((row.iter().map(|&(i, v)| (i, -v)).collect(), -p.glo[k][r]));
            }
        }
        for j in 0..w {
            let (lo, hi) = if j < nx {
                if k == 0 {
                    continue;
                }
                (p.xlo[j], p.xhi[j])
            } else {
                (p.ulo[j - nx], p.uhi[j - nx])
            };
            if hi.is_finite() {
                ineq.push((vec![(col(k, j), 1.0)], hi));
            }
            if lo.is_finite() {
                ineq.push((vec![(col(k, j), -1.0)], -lo));
            }
        }
    }
    // Clarabel: min ½zᵀHz + cᵀz  s.t.  [E; C] z + s = [e; d],  s ∈ {0}ⁿᵉ × ℝ₊ⁿⁱ.
    let m = eq.len() + ineq.len();
    let mut a = DMatrix::<f64>::zeros(m, nv);
    let mut rhs = vec![0.0; m];
    for (r, (row, b)) in eq.iter().chain(ineq.iter()).enumerate() {
        for &(i, v) in row {
            a[(r, i)] += v;
        }
        rhs[r] = *b;
    }
    let mut hu = h.clone();
    for i in 0..nv {
        for j in 0..i {
            hu[(i, j)] = 0.0;
        }
    }
    let settings = clarabel::solver::DefaultSettings::<f64> {
        verbose: false,
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        tol_ktratio: 1e-9,
        ..Default::default()
    };
    let cones = [
        clarabel::solver::ZeroConeT(eq.len()),
        clarabel::solver::NonnegativeConeT(ineq.len()),
    ];
    let mut solver = clarabel::solver::DefaultSolver::new(
        &csc(&hu),
        c.as_slice(),
        &csc(&a),
        &rhs,
        &cones,
        settings,
    )
    .expect("reference QP is well formed");
    use clarabel::solver::IPSolver;
    solver.solve();
    assert_eq!(
        solver.solution.status,
        clarabel::solver::SolverStatus::Solved,
        "reference QP"
    );
    let z = &solver.solution.x;
    let mut x = Vec::new();
    let mut u = Vec::new();
    for k in 0..=n {
        for i in 0..nx {
            x.push(z[col(k, i)]);
        }
        if k < n {
            for j in 0..nu {
                u.push(z[col(k, nx + j)]);
            }
        }
    }
    (x, u)
}

fn csc(m: &DMatrix<f64>) -> clarabel::algebra::CscMatrix<f64> {
    let (nr, nc) = m.shape();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..nc {
        for i in 0..nr {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    clarabel::algebra::CscMatrix::new(nr, nc, colptr, rowval, nzval)
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// splitmix64: seeded randoms for reproducible tests.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
