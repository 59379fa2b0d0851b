//! Lane choice (SPEC §4): one X–T search per candidate lane (the current one and its
//! neighbours), a score per lane, and hysteresis so that the target does not flip between
//! cycles without a real change in the scene.
//!
//! # Score
//!
//! ```text
//! score = J_xt                                   (progress, speed, comfort, collision depth)
//!       + lane_change_cost · |lane − current|    (each lane change is a manoeuvre)
//!       + route_cost · |lane − route|            (the route's demand, when it has one)
//!       + risk_cost · [profile not safe]
//! ```
//!
//! A profile is *safe* when its total penetration into the occupied regions is at most
//! [`LaneChoiceSettings::violation_tolerance`]: the search's optimum often grazes the edge
//! of a leader's time gap by millimetres (collisions are a steep soft cost there), and such a
//! profile must not count as a collision risk.
//!
//! `J_xt` is the search's own cost ([`XtProfile::cost`]), comparable between lanes because
//! every lane is searched with the same parameters from the same ego state.
//!
//! A lane other than the current one is searched with the current lane's obstacles projected
//! into it for the first [`LaneChoiceSettings::merge_window_s`] seconds: while the ego moves
//! over, it still has to stay behind its current leader (and ahead of its current follower).
//!
//! # Hysteresis
//!
//! The chosen lane is held. A held lane is given up when
//! * it is no longer a candidate (the ego is no longer in or beside it), or
//! * its profile is not collision-free while another lane's is, or
//! * it has been held for at least [`LaneChoiceSettings::min_hold_s`] and another lane's score
//!   is lower by more than [`LaneChoiceSettings::switch_cost`].
//!
//! Without a held lane the lowest score wins; ties go to the lane nearer the current one, then
//! the lower index.

use crate::heuristic::{search_lane, XtEgo, XtError, XtParams, XtProfile};
use crate::predict::ObstaclePrediction;
use crate::scene::Road;

/// How lanes are scored and how long a choice is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneChoiceSettings {
    /// Cost of each lane of distance from the current lane. Default 30 (a lane change must
    /// gain about 1 m/s over 10 s to be worth it).
    pub lane_change_cost: f64,
    /// Cost of each lane of distance from the route's lane, when the route demands one.
    /// Default 3000: it outweighs any speed gain, but not a collision.
    pub route_cost: f64,
    /// Cost added to a lane whose profile is not safe. Default 1e6.
    pub risk_cost: f64,
    /// Total penetration (summed over the collision checks) up to which a profile is safe
    /// \[m\]. Default 0.1 (the occupied regions include a time gap of `T·v` ≈ 30 m).
    pub violation_tolerance: f64,
    /// A held lane is given up only for a score lower by more than this. Default 100.
    pub switch_cost: f64,
    /// A chosen lane is held at least this long unless it becomes unsafe \[s\]. Default 3.
    pub min_hold_s: f64,
    /// How long the current lane's obstacles also count in a neighbouring lane's search
    /// \[s\]. Default 4 (a lane change takes 3–5 s).
    pub merge_window_s: f64,
}

impl Default for LaneChoiceSettings {
    fn default() -> Self {
        Self {
            lane_change_cost: 30.0,
            route_cost: 3000.0,
            risk_cost: 1e6,
            violation_tolerance: 0.1,
            switch_cost: 100.0,
            min_hold_s: 3.0,
            merge_window_s: 4.0,
        }
    }
}

/// One candidate lane of a cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneOption {
    /// Lane index (from the right).
    pub lane: usize,
    /// The X–T profile found for it.
    pub profile: XtProfile,
    /// Its score (lower is better; see the module doc).
    pub score: f64,
    /// Its profile keeps out of the occupied regions (within the tolerance).
    pub safe: bool,
}

/// What the lane search needs of the ego.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EgoStation {
    /// Front-bumper station \[m\].
    pub s0: f64,
    /// Speed \[m/s\].
    pub v0: f64,
    /// Previous acceleration \[m/s²\].
    pub a0: f64,
    /// Lateral position of the rectangle's centre \[m\].
    pub y: f64,
}

/// Runs the search for every candidate lane: the current lane and its neighbours.
pub(crate) fn evaluate_lanes(
    road: &Road,
    ego: EgoStation,
    desired: f64,
    route_lane: Option<usize>,
    obstacles: &[ObstaclePrediction],
    n: usize,
    dt: f64,
    xt_ego: &XtEgo,
    xt: &XtParams,
    s: &LaneChoiceSettings,
) -> Result<Vec<LaneOption>, XtError> {
    let current = road.nearest_lane(ego.y);
    let lo = current.saturating_sub(1);
    let hi = (current + 1).min(road.lanes.len() - 1);
    let k_merge = ((s.merge_window_s / dt).round() as usize).min(n);
    let mut out = Vec::with_capacity(hi - lo + 1);
    let mut merged: Vec<ObstaclePrediction> = Vec::new();
    for lane in lo..=hi {
        let l = road.lanes[lane];
        let profile = if lane == current || k_merge == 0 {
            search_lane(
                ego.s0, ego.v0, ego.a0, desired, l.center, l.width, obstacles, n, dt, xt_ego, xt,
            )?
        } else {
            // Obstacles of the current lane, moved into this one for the merge window.
            let cur = road.lanes[current];
            merged.clear();
            merged.extend_from_slice(obstacles);
            for o in obstacles {
                let inside = (o.poses[0][1] - cur.center).abs() < 0.5 * cur.width;
                if !inside {
                    continue;
                }
                let mut p = o.clone();
                for (k, q) in p.poses.iter_mut().enumerate() {
                    // Beyond the window the copy sits far off the road, so it occupies nothing.
                    q[1] = if k <= k_merge { l.center } else { 1e6 };
                }
                merged.push(p);
            }
            search_lane(
                ego.s0, ego.v0, ego.a0, desired, l.center, l.width, &merged, n, dt, xt_ego, xt,
            )?
        };
        let mut score = profile.cost + s.lane_change_cost * lane.abs_diff(current) as f64;
        if let Some(r) = route_lane {
            score += s.route_cost * lane.abs_diff(r) as f64;
        }
        let safe = profile.violation <= s.violation_tolerance;
        if !safe {
            score += s.risk_cost;
        }
        out.push(LaneOption {
            lane,
            profile,
            score,
            safe,
        });
    }
    Ok(out)
}

