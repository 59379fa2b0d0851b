//! State and input layout of the vehicle model.

/// Number of state components.
pub const NX: usize = 7;
/// Number of input components.
pub const NU: usize = 2;

/// World-frame x position of the centre of gravity \[m\].
pub const X: usize = 0;
/// World-frame y position of the centre of gravity \[m\].
pub const Y: usize = 1;
/// Heading θ, angle of the body x axis from the world x axis, counter-clockwise \[rad\].
pub const THETA: usize = 2;
/// Front steering angle δ, positive = turning left \[rad\].
pub const DELTA: usize = 3;
/// Longitudinal body-frame velocity of the CG, vx \[m/s\] (must stay positive).
pub const VX: usize = 4;
/// Lateral body-frame velocity of the CG, vy, positive to the left \[m/s\].
pub const VY: usize = 5;
/// Yaw rate r = θ̇, positive counter-clockwise \[rad/s\].
pub const R: usize = 6;

/// Input index: steering rate γ = δ̇ \[rad/s\].
pub const GAMMA: usize = 0;
/// Input index: longitudinal acceleration command a \[m/s²\].
pub const ACCEL: usize = 1;

/// Vehicle state `[x, y, θ, δ, vx, vy, r]`, indexed by [`X`] … [`R`].
pub type State = [f64; NX];
/// Vehicle input `[γ, a]`, indexed by [`GAMMA`] and [`ACCEL`].
pub type Input = [f64; NU];

/// How a plan's acceleration varies within each of its intervals.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum AccelProfile {
    /// Input `k` is held over interval `k` (zero-order hold, the paper's): the acceleration
    /// steps at every knot.
    #[default]
    Held,
    /// The acceleration ramps linearly between knots (first-order hold): from `start` at the
    /// plan's first state to input 0's value at the end of interval 0, then from input
    /// `k − 1`'s value to input `k`'s over interval `k`. It is continuous, and a plan whose
    /// `start` is the acceleration being driven joins it without a step.
    Ramp {
        /// Acceleration at the plan's first state \[m/s²\].
        start: f64,
    },
}

impl AccelProfile {
    /// The acceleration at the start of interval `k` when it ramps (`None` when held).
    pub fn ramp_start(&self, inputs: &[Input], k: usize) -> Option<f64> {
        match *self {
            Self::Held => None,
            Self::Ramp { start } => Some(if k == 0 || inputs.is_empty() {
                start
            } else {
                inputs[(k - 1).min(inputs.len() - 1)][ACCEL]
            }),
        }
    }

    /// The acceleration at knot `k` (`k = 0..=n`): the value a state is reached with. Held:
    /// the input that starts there (the last input at the end).
    pub fn at_knot(&self, inputs: &[Input], k: usize) -> f64 {
        if inputs.is_empty() {
            return match *self {
                Self::Held => 0.0,
                Self::Ramp { start } => start,
            };
        }
        match *self {
            Self::Held => inputs[k.min(inputs.len() - 1)][ACCEL],
            Self::Ramp { start } => {
                if k == 0 {
                    start
                } else {
                    inputs[(k - 1).min(inputs.len() - 1)][ACCEL]
                }
            }
        }
    }

    /// The acceleration `tau` seconds after the plan's first state, for steps of `dt`;
    /// before the start it is the start's, after the end the last input's.
    pub fn at_time(&self, inputs: &[Input], dt: f64, tau: f64) -> f64 {
        if inputs.is_empty() {
            return self.at_knot(inputs, 0);
        }
        let n = inputs.len();
        let pos = (tau / dt).max(0.0);
        let k = ((pos + 1e-9).floor() as usize).min(n - 1);
        match self.ramp_start(inputs, k) {
            None => inputs[k][ACCEL],
            Some(a0) => {
                let w = (pos - k as f64).clamp(0.0, 1.0);
                a0 + (inputs[k][ACCEL] - a0) * w
            }
        }
    }
}
