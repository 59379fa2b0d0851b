//! The real-time solve ends on a full step (`SqpSettings::stop_after_full_step`, on in
//! `realtime_settings`) only in calm cycles. In closed loop on E2 most warm-started cycles end
//! so, after one SQP iteration, and the run drives as with every solve confirmed by a second
//! QP: the same lanes at the same cycles, the ego's path within decimetres; a cycle whose lane
//! is blocked iterates on as before.

mod common;

use common::blocked_lane_cars;
use iaplan::planner::{Plan, PlanStatus, Planner, PlannerSettings, Scene};
use iaplan::scene::Road;
use iaplan::service::predict;
use iaplan::sim::run::{run, RunOptions, RunResult};
use iaplan::sim::scenario::Scenario;
use iaplan::vehicle::{self, VehicleParams};

fn closed_loop(s: &Scenario, stop: bool) -> RunResult {
    let mut planner = PlannerSettings::default();
    assert!(planner.solver.stop_after_full_step);
    planner.solver.stop_after_full_step = stop;
    let opts = RunOptions {
        planner,
        keep_plans: true,
        ..RunOptions::default()
    };
    run(s, &opts, &mut |_| {}).unwrap()
}

#[test]
fn calm_cycles_end_on_a_full_step_and_drive_as_confirmed_solves_do() {
    let mut s = Scenario::e2(3);
    s.duration_s = 60.0;
    let (on, off) = (closed_loop(&s, true), closed_loop(&s, false));
    let warm = |r: &RunResult| -> Vec<(usize, bool, PlanStatus)> {
        r.plans
            .iter()
            .skip(1)
            .filter_map(|p| p.solver.map(|x| (x.iterations, x.full_step, p.status)))
            .collect()
    };
    let (w_on, w_off) = (warm(&on), warm(&off));
    let stepped = w_on.iter().filter(|w| w.1).count();
    assert!(
        stepped * 10 >= w_on.len() * 8,
        "{stepped} of {} cycles ended on a full step",
        w_on.len()
    );
    // Those are `approximate`, nearly all took one SQP iteration, and the confirmed run had
    // none of them.
    assert!(w_on
        .iter()
        .filter(|w| w.1)
        .all(|w| w.2 == PlanStatus::Approximate));
    let one = w_on.iter().filter(|w| w.1 && w.0 == 1).count();
    assert!(
        one * 10 >= stepped * 9,
        "{one} of {stepped} in one iteration"
    );
    assert!(w_off.iter().all(|w| !w.1));
    let iters = |w: &[(usize, bool, PlanStatus)]| w.iter().map(|x| x.0).sum::<usize>();
    assert!(
        iters(&w_on) * 10 < iters(&w_off) * 7,
        "{} {}",
        iters(&w_on),
        iters(&w_off)
    );
    // The same drive: the same lanes at the same cycles, and the ego's path close (measured
    // 0.15 m across, in a lane change a few cycles apart in phase, and 0.56 m along the road
    // after 60 s: speeds that differ by millimetres per second add up).
    let lanes = |r: &RunResult| -> Vec<usize> { r.plans.iter().map(|p| p.target_lane).collect() };
    assert_eq!(lanes(&on), lanes(&off));
    let worst = |i: usize| {
        on.ego
            .iter()
            .zip(&off.ego)
            .map(|(a, b)| (a.state[i] - b.state[i]).abs())
            .fold(0.0, f64::max)
    };
    let (dx, dy) = (worst(vehicle::X), worst(vehicle::Y));
    eprintln!("paths apart by at most {dx:.3} m along, {dy:.4} m across");
    assert!(dx < 1.0 && dy < 0.3, "{dx} {dy}");
    assert_eq!(on.metrics.collisions, 0);
}

/// The ego in the left lane at 27.7 m/s with a car 24.5 m ahead at 19.5 m/s and one beside
/// it in the right lane: the lane kept is blocked.
fn blocked_cycles() -> Vec<Plan> {
    let params = VehicleParams::default();
    let settings = PlannerSettings::default();
    let (n, dt) = (settings.formulation.n, settings.formulation.dt);
    let road = Road::two_lane();
    let mut planner = Planner::new(params, settings).unwrap();
    let mut ego = [0.0; vehicle::NX];
    ego[vehicle::Y] = 6.0;
    ego[vehicle::VX] = 27.7;
    let mut plans = Vec::new();
    for k in 0..3 {
        let t = 0.1 * k as f64;
        ego[vehicle::X] = 27.7 * t;
        let cars = blocked_lane_cars(24.5, t);
        let preds = predict(&cars, n, dt);
        plans.push(
            planner
                .plan(&Scene {
                    t,
                    road: &road,
                    ego,
                    a_prev: 0.0,
                    obstacles: &preds,
                    desired_speed: 30.0,
                    route_lane: None,
                })
                .unwrap(),
        );
    }
    plans
}

#[test]
fn a_blocked_lane_is_not_left_to_one_step() {
    let plans = blocked_cycles();
    // Warm-started cycles of a lane kept while blocked: solved as before, never stopped on
    // a full step.
    for p in &plans[1..] {
        let chosen = p.lanes.iter().find(|o| o.lane == p.target_lane).unwrap();
        assert!(!chosen.profile.collision_free, "t = {}", p.t);
        if let Some(r) = p.solver {
            assert!(!r.full_step, "t = {}: {r:?}", p.t);
        }
    }
    assert!(plans[1..].iter().any(|p| p.solver.is_some()));
}
