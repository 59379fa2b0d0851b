//! The discrete vehicle map against the fine-step reference integrator.

use iaplan::vehicle::{
    integrate_fine, lateral_accel, slip_angles, step, step_jacobian, substeps_for, Discretisation,
    Input, State, VehicleParams, R, THETA, VX, VY, X, Y,
};

const DT: f64 = 0.5;
const N: usize = 20;
const H_REF: f64 = 1e-3;
const LANE: f64 = 3.5;
const T_LC: f64 = 4.0;

/// Steady-state lateral-acceleration gain a_y/δ = vx²/(L + K·vx²) (small-angle), used only
/// to size the steering amplitude so that each lane change moves about one lane.
fn lateral_gain(p: &VehicleParams, vx: f64) -> f64 {
    let l = p.wheelbase();
    let k = p.mass / l * (p.l2 / (2.0 * p.c_af) - p.l1 / (2.0 * p.c_ar));
    vx * vx / (l + k * vx * vx)
}

const ACCEL_AMPL: f64 = 0.6;
const T_ACC: f64 = 10.0;

fn accel_at(t: f64) -> f64 {
    ACCEL_AMPL * (2.0 * std::f64::consts::PI * t / T_ACC).sin()
}

/// Speed the acceleration profile alone gives at time t (ignores r·vy, which is tiny).
fn speed_at(vx0: f64, t: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI / T_ACC;
    vx0 + ACCEL_AMPL / w * (1.0 - (w * t).cos())
}

/// Test manoeuvre: a lane change to the left over t ∈ [1, 5] s and back over [5.5, 9.5] s
/// (steering angle a full sine period each, piecewise linear between the 0.5 s breakpoints,
/// i.e. the steering rate is held per interval), with the amplitude sized from the
/// steady-state gain at the speed in the middle of each lane change; plus a sinusoidal
/// acceleration (speed up, then brake, peak ±0.6 m/s²) that keeps vx ≥ vx0.
fn manoeuvre(p: &VehicleParams, vx0: f64) -> Vec<Input> {
    let w = 2.0 * std::f64::consts::PI / T_LC;
    let amp = |t_mid: f64| LANE * w * T_LC / (lateral_gain(p, speed_at(vx0, t_mid)) * T_LC * T_LC);
    let (d1, d2) = (amp(3.0), amp(7.5));
    let delta_at = |t: f64| -> f64 {
        if (1.0..=5.0).contains(&t) {
            d1 * (w * (t - 1.0)).sin()
        } else if (5.5..=9.5).contains(&t) {
            -d2 * (w * (t - 5.5)).sin()
        } else {
            0.0
        }
    };
    (0..N)
        .map(|k| {
            let t0 = k as f64 * DT;
            let t1 = t0 + DT;
            let gamma = (delta_at(t1) - delta_at(t0)) / DT;
            [gamma, accel_at(t0 + 0.5 * DT)]
        })
        .collect()
}

fn initial(vx0: f64) -> State {
    [0.0, 0.0, 0.0, 0.0, vx0, 0.0, 0.0]
}

/// Max position error of `substeps` RK4 substeps per interval vs the reference, plus the
/// reference trajectory at the interval ends.
fn run(p: &VehicleParams, vx0: f64, substeps: usize) -> (f64, Vec<State>) {
    let d = Discretisation { dt: DT, substeps };
    let us = manoeuvre(p, vx0);
    let mut xd = initial(vx0);
    let mut xr = initial(vx0);
    let mut worst: f64 = 0.0;
    let mut refs = vec![xr];
    for u in &us {
        xd = step(p, &d, &xd, u);
        xr = integrate_fine(p, &xr, u, DT, H_REF);
        worst = worst.max((xd[X] - xr[X]).hypot(xd[Y] - xr[Y]));
        refs.push(xr);
    }
    (worst, refs)
}

const SPEEDS: [f64; 5] = [5.0, 10.0, 20.0, 30.0, 40.0];

