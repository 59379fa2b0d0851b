//! Gauss–Newton SQP (placeholder until the solver lands).
use crate::{Ocp, OcpDims, OptimError, SolveReport, SolveStatus, SqpSettings, Trajectory};

/// The default solver.
#[derive(Debug)]
pub struct SqpSolver {
    settings: SqpSettings,
}

impl SqpSolver {
    /// A solver with its workspace sized for `dims`.
    pub fn new(dims: &OcpDims, settings: SqpSettings) -> Result<Self, OptimError> {
        dims.validate()?;
        settings.validate()?;
        Ok(Self { settings })
    }

    /// Solves from the guess in `traj`, leaving the solution there.
    pub fn solve<P: Ocp + ?Sized>(
        &mut self,
        p: &P,
        traj: &mut Trajectory,
    ) -> Result<SolveReport, OptimError> {
        let _ = (&self.settings, p, traj);
        Ok(SolveReport {
            status: SolveStatus::Failed,
            iterations: 0,
            qp_iterations: 0,
            objective: f64::NAN,
            max_violation: f64::NAN,
            max_soft_violation: f64::NAN,
            solve_time_s: 0.0,
        })
    }
}
