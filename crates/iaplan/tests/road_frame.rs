//! The road-frame adapter (`planner::frame`): identity on the straight road along +x, round
//! trips world → frame → world, the error of planning in the straightened frame at the
//! smallest radius accepted, and plans on a bend checked in the world.

use iaplan::baseline::{BaselinePlanner, BaselineSettings};
use iaplan::geometry::Rect;
use iaplan::planner::frame::{InRoadFrame, RoadFrame, MIN_RADIUS};
use iaplan::planner::{MotionPlanner, Plan, PlanStatus, Planner, PlannerSettings, Scene};
use iaplan::predict::ObstaclePrediction;
use iaplan::road::{builtin, Frenet, Lane, ReferenceLine, Road};
use iaplan::scene::scenarios::s1;
use iaplan::service::predict;
use iaplan::vehicle::{self, Input, State, VehicleParams, DELTA, R, THETA, VX, VY, X, Y};

fn same_plan(a: &Plan, b: &Plan) {
    assert_eq!(a.states, b.states);
    assert_eq!(a.inputs, b.inputs);
    assert_eq!(a.status, b.status);
    assert_eq!(a.target_lane, b.target_lane);
    assert_eq!(a.v_pre, b.v_pre);
    assert_eq!(a.check, b.check);
    assert_eq!(a.predictions, b.predictions);
    assert_eq!(a.fallback, b.fallback);
}

/// Two cycles of S1 (the second from the first plan's state at 0.1 s).
fn two_cycles(planner: &mut dyn MotionPlanner) -> Vec<Plan> {
    let p = VehicleParams::default();
    let snap = s1(&p);
    let preds = predict(&snap.vehicles, 20, 0.5);
    let mut out = Vec::new();
    let mut ego = snap.ego;
    for t in [0.0, 0.5] {
        let plan = planner
            .plan(&Scene {
                t,
                road: &snap.road,
                ego,
                a_prev: snap.a_prev,
                obstacles: &preds,
                desired_speed: snap.desired_speed,
                route_lane: snap.route_lane,
            })
            .unwrap();
        ego = plan.states[1];
        out.push(plan);
    }
    out
}

#[test]
fn on_the_straight_road_along_x_the_frame_is_the_identity_bit_for_bit() {
    let p = VehicleParams::default();
    let settings = PlannerSettings::default();
    let mut plain = Planner::new(p, settings.clone()).unwrap();
    let mut framed = InRoadFrame::new(
        Planner::new(p, settings.clone()).unwrap(),
        Road::two_lane(),
        p,
        &settings,
    )
    .unwrap();
    assert!(framed.frame().is_identity());
    for (a, b) in two_cycles(&mut plain).iter().zip(&two_cycles(&mut framed)) {
        same_plan(a, b);
    }
    let mut plain = BaselinePlanner::new(p, BaselineSettings::default()).unwrap();
    let inner = BaselinePlanner::new(p, BaselineSettings::default()).unwrap();
    let mut framed = InRoadFrame::new(inner, Road::two_lane(), p, &settings).unwrap();
    for (a, b) in two_cycles(&mut plain).iter().zip(&two_cycles(&mut framed)) {
        same_plan(a, b);
    }
}

fn world_state(road: &Road, s: f64, d: f64, dth: f64, v: f64) -> State {
    let w = road.to_world(Frenet { s, d });
    let mut x = [0.0; vehicle::NX];
    x[X] = w[0];
    x[Y] = w[1];
    x[THETA] = road.reference().point(s).heading + dth;
    x[DELTA] = 0.01;
    x[VX] = v;
    x[VY] = 0.05;
    x[R] = 0.02;
    x
}