#[test]
fn manoeuvre_is_physically_sensible() {
    let p = VehicleParams::default();
    for vx0 in SPEEDS {
        let us = manoeuvre(&p, vx0);
        let mut x = initial(vx0);
        let mut max_abs_y: f64 = 0.0;
        let mut max_slip: f64 = 0.0;
        for u in &us {
            // Check inside the interval too, every 10 ms.
            for _ in 0..50 {
                x = integrate_fine(&p, &x, u, DT / 50.0, H_REF);
                let [af, ar] = slip_angles(&p, &x);
                max_slip = max_slip.max(af.abs()).max(ar.abs());
                max_abs_y = max_abs_y.max(x[Y].abs());
                // The front tyre's longitudinal force component costs a little speed while
                // steering (at most a few cm/s here).
                assert!(
                    x[VX] >= p.vx_min - 0.05 && x[VX] >= vx0 - 0.05,
                    "vx0 {vx0}: vx {}",
                    x[VX]
                );
                assert!(lateral_accel(&p, &x).abs() < p.rollover_limit());
            }
            assert!(u[0].abs() < p.gamma_max && u[1].abs() <= p.a_max);
        }
        assert!(
            max_slip < p.alpha_f_max.min(p.alpha_r_max),
            "vx0 {vx0}: slip {max_slip}"
        );
        // Roughly one lane out and back.
        assert!(
            (2.5..5.0).contains(&max_abs_y),
            "vx0 {vx0}: max |y| {max_abs_y}"
        );
        // Lane-change-sized lateral motion (at 5 m/s the speed changes by up to 40 %, so the
        // return manoeuvre overshoots; it stays within a lane width either side).
        assert!(x[Y].abs() < 3.5, "vx0 {vx0}: final y {}", x[Y]);
        assert!(
            x[THETA].abs() < 0.15,
            "vx0 {vx0}: final heading {}",
            x[THETA]
        );
        println!("vx0 {vx0}: max |y| {max_abs_y:.2} m, final y {:.2} m, max slip {max_slip:.4} rad, final vx {:.2}", x[Y], x[VX]);
    }
}

#[test]
fn discrete_map_matches_fine_reference_within_1cm() {
    let p = VehicleParams::default();
    for vx0 in SPEEDS {
        let m = substeps_for(&p, vx0, DT);
        let (worst, _) = run(&p, vx0, m);
        assert!(
            worst < 0.01,
            "vx0 {vx0}: m = {m}, max position error {worst} m"
        );
    }
}

#[test]
fn nlp_map_with_substeps_from_each_interval_start_matches_fine_reference_within_1cm() {
    // The formulation picks each interval's substeps from the speed it starts at
    // (`IaProblem::discretisation_at`), not from the lowest speed reachable from x_0. Braking
    // from each speed at up to 1.8 m/s² (to the 5 m/s floor) through the two lane changes
    // crosses every substep count on the way down.
    use iaplan::formulation::{FormulationSettings, IaProblem, PlanRequest, NX as NNX};
    use iaplan::scene::RoadEdges;
    use iaplan_optim::Ocp;
    let p = VehicleParams::default();
    for vx0 in [12.0, 20.0, 30.0, 40.0] {
        let fs = FormulationSettings::default();
        let v_pre = vec![vx0; N + 1];
        let problem = IaProblem::new(
            &p,
            &fs,
            &PlanRequest {
                x0: initial(vx0),
                a_prev: 0.0,
                v_pre: &v_pre,
                y_target: 0.0,
                road: RoadEdges {
                    y_min: -10.0,
                    y_max: 10.0,
                },
                obstacles: &[],
            },
        )
        .unwrap();
        let mut us = manoeuvre(&p, vx0);
        let (mut xd, mut xr) = ([0.0; NNX], initial(vx0));
        xd[..7].copy_from_slice(&xr);
        let (mut worst, mut fewer) = (0.0f64, false);
        for (k, u) in us.iter_mut().enumerate() {
            let t = k as f64 * DT;
            u[1] = if xr[VX] > p.vx_min + 1.0 {
                -1.2 - accel_at(t).abs()
            } else {
                0.0
            };
            let used = problem.discretisation_at(k, xd[VX]).substeps;
            let bound = problem.discretisation(k).substeps;
            assert!(used <= bound, "vx0 {vx0}, k {k}: {used} > {bound}");
            fewer |= used < bound;
            let mut next = [0.0; NNX];
            // The NLP's acceleration ramps from the previous input's (`a_prev` = 0 first)
            // to this one's (`FormulationSettings::continuous_accel`); so does the
            // reference, held at its midpoint value over each of 200 pieces.
            let a_start = xd[iaplan::formulation::A_PREV];
            problem.dynamics(k, &xd, u, &mut next, None);
            xd = next;
            assert!(fs.continuous_accel);
            const PIECES: usize = 200;
            for q in 0..PIECES {
                let w = (q as f64 + 0.5) / PIECES as f64;
                let um = [u[0], a_start + (u[1] - a_start) * w];
                xr = integrate_fine(&p, &xr, &um, DT / PIECES as f64, H_REF);
            }
            worst = worst.max((xd[X] - xr[X]).hypot(xd[Y] - xr[Y]));
        }
        assert!(worst < 0.01, "vx0 {vx0}: max position error {worst} m");
        assert!(fewer, "vx0 {vx0}: never fewer substeps than from x_0");
        println!(
            "vx0 {vx0}: end speed {:.1} m/s, max position error {worst:.2e} m",
            xr[VX]
        );
    }
}

