//! The ego plant: agreement with the planner's model, the Fiala tyre, standstill, actuator
//! limits, low-speed stability.

use iaplan::sim::plant::{Plant, PlantError, PlantSettings, TyreModel};
use iaplan::vehicle::{
    self, Discretisation, State, VehicleParams, DELTA, NX, R, THETA, VX, VY, X, Y,
};

fn plant(tyre: TyreModel) -> Plant {
    Plant::new(
        VehicleParams::default(),
        PlantSettings {
            tyre,
            ..Default::default()
        },
    )
    .unwrap()
}

fn state(vx: f64, delta: f64) -> State {
    [3.0, -1.0, 0.1, delta, vx, 0.0, 0.0]
}

fn pos_err(a: &State, b: &State) -> f64 {
    (a[X] - b[X]).hypot(a[Y] - b[Y])
}

#[test]
fn linear_plant_agrees_with_the_planner_step() {
    let p = VehicleParams::default();
    let pl = plant(TyreModel::Linear);
    let mut worst: f64 = 0.0;
    for &(vx, gamma, a) in &[
        (5.0, 0.05, 1.0),
        (10.0, 0.1, -1.5),
        (20.0, -0.05, 0.5),
        (30.0, 0.02, -2.0),
        (40.0, -0.03, 2.0),
    ] {
        let x = state(vx, 0.01);
        let u = [gamma, a];
        let d = Discretisation::for_speed(&p, vx - 1.0, 0.5);
        let reference = vehicle::step(&p, &d, &x, &u);
        // One call over 0.5 s, and 50 calls of 10 ms.
        let once = pl.step(&x, &u, 0.5);
        let mut many = x;
        for _ in 0..50 {
            many = pl.step(&many, &u, 0.01);
        }
        // The fine reference (RK4 at 0.1 ms): the plant at 10 ms is closer to it than the
        // planner's coarse step is (the step starts off-equilibrium, with δ ≠ 0 and vy = r = 0).
        let fine = vehicle::integrate_fine(&p, &x, &u, 0.5, 1e-4);
        for s in [once, many] {
            let e = pos_err(&s, &reference);
            worst = worst.max(e);
            assert!(e < 1e-3, "vx {vx}: {e}");
            for i in 2..NX {
                let tol = 1e-3 * (1.0 + reference[i].abs());
                assert!((s[i] - reference[i]).abs() < tol, "vx {vx}, state {i}");
                assert!(
                    (s[i] - fine[i]).abs() < 1e-6 * (1.0 + fine[i].abs()),
                    "vx {vx}, {i}"
                );
            }
            assert!(pos_err(&s, &fine) < 1e-6, "vx {vx}");
        }
    }
    println!("linear plant vs vehicle::step over 0.5 s: max position difference {worst:.2e} m");
}

#[test]
fn non_multiple_durations_are_covered_exactly() {
    let pl = plant(TyreModel::Linear);
    let x = state(20.0, 0.0);
    let u = [0.02, 1.0];
    let a = pl.step(&x, &u, 0.025);
    let b = pl.step(&pl.step(&pl.step(&x, &u, 0.01), &u, 0.01), &u, 0.005);
    for i in 0..NX {
        assert!((a[i] - b[i]).abs() < 1e-12, "{i}");
    }
    // Straight acceleration is integrated exactly: vx and x after 0.237 s.
    let s = pl.step(&[0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0], &[0.0, 1.0], 0.237);
    assert!((s[VX] - 10.237).abs() < 1e-12);
    assert!((s[X] - (2.37 + 0.5 * 0.237 * 0.237)).abs() < 1e-10);
    assert_eq!(pl.step(&x, &u, 0.0), x);
    assert_eq!(pl.step(&x, &u, -1.0), x);
}