#[test]
fn states_and_predictions_round_trip_through_the_frame() {
    let p = VehicleParams::default();
    let road = builtin::e2_curved();
    let frame = RoadFrame::new(road.clone()).unwrap();
    assert!(!frame.is_identity());
    for s in [50.0, 250.0, 450.0, 1150.0, 1900.0, 2500.0] {
        for d in [1.0, 2.0, 6.0, 7.5] {
            let x = world_state(&road, s, d, 0.03, 30.0);
            let f = frame.state_to_frame(&p, &x, Some(s));
            assert!((f[X] - s).abs() < 1e-6 && (f[Y] - d).abs() < 1e-6, "{f:?}");
            // The heading relative to the tangent, less the cornering's side slip (≈ −v_y/v_x).
            assert!((f[THETA] - 0.03).abs() < 0.01, "{}", f[THETA]);
            let back = frame.state_to_world(&p, &f, 0.0);
            for i in 0..vehicle::NX {
                assert!(
                    (back[i] - x[i]).abs() < 1e-8,
                    "s {s} d {d}: component {i}: {} vs {}",
                    back[i],
                    x[i]
                );
            }
        }
    }
    // A prediction along the left lane of the first bend.
    let o = ObstaclePrediction {
        id: 3,
        length: 4.8,
        width: 1.9,
        poses: (0..=20)
            .map(|k| {
                let s = 250.0 + 15.0 * k as f64;
                let w = road.to_world(Frenet { s, d: 6.0 });
                [w[0], w[1], road.reference().point(s).heading]
            })
            .collect(),
        cov: (0..=20)
            .map(|k| {
                [
                    0.1 + 0.1 * k as f64,
                    0.02 * k as f64,
                    0.05 + 0.01 * k as f64,
                ]
            })
            .collect(),
    };
    let f = frame.prediction_to_frame(&o);
    for (k, q) in f.poses.iter().enumerate() {
        assert!((q[0] - (250.0 + 15.0 * k as f64)).abs() < 1e-6);
        assert!((q[1] - 6.0).abs() < 1e-6 && q[2].abs() < 1e-9);
    }
    let back = frame.prediction_to_world(&f);
    for (a, b) in back
        .poses
        .iter()
        .zip(&o.poses)
        .chain(back.cov.iter().zip(&o.cov))
    {
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-8, "{a:?} vs {b:?}");
        }
    }
}

/// A road whose reference line is an arc of `radius` to the left (after 100 m straight),
/// lanes at d = 2 and 6, 4 m wide.
fn arc_road(radius: f64) -> Road {
    // 50 m straight, a 100 m clothoid, then the arc.
    let pts = builtin::integrate_curve(
        |s| ((s - 50.0) / 100.0).clamp(0.0, 1.0) / radius,
        900.0,
        5.0,
    );
    Road::new(
        ReferenceLine::through(&pts).unwrap(),
        vec![Lane::constant(2.0, 4.0), Lane::constant(6.0, 4.0)],
    )
    .unwrap()
}

