//! Prediction: each obstacle's mean pose and position covariance over the horizon.

mod constant_velocity;

pub use constant_velocity::{constant_velocity, CvNoise};
