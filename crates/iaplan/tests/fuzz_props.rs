//! Property-based fuzzing (proptest, with shrinking) of the planning service's requests
//! (SPEC §10) and of scenario files: structured inputs with extreme and non-finite numbers,
//! and raw bytes. Properties: no panic (a panic fails the test), bounded work (asserted as
//! counts: vehicles considered, trajectory points, plant steps), and every answer a plan with
//! finite numbers or an error naming the field. `tests/fuzz_budget.rs` runs the seeded
//! mutation cases of `iaplan::fuzz` on CI's budget.

use iaplan::fuzz::{check_answer, names_a_field};
use iaplan::planner::PlannerSettings;
use iaplan::service::MAX_VEHICLES_PER_LANE;
use iaplan::service::{EgoMsg, LaneMsg, Request, RoadMsg, Service, VehicleMsg};
use iaplan::sim::run::{run, RunOptions};
use iaplan::sim::scenario::Scenario;
use iaplan::vehicle::VehicleParams;
use proptest::prelude::*;

/// Any number, with the awkward ones often: NaN, ±∞, ±0, the largest and smallest.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
        prop::num::f64::ANY,
        -1e9..1e9f64,
    ]
}

/// Mostly plausible values in `lo..hi`, sometimes wild ones (rarely enough that about half
/// the requests have no wild field and reach the planner).
fn near(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![40 => lo..hi, 1 => wild()]
}

fn lane() -> impl Strategy<Value = LaneMsg> {
    (near(-2.0, 14.0), near(2.5, 5.0)).prop_map(|(center, width)| LaneMsg {
        center,
        width,
        start: None,
        end: None,
    })
}

fn ego() -> impl Strategy<Value = EgoMsg> {
    (
        (near(-20.0, 20.0), near(0.0, 10.0), near(-0.1, 0.1)),
        (near(0.0, 45.0), near(-0.5, 0.5), near(-0.1, 0.1)),
        (near(-0.1, 0.1), near(-3.0, 3.0)),
        prop::option::of(near(1.0, 20.0)),
        prop::option::of(near(1.0, 3.0)),
    )
        .prop_map(
            |((x, y, heading), (vx, vy, yaw_rate), (steer, accel), length, width)| EgoMsg {
                x,
                y,
                heading,
                vx,
                vy,
                yaw_rate,
                steer,
                accel,
                length,
                width,
            },
        )
}

fn vehicle() -> impl Strategy<Value = VehicleMsg> {
    (
        0u64..60,
        (near(-150.0, 300.0), near(0.0, 10.0), near(-0.1, 0.1)),
        near(0.0, 40.0),
        (near(1.0, 20.0), near(1.0, 3.0)),
    )
        .prop_map(|(id, (x, y, heading), speed, (length, width))| VehicleMsg {
            id,
            x,
            y,
            heading,
            speed,
            length,
            width,
        })
}

fn request() -> impl Strategy<Value = Request> {
    (
        near(-10.0, 100.0),
        any::<bool>(),
        prop::collection::vec(lane(), 0..4).prop_map(|mut l| {
            // lanes side by side from y = 0, as a road is; an empty road stays possible
            let mut y = 0.0;
            for lane in &mut l {
                if lane.width.is_finite() && (2.5..5.0).contains(&lane.width) {
                    lane.center = y + 0.5 * lane.width;
                    y += lane.width;
                }
            }
            l
        }),
        ego(),
        prop::collection::vec(vehicle(), 0..30),
        near(1.0, 45.0),
        (prop::option::of(0usize..6), prop::option::of(0usize..30)),
    )
        .prop_map(
            |(t, reset, lanes, ego, mut vehicles, desired_speed, (target_lane, repeat))| {
                // unique ids, except that one vehicle may repeat another's
                for (i, v) in vehicles.iter_mut().enumerate() {
                    v.id = i as u64 + 1;
                }
                if let Some(r) = repeat.filter(|&r| r + 1 < vehicles.len()) {
                    vehicles[r + 1].id = vehicles[0].id;
                }
                Request {
                    t,
                    reset,
                    road: RoadMsg {
                        lanes,
                        reference: None,
                        route: None,
                    },
                    ego,
                    vehicles,
                    desired_speed,
                    target_lane,
                    extra: Default::default(),
                }
            },
        )
}

