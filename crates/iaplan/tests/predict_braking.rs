//! The GP predictor's hard-braking and standstill tests (`predict::gp::hard_braking`,
//! `GpParams::brake_accel`, on by default): a car that brakes hard is predicted to stop
//! where it will, a stopped car to stay, and neither normal braking nor perception noise sets
//! them off.

use iaplan::predict::{GpParams, ObstaclePrediction, Predictor};
use iaplan::scene::generate::SplitMix64;
use iaplan::scene::ObservedVehicle;

const N: usize = 20;
const DT: f64 = 0.5;
const H: f64 = 0.1;

fn gauss(rng: &mut SplitMix64) -> f64 {
    let u1 = rng.uniform(f64::MIN_POSITIVE, 1.0);
    let u2 = rng.uniform(0.0, 1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn car(x: f64, speed: f64) -> ObservedVehicle {
    ObservedVehicle {
        id: 3,
        x,
        y: 2.0,
        heading: 0.0,
        speed,
        length: 4.8,
        width: 1.9,
    }
}

/// The tests on (the default, 4 m/s²) and off.
fn predictors() -> (Predictor, Predictor) {
    let off = GpParams {
        brake_accel: 0.0,
        ..GpParams::default()
    };
    assert_eq!(GpParams::default().brake_accel, 4.0);
    (
        Predictor::new(GpParams::default()).unwrap(),
        Predictor::new(off).unwrap(),
    )
}

/// Exact motion: 25 m/s until `t_b`, then braking at `decel` to a stop.
fn truth(t: f64, t_b: f64, decel: f64) -> (f64, f64) {
    let v0 = 25.0;
    if t <= t_b {
        return (v0 * t, v0);
    }
    let tau = (t - t_b).min(v0 / decel);
    (
        v0 * t_b + v0 * tau - 0.5 * decel * tau * tau,
        v0 - decel * tau,
    )
}

fn last_x(p: &ObstaclePrediction) -> f64 {
    p.poses[N][0]
}

#[test]
fn a_car_braking_hard_is_predicted_to_stop_where_it_will() {
    let (mut on, mut off) = predictors();
    let t_b = 3.0;
    let stop_x = truth(100.0, t_b, 8.0).0;
    // Observed up to two samples after the braking began.
    for i in 0..=32 {
        let t = i as f64 * H;
        let (x, v) = truth(t, t_b, 8.0);
        on.observe(t, &[car(x, v)]);
        off.observe(t, &[car(x, v)]);
    }
    let (p_on, p_off) = (&on.predict(N, DT)[0], &off.predict(N, DT)[0]);
    assert!(
        (last_x(p_on) - stop_x).abs() < 0.5,
        "predicted stop at {:.2} m, the car stops at {stop_x:.2} m",
        last_x(p_on)
    );
    // Every predicted pose is where the car will be.
    for (k, pose) in p_on.poses.iter().enumerate() {
        let x = truth(3.2 + k as f64 * DT, t_b, 8.0).0;
        assert!(
            (pose[0] - x).abs() < 0.5,
            "step {k}: {:.2} against {x:.2}",
            pose[0]
        );
    }
    // The GP alone carries the car on far beyond its stop (what this test guards).
    let x2 = truth(3.2 + 2.0, t_b, 8.0).0;
    assert!(
        p_off.poses[4][0] > x2 + 10.0,
        "GP alone at 2 s: {:.2} against the truth {x2:.2}",
        p_off.poses[4][0]
    );
}

#[test]
fn a_stopped_car_stays_where_it_is() {
    let (mut on, mut off) = predictors();
    let t_b = 2.0;
    let mut t_end = 0.0;
    for i in 0..=70 {
        let t = i as f64 * H;
        let (x, v) = truth(t, t_b, 8.0);
        on.observe(t, &[car(x, v)]);
        off.observe(t, &[car(x, v)]);
        t_end = t;
    }
    // Stopped at 5.125 s; observed until 7 s.
    let stop_x = truth(t_end, t_b, 8.0).0;
    let p_on = &on.predict(N, DT)[0];
    for pose in &p_on.poses {
        assert!(
            (pose[0] - stop_x).abs() < 0.05,
            "{:.3} against {stop_x:.3}",
            pose[0]
        );
    }
    // The GP alone rebounds: its smooth acceleration after the stop drives the car off
    // again, or back.
    let p_off = &off.predict(N, DT)[0];
    let moved = p_off
        .poses
        .iter()
        .map(|p| (p[0] - stop_x).abs())
        .fold(0.0, f64::max);
    assert!(
        moved > 1.0,
        "GP alone moves the stopped car by {moved:.2} m at most"
    );
}

#[test]
fn normal_braking_leaves_the_gp_prediction_alone() {
    // 2 m/s², the hardest braking of normal driving, observed exactly for 2 s.
    let (mut on, mut off) = predictors();
    for i in 0..=60 {
        let t = i as f64 * H;
        let (x, v) = truth(t, 4.0, 2.0);
        on.observe(t, &[car(x, v)]);
        off.observe(t, &[car(x, v)]);
        assert_eq!(on.predict(N, DT), off.predict(N, DT), "t = {t:.1}");
    }
}

/// Speed-noise σ of the soak's perception noise (its default).
const SPEED_NOISE: f64 = 0.3;

#[test]
fn perception_noise_seldom_sets_it_off_and_hard_braking_is_still_seen() {
    let mut rng = SplitMix64(11);
    // A cruiser seen through noise for 200 s: cycles whose prediction the tests change.
    let (mut on, mut off) = predictors();
    let (mut changed, mut cycles) = (0, 0);
    for i in 0..2000 {
        let t = i as f64 * H;
        let c = car(
            25.0 * t + 0.5 * gauss(&mut rng),
            25.0 + SPEED_NOISE * gauss(&mut rng),
        );
        on.observe(t, &[c]);
        off.observe(t, &[c]);
        if i >= 30 {
            cycles += 1;
            changed += usize::from(on.predict(N, DT) != off.predict(N, DT));
        }
    }
    let rate = changed as f64 / cycles as f64;
    assert!(
        rate <= 0.005,
        "{changed} of {cycles} noisy cycles changed ({rate:.4})"
    );
    // A car braking at 8 m/s² through the same noise, 100 seeds: seen within 0.5 s (its
    // predicted position 3 s on at least 10 m short of the GP's alone).
    let mut seen = 0;
    for seed in 0..100 {
        let mut rng = SplitMix64(1000 + seed);
        let (mut on, mut off) = predictors();
        let t_b = 3.0;
        let mut hit = false;
        for i in 0..=35 {
            let t = i as f64 * H;
            let (x, v) = truth(t, t_b, 8.0);
            let c = car(x + 0.5 * gauss(&mut rng), v + SPEED_NOISE * gauss(&mut rng));
            on.observe(t, &[c]);
            off.observe(t, &[c]);
            if t > t_b {
                hit |= on.predict(N, DT)[0].poses[6][0] < off.predict(N, DT)[0].poses[6][0] - 10.0;
            }
        }
        seen += usize::from(hit);
    }
    assert!(
        seen >= 95,
        "hard braking seen within 0.5 s in {seen} of 100 noisy runs"
    );
}

#[test]
fn the_settings_are_validated() {
    for (brake_accel, brake_window) in [(f64::NAN, 0.25), (-1.0, 0.25), (4.0, f64::INFINITY)] {
        let p = GpParams {
            brake_accel,
            brake_window,
            ..GpParams::default()
        };
        let e = Predictor::new(p).unwrap_err().to_string();
        assert!(e.contains("brake_"), "{e}");
    }
}
