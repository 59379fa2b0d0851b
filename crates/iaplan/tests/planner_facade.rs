//! The planner facade: input errors, every fallback path, warm-started closed-loop sequences
//! at the planning step and at 10 Hz, lane-choice hysteresis and determinism.

mod common;

use common::check::*;
use iaplan::bench::{advance_traffic, keep_in_window};
use iaplan::planner::{
    FallbackKind, FallbackReason, Plan, PlanStatus, Planner, PlannerSettings, Scene,
};
use iaplan::predict::ObstaclePrediction;
use iaplan::scene::generate::dense_two_lane;
use iaplan::scene::Road;
use iaplan::service::predict;
use iaplan::vehicle::{self, Discretisation, VehicleParams, THETA, VX, X, Y};

fn planner() -> Planner {
    Planner::new(VehicleParams::default(), PlannerSettings::default()).unwrap()
}

fn ego(x: f64, y: f64, v: f64) -> vehicle::State {
    let mut s = [0.0; vehicle::NX];
    s[X] = x;
    s[Y] = y;
    s[VX] = v;
    s
}

fn car(id: u64, x: f64, y: f64, v: f64) -> ObstaclePrediction {
    predict(
        &[iaplan::scene::ObservedVehicle {
            id,
            x,
            y,
            heading: 0.0,
            speed: v,
            length: 4.8,
            width: 1.9,
        }],
        20,
        0.5,
    )
    .remove(0)
}

fn scene<'a>(
    t: f64,
    road: &'a Road,
    ego: vehicle::State,
    obs: &'a [ObstaclePrediction],
) -> Scene<'a> {
    Scene {
        t,
        road,
        ego,
        a_prev: 0.0,
        obstacles: obs,
        desired_speed: 30.0,
        route_lane: None,
    }
}

/// Smallest rectangle gap of the plan to its predictions, by the independent checker.
fn min_gap(plan: &Plan) -> f64 {
    let mut gap = f64::INFINITY;
    for (k, x) in plan.states.iter().enumerate().skip(1) {
        let (s, c) = x[THETA].sin_cos();
        let e = Rect {
            cx: x[X] + EGO_RECT_OFFSET * c,
            cy: x[Y] + EGO_RECT_OFFSET * s,
            th: x[THETA],
            hl: EGO_LENGTH / 2.0,
            hw: EGO_WIDTH / 2.0,
        };
        for o in &plan.predictions {
            let [ox, oy, oh] = o.poses[k];
            let r = Rect {
                cx: ox,
                cy: oy,
                th: oh,
                hl: o.length / 2.0,
                hw: o.width / 2.0,
            };
            gap = gap.min(rect_gap(&e, &r));
        }
    }
    gap
}

#[test]
fn invalid_input_is_an_error_naming_the_field() {
    let road = Road::two_lane();
    let obs = [car(3, 60.0, 2.0, 25.0)];
    let good = scene(0.0, &road, ego(0.0, 2.0, 25.0), &obs);
    let empty = Road { lanes: vec![] };
    let mut short = obs[0].clone();
    short.poses.pop();
    let short = [short];
    let mut nan_y = good;
    nan_y.ego[Y] = f64::NAN;
    let mut neg_v = good;
    neg_v.ego[VX] = -3.0;
    let mut route = good;
    route.route_lane = Some(5);
    let mut desired = good;
    desired.desired_speed = 0.0;
    let mut t = good;
    t.t = f64::INFINITY;
    let cases: Vec<(Scene, &str)> = vec![
        (nan_y, "ego.y"),
        (neg_v, "ego.vx = -3"),
        (
            Scene {
                road: &empty,
                ..good
            },
            "no lanes",
        ),
        (route, "target_lane = 5"),
        (desired, "desired_speed = 0"),
        (t, "invalid t = inf"),
        (
            Scene {
                obstacles: &short,
                ..good
            },
            "obstacle 3.poses has 20 entries",
        ),
    ];
    let mut p = planner();
    for (sc, want) in cases {
        let e = p.plan(&sc).expect_err(want).to_string();
        assert!(e.contains(want), "want {want:?} in {e:?}");
    }
    // The planner is still usable afterwards.
    assert_ne!(p.plan(&good).unwrap().status, PlanStatus::Fallback);
}

