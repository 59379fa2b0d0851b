//! The courtesy metrics of SPEC §13 on SUMO's traffic: how hard the vehicles behind the ego
//! brake because of it.
//!
//! A traffic vehicle's *leader* is the nearest vehicle ahead of it (the ego included) that is
//! in its lane: the lane nearest its centre, a vehicle being in it when its rectangle
//! overlaps the lane laterally by more than 0.3 m (as in our own traffic). While the ego is a
//! vehicle's leader, and for 3 s after the ego became its leader, the vehicle's deceleration
//! (SUMO's reported acceleration, negated) counts: `max_follower_brake_mps2` is the hardest,
//! `hard_brake_events` counts the times it rises above 3 m/s².

use std::collections::HashMap;

use crate::geometry::Rect;
use crate::scene::Road;

/// Lateral overlap with a lane beyond which a vehicle is in it \[m\].
pub const LANE_OVERLAP: f64 = 0.3;
/// How long after the ego became a vehicle's leader its braking still counts \[s\].
pub const WINDOW_S: f64 = 3.0;
/// Deceleration above which a braking is hard \[m/s²\].
pub const HARD_BRAKE: f64 = 3.0;

/// One vehicle as the courtesy metric needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Vehicle id.
    pub id: u64,
    /// Rectangle.
    pub rect: Rect,
    /// Acceleration \[m/s²\].
    pub accel: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct FollowerState {
    became_leader: Option<f64>,
    leads_now: bool,
    hard: bool,
}

/// Accumulates the courtesy metrics.
#[derive(Debug, Clone, Default)]
pub struct Courtesy {
    state: HashMap<u64, FollowerState>,
    /// Hardest counted deceleration \[m/s²\].
    pub max_brake: f64,
    /// Counted rises above [`HARD_BRAKE`].
    pub hard_events: usize,
}

fn in_lane(r: &Rect, road: &Road, lane: usize) -> bool {
    let l = &road.lanes[lane];
    let (lo, hi) = r.y_extent();
    (hi.min(l.center + 0.5 * l.width) - lo.max(l.center - 0.5 * l.width)) > LANE_OVERLAP
}

/// The leader of `car` among `ego` and `others`: `Some(true)` the ego, `Some(false)` another
/// vehicle, `None` nobody.
pub fn leader_is_ego(car: &Rect, ego: &Rect, others: &[Body], road: &Road) -> Option<bool> {
    let lane = road.nearest_lane(car.cy);
    let mut best: Option<(f64, bool)> = None;
    let mut consider = |r: &Rect, is_ego: bool| {
        let d = r.cx - car.cx;
        if d > 0.0 && in_lane(r, road, lane) && best.is_none_or(|(b, _)| d < b) {
            best = Some((d, is_ego));
        }
    };
    consider(ego, true);
    for o in others {
        if o.rect != *car {
            consider(&o.rect, false);
        }
    }
    best.map(|(_, e)| e)
}

impl Courtesy {
    /// One step at time `t`: the ego's rectangle and the traffic around it.
    pub fn step(&mut self, t: f64, ego: &Rect, cars: &[Body], road: &Road) {
        for c in cars {
            if c.rect.cx >= ego.cx {
                continue;
            }
            let leads = leader_is_ego(&c.rect, ego, cars, road) == Some(true);
            let s = self.state.entry(c.id).or_default();
            if leads && !s.leads_now {
                s.became_leader = Some(t);
            }
            s.leads_now = leads;
            let counts = leads || s.became_leader.is_some_and(|t0| t - t0 <= WINDOW_S);
            let decel = -c.accel;
            if counts {
                self.max_brake = self.max_brake.max(decel);
                let hard = decel > HARD_BRAKE;
                if hard && !s.hard {
                    self.hard_events += 1;
                }
                s.hard = hard;
            } else {
                s.hard = false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Lane;

    fn rect(x: f64, y: f64) -> Rect {
        Rect {
            cx: x,
            cy: y,
            heading: 0.0,
            length: 4.8,
            width: 1.9,
        }
    }

    fn road() -> Road {
        Road {
            lanes: (0..3)
                .map(|i| Lane {
                    center: 2.0 + 4.0 * i as f64,
                    width: 4.0,
                })
                .collect(),
        }
    }

    #[test]
    fn braking_counts_only_behind_the_ego_and_for_three_seconds() {
        let road = road();
        let ego = rect(100.0, 2.0);
        let mut c = Courtesy::default();
        // A follower in the ego's lane braking at 4 m/s²: one hard event, 4 m/s².
        let f = Body {
            id: 1,
            rect: rect(60.0, 2.0),
            accel: -4.0,
        };
        c.step(0.0, &ego, &[f], &road);
        c.step(0.1, &ego, &[f], &road);
        assert_eq!(c.hard_events, 1);
        assert_eq!(c.max_brake, 4.0);
        // A car in another lane braking harder does not count.
        let other = Body {
            id: 2,
            rect: rect(60.0, 6.0),
            accel: -6.0,
        };
        c.step(0.2, &ego, &[f, other], &road);
        assert_eq!(c.max_brake, 4.0);
        // Behind a car between it and the ego, braking does not count after the window.
        let between = Body {
            id: 3,
            rect: rect(80.0, 2.0),
            accel: 0.0,
        };
        let f5 = Body { accel: -5.0, ..f };
        c.step(2.9, &ego, &[f5, between], &road);
        assert_eq!(
            c.max_brake, 5.0,
            "within 3 s of the ego becoming its leader"
        );
        assert_eq!(c.hard_events, 1, "still the same braking");
        let f6 = Body { accel: -6.0, ..f };
        c.step(3.5, &ego, &[f6, between], &road);
        assert_eq!(c.max_brake, 5.0);
        // The ego ahead again: a new leadership and a new hard event.
        c.step(4.0, &ego, &[f6], &road);
        assert_eq!(c.max_brake, 6.0);
        assert_eq!(c.hard_events, 2);
    }
}
