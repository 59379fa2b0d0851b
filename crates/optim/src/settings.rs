//! Settings of the SQP solver.
use crate::OptimError;

/// Settings of [`crate::SqpSolver`]. Every field's default is in its doc.
#[derive(Debug, Clone, PartialEq)]
pub struct SqpSettings {
    /// Maximum SQP iterations. Default 50.
    pub max_iter: usize,
    /// Maximum interior-point iterations per QP. Default 60.
    pub max_qp_iter: usize,
    /// Feasibility tolerance on dynamics, hard rows and boxes. Default 1e-6.
    pub tol_feas: f64,
    /// Largest hard violation of a point still reported as [`crate::SolveStatus::Approximate`]
    /// when the solve stops early (iteration or time limit, no further descent). Default 1e-4.
    pub tol_feas_approx: f64,
    /// Time limit in seconds (`f64::INFINITY` for none). Default infinity.
    pub max_time_s: f64,
    /// Interior-point tolerance on the QP's scaled KKT residual and duality measure. Default 1e-10.
    pub tol_qp: f64,
    /// Converged when feasible and the step's largest entry is below
    /// `tol_step·(1 + ‖z‖∞)`. Default 1e-8.
    pub tol_step: f64,
    /// Converged when feasible and the QP model's predicted decrease of the objective is below
    /// `tol_obj·(1 + |objective|)`. Default 1e-9.
    pub tol_obj: f64,
    /// Regularisation added to the Gauss–Newton Hessian's diagonal. Default 1e-8.
    pub reg: f64,
    /// Maximum halvings in the line search. Default 20.
    pub max_line_search: usize,
    /// Armijo fraction of the predicted decrease. Default 1e-4.
    pub armijo: f64,
    /// Try one second-order correction when the full step is rejected. Default false: on the
    /// planner's problems the extra QP per rejected step cost more time than it saved.
    pub second_order_correction: bool,
    /// Smallest Levenberg–Marquardt damping once damping is switched on (it starts at 0, is
    /// raised ×4 after a shortened step and lowered ×¼ after a full one). Default 1e-2.
    pub lm_min: f64,
    /// Largest Levenberg–Marquardt damping. Default 1e4.
    pub lm_max: f64,
    /// Start each QP after the first from the previous QP's slacks and multipliers. Default
    /// false (measured: fewer interior-point iterations, but more SQP iterations and failures).
    pub warm_qp: bool,
    /// Floor applied to warm-started slacks and multipliers. Default 1e-2.
    pub warm_qp_floor: f64,
    /// When the solve stops early (iteration or time limit), return the inputs with the states
    /// they produce, simulated from `x̄_0`, and the violations of that trajectory: the returned
    /// plan is then dynamically consistent. Default true.
    pub rollout_on_stop: bool,
    /// Add a damped-BFGS estimate of the constraint curvature to each stage's Gauss–Newton
    /// Hessian. Default true.
    pub quasi_newton: bool,
    /// End the solve after an iteration whose QP converged and whose full step the line
    /// search took, when the point it reaches meets every hard and soft row within
    /// [`Self::full_step_tol`], without solving the next QP to confirm that it predicts no
    /// further decrease (a point that pays for a soft row goes on iterating). The solve then
    /// reports [`crate::SolveStatus::Approximate`] with [`crate::SolveReport::full_step`]
    /// set. Default false.
    pub stop_after_full_step: bool,
    /// The violation of any row below which a full step ends the solve
    /// ([`Self::stop_after_full_step`]). Default 1e-7: measured on the planner's problems, a
    /// step that lands within it leaves a next step below 1 cm (and below 0.1 mm in most
    /// cycles), while one landing near 1e-5 (still feasible) was followed by steps of up to
    /// 0.24 in the busiest scenes.
    pub full_step_tol: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iter: 50,
            max_qp_iter: 60,
            tol_feas: 1e-6,
            tol_feas_approx: 1e-4,
            max_time_s: f64::INFINITY,
            tol_qp: 1e-10,
            tol_step: 1e-8,
            tol_obj: 1e-9,
            reg: 1e-8,
            max_line_search: 20,
            armijo: 1e-4,
            second_order_correction: false,
            lm_min: 1e-2,
            lm_max: 1e4,
            quasi_newton: true,
            rollout_on_stop: true,
            warm_qp: false,
            warm_qp_floor: 1e-2,
            stop_after_full_step: false,
            full_step_tol: 1e-7,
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
        pos("tol_feas", self.tol_feas)?;
        pos("tol_feas_approx", self.tol_feas_approx)?;
        pos("max_time_s", self.max_time_s)?;
        pos("tol_qp", self.tol_qp)?;
        pos("tol_step", self.tol_step)?;
        pos("tol_obj", self.tol_obj)?;
        pos("reg", self.reg)?;
        pos("max_line_search", self.max_line_search as f64)?;
        pos("lm_min", self.lm_min)?;
        pos("warm_qp_floor", self.warm_qp_floor)?;
        pos("full_step_tol", self.full_step_tol)?;
        pos("lm_max", self.lm_max)?;
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return Err(OptimError::Setting {
                field: "armijo",
                value: self.armijo,
                why: "must lie in (0, 0.5)",
            });
        }
        Ok(())
    }
}
