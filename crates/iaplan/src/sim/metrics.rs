//! Ground-truth metrics of a closed-loop run (SPEC §8), the same for every planner. They are
//! computed from the true states only (rectangles, never the planner's circles).
//!
//! * Collisions: events where the ego's rectangle starts to overlap a car's (one per car per
//!   contact, however long it lasts). Off-road time: time with any ego corner beyond an edge.
//!   Both are judged wherever [`MetricsRecorder::contact`] is called: every control step
//!   (10 ms) in `sim::run`, with the cars moved along their traffic step; every simulation
//!   step where only [`MetricsRecorder::step`] is called. On a road with a reference line
//!   (SPEC §14, [`MetricsRecorder::contact_on_road`]) they are the world rectangles' overlaps
//!   and any corner outside the true edges at its station, at the same control step.
//! * Each collision is classified when it starts: **not at fault** when the ego is hit from
//!   behind by a car that did not brake — the car's front within [`REAR_CONTACT_M`] of the
//!   ego's rear bumper (along the ego's heading), squarely behind (lateral overlap at least
//!   half the narrower width), faster than the ego, and its acceleration above
//!   −[`NOT_BRAKING_MPS2`]; **at fault** otherwise (the ego hits something ahead or beside
//!   it, or moves into a car, or is hit by a car that was braking for it).
//! * Gap and time-to-collision are measured to the cars *in the ego's lane* (laterally
//!   overlapping the ego's rectangle): bumper-to-bumper gap ahead and behind, and
//!   `gap / closing speed` when closing (ahead: the ego faster; behind: the follower faster).
//! * A lane change is completed when the ego's centre settles within 1 m of another lane's
//!   centre; a decision switch is a change of the planner's target lane between two plans.
//! * Longitudinal acceleration and jerk are the plant's commanded acceleration and its rate
//!   at the control step; lateral acceleration is the plant's `a_y` from its own tyre model
//!   ([`crate::sim::plant::Plant::lateral_accel`]).

use serde::{Deserialize, Serialize};

use crate::geometry::Rect;
use crate::scene::Road;
use crate::sim::faults::FaultCounts;
use crate::sim::traffic::Car;
use crate::stats::percentile;

/// A car hitting the ego from behind has its front bumper within this distance of the ego's
/// rear bumper at the first contact \[m\].
pub const REAR_CONTACT_M: f64 = 1.0;
/// A car decelerating less than this is not braking \[m/s²\].
pub const NOT_BRAKING_MPS2: f64 = 1.0;

