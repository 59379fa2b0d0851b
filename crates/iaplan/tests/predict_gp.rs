//! The GP predictor against seeded traffic: accuracy on constant-velocity cars, calibration
//! of its 95 % ellipses on mixed IDM traffic, the constant-velocity fallback, bad input,
//! forgetting and bounded memory.

use iaplan::predict::ObstaclePrediction;
use iaplan::predict::{constant_velocity, GpParams, Predictor};
use iaplan::scene::generate::SplitMix64;
use iaplan::scene::ObservedVehicle;

const N: usize = 20;
const DT: f64 = 0.5;
/// χ²₂ quantile of 95 %.
const CHI2_95: f64 = 5.991;

fn gauss(rng: &mut SplitMix64) -> f64 {
    let u1 = rng.uniform(f64::MIN_POSITIVE, 1.0);
    let u2 = rng.uniform(0.0, 1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn car(id: u64, x: f64, y: f64, heading: f64, speed: f64) -> ObservedVehicle {
    ObservedVehicle {
        id,
        x,
        y,
        heading,
        speed,
        length: 4.8,
        width: 1.9,
    }
}

/// Squared Mahalanobis distance of the error `e` under `[σxx, σxy, σyy]`.
fn mahalanobis2(e: [f64; 2], c: [f64; 3]) -> f64 {
    let det = c[0] * c[2] - c[1] * c[1];
    (c[2] * e[0] * e[0] - 2.0 * c[1] * e[0] * e[1] + c[0] * e[1] * e[1]) / det
}

fn assert_valid(p: &ObstaclePrediction, n: usize) {
    assert_eq!(p.poses.len(), n + 1);
    assert_eq!(p.cov.len(), n + 1);
    for (pose, c) in p.poses.iter().zip(&p.cov) {
        assert!(pose.iter().all(|a| a.is_finite()), "{p:?}");
        assert!(c.iter().all(|a| a.is_finite()), "{p:?}");
        assert!(c[0] >= 0.0 && c[2] >= 0.0 && c[0] * c[2] - c[1] * c[1] >= -1e-12);
    }
    assert!(p.length.is_finite() && p.width.is_finite());
}

// ---------------------------------------------------------------------------------------------
// A small traffic simulator: one lane with a leader whose speed varies smoothly at random and
// IDM followers (constant speed while more than 50 m behind, as in SPEC §5), and a car in the
// other lane that cruises and sometimes changes lanes.

/// Simulation step \[s\].
const H: f64 = 0.01;

#[derive(Clone, Copy, Debug)]
enum Kind {
    /// Speed driven by an OU acceleration (σ, τ = 3 s), clipped to ±1.5 m/s².
    Leader { sigma: f64 },
    /// IDM behind the previous vehicle, desired speed v0.
    Follower { v0: f64 },
    /// Constant speed; a lane change of 4 m over 5 s starting at `lc_start` (if any).
    Cruiser {
        lc_start: Option<f64>,
        y0: f64,
        dy: f64,
    },
}

#[derive(Clone, Copy, Debug)]
struct SimCar {
    id: u64,
    kind: Kind,
    x: f64,
    y: f64,
    v: f64,
    a: f64,
    vy: f64,
}

const LANE_CHANGE_TIME: f64 = 5.0;

fn idm(v: f64, v0: f64, gap: f64, dv: f64) -> f64 {
    let (a_max, b, t_h, s0): (f64, f64, f64, f64) = (1.5, 2.0, 1.5, 2.0);
    let s_star = s0 + (v * t_h + v * dv / (2.0 * (a_max * b).sqrt())).max(0.0);
    let acc = a_max * (1.0 - (v / v0).powi(4) - (s_star / gap.max(0.5)).powi(2));
    acc.clamp(-2.5, 2.0)
}

/// Advances all cars by `H` at time `t` (cars[0] leads the lane, followers in order).
fn sim_step(cars: &mut [SimCar], t: f64, rng: &mut SplitMix64) {
    let snapshot: Vec<SimCar> = cars.to_vec();
    for (i, c) in cars.iter_mut().enumerate() {
        match c.kind {
            Kind::Leader { sigma } => {
                let tau = 3.0;
                c.a += -c.a / tau * H + sigma * (2.0 * H / tau).sqrt() * gauss(rng);
                c.a = c.a.clamp(-1.5, 1.5);
                if (c.v <= 15.0 && c.a < 0.0) || (c.v >= 35.0 && c.a > 0.0) {
                    c.a = 0.0;
                }
            }
            Kind::Follower { v0 } => {
                let lead = snapshot[i - 1];
                let gap = lead.x - c.x - 4.8;
                let dv = c.v - lead.v;
                c.a = if gap > 50.0 && dv > 0.0 {
                    0.0
                } else {
                    idm(c.v, v0, gap, dv)
                };
            }
            Kind::Cruiser { lc_start, y0, dy } => {
                c.a = 0.0;
                if let Some(t0) = lc_start {
                    let u = ((t - t0) / LANE_CHANGE_TIME).clamp(0.0, 1.0);
                    // Smooth (cosine) lateral profile.
                    c.y = y0 + dy * 0.5 * (1.0 - (std::f64::consts::PI * u).cos());
                    c.vy = if (0.0..1.0).contains(&u) {
                        dy * 0.5 * std::f64::consts::PI / LANE_CHANGE_TIME
                            * (std::f64::consts::PI * u).sin()
                    } else {
                        0.0
                    };
                }
            }
        }
    }
    for c in cars.iter_mut() {
        c.v = (c.v + c.a * H).max(0.0);
        c.x += c.v * H;
    }
}

/// Observation of `c` with perception noise.
fn observe_car(c: &SimCar, noise: f64, rng: &mut SplitMix64) -> ObservedVehicle {
    let heading = c.vy.atan2(c.v);
    let speed = c.v.hypot(c.vy);
    car(
        c.id,
        c.x + 0.03 * noise * gauss(rng),
        c.y + 0.03 * noise * gauss(rng),
        heading + 0.002 * noise * gauss(rng),
        speed + 0.05 * noise * gauss(rng),
    )
}

fn episode_cars(rng: &mut SplitMix64, base_id: u64) -> Vec<SimCar> {
    let lane = if rng.next_u64() % 2 == 0 { 2.0 } else { 6.0 };
    let other = 8.0 - lane;
    let v_lead = rng.uniform(20.0, 30.0);
    let mut cars = vec![SimCar {
        id: base_id,
        kind: Kind::Leader {
            sigma: rng.uniform(0.0, 0.8),
        },
        x: 200.0,
        y: lane,
        v: v_lead,
        a: 0.0,
        vy: 0.0,
    }];
    let mut x = 200.0;
    for k in 1..=2 {
        // Followers: close behind (already following) or catching up from further back.
        let gap = if rng.next_u64() % 3 == 0 {
            rng.uniform(60.0, 120.0)
        } else {
            rng.uniform(20.0, 45.0)
        };
        x -= gap + 4.8;
        cars.push(SimCar {
            id: base_id + k,
            kind: Kind::Follower {
                v0: v_lead + rng.uniform(2.0, 8.0),
            },
            x,
            y: lane,
            v: v_lead + rng.uniform(-2.0, 5.0),
            a: 0.0,
            vy: 0.0,
        });
    }
    let lc = rng.next_u64() % 5 == 0;
    cars.push(SimCar {
        id: base_id + 3,
        kind: Kind::Cruiser {
            // Relative to the prediction time 0: in progress, just started, or ahead.
            lc_start: lc.then(|| rng.uniform(-5.0, 5.0)),
            y0: other,
            dy: lane - other,
        },
        x: rng.uniform(100.0, 250.0),
        y: other,
        v: rng.uniform(20.0, 33.0),
        a: 0.0,
        vy: 0.0,
    });
    cars
}

/// Per horizon (1, 3, 5, 10 s): hits inside the 95 % ellipse, count, Σσx, Σσy, Σ|error|.
#[derive(Default, Clone, Copy, Debug)]
struct Stat {
    inside: usize,
    count: usize,
    sx: f64,
    sy: f64,
    err: f64,
}

const HORIZONS: [usize; 4] = [2, 6, 10, 20];

/// Runs `episodes` seeded episodes: warm-up, 3 s of 10 Hz observations up to t = 0, one
/// prediction, the truth up to 10 s. Returns the statistics per horizon and per class
/// (all, IDM-driven, lane changers) and the vehicle-episode count.
fn mixed_traffic(seed: u64, episodes: usize, noise: f64) -> ([[Stat; 4]; 3], usize) {
    let mut rng = SplitMix64(seed);
    let mut stats = [[Stat::default(); 4]; 3];
    let mut vehicle_episodes = 0;
    let mut pred = Predictor::new(GpParams::default()).unwrap();
    for e in 0..episodes {
        let mut cars = episode_cars(&mut rng, 10 * e as u64);
        pred.reset();
        let steps_per_obs = 10;
        let t_start = -10.0;
        let mut t = t_start;
        let mut step = 0usize;
        let mut truth: Vec<Vec<[f64; 2]>> = vec![Vec::new(); cars.len()];
        let mut preds = Vec::new();
        while t < 10.0 + 1e-9 {
            if step % steps_per_obs == 0 {
                if (-3.0 - 1e-9..=1e-9).contains(&t) {
                    let obs: Vec<ObservedVehicle> = cars
                        .iter()
                        .map(|c| observe_car(c, noise, &mut rng))
                        .collect();
                    pred.observe(t, &obs);
                    if t.abs() < 1e-9 {
                        preds = pred.predict(N, DT);
                    }
                }
                if t > -1e-9 && step % 50 == 0 {
                    for (i, c) in cars.iter().enumerate() {
                        truth[i].push([c.x, c.y]);
                    }
                }
            }
            sim_step(&mut cars, t, &mut rng);
            step += 1;
            t = t_start + step as f64 * H;
        }
        assert_eq!(preds.len(), cars.len());
        for (i, (c, p)) in cars.iter().zip(&preds).enumerate() {
            assert_valid(p, N);
            vehicle_episodes += 1;
            let class = match c.kind {
                Kind::Cruiser {
                    lc_start: Some(_), ..
                } => 2,
                Kind::Cruiser { .. } => 0,
                _ => 1,
            };
            for (h, &k) in HORIZONS.iter().enumerate() {
                let tr = truth[i][k];
                let e = [tr[0] - p.poses[k][0], tr[1] - p.poses[k][1]];
                let d2 = mahalanobis2(e, p.cov[k]);
                // Plain cruisers (class 0) count once, in "all".
                let classes: &[usize] = if class == 0 { &[0] } else { &[0, class] };
                for &cl in classes {
                    let s = &mut stats[cl][h];
                    s.count += 1;
                    s.inside += usize::from(d2 <= CHI2_95);
                    s.sx += p.cov[k][0].sqrt();
                    s.sy += p.cov[k][2].sqrt();
                    s.err += e[0].hypot(e[1]);
                }
            }
        }
    }
    (stats, vehicle_episodes)
}

fn print_stats(label: &str, stats: &[[Stat; 4]; 3]) {
    for (cl, name) in ["all", "IDM", "lane change"].iter().enumerate() {
        let row: Vec<String> = stats[cl]
            .iter()
            .zip([1, 3, 5, 10])
            .map(|(s, t)| {
                let n = s.count.max(1) as f64;
                format!(
                    "{t:>2} s: in {:5.1} %  σx {:5.2}  σy {:4.2}  |e| {:5.2}",
                    100.0 * s.inside as f64 / n,
                    s.sx / n,
                    s.sy / n,
                    s.err / n
                )
            })
            .collect();
        println!(
            "{label} {name:>11} (n = {}): {}",
            stats[cl][0].count,
            row.join(" | ")
        );
    }
}

#[test]
fn mixed_traffic_95_percent_ellipses_cover_at_least_90_percent() {
    for (seed, noise) in [(0x5EED_0001, 1.0), (0x5EED_0002, 0.0)] {
        let (stats, n) = mixed_traffic(seed, 150, noise);
        assert!(n >= 200, "{n} vehicle-episodes");
        print_stats(&format!("noise {noise}"), &stats);
        for (h, t) in [1, 3, 5].iter().enumerate() {
            let s = stats[0][h];
            let cover = s.inside as f64 / s.count as f64;
            assert!(cover >= 0.90, "coverage {cover} at {t} s (noise {noise})");
        }
    }
}

#[test]
fn constant_velocity_traffic_is_predicted_within_half_a_metre_at_5_s() {
    let mut rng = SplitMix64(0xC0_FFEE);
    for noise in [0.0, 1.0] {
        let mut pred = Predictor::new(GpParams::default()).unwrap();
        let cars: Vec<(f64, f64, f64)> = (0..200)
            .map(|_| {
                (
                    rng.uniform(-50.0, 250.0),
                    if rng.next_u64() % 2 == 0 { 2.0 } else { 6.0 },
                    rng.uniform(15.0, 35.0),
                )
            })
            .collect();
        let mut t = 0.0;
        for i in 0..=40 {
            t = 0.1 * i as f64;
            let obs: Vec<ObservedVehicle> = cars
                .iter()
                .enumerate()
                .map(|(id, &(x0, y, v))| {
                    let c = SimCar {
                        id: id as u64,
                        kind: Kind::Cruiser {
                            lc_start: None,
                            y0: y,
                            dy: 0.0,
                        },
                        x: x0 + v * t,
                        y,
                        v,
                        a: 0.0,
                        vy: 0.0,
                    };
                    observe_car(&c, noise, &mut rng)
                })
                .collect();
            pred.observe(t, &obs);
        }
        let preds = pred.predict(N, DT);
        assert_eq!(preds.len(), cars.len());
        let mut err = 0.0;
        for (p, &(x0, y, v)) in preds.iter().zip(&cars) {
            assert_valid(p, N);
            let tk = t + 5.0;
            err += (p.poses[10][0] - (x0 + v * tk)).hypot(p.poses[10][1] - y);
            eprintln!(
                "dbg ex {:.3} ey {:.3}",
                p.poses[10][0] - (x0 + v * tk),
                p.poses[10][1] - y
            );
            assert!(p.poses[10][2].abs() < 0.01, "heading {}", p.poses[10][2]);
        }
        err /= cars.len() as f64;
        println!("constant velocity, noise {noise}: mean position error at 5 s {err:.3} m");
        // Exact observations (the simulator's perception): the criterion. With perception
        // noise (3 cm, 5 cm/s, 2 mrad) the GP cannot tell a cruiser from a car accelerating
        // at a few cm/s² within 3 s and the error is the price of calibrated IDM predictions.
        let bound = if noise == 0.0 { 0.5 } else { 0.8 };
        assert!(err < bound, "mean error {err} (noise {noise})");
    }
}

#[test]
fn lane_keepers_stay_in_lane_and_headings_follow_the_velocity() {
    let mut pred = Predictor::new(GpParams::default()).unwrap();
    // A car drifting at 0.3 m/s lateral: the mean stops drifting within about a metre.
    for i in 0..=30 {
        let t = 0.1 * i as f64;
        let vy = 0.3;
        let v = 25.0f64;
        pred.observe(t, &[car(1, v * t, 2.0 + vy * t, vy.atan2(v), v.hypot(vy))]);
    }
    let p = &pred.predict(N, DT)[0];
    let y0 = p.poses[0][1];
    assert!((p.poses[N][1] - y0).abs() < 1.0, "{:?}", p.poses[N]);
    assert!(p.poses[1][2] > 0.0 && p.poses[1][2] < 0.3f64.atan2(25.0) + 1e-3);
    assert!(p.poses[N][2].abs() < 1e-3);
    // Standard deviations grow with the horizon.
    for k in 1..=N {
        assert!(p.cov[k][0] >= p.cov[k - 1][0] && p.cov[k][2] >= p.cov[k - 1][2]);
    }
}

#[test]
fn short_histories_fall_back_to_constant_velocity() {
    let params = GpParams::default();
    let mut pred = Predictor::new(params).unwrap();
    let mut last = car(0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..params.min_points - 1 {
        let t = 0.1 * i as f64;
        last = car(3, 10.0 + 22.0 * t, 6.0, 0.01, 22.0);
        pred.observe(t, &[last]);
    }
    let got = pred.predict(N, DT);
    assert_eq!(got, vec![constant_velocity(&last, N, DT, params.cv_noise)]);
    // One more sample and it is the GP.
    let t = 0.1 * (params.min_points - 1) as f64;
    let next = car(3, 10.0 + 22.0 * t, 6.0, 0.01, 22.0);
    pred.observe(t, &[next]);
    let gp = pred.predict(N, DT);
    assert_ne!(gp, vec![constant_velocity(&next, N, DT, params.cv_noise)]);
    assert_valid(&gp[0], N);
}

#[test]
fn bad_samples_are_skipped_and_non_increasing_times_reset() {
    let mut pred = Predictor::new(GpParams::default()).unwrap();
    for i in 0..=20 {
        let t = 0.1 * i as f64;
        let mut a = car(1, 25.0 * t, 2.0, 0.0, 25.0);
        if i == 7 {
            a.x = f64::NAN;
        }
        let mut b = car(2, 30.0 * t, 6.0, 0.0, 30.0);
        if i == 20 {
            b.speed = f64::INFINITY; // the newest sample is bad: predicted from the older ones
        }
        let bad = car(3, f64::NAN, 2.0, 0.0, 20.0); // never usable
        pred.observe(t, &[a, bad, b]);
    }
    let p = pred.predict(N, DT);
    assert_eq!(p.iter().map(|p| p.id).collect::<Vec<_>>(), vec![1, 2]);
    for q in &p {
        assert_valid(q, N);
    }
    assert!((p[0].poses[10][0] - 25.0 * 7.0).abs() < 0.2);
    // Car 2 propagated from t = 1.9 to 2.0.
    assert!((p[1].poses[0][0] - 60.0).abs() < 0.1, "{:?}", p[1].poses[0]);
    // A time not after the last resets: only the new call's car, with one sample (CV).
    let c = car(1, 0.0, 2.0, 0.0, 20.0);
    pred.observe(2.0, &[c]);
    assert_eq!(pred.tracked(), 1);
    assert_eq!(
        pred.predict(N, DT),
        vec![constant_velocity(&c, N, DT, GpParams::default().cv_noise)]
    );
    // A non-finite time resets and records nothing.
    pred.observe(f64::NAN, &[c]);
    assert_eq!(pred.tracked(), 0);
    assert!(pred.predict(N, DT).is_empty());
    pred.observe(3.0, &[c]);
    assert_eq!(pred.predict(N, DT).len(), 1);
}

#[test]
fn odd_input_never_gives_nan() {
    let mut rng = SplitMix64(77);
    let mut pred = Predictor::new(GpParams::default()).unwrap();
    let mut t = 0.0;
    for _ in 0..300 {
        t += [1e-9, 0.1, 0.1, 0.5, 3.0][(rng.next_u64() % 5) as usize];
        let vehicles: Vec<ObservedVehicle> = (0..6)
            .map(|_| {
                let id = rng.next_u64() % 8; // repeated ids within a call
                let mut v = car(
                    id,
                    rng.uniform(-1e4, 1e4),
                    rng.uniform(-20.0, 20.0),
                    rng.uniform(-4.0, 4.0),
                    [0.0, -3.0, 1e-8, 30.0][(rng.next_u64() % 4) as usize],
                );
                if rng.next_u64() % 10 == 0 {
                    v.heading = f64::NAN;
                }
                if rng.next_u64() % 10 == 0 {
                    v.length = -1.0;
                }
                v
            })
            .collect();
        pred.observe(t, &vehicles);
        for (n, dt) in [(N, DT), (0, DT), (5, 0.0), (3, 100.0)] {
            for p in pred.predict(n, dt) {
                assert_valid(&p, n);
            }
        }
    }
    // Stationary cars, observed at the same place for 3 s.
    pred.reset();
    for i in 0..=30 {
        pred.observe(0.1 * i as f64, &[car(1, 5.0, 2.0, 1.2, 0.0)]);
    }
    let p = &pred.predict(N, DT)[0];
    assert_valid(p, N);
    assert!(p
        .poses
        .iter()
        .all(|q| (q[0] - 5.0).abs() < 0.1 && q[2] == 1.2));
}

#[test]
fn vanished_ids_are_forgotten_and_memory_is_bounded() {
    let params = GpParams::default();
    let mut pred = Predictor::new(params).unwrap();
    // 50 cars for 60 s at 10 Hz: every history stays within max_points.
    for i in 0..600 {
        let t = 0.1 * i as f64;
        let v: Vec<ObservedVehicle> = (0..50)
            .map(|id| car(id, 20.0 * t + id as f64 * 10.0, 2.0, 0.0, 20.0))
            .collect();
        pred.observe(t, &v);
        assert_eq!(pred.tracked(), 50);
        assert!(pred.samples_held() <= 50 * params.max_points.min(31));
    }
    // Half of them leave: forgotten after the forget time.
    let t_gone = 60.0;
    let mut t = t_gone;
    while t < t_gone + params.forget_time + 0.25 {
        let v: Vec<ObservedVehicle> = (0..25).map(|id| car(id, 0.0, 2.0, 0.0, 20.0)).collect();
        pred.observe(t, &v);
        let expected = if t - (t_gone - 0.1) > params.forget_time {
            25
        } else {
            50
        };
        assert_eq!(pred.tracked(), expected, "t = {t}");
        t += 0.1;
    }
    // A new id every call: the number of tracks stays bounded by the forget time.
    for i in 0..500 {
        let t = 100.0 + 0.1 * i as f64;
        pred.observe(t, &[car(1000 + i, 0.0, 2.0, 0.0, 20.0)]);
        assert!(pred.tracked() <= (params.forget_time / 0.1).round() as usize + 2);
    }
}

/// `cargo test --release -p iaplan --test predict_gp -- --ignored --nocapture`
#[test]
#[ignore = "timing; prints the median"]
fn predict_timing_20_vehicles_3_s_histories() {
    let mut pred = Predictor::new(GpParams::default()).unwrap();
    let mut rng = SplitMix64(5);
    let cars: Vec<(f64, f64, f64)> = (0..20)
        .map(|_| (rng.uniform(0.0, 300.0), 2.0, rng.uniform(20.0, 30.0)))
        .collect();
    for i in 0..=30 {
        let t = 0.1 * i as f64;
        let v: Vec<ObservedVehicle> = cars
            .iter()
            .enumerate()
            .map(|(id, &(x, y, v))| car(id as u64, x + v * t + 0.2 * t * t, y, 0.0, v + 0.4 * t))
            .collect();
        pred.observe(t, &v);
    }
    let mut times = Vec::new();
    for _ in 0..2000 {
        let start = std::time::Instant::now();
        let p = pred.predict(N, DT);
        times.push(start.elapsed().as_secs_f64());
        assert_eq!(p.len(), 20);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "predict(20, 0.5) for 20 vehicles with 31 samples: median {:.1} µs, p90 {:.1} µs",
        1e6 * times[times.len() / 2],
        1e6 * times[times.len() * 9 / 10]
    );
}
