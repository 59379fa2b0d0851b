//! The Werling + MPDM baseline: polynomial boundary conditions and jerk integrals, candidate
//! selection on hand-made scenes with known answers, a short closed loop on S1 with
//! constant-velocity traffic, determinism, and (ignored) the plan time.

mod common;

use common::observed_car as car;
use iaplan::baseline::mpdm::Policy;
use iaplan::baseline::polynomial::Poly;
use iaplan::baseline::{BaselinePlanner, BaselineSettings};
use iaplan::geometry::{ego_centre_offset, Rect};
use iaplan::planner::{FallbackKind, Plan, PlanStatus, Scene};
use iaplan::predict::ObstaclePrediction;
use iaplan::scene::generate::SplitMix64;
use iaplan::scene::{ObservedVehicle, Road};
use iaplan::service::predict;
use iaplan::sim::scenario::Scenario;
use iaplan::vehicle::{self, State, VehicleParams};

const N: usize = 20;
const DT: f64 = 0.5;

fn planner() -> BaselinePlanner {
    BaselinePlanner::new(VehicleParams::default(), BaselineSettings::default())
        .expect("default settings are valid")
}

/// The ego's CG state for a rectangle centre at (`x`, `y`), heading 0, speed `v`.
fn ego_at(x: f64, y: f64, v: f64) -> State {
    let p = VehicleParams::default();
    let mut s = [0.0; vehicle::NX];
    s[vehicle::X] = x - ego_centre_offset(&p);
    s[vehicle::Y] = y;
    s[vehicle::VX] = v;
    s
}

fn plan_once(
    ego: State,
    cars: &[ObservedVehicle],
    desired: f64,
    route: Option<usize>,
) -> (Plan, BaselinePlanner) {
    let road = Road::two_lane();
    let preds = predict(cars, N, DT);
    let mut pl = planner();
    let plan = pl
        .plan(&Scene {
            t: 0.0,
            road: &road,
            ego,
            a_prev: 0.0,
            obstacles: &preds,
            desired_speed: desired,
            route_lane: route,
        })
        .expect("valid scene");
    (plan, pl)
}

fn finite(plan: &Plan) -> bool {
    plan.states
        .iter()
        .flatten()
        .chain(plan.inputs.iter().flatten())
        .all(|v| v.is_finite())
}

#[test]
fn quintic_and_quartic_meet_their_boundary_conditions() {
    let mut rng = SplitMix64(7);
    for _ in 0..200 {
        let start = [
            rng.uniform(-50.0, 50.0),
            rng.uniform(-30.0, 30.0),
            rng.uniform(-3.0, 3.0),
        ];
        let end = [
            rng.uniform(-50.0, 150.0),
            rng.uniform(-30.0, 30.0),
            rng.uniform(-3.0, 3.0),
        ];
        let t = rng.uniform(0.5, 10.0);
        let q = Poly::quintic(start, end, t);
        let [x0, v0, a0, _] = q.eval_raw(0.0);
        let [x1, v1, a1, _] = q.eval_raw(t);
        let tol = |want: f64| 1e-9 * want.abs().max(1.0);
        for (got, want) in [
            (x0, start[0]),
            (v0, start[1]),
            (a0, start[2]),
            (x1, end[0]),
            (v1, end[1]),
            (a1, end[2]),
        ] {
            assert!((got - want).abs() <= tol(want), "quintic: {got} vs {want}");
        }
        let r = Poly::quartic(start, [end[1], end[2]], t);
        let [x0, v0, a0, _] = r.eval_raw(0.0);
        let [_, v1, a1, _] = r.eval_raw(t);
        for (got, want) in [
            (x0, start[0]),
            (v0, start[1]),
            (a0, start[2]),
            (v1, end[1]),
            (a1, end[2]),
        ] {
            assert!((got - want).abs() <= tol(want), "quartic: {got} vs {want}");
        }
        assert_eq!(r.c[5], 0.0, "a quartic has no fifth-order term");
    }
}

