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
    /// The solve's time by stage (all zero for solvers that do not measure it).
    pub timings: SolveTimings,
    /// The solve ended after a full, feasible step of a converged QP without confirming
    /// convergence ([`crate::SqpSettings::stop_after_full_step`]). False otherwise.
    pub full_step: bool,
}

/// Iterations whose stage times [`SolveTimings`] keeps one by one; later ones are only summed.
pub const TIMED_ITERATIONS: usize = 12;

/// Wall-clock time of one SQP iteration's stages \[s\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IterationTiming {
    /// Evaluating the functions and their Jacobians (the dynamics' sensitivities), the
    /// curvature update and listing the QP's rows.
    pub sensitivities_s: f64,
    /// The interior-point solve of the QP.
    pub qp_s: f64,
    /// The line search (merit evaluations, second-order correction).
    pub line_search_s: f64,
}

/// Where a solve's time went \[s\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveTimings {
    /// Reading and checking the guess and the bounds, and the first merit evaluation.
    pub setup_s: f64,
    /// The first [`TIMED_ITERATIONS`] iterations, stage by stage (zero past
    /// [`SolveReport::iterations`]; a QP retried without curvature counts in its iteration).
    pub iterations: [IterationTiming; TIMED_ITERATIONS],
    /// All iterations' stages summed.
    pub total: IterationTiming,
    /// The rollout of a stopped solve and copying the result out.
    pub finish_s: f64,
}