#[test]
fn fiala_equals_linear_for_small_slip_and_saturates_for_large() {
    let p = VehicleParams::default();
    let mu = 1.0;
    let fiala = TyreModel::Fiala { mu };
    let pl = plant(fiala);
    let [fzf, fzr] = pl.axle_loads();
    assert!((fzf + fzr - p.mass * p.gravity).abs() < 1e-9);
    let c = 2.0 * p.c_af;
    // Small slip: relative difference O(α/α_sl).
    for alpha in [1e-5, -1e-4, 1e-3] {
        let lin = TyreModel::Linear.lateral_force(c, fzf, alpha);
        let f = fiala.lateral_force(c, fzf, alpha);
        let a_sl = 3.0 * mu * fzf / c;
        assert!(
            ((f - lin) / lin).abs() <= 1.01 * alpha.abs() / a_sl,
            "{alpha}"
        );
    }
    // Bounded by μF_z, reached at α_sl, monotone.
    let mut prev = 0.0;
    for i in 0..=400 {
        let alpha = i as f64 * 0.0005;
        let f = fiala.lateral_force(c, fzf, alpha);
        assert!(f <= mu * fzf * (1.0 + 1e-12) && f >= prev - 1e-9, "{alpha}");
        assert_eq!(fiala.lateral_force(c, fzf, -alpha), -f);
        prev = f;
    }
    assert!((fiala.lateral_force(c, fzf, 0.2) - mu * fzf).abs() < 1e-9);

    // In motion: a gentle manoeuvre matches the linear plant; a hard one is limited by friction.
    let lin = plant(TyreModel::Linear);
    let x = state(25.0, 0.0);
    let gentle = [0.002, 0.0];
    let (a, b) = (lin.step(&x, &gentle, 1.0), pl.step(&x, &gentle, 1.0));
    let e = pos_err(&a, &b);
    println!("gentle steer 1 s at 25 m/s: Fiala vs linear {e:.2e} m");
    assert!(e < 5e-3, "{e}");
    let mut s = x;
    let mut max_ay: f64 = 0.0;
    for _ in 0..300 {
        s = pl.step(&s, &[0.5, 0.0], 0.01);
        let d = pl.derivative(&s, &[0.0, 0.0]);
        max_ay = max_ay.max((d[VY] + s[R] * s[VX]).abs());
        assert!(s.iter().all(|v| v.is_finite()));
    }
    println!("hard steer at 25 m/s, Fiala μ = 1: max |a_y| = {max_ay:.2} m/s²");
    assert!(max_ay <= mu * p.gravity * 1.05, "{max_ay}");
    assert!(max_ay > 0.8 * mu * p.gravity, "{max_ay}");
}

#[test]
fn braking_to_standstill_stops_and_stays() {
    let pl = plant(TyreModel::Linear);
    for tyre in [TyreModel::Linear, TyreModel::Fiala { mu: 0.8 }] {
        let pl2 = plant(tyre);
        let mut s = [0.0, 0.0, 0.0, 0.02, 10.0, 0.0, 0.0];
        let mut stopped_at = None;
        for k in 0..500 {
            s = pl2.step(&s, &[0.0, -6.0], 0.01);
            assert!(s.iter().all(|v| v.is_finite()), "{k}: {s:?}");
            assert!(s[VX] >= 0.0, "{k}");
            if s[VX] == 0.0 && stopped_at.is_none() {
                stopped_at = Some(k);
            }
        }
        // 10 m/s at 6 m/s² stops after 1.67 s (plus a little from the turn's drag).
        let k = stopped_at.expect("must stop");
        assert!((160..=175).contains(&k), "{k}");
        let held = pl2.step(&s, &[0.0, -6.0], 2.0);
        assert_eq!(
            (held[X], held[Y], held[VX], held[VY], held[R]),
            (s[X], s[Y], 0.0, 0.0, 0.0)
        );
        // Drives off again with a positive command.
        let go = pl2.step(&s, &[0.0, 1.0], 1.0);
        assert!((go[VX] - 1.0).abs() < 1e-6, "{}", go[VX]);
    }
    // Negative speed in is treated as standstill.
    let s = pl.step(&[0.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0], &[0.0, -1.0], 0.1);
    assert_eq!(s[VX], 0.0);
}

