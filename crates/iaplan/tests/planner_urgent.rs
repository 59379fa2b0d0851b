//! `PlannerSettings::urgent_decel`: when the lane the ego keeps is blocked (a car ahead closer
//! than its gap, and the next lane taken), the cycle may plan braking beyond the vehicle's
//! `a_min`; with the setting off it may not; a scene whose lane is free plans bit for bit as
//! with it off; and the setting is validated by name.

mod common;

use common::blocked_lane_cars;
use iaplan::planner::{PlanError, Planner, PlannerSettings, Scene};
use iaplan::scene::Road;
use iaplan::service::predict;
use iaplan::vehicle::{self, VehicleParams};

/// The ego in the left lane at 27.7 m/s; `leader_gap` \[m\] bumper to bumper ahead of it a
/// car at 19.5 m/s; a car beside it in the right lane at its speed, so that it keeps its lane.
fn plan(urgent_decel: f64, leader_gap: f64) -> iaplan::planner::Plan {
    let params = VehicleParams::default();
    let settings = PlannerSettings {
        urgent_decel,
        ..PlannerSettings::default()
    };
    let (n, dt) = (settings.formulation.n, settings.formulation.dt);
    let road = Road::two_lane();
    let mut ego = [0.0; vehicle::NX];
    ego[vehicle::Y] = 6.0;
    ego[vehicle::VX] = 27.7;
    let cars = blocked_lane_cars(leader_gap, 0.0);
    let preds = predict(&cars, n, dt);
    let mut planner = Planner::new(params, settings).unwrap();
    planner
        .plan(&Scene {
            t: 0.0,
            road: &road,
            ego,
            a_prev: 0.0,
            obstacles: &preds,
            desired_speed: 30.0,
            route_lane: None,
        })
        .unwrap()
}

/// The lowest acceleration the plan reaches (its states' accelerations).
fn lowest_accel(p: &iaplan::planner::Plan) -> f64 {
    p.inputs
        .iter()
        .map(|u| u[vehicle::ACCEL])
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_blocked_lane_is_braked_for_beyond_a_min_only_when_allowed() {
    let a_min = VehicleParams::default().a_min;
    let urgent = plan(4.0, 24.5);
    let capped = plan(0.0, 24.5);
    assert_eq!(urgent.target_lane, 1, "keeps its lane: {:?}", urgent.status);
    assert_eq!(capped.target_lane, 1);
    let (lo_urgent, lo_capped) = (lowest_accel(&urgent), lowest_accel(&capped));
    assert!(
        lo_capped >= a_min - 1e-6,
        "off: never below a_min = {a_min}, got {lo_capped}"
    );
    assert!(
        lo_urgent < a_min - 0.5 && lo_urgent >= -4.0 - 1e-6,
        "on: brakes harder than a_min, within 4 m/s²: {lo_urgent}"
    );
    // The harder braking keeps a larger gap to the leader over the plan's first 3 s.
    let gap = |p: &iaplan::planner::Plan| {
        (1..=6)
            .map(|k| p.predictions[0].poses[k][0] - 2.4 - (p.states[k][vehicle::X] + 2.4))
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        gap(&urgent) > gap(&capped) + 1.0,
        "{} against {}",
        gap(&urgent),
        gap(&capped)
    );
}

#[test]
fn a_free_lane_plans_bit_for_bit_as_with_the_setting_off() {
    let on = plan(4.0, 150.0);
    let off = plan(0.0, 150.0);
    assert_eq!(on.states, off.states);
    assert_eq!(on.inputs, off.inputs);
    assert_eq!(on.v_pre, off.v_pre);
}

#[test]
fn urgent_decel_is_validated_by_name() {
    for bad in [-1.0, 6.5, f64::NAN] {
        let settings = PlannerSettings {
            urgent_decel: bad,
            ..PlannerSettings::default()
        };
        match Planner::new(VehicleParams::default(), settings) {
            Err(PlanError::Invalid { field, .. }) => assert_eq!(field, "urgent_decel", "{bad}"),
            other => panic!("urgent_decel = {bad}: {other:?}"),
        }
    }
}