/// An emergency stop: finite, never faster, never backwards, within the braking limits, and
/// (given a lane) within it.
fn assert_lane_keeping_stop(plan: &Plan, lane_y: Option<f64>) {
    assert_eq!(plan.status, PlanStatus::Fallback);
    assert_eq!(
        plan.fallback.as_ref().unwrap().kind,
        FallbackKind::EmergencyStop
    );
    assert!(plan
        .states
        .iter()
        .flatten()
        .chain(plan.inputs.iter().flatten())
        .all(|v| v.is_finite()));
    for w in plan.states.windows(2) {
        assert!(w[1][VX] <= w[0][VX] + 1e-9, "the stop never speeds up");
        assert!(w[1][X] >= w[0][X] - 1e-9, "nor reverses");
    }
    for x in plan.states.iter().filter(|_| lane_y.is_some()) {
        let lane_y = lane_y.unwrap_or_default();
        assert!((x[Y] - lane_y).abs() < 1.1, "stays in its lane: {}", x[Y]);
    }
    let p = VehicleParams::default();
    for u in &plan.inputs {
        assert!(u[1] >= -p.a_brake_max - 1e-9 && u[1] <= p.a_max);
    }
}

#[test]
fn a_scene_already_in_collision_gets_an_emergency_stop() {
    let road = Road::two_lane();
    let obs = [car(1, 2.0, 2.5, 20.0), car(2, 80.0, 6.0, 25.0)];
    let plan = planner()
        .plan(&scene(0.0, &road, ego(0.0, 2.0, 25.0), &obs))
        .unwrap();
    assert_lane_keeping_stop(&plan, Some(2.0));
    assert_eq!(plan.fallback.unwrap().reason, FallbackReason::InCollision);
    // Too slow for the model: also a stop, with its own reason.
    let slow = planner()
        .plan(&scene(0.0, &road, ego(0.0, 6.0, 2.0), &obs[1..]))
        .unwrap();
    assert_lane_keeping_stop(&slow, Some(6.0));
    assert_eq!(slow.fallback.unwrap().reason, FallbackReason::TooSlow);
}

#[test]
fn the_previous_plan_is_reused_while_it_is_safe_and_dropped_when_it_is_not() {
    let road = Road::two_lane();
    let obs = [car(1, 70.0, 2.0, 24.0)];
    let mut p = planner();
    let first = p
        .plan(&scene(0.0, &road, ego(0.0, 2.0, 25.0), &obs))
        .unwrap();
    assert_ne!(first.status, PlanStatus::Fallback);
    // Next cycle the ego is where the plan said, but with a steering angle the NLP refuses.
    let mut x1 = first.states[1];
    x1[vehicle::DELTA] = 0.6;
    let moved: Vec<ObstaclePrediction> = obs
        .iter()
        .map(|o| car(o.id, o.poses[1][0], 2.0, 24.0))
        .collect();
    let second = p.plan(&scene(0.5, &road, x1, &moved)).unwrap();
    assert_eq!(second.status, PlanStatus::Fallback);
    let fb = second.fallback.clone().unwrap();
    assert_eq!(fb.kind, FallbackKind::PreviousPlan);
    assert!(
        matches!(fb.reason, FallbackReason::Formulation(ref e) if e.to_string().contains("ego.steer"))
    );
    // The reused plan is the first one, shifted by a step.
    for k in 1..20 {
        assert_eq!(second.states[k][X], first.states[k + 1][X]);
    }
    assert!(min_gap(&second) > 0.0);
    // A car now sits on the previous plan's path: the stop is returned instead (from a
    // steering angle of 0.6 rad the car cannot be expected to keep its lane).
    let blocker = [moved[0].clone(), car(9, first.states[6][X], 2.0, 0.0)];
    let third = p.plan(&scene(1.0, &road, x1, &blocker)).unwrap();
    assert_lane_keeping_stop(&third, None);
}

/// Runs `cycles` planning cycles on a seeded dense scene with the ego driven along its plan
/// for `period` seconds each; returns the plans.
fn closed_loop(seed: u64, count: usize, cycles: usize, period: f64) -> Vec<Plan> {
    closed_loop_with(seed, count, cycles, period, false)
}

