//! The problem class: a stage-wise, multiple-shooting optimal control problem (OCP).
//!
//! ```text
//! min   Σ_{k=0}^{N} ½‖r_k(x_k, u_k)‖²  +  Σ_soft rows ρ_j · s_j
//! s.t.  x_0 = x̄_0                                   (fixed initial state)
//!       x_{k+1} = f_k(x_k, u_k)            k < N     (dynamics)
//!       lo_k − s ≤ g_k(x_k, u_k) ≤ hi_k + s         (general rows; s = 0 for hard rows, s ≥ 0 soft)
//!       xlo_k ≤ x_k ≤ xhi_k,  ulo_k ≤ u_k ≤ uhi_k   (hard boxes)
//! ```
//!
//! Stage `N` has no input: there the solver passes `u` filled with zeros and ignores the `u`
//! columns of every Jacobian. Every Jacobian is row-major with `nx + nu` columns: the `x`
//! columns first, then the `u` columns. Infinite bounds (`±f64::INFINITY`) mean "no bound".
//!
//! The solver only ever asks through [`Ocp`]; it knows nothing about what the states mean.

/// Dimensions of an [`Ocp`]. `nr` and `ng` hold one entry per stage `k = 0..=n`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OcpDims {
    /// Number of shooting intervals `N` (there are `N + 1` stages).
    pub n: usize,
    /// State dimension.
    pub nx: usize,
    /// Input dimension.
    pub nu: usize,
    /// Number of least-squares residuals per stage, `n + 1` entries.
    pub nr: Vec<usize>,
    /// Number of general constraint rows per stage, `n + 1` entries.
    pub ng: Vec<usize>,
}

impl OcpDims {
    /// Columns of every stage Jacobian: `nx + nu`.
    pub fn nz(&self) -> usize {
        self.nx + self.nu
    }

    /// Checks internal consistency (entry counts per stage).
    pub fn validate(&self) -> Result<(), crate::OptimError> {
        if self.nx == 0 {
            return Err(crate::OptimError::Dimension {
                what: "nx",
                expected: 1,
                got: 0,
            });
        }
        for (what, v) in [("nr", &self.nr), ("ng", &self.ng)] {
            if v.len() != self.n + 1 {
                return Err(crate::OptimError::Dimension {
                    what,
                    expected: self.n + 1,
                    got: v.len(),
                });
            }
        }
        Ok(())
    }
}

/// Bounds and softness of the general rows of one stage.
#[derive(Debug)]
pub struct RowBounds<'a> {
    /// Lower bounds, `ng_k` entries (`-inf` for none).
    pub lo: &'a mut [f64],
    /// Upper bounds, `ng_k` entries (`+inf` for none).
    pub hi: &'a mut [f64],
    /// L1 penalty weight per row: `0` means hard, `> 0` means the row may be violated at
    /// this cost per unit of violation (an exact penalty: if the row can be met and the weight
    /// exceeds the row's multiplier, the solution meets it).
    pub soft: &'a mut [f64],
}

/// A stage-wise optimal control problem. Implementations must be deterministic and must not
/// allocate in the evaluation methods if the caller wants an allocation-free solve.
pub trait Ocp {
    /// The problem's dimensions (constant over a solve).
    fn dims(&self) -> &OcpDims;

    /// The fixed initial state `x̄_0` (`nx` entries).
    fn x0(&self) -> &[f64];

    /// Dynamics of interval `k < N`: writes `x_{k+1} = f_k(x, u)` into `f` (`nx`) and, when
    /// asked, the Jacobian `[∂f/∂x ∂f/∂u]` into `jac` (`nx × (nx+nu)`, row-major).
    fn dynamics(&self, k: usize, x: &[f64], u: &[f64], f: &mut [f64], jac: Option<&mut [f64]>);

    /// Least-squares residuals `r_k(x, u)` of stage `k ≤ N` (`nr_k` entries) and, when asked,
    /// their Jacobian (`nr_k × (nx+nu)`, row-major). The stage cost is `½‖r_k‖²`.
    fn residuals(&self, k: usize, x: &[f64], u: &[f64], r: &mut [f64], jac: Option<&mut [f64]>);

    /// General constraint rows `g_k(x, u)` of stage `k ≤ N` (`ng_k` entries) and, when asked,
    /// their Jacobian (`ng_k × (nx+nu)`, row-major).
    fn constraints(&self, k: usize, x: &[f64], u: &[f64], g: &mut [f64], jac: Option<&mut [f64]>);

    /// Bounds and L1 weights of the general rows of stage `k`.
    fn row_bounds(&self, k: usize, b: RowBounds<'_>);

    /// Box bounds on `x_k` (`nx` entries each). Default: none.
    fn state_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.fill(f64::NEG_INFINITY);
        hi.fill(f64::INFINITY);
    }

    /// Box bounds on `u_k`, `k < N` (`nu` entries each). Default: none.
    fn input_bounds(&self, _k: usize, lo: &mut [f64], hi: &mut [f64]) {
        lo.fill(f64::NEG_INFINITY);
        hi.fill(f64::INFINITY);
    }
}

/// A primal trajectory: states `x_0..=x_N` and inputs `u_0..u_{N-1}`, flat and stage-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// `(N + 1) · nx` entries.
    pub x: Vec<f64>,
    /// `N · nu` entries.
    pub u: Vec<f64>,
    nx: usize,
    nu: usize,
}

