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
//!       + risk_cost · [profile not safe, or the merge not courteous]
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
//! A merge is *courteous* when the nearest car behind the ego in the other lane could follow
//! the ego braking at most [`LaneChoiceSettings::merge_follower_brake`]: MOBIL's safety
//! criterion, with that car as an IDM driver ([`LaneChoiceSettings::follower_idm`]) holding
//! its speed behind the ego, at the scene's start. The X–T search alone keeps only a fixed gap
//! ahead of such a car and takes it at its predicted speed, so it would accept cutting in a few
//! metres ahead of a car that must then brake hard. A lane whose merge is not courteous is not
//! safe.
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
use crate::scene::idm::IdmParams;
use crate::scene::{Lane, Road};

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
    /// A merge is courteous when the nearest car behind in the other lane needs to brake at
    /// most this much to follow the ego \[m/s²\] (see the module doc). Default 2 (MOBIL's
    /// usual safe deceleration); infinity accepts every merge the X–T search accepts.
    pub merge_follower_brake: f64,
    /// How the planner expects a car behind to follow: IDM. Default [`IdmParams::default`]
    /// (time gap 1.5 s, jam distance 2 m, a = 1 m/s², b = 2 m/s²).
    pub follower_idm: IdmParams,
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
            merge_follower_brake: 2.0,
            follower_idm: IdmParams::default(),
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
        let courteous = lane == current
            || merge_follower_brake(l, ego, xt_ego.length, obstacles, dt, &s.follower_idm)
                <= s.merge_follower_brake;
        let safe = profile.violation <= s.violation_tolerance && courteous;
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

/// The deceleration \[m/s²\] that the nearest car behind the ego (`ego_length` long, its
/// front at `ego.s0`) with its centre in `lane` at `t = 0` needs to follow the ego: IDM
/// (`idm`) with the ego as its leader, its desired speed its own (so only the interaction
/// term brakes it), its speed from its prediction's first step of `dt`. 0 without such a car;
/// a car already level with the ego (no gap) needs the most the model gives.
pub(crate) fn merge_follower_brake(
    lane: Lane,
    ego: EgoStation,
    ego_length: f64,
    obstacles: &[ObstaclePrediction],
    dt: f64,
    idm: &IdmParams,
) -> f64 {
    let rear = ego.s0 - ego_length;
    let centre = ego.s0 - 0.5 * ego_length;
    let mut nearest: Option<(f64, f64)> = None;
    for o in obstacles {
        let [x, y, _] = o.poses[0];
        if (y - lane.center).abs() >= 0.5 * lane.width || x >= centre {
            continue;
        }
        let gap = rear - (x + 0.5 * o.length);
        let v = match o.poses.get(1) {
            Some(q) if dt > 0.0 => (q[0] - x) / dt,
            _ => 0.0,
        };
        if nearest.is_none_or(|b| gap < b.0) {
            nearest = Some((gap, v));
        }
    }
    match nearest {
        None => 0.0,
        Some((gap, v)) => {
            let v = v.max(0.0);
            (-idm.accel(v, v, Some((gap.max(0.0), ego.v0)))).max(0.0)
        }
    }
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

    fn car(x: f64, y: f64, v: f64) -> ObstaclePrediction {
        ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: (0..=2).map(|k| [x + v * 0.5 * k as f64, y, 0.0]).collect(),
            cov: vec![[0.0, 0.0, 0.0]; 3],
        }
    }

    #[test]
    fn merge_follower_brake_is_idm_behind_the_ego() {
        let idm = IdmParams::default();
        let lane = Lane {
            center: 6.0,
            width: 4.0,
        };
        let ego = EgoStation {
            s0: 100.0,
            v0: 28.0,
            a0: 0.0,
            y: 2.0,
        };
        // A car 20 m behind the ego's rear (rear at 95.2, its front at 75.2) at 26 m/s:
        // s* = 2 + 26·1.5 + 26·(26 − 28)/(2·√2) = 22.615, braking (s*/20)² = 1.2786.
        let o = [car(72.8, 6.0, 26.0)];
        let b = merge_follower_brake(lane, ego, 4.8, &o, 0.5, &idm);
        let s_star: f64 = 2.0 + 26.0 * 1.5 + 26.0 * (26.0 - 28.0) / (2.0 * 2f64.sqrt());
        assert!((b - (s_star / 20.0).powi(2)).abs() < 1e-9, "{b}");
        // Closer, it needs far more; the nearest car counts; cars ahead or in other lanes not.
        let o = [
            car(72.8, 6.0, 26.0),
            car(87.8, 6.0, 26.0),
            car(150.0, 6.0, 10.0),
        ];
        assert!(merge_follower_brake(lane, ego, 4.8, &o, 0.5, &idm) > 8.0);
        let o = [car(87.8, 2.0, 26.0), car(150.0, 6.0, 10.0)];
        assert_eq!(merge_follower_brake(lane, ego, 4.8, &o, 0.5, &idm), 0.0);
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
