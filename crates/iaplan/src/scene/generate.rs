//! Seeded random scenes for tests and benchmarks.

use super::{ObservedVehicle, Road};
use crate::vehicle::{self, State};

/// splitmix64: a small, fast, seedable generator (deterministic across platforms).
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A dense two-lane highway scene around the ego.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseScene {
    /// The paper's two-lane road.
    pub road: Road,
    /// Ego state at its CG.
    pub ego: State,
    /// Traffic.
    pub vehicles: Vec<ObservedVehicle>,
    /// Desired speed \[m/s\].
    pub desired_speed: f64,
}

/// `count` cars on the paper's two-lane road within −60 … +250 m of the ego, all moving at
/// constant speed in their lane, placed so that a collision-free plan exists: a car ahead in
/// the ego's lane leaves room to brake to its speed at 2 m/s², a car behind in the ego's lane
/// is no faster than the ego, and cars in one lane keep at least 8 m bumper to bumper.
pub fn dense_two_lane(seed: u64, count: usize) -> DenseScene {
    let mut rng = SplitMix64(seed ^ 0x1A_2B3C);
    let road = Road::two_lane();
    let ego_lane = (rng.next_u64() % 2) as usize;
    let v0 = rng.uniform(22.0, 30.0);
    let mut ego = [0.0; vehicle::NX];
    ego[vehicle::Y] = road.lanes[ego_lane].center;
    ego[vehicle::VX] = v0;
    let (len, wid) = (4.8, 1.9);
    let mut vehicles: Vec<ObservedVehicle> = Vec::new();
    let mut tries = 0;
    while vehicles.len() < count && tries < 100_000 {
        tries += 1;
        let lane = (rng.next_u64() % 2) as usize;
        let x = rng.uniform(-60.0, 250.0);
        let mut speed = rng.uniform(18.0, 32.0);
        if lane == ego_lane {
            if x > 0.0 {
                let dv = (v0 - speed).max(0.0);
                if x - len < (dv * dv / 4.0 + 20.0).max(30.0) {
                    continue;
                }
            } else {
                if x > -25.0 {
                    continue;
                }
                speed = speed.min(v0);
            }
        }
        let y = road.lanes[lane].center;
        if vehicles
            .iter()
            .any(|o| (o.y - y).abs() < 0.1 && (o.x - x).abs() < len + 8.0)
        {
            continue;
        }
        vehicles.push(ObservedVehicle {
            id: vehicles.len() as u64 + 1,
            x,
            y,
            heading: 0.0,
            speed,
            length: len,
            width: wid,
        });
    }
    DenseScene {
        road,
        ego,
        vehicles,
        desired_speed: 33.3,
    }
}