#[test]
fn jerk_integrals_agree_with_quadrature() {
    let mut rng = SplitMix64(11);
    for _ in 0..50 {
        let start = [0.0, rng.uniform(0.0, 30.0), rng.uniform(-2.0, 2.0)];
        let end = [rng.uniform(10.0, 200.0), rng.uniform(0.0, 30.0), 0.0];
        let t = rng.uniform(1.0, 8.0);
        for poly in [
            Poly::quintic(start, end, t),
            Poly::quartic(start, [end[1], 0.0], t),
        ] {
            // Composite Simpson on 2000 intervals.
            let m = 2000;
            let h = t / m as f64;
            let f = |u: f64| poly.eval_raw(u)[3].powi(2);
            let mut sum = f(0.0) + f(t);
            for i in 1..m {
                sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
            }
            let quad = sum * h / 3.0;
            let exact = poly.jerk_integral();
            assert!(
                (quad - exact).abs() <= 1e-9 * exact.max(1.0),
                "jerk integral {exact} vs quadrature {quad}"
            );
        }
    }
}

#[test]
fn free_road_keeps_the_lane_at_the_desired_speed() {
    let (plan, pl) = plan_once(ego_at(0.0, 2.0, 30.0), &[], 30.0, None);
    assert_eq!(plan.status, PlanStatus::Optimal);
    assert_eq!(plan.target_lane, 0);
    assert_eq!(pl.last_decision().unwrap().best().policy, Policy::KeepLane);
    assert_eq!(plan.states.len(), N + 1);
    assert_eq!(plan.inputs.len(), N);
    for x in &plan.states {
        assert!((x[vehicle::Y] - 2.0).abs() < 1e-9, "y = {}", x[vehicle::Y]);
        assert!(
            (x[vehicle::VX] - 30.0).abs() < 1e-9,
            "v = {}",
            x[vehicle::VX]
        );
    }
    assert!(plan.solver.is_none() && plan.fallback.is_none());
    assert_eq!(plan.lanes.len(), 2, "keep and change left evaluated");

    // From below the desired speed: accelerates towards it within the limits.
    let (plan, pl) = plan_once(ego_at(0.0, 2.0, 25.0), &[], 30.0, None);
    assert_eq!((plan.status, plan.target_lane), (PlanStatus::Optimal, 0));
    let v_end = plan.states[N][vehicle::VX];
    // Velocity keeping aims at the speed the policy's IDM reaches in its 10 s rollout.
    let target = pl.last_choice().unwrap().v_target;
    assert!(target > 29.0 && target <= 30.0, "target {target}");
    assert!((v_end - target).abs() < 1e-6, "ends at {v_end}");
    let p = VehicleParams::default();
    assert!(plan
        .inputs
        .iter()
        .all(|u| u[vehicle::ACCEL] <= p.a_max + 1e-9 && u[vehicle::ACCEL] >= p.a_min - 1e-9));
    assert!(plan
        .states
        .windows(2)
        .all(|w| w[1][vehicle::VX] >= w[0][vehicle::VX] - 1e-9));
}

#[test]
fn a_slow_leader_and_a_free_left_lane_make_mpdm_change_left() {
    let (plan, pl) = plan_once(
        ego_at(0.0, 2.0, 30.0),
        &[car(1, 45.0, 2.0, 20.0)],
        30.0,
        None,
    );
    let d = pl.last_decision().unwrap();
    assert_eq!(d.best().policy, Policy::ChangeLeft, "{d:#?}");
    assert_eq!(plan.target_lane, 1);
    assert_eq!(plan.status, PlanStatus::Optimal);
    let y_end = plan.states[N][vehicle::Y];
    assert!((y_end - 6.0).abs() <= 0.5 + 1e-9, "ends at y = {y_end}");
    assert!(plan.check.min_gap > 0.0);
}

