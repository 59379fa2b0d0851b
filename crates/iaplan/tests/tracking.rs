//! Closed-loop tracking of the paper's S1 plan: the tracker drives the plant at 10 ms for the
//! plan's 10 s without replanning.
//!
//! Errors are measured independently of the tracker: the planned path is the plan integrated
//! finely (RK4 at 5 ms) with its held inputs, the lateral error is the distance of the CG to
//! that polyline, and the speed error is `vx` against the plan's speed at the same time.

use iaplan::planner::{Plan, Planner, PlannerSettings, Scene};
use iaplan::scene::scenarios::s1;
use iaplan::service::predict;
use iaplan::sim::plant::{Plant, PlantSettings, TyreModel};
use iaplan::tracking::{path, Reference, Tracker, TrackerSettings};
use iaplan::vehicle::{
    integrate_fine, AccelProfile, Input, State, VehicleParams, GAMMA, NX, THETA, VX, X, Y,
};
use std::time::Instant;

const CONTROL_DT: f64 = 0.01;
const FINE_PER_INTERVAL: usize = 100;

fn s1_plan(p: &VehicleParams) -> Plan {
    let snap = s1(p);
    let preds = predict(&snap.vehicles, 20, 0.5);
    let mut planner = Planner::new(*p, PlannerSettings::default()).unwrap();
    planner
        .plan(&Scene {
            t: 0.0,
            road: &snap.road,
            ego: snap.ego,
            a_prev: 0.0,
            obstacles: &preds,
            desired_speed: snap.desired_speed,
            route_lane: snap.route_lane,
        })
        .unwrap()
}

/// The plan as the car would drive it with the plan's own model: states every
/// `dt / FINE_PER_INTERVAL`, from each knot with that interval's input (the acceleration
/// held, or, when the plan's ramps, its value at the middle of each fine step). `inputs`
/// holds the acceleration at each fine state.
struct Truth {
    t0: f64,
    h: f64,
    states: Vec<State>,
    inputs: Vec<Input>,
}

impl Truth {
    fn new(p: &VehicleParams, plan: &Plan) -> Self {
        let h = plan.dt / FINE_PER_INTERVAL as f64;
        let mut states = Vec::new();
        let mut inputs = Vec::new();
        for (k, u) in plan.inputs.iter().enumerate() {
            let mut s = plan.states[k];
            for j in 0..FINE_PER_INTERVAL {
                let t = k as f64 * plan.dt + j as f64 * h;
                states.push(s);
                inputs.push([u[GAMMA], plan.accel.at_time(&plan.inputs, plan.dt, t)]);
                let mid = [
                    u[GAMMA],
                    plan.accel.at_time(&plan.inputs, plan.dt, t + 0.5 * h),
                ];
                s = integrate_fine(p, &s, &mid, h, 1e-3);
            }
        }
        let n = plan.inputs.len();
        states.push(*plan.states.last().unwrap());
        inputs.push([
            plan.inputs[n - 1][GAMMA],
            plan.accel.at_knot(&plan.inputs, n),
        ]);
        Self {
            t0: plan.t,
            h,
            states,
            inputs,
        }
    }

    fn at(&self, t: f64) -> (State, Input) {
        let f = ((t - self.t0) / self.h).clamp(0.0, (self.states.len() - 1) as f64);
        let i = (f.floor() as usize).min(self.states.len() - 2);
        let w = f - i as f64;
        let mut s = [0.0; NX];
        for j in 0..NX {
            s[j] = self.states[i][j] + w * (self.states[i + 1][j] - self.states[i][j]);
        }
        (s, self.inputs[i])
    }