#[test]
fn actuator_limits_are_enforced() {
    let p = VehicleParams::default();
    let pl = plant(TyreModel::Linear);
    assert_eq!(pl.clamp_input(&[10.0, 10.0]), [p.gamma_max, p.a_max]);
    assert_eq!(
        pl.clamp_input(&[-10.0, -10.0]),
        [-p.gamma_max, -p.a_brake_max]
    );
    assert_eq!(pl.clamp_input(&[f64::NAN, f64::NAN]), [0.0, 0.0]);
    let x = state(20.0, 0.0);
    // Acceleration: a_max at most.
    let s = pl.step(&[0.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0], &[0.0, 50.0], 1.0);
    assert!((s[VX] - 20.0 - p.a_max).abs() < 1e-12);
    let s = pl.step(&[0.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0], &[0.0, -50.0], 1.0);
    assert!((s[VX] - 20.0 + p.a_brake_max).abs() < 1e-12);
    // Steering rate γ_max at most; δ saturates at δ_max and stays there.
    let s = pl.step(&x, &[10.0, 0.0], 0.1);
    assert!((s[DELTA] - p.gamma_max * 0.1).abs() < 1e-12);
    let mut s = [0.0, 0.0, 0.0, 0.0, 8.0, 0.0, 0.0];
    for _ in 0..100 {
        s = pl.step(&s, &[10.0, 0.0], 0.01);
        assert!(s[DELTA] <= p.delta_max);
    }
    assert_eq!(s[DELTA], p.delta_max);
    let back = pl.step(&s, &[-1.0, 0.0], 0.1);
    assert!((back[DELTA] - (p.delta_max - 0.1)).abs() < 1e-12);
    // A state beyond the limit is brought back.
    let over = pl.step(&state(20.0, 0.9), &[0.0, 0.0], 0.01);
    assert!(over[DELTA] <= p.delta_max);
}

#[test]
fn stable_at_every_speed_down_to_standstill() {
    let p = VehicleParams::default();
    for tyre in [TyreModel::Linear, TyreModel::Fiala { mu: 1.0 }] {
        let pl = plant(tyre);
        for v0 in [0.0, 0.3, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, 15.0, 45.0] {
            // Weave with the steering while accelerating gently.
            let mut s = [0.0, 0.0, 0.0, 0.0, v0, 0.0, 0.0];
            for k in 0..1000 {
                let g = if (k / 50) % 2 == 0 { 0.2 } else { -0.2 };
                let g = if v0 > 10.0 { 0.05 * g } else { g };
                s = pl.step(&s, &[g, 0.3], 0.01);
                assert!(s.iter().all(|v| v.is_finite()), "{v0} {k}: {s:?}");
                assert!(s[VY].abs() < 5.0 && s[R].abs() < 3.0, "{v0} {k}: {s:?}");
            }
        }
        // Kinematic turning circle at walking pace: radius of the CG ≈ √(l2² + (L/tanδ)²).
        let d = 0.3f64;
        let mut s = [0.0, 0.0, 0.0, d, 0.8, 0.0, 0.0];
        let mut min_y: f64 = 0.0;
        let mut max_y: f64 = 0.0;
        for _ in 0..8000 {
            s = pl.step(&s, &[0.0, 0.0], 0.01);
            min_y = min_y.min(s[Y]);
            max_y = max_y.max(s[Y]);
        }
        let rr = p.wheelbase() / d.tan();
        let rc = rr.hypot(p.l2);
        let diameter = max_y - min_y;
        assert!(
            (diameter - 2.0 * rc).abs() < 0.01,
            "{diameter} vs {}",
            2.0 * rc
        );
        assert!(s[THETA].is_finite());
    }
}

#[test]
fn rejects_bad_settings() {
    let p = VehicleParams::default();
    let e = Plant::new(
        p,
        PlantSettings {
            step_s: 0.0,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(
        e,
        PlantError::InvalidSetting {
            field: "step_s",
            ..
        }
    ));
    let e = Plant::new(
        p,
        PlantSettings {
            tyre: TyreModel::Fiala { mu: -1.0 },
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("mu"), "{e}");
    let bad = VehicleParams { mass: 0.0, ..p };
    assert!(matches!(
        Plant::new(bad, PlantSettings::default()),
        Err(PlantError::Vehicle(_))
    ));
}
