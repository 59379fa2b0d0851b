//! Car-following reference speed in one lane: the intelligent driver model (IDM, Treiber,
//! Hennecke & Helbing 2000, parameters [`IdmParams`]) driven against the predicted leader,
//! integrated at 0.05 s.
//!
//! ```text
//! a = a_max·[1 − (v/v0)^δ − (s*/s)²],   s* = max(0, s0 + v·T + v·Δv / (2√(a_max·b)))
//! ```
//! clipped to `[a_min, a_max]`. `s` is the bumper-to-bumper gap to the nearest predicted
//! obstacle ahead whose rectangle overlaps the lane by more than [`LANE_OVERLAP`]. Unlike
//! [`IdmParams::accel`] (the traffic's), the desired gap is clipped as a whole and `a_max`
//! factors both terms: this is the benchmark's reference as it has been measured.

use crate::predict::ObstaclePrediction;
use crate::scene::idm::{IdmParams, LANE_OVERLAP};

/// The car-following reference's parameters: the textbook IDM with a 4 m jam distance and
/// the vehicle's maximum acceleration `a_max`.
pub fn reference_idm(a_max: f64) -> IdmParams {
    IdmParams {
        min_gap_m: 4.0,
        max_accel: a_max,
        ..IdmParams::default()
    }
}

/// Reference speeds at `t_k = k·dt`, `k = 0..=n`, for an ego at `x0` (its front bumper at
/// `x0 + front`) with speed `v0` following the lane centred at `lane_y` (width `lane_w`).
#[allow(clippy::too_many_arguments)]
pub fn follow_lane(
    x0: f64,
    front: f64,
    v0: f64,
    desired: f64,
    lane_y: f64,
    lane_w: f64,
    obstacles: &[ObstaclePrediction],
    n: usize,
    dt: f64,
    a_min: f64,
    idm: &IdmParams,
) -> Vec<f64> {
    let a_max = idm.max_accel;
    let h = 0.05;
    let sub = ((dt / h).round() as usize).max(1);
    let h = dt / sub as f64;
    let mut out = Vec::with_capacity(n + 1);
    let (mut s, mut v) = (x0, v0.max(0.0));
    out.push(v);
    let desired = desired.max(0.1);
    for k in 0..n {
        for j in 0..sub {
            let t = k as f64 * dt + j as f64 * h;
            // Nearest leader ahead at time t (poses interpolated between steps).
            let mut gap = f64::INFINITY;
            let mut vl = desired;
            for o in obstacles {
                let f = (t / dt).min(n as f64);
                let i = (f.floor() as usize).min(n.saturating_sub(1));
                let w = f - i as f64;
                let (a, b) = (o.poses[i], o.poses[(i + 1).min(n)]);
                let (ox, oy) = (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]));
                if (oy - lane_y).abs() > 0.5 * (lane_w + o.width) - LANE_OVERLAP {
                    continue;
                }
                let g = ox - 0.5 * o.length - (s + front);
                if g > -0.5 * o.length && g < gap {
                    gap = g;
                    vl = (b[0] - a[0]) / dt;
                }
            }
            let free = 1.0 - (v / desired).powf(idm.exponent);
            let inter = if gap.is_finite() {
                let sstar = idm.min_gap_m
                    + v * idm.time_headway_s
                    + v * (v - vl) / (2.0 * (a_max * idm.comfort_decel).sqrt());
                (sstar.max(0.0) / gap.max(0.1)).powi(2)
            } else {
                0.0
            };
            let a = (a_max * (free - inter)).clamp(a_min, a_max);
            s += v * h + 0.5 * a * h * h;
            v = (v + a * h).max(0.0);
        }
        out.push(v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leader(x: f64, v: f64, n: usize, dt: f64) -> ObstaclePrediction {
        ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: (0..=n).map(|k| [x + v * k as f64 * dt, 2.0, 0.0]).collect(),
            cov: vec![[0.0; 3]; n + 1],
        }
    }

    #[test]
    fn free_lane_accelerates_towards_desired_speed_within_limits() {
        let v = follow_lane(
            0.0,
            2.0,
            25.0,
            33.0,
            2.0,
            4.0,
            &[],
            20,
            0.5,
            -2.0,
            &reference_idm(2.0),
        );
        assert!(v
            .windows(2)
            .all(|w| w[1] >= w[0] - 1e-12 && w[1] - w[0] <= 2.0 * 0.5 + 1e-9));
        assert!(v[20] > 31.0 && v[20] <= 33.0, "{}", v[20]);
    }

    #[test]
    fn slow_leader_brings_speed_down_to_its_speed() {
        let n = 60;
        let l = leader(80.0, 20.0, n, 0.5);
        let v = follow_lane(
            0.0,
            2.0,
            28.0,
            33.0,
            2.0,
            4.0,
            &[l],
            n,
            0.5,
            -2.0,
            &reference_idm(2.0),
        );
        assert!((v[n] - 20.0).abs() < 0.5, "{}", v[n]);
    }

    #[test]
    fn leader_in_the_other_lane_is_ignored() {
        let mut l = leader(30.0, 15.0, 20, 0.5);
        for p in &mut l.poses {
            p[1] = 6.0;
        }
        let v = follow_lane(
            0.0,
            2.0,
            25.0,
            25.0,
            2.0,
            4.0,
            &[l],
            20,
            0.5,
            -2.0,
            &reference_idm(2.0),
        );
        assert!(v.iter().all(|&s| (s - 25.0).abs() < 1e-9));
    }
}