    /// Distance of (x, y) to the path polyline, continued straight for 20 m past its end
    /// along the last heading (so a car slightly ahead of the plan at 10 s is not measured
    /// against the end point).
    fn distance(&self, x: f64, y: f64) -> f64 {
        let mut best = f64::INFINITY;
        let last = self.states[self.states.len() - 1];
        let mut ext = last;
        ext[X] += 20.0 * last[THETA].cos();
        ext[Y] += 20.0 * last[THETA].sin();
        let tail = [last, ext];
        for w in self.states.windows(2).chain(std::iter::once(&tail[..])) {
            let (ax, ay, bx, by) = (w[0][X], w[0][Y], w[1][X], w[1][Y]);
            let (dx, dy) = (bx - ax, by - ay);
            let l2 = dx * dx + dy * dy;
            let s = if l2 > 0.0 {
                (((x - ax) * dx + (y - ay) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            best = best.min((x - ax - s * dx).hypot(y - ay - s * dy));
        }
        best
    }
}

#[derive(Debug, Default)]
struct Run {
    /// Max lateral / speed error over the whole run, and over its last `tail` seconds.
    max_ey: f64,
    max_ev: f64,
    tail_ey: f64,
    tail_ev: f64,
    /// Largest change of the command between consecutive steps.
    max_dgamma: f64,
    max_da: f64,
    commands: Vec<Input>,
    us_per_call: f64,
}

#[derive(Clone, Copy, PartialEq)]
enum Refs {
    /// The plan as planned, for the whole run.
    Fixed,
    /// Replaced every 0.1 s by the same trajectory re-sampled from the current time.
    Replaced,
}

fn run(
    p: &VehicleParams,
    plan: &Plan,
    truth: &Truth,
    tyre: TyreModel,
    offset: (f64, f64),
    refs: Refs,
    tail: f64,
) -> Run {
    let plant = Plant::new(
        *p,
        PlantSettings {
            tyre,
            ..Default::default()
        },
    )
    .unwrap();
    let mut tracker = Tracker::new(p, TrackerSettings::default()).unwrap();
    let mut x = plan.states[0];
    x[Y] += offset.0;
    x[VX] += offset.1;
    let t_end = plan.t + plan.dt * plan.inputs.len() as f64;
    let steps = ((t_end - plan.t) / CONTROL_DT).round() as usize;
    let mut out = Run::default();
    let (mut rs, mut ri) = (plan.states.clone(), plan.inputs.clone());
    let mut r_t0 = plan.t;
    let mut r_accel = plan.accel;
    let mut r_dt = plan.dt;
    let mut spent = 0.0;
    for k in 0..=steps {
        let t = plan.t + k as f64 * CONTROL_DT;
        // Errors of the true state against the planned trajectory.
        let ey = truth.distance(x[X], x[Y]);
        let ev = (x[VX] - truth.at(t).0[VX]).abs();
        out.max_ey = out.max_ey.max(ey);
        out.max_ev = out.max_ev.max(ev);
        if t >= t_end - tail - 1e-9 {
            out.tail_ey = out.tail_ey.max(ey);
            out.tail_ev = out.tail_ev.max(ev);
        }
        if k == steps {
            break;
        }
        // (Replanned references keep at least one whole interval inside the plan's horizon.)
        if refs == Refs::Replaced && k % 10 == 0 && k > 0 && t + plan.dt <= t_end + 1e-9 {
            // A newer plan that agrees with the old one: the same trajectory from now on, on
            // knots 0.1 s apart, which include the old ones (so the acceleration's steps, or
            // a ramping acceleration's kinks, stay where they were).
            r_t0 = t;
            r_dt = plan.dt / 5.0;
            rs.clear();
            ri.clear();
            let mut j = 0;
            while r_t0 + j as f64 * r_dt <= t_end + 1e-9 {
                let (s, u) = truth.at(r_t0 + j as f64 * r_dt);
                rs.push(s);
                ri.push(u);
                j += 1;
            }
            if let AccelProfile::Ramp { .. } = plan.accel {
                // Each knot's acceleration ends the interval before it.
                r_accel = AccelProfile::Ramp { start: ri[0][1] };
                for j in 0..ri.len() - 1 {
                    ri[j][1] = ri[j + 1][1];
                }
            }
            ri.truncate(rs.len() - 1);
        }
        let r = Reference {
            t0: r_t0,
            dt: r_dt,
            states: &rs,
            inputs: &ri,
            accel: r_accel,
        };
        let start = Instant::now();
        let u = tracker.command(t, &x, &r);
        spent += start.elapsed().as_secs_f64();
        if let Some(prev) = out.commands.last() {
            out.max_dgamma = out.max_dgamma.max((u[GAMMA] - prev[GAMMA]).abs());
            out.max_da = out.max_da.max((u[1] - prev[1]).abs());
        }
        out.commands.push(u);
        x = plant.step(&x, &u, CONTROL_DT);
    }
    out.us_per_call = spent / steps as f64 * 1e6;
    out
}

fn setup() -> (VehicleParams, Plan, Truth) {
    let p = VehicleParams::default();
    let plan = s1_plan(&p);
    let truth = Truth::new(&p, &plan);
    (p, plan, truth)
}

#[test]
fn interpolated_reference_matches_the_plan_trajectory() {
    let (p, plan, truth) = setup();
    let r = Reference {
        t0: plan.t,
        dt: plan.dt,
        states: &plan.states,
        inputs: &plan.inputs,
        accel: plan.accel,
    };
    let mut worst: f64 = 0.0;
    let mut worst_v: f64 = 0.0;
    for (i, s) in truth.states.iter().enumerate() {
        let t = truth.t0 + i as f64 * truth.h;
        let smp = path::sample(&p, &r, t);
        worst = worst.max((smp.x[X] - s[X]).hypot(smp.x[Y] - s[Y]));
        worst_v = worst_v.max((smp.x[VX] - s[VX]).abs());
    }
    println!(
        "Hermite reference vs fine integration: position {worst:.2e} m, speed {worst_v:.2e} m/s"
    );
    assert!(worst < 5e-3 && worst_v < 1e-2, "{worst} {worst_v}");
}

#[test]
fn follows_s1_plan_linear_and_fiala() {
    let (p, plan, truth) = setup();
    for (name, tyre) in [
        ("linear", TyreModel::Linear),
        ("fiala mu=1.0", TyreModel::Fiala { mu: 1.0 }),
    ] {
        let r = run(&p, &plan, &truth, tyre, (0.0, 0.0), Refs::Fixed, 10.0);
        println!(
            "S1 {name}: max lateral error {:.3} m, max speed error {:.3} m/s, \
             max |Δγ| {:.4} rad/s, max |Δa| {:.3} m/s² per step, command {:.2} µs/call",
            r.max_ey, r.max_ev, r.max_dgamma, r.max_da, r.us_per_call
        );
        assert!(r.max_ey < 0.2, "{name}: lateral {}", r.max_ey);
        assert!(r.max_ev < 0.5, "{name}: speed {}", r.max_ev);
    }
}

#[test]
fn converges_from_an_initial_offset() {
    let (p, plan, truth) = setup();
    for (name, tyre) in [
        ("linear", TyreModel::Linear),
        ("fiala mu=1.0", TyreModel::Fiala { mu: 1.0 }),
    ] {
        for offset in [(0.5, 1.0), (-0.5, -1.0)] {
            let r = run(&p, &plan, &truth, tyre, offset, Refs::Fixed, 5.0);
            println!(
                "S1 {name} from offset {offset:?}: max lateral {:.3} m, max speed {:.3} m/s; \
                 last 5 s: lateral {:.3} m, speed {:.3} m/s",
                r.max_ey, r.max_ev, r.tail_ey, r.tail_ev
            );
            assert!(r.max_ey < 0.5 + 0.15, "{name}: {}", r.max_ey);
            assert!(r.max_ev < 1.0 + 0.3, "{name}: {}", r.max_ev);
            assert!(r.tail_ey < 0.02, "{name}: {}", r.tail_ey);
            assert!(r.tail_ev < 0.05, "{name}: {}", r.tail_ev);
        }
    }
}

#[test]
fn replacing_the_reference_does_not_make_the_command_jump() {
    let (p, plan, truth) = setup();
    for tyre in [TyreModel::Linear, TyreModel::Fiala { mu: 1.0 }] {
        let fixed = run(&p, &plan, &truth, tyre, (0.0, 0.0), Refs::Fixed, 10.0);
        let repl = run(&p, &plan, &truth, tyre, (0.0, 0.0), Refs::Replaced, 10.0);
        let mut max_diff = [0.0f64; 2];
        for (a, b) in fixed.commands.iter().zip(&repl.commands) {
            for i in 0..2 {
                max_diff[i] = max_diff[i].max((a[i] - b[i]).abs());
            }
        }
        println!(
            "replaced every 0.1 s: max lateral {:.3} m, speed {:.3} m/s; max step change \
             |Δγ| {:.4} (fixed {:.4}) rad/s, |Δa| {:.3} (fixed {:.3}) m/s²; \
             max difference from the fixed run γ {:.4} rad/s, a {:.3} m/s²",
            repl.max_ey,
            repl.max_ev,
            repl.max_dgamma,
            fixed.max_dgamma,
            repl.max_da,
            fixed.max_da,
            max_diff[0],
            max_diff[1]
        );
        assert!(repl.max_ey < 0.2 && repl.max_ev < 0.5);
        assert!(repl.max_dgamma <= fixed.max_dgamma * 1.5 + 0.005);
        assert!(repl.max_da <= fixed.max_da * 1.5 + 0.02);
        // The re-sampled plan is not exactly the old one: its held steering rates are taken at
        // the new knot times, so the old plan's rate switches fall inside its intervals and
        // its δ knots are joined by a different cubic. That moves the steering-rate
        // feed-forward by up to the size of one switch of the plan's γ (≈ 0.04 rad/s here).
        assert!(max_diff[0] < 0.1 && max_diff[1] < 0.05, "{max_diff:?}");
    }
}

#[test]
fn reset_and_bad_settings() {
    let p = VehicleParams::default();
    let bad = TrackerSettings {
        lqr_r: 0.0,
        ..Default::default()
    };
    assert!(Tracker::new(&p, bad).is_err());
    let bad = TrackerSettings {
        lqr_q: [0.0, 1.0, 1.0, 1.0, 1.0],
        ..Default::default()
    };
    assert!(Tracker::new(&p, bad).is_err());
    let start = Instant::now();
    let mut tr = Tracker::new(&p, TrackerSettings::default()).unwrap();
    let (iters, len) = tr.gain_table_cost();
    println!(
        "gain table: {len} speeds, {iters} Riccati iterations, built in {:.1} ms",
        start.elapsed().as_secs_f64() * 1e3
    );
    for v in [5.0, 15.0, 30.0, 45.0] {
        println!("K({v} m/s) = {:?}", tr.lqr_gain(v));
    }
    // An empty reference brakes gently and holds the steering.
    let x = [0.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0];
    let u = tr.command(
        0.0,
        &x,
        &Reference {
            t0: 0.0,
            dt: 0.5,
            states: &[],
            inputs: &[],
            accel: AccelProfile::Held,
        },
    );
    assert_eq!(u, [0.0, p.a_min]);
    // A car behind a straight reference accelerates; reset clears the integrators, so the
    // first command after it is the same as a fresh tracker's.
    let states: Vec<State> = (0..=20)
        .map(|k| [20.0 * 0.5 * k as f64 + 1.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0])
        .collect();
    let inputs = vec![[0.0, 0.0]; 20];
    let r = Reference {
        t0: 0.0,
        dt: 0.5,
        states: &states,
        inputs: &inputs,
        accel: AccelProfile::Held,
    };
    let first = tr.command(0.0, &x, &r);
    assert!(first[1] > 0.0 && first[1] < p.a_max, "{first:?}");
    for k in 1..100 {
        tr.command(k as f64 * 0.01, &x, &r);
    }
    assert!(tr.command(1.0, &x, &r)[1] > first[1]);
    tr.reset();
    let mut fresh = Tracker::new(&p, TrackerSettings::default()).unwrap();
    assert_eq!(tr.command(1.0, &x, &r), fresh.command(1.0, &x, &r));
}
