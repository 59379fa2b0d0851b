//! The paper's single-moment scenario S1 (SPEC §7, Fig. 9–11).

use super::{ObservedVehicle, Road};
use crate::geometry::ego_centre_offset;
use crate::vehicle::{self, State, VehicleParams};

/// One moment of a scene: everything a single planning call needs besides predictions.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Short name.
    pub name: &'static str,
    /// What happens in it.
    pub description: &'static str,
    /// The road.
    pub road: Road,
    /// Ego state at its centre of gravity.
    pub ego: State,
    /// Acceleration applied before this moment \[m/s²\].
    pub a_prev: f64,
    /// The other vehicles (rectangle centres).
    pub vehicles: Vec<ObservedVehicle>,
    /// Desired speed \[m/s\].
    pub desired_speed: f64,
    /// A lane the route demands.
    pub route_lane: Option<usize>,
}

/// The ego's CG state for a rectangle centre `(x, y)` driving straight along +x at `v`.
pub fn ego_from_centre(p: &VehicleParams, x: f64, y: f64, v: f64) -> State {
    let mut s = [0.0; vehicle::NX];
    s[vehicle::X] = x - ego_centre_offset(p);
    s[vehicle::Y] = y;
    s[vehicle::VX] = v;
    s
}

/// S1: the ego at x = 20 m in the left lane (y = 6) at 30 m/s, θ = δ = 0, a = 0; car1 at
/// x = 5 m in the right lane at 23 m/s, car2 at x = 100 m in the right lane at 25 m/s, car3
/// at x = 70 m in the left lane at 30 m/s (the paper's "y = 60 m" is a typo). The route
/// requires the right lane (an exit ahead), so the ego merges right between car1 and car2.
/// Positions are rectangle centres (SPEC §10), cars 4.8 m × 1.9 m, desired speed 30 m/s (the
/// ego's own; the paper gives none).
pub fn s1(p: &VehicleParams) -> Snapshot {
    let car = |id: u64, x: f64, y: f64, speed: f64| ObservedVehicle {
        id,
        x,
        y,
        heading: 0.0,
        speed,
        length: 4.8,
        width: 1.9,
    };
    Snapshot {
        name: "s1",
        description: "S1: merge right between car1 and car2 for the exit",
        road: Road::two_lane(),
        ego: ego_from_centre(p, 20.0, 6.0, 30.0),
        a_prev: 0.0,
        vehicles: vec![
            car(1, 5.0, 2.0, 23.0),
            car(2, 100.0, 2.0, 25.0),
            car(3, 70.0, 6.0, 30.0),
        ],
        desired_speed: 30.0,
        route_lane: Some(0),
    }
}
