//! Prediction: each obstacle's mean pose and position covariance over the horizon.

mod constant_velocity;
pub mod gp;
pub mod history;
pub mod interaction;
pub mod kernel;

pub use constant_velocity::{constant_velocity, CvNoise};
pub use gp::{GpParams, GpParamsError, Predictor};

/// Predicted motion of one obstacle over the horizon (what this stage produces).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstaclePrediction {
    /// Identifier (for diagnostics).
    pub id: u64,
    /// Rectangle length \[m\].
    pub length: f64,
    /// Rectangle width \[m\].
    pub width: f64,
    /// Mean pose `[x, y, θ]` of the rectangle's centre at `t_k = k·Δt`, `k = 0..=n`.
    pub poses: Vec<[f64; 3]>,
    /// Position covariance `[σxx, σxy, σyy]` \[m²\] at each `t_k`, `k = 0..=n`.
    pub cov: Vec<[f64; 3]>,
}