impl Trajectory {
    /// A zero trajectory of the given dimensions.
    pub fn zeros(dims: &OcpDims) -> Self {
        Self {
            x: vec![0.0; (dims.n + 1) * dims.nx],
            u: vec![0.0; dims.n * dims.nu],
            nx: dims.nx,
            nu: dims.nu,
        }
    }

    /// Number of intervals `N`.
    pub fn n(&self) -> usize {
        self.u.len() / self.nu.max(1)
    }

    /// State dimension.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Input dimension.
    pub fn nu(&self) -> usize {
        self.nu
    }

    /// State of stage `k`.
    pub fn xk(&self, k: usize) -> &[f64] {
        &self.x[k * self.nx..(k + 1) * self.nx]
    }

    /// Mutable state of stage `k`.
    pub fn xk_mut(&mut self, k: usize) -> &mut [f64] {
        &mut self.x[k * self.nx..(k + 1) * self.nx]
    }

    /// Input of stage `k < N`.
    pub fn uk(&self, k: usize) -> &[f64] {
        &self.u[k * self.nu..(k + 1) * self.nu]
    }

    /// Mutable input of stage `k < N`.
    pub fn uk_mut(&mut self, k: usize) -> &mut [f64] {
        &mut self.u[k * self.nu..(k + 1) * self.nu]
    }

    /// Whether this trajectory has the dimensions of `dims`.
    pub fn matches(&self, dims: &OcpDims) -> bool {
        self.nx == dims.nx
            && self.nu == dims.nu
            && self.x.len() == (dims.n + 1) * dims.nx
            && self.u.len() == dims.n * dims.nu
    }

    /// Shifts by one stage in place for a receding-horizon warm start: `x_k ← x_{k+1}`,
    /// `u_k ← u_{k+1}`; the last state and input are repeated.
    pub fn shift(&mut self) {
        let (nx, nu) = (self.nx, self.nu);
        if self.x.len() > nx {
            self.x.copy_within(nx.., 0);
        }
        if self.u.len() > nu {
            self.u.copy_within(nu.., 0);
        }
    }
}

/// Evaluates the NLP objective `Σ ½‖r_k‖² + Σ ρ_j·viol_j` and the largest violation of hard
/// rows, boxes and dynamics at a trajectory. Independent of any solver: used by tests and by
/// both solvers' reports. Allocates; not for the hot loop.
pub fn evaluate<P: Ocp + ?Sized>(p: &P, traj: &Trajectory) -> Evaluation {
    let d = p.dims();
    let (nx, nu) = (d.nx, d.nu);
    let zero_u = vec![0.0; nu];
    let mut out = Evaluation::default();
    let mut f = vec![0.0; nx];
    for (a, b) in traj.xk(0).iter().zip(p.x0()) {
        out.max_dynamics = out.max_dynamics.max((a - b).abs());
    }
    let mut xlo = vec![0.0; nx];
    let mut xhi = vec![0.0; nx];
    let mut ulo = vec![0.0; nu];
    let mut uhi = vec![0.0; nu];
    for k in 0..=d.n {
        let x = traj.xk(k);
        let u = if k < d.n { traj.uk(k) } else { &zero_u[..] };
        let mut r = vec![0.0; d.nr[k]];
        p.residuals(k, x, u, &mut r, None);
        out.cost += 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        let ng = d.ng[k];
        let mut g = vec![0.0; ng];
        let (mut lo, mut hi, mut soft) = (vec![0.0; ng], vec![0.0; ng], vec![0.0; ng]);
        p.constraints(k, x, u, &mut g, None);
        p.row_bounds(
            k,
            RowBounds {
                lo: &mut lo,
                hi: &mut hi,
                soft: &mut soft,
            },
        );
        for j in 0..ng {
            let viol = (lo[j] - g[j]).max(g[j] - hi[j]).max(0.0);
            if soft[j] > 0.0 {
                out.penalty += soft[j] * viol;
                out.max_soft = out.max_soft.max(viol);
            } else {
                out.max_hard = out.max_hard.max(viol);
            }
        }
        p.state_bounds(k, &mut xlo, &mut xhi);
        for j in 0..nx {
            out.max_box = out.max_box.max((xlo[j] - x[j]).max(x[j] - xhi[j]));
        }
        if k < d.n {
            p.input_bounds(k, &mut ulo, &mut uhi);
            for j in 0..nu {
                out.max_box = out.max_box.max((ulo[j] - u[j]).max(u[j] - uhi[j]));
            }
            p.dynamics(k, x, u, &mut f, None);
            for (a, b) in f.iter().zip(traj.xk(k + 1)) {
                out.max_dynamics = out.max_dynamics.max((a - b).abs());
            }
        }
    }
    out.max_box = out.max_box.max(0.0);
    out
}

/// What [`evaluate`] measures.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Evaluation {
    /// `Σ ½‖r_k‖²`.
    pub cost: f64,
    /// `Σ ρ_j · viol_j` over soft rows.
    pub penalty: f64,
    /// Largest violation of a soft row.
    pub max_soft: f64,
    /// Largest violation of a hard row.
    pub max_hard: f64,
    /// Largest violation of a box bound.
    pub max_box: f64,
    /// Largest dynamics defect `|f_k(x_k,u_k) − x_{k+1}|` (and `|x_0 − x̄_0|`).
    pub max_dynamics: f64,
}

impl Evaluation {
    /// The NLP objective: cost plus L1 penalty.
    pub fn objective(&self) -> f64 {
        self.cost + self.penalty
    }

    /// Largest violation of any hard requirement (rows, boxes, dynamics).
    pub fn max_violation(&self) -> f64 {
        self.max_hard.max(self.max_box).max(self.max_dynamics)
    }
}
