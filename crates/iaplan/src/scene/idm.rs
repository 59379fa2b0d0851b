//! The driver model every stage shares: the Intelligent Driver Model (Treiber, Hennecke &
//! Helbing 2000) and which lanes a vehicle occupies.
//!
//! ```text
//! a = a_max·[1 − (v/v0)^δ] − a_max·(s*/s)²,   s* = s0 + max(0, v·T + v·Δv / (2√(a_max·b)))
//! ```
//! A vehicle is *in* a lane when its rectangle overlaps the lane laterally by more than
//! [`LANE_OVERLAP`]; so a car changing lanes is in both lanes while it crosses. The
//! simulator's traffic (`sim::traffic`) and the baseline's rollouts (`baseline::mpdm`) drive
//! with [`IdmParams::accel`]; the heuristic's car-following reference (`heuristic::follow_lane`)
//! uses the same parameters.

use serde::{Deserialize, Serialize};

use super::Lane;

/// Lateral overlap with a lane beyond which a vehicle is in it \[m\].
pub const LANE_OVERLAP: f64 = 0.3;

/// Lateral overlap of the extent `(lo, hi)` with `lane` \[m\] (negative when apart).
pub fn lane_overlap(lo: f64, hi: f64, lane: Lane) -> f64 {
    hi.min(lane.center + 0.5 * lane.width) - lo.max(lane.center - 0.5 * lane.width)
}

/// Whether a rectangle with lateral extent `(lo, hi)` is in `lane`.
pub fn in_lane(lo: f64, hi: f64, lane: Lane) -> bool {
    lane_overlap(lo, hi, lane) > LANE_OVERLAP
}

/// Intelligent Driver Model parameters. Defaults are the textbook highway values: desired time
/// gap 1.5 s, jam distance 2 m, maximum acceleration 1 m/s², comfortable deceleration 2 m/s²,
/// exponent 4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdmParams {
    /// Desired time gap T \[s\].
    pub time_headway_s: f64,
    /// Jam distance s0 \[m\].
    pub min_gap_m: f64,
    /// Maximum acceleration a \[m/s²\].
    pub max_accel: f64,
    /// Comfortable deceleration b \[m/s²\].
    pub comfort_decel: f64,
    /// Free-road exponent δ.
    pub exponent: f64,
}

impl Default for IdmParams {
    fn default() -> Self {
        Self {
            time_headway_s: 1.5,
            min_gap_m: 2.0,
            max_accel: 1.0,
            comfort_decel: 2.0,
            exponent: 4.0,
        }
    }
}

impl IdmParams {
    /// The fields as `(name, value)`, for validation that names the field.
    pub fn fields(&self) -> [(&'static str, f64); 5] {
        [
            ("time_headway_s", self.time_headway_s),
            ("min_gap_m", self.min_gap_m),
            ("max_accel", self.max_accel),
            ("comfort_decel", self.comfort_decel),
            ("exponent", self.exponent),
        ]
    }

    /// Acceleration at speed `v` (desired `v0`) behind `leader` = (bumper gap, its speed), or
    /// on a free road; unbounded below (callers apply their braking limit).
    pub fn accel(&self, v: f64, v0: f64, leader: Option<(f64, f64)>) -> f64 {
        let free = self.max_accel * (1.0 - (v / v0.max(0.1)).powf(self.exponent));
        let inter = leader.map_or(0.0, |(gap, vl)| {
            let s_star = self.min_gap_m
                + (v * self.time_headway_s
                    + v * (v - vl) / (2.0 * (self.max_accel * self.comfort_decel).sqrt()))
                .max(0.0);
            self.max_accel * (s_star / gap.max(0.1)).powi(2)
        });
        free - inter
    }
}

/// Advances position `s` and speed `v` over `dt` at constant acceleration `a`, stopping at zero
/// speed (a vehicle does not reverse).
pub fn advance(s: &mut f64, v: &mut f64, a: f64, dt: f64) {
    let v1 = *v + a * dt;
    if v1 < 0.0 {
        *s += *v * *v / (2.0 * -a);
        *v = 0.0;
    } else {
        *s += *v * dt + 0.5 * a * dt * dt;
        *v = v1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_road_accelerates_below_and_brakes_above_the_desired_speed() {
        let p = IdmParams::default();
        assert_eq!(p.accel(0.0, 30.0, None), 1.0);
        assert_eq!(p.accel(30.0, 30.0, None), 0.0);
        assert!(p.accel(33.0, 30.0, None) < 0.0);
    }

    #[test]
    fn at_the_equilibrium_gap_a_car_at_its_leaders_speed_neither_speeds_up_much_nor_brakes() {
        let p = IdmParams::default();
        // s* = 2 + 20·1.5 = 32 m; at a gap of 32 m the interaction term is a_max.
        let a = p.accel(20.0, 30.0, Some((32.0, 20.0)));
        let free = 1.0 - (20.0f64 / 30.0).powi(4);
        assert!((a - (free - 1.0)).abs() < 1e-12, "{a}");
    }

    #[test]
    fn advancing_stops_at_zero_speed_instead_of_reversing() {
        let (mut s, mut v) = (0.0, 10.0);
        advance(&mut s, &mut v, -2.0, 1.0);
        assert_eq!((s, v), (9.0, 8.0));
        advance(&mut s, &mut v, -4.0, 10.0);
        assert_eq!((s, v), (17.0, 0.0));
    }

    #[test]
    fn lane_occupancy_needs_more_than_the_overlap_margin() {
        let lane = Lane {
            center: 2.0,
            width: 4.0,
        };
        assert!(in_lane(3.0, 4.5, lane));
        assert!(!in_lane(3.75, 5.5, lane));
        assert!((lane_overlap(3.5, 5.0, lane) - 0.5).abs() < 1e-12);
    }
}
