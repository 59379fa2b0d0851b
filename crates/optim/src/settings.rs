//! Settings of the SQP solver.
use crate::OptimError;

/// Settings of [`crate::SqpSolver`]. Every field's default is in its doc.
#[derive(Debug, Clone, PartialEq)]
pub struct SqpSettings {
    /// Maximum SQP iterations. Default 50.
    pub max_iter: usize,
    /// Maximum interior-point iterations per QP. Default 60.
    pub max_qp_iter: usize,
    /// Stationarity tolerance (scaled KKT residual). Default 1e-6.
    pub tol_stat: f64,
    /// Feasibility tolerance on dynamics, hard rows and boxes. Default 1e-6.
    pub tol_feas: f64,
    /// Time limit in seconds (`f64::INFINITY` for none). Default infinity.
    pub max_time_s: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iter: 50,
            max_qp_iter: 60,
            tol_stat: 1e-6,
            tol_feas: 1e-6,
            max_time_s: f64::INFINITY,
        }
    }
}

impl SqpSettings {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), OptimError> {
        let pos = |field, value: f64| {
            if value > 0.0 && !value.is_nan() {
                Ok(())
            } else {
                Err(OptimError::Setting {
                    field,
                    value,
                    why: "must be positive",
                })
            }
        };
        pos("max_iter", self.max_iter as f64)?;
        pos("max_qp_iter", self.max_qp_iter as f64)?;
        pos("tol_stat", self.tol_stat)?;
        pos("tol_feas", self.tol_feas)?;
        pos("max_time_s", self.max_time_s)?;
        Ok(())
    }
}
