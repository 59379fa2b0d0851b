//! The one interaction the planner assumes: traffic follows whatever leads it in its lane,
//! the ego included (SPEC §7). A car behind the ego in the ego's lane keeps its distance, as
//! the rear car's responsibility: the planner leaves it out of the heuristic and the NLP, and
//! checks a plan against it predicted no faster than the plan itself.
//!
//! Without this, every scene with a slower leader ahead and a follower behind would be
//! infeasible for any planner under constant-velocity prediction: braking for the leader
//! means being run into by the follower. The check still sees the follower (at its own speed
//! whenever that is lower than the plan's), and cars in other lanes, which
//! the ego cuts in front of, keep their prediction: the ego may only merge ahead of a car
//! with room to spare under the prediction as given.

use super::ObstaclePrediction;
use crate::scene::{Lane, Road};

/// Whether `o` (at `t = 0`) is behind the ego's rectangle centre `ego_x` with its centre in
/// `lane`.
pub fn is_follower(o: &ObstaclePrediction, lane: Lane, ego_x: f64) -> bool {
    let [x, y, _] = o.poses[0];
    (y - lane.center).abs() < 0.5 * lane.width && x < ego_x
}

/// Which of `obstacles` follow the ego (see [`is_follower`]); all false unless `enabled`.
pub fn followers(
    obstacles: &[ObstaclePrediction],
    lane: Lane,
    ego_x: f64,
    enabled: bool,
) -> Vec<bool> {
    let mut dst = Vec::with_capacity(obstacles.len());
    followers_into(obstacles, lane, ego_x, enabled, &mut dst);
    dst
}

/// [`followers`] written into `dst`, in its allocation.
pub fn followers_into(
    obstacles: &[ObstaclePrediction],
    lane: Lane,
    ego_x: f64,
    enabled: bool,
    dst: &mut Vec<bool>,
) {
    dst.clear();
    dst.extend(
        obstacles
            .iter()
            .map(|o| enabled && is_follower(o, lane, ego_x)),
    );
}

/// The obstacles with the followers' predictions capped at the ego's `speeds`
/// ([`yield_to_leader`]); the others unchanged.
pub fn with_followers(
    obstacles: &[ObstaclePrediction],
    followers: &[bool],
    speeds: &[f64],
    dt: f64,
) -> Vec<ObstaclePrediction> {
    obstacles
        .iter()
        .zip(followers)
        .map(|(o, &f)| {
            let mut o = o.clone();
            if f {
                yield_to_leader(&mut o, speeds, dt);
            }
            o
        })
        .collect()
}

/// Re-integrates the follower's positions along its predicted path with its speed capped at
/// `leader_speed[k]` over `[t_k, t_{k+1}]` (the mean of the two ends). Headings, lateral
/// positions and covariances are kept.
pub fn yield_to_leader(o: &mut ObstaclePrediction, leader_speed: &[f64], dt: f64) {
    let n = o
        .poses
        .len()
        .saturating_sub(1)
        .min(leader_speed.len().saturating_sub(1));
    let mut x = o.poses[0][0];
    let mut prev = o.poses[0][0];
    for k in 1..=n {
        let own = (o.poses[k][0] - prev) / dt;
        prev = o.poses[k][0];
        let cap = 0.5 * (leader_speed[k - 1] + leader_speed[k]);
        x += dt * own.min(cap);
        o.poses[k][0] = x;
    }
}

