//! `PlannerSettings::deadline_ms`: checked like every setting; a budget so small that it has
//! always passed at the first stage boundary gives the defined fallback (the checked
//! previous plan or emergency stop, nothing searched or solved) with `Plan::deadline` and
//! `FallbackReason::Deadline`; a budget no cycle comes near leaves every plan bit-identical
//! to planning without one. Neither depends on how fast the machine is.

use iaplan::bench::{advance_traffic, keep_in_window};
use iaplan::planner::{
    DeadlineStage, FallbackKind, FallbackReason, Plan, PlanError, PlanStatus, Planner,
    PlannerSettings, Scene,
};
use iaplan::predict::{constant_velocity, CvNoise};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::{self, VehicleParams};

/// Far below any time a clock can measure between two readings around real work.
const ALWAYS_PASSED: f64 = 1e-300;
/// About eleven days: no cycle comes near it.
const NEVER_REACHED: f64 = 1e9;

fn planner(deadline_ms: Option<f64>) -> Planner {
    let settings = PlannerSettings {
        deadline_ms,
        ..PlannerSettings::default()
    };
    Planner::new(VehicleParams::default(), settings).unwrap()
}

/// `cycles` warm-started cycles on a seeded dense scene with `cars` cars, the ego moved to
/// each plan's next state and the traffic on at constant speed (as `iaplan bench` does).
fn closed_loop(planner: &mut Planner, seed: u64, cars: usize, cycles: usize) -> Vec<Plan> {
    let params = *planner.params();
    let (n, dt) = (
        planner.settings().formulation.n,
        planner.settings().formulation.dt,
    );
    let mut scene = dense_two_lane(seed, cars);
    let desired: Vec<f64> = scene.vehicles.iter().map(|v| v.speed).collect();
    let (mut ego, mut a_prev) = (scene.ego, 0.0);
    let mut plans = Vec::new();
    for cycle in 0..cycles {
        keep_in_window(&mut scene, ego[vehicle::X]);
        let preds: Vec<_> = scene
            .vehicles
            .iter()
            .map(|v| constant_velocity(v, n, dt, CvNoise::default()))
            .collect();
        let plan = planner
            .plan(&Scene {
                t: cycle as f64 * dt,
                road: &scene.road,
                ego,
                a_prev,
                obstacles: &preds,
                desired_speed: scene.desired_speed,
                route_lane: None,
            })
            .unwrap();
        ego = plan.states[1];
        ego[vehicle::VX] = ego[vehicle::VX].clamp(params.vx_min, params.vx_max);
        a_prev = plan.inputs[0][vehicle::ACCEL];
        advance_traffic(&mut scene, &desired, &ego, dt);
        plans.push(plan);
    }
    plans
}

#[test]
fn a_deadline_must_be_positive_and_finite_and_is_named() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let settings = PlannerSettings {
            deadline_ms: Some(bad),
            ..PlannerSettings::default()
        };
        match Planner::new(VehicleParams::default(), settings) {
            Err(PlanError::Invalid { field, .. }) => assert_eq!(field, "deadline_ms", "{bad}"),
            other => panic!("deadline_ms = {bad}: {other:?}"),
        }
    }
    assert!(PlannerSettings::default().deadline_ms.is_none());
}

#[test]
fn a_deadline_already_passed_gives_the_checked_fallback_every_cycle() {
    let mut p = planner(Some(ALWAYS_PASSED));
    let plans = closed_loop(&mut p, 3, 4, 4);
    for (i, plan) in plans.iter().enumerate() {
        assert_eq!(plan.status, PlanStatus::Fallback, "cycle {i}");
        assert_eq!(
            plan.deadline,
            Some(DeadlineStage::BeforeHeuristic),
            "cycle {i}"
        );
        let f = plan.fallback.as_ref().unwrap();
        assert_eq!(
            f.reason,
            FallbackReason::Deadline(DeadlineStage::BeforeHeuristic),
            "cycle {i}"
        );
        // Nothing after the boundary ran: no lanes scored, no solve.
        assert!(plan.lanes.is_empty() && plan.solver.is_none(), "cycle {i}");
        // The first cycle has no previous plan to reuse: on this scene (four cars, 78 m or
        // more away) the gentlest checked braking passes, so it is that and not the
        // emergency stop; every answer is checked and clear of the cars.
        if i == 0 {
            assert_eq!(f.kind, FallbackKind::Brake);
        }
        assert!(plan.check.collision_free(), "cycle {i}: {:?}", plan.check);
        assert_eq!(plan.states.len(), 21);
        assert!(plan.states.iter().flatten().all(|v| v.is_finite()));
    }
    // Braking from the first cycle on.
    for w in plans.windows(2) {
        assert!(w[1].states[0][vehicle::VX] < w[0].states[0][vehicle::VX]);
    }
}

/// The plan without what the clock measures: timings and the solver's time.
fn untimed(p: &Plan) -> Plan {
    let mut p = p.clone();
    p.timings = Default::default();
    if let Some(r) = p.solver.as_mut() {
        r.solve_time_s = 0.0;
        r.timings = Default::default();
    }
    p
}

#[test]
fn a_deadline_never_reached_changes_nothing() {
    for (seed, cars) in [(0, 20), (5, 10)] {
        let free = closed_loop(&mut planner(None), seed, cars, 12);
        let budget = closed_loop(&mut planner(Some(NEVER_REACHED)), seed, cars, 12);
        assert_eq!(free.len(), budget.len());
        for (k, (a, b)) in free.iter().zip(&budget).enumerate() {
            assert!(b.deadline.is_none(), "seed {seed} cycle {k}");
            assert_eq!(untimed(a), untimed(b), "seed {seed} cycle {k}");
        }
        assert!(free.iter().any(|p| p.status != PlanStatus::Fallback));
    }
}