/// The lane held between cycles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneSelector {
    held: Option<(usize, f64)>,
}

impl LaneSelector {
    /// Forgets the held lane.
    pub fn reset(&mut self) {
        self.held = None;
    }

    /// The lane held, if any.
    pub fn held(&self) -> Option<usize> {
        self.held.map(|h| h.0)
    }

    /// Chooses the target lane at time `t` among `options` (the ego is nearest to `current`)
    /// and returns its position in `options`.
    pub fn choose(
        &mut self,
        t: f64,
        current: usize,
        options: &[LaneOption],
        s: &LaneChoiceSettings,
    ) -> usize {
        let mut best = 0;
        for (i, o) in options.iter().enumerate() {
            let b = &options[best];
            let key = |o: &LaneOption| (o.lane.abs_diff(current), o.lane);
            if o.score < b.score || (o.score == b.score && key(o) < key(b)) {
                best = i;
            }
        }
        let choice = match self.held {
            Some((lane, since)) => match options.iter().position(|o| o.lane == lane) {
                None => best,
                Some(h) => {
                    let (ho, bo) = (&options[h], &options[best]);
                    let unsafe_held = !ho.safe && bo.safe;
                    let held_long = t - since >= s.min_hold_s;
                    if unsafe_held || (held_long && bo.score < ho.score - s.switch_cost) {
                        best
                    } else {
                        h
                    }
                }
            },
            None => best,
        };
        let lane = options[choice].lane;
        if self.held.map(|h| h.0) != Some(lane) {
            self.held = Some((lane, t));
        }
        choice
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn option(lane: usize, score: f64, free: bool) -> LaneOption {
        LaneOption {
            lane,
            profile: XtProfile {
                s: vec![0.0],
                v: vec![0.0],
                a: vec![],
                collision_free: free,
                violation: if free { 0.0 } else { 1.0 },
                cost: score,
                expansions: 0,
                truncated: false,
            },
            score,
            safe: free,
        }
    }

    #[test]
    fn the_lowest_score_wins_without_a_held_lane() {
        let mut sel = LaneSelector::default();
        let s = LaneChoiceSettings::default();
        let opts = [option(0, 10.0, true), option(1, 5.0, true)];
        assert_eq!(sel.choose(0.0, 0, &opts, &s), 1);
        assert_eq!(sel.held(), Some(1));
    }

    #[test]
    fn small_score_changes_do_not_flip_the_choice() {
        let mut sel = LaneSelector::default();
        let s = LaneChoiceSettings::default();
        // Scores that alternate by less than the switching cost, every cycle for 20 s.
        let mut flips = 0;
        let mut last = None;
        for i in 0..200 {
            let t = 0.1 * i as f64;
            let wiggle = if i % 2 == 0 { 40.0 } else { -40.0 };
            let opts = [
                option(0, 100.0 + wiggle, true),
                option(1, 100.0 - wiggle, true),
            ];
            let lane = opts[sel.choose(t, 0, &opts, &s)].lane;
            if last.is_some_and(|l| l != lane) {
                flips += 1;
            }
            last = Some(lane);
        }
        assert_eq!(flips, 0);
    }

    #[test]
    fn a_clearly_better_lane_is_taken_after_the_hold_time() {
        let mut sel = LaneSelector::default();
        let s = LaneChoiceSettings::default();
        let a = [option(0, 0.0, true), option(1, 50.0, true)];
        assert_eq!(sel.choose(0.0, 0, &a, &s), 0);
        let b = [option(0, 500.0, true), option(1, 50.0, true)];
        // Within the hold time the choice stays, after it the better lane wins.
        assert_eq!(sel.choose(1.0, 0, &b, &s), 0);
        assert_eq!(sel.choose(3.5, 0, &b, &s), 1);
        // And then it is held again.
        assert_eq!(sel.choose(4.0, 0, &a, &s), 1);
    }

    #[test]
    fn an_unsafe_held_lane_is_left_at_once() {
        let mut sel = LaneSelector::default();
        let s = LaneChoiceSettings::default();
        let a = [option(0, 0.0, true), option(1, 50.0, true)];
        assert_eq!(sel.choose(0.0, 0, &a, &s), 0);
        let b = [option(0, 1e6, false), option(1, 50.0, true)];
        assert_eq!(sel.choose(0.1, 0, &b, &s), 1);
    }
}