/// Raises each car's predicted speed to at least its leader's: a car that brakes behind a
/// slower car settles at that car's speed, while its prediction (which carries an observed
/// deceleration on) would take it on below it. The leader is the nearest car ahead at
/// `t = 0` whose centre is nearest to the same lane. For a car faster than its leader over
/// the first step, its mean speed over each step `[t_k, t_{k+1}]` becomes
/// `max(own, min(leader's, own over the first step))`; a car not faster keeps its
/// prediction. No car is made faster than both its own prediction and its leader, so none is
/// predicted into its leader more than before. Cars are taken from the front, so that a
/// chain settles at the speed of its front car. Lateral positions, headings and covariances
/// are kept.
pub fn floor_at_leaders(obstacles: &mut [ObstaclePrediction], road: &Road, dt: f64) {
    // From the front, without a buffer (no allocation per cycle): by `(x, index)` descending,
    // each car's leader (the next key up in its lane) has been handled before it.
    let key = |o: &[ObstaclePrediction], i: usize| (o[i].poses[0][0], i);
    let above = |a: (f64, usize), b: (f64, usize)| a.0 > b.0 || (a.0 == b.0 && a.1 > b.1);
    let mut last: Option<(f64, usize)> = None;
    for _ in 0..obstacles.len() {
        let mut next: Option<usize> = None;
        for i in 0..obstacles.len() {
            let k = key(obstacles, i);
            let below_last = last.is_none_or(|l| above(l, k));
            if below_last && next.is_none_or(|n| above(k, key(obstacles, n))) {
                next = Some(i);
            }
        }
        let Some(i) = next else { break };
        last = Some(key(obstacles, i));
        let lane = road.nearest_lane(obstacles[i].poses[0][1]);
        let mut leader: Option<usize> = None;
        for j in 0..obstacles.len() {
            let in_lane = road.nearest_lane(obstacles[j].poses[0][1]) == lane;
            let ahead = above(key(obstacles, j), key(obstacles, i));
            if in_lane
                && ahead
                && leader.is_none_or(|l| above(key(obstacles, l), key(obstacles, j)))
            {
                leader = Some(j);
            }
        }
        let Some(j) = leader else { continue };
        let n = obstacles[i].poses.len().min(obstacles[j].poses.len());
        if n < 2 || obstacles[j].poses[0][0] <= obstacles[i].poses[0][0] {
            continue;
        }
        let speed0 = |o: &ObstaclePrediction| (o.poses[1][0] - o.poses[0][0]) / dt;
        let first = speed0(&obstacles[i]);
        if first <= speed0(&obstacles[j]) {
            continue;
        }
        let mut x = obstacles[i].poses[0][0];
        let mut prev = x;
        for k in 1..n {
            let own = (obstacles[i].poses[k][0] - prev) / dt;
            prev = obstacles[i].poses[k][0];
            let lead = (obstacles[j].poses[k][0] - obstacles[j].poses[k - 1][0]) / dt;
            x += dt * own.max(lead.min(first));
            obstacles[i].poses[k][0] = x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(x0: f64, y: f64, speeds: &[f64]) -> ObstaclePrediction {
        let mut x = x0;
        let mut poses = vec![[x, y, 0.0]];
        for v in speeds {
            x += 0.5 * v;
            poses.push([x, y, 0.0]);
        }
        ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            cov: vec![[0.1, 0.0, 0.1]; poses.len()],
            poses,
        }
    }

    fn speeds(o: &ObstaclePrediction) -> Vec<f64> {
        o.poses
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]) / 0.5)
            .collect()
    }

    #[test]
    fn a_braking_car_is_predicted_no_slower_than_its_leader() {
        let road = Road::two_lane();
        let mut cars = vec![
            // Braking from 32 m/s behind a 25 m/s car: floored at 25 (then its own 26).
            car(100.0, 2.0, &[30.0, 28.0, 26.0, 24.0, 22.0]),
            car(150.0, 2.0, &[25.0, 25.0, 25.0, 26.0, 26.0]),
            // Slower than its leader already: kept. In the other lane: not a leader.
            car(50.0, 2.0, &[20.0, 19.0, 18.0, 17.0, 16.0]),
            car(120.0, 6.0, &[10.0; 5]),
        ];
        floor_at_leaders(&mut cars, &road, 0.5);
        let near = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
        assert!(
            near(&speeds(&cars[0]), &[30.0, 28.0, 26.0, 26.0, 26.0]),
            "{:?}",
            speeds(&cars[0])
        );
        assert!(near(&speeds(&cars[1]), &[25.0, 25.0, 25.0, 26.0, 26.0]));
        assert!(near(&speeds(&cars[2]), &[20.0, 19.0, 18.0, 17.0, 16.0]));
        assert!(near(&speeds(&cars[3]), &[10.0; 5]));
    }

    #[test]
    fn a_follower_is_capped_at_the_leader_and_never_sped_up() {
        let mut o = ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: (0..=4)
                .map(|k| [-30.0 + 25.0 * 0.5 * k as f64, 2.0, 0.0])
                .collect(),
            cov: vec![[0.1, 0.0, 0.1]; 5],
        };
        let lane = Lane {
            center: 2.0,
            width: 4.0,
        };
        assert!(is_follower(&o, lane, 0.0));
        assert!(!is_follower(
            &o,
            Lane {
                center: 6.0,
                width: 4.0
            },
            0.0
        ));
        yield_to_leader(&mut o, &[30.0, 20.0, 20.0, 30.0, 30.0], 0.5);
        let xs: Vec<f64> = o.poses.iter().map(|p| p[0]).collect();
        // Steps at min(25, mean of the caps): 25, 20, 25, 25.
        let want = [-30.0, -17.5, -7.5, 5.0, 17.5];
        for (a, b) in xs.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{xs:?}");
        }
    }
}