/// The summary of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Whether the ego passed the scenario's `end_x`.
    pub reached_end: bool,
    /// Time to pass `end_x` \[s\] (null when not reached or no end).
    pub travel_time_s: Option<f64>,
    /// Simulated time \[s\].
    pub duration_s: f64,
    /// Distance driven along x \[m\].
    pub distance_m: f64,
    /// Mean speed \[m/s\].
    pub mean_speed: f64,
    /// Standard deviation of the speed \[m/s\].
    pub speed_std: f64,
    /// Completed lane changes.
    pub lane_changes: usize,
    /// Changes of the planner's target lane.
    pub decision_switches: usize,
    /// RMS longitudinal acceleration \[m/s²\].
    pub rms_accel: f64,
    /// Largest |longitudinal acceleration| \[m/s²\].
    pub max_abs_accel: f64,
    /// RMS longitudinal jerk \[m/s³\].
    pub rms_jerk: f64,
    /// Largest |lateral acceleration| \[m/s²\].
    pub max_abs_lat_accel: f64,
    /// Smallest bumper-to-bumper gap to a car in the ego's lane \[m\] (null: never one).
    pub min_gap_m: Option<f64>,
    /// Smallest time-to-collision \[s\] (null: never closing on one).
    pub min_ttc_s: Option<f64>,
    /// Collision events (at fault plus not at fault).
    pub collisions: usize,
    /// … of them at fault: the ego hit something ahead or beside it, moved into a car, or
    /// was hit by a car braking for it (module documentation).
    #[serde(default)]
    pub collisions_at_fault: usize,
    /// … not at fault: hit from behind by a car that did not brake.
    #[serde(default)]
    pub collisions_not_at_fault: usize,
    /// Time with the ego partly off the road \[s\].
    pub offroad_s: f64,
    /// Planning calls.
    pub plans: usize,
    /// Median planning time \[ms\].
    pub plan_p50_ms: f64,
    /// 99th percentile planning time \[ms\].
    pub plan_p99_ms: f64,
    /// Largest planning time \[ms\].
    pub plan_max_ms: f64,
    /// Plans whose solve ended unusable.
    pub solver_failures: usize,
    /// Plans that were fallbacks.
    pub fallbacks: usize,
    /// Largest |longitudinal jerk| of the plant's commanded acceleration at the control step
    /// \[m/s³\] (SPEC §13).
    #[serde(default)]
    pub max_abs_jerk: f64,
    /// RMS jerk of the planned acceleration being executed (the current plan's acceleration
    /// at each control step) \[m/s³\] (SPEC §13).
    #[serde(default)]
    pub plan_rms_jerk: f64,
    /// Its largest magnitude \[m/s³\].
    #[serde(default)]
    pub plan_max_abs_jerk: f64,
    /// Hardest deceleration of a car while the ego is its leader or within 3 s after the ego
    /// became it \[m/s²\] (SPEC §13, [`crate::sim::courtesy`]).
    #[serde(default)]
    pub max_follower_brake_mps2: f64,
    /// How often such a deceleration rose above 3 m/s².
    #[serde(default)]
    pub hard_brake_events: usize,
    /// What the injected faults did (absent when none was on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultCounts>,
    /// A planner in another process: its self-description (package, version, settings).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peer: Option<serde_json::Value>,
    /// … the median of its own planning time per cycle (`core_ms`) \[ms\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peer_core_p50_ms: Option<f64>,
    /// … the median round trip of a request \[ms\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub round_trip_p50_ms: Option<f64>,
}

/// Accumulates the metrics during a run.
#[derive(Debug, Clone, Default)]
pub struct MetricsRecorder {
    t: f64,
    x0: Option<f64>,
    x_last: f64,
    speeds: (f64, f64, usize),
    accel: (f64, f64, usize),
    jerk: (f64, usize),
    last_accel: Option<f64>,
    max_lat: f64,
    min_gap: Option<f64>,
    min_ttc: Option<f64>,
    in_contact: Vec<u64>,
    contact_now: Vec<u64>,
    collisions: usize,
    at_fault: usize,
    not_at_fault: usize,
    faults: Option<FaultCounts>,
    offroad_s: f64,
    settled_lane: Option<usize>,
    lane_changes: usize,
    last_target: Option<usize>,
    decision_switches: usize,
    plan_ms: Vec<f64>,
    solver_failures: usize,
    fallbacks: usize,
    travel_time: Option<f64>,
    plant_jerk: crate::sim::courtesy::Jerk,
    plan_jerk: crate::sim::courtesy::Jerk,
    brakes: crate::sim::courtesy::FollowerBrakes,
}

impl MetricsRecorder {
    /// One control step of the plan being executed: its acceleration at that instant.
    pub fn planned(&mut self, accel: f64, dt: f64) {
        self.plan_jerk.push(accel, dt);
    }

    /// One traffic step that started at `t`: the ids of the cars whose leader was the ego
    /// then, and the cars with the accelerations they applied.
    pub fn followers(&mut self, t: f64, led: &[u64], cars: &[Car]) {
        self.brakes.record(t, led, cars);
    }