/// The world model integrated with held inputs (RK4, 5 ms steps).
fn integrate(p: &VehicleParams, x0: &State, inputs: &[Input], dt: f64) -> Vec<State> {
    let h = 0.005;
    let sub = (dt / h).round() as usize;
    let mut x = *x0;
    let mut out = vec![x];
    for u in inputs {
        for _ in 0..sub {
            let add = |a: &State, b: &State, c: f64| {
                let mut r = *a;
                for i in 0..vehicle::NX {
                    r[i] += c * b[i];
                }
                r
            };
            let k1 = vehicle::derivative(p, &x, u);
            let k2 = vehicle::derivative(p, &add(&x, &k1, 0.5 * h), u);
            let k3 = vehicle::derivative(p, &add(&x, &k2, 0.5 * h), u);
            let k4 = vehicle::derivative(p, &add(&x, &k3, h), u);
            for i in 0..vehicle::NX {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        out.push(x);
    }
    out
}

/// The error of the straightened frame at the smallest radius accepted: lane keeping at
/// 30 m/s in the lane 6 m left of (inside) a 250 m arc, planned in the frame as the straight
/// road's lane keeping, mapped back, and the world model integrated with the mapped inputs.
#[test]
fn the_error_of_the_straightened_frame_at_the_smallest_radius_accepted() {
    let p = VehicleParams::default();
    assert_eq!(MIN_RADIUS, 250.0);
    let road = arc_road(MIN_RADIUS);
    let frame = RoadFrame::new(road.clone()).unwrap();
    let (n, dt, v) = (20, 0.5, 30.0);
    let s0 = 200.0;
    // The straight road's lane keeping in the frame: constant station rate, no steering.
    let states: Vec<State> = (0..=n)
        .map(|k| {
            let mut y = [0.0; vehicle::NX];
            y[X] = s0 + v * dt * k as f64;
            y[Y] = 6.0;
            y[VX] = v;
            y
        })
        .collect();
    let inputs: Vec<Input> = vec![[0.0, 0.0]; n];
    let x0 = frame.state_to_world(&p, &states[0], 0.0);
    let (ws, wu) = frame.plan_to_world(&p, &x0, &states, &inputs, dt);
    // On the lane centre, in the world.
    let mut cross = 0.0f64;
    for x in &ws {
        let f = road.to_frenet([x[X], x[Y]]);
        cross = cross.max((f.d - 6.0).abs());
    }
    assert!(
        cross < 1e-6,
        "mapped states off the lane centre by {cross} m"
    );
    // The speed is the station rate's share: vx = (1 − κ·d)·ṡ.
    let scale = 1.0 - 6.0 / MIN_RADIUS;
    assert!((ws[5][VX] - v * scale).abs() < 1e-3, "{}", ws[5][VX]);
    // The world model with the mapped inputs from the mapped start.
    let sim = integrate(&p, &x0, &wu, dt);
    let mut along = 0.0f64;
    let mut across = 0.0f64;
    for (a, b) in sim.iter().zip(&ws) {
        let fa = road.to_frenet([a[X], a[Y]]);
        let fb = road.to_frenet([b[X], b[Y]]);
        along = along.max((fa.s - fb.s).abs());
        across = across.max((fa.d - fb.d).abs());
    }
    println!(
        "radius {MIN_RADIUS} m, lane at d = 6 m, 30 m/s: station-rate scale {:.4} ({:.2} %), world model vs mapped plan over {} s: {along:.4} m along, {across:.4} m across",
        scale,
        100.0 * (1.0 - scale),
        n as f64 * dt
    );
    assert!(along < 0.02 && across < 0.02, "{along} {across}");
}

/// A lane change to the outside of a 400 m bend, planned in the frame (the planner's model on
/// the straight road: 28 m/s braking at 0.8 m/s², steering right and back), mapped to the
/// world: the world plan moves as its own states say — each state's velocity carries it
/// across and along the road at the frame plan's rates, so a tracker that follows the
/// positions keeps the headings too (a heading map that left the velocity's direction
/// unstraightened made the world motion 1/(1 − κ·d) faster across the road than the states,
/// and every replanning cycle took that back into the frame as a larger heading) — and the
/// world model driven by the mapped inputs keeps the mapped speeds (the scale `1 − κ·d`
/// changes as the car crosses the road; without that term the speed fell 0.16 m/s behind
/// within 2.5 s).
#[test]
fn a_lane_change_in_a_bend_maps_to_a_world_plan_that_moves_as_its_states_say() {
    let p = VehicleParams::default();
    let radius = 400.0;
    let road = arc_road(radius);
    let frame = RoadFrame::new(road.clone()).unwrap();
    let (n, dt, g) = (12, 0.5, 0.009);
    let mut y0 = [0.0; vehicle::NX];
    y0[X] = 300.0;
    y0[Y] = 6.0;
    y0[VX] = 28.0;
    let inputs: Vec<Input> = (0..n)
        .map(|k| {
            let gamma = match k {
                0 | 1 | 6 | 7 => -g,
                2..=5 => g,
                _ => 0.0,
            };
            [gamma, -0.8]
        })
        .collect();
    let states = integrate(&p, &y0, &inputs, dt);
    let end = states[n];
    assert!(
        (end[Y] - 2.0).abs() < 0.8 && end[DELTA].abs() < 1e-9,
        "the frame plan changes to the right lane: {end:?}"
    );
    assert!((road.reference().point(300.0).curvature - 1.0 / radius).abs() < 1e-6);
    let x0 = frame.state_to_world(&p, &states[0], 0.0);
    let (ws, wu) = frame.plan_to_world(&p, &x0, &states, &inputs, dt);
    let (mut across, mut along) = (0.0f64, 0.0f64);
    for (x, y) in ws.iter().zip(&states) {
        let f = road.to_frenet([x[X], x[Y]]);
        let lp = road.reference().point(f.s);
        let scale = 1.0 - lp.curvature * f.d;
        let (sn, cs) = (x[THETA] - lp.heading).sin_cos();
        let d_dot = x[VX] * sn + x[VY] * cs;
        let s_dot = (x[VX] * cs - x[VY] * sn) / scale;
        let (sf, cf) = y[THETA].sin_cos();
        across = across.max((d_dot - (y[VX] * sf + y[VY] * cf)).abs());
        along = along.max((s_dot - (y[VX] * cf - y[VY] * sf)).abs());
    }
    let sim = integrate(&p, &x0, &wu, dt);
    let (mut speed, mut offset) = (0.0f64, 0.0f64);
    for (a, b) in sim.iter().zip(&ws) {
        speed = speed.max((a[VX] - b[VX]).abs());
        let (fa, fb) = (road.to_frenet([a[X], a[Y]]), road.to_frenet([b[X], b[Y]]));
        offset = offset.max((fa.d - fb.d).abs());
    }
    println!(
        "lane change to the outside of a {radius} m bend over {} s: world states' rates against the frame's {across:.2e} m/s across, {along:.2e} m/s along; world model with the mapped inputs: speed within {speed:.4} m/s, offset within {offset:.3} m",
        n as f64 * dt
    );
    assert!(across < 1e-3 && along < 5e-3, "{across} {along}");
    assert!(speed < 0.02, "{speed}");
}

#[test]
fn a_road_sharper_than_the_smallest_radius_is_refused_naming_it() {
    let e = RoadFrame::new(arc_road(200.0)).unwrap_err().to_string();
    assert!(e.contains("radius") && e.contains("250"), "{e}");
    assert!(RoadFrame::new(arc_road(260.0)).is_ok());
}

/// A car driving along lane `lane_d` from station `s` at `v`, in world coordinates.
fn car_on(road: &Road, id: u64, s: f64, d: f64, v: f64) -> ObstaclePrediction {
    ObstaclePrediction {
        id,
        length: 4.8,
        width: 1.9,
        poses: (0..=20)
            .map(|k| {
                let sk = s + v * 0.5 * k as f64;
                let w = road.to_world(Frenet { s: sk, d });
                [w[0], w[1], road.reference().point(sk).heading]
            })
            .collect(),
        cov: vec![[0.05, 0.0, 0.01]; 21],
    }
}

/// S1 on the first 400 m bend of `e2-curved` (the ego in steady cornering in the left lane,
/// the cars driving along their lanes): both planners plan as on the straight road — the same
/// lane, the same plan in road coordinates — and the world plan follows the bend, checked in
/// the world with rectangles.
#[test]
fn both_planners_plan_on_a_bend_as_on_the_straight_road_and_are_checked_in_the_world() {
    let p = VehicleParams::default();
    let road = builtin::e2_curved();
    let frame = RoadFrame::new(road.clone()).unwrap();
    let s_ego = 330.0; // inside the 400 m left bend (it starts at 300 m)
    assert!((road.reference().point(s_ego).curvature - 1.0 / 400.0).abs() < 1e-5);
    let cars = [
        (1, -15.0, 2.0, 23.0),
        (2, 80.0, 2.0, 25.0),
        (3, 50.0, 6.0, 30.0),
    ];
    let on = |r: &Road| -> Vec<ObstaclePrediction> {
        cars.iter()
            .map(|&(id, ds, d, v)| car_on(r, id, s_ego + ds, d, v))
            .collect()
    };
    let flat = Road::two_lane();
    let (obstacles, flat_obstacles) = (on(&road), on(&flat));
    let mut flat_ego = [0.0; vehicle::NX];
    flat_ego[X] = s_ego;
    flat_ego[Y] = 6.0;
    flat_ego[VX] = 30.0;
    let x0 = frame.state_to_world(&p, &flat_ego, 0.0);
    let settings = PlannerSettings::default();
    let fresh = || -> Vec<Box<dyn MotionPlanner>> {
        vec![
            Box::new(Planner::new(p, PlannerSettings::default()).unwrap()),
            Box::new(BaselinePlanner::new(p, BaselineSettings::default()).unwrap()),
        ]
    };
    let straight = iaplan::scene::Road::two_lane();
    let scene = |ego: State, obstacles| Scene {
        t: 0.0,
        road: &straight,
        ego,
        a_prev: 0.0,
        obstacles,
        desired_speed: 30.0,
        route_lane: Some(0),
    };
    for (k, (mut plain, inner)) in fresh().into_iter().zip(fresh()).enumerate() {
        let want = plain.plan(&scene(flat_ego, &flat_obstacles)).unwrap();
        if k == 0 {
            assert_eq!(want.target_lane, 0, "the IA planner merges right");
        }
        let mut framed = InRoadFrame::new(inner, road.clone(), p, &settings).unwrap();
        let plan = framed.plan(&scene(x0, &obstacles)).unwrap();
        assert_ne!(plan.status, PlanStatus::Fallback, "{:?}", plan.fallback);
        assert_eq!(plan.target_lane, want.target_lane);
        assert_eq!(plan.states[0], x0);
        // In road coordinates the plan is the straight road's.
        let mut hint = Some(s_ego);
        for (x, w) in plan.states.iter().zip(&want.states) {
            let f = frame.state_to_frame(&p, x, hint);
            hint = Some(f[X]);
            assert!(
                (f[X] - w[X]).abs() < 0.1 && (f[Y] - w[Y]).abs() < 0.05,
                "({}, {}) vs ({}, {})",
                f[X],
                f[Y],
                w[X],
                w[Y]
            );
            assert!((f[THETA] - w[THETA]).abs() < 0.01);
        }
        // In the world it turns with the road: at the plan's end (in the bend's exit
        // transition), yaw rate v·κ/(1 − κ·d) more than the straight plan's.
        let end = plan.states[plan.states.len() - 1];
        let f = road.to_frenet([end[X], end[Y]]);
        let kappa = road.reference().point(f.s).curvature;
        assert!(kappa > 1e-4, "{kappa}");
        let want_r = end[VX] * kappa / (1.0 - kappa * f.d) + want.states[want.states.len() - 1][R];
        assert!(
            (end[R] - want_r).abs() < 0.01 * want_r.abs(),
            "{} vs {want_r}",
            end[R]
        );
        // The world check: rectangles clear of the world predictions, on the road.
        assert!(plan.check.collision_free(), "{:?}", plan.check);
        for (k, x) in plan.states.iter().enumerate().skip(1) {
            let e = Rect::ego(&p, x);
            for o in &obstacles {
                let q = o.poses[k];
                let r = Rect {
                    cx: q[0],
                    cy: q[1],
                    heading: q[2],
                    length: o.length,
                    width: o.width,
                };
                assert!(!e.overlaps(&r), "step {k} overlaps car {}", o.id);
            }
        }
    }
}
