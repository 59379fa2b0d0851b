//! The paper's S1 (SPEC §7, Fig. 9–11), planned once and checked by code independent of the
//! solver: the ego merges right between car1 and car2 for the exit.
//!
//! Requirements (the issue's, typed out): in the right lane (|y − 2| < 0.3 m) at t = 10 s,
//! speed at 10 s in [23, 25] m/s (the upper end is car2's speed, which the plan follows: see
//! the test), no rectangle overlap with car1–car3 at any of the 20 steps
//! (each car at its constant-velocity position), |a| ≤ 2 m/s², slip and rollover within their
//! limits at every step, every step's rectangle (corners included) on the road, and the acceleration continuous: no step between consecutive inputs
//! (and from the current acceleration to the first) above 4 m/s³ · 0.5 s = 2 m/s².

mod common;

use common::check::*;
use iaplan::planner::{PlanStatus, Planner, PlannerSettings, Scene};
use iaplan::scene::scenarios::s1;
use iaplan::service::{predict, Request, Service};
use iaplan::vehicle::{VehicleParams, ACCEL, THETA, VX, X, Y};

/// The cars of S1 as the paper gives them: (x, y, speed), 4.8 m × 1.9 m, heading 0.
const CARS: [(f64, f64, f64); 3] = [(5.0, 2.0, 23.0), (100.0, 2.0, 25.0), (70.0, 6.0, 30.0)];

fn ego_rect(x: &[f64]) -> Rect {
    let (s, c) = x[THETA].sin_cos();
    Rect {
        cx: x[X] + EGO_RECT_OFFSET * c,
        cy: x[Y] + EGO_RECT_OFFSET * s,
        th: x[THETA],
        hl: EGO_LENGTH / 2.0,
        hw: EGO_WIDTH / 2.0,
    }
}