    /// One control step of the ego: commanded acceleration and lateral acceleration.
    pub fn control(&mut self, accel: f64, lat_accel: f64, dt: f64) {
        self.accel.0 += accel * accel;
        self.accel.1 = self.accel.1.max(accel.abs());
        self.accel.2 += 1;
        if let Some(a) = self.last_accel {
            let j = (accel - a) / dt;
            self.jerk.0 += j * j;
            self.jerk.1 += 1;
        }
        self.last_accel = Some(accel);
        self.plant_jerk.push(accel, dt);
        self.max_lat = self.max_lat.max(lat_accel.abs());
    }

    /// One planning call.
    pub fn plan(&mut self, ms: f64, target_lane: usize, fallback: bool, solver_failed: bool) {
        self.plan_ms.push(ms);
        if self.last_target.is_some_and(|l| l != target_lane) {
            self.decision_switches += 1;
        }
        self.last_target = Some(target_lane);
        self.fallbacks += usize::from(fallback);
        self.solver_failures += usize::from(solver_failed);
    }

    /// One simulation step at time `t` (after `dt` of motion): the ego's rectangle and
    /// speed, and the cars: [`MetricsRecorder::motion`] and [`MetricsRecorder::contact`].
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        ego: &Rect,
        speed: f64,
        cars: &[Car],
        road: &Road,
        end_x: Option<f64>,
    ) {
        self.motion(t, ego, speed, cars, road, end_x);
        self.contact(dt, ego, speed, cars, road);
    }

    /// What the injected faults did (reported in the summary).
    pub fn faults(&mut self, counts: FaultCounts) {
        self.faults = Some(counts);
    }

    /// Collisions and off-road time over `dt` ending with the ego at `ego` (speed `speed`)
    /// and the cars as given (call it at the rate they are to be judged).
    pub fn contact(&mut self, dt: f64, ego: &Rect, speed: f64, cars: &[Car], road: &Road) {
        let edges = road.edges();
        let offroad = ego
            .corners()
            .iter()
            .any(|c| c[1] < edges.y_min || c[1] > edges.y_max);
        self.judge(dt, ego, speed, cars, offroad, &|c| ego.overlaps(&c.rect()));
    }

    /// [`Self::contact`] on a road with a reference line (SPEC §14): `ego` and `cars` in road
    /// coordinates (station, offset, heading relative to the road; speeds as station rates)
    /// for the at-fault classification; `offroad` and `collides(car)` judged by the caller in
    /// the world (the true edges, the world rectangles).
    pub fn contact_on_road(
        &mut self,
        dt: f64,
        ego: &Rect,
        speed: f64,
        cars: &[Car],
        offroad: bool,
        collides: &dyn Fn(&Car) -> bool,
    ) {
        self.judge(dt, ego, speed, cars, offroad, collides);
    }

    fn judge(
        &mut self,
        dt: f64,
        ego: &Rect,
        speed: f64,
        cars: &[Car],
        offroad: bool,
        collides: &dyn Fn(&Car) -> bool,
    ) {
        if offroad {
            self.offroad_s += dt;
        }
        self.contact_now.clear();
        for c in cars {
            if collides(c) {
                self.contact_now.push(c.id);
                if !self.in_contact.contains(&c.id) {
                    self.collisions += 1;
                    if rear_ended(ego, speed, c) {
                        self.not_at_fault += 1;
                    } else {
                        self.at_fault += 1;
                    }
                }
            }
        }
        std::mem::swap(&mut self.in_contact, &mut self.contact_now);
    }

    /// One simulation step at time `t`: distance, speed, travel time, gaps and time to
    /// collision to the cars in the ego's lane, lane changes (no collisions or off-road time:
    /// [`MetricsRecorder::contact`]).
    pub fn motion(
        &mut self,
        t: f64,
        ego: &Rect,
        speed: f64,
        cars: &[Car],
        road: &Road,
        end_x: Option<f64>,
    ) {
        self.t = t;
        self.x0.get_or_insert(ego.cx);
        self.x_last = ego.cx;
        self.speeds.0 += speed;
        self.speeds.1 += speed * speed;
        self.speeds.2 += 1;
        if let (Some(end), None) = (end_x, self.travel_time) {
            if ego.cx >= end {
                self.travel_time = Some(t);
            }
        }
        let (lo, hi) = ego.y_extent();
        for c in cars {
            let r = c.rect();
            let (clo, chi) = r.y_extent();
            if chi.min(hi) - clo.max(lo) <= 0.0 {
                continue;
            }
            // Same lane: bumper gap and closing speed.
            let (gap, closing) = if c.x > ego.cx {
                (
                    (c.x - 0.5 * c.length) - (ego.cx + 0.5 * ego.length),
                    speed - c.speed,
                )
            } else {
                (
                    (ego.cx - 0.5 * ego.length) - (c.x + 0.5 * c.length),
                    c.speed - speed,
                )
            };
            let gap = gap.max(0.0);
            self.min_gap = Some(self.min_gap.map_or(gap, |g| g.min(gap)));
            if closing > 1e-6 {
                let ttc = gap / closing;
                self.min_ttc = Some(self.min_ttc.map_or(ttc, |m| m.min(ttc)));
            }
        }
        let lane = road.nearest_lane(ego.cy);
        if (ego.cy - road.lanes[lane].center).abs() < 1.0 {
            if self.settled_lane.is_some_and(|l| l != lane) {
                self.lane_changes += 1;
            }
            self.settled_lane = Some(lane);
        }
    }

    /// The summary.
    pub fn finish(mut self, scenario: &str, seed: u64) -> Metrics {
        self.plan_ms.sort_by(f64::total_cmp);
        let n = self.speeds.2.max(1) as f64;
        let mean = self.speeds.0 / n;
        let var = (self.speeds.1 / n - mean * mean).max(0.0);
        let rms = |s: f64, k: usize| (s / k.max(1) as f64).sqrt();
        Metrics {
            scenario: scenario.to_string(),
            seed,
            reached_end: self.travel_time.is_some(),
            travel_time_s: self.travel_time,
            duration_s: self.t,
            distance_m: self.x_last - self.x0.unwrap_or(self.x_last),
            mean_speed: mean,
            speed_std: var.sqrt(),
            lane_changes: self.lane_changes,
            decision_switches: self.decision_switches,
            rms_accel: rms(self.accel.0, self.accel.2),
            max_abs_accel: self.accel.1,
            rms_jerk: rms(self.jerk.0, self.jerk.1),
            max_abs_lat_accel: self.max_lat,
            min_gap_m: self.min_gap,
            min_ttc_s: self.min_ttc,
            collisions: self.collisions,
            collisions_at_fault: self.at_fault,
            collisions_not_at_fault: self.not_at_fault,
            offroad_s: self.offroad_s,
            plans: self.plan_ms.len(),
            plan_p50_ms: percentile(&self.plan_ms, 0.5),
            plan_p99_ms: percentile(&self.plan_ms, 0.99),
            plan_max_ms: self.plan_ms.last().copied().unwrap_or(f64::NAN),
            solver_failures: self.solver_failures,
            fallbacks: self.fallbacks,
            max_abs_jerk: self.plant_jerk.max_abs(),
            plan_rms_jerk: self.plan_jerk.rms(),
            plan_max_abs_jerk: self.plan_jerk.max_abs(),
            max_follower_brake_mps2: self.brakes.max_brake(),
            hard_brake_events: self.brakes.hard_events(),
            faults: self.faults,
            peer: None,
            peer_core_p50_ms: None,
            round_trip_p50_ms: None,
        }
    }
}