#[test]
fn a_slow_leader_and_an_occupied_left_lane_keep_the_lane_at_the_time_gap() {
    // The leader drives at 20 m/s; so does the left lane (a car a little behind it).
    let leader = car(1, 80.0, 2.0, 20.0);
    let left = car(2, 75.0, 6.0, 20.0);
    let (plan, pl) = plan_once(ego_at(0.0, 2.0, 30.0), &[leader, left], 30.0, None);
    let d = pl.last_decision().unwrap();
    assert_eq!(d.best().policy, Policy::KeepLane, "{d:#?}");
    assert_eq!((plan.status, plan.target_lane), (PlanStatus::Optimal, 0));

    // Over 40 s of replanning (the ego moved along each plan by one step) the ego stays in
    // its lane and settles at the leader's speed, about the time gap D0 + τ·v behind it.
    let road = Road::two_lane();
    let p = VehicleParams::default();
    let mut pl = planner();
    let (mut x, mut a_prev) = (ego_at(0.0, 2.0, 30.0), 0.0);
    let mut modes = Vec::new();
    for k in 0..80 {
        let t = k as f64 * DT;
        let moved = |c: ObservedVehicle| ObservedVehicle {
            x: c.x + c.speed * t,
            ..c
        };
        let preds = predict(&[moved(leader), moved(left)], N, DT);
        let plan = pl
            .plan(&Scene {
                t,
                road: &road,
                ego: x,
                a_prev,
                obstacles: &preds,
                desired_speed: 30.0,
                route_lane: None,
            })
            .unwrap();
        assert_eq!(
            (plan.status, plan.target_lane),
            (PlanStatus::Optimal, 0),
            "cycle {k}"
        );
        modes.push(pl.last_choice().unwrap().mode);
        x = plan.states[1];
        a_prev = plan.inputs[0][vehicle::ACCEL];
        assert!((x[vehicle::Y] - 2.0).abs() <= 0.5 + 1e-9);
    }
    let t_end = 80.0 * DT;
    let w = &pl.settings().werling;
    let gap = (80.0 + 20.0 * t_end - 2.4) - (Rect::ego(&p, &x).cx + 0.5 * p.length);
    let want = w.d0 + w.tau * 20.0;
    let following = modes
        .iter()
        .filter(|&&m| m == iaplan::baseline::werling::LonMode::Following)
        .count();
    eprintln!(
        "after {t_end} s: gap {gap:.2} m (time-gap law {want:.2} m), speed {:.3} m/s, following mode in {following} of {} cycles",
        x[vehicle::VX],
        modes.len()
    );
    assert!(
        (x[vehicle::VX] - 20.0).abs() < 0.3,
        "v = {}",
        x[vehicle::VX]
    );
    assert!((gap - want).abs() <= 6.0, "gap {gap} vs {want}");
}

#[test]
fn a_car_beside_prevents_the_change_the_route_asks_for() {
    // The route wants the left lane, but a car drives beside the ego in it.
    let cars = [car(1, 1.0, 6.0, 30.0)];
    let (plan, pl) = plan_once(ego_at(0.0, 2.0, 30.0), &cars, 30.0, Some(1));
    let d = pl.last_decision().unwrap();
    assert_eq!(d.best().policy, Policy::KeepLane, "{d:#?}");
    assert_eq!((plan.status, plan.target_lane), (PlanStatus::Optimal, 0));
    assert!(plan
        .states
        .iter()
        .all(|x| (x[vehicle::Y] - 2.0).abs() <= 0.5 + 1e-9));
    // Without the car, the route wins.
    let (plan, _) = plan_once(ego_at(0.0, 2.0, 30.0), &[], 30.0, Some(1));
    assert_eq!(plan.target_lane, 1);
}

#[test]
fn a_boxed_in_ego_gets_a_finite_emergency_stop() {
    // A leader 6 m ahead at 10 m/s: no plan within −2 m/s² avoids it.
    let cars = [car(1, 10.8, 2.0, 10.0), car(2, 0.0, 6.0, 30.0)];
    let (plan, _) = plan_once(ego_at(0.0, 2.0, 30.0), &cars, 30.0, None);
    assert_eq!(plan.status, PlanStatus::Fallback);
    let f = plan.fallback.as_ref().unwrap();
    assert_eq!(f.kind, FallbackKind::EmergencyStop);
    assert!(finite(&plan));
}