/// The properties of one answer to `req`.
fn check(req: &Request, answer: Result<iaplan::service::Response, String>) {
    match answer {
        Ok(r) => {
            assert_eq!(r.trajectory.len(), 21);
            for p in &r.trajectory {
                for v in [p.t, p.x, p.y, p.heading, p.speed, p.accel, p.steer] {
                    assert!(v.is_finite(), "non-finite trajectory value in {p:?}");
                }
            }
            assert!(r.solve_ms.is_finite());
            assert!(r.target_lane < req.road.lanes.len(), "{}", r.target_lane);
            assert!(r.vehicles_considered <= MAX_VEHICLES_PER_LANE * req.road.lanes.len());
            assert!(r.vehicles_considered <= req.vehicles.len());
            for l in &r.lanes {
                assert!(l.score.is_finite() || l.score == f64::INFINITY, "{l:?}");
                assert!(l.end_speed.is_finite(), "{l:?}");
            }
        }
        Err(msg) => assert!(names_a_field(&msg), "error names no field: {msg}"),
    }
}

fn service() -> Service {
    Service::new(VehicleParams::default(), PlannerSettings::default()).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// Structured requests, two in a row on one service (the second may change the road,
    /// the ego's size, or go back in time).
    #[test]
    fn structured_requests_get_a_finite_plan_or_a_named_error(a in request(), b in request()) {
        let mut s = service();
        for req in [&a, &b] {
            let answer = s.handle(req).map_err(|e| e.to_string());
            check(req, answer);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// Raw bytes as a request line.
    #[test]
    fn raw_bytes_get_one_json_answer(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let line = String::from_utf8_lossy(&bytes);
        let answer = service().handle_line(&line);
        prop_assert!(!answer.contains('\n'));
        // Raw bytes are never a valid request, so the answer is a named error; if they ever
        // were, the answer must still pass the checks.
        let v: serde_json::Value = serde_json::from_str(&answer).unwrap();
        if v.get("error").is_some() {
            prop_assert!(names_a_field(v["error"].as_str().unwrap()), "{answer}");
        } else {
            check_answer(&line, &answer).unwrap();
        }
    }

    /// Raw text as a scenario file, TOML and JSON.
    #[test]
    fn raw_text_scenarios_are_refused_by_name(text in "[ -~\n]{0,300}") {
        for parsed in [Scenario::from_toml(&text), Scenario::from_json(&text)] {
            if let Err(e) = parsed {
                prop_assert!(!e.to_string().trim().is_empty());
            }
        }
    }
}

fn scenario() -> impl Strategy<Value = Scenario> {
    (
        (near(0.1, 30.0), near(1.0, 40.0)),
        (near(0.01, 0.5), near(0.001, 0.05), near(0.05, 1.0)),
        (near(0.0, 40.0), near(0.0, 8.0), near(-0.2, 0.2)),
        prop::collection::vec((near(-50.0, 200.0), near(0.0, 8.0), near(0.0, 40.0)), 0..6),
        near(0.1, 2.0),
    )
        .prop_map(
            |((duration, desired), (step, control, replan), (ev, ey, eh), cars, mu)| {
                let mut s = Scenario::s1();
                s.duration_s = duration;
                s.desired_speed = desired;
                s.sim.step_s = step;
                s.sim.control_step_s = control;
                s.sim.replan_period_s = replan;
                s.sim.mu = mu;
                s.ego.speed = ev;
                s.ego.y = ey;
                s.ego.heading = eh;
                let template = s.vehicles[0];
                s.vehicles = cars
                    .into_iter()
                    .enumerate()
                    .map(|(i, (x, y, speed))| {
                        let mut v = template;
                        v.id = i as u64 + 1;
                        v.x = x;
                        v.y = y;
                        v.speed = speed;
                        v
                    })
                    .collect();
                s
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Structured scenarios with wild numbers: refused naming the field, or valid with
    /// bounded work (at most 10⁴ plant steps per simulated second) and a 0.2 s run whose
    /// metrics are finite.
    #[test]
    fn structured_scenarios_are_refused_by_name_or_run_finite(mut s in scenario()) {
        match s.validate() {
            Err(e) => prop_assert!(names_a_field(&e.to_string()), "{e}"),
            Ok(()) => {
                // The work a valid scenario asks for per simulated second is bounded.
                let per_second = 1.0 / s.sim.control_step_s;
                prop_assert!(per_second <= 1e4, "{per_second} plant steps per second");
                s.duration_s = s.duration_s.min(0.2);
                let opts = RunOptions { trace: false, ..RunOptions::default() };
                let r = run(&s, &opts, &mut |_| {});
                let r = r.map_err(|e| TestCaseError::fail(format!("a valid scenario failed: {e}")))?;
                let m = &r.metrics;
                for v in [m.mean_speed, m.distance_m, m.rms_jerk, m.max_abs_accel, m.max_abs_lat_accel, m.offroad_s] {
                    prop_assert!(v.is_finite(), "{m:?}");
                }
            }
        }
    }
}
