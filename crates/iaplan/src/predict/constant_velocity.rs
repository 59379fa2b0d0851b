//! Constant-velocity prediction with linearly growing uncertainty (the fallback predictor for
//! short histories, and the predictor of the benchmark scenes).

use super::ObstaclePrediction;
use crate::scene::ObservedVehicle;

/// Standard deviations of the constant-velocity prediction, in the vehicle's frame:
/// `σ_long(t) = long0 + long_rate·t`, `σ_lat(t) = lat0 + lat_rate·t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvNoise {
    /// Longitudinal σ at t = 0 \[m\]. Default 0.1.
    pub long0: f64,
    /// Longitudinal σ growth \[m/s\] (speed uncertainty). Default 0.3.
    pub long_rate: f64,
    /// Lateral σ at t = 0 \[m\]. Default 0.05.
    pub lat0: f64,
    /// Lateral σ growth \[m/s\]. Default 0.02 (lane-keeping traffic).
    pub lat_rate: f64,
}

impl Default for CvNoise {
    fn default() -> Self {
        Self {
            long0: 0.1,
            long_rate: 0.3,
            lat0: 0.05,
            lat_rate: 0.02,
        }
    }
}

/// Predicts `n + 1` poses at `t_k = k·dt` moving straight along the heading at constant speed.
pub fn constant_velocity(
    v: &ObservedVehicle,
    n: usize,
    dt: f64,
    noise: CvNoise,
) -> ObstaclePrediction {
    let (s, c) = v.heading.sin_cos();
    let mut poses = Vec::with_capacity(n + 1);
    let mut cov = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * dt;
        poses.push([v.x + c * v.speed * t, v.y + s * v.speed * t, v.heading]);
        let sl = noise.long0 + noise.long_rate * t;
        let sa = noise.lat0 + noise.lat_rate * t;
        let (vl, va) = (sl * sl, sa * sa);
        // R diag(vl, va) Rᵀ
        cov.push([
            c * c * vl + s * s * va,
            c * s * (vl - va),
            s * s * vl + c * c * va,
        ]);
    }
    ObstaclePrediction {
        id: v.id,
        length: v.length,
        width: v.width,
        poses,
        cov,
    }
}