#[test]
fn invalid_input_is_an_error() {
    let road = Road::two_lane();
    let mut pl = planner();
    let mut ego = ego_at(0.0, 2.0, 30.0);
    ego[vehicle::Y] = f64::NAN;
    let r = pl.plan(&Scene {
        t: 0.0,
        road: &road,
        ego,
        a_prev: 0.0,
        obstacles: &[],
        desired_speed: 30.0,
        route_lane: None,
    });
    assert!(r.is_err());
    let bad = BaselineSettings {
        dt: -1.0,
        ..BaselineSettings::default()
    };
    assert!(BaselinePlanner::new(VehicleParams::default(), bad).is_err());
}

#[test]
fn the_same_input_gives_the_same_plan() {
    let cars = [
        car(1, 45.0, 2.0, 22.0),
        car(2, -20.0, 6.0, 31.0),
        car(3, 90.0, 6.0, 27.0),
    ];
    let (a, _) = plan_once(ego_at(0.0, 2.0, 29.0), &cars, 33.0, None);
    let (b, _) = plan_once(ego_at(0.0, 2.0, 29.0), &cars, 33.0, None);
    assert_eq!(a.states, b.states);
    assert_eq!(a.inputs, b.inputs);
    assert_eq!(a.v_pre, b.v_pre);
    assert_eq!(a.lanes, b.lanes);
    assert_eq!((a.status, a.target_lane), (b.status, b.target_lane));
}

/// S1's traffic at constant speed (the cars' rectangles at time `t`).
fn s1_cars(s: &Scenario, t: f64) -> Vec<ObservedVehicle> {
    s.vehicles
        .iter()
        .map(|v| ObservedVehicle {
            id: v.id,
            x: v.x + v.speed * t,
            y: v.y,
            heading: 0.0,
            speed: v.speed,
            length: v.length,
            width: v.width,
        })
        .collect()
}

#[test]
fn s1_in_a_short_loop_stays_clear_and_merges_right() {
    let s = Scenario::s1();
    let p = VehicleParams::default();
    let road = s.road();
    let mut pl = planner();
    let mut x = iaplan::sim::run::initial_state(&s, &p);
    let mut a_prev = 0.0;
    let mut lanes = Vec::new();
    for k in 0..24 {
        let t = k as f64 * DT;
        let cars = s1_cars(&s, t);
        let preds: Vec<ObstaclePrediction> = predict(&cars, N, DT);
        let plan = pl
            .plan(&Scene {
                t,
                road: &road,
                ego: x,
                a_prev,
                obstacles: &preds,
                desired_speed: s.desired_speed,
                route_lane: s.route_lane,
            })
            .expect("valid scene");
        assert!(finite(&plan), "cycle {k}");
        lanes.push((plan.target_lane, plan.status));
        x = plan.states[1];
        a_prev = plan.inputs[0][vehicle::ACCEL];
        let ego = Rect::ego(&p, &x);
        for c in s1_cars(&s, t + DT) {
            let r = Rect {
                cx: c.x,
                cy: c.y,
                heading: 0.0,
                length: c.length,
                width: c.width,
            };
            assert!(!ego.overlaps(&r), "cycle {k}: overlap with car {}", c.id);
        }
    }
    eprintln!("S1 lanes and statuses per cycle: {lanes:?}");
    assert!(
        (x[vehicle::Y] - 2.0).abs() < 0.6,
        "the route's lane is reached: y = {}",
        x[vehicle::Y]
    );
    let v = x[vehicle::VX];
    assert!(
        (23.0..=25.5).contains(&v),
        "ends between car1 and car2's speeds: {v}"
    );
}

/// The plan time on the first scenes of S1 and of a few E2 seeds (every car within the
/// perception range), over repeated calls.
#[test]
#[ignore = "timing; run with --ignored --nocapture"]
fn plan_time() {
    let p = VehicleParams::default();
    let mut times = Vec::new();
    let mut scenes: Vec<(Scenario, f64)> = vec![(Scenario::s1(), 0.0)];
    for seed in 0..4 {
        scenes.push((Scenario::e2(seed), 0.0));
    }
    for (s, _) in &scenes {
        let road = s.road();
        let x = iaplan::sim::run::initial_state(s, &p);
        let cars: Vec<ObservedVehicle> = s1_cars(s, 0.0)
            .into_iter()
            .filter(|c| c.x - s.ego.x <= 300.0 && s.ego.x - c.x <= 100.0)
            .collect();
        let preds = predict(&cars, N, DT);
        let mut pl = planner();
        for k in 0..40 {
            let plan = pl
                .plan(&Scene {
                    t: k as f64 * 0.1,
                    road: &road,
                    ego: x,
                    a_prev: 0.0,
                    obstacles: &preds,
                    desired_speed: s.desired_speed,
                    route_lane: s.route_lane,
                })
                .unwrap();
            times.push(plan.timings.total_ms);
        }
    }
    times.sort_by(f64::total_cmp);
    let q = |f: f64| times[((times.len() - 1) as f64 * f).round() as usize];
    println!(
        "baseline plan time over {} calls: median {:.3} ms, p90 {:.3} ms, max {:.3} ms",
        times.len(),
        q(0.5),
        q(0.9),
        q(1.0)
    );
}

