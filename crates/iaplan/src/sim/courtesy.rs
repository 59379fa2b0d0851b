//! Courtesy and comfort metrics (SPEC §13), computed the same way for every planner.
//!
//! * [`FollowerBrakes`]: the hardest deceleration any traffic car applies while the ego is its
//!   leader — the nearest body ahead in one of the lanes the car is in, by the traffic model's
//!   own rule (a rectangle is in a lane when it overlaps it laterally by more than
//!   [`LANE_OVERLAP`]) — or within [`FollowerBrakes::window_s`] (3 s) after the ego became its
//!   leader (`max_follower_brake_mps2`), and how many times such a deceleration rises above
//!   [`FollowerBrakes::hard_mps2`] (3 m/s²; `hard_brake_events`, one per car per episode of
//!   hard braking).
//! * [`Jerk`]: RMS and largest |jerk| of an acceleration sampled at a fixed step, by finite
//!   differences. The closed loop feeds it twice at the control rate: with the plant's
//!   commanded longitudinal acceleration (`rms_jerk`, `max_abs_jerk`), and with the planned
//!   acceleration being executed, i.e. the current plan's acceleration at that instant
//!   (`plan_rms_jerk`, `plan_max_abs_jerk`): a jump from one plan to the next shows in the
//!   second, tracking corrections only in the first.

use crate::geometry::Rect;
use crate::scene::idm::LANE_OVERLAP;
use crate::scene::Road;
use crate::sim::traffic::Car;

/// RMS and largest |jerk| of a sampled acceleration.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Jerk {
    last: Option<f64>,
    sum_sq: f64,
    n: usize,
    max_abs: f64,
}

impl Jerk {
    /// The next sample `a`, `dt` after the previous one.
    pub fn push(&mut self, a: f64, dt: f64) {
        if let Some(prev) = self.last {
            if dt > 0.0 {
                let j = (a - prev) / dt;
                self.sum_sq += j * j;
                self.n += 1;
                self.max_abs = self.max_abs.max(j.abs());
            }
        }
        self.last = Some(a);
    }

    /// RMS jerk \[m/s³\] (0 with fewer than two samples).
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }

    /// Largest |jerk| \[m/s³\].
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }

    /// `(rms, max_abs)` of `samples` spaced `dt` apart.
    pub fn of(samples: &[f64], dt: f64) -> (f64, f64) {
        let mut j = Self::default();
        for &a in samples {
            j.push(a, dt);
        }
        (j.rms(), j.max_abs())
    }
}

fn in_lane(lo: f64, hi: f64, center: f64, width: f64) -> bool {
    hi.min(center + 0.5 * width) - lo.max(center - 0.5 * width) > LANE_OVERLAP
}

