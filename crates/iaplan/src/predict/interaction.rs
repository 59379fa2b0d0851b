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
use crate::scene::Lane;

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
    obstacles
        .iter()
        .map(|o| enabled && is_follower(o, lane, ego_x))
        .collect()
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

#[cfg(test)]
mod tests {
    use super::*;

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