/// The simulator's closed loop (`iaplan::sim::run::run_with`) with the baseline in place of
/// the IA planner: traffic, perception, constant-velocity prediction, the tracker and the plant
/// as there. Returns the metrics and, per plan, (t, target lane, status).
fn run_baseline(s: &Scenario) -> (iaplan::sim::metrics::Metrics, Vec<(f64, usize, PlanStatus)>) {
    use iaplan::predict::CvNoise;
    use iaplan::sim::run::{run_with, Prediction, RunOptions};

    let opts = RunOptions {
        prediction: Prediction::ConstantVelocity(CvNoise::default()),
        trace: false,
        keep_plans: true,
        ..RunOptions::default()
    };
    let mut planner = planner();
    let r = run_with(s, &opts, &mut planner, &mut |_| {}).expect("valid scenario");
    for plan in &r.plans {
        assert!(finite(plan), "t = {}", plan.t);
    }
    let log = r
        .plans
        .iter()
        .map(|p| (p.t, p.target_lane, p.status))
        .collect();
    (r.metrics, log)
}

#[test]
fn s1_closed_loop_with_the_plant_is_collision_free_and_takes_the_exit_lane() {
    let s = Scenario::s1();
    let (m, log) = run_baseline(&s);
    eprintln!("{m:#?}");
    let first_right = log.iter().find(|l| l.1 == 0).map(|l| l.0);
    eprintln!("first plan for the right lane at t = {first_right:?}");
    assert_eq!(m.collisions, 0);
    assert_eq!(m.offroad_s, 0.0);
    assert_eq!(m.lane_changes, 1, "one merge into the route's lane");
}

/// E2 (SPEC §7) with the baseline in closed loop (the simulator's plant, tracker and
/// traffic; constant-velocity prediction), four seeds sized for CI: every run collision-free,
/// on the road, reaching x = 3000 m, and every returned plan finite (checked in
/// `run_baseline`). The 50-seed comparison is `iaplan compare` (README); `tests/compare.rs`
/// asserts its claims on a CI-sized seed range.
#[test]
fn e2_closed_loop_is_collision_free_on_the_road_and_reaches_the_end() {
    let mut failures = Vec::new();
    for seed in 0..4 {
        let (m, log) = run_baseline(&Scenario::e2(seed));
        let fallbacks = log.iter().filter(|l| l.2 == PlanStatus::Fallback).count();
        println!(
            "seed {seed}: travel {:?} s, mean speed {:.2} m/s, lane changes {}, decision switches {}, collisions {}, off-road {:.2} s, min gap {:?} m, min TTC {:?} s, fallbacks {fallbacks}/{}, rms jerk {:.2}, max |a| {:.2}, plan p50 {:.3} ms p99 {:.3} ms",
            m.travel_time_s,
            m.mean_speed,
            m.lane_changes,
            m.decision_switches,
            m.collisions,
            m.offroad_s,
            m.min_gap_m,
            m.min_ttc_s,
            log.len(),
            m.rms_jerk,
            m.max_abs_accel,
            m.plan_p50_ms,
            m.plan_p99_ms,
        );
        if m.collisions != 0 || m.offroad_s != 0.0 || !m.reached_end {
            failures.push(format!(
                "seed {seed}: collisions {}, off-road {} s, reached the end {}",
                m.collisions, m.offroad_s, m.reached_end
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