#[test]
fn one_rk4_step_per_interval_fails_the_accuracy_target() {
    // Guards the test itself: the manoeuvre must be demanding enough to reject a naive
    // discretisation at low and medium speed.
    let p = VehicleParams::default();
    for vx0 in [5.0, 10.0, 20.0] {
        let (worst, _) = run(&p, vx0, 1);
        assert!(
            worst.is_nan() || worst >= 0.01,
            "vx0 {vx0}: single step error {worst}"
        );
    }
}

#[test]
fn free_response_decays_at_every_speed() {
    let p = VehicleParams::default();
    for vx in [5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 45.0] {
        let d = Discretisation::for_speed(&p, vx, DT);
        let mut x: State = [0.0, 0.0, 0.0, 0.0, vx, 0.3, 0.1];
        let e0 = x[VY].hypot(x[R]);
        let mut prev = e0;
        for k in 0..N {
            x = step(&p, &d, &x, &[0.0, 0.0]);
            let e = x[VY].hypot(x[R]);
            assert!(
                e.is_finite() && e <= prev * 1.0001 + 1e-12,
                "vx {vx} step {k}: {e} > {prev}"
            );
            prev = e;
        }
        assert!(
            prev < 1e-3 * e0,
            "vx {vx}: did not decay, |(vy, r)| = {prev}"
        );
        assert!((x[VX] - vx).abs() < 0.1 && x[VX].is_finite());
    }
}

#[test]
fn too_few_substeps_diverge_at_low_speed() {
    // Guards the stability test: with a step beyond RK4's stability limit the same free
    // response blows up.
    let p = VehicleParams::default();
    let d = Discretisation {
        dt: DT,
        substeps: 10,
    };
    let mut x: State = [0.0, 0.0, 0.0, 0.0, 5.0, 0.3, 0.1];
    for _ in 0..N {
        x = step(&p, &d, &x, &[0.0, 0.0]);
    }
    assert!(
        x[VY].hypot(x[R]).is_nan() || x[VY].hypot(x[R]) >= 1.0,
        "{x:?}"
    );
}

/// Measurement behind the substep rule (module docs of `iaplan::vehicle`):
/// `cargo test --release -p iaplan --test vehicle_discretisation -- --ignored --nocapture`
#[test]
#[ignore = "measurement, prints a table"]
fn print_error_table() {
    let p = VehicleParams::default();
    for vx0 in SPEEDS {
        let chosen = substeps_for(&p, vx0, DT);
        let mut line = format!("vx0 {vx0:>4}: chosen m = {chosen:>2} |");
        for m in [1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 23, 30, 34, 40, 46, 60] {
            let (e, _) = run(&p, vx0, m);
            line += &format!(" m{m}:{e:.1e}");
        }
        let (e, _) = run(&p, vx0, chosen);
        line += &format!(" | chosen err {e:.2e}");
        println!("{line}");
    }
}

#[test]
#[ignore = "timing, run in release"]
fn time_step_jacobian() {
    let p = VehicleParams::default();
    let x: State = [1.0, 2.0, 0.1, 0.02, 30.0, 0.1, 0.02];
    let u: Input = [0.05, 0.5];
    for m in [6, 8, 23, 46] {
        let d = Discretisation {
            dt: DT,
            substeps: m,
        };
        let n = 200_000 / m;
        let mut acc = 0.0;
        let t = std::time::Instant::now();
        for i in 0..n {
            let mut xi = x;
            xi[VY] += 1e-9 * i as f64;
            let (s, j) = step_jacobian(&p, &d, std::hint::black_box(&xi), &u);
            acc += s[0] + j[5][5];
        }
        let ns_j = t.elapsed().as_nanos() as f64 / n as f64;
        let t = std::time::Instant::now();
        for i in 0..n {
            let mut xi = x;
            xi[VY] += 1e-9 * i as f64;
            acc += step(&p, &d, std::hint::black_box(&xi), &u)[0];
        }
        let ns_s = t.elapsed().as_nanos() as f64 / n as f64;
        println!("substeps {m:>2}: step_jacobian {ns_j:.0} ns, step {ns_s:.0} ns ({acc:.1})");
    }
}