/// [`closed_loop`], each cycle's answer written over the last one ([`Planner::plan_into`])
/// when `reuse` is set.
fn closed_loop_with(seed: u64, count: usize, cycles: usize, period: f64, reuse: bool) -> Vec<Plan> {
    let p = VehicleParams::default();
    let mut planner = planner();
    let mut sc = dense_two_lane(seed, count);
    let desired: Vec<f64> = sc.vehicles.iter().map(|v| v.speed).collect();
    let mut x = sc.ego;
    let mut a_prev = 0.0;
    let mut plans: Vec<Plan> = Vec::new();
    for i in 0..cycles {
        keep_in_window(&mut sc, x[X]);
        let preds = predict(&sc.vehicles, 20, 0.5);
        let scene = Scene {
            t: i as f64 * period,
            road: &sc.road,
            ego: x,
            a_prev,
            obstacles: &preds,
            desired_speed: sc.desired_speed,
            route_lane: None,
        };
        let plan = match plans.last().filter(|_| reuse) {
            Some(last) => {
                let mut out = last.clone();
                planner.plan_into(&scene, &mut out).unwrap();
                out
            }
            None => planner.plan(&scene).unwrap(),
        };
        // The ego follows the plan's first input for one period.
        let u = plan.inputs[0];
        let v = x[VX];
        x = vehicle::step(&p, &Discretisation::for_speed(&p, v - 1.0, period), &x, &u);
        a_prev = u[1];
        advance_traffic(&mut sc, &desired, &x, period);
        plans.push(plan);
    }
    plans
}

fn summarise(plans: &[Plan]) -> (usize, usize, f64) {
    let fallbacks = plans
        .iter()
        .filter(|p| p.status == PlanStatus::Fallback)
        .count();
    let switches = plans
        .windows(2)
        .filter(|w| w[0].target_lane != w[1].target_lane)
        .count();
    let gap = plans.iter().map(min_gap).fold(f64::INFINITY, f64::min);
    (fallbacks, switches, gap)
}

#[test]
fn warm_started_sequences_stay_safe_at_the_planning_step_and_at_10_hz() {
    for (period, cycles) in [(0.5, 30), (0.1, 100)] {
        let (mut fallbacks, mut switches, mut gap, mut total) = (0, 0, f64::INFINITY, 0);
        for seed in 0..8 {
            let plans = closed_loop(seed, 6 + 2 * seed as usize, cycles, period);
            let (f, s, g) = summarise(&plans);
            fallbacks += f;
            switches += s;
            gap = gap.min(g);
            total += plans.len();
            // Hysteresis: the target never flips back within the hold time, unless the
            // lane it held has become unsafe.
            let mut last_switch: Option<(f64, usize)> = None;
            for w in plans.windows(2) {
                if w[0].target_lane != w[1].target_lane {
                    let held_safe = w[1]
                        .lanes
                        .iter()
                        .find(|o| o.lane == w[0].target_lane)
                        .is_some_and(|o| o.safe);
                    if let Some((t, from)) = last_switch {
                        assert!(
                            !held_safe || w[1].target_lane != from || w[1].t - t >= 3.0 - 1e-9,
                            "seed {seed}: flip back after {:.1} s",
                            w[1].t - t
                        );
                    }
                    last_switch = Some((w[1].t, w[0].target_lane));
                }
            }
        }
        eprintln!(
            "period {period} s: {total} cycles, {fallbacks} fallbacks, {switches} target switches, smallest gap {gap:.2} m"
        );
        assert!(gap > 0.0, "a plan overlaps a predicted car");
        assert!(
            fallbacks * 50 <= total,
            "fallback rate above 2 %: {fallbacks}/{total}"
        );
    }
}

#[test]
fn an_answer_written_over_the_last_is_the_plan_bit_for_bit() {
    for (seed, period) in [(3, 0.5), (5, 0.1)] {
        let fresh = closed_loop_with(seed, 20, 30, period, false);
        let reused = closed_loop_with(seed, 20, 30, period, true);
        let mut fallbacks = 0;
        for (i, (mut a, mut b)) in fresh.into_iter().zip(reused).enumerate() {
            fallbacks += usize::from(a.fallback.is_some());
            // Only the wall-clock timings may differ.
            for p in [&mut a, &mut b] {
                p.timings = Default::default();
                if let Some(r) = p.solver.as_mut() {
                    r.solve_time_s = 0.0;
                    r.timings = Default::default();
                }
            }
            assert_eq!(a, b, "seed {seed}, cycle {i}");
            assert!(!b.predictions.is_empty() && !b.v_pre.is_empty());
        }
        eprintln!("seed {seed}: {fallbacks} fallbacks");
    }
}

#[test]
fn the_same_inputs_give_the_same_plans_bit_for_bit() {
    let a = closed_loop(3, 12, 20, 0.5);
    let b = closed_loop(3, 12, 20, 0.5);
    for (pa, pb) in a.iter().zip(&b) {
        assert_eq!(pa.states, pb.states);
        assert_eq!(pa.inputs, pb.inputs);
        assert_eq!(pa.target_lane, pb.target_lane);
        assert_eq!(pa.status, pb.status);
    }
}
