//! Outcomes of a solve.

/// How a solve ended. Only [`SolveStatus::Converged`] and [`SolveStatus::Approximate`] return
/// a point that meets every hard constraint within tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SolveStatus {
    /// KKT conditions met within the settings' tolerances.
    Converged,
    /// Feasible within tolerance, but stationarity not reached (e.g. iteration limit hit on a
    /// feasible point).
    Approximate,
    /// Iteration limit hit on a point that violates a hard constraint.
    MaxIterations,
    /// Time limit hit on a point that violates a hard constraint.
    MaxTime,
    /// Numerical trouble (non-finite values, failed factorisation, no descent possible).
    Failed,
}

impl SolveStatus {
    /// Whether the returned point can be used as a plan.
    pub fn is_usable(self) -> bool {
        matches!(self, Self::Converged | Self::Approximate)
    }

    /// Lower-case name, as used in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::Approximate => "approximate",
            Self::MaxIterations => "max_iterations",
            Self::MaxTime => "max_time",
            Self::Failed => "failed",
        }
    }
}

impl std::fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a solve reports besides the solution itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// How it ended.
    pub status: SolveStatus,
    /// Outer (SQP or IPOPT) iterations.
    pub iterations: usize,
    /// Inner QP iterations summed over the solve (0 for solvers without an inner QP).
    pub qp_iterations: usize,
    /// NLP objective at the returned point (cost + L1 penalty).
    pub objective: f64,
    /// Largest hard-constraint violation (rows, boxes, dynamics) at the returned point.
    pub max_violation: f64,
    /// Largest soft-row violation at the returned point (what the L1 penalty paid for).
    pub max_soft_violation: f64,
    /// Wall-clock time of the solve in seconds.
    pub solve_time_s: f64,
}
