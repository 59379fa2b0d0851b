//! Prediction: each obstacle's mean pose and position covariance over the horizon.

mod constant_velocity;
pub mod gp;
pub mod history;
pub mod interaction;
pub mod kernel;

pub use constant_velocity::{constant_velocity, CvNoise};
pub use gp::{GpParams, GpParamsError, Predictor};