/// Whether a contact with `car` that starts now is the ego hit from behind by a car that did
/// not brake (module documentation).
fn rear_ended(ego: &Rect, speed: f64, car: &Car) -> bool {
    let (sn, cs) = ego.heading.sin_cos();
    let (dx, dy) = (car.x - ego.cx, car.y - ego.cy);
    let along = dx * cs + dy * sn;
    let across = -dx * sn + dy * cs;
    let front = along + 0.5 * car.length;
    let rear = -0.5 * ego.length;
    along < 0.0
        && front <= rear + REAR_CONTACT_M
        && across.abs() <= 0.5 * ego.width.max(car.width)
        && car.speed > speed
        && car.accel > -NOT_BRAKING_MPS2
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenario::Behaviour;

    fn car(id: u64, x: f64, y: f64, speed: f64) -> Car {
        Car {
            id,
            x,
            y,
            speed,
            accel: 0.0,
            desired: speed,
            length: 4.8,
            width: 1.9,
            behaviour: Behaviour::Cruise,
            lane: 0,
            lateral_speed: 0.0,
            last_change: 0.0,
        }
    }

    impl Car {
        fn with_x(self, x: f64) -> Self {
            Self { x, ..self }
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
    fn gaps_ttc_collisions_and_lane_changes_are_counted_by_hand() {
        let road = Road::two_lane();
        let mut m = MetricsRecorder::default();
        // Ego at 30 m/s, 20 m behind (bumper) a 25 m/s car: TTC 4 s; a car in the other lane
        // does not count.
        m.step(
            0.1,
            0.1,
            &ego(0.0, 2.0),
            30.0,
            &[car(1, 24.8, 2.0, 25.0), car(2, 3.0, 6.0, 10.0)],
            &road,
            None,
        );
        // Overlap for two steps is one collision; then a second car.
        m.step(
            0.2,
            0.1,
            &ego(0.0, 2.0),
            30.0,
            &[car(1, 4.0, 2.5, 25.0)],
            &road,
            None,
        );
        m.step(
            0.3,
            0.1,
            &ego(0.0, 2.0),
            30.0,
            &[car(1, 4.0, 2.5, 25.0)],
            &road,
            None,
        );
        m.step(
            0.4,
            0.1,
            &ego(0.0, 2.0),
            30.0,
            &[car(3, -4.0, 2.0, 25.0)],
            &road,
            None,
        );
        // Move over to the left lane and settle: one lane change; a corner over the edge.
        m.step(0.5, 0.1, &ego(10.0, 4.0), 30.0, &[], &road, None);
        m.step(0.6, 0.1, &ego(20.0, 6.0), 30.0, &[], &road, None);
        m.step(0.7, 0.1, &ego(30.0, 7.2), 30.0, &[], &road, Some(25.0));
        m.plan(1.0, 0, false, false);
        m.plan(3.0, 1, true, true);
        m.plan(2.0, 1, false, false);
        let s = m.finish("t", 0);
        assert_eq!(s.collisions, 2);
        assert_eq!(s.min_gap_m, Some(0.0));
        assert!((s.min_ttc_s.unwrap() - 0.0).abs() < 1e-12);
        assert_eq!(s.lane_changes, 1);
        assert!((s.offroad_s - 0.1).abs() < 1e-12);
        assert_eq!(s.travel_time_s, Some(0.7));
        assert_eq!(
            (s.decision_switches, s.fallbacks, s.solver_failures),
            (1, 1, 1)
        );
        assert_eq!((s.plan_p50_ms, s.plan_max_ms), (2.0, 3.0));
        assert!((s.distance_m - 30.0).abs() < 1e-12);
        let mut ttc = MetricsRecorder::default();
        ttc.step(
            0.1,
            0.1,
            &ego(0.0, 2.0),
            30.0,
            &[car(1, 24.8, 2.0, 25.0)],
            &road,
            None,
        );
        assert!((ttc.finish("t", 0).min_ttc_s.unwrap() - 4.0).abs() < 1e-9);
    }

    #[test]
    fn collisions_are_classified_at_fault_or_not() {
        let road = Road::two_lane();
        let class = |c: Car, ego_speed: f64| {
            let mut m = MetricsRecorder::default();
            m.contact(0.01, &ego(0.0, 2.0), ego_speed, &[c], &road);
            let s = m.finish("t", 0);
            assert_eq!(s.collisions, 1);
            (s.collisions_at_fault, s.collisions_not_at_fault)
        };
        let behind = |accel: f64, speed: f64, y: f64| Car {
            accel,
            ..car(1, -4.7, y, speed)
        };
        // Hit squarely from behind by a faster car that did not brake: not at fault.
        assert_eq!(class(behind(0.0, 30.0, 2.0), 20.0), (0, 1));
        assert_eq!(class(behind(-0.9, 30.0, 2.5), 20.0), (0, 1));
        // … by one that was braking (for the ego), or slower, or at the ego's side: at fault.
        assert_eq!(class(behind(-3.0, 30.0, 2.0), 20.0), (1, 0));
        assert_eq!(class(behind(0.0, 15.0, 2.0), 20.0), (1, 0));
        assert_eq!(class(behind(0.0, 30.0, 3.8), 20.0), (1, 0));
        // The ego's front into a car ahead, or a car beside it: at fault.
        assert_eq!(class(car(1, 4.7, 2.0, 10.0), 20.0), (1, 0));
        assert_eq!(class(car(1, 0.0, 3.8, 20.0), 20.0), (1, 0));
        // A car deep alongside the ego's rear half (its front past the rear bumper by more than
        // REAR_CONTACT_M): the ego moved into it.
        assert_eq!(class(behind(0.0, 30.0, 2.0).with_x(-3.0), 20.0), (1, 0));
    }

    #[test]
    fn contacts_are_judged_wherever_contact_is_called_and_counted_once() {
        let road = Road::two_lane();
        let mut m = MetricsRecorder::default();
        // A 20 ms touch between two 0.1 s samples is still a collision at the control rate.
        for k in 0..10 {
            let x = if (4..6).contains(&k) { 4.7 } else { 6.0 };
            m.contact(0.01, &ego(0.0, 2.0), 20.0, &[car(1, x, 2.0, 10.0)], &road);
        }
        // Off-road time at the control step: 3 of 10 steps with a corner over the edge.
        for k in 0..10 {
            let y = if k < 3 { 7.2 } else { 6.0 };
            m.contact(0.01, &ego(100.0, y), 20.0, &[], &road);
        }
        let s = m.finish("t", 0);
        assert_eq!((s.collisions, s.collisions_at_fault), (1, 1));
        assert!((s.offroad_s - 0.03).abs() < 1e-12);
    }

    #[test]
    fn on_a_road_contacts_and_off_road_are_the_callers_world_judgement() {
        let mut m = MetricsRecorder::default();
        // Road coordinates 10 m apart, but the caller's world rectangles touch for 2 steps:
        // one collision, classified in road coordinates (a car ahead: at fault).
        let far = car(1, 10.0, 2.0, 10.0);
        for k in 0..10 {
            let touch = (4..6).contains(&k);
            m.contact_on_road(0.01, &ego(0.0, 2.0), 20.0, &[far], k < 3, &|_| touch);
        }
        let s = m.finish("t", 0);
        assert_eq!((s.collisions, s.collisions_at_fault), (1, 1));
        assert!((s.offroad_s - 0.03).abs() < 1e-12);
    }

    #[test]
    fn jerk_and_acceleration_statistics() {
        let mut m = MetricsRecorder::default();
        for k in 0..100 {
            m.control(if k % 2 == 0 { 1.0 } else { -1.0 }, 0.5, 0.01);
        }
        let s = m.finish("t", 0);
        assert!((s.rms_accel - 1.0).abs() < 1e-12);
        assert!((s.rms_jerk - 200.0).abs() < 1e-9);
        assert_eq!(s.max_abs_lat_accel, 0.5);
    }
}