/// Ids of the cars whose leader is the ego: in one of the lanes a car is in (or changes
/// to), the nearest body ahead of it — traffic car or ego — is the ego. Appends to `out`.
pub fn ego_followers(road: &Road, cars: &[Car], ego: &Rect, out: &mut Vec<u64>) {
    let (elo, ehi) = ego.y_extent();
    for (i, c) in cars.iter().enumerate() {
        let (lo, hi) = c.rect().y_extent();
        let front = c.x + 0.5 * c.length;
        let mut best: Option<(f64, bool)> = None;
        for (li, l) in road.lanes.iter().enumerate() {
            if !(in_lane(lo, hi, l.center, l.width) || li == c.lane) {
                continue;
            }
            let mut consider = |cx: f64, len: f64, blo: f64, bhi: f64, is_ego: bool| {
                if cx > c.x && in_lane(blo, bhi, l.center, l.width) {
                    let gap = (cx - 0.5 * len) - front;
                    if best.is_none_or(|b| gap < b.0) {
                        best = Some((gap, is_ego));
                    }
                }
            };
            for (j, o) in cars.iter().enumerate() {
                if j != i {
                    let (olo, ohi) = o.rect().y_extent();
                    consider(o.x, o.length, olo, ohi, false);
                }
            }
            consider(ego.cx, ego.length, elo, ehi, true);
        }
        if best.is_some_and(|b| b.1) {
            out.push(c.id);
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Follower {
    id: u64,
    /// When the ego last became its leader.
    since: f64,
    /// The ego is its leader now.
    led: bool,
    /// … and was at the previous step.
    was_led: bool,
    /// Braking harder than the threshold now.
    hard: bool,
}

/// The braking the ego causes behind it (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerBrakes {
    /// How long after the ego became a car's leader its braking still counts \[s\]. Default 3.
    pub window_s: f64,
    /// Deceleration above which braking is hard \[m/s²\]. Default 3.
    pub hard_mps2: f64,
    followers: Vec<Follower>,
    max_brake: f64,
    hard_events: usize,
}

impl Default for FollowerBrakes {
    fn default() -> Self {
        Self {
            window_s: 3.0,
            hard_mps2: 3.0,
            followers: Vec::new(),
            max_brake: 0.0,
            hard_events: 0,
        }
    }
}

impl FollowerBrakes {
    /// One traffic step that started at `t`: `led` are the ids of the cars whose leader was
    /// the ego at the step's start ([`ego_followers`]), `cars` the cars with the acceleration
    /// they applied over the step.
    pub fn record(&mut self, t: f64, led: &[u64], cars: &[Car]) {
        for f in &mut self.followers {
            f.was_led = f.led;
            f.led = false;
        }
        for &id in led {
            match self.followers.iter_mut().find(|f| f.id == id) {
                Some(f) => {
                    if !f.was_led {
                        f.since = t;
                    }
                    f.led = true;
                }
                None => self.followers.push(Follower {
                    id,
                    since: t,
                    led: true,
                    was_led: false,
                    hard: false,
                }),
            }
        }
        for c in cars {
            let Some(f) = self.followers.iter_mut().find(|f| f.id == c.id) else {
                continue;
            };
            let counts = f.led || t - f.since <= self.window_s + 1e-9;
            let brake = (-c.accel).max(0.0);
            if counts {
                self.max_brake = self.max_brake.max(brake);
                let hard = brake > self.hard_mps2;
                if hard && !f.hard {
                    self.hard_events += 1;
                }
                f.hard = hard;
            } else {
                f.hard = false;
            }
        }
    }

    /// `max_follower_brake_mps2`: the hardest counted deceleration \[m/s²\] (0 when none).
    pub fn max_brake(&self) -> f64 {
        self.max_brake
    }

    /// `hard_brake_events`.
    pub fn hard_events(&self) -> usize {
        self.hard_events
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenario::Behaviour;

    #[test]
    fn jerk_of_known_signals() {
        // A ramp of 2 m/s³: every difference is exactly 2.
        let ramp: Vec<f64> = (0..=100).map(|k| 2.0 * 0.01 * k as f64).collect();
        let (rms, max) = Jerk::of(&ramp, 0.01);
        assert!((rms - 2.0).abs() < 1e-9 && (max - 2.0).abs() < 1e-9);
        // a = sin t over whole periods: jerk cos t, RMS 1/√2, largest 1.
        let h = 1e-3;
        let m = (4.0 * std::f64::consts::PI / h).round() as usize;
        let s: Vec<f64> = (0..=m).map(|k| (k as f64 * h).sin()).collect();
        let (rms, max) = Jerk::of(&s, h);
        assert!((rms - 0.5f64.sqrt()).abs() < 1e-3, "{rms}");
        assert!((max - 1.0).abs() < 1e-3, "{max}");
        // A step of 0.5 m/s² between two 10 ms samples is 50 m/s³.
        let (rms, max) = Jerk::of(&[0.0, 0.0, 0.5, 0.5], 0.01);
        assert!((max - 50.0).abs() < 1e-9);
        assert!((rms - (2500.0f64 / 3.0).sqrt()).abs() < 1e-9);
        assert_eq!(Jerk::of(&[1.0], 0.01), (0.0, 0.0));
    }

    fn car(id: u64, x: f64, lane: usize, accel: f64) -> Car {
        Car {
            id,
            x,
            y: 2.0 + 4.0 * lane as f64,
            speed: 25.0,
            accel,
            desired: 25.0,
            length: 4.8,
            width: 1.9,
            behaviour: Behaviour::Idm,
            lane,
            lateral_speed: 0.0,
            last_change: f64::NEG_INFINITY,
        }
    }

    fn ego(x: f64, y: f64) -> Rect {
        Rect {
            cx: x,
            cy: y,
            heading: 0.0,
            length: 4.8,
            width: 1.875,
        }
    }

    #[test]
    fn the_leader_rule_is_the_traffic_models() {
        let road = Road::two_lane();
        let cars = [
            car(1, 0.0, 0, 0.0),
            car(2, -30.0, 0, 0.0),
            car(3, 0.0, 1, 0.0),
        ];
        let mut out = Vec::new();
        // Ego ahead of car 1 in the right lane: car 1 follows it, car 2 follows car 1.
        ego_followers(&road, &cars, &ego(20.0, 2.0), &mut out);
        assert_eq!(out, vec![1]);
        // Straddling the lane line (more than 0.3 m in each lane): cars 1 and 3 follow it.
        out.clear();
        ego_followers(&road, &cars, &ego(20.0, 4.0), &mut out);
        assert_eq!(out, vec![1, 3]);
        // Only 0.2 m into the right lane: not in it.
        out.clear();
        ego_followers(&road, &cars, &ego(20.0, 4.0 + 0.9375 - 0.2), &mut out);
        assert_eq!(out, vec![3]);
        // Behind car 1: nobody's leader in the right lane, except car 2's.
        out.clear();
        ego_followers(&road, &cars, &ego(-15.0, 2.0), &mut out);
        assert_eq!(out, vec![2]);
    }

    #[test]
    fn braking_counts_while_led_and_three_seconds_after_the_ego_became_the_leader() {
        let mut fb = FollowerBrakes::default();
        let dt = 0.1;
        // (t, ego leads car 1?, accel of car 1, accel of car 2 which never follows the ego)
        let script = |t: f64| -> (bool, f64, f64) {
            let led = (1.0..6.0).contains(&t) || (10.0..10.5).contains(&t);
            let a1 = if (1.5..1.8).contains(&t) {
                -4.0 // hard, led: counts, one event
            } else if (5.0..5.5).contains(&t) {
                -2.0 // led, softer
            } else if (6.5..7.0).contains(&t) {
                -5.0 // not led, 5.5 s after it became the leader: not counted
            } else if (12.0..12.3).contains(&t) {
                -3.5 // not led, 2 s after it became the leader again: counts, second event
            } else if (13.6..14.0).contains(&t) {
                -8.0 // 3.6 s after: not counted
            } else {
                0.0
            };
            (led, a1, -6.0)
        };
        for k in 0..200 {
            let t = k as f64 * dt;
            let (led, a1, a2) = script(t);
            let ids: Vec<u64> = if led { vec![1] } else { vec![] };
            fb.record(t, &ids, &[car(1, 0.0, 0, a1), car(2, -30.0, 0, a2)]);
        }
        assert_eq!(fb.max_brake(), 4.0);
        assert_eq!(fb.hard_events(), 2);
    }
}