#[test]
fn s1_merges_right_between_car1_and_car2() {
    let p = VehicleParams::default();
    let snap = s1(&p);
    let settings = PlannerSettings::default();
    let (n, dt) = (settings.formulation.n, settings.formulation.dt);
    let preds = predict(&snap.vehicles, n, dt);
    let mut planner = Planner::new(p, settings).unwrap();
    let plan = planner
        .plan(&Scene {
            t: 0.0,
            road: &snap.road,
            ego: snap.ego,
            a_prev: snap.a_prev,
            obstacles: &preds,
            desired_speed: snap.desired_speed,
            route_lane: snap.route_lane,
        })
        .unwrap();
    assert_ne!(plan.status, PlanStatus::Fallback, "{:?}", plan.fallback);
    assert_eq!(plan.target_lane, 0);
    assert_eq!(plan.states.len(), 21);

    let end = &plan.states[20];
    let end_rect = ego_rect(end);
    assert!((end_rect.cy - 2.0).abs() < 0.3, "y(10 s) = {}", end_rect.cy);
    // Speed at 10 s between car1's 23 and car2's 25 m/s (SPEC §7). The upper end is where the
    // plan aims by design: the X–T profile of the target lane follows car2 and ends at its
    // speed, and the terminal speed cost pulls v(10 s) onto that profile, so v(10 s) lands on
    // 25 to within the solver's convergence (measured 25 ± 3e-8). The bound admits that
    // 1e-6 of convergence, no more, and the reason is asserted beside it: the reference ends
    // at car2's speed, the plan ends on the reference, and the ego is not closing on car2
    // (a time gap of at least 2 s to it, and 1 s to car1 behind, at 10 s).
    let v_end = end[VX];
    assert!((23.0..=25.0 + 1e-6).contains(&v_end), "v(10 s) = {v_end}");
    let v_ref = *plan.v_pre.last().unwrap();
    assert_eq!(v_ref, CARS[1].2, "the reference ends at car2's speed");
    assert!(
        (v_end - v_ref).abs() < 1e-3,
        "v(10 s) = {v_end}, reference {v_ref}"
    );
    let t_end = 20.0 * dt;
    let car2_rear = CARS[1].0 + CARS[1].2 * t_end - 2.4;
    let car1_front = CARS[0].0 + CARS[0].2 * t_end + 2.4;
    let (ego_front, ego_rear) = (end_rect.cx + 2.4, end_rect.cx - 2.4);
    assert!(
        car2_rear - ego_front >= 2.0 * v_end,
        "gap to car2 at 10 s {:.2} m at {v_end:.2} m/s",
        car2_rear - ego_front
    );
    assert!(
        ego_rear - car1_front >= CARS[0].2,
        "gap to car1 at 10 s {:.2} m",
        ego_rear - car1_front
    );

    let mut min_gap = f64::INFINITY;
    let mut min_edge_margin = f64::INFINITY;
    for (k, x) in plan.states.iter().enumerate() {
        let t = k as f64 * dt;
        for (i, &(cx, cy, v)) in CARS.iter().enumerate() {
            let car = Rect {
                cx: cx + v * t,
                cy,
                th: 0.0,
                hl: 2.4,
                hw: 0.95,
            };
            let g = rect_gap(&ego_rect(x), &car);
            assert!(g > 0.0, "overlap with car{} at step {k}: {g}", i + 1);
            min_gap = min_gap.min(g);
        }
        let (af, ar) = slip(&p, x);
        assert!(
            af.abs() <= SLIP_MAX + 1e-6 && ar.abs() <= SLIP_MAX + 1e-6,
            "slip at {k}: {af} {ar}"
        );
        let ay = lateral_accel(&p, x);
        assert!(ay.abs() <= rollover_limit() + 1e-6, "a_y at {k}: {ay}");
        // This step's own rectangle, corners included (its y extent grows with the heading).
        let r = ego_rect(x);
        let half_y = r.hl * r.th.sin().abs() + r.hw * r.th.cos().abs();
        let (lo, hi) = (r.cy - half_y, r.cy + half_y);
        assert!(
            lo >= ROAD_Y_MIN && hi <= ROAD_Y_MAX,
            "off the road at step {k}: y extent [{lo:.3}, {hi:.3}] m, edges [{ROAD_Y_MIN}, {ROAD_Y_MAX}]"
        );
        min_edge_margin = min_edge_margin.min(lo - ROAD_Y_MIN).min(ROAD_Y_MAX - hi);
    }
    let mut a_prev = snap.a_prev;
    for (k, u) in plan.inputs.iter().enumerate() {
        let a = u[ACCEL];
        assert!((A_MIN - 1e-9..=A_MAX + 1e-9).contains(&a), "a[{k}] = {a}");
        assert!(
            (a - a_prev).abs() <= JERK_STEP + 1e-6,
            "jerk at {k}: {a_prev} -> {a}"
        );
        a_prev = a;
    }
    eprintln!(
        "S1: {} in {:.2} ms, y(10 s) {:.3} m, v(10 s) {:.9} m/s, smallest gap {:.2} m, smallest road-edge margin {:.3} m",
        plan.status.as_str(),
        plan.timings.total_ms,
        end_rect.cy,
        end[VX],
        min_gap,
        min_edge_margin
    );
}

#[test]
fn the_service_answers_s1_with_the_same_plan() {
    let p = VehicleParams::default();
    let snap = s1(&p);
    let request = Request::from_snapshot(&snap, &p);
    let line = serde_json::to_string(&request).unwrap();
    let mut service = Service::new(p, PlannerSettings::default()).unwrap();
    let answer: serde_json::Value = serde_json::from_str(&service.handle_line(&line)).unwrap();
    let traj = answer["trajectory"].as_array().unwrap();
    assert_eq!(traj.len(), 21);
    assert_eq!(answer["target_lane"], 0);
    assert!(answer["status"] == "optimal" || answer["status"] == "approximate");
    // Rectangle centres on the wire: the request's ego centre comes back at t = 0.
    assert!((traj[0]["x"].as_f64().unwrap() - 20.0).abs() < 1e-12);
    assert!((traj[0]["y"].as_f64().unwrap() - 6.0).abs() < 1e-12);
    let last = &traj[20];
    assert_eq!(last["t"].as_f64().unwrap(), 10.0);
    assert!((last["y"].as_f64().unwrap() - 2.0).abs() < 0.3);
    // As above: on car2's speed to within the solver's convergence.
    let v = last["speed"].as_f64().unwrap();
    assert!((23.0..=25.0 + 1e-6).contains(&v), "{v}");
}
