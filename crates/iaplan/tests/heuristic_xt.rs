//! Station–time Hybrid A* speed heuristic: car following behind a slower leader, free-lane
//! acceleration, occupancy checked by code independent of the search, and agreement with an
//! exhaustive search over acceleration sequences on random X–T maps.

use iaplan::heuristic::{
    search_lane, search_lane_bounded_into, XtEgo, XtError, XtParams, XtProfile,
};
use iaplan::predict::ObstaclePrediction;

const DT: f64 = 0.5;
const LANE_Y: f64 = 0.0;
const LANE_W: f64 = 3.5;

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn uniform(state: &mut u64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (splitmix64(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// Constant-velocity obstacle with centre `x` at t = 0, lateral position `y`, growing σx.
fn car(id: u64, x: f64, y: f64, v: f64, n: usize) -> ObstaclePrediction {
    ObstaclePrediction {
        id,
        length: 4.8,
        width: 1.9,
        poses: (0..=n).map(|k| [x + v * k as f64 * DT, y, 0.0]).collect(),
        cov: (0..=n)
            .map(|k| [0.01 * (k as f64 * DT).powi(2), 0.0, 0.01])
            .collect(),
    }
}

/// Penetration of the ego front `s` (speed `v`) into the occupied intervals at time
/// `t_k + w·Δt`, recomputed from the predictions (independent of the search's tables).
fn inside_depth(obs: &[ObstaclePrediction], p: &XtParams, k: usize, w: f64, s: f64, v: f64) -> f64 {
    let n_last = obs.first().map_or(0, |o| o.poses.len() - 1);
    let k1 = (k + 1).min(n_last);
    let mut worst = 0.0f64;
    for o in obs {
        let in_lane = |i: usize| {
            let [_, y, th] = o.poses[i];
            let hw = 0.5 * (o.length * th.sin().abs() + o.width * th.cos().abs());
            (y - LANE_Y).abs() < 0.5 * LANE_W + hw - p.min_lateral_overlap
        };
        let present = if w == 0.0 {
            in_lane(k)
        } else {
            in_lane(k) || in_lane(k1)
        };
        if !present {
            continue;
        }
        let edge = |i: usize| {
            let [x, _, th] = o.poses[i];
            let hl = 0.5 * (o.length * th.cos().abs() + o.width * th.sin().abs());
            let m = p.kappa * o.cov[i][0].sqrt();
            (x - hl - m, x + hl + m)
        };
        let ((r0, f0), (r1, f1)) = (edge(k), edge(k1));
        let rear = r0 + w * (r1 - r0);
        let front = f0 + w * (f1 - f0);
        // Behind it: s ≤ rear − gap(v); ahead of it: s − ℓ ≥ front + g_b.
        let lo = rear - p.standstill_gap - p.headway * v;
        let hi = front + p.behind_gap + XtEgo::default().length;
        worst = worst.max((s - lo).min(hi - s));
    }
    worst
}

/// Checks the profile's own kinematics and that it never enters an occupied region at any
/// step or at `sub` substeps per step. Returns the largest penetration found.
fn max_penetration(prof: &XtProfile, obs: &[ObstaclePrediction], p: &XtParams, sub: usize) -> f64 {
    let n = prof.a.len();
    assert_eq!(prof.s.len(), n + 1);
    assert_eq!(prof.v.len(), n + 1);
    let mut worst = inside_depth(obs, p, 0, 0.0, prof.s[0], prof.v[0]);
    for k in 0..n {
        let (s, v, a) = (prof.s[k], prof.v[k], prof.a[k]);
        assert!(
            a >= XtEgo::default().a_min - 1e-9 && a <= XtEgo::default().a_max + 1e-9,
            "a[{k}] = {a}"
        );
        assert!((s + v * DT + 0.5 * a * DT * DT - prof.s[k + 1]).abs() < 1e-9);
        assert!((v + a * DT - prof.v[k + 1]).abs() < 1e-9);
        for j in 1..=sub {
            let w = j as f64 / sub as f64;
            let tau = w * DT;
            let d = inside_depth(obs, p, k, w, s + v * tau + 0.5 * a * tau * tau, v + a * tau);
            worst = worst.max(d);
        }
    }
    worst
}

/// The profile's front station stays behind `o`'s rear bumper (`o` is 4.8 m long, heading
/// along the lane) at every step.
fn assert_front_behind_rear(prof: &XtProfile, o: &ObstaclePrediction) {
    for (k, (&s, pose)) in prof.s.iter().zip(&o.poses).enumerate() {
        let rear = pose[0] - 0.5 * o.length;
        assert!(s < rear, "k = {k}: front {s} past the rear {rear}");
    }
}

fn search(
    s0: f64,
    v0: f64,
    desired: f64,
    obs: &[ObstaclePrediction],
    n: usize,
    p: &XtParams,
) -> XtProfile {
    search_lane(
        s0,
        v0,
        0.0,
        desired,
        LANE_Y,
        LANE_W,
        obs,
        n,
        DT,
        &XtEgo::default(),
        p,
    )
    .unwrap()
}

#[test]
fn slower_leader_brings_speed_to_its_speed_and_the_gap_is_kept() {
    let p = XtParams::default();
    let n = 30; // 15 s: from 8 m/s faster and inside the comfortable gap, time to settle
                // Leader's rear bumper 60 m ahead of the ego's front bumper, a car in the next lane.
    let obs = vec![car(1, 62.4, 0.2, 20.0, n), car(2, 10.0, 3.5, 25.0, n)];
    let prof = search(0.0, 28.0, 33.0, &obs, n, &p);
    assert!(prof.collision_free && !prof.truncated, "{prof:?}");
    assert!((prof.v[n] - 20.0).abs() < 1.0, "v_N = {}", prof.v[n]);
    assert!(prof.v[0] == 28.0 && prof.v.iter().all(|&v| v <= 28.0 + 1e-9));
    let pen = max_penetration(&prof, &obs, &p, 10);
    assert!(pen <= 1e-6, "enters the occupied region by {pen} m");
    // The headway gap to the leader's rear is kept at every step.
    for k in 0..=n {
        let rear = obs[0].poses[k][0] - 2.4 - p.kappa * obs[0].cov[k][0].sqrt();
        assert!(
            prof.s[k] <= rear - p.standstill_gap - p.headway * prof.v[k] + 1e-6,
            "k = {k}"
        );
    }
}

#[test]
fn slower_leader_is_approached_by_one_monotone_deceleration() {
    // Without the comfort band: one monotone deceleration.
    let p = XtParams {
        w_comfort: 0.0,
        ..XtParams::default()
    };
    let n = 30; // 15 s: time to settle from the far start
                // Ego at 30 m/s, leader's rear bumper 100 m ahead at 24 m/s, in the lane: farther than
                // the comfortable gap g0 + T_c·v (80 m at 30 m/s), so no speed dip below the leader's.
    let obs = vec![car(1, 102.4, 0.0, 24.0, n)];
    let prof = search(0.0, 30.0, 33.0, &obs, n, &p);
    assert!(prof.collision_free && !prof.truncated, "{prof:?}");
    assert!(max_penetration(&prof, &obs, &p, 10) <= 1e-6);
    for (k, w) in prof.v.windows(2).enumerate() {
        assert!(w[1] <= w[0] + 0.05, "speeds up at step {k}: {:?}", prof.v);
    }
    assert!((prof.v[n] - 24.0).abs() <= 0.3, "v_N = {}", prof.v[n]);
    // The comfort band (on by default) brakes earlier; the approach may then undershoot and
    // recover, but it never exceeds the start speed, keeps clear, and ends near the leader.
    let d = search(0.0, 30.0, 33.0, &obs, n, &XtParams::default());
    assert!(d.collision_free && max_penetration(&d, &obs, &p, 10) <= 1e-6);
    assert!(
        d.v.iter().all(|&v| (20.0..=30.0 + 1e-9).contains(&v)),
        "{:?}",
        d.v
    );
    assert!((d.v[n] - 24.0).abs() <= 2.0, "v_N = {}", d.v[n]);
}

#[test]
fn a_leader_closer_than_the_gap_is_stayed_behind_not_driven_through() {
    // Ego front at 0 at 29.7 m/s (desired 32.1), the leader's rear bumper 15.8 m ahead at
    // 25 m/s: inside the 1.5 s gap from the start, so no profile is collision-free. The least
    // bad one brakes and stays behind the leader; counting the depth from the nearer edge,
    // the search accelerated through the leader and out of its front edge instead.
    let n = 20;
    let obs = vec![car(1, 15.8 + 2.4, 0.0, 25.0, n)];
    let rear = |k: usize| obs[0].poses[k][0] - 2.4;
    let prof = search(0.0, 29.7, 32.1, &obs, n, &XtParams::default());
    assert!(!prof.collision_free, "{prof:?}");
    assert_front_behind_rear(&prof, &obs[0]);
    assert!(
        prof.v[1] < prof.v[0] && prof.v[n] <= 25.0 + 1e-9,
        "{:?}",
        prof.v
    );
    let old = search(
        0.0,
        29.7,
        32.1,
        &obs,
        n,
        &XtParams {
            keep_behind_leaders: false,
            ..XtParams::default()
        },
    );
    assert!(
        old.s[n] > rear(n) + 4.8,
        "the old rule passes through: {:?}",
        old.s
    );
}

#[test]
fn a_car_cutting_in_ahead_is_stayed_behind_not_overtaken_before_it_is_over_the_line() {
    // Soak scene 24: the ego front at 0 at 16.8 m/s (desired 20); a car whose rear is 13 m
    // ahead, 6.6 m/s slower, crosses from the next lane's centre into the ego's over 2 s and
    // stays. No profile is collision-free (it cuts into the 1.5 s gap). The least-bad one
    // stays behind it; counted from the nearer edge while it was entering, the search
    // accelerated to get in front of it before it was over the line.
    let n = 20;
    let (v, x0) = (16.8 - 6.6, 13.0 + 2.4);
    let cut_in = ObstaclePrediction {
        id: 1,
        length: 4.8,
        width: 1.9,
        poses: (0..=n)
            .map(|k| {
                let t = k as f64 * DT;
                [
                    x0 + v * t,
                    LANE_Y + LANE_W * (1.0 - (t / 2.0).min(1.0)),
                    0.0,
                ]
            })
            .collect(),
        cov: vec![[0.0; 3]; n + 1],
    };
    let obs = vec![cut_in];
    let rear = |k: usize| obs[0].poses[k][0] - 2.4;
    let p = XtParams::default();
    let off = XtParams {
        keep_behind_entering: false,
        ..p
    };
    let run = |obs: &[ObstaclePrediction], p: &XtParams| search(0.0, 16.8, 20.0, obs, n, p);
    let prof = run(&obs, &p);
    assert!(!prof.collision_free, "{prof:?}");
    assert_front_behind_rear(&prof, &obs[0]);
    assert!(prof.v[1] < prof.v[0], "{:?}", prof.v);
    // A car in the lane over the whole horizon is the rule of `keep_behind_leaders`, and the
    // entering car is not: without `keep_behind_entering` the search gets ahead of it.
    let old = run(&obs, &off);
    assert!(
        old.v[1] > old.v[0] && old.s[n] > rear(n) + 4.8,
        "the nearer edge lets the search pass it: {:?}",
        old.s
    );
    // A car that leaves the lane instead keeps the nearer edge either way.
    let mut leaving = obs[0].clone();
    for (k, q) in leaving.poses.iter_mut().enumerate() {
        let t = k as f64 * DT;
        q[1] = LANE_Y + LANE_W * (t / 2.0).min(1.0);
    }
    let leaving = [leaving];
    assert_eq!(run(&leaving, &p).s, run(&leaving, &off).s);
}

#[test]
fn follower_behind_at_the_same_speed_changes_nothing() {
    let p = XtParams::default();
    let n = 20;
    // Its front bumper 40 m behind the ego's rear bumper, at the ego's speed.
    let obs = vec![car(1, -XtEgo::default().length - 40.0 - 2.4, 0.0, 27.0, n)];
    let prof = search(0.0, 27.0, 27.0, &obs, n, &p);
    assert!(prof.collision_free && !prof.truncated, "{prof:?}");
    assert!(
        prof.v.iter().all(|&v| (v - 27.0).abs() <= 0.05),
        "{:?}",
        prof.v
    );
    // With a higher desired speed it accelerates as in a free lane, never brakes.
    let free = search(0.0, 27.0, 33.0, &[], n, &p);
    let prof = search(0.0, 27.0, 33.0, &obs, n, &p);
    assert!(prof.collision_free && max_penetration(&prof, &obs, &p, 10) <= 1e-6);
    assert_eq!(prof.v, free.v);
    assert!(prof.v.iter().all(|&v| v >= 27.0) && (prof.v[n] - 33.0).abs() < 0.5);
}

#[test]
fn free_lane_reaches_the_desired_speed_within_the_acceleration_limit() {
    let p = XtParams::default();
    let n = 20;
    // Only cars in the adjacent lanes.
    let obs = vec![car(1, 20.0, 3.5, 15.0, n), car(2, 40.0, -3.5, 10.0, n)];
    let prof = search(0.0, 25.0, 33.0, &obs, n, &p);
    assert!(prof.collision_free);
    for w in prof.v.windows(2) {
        assert!(
            (w[1] - w[0]).abs() <= XtEgo::default().a_max * DT + 1e-9,
            "{w:?}"
        );
    }
    assert!((prof.v[n] - 33.0).abs() < 0.5, "v_N = {}", prof.v[n]);
    // And a desired speed below the current one is approached by braking within the limit.
    let prof = search(0.0, 30.0, 24.0, &[], n, &p);
    assert!(prof
        .v
        .windows(2)
        .all(|w| (w[1] - w[0]).abs() <= -XtEgo::default().a_min * DT + 1e-9));
    assert!((prof.v[n] - 24.0).abs() < 0.5, "v_N = {}", prof.v[n]);
}

#[test]
fn profile_never_enters_an_occupied_cell_with_follower_cut_in_and_uncertainty() {
    let p = XtParams::default();
    let n = 20;
    let mut cut_in = car(3, 70.0, 3.5, 24.0, n);
    for (k, pose) in cut_in.poses.iter_mut().enumerate() {
        // Moves from the left lane into ours between 2 s and 5 s.
        let t = k as f64 * DT;
        pose[1] = 3.5 * (1.0 - ((t - 2.0) / 3.0).clamp(0.0, 1.0));
        pose[2] = if (2.0..5.0).contains(&t) { -0.1 } else { 0.0 };
    }
    let mut uncertain = car(4, 200.0, 0.0, 26.0, n);
    for (k, c) in uncertain.cov.iter_mut().enumerate() {
        c[0] = 0.5 * (k as f64 * DT).powi(2);
    }
    let obs = vec![
        car(1, -25.0, 0.0, 25.0, n),
        cut_in,
        uncertain,
        car(5, 60.0, -3.5, 30.0, n),
    ];
    let prof = search(0.0, 26.0, 33.0, &obs, n, &p);
    assert!(prof.collision_free, "{prof:?}");
    let pen = max_penetration(&prof, &obs, &p, 10);
    assert!(pen <= 1e-6, "enters the occupied region by {pen} m");
    // The follower behind forces the ego not to brake hard: it stays ahead of it.
    for k in 0..=n {
        assert!(
            prof.s[k] - XtEgo::default().length >= obs[0].poses[k][0] + 2.4 + p.behind_gap - 1e-6
        );
    }
    // An obstacle that blocks the ego's own position is reported, not hidden.
    let blocked = vec![car(9, 3.0, 0.0, 26.0, n)];
    let prof = search(0.0, 26.0, 33.0, &blocked, n, &p);
    assert!(!prof.collision_free && prof.violation > 0.0);
    assert!(max_penetration(&prof, &blocked, &p, 10) > 0.0);
}

/// Best collision-free final station over all sequences from `accels` (same kinematics as
/// the search: an acceleration that would leave `[0, v_lim]` is shortened to reach the bound).
fn brute_force(
    obs: &[ObstaclePrediction],
    p: &XtParams,
    s0: f64,
    v0: f64,
    v_lim: f64,
    n: usize,
    accels: &[f64],
) -> Option<f64> {
    fn rec(
        obs: &[ObstaclePrediction],
        p: &XtParams,
        k: usize,
        s: f64,
        v: f64,
        v_lim: f64,
        n: usize,
        accels: &[f64],
        best: &mut Option<f64>,
    ) {
        if k == n {
            if best.is_none_or(|b| s > b) {
                *best = Some(s);
            }
            return;
        }
        for &a in accels {
            let a = if v + a * DT < 0.0 {
                -v / DT
            } else if v + a * DT > v_lim {
                (v_lim - v) / DT
            } else {
                a
            };
            let hit = (1..=10).any(|j| {
                let w = j as f64 / 10.0;
                let tau = w * DT;
                inside_depth(obs, p, k, w, s + v * tau + 0.5 * a * tau * tau, v + a * tau) > 0.0
            });
            if !hit {
                let s1 = s + v * DT + 0.5 * a * DT * DT;
                rec(obs, p, k + 1, s1, v + a * DT, v_lim, n, accels, best);
            }
        }
    }
    let mut best = None;
    if inside_depth(obs, p, 0, 0.0, s0, v0) <= 0.0 {
        rec(obs, p, 0, s0, v0, v_lim, n, accels, &mut best);
    }
    best
}

#[test]
fn random_maps_agree_with_exhaustive_search_over_acceleration_sequences() {
    const TOL: f64 = 1.5;
    let n = 8;
    // Pure progress so that both searches maximise the same thing.
    let p = XtParams {
        w_speed: 0.0,
        w_accel: 0.0,
        w_jerk: 0.0,
        w_comfort: 0.0,
        tail_time: 0.0,
        ..XtParams::default()
    };
    let (mut feasible, mut worst_deficit) = (0, f64::NEG_INFINITY);
    for seed in 0..30u64 {
        let mut st = seed.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ 0x5EED;
        let v0 = uniform(&mut st, 8.0, 30.0);
        let desired = uniform(&mut st, v0, 35.0);
        let count = 1 + (splitmix64(&mut st) % 6) as usize;
        let mut obs = Vec::new();
        while obs.len() < count {
            let o = car(
                obs.len() as u64,
                uniform(&mut st, -60.0, 120.0),
                uniform(&mut st, -0.8, 0.8),
                uniform(&mut st, 5.0, 35.0),
                n,
            );
            // Keep maps where the ego does not start inside an occupied interval.
            obs.push(o);
            if inside_depth(&obs, &p, 0, 0.0, 0.0, v0) > 0.0 {
                obs.pop();
            }
        }
        let prof = search(0.0, v0, desired, &obs, n, &p);
        let pen = max_penetration(&prof, &obs, &p, 10);
        assert_eq!(
            prof.collision_free,
            pen <= 0.0,
            "seed {seed}: flag vs check ({pen})"
        );
        let bf = brute_force(&obs, &p, 0.0, v0, desired.max(v0), n, &[-2.0, 0.0, 2.0]);
        if let Some(best) = bf {
            feasible += 1;
            assert!(
                prof.collision_free,
                "seed {seed}: brute force found a free profile"
            );
            let deficit = best - prof.s[n];
            worst_deficit = worst_deficit.max(deficit);
            assert!(
                deficit <= TOL,
                "seed {seed}: s_N {} vs brute force {best}",
                prof.s[n]
            );
        }
    }
    eprintln!("feasible maps {feasible}/30, worst progress deficit {worst_deficit:.3} m");
    assert!(
        feasible >= 15,
        "only {feasible} feasible maps: the comparison says little"
    );
}

#[test]
fn invalid_inputs_name_the_field_and_results_are_deterministic() {
    let p = XtParams::default();
    let run = |v0: f64, obs: &[ObstaclePrediction], ego: &XtEgo| {
        search_lane(0.0, v0, 0.0, 30.0, 0.0, 3.5, obs, 20, DT, ego, &p)
    };
    let e = run(f64::NAN, &[], &XtEgo::default()).unwrap_err();
    assert!(matches!(e, XtError::NotFinite { field: "v0", .. }), "{e}");
    let e = run(-1.0, &[], &XtEgo::default()).unwrap_err();
    assert!(matches!(e, XtError::Negative { field: "v0", .. }), "{e}");
    let short = car(1, 50.0, 0.0, 20.0, 10);
    let e = run(20.0, &[short], &XtEgo::default()).unwrap_err();
    assert!(
        matches!(e, XtError::ShortPrediction { index: 0, .. }),
        "{e}"
    );
    let bad = XtEgo {
        a_max: 0.0,
        ..XtEgo::default()
    };
    assert!(matches!(
        run(20.0, &[], &bad),
        Err(XtError::AccelLimits { .. })
    ));
    let obs = scene20(20);
    let a = search(0.0, 27.0, 33.0, &obs, 20, &p);
    let b = search(0.0, 27.0, 33.0, &obs, 20, &p);
    assert_eq!(a, b);
}

/// Twenty cars on three lanes around the ego (lane centres −3.5, 0, 3.5).
fn scene20(n: usize) -> Vec<ObstaclePrediction> {
    scene20_seeded(n, 77)
}

/// [`scene20`] drawn from `seed`.
fn scene20_seeded(n: usize, seed: u64) -> Vec<ObstaclePrediction> {
    let mut st = seed;
    (0..20)
        .map(|i| {
            let lane = [-3.5, 0.0, 3.5][i % 3];
            let x = -80.0 + 14.0 * i as f64 + uniform(&mut st, -3.0, 3.0);
            let x = if lane == 0.0 && (-15.0..25.0).contains(&x) {
                x + 40.0
            } else {
                x
            };
            car(
                i as u64,
                x,
                lane + uniform(&mut st, -0.3, 0.3),
                uniform(&mut st, 18.0, 30.0),
                n,
            )
        })
        .collect()
}

/// Median and 95th percentile \[µs\] and the expansions of `runs` searches of `scene20`.
fn time_searches(p: &XtParams, runs: usize) -> (f64, f64, usize) {
    let obs = scene20(20);
    let mut times = Vec::new();
    let mut exp = 0;
    for _ in 0..runs {
        let t = std::time::Instant::now();
        let prof = search(0.0, 27.0, 33.0, &obs, 20, p);
        times.push(t.elapsed().as_secs_f64() * 1e6);
        exp = prof.expansions;
        assert!(prof.collision_free);
    }
    times.sort_by(f64::total_cmp);
    (times[runs / 2], times[runs * 95 / 100], exp)
}

/// Timing is measured, not asserted (the machine is shared): run with
/// `cargo test --release -p iaplan --test heuristic_xt -- --ignored --nocapture`.
/// The earlier defaults (1 m × 0.5 m/s cells, `w_v` 1, `w_a` 0.5, `w_j` 0.5) are timed in the
/// same run for reference.
#[test]
#[ignore = "measurement: prints the median search time"]
fn twenty_obstacle_search_time() {
    let earlier = XtParams {
        cell_s: 1.0,
        cell_v: 0.5,
        w_speed: 1.0,
        w_accel: 0.5,
        w_jerk: 0.5,
        ..XtParams::default()
    };
    for (name, p) in [
        ("defaults", XtParams::default()),
        ("earlier defaults", earlier),
    ] {
        let (median, p95, exp) = time_searches(&p, 201);
        eprintln!("20 obstacles, {name}: median {median:.1} µs, p95 {p95:.1} µs, {exp} expansions");
    }
}

/// The search with a cost bound (what the lane choice uses for lanes that cannot win): on
/// random 20-car scenes, default parameters, with bounds below, at and above the lane's
/// cost, it either returns the full search's profile bit for bit or stops with a lower bound
/// that lies above the bound and not above the full search's cost.
#[test]
fn a_bounded_search_is_the_full_one_or_stops_at_a_lower_bound_above_its_bound() {
    let p = XtParams::default();
    let n = 20;
    let (mut pruned, mut full_kept, mut saved) = (0, 0, 0usize);
    for seed in 0..40u64 {
        let mut st = seed ^ 0xB0B0;
        let obs = scene20_seeded(n, seed.wrapping_mul(31) + 5);
        let v0 = uniform(&mut st, 15.0, 32.0);
        let desired = uniform(&mut st, 25.0, 35.0);
        let lane_y = [-3.5, 0.0, 3.5][(seed % 3) as usize];
        let ego = XtEgo::default();
        let run = |bound: f64| {
            let mut out = XtProfile::default();
            search_lane_bounded_into(
                0.0, v0, 0.0, desired, lane_y, LANE_W, &obs, n, DT, &ego, &p, bound, &mut out,
            )
            .unwrap();
            out
        };
        let full =
            search_lane(0.0, v0, 0.0, desired, lane_y, LANE_W, &obs, n, DT, &ego, &p).unwrap();
        assert!(!full.truncated && !full.pruned, "seed {seed}");
        assert_eq!(run(f64::INFINITY), full, "seed {seed}");
        let c = full.cost;
        for bound in [
            c - 300.0,
            c - 30.0,
            c - 1.0,
            c - 1e-6 * c.abs().max(1.0),
            c,
            c + 1.0,
            c + 1e6,
        ] {
            let b = run(bound);
            if b.pruned {
                pruned += 1;
                saved += full.expansions - b.expansions;
                assert!(b.cost > bound, "seed {seed}: {} <= bound {bound}", b.cost);
                // Up to the rounding of g + h (the room the bound keeps is a thousand times more).
                let rounding = 1e-12 * c.abs().max(1.0);
                assert!(
                    b.cost <= c + rounding,
                    "seed {seed}: lower bound {} above cost {c}",
                    b.cost
                );
                assert!(!b.collision_free && b.expansions <= full.expansions);
                assert_eq!((b.s.len(), b.v.len(), b.a.len()), (n + 1, n + 1, n));
            } else {
                full_kept += 1;
                assert!(
                    bound >= c - 1e-6,
                    "seed {seed}: not pruned at {bound} < {c}"
                );
                assert_eq!(b, full, "seed {seed}, bound {bound}");
            }
        }
        // Just below the cost the search must give up (at the latest at the last node).
        assert!(run(c - 1e-6 * c.abs().max(1.0)).pruned, "seed {seed}");
    }
    eprintln!("pruned {pruned}, full {full_kept}, expansions saved {saved}");
    assert!(pruned >= 150 && full_kept >= 100, "{pruned} {full_kept}");
    assert!(saved > 0);
}
