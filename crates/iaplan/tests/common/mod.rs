//! Shared by the formulation tests: one planning cycle's problem built from a seeded dense
//! scene, exactly as the benchmark builds it, and a small seeded generator.
#![allow(dead_code)]

pub mod check;

use iaplan::bench::cycle_inputs;
use iaplan::formulation::{FormulationSettings, IaProblem, PlanRequest};
use iaplan::predict::ObstaclePrediction;
use iaplan::scene::generate::{dense_two_lane, DenseScene};
use iaplan::scene::ObservedVehicle;
use iaplan::vehicle::{self, VehicleParams};

/// A 4.8 × 1.9 m car observed at `(x, y)`, heading along the road at `speed`.
pub fn observed_car(id: u64, x: f64, y: f64, speed: f64) -> ObservedVehicle {
    ObservedVehicle {
        id,
        x,
        y,
        heading: 0.0,
        speed,
        length: 4.8,
        width: 1.9,
    }
}

/// A kept lane that is blocked, `t` seconds in: the ego (27.7 m/s, in the left lane at
/// `x = 27.7·t`) has a car `leader_gap` metres ahead (bumper to bumper at `t = 0`) at
/// 19.5 m/s, and the right lane holds cars beside it, 30 m behind and 30 m ahead, at its speed.
pub fn blocked_lane_cars(leader_gap: f64, t: f64) -> [ObservedVehicle; 4] {
    let shift = 27.7 * t;
    [
        observed_car(1, leader_gap + 4.8 + 19.5 * t, 6.0, 19.5),
        observed_car(2, shift, 2.0, 27.7),
        observed_car(3, shift - 30.0, 2.0, 27.7),
        observed_car(4, shift + 30.0, 2.0, 27.7),
    ]
}

/// The library's seeded generator (splitmix64).
#[allow(unused_imports)]
pub use iaplan::scene::generate::SplitMix64 as Rng;

/// One cycle: the scene, the predictions the problem was built from, and the problem.
#[derive(Debug)]
pub struct Cycle {
    pub scene: DenseScene,
    pub preds: Vec<ObstaclePrediction>,
    pub v_pre: Vec<f64>,
    pub y_target: f64,
    pub problem: IaProblem,
}

/// Builds the problem of one cycle for `ego` (CG state) in `scene`, tracking lane `lane`.
pub fn build_cycle(
    scene: &DenseScene,
    ego: &vehicle::State,
    a_prev: f64,
    lane: usize,
    params: &VehicleParams,
    fs: &FormulationSettings,
) -> Cycle {
    let (preds, v_pre) = cycle_inputs(scene, ego, lane, fs, params);
    let y_target = scene.road.lanes[lane].center;
    let req = PlanRequest {
        x0: *ego,
        a_prev,
        v_pre: &v_pre,
        y_target,
        road: scene.road.edges(),
        obstacles: &preds,
    };
    let problem = IaProblem::new(params, fs, &req).expect("the scene builds a valid problem");
    Cycle {
        scene: scene.clone(),
        preds,
        v_pre,
        y_target,
        problem,
    }
}

/// The first cycle of `dense_two_lane(seed, count)`: the ego tracks the lane it starts in.
pub fn first_cycle(seed: u64, count: usize, fs: &FormulationSettings) -> Cycle {
    let params = VehicleParams::default();
    let scene = dense_two_lane(seed, count);
    let lane = scene.road.nearest_lane(scene.ego[vehicle::Y]);
    build_cycle(&scene, &scene.ego, 0.0, lane, &params, fs)
}
