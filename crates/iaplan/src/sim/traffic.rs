//! Traffic (SPEC §5, §7): cruising cars that follow their leader with the Intelligent Driver
//! Model when closer than the following range, the ego included; optional MOBIL lane changes.
//!
//! A vehicle is *in* a lane as [`crate::scene::idm::in_lane`] says; so a car changing lanes
//! (the ego or traffic) is in both lanes while it crosses, and the followers in both react to
//! it. The leader of a car is the nearest vehicle ahead that is in one of the lanes the car is
//! in; the gap is bumper to bumper.
//!
//! The acceleration is [`IdmParams::accel`](crate::scene::idm::IdmParams::accel),
//! `a·[1 − (v/v0)^δ − (s*/s)²]`. A cruising car drops the interaction term while
//! its gap is at least the following range (SPEC §7: constant speed, following mode under
//! 50 m); so the term switches on at 50 m. Accelerations are bounded below by −9 m/s² (a
//! car's physical limit) and speeds never go negative. Integration: exact for constant
//! acceleration over each step (`x += v·dt + a·dt²/2`, stopping at zero speed).
//!
//! On a road with a reference line (SPEC §14) the traffic lives in road coordinates: a car's
//! `x` is its station, `y` its offset to the left of the line, `speed` its station rate, and
//! it follows its lane's centre line; [`Traffic::world_rect`], [`Traffic::world_observed`] and
//! [`Traffic::world_row`] give it in the world (on the plain road they are the identity). A
//! car starts in the lane nearest to it (validation keeps it on lanes present at its station).
//! A lane that ends is either an
//! exit or a merge: a lane that begins on the road (a finite `start`, an on-ramp) merges at
//! its end, one that exists from before the road leaves it (an exit lane). A car in an exit
//! lane takes the exit at its end (it leaves the simulation). A car in a merging lane changes
//! into the neighbouring lane that goes on, within [`MERGE_ZONE_M`] of the end, as soon as
//! MOBIL's safety test passes there (the new follower, the ego included, brakes at most
//! `safe_decel`), it moves at [`MERGE_MIN_SPEED`] or faster and it can cross over before the
//! end, whether or not MOBIL is on; until then it treats a point before the lane's end as a
//! standing car ([`MERGE_MARGIN_M`] before it without a safe gap beside, [`MERGE_STOP_M`]
//! with one), so that without a gap it stops there and waits. MOBIL changes only into
//! lanes present at the car's station.
//!
//! MOBIL (optional): every step, a car whose last change is at least `min_interval_s` ago
//! considers each neighbouring lane; it changes when its own acceleration gain plus
//! `politeness` times the change for its old and new followers exceeds `threshold`, its own
//! gain is positive (a car does not leave its lane only to make room), and the new follower
//! would not have to brake harder than `safe_decel` (the ego too, when it would be the new
//! follower: judged as an IDM driver holding its speed). The change is a lateral move
//! at constant lateral speed over [`LANE_CHANGE_S`] seconds.

use super::scenario::{Behaviour, Scenario, TrafficSpec};
use crate::geometry::Rect;
use crate::scene::idm::{advance, in_lane};
use crate::scene::{ObservedVehicle, Road};

/// Duration of a traffic lane change \[s\].
pub const LANE_CHANGE_S: f64 = 4.0;
/// Hardest braking of a traffic car \[m/s²\].
pub const MAX_DECEL: f64 = 9.0;
/// A car in a lane that merges looks for a gap in the lane it merges into from this far
/// before the lane's end \[m\].
pub const MERGE_ZONE_M: f64 = 300.0;
/// A car that has not merged stops this far before its lane's end while the lane beside has
/// no safe gap \[m\] (room to gather speed for the merge once it has one).
pub const MERGE_MARGIN_M: f64 = 30.0;
/// With a safe gap beside it, it may drive on to this far before the end; and it starts a
/// merge only while it can cross over (three quarters of the change) this far before the end
/// \[m\].
pub const MERGE_STOP_M: f64 = 5.0;
/// A merge starts at this speed or faster, its lateral speed at most a quarter of the speed
/// (a heading of at most 14° from the road) \[m/s\].
pub const MERGE_MIN_SPEED: f64 = 3.0;

/// One traffic vehicle's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Car {
    /// Identifier.
    pub id: u64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Speed \[m/s\].
    pub speed: f64,
    /// Acceleration over the last step \[m/s²\].
    pub accel: f64,
    /// Desired speed \[m/s\].
    pub desired: f64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// Behaviour.
    pub behaviour: Behaviour,
    /// Lane it drives in or changes to.
    pub lane: usize,
    /// Lateral speed during a lane change \[m/s\] (0 otherwise).
    pub lateral_speed: f64,
    /// Time of the last lane change \[s\].
    pub last_change: f64,
}

impl Car {
    /// Heading from the lateral motion \[rad\].
    pub fn heading(&self) -> f64 {
        if self.speed > 0.1 {
            (self.lateral_speed / self.speed).atan()
        } else {
            0.0
        }
    }

    /// Its rectangle.
    pub fn rect(&self) -> Rect {
        Rect {
            cx: self.x,
            cy: self.y,
            heading: self.heading(),
            length: self.length,
            width: self.width,
        }
    }

    /// As perception reports it.
    pub fn observed(&self) -> ObservedVehicle {
        ObservedVehicle {
            id: self.id,
            x: self.x,
            y: self.y,
            heading: self.heading(),
            speed: self.speed,
            length: self.length,
            width: self.width,
        }
    }
}

/// What traffic needs to know of the ego.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoBody {
    /// Its rectangle.
    pub rect: Rect,
    /// Speed along the road \[m/s\].
    pub speed: f64,
}

/// All traffic.
#[derive(Debug, Clone, PartialEq)]
pub struct Traffic {
    /// The cars still on the road.
    pub cars: Vec<Car>,
    road: Road,
    length: f64,
    spec: TrafficSpec,
    /// The road model, when it is not the plain straight road.
    general: Option<crate::road::Road>,
}

/// A body ahead or behind: (bumper gap, its speed).
type Neighbour = Option<(f64, f64)>;

impl Traffic {
    /// The scenario's traffic at t = 0.
    pub fn new(s: &Scenario) -> Self {
        let road = s.road();
        let general = if s.road.is_plain() {
            None
        } else {
            s.road.geometry().ok().map(|g| g.0)
        };
        let at = |x: f64, y: f64| match &general {
            None => (x, y),
            Some(g) => {
                let f = g.to_frenet([x, y]);
                (f.s, f.d)
            }
        };
        let cars = s
            .vehicles
            .iter()
            .map(|v| Car {
                id: v.id,
                x: at(v.x, v.y).0,
                y: at(v.x, v.y).1,
                speed: v.speed,
                accel: 0.0,
                desired: v.desired_speed.unwrap_or(v.speed),
                length: v.length,
                width: v.width,
                behaviour: v.behaviour,
                lane: road.nearest_lane(at(v.x, v.y).1),
                lateral_speed: 0.0,
                last_change: f64::NEG_INFINITY,
            })
            .collect();
        Self {
            cars,
            road,
            length: s.road.length,
            spec: s.traffic,
            general,
        }
    }

    /// The road model, when the road is not the plain straight one.
    pub fn general_road(&self) -> Option<&crate::road::Road> {
        self.general.as_ref()
    }

    /// A car's rectangle in the world.
    pub fn world_rect(&self, c: &Car) -> Rect {
        match &self.general {
            None => c.rect(),
            Some(g) => {
                let w = g.to_world(crate::road::Frenet { s: c.x, d: c.y });
                Rect {
                    cx: w[0],
                    cy: w[1],
                    heading: g.reference().point(c.x).heading + c.heading(),
                    length: c.length,
                    width: c.width,
                }
            }
        }
    }

    /// A car's speed in the world: its station rate times `1 − κ·d` \[m/s\].
    pub fn world_speed(&self, c: &Car) -> f64 {
        match &self.general {
            None => c.speed,
            Some(g) => {
                let k = g.reference().point(c.x).curvature;
                c.speed * (1.0 - k * c.y)
            }
        }
    }

    /// A car as perception reports it, in the world.
    pub fn world_observed(&self, c: &Car) -> ObservedVehicle {
        if self.general.is_none() {
            return c.observed();
        }
        let r = self.world_rect(c);
        ObservedVehicle {
            x: r.cx,
            y: r.cy,
            heading: r.heading,
            speed: self.world_speed(c),
            ..c.observed()
        }
    }

    /// A car's trace row (SPEC §9: world x, y).
    pub fn world_row(&self, t: f64, c: &Car) -> crate::sim::trace::Row<'static> {
        let mut row = crate::sim::trace::Row::traffic(t, c);
        if self.general.is_some() {
            let r = self.world_rect(c);
            row.x = r.cx;
            row.y = r.cy;
            row.heading = r.heading;
            row.speed = self.world_speed(c);
        }
        row
    }

    /// Whether lane `lane` exists at station `s` (always on the plain road).
    fn lane_exists(&self, lane: usize, s: f64) -> bool {
        self.general
            .as_ref()
            .is_none_or(|g| g.lanes()[lane].exists_at(s))
    }

    /// IDM acceleration of a car at speed `v` (desired `v0`) behind `leader`.
    fn idm(&self, v: f64, v0: f64, behaviour: Behaviour, leader: Neighbour) -> f64 {
        let follows = |&(gap, _): &(f64, f64)| {
            behaviour == Behaviour::Idm || gap < self.spec.following_range_m
        };
        self.spec
            .idm
            .accel(v, v0, leader.filter(follows))
            .max(-MAX_DECEL)
    }

    /// Nearest body ahead of (`x`, half length `hl`) in lane `lane`, among the cars (except
    /// `skip`) and the ego.
    fn ahead(&self, lane: usize, x: f64, hl: f64, skip: Option<usize>, ego: &EgoBody) -> Neighbour {
        let l = self.road.lanes[lane];
        let mut best: Neighbour = None;
        let mut consider = |cx: f64, chl: f64, lo: f64, hi: f64, speed: f64| {
            if cx > x && in_lane(lo, hi, l) {
                let gap = (cx - chl) - (x + hl);
                if best.is_none_or(|b| gap < b.0) {
                    best = Some((gap, speed));
                }
            }
        };
        for (j, c) in self.cars.iter().enumerate() {
            if Some(j) != skip {
                let (lo, hi) = c.rect().y_extent();
                consider(c.x, 0.5 * c.length, lo, hi, c.speed);
            }
        }
        let (lo, hi) = ego.rect.y_extent();
        consider(ego.rect.cx, 0.5 * ego.rect.length, lo, hi, ego.speed);
        best
    }

    /// Nearest car behind (`x`, half length `hl`) in lane `lane`: (gap, index).
    fn behind(&self, lane: usize, x: f64, hl: f64, skip: Option<usize>) -> Option<(f64, usize)> {
        let l = self.road.lanes[lane];
        let mut best: Option<(f64, usize)> = None;
        for (j, c) in self.cars.iter().enumerate() {
            let (lo, hi) = c.rect().y_extent();
            if Some(j) != skip && c.x < x && in_lane(lo, hi, l) {
                let gap = (x - hl) - (c.x + 0.5 * c.length);
                if best.is_none_or(|b| gap < b.0) {
                    best = Some((gap, j));
                }
            }
        }
        best
    }

    /// Lanes a car is in now.
    fn lanes_of(&self, c: &Car) -> impl Iterator<Item = usize> + '_ {
        let (lo, hi) = c.rect().y_extent();
        self.road
            .lanes
            .iter()
            .enumerate()
            .filter(move |(_, l)| in_lane(lo, hi, **l))
            .map(|(i, _)| i)
    }

    /// Advances by `dt` at time `t` (the step's start) with the ego as given.
    pub fn step(&mut self, t: f64, dt: f64, ego: &EgoBody) {
        let n = self.cars.len();
        let mut acc = Vec::with_capacity(n);
        for (i, c) in self.cars.iter().enumerate() {
            let hl = 0.5 * c.length;
            let mut lanes: Vec<usize> = self.lanes_of(c).collect();
            if !lanes.contains(&c.lane) {
                lanes.push(c.lane);
            }
            let leader = lanes
                .iter()
                .filter_map(|&l| self.ahead(l, c.x, hl, Some(i), ego))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let mut a = self.idm(c.speed, c.desired, c.behaviour, leader);
            // Within the merge zone, the end of a merging lane it has not left yet: a
            // standing car there, followed with the IDM (a cruising car too, whose following
            // range would see it too late to stop).
            if let Some(end) = self.merge_end(c).filter(|e| e - c.x <= MERGE_ZONE_M) {
                let clear = self
                    .merge_target(c.lane, end)
                    .is_some_and(|l| self.lane_exists(l, c.x) && self.gap_is_safe(i, l, ego));
                let stop = end - if clear { MERGE_STOP_M } else { MERGE_MARGIN_M };
                let gap = (stop - (c.x + hl)).max(0.01);
                let at_end = self.spec.idm.accel(c.speed, c.desired, Some((gap, 0.0)));
                a = a.min(at_end).max(-MAX_DECEL);
            }
            acc.push(a);
        }
        self.merge(t, ego);
        if self.spec.mobil {
            self.mobil(t, ego, &acc);
        }
        for (c, a) in self.cars.iter_mut().zip(acc) {
            advance(&mut c.x, &mut c.speed, a, dt);
            c.accel = a;
            if c.lateral_speed != 0.0 {
                let target = self.road.lanes[c.lane].center;
                let dy = c.lateral_speed * dt;
                if (target - c.y).abs() <= dy.abs() {
                    c.y = target;
                    c.lateral_speed = 0.0;
                } else {
                    c.y += dy;
                }
            }
        }
        let end = self.length;
        self.cars.retain(|c| c.x - 0.5 * c.length <= end);
        if let Some(g) = &self.general {
            // A car whose lane has ended took the exit.
            self.cars.retain(|c| g.lanes()[c.lane].exists_at(c.x));
        }
    }

    /// The end station of the merging lane (one with a finite start, SPEC §14) a car is in
    /// and not yet leaving, when it ends.
    fn merge_end(&self, c: &Car) -> Option<f64> {
        let g = self.general.as_ref()?;
        let lane = &g.lanes()[c.lane];
        (lane.start.is_finite() && lane.end.is_finite() && c.lateral_speed == 0.0)
            .then_some(lane.end)
    }

    /// The lane a car merging at station `end` from `lane` goes into: the neighbour present
    /// just after the end (the left one first).
    fn merge_target(&self, lane: usize, end: f64) -> Option<usize> {
        [lane + 1, lane.wrapping_sub(1)]
            .into_iter()
            .find(|&k| k < self.road.lanes.len() && self.lane_exists(k, end + 1.0))
    }

    /// Whether car `i` may move into `lane` now: no body overlaps it there, and the nearest
    /// follower there (the ego included) would brake at most `safe_decel` behind it.
    fn gap_is_safe(&self, i: usize, lane: usize, ego: &EgoBody) -> bool {
        let c = self.cars[i];
        let hl = 0.5 * c.length;
        let safe = self.spec.mobil_params.safe_decel;
        if self
            .ahead(lane, c.x - hl, hl, Some(i), ego)
            .is_some_and(|(gap, _)| gap < 2.0 * hl + 1.0)
        {
            // A body ahead in the lane overlapping, or less than a metre ahead of, the car.
            return false;
        }
        let mut nearest: Option<(f64, f64)> = None; // gap, follower's acceleration
        if let Some((gap, j)) = self.behind(lane, c.x, hl, Some(i)) {
            let f = self.cars[j];
            let a = self.idm(f.speed, f.desired, f.behaviour, Some((gap, c.speed)));
            nearest = Some((gap, a));
        }
        let (lo, hi) = ego.rect.y_extent();
        if ego.rect.cx < c.x && in_lane(lo, hi, self.road.lanes[lane]) {
            let gap = (c.x - hl) - (ego.rect.cx + 0.5 * ego.rect.length);
            if nearest.is_none_or(|(g, _)| gap < g) {
                let a = self
                    .spec
                    .idm
                    .accel(ego.speed, ego.speed, Some((gap, c.speed)))
                    .max(-MAX_DECEL);
                nearest = Some((gap, a));
            }
        }
        nearest.is_none_or(|(gap, a)| gap >= 1.0 && a >= -safe)
    }

    /// Cars in a merging lane within [`MERGE_ZONE_M`] of its end start their change into the
    /// lane that goes on when the gap there is safe (at most one per step, the first by
    /// index; not before `min_interval_s` after their last change).
    fn merge(&mut self, t: f64, ego: &EgoBody) {
        let min_interval = self.spec.mobil_params.min_interval_s;
        for i in 0..self.cars.len() {
            let c = self.cars[i];
            let Some(end) = self.merge_end(&c) else {
                continue;
            };
            if end - c.x > MERGE_ZONE_M
                || t - c.last_change < min_interval
                || c.speed < MERGE_MIN_SPEED
            {
                continue;
            }
            let Some(lane) = self.merge_target(c.lane, end) else {
                continue;
            };
            let dy = self.road.lanes[lane].center - c.y;
            let duration = LANE_CHANGE_S.max(dy.abs() / (0.25 * c.speed));
            let room = end - (c.x + 0.5 * c.length);
            if room < 0.75 * duration * c.speed + MERGE_STOP_M
                || !self.lane_exists(lane, c.x)
                || !self.gap_is_safe(i, lane, ego)
            {
                continue;
            }
            let c = &mut self.cars[i];
            c.lateral_speed = dy / duration;
            c.lane = lane;
            c.last_change = t;
            return;
        }
    }

    /// MOBIL decisions (at most one car starts a change per step, the first by index).
    fn mobil(&mut self, t: f64, ego: &EgoBody, acc: &[f64]) {
        let mp = self.spec.mobil_params;
        for i in 0..self.cars.len() {
            let c = self.cars[i];
            if c.lateral_speed != 0.0 || t - c.last_change < mp.min_interval_s {
                continue;
            }
            let hl = 0.5 * c.length;
            let mut best: Option<(f64, usize)> = None;
            for lane in [c.lane.wrapping_sub(1), c.lane + 1] {
                if lane >= self.road.lanes.len() || !self.lane_exists(lane, c.x) {
                    continue;
                }
                // Not into a merging lane near its end.
                if let Some(g) = &self.general {
                    let l = &g.lanes()[lane];
                    if l.start.is_finite() && l.end.is_finite() && l.end - c.x < MERGE_ZONE_M {
                        continue;
                    }
                }
                let lead_new = self.ahead(lane, c.x, hl, Some(i), ego);
                let a_self_new = self.idm(c.speed, c.desired, c.behaviour, lead_new);
                // The new follower: its acceleration behind us, and behind its old leader.
                let (mut d_new, mut safe) = (0.0, true);
                if let Some((gap, j)) = self.behind(lane, c.x, hl, Some(i)) {
                    if gap < 0.0 {
                        continue;
                    }
                    let f = self.cars[j];
                    let with = self.idm(f.speed, f.desired, f.behaviour, Some((gap, c.speed)));
                    safe = with >= -mp.safe_decel;
                    d_new = with - acc[j];
                }
                if !safe {
                    continue;
                }
                // The ego, when it is the nearest body behind in the new lane, is the new
                // follower: the change must not make it brake harder than `safe_decel` either,
                // judged as a driver holding its speed (IDM with v0 = its speed).
                let (lo, hi) = ego.rect.y_extent();
                if ego.rect.cx < c.x && in_lane(lo, hi, self.road.lanes[lane]) {
                    let gap = (c.x - hl) - (ego.rect.cx + 0.5 * ego.rect.length);
                    let nearest = self
                        .behind(lane, c.x, hl, Some(i))
                        .is_none_or(|(g, _)| gap < g);
                    if nearest {
                        if gap < 0.0 {
                            continue;
                        }
                        let with = self
                            .spec
                            .idm
                            .accel(ego.speed, ego.speed, Some((gap, c.speed)))
                            .max(-MAX_DECEL);
                        if with < -mp.safe_decel {
                            continue;
                        }
                        d_new = with;
                    }
                }
                // The old follower gains our leader.
                let mut d_old = 0.0;
                if let Some((gap, j)) = self.behind(c.lane, c.x, hl, Some(i)) {
                    let f = self.cars[j];
                    let lead = self.ahead(c.lane, f.x, 0.5 * f.length, Some(j), ego);
                    let lead = lead.filter(|l| l.0 > gap);
                    d_old = self.idm(f.speed, f.desired, f.behaviour, lead) - acc[j];
                }
                let own = a_self_new - acc[i];
                let gain = own + mp.politeness * (d_new + d_old);
                if own > 0.0 && gain > mp.threshold && best.is_none_or(|b| gain > b.0) {
                    best = Some((gain, lane));
                }
            }
            if let Some((_, lane)) = best {
                let target = self.road.lanes[lane].center;
                let c = &mut self.cars[i];
                c.lateral_speed = (target - c.y) / LANE_CHANGE_S;
                c.lane = lane;
                c.last_change = t;
                return;
            }
        }
    }

    /// The cars within `[x − behind, x + ahead]` as perception reports them, in id order.
    pub fn observe(&self, x: f64, ahead: f64, behind: f64) -> Vec<ObservedVehicle> {
        let mut v: Vec<ObservedVehicle> = self
            .cars
            .iter()
            .filter(|c| c.x >= x - behind && c.x <= x + ahead)
            .map(Car::observed)
            .collect();
        v.sort_by_key(|o| o.id);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scenario::{Scenario, VehicleSpec};

    fn spec(id: u64, x: f64, y: f64, speed: f64) -> VehicleSpec {
        VehicleSpec {
            id,
            x,
            y,
            speed,
            desired_speed: None,
            length: 4.8,
            width: 1.9,
            behaviour: Behaviour::Cruise,
        }
    }

    fn far_ego() -> EgoBody {
        EgoBody {
            rect: Rect {
                cx: -1e4,
                cy: 2.0,
                heading: 0.0,
                length: 4.8,
                width: 1.875,
            },
            speed: 0.0,
        }
    }

    #[test]
    fn a_lone_cruiser_keeps_its_speed_and_a_follower_settles_behind_a_slower_leader() {
        let mut s = Scenario::s1();
        s.road.length = 1e5;
        s.vehicles = vec![spec(1, 0.0, 2.0, 30.0), spec(2, 60.0, 2.0, 20.0)];
        let mut tr = Traffic::new(&s);
        let ego = far_ego();
        for i in 0..1200 {
            tr.step(i as f64 * 0.1, 0.1, &ego);
        }
        let (f, l) = (tr.cars[0], tr.cars[1]);
        assert!((l.speed - 20.0).abs() < 1e-9, "the leader cruises");
        assert!(
            (f.speed - 20.0).abs() < 0.05,
            "the follower matches: {}",
            f.speed
        );
        let gap = (l.x - 2.4) - (f.x + 2.4);
        // IDM equilibrium at Δv = 0: s = s0 + v·T / sqrt(1 − (v/v0)^δ) with v0 = 30.
        let eq = (2.0 + 20.0 * 1.5) / (1.0 - (20.0f64 / 30.0).powi(4)).sqrt();
        assert!((gap - eq).abs() < 1.0, "gap {gap} vs {eq}");
    }

    #[test]
    fn traffic_brakes_for_the_ego_in_its_lane_and_ignores_it_elsewhere() {
        let mut s = Scenario::s1();
        s.vehicles = vec![spec(1, 0.0, 2.0, 30.0), spec(2, 0.0, 6.0, 30.0)];
        let mut tr = Traffic::new(&s);
        let ego = EgoBody {
            rect: Rect {
                cx: 35.0,
                cy: 2.0,
                heading: 0.0,
                length: 4.8,
                width: 1.875,
            },
            speed: 20.0,
        };
        tr.step(0.0, 0.1, &ego);
        assert!(tr.cars[0].accel < -1.0, "{}", tr.cars[0].accel);
        assert_eq!(tr.cars[1].accel, 0.0);
        // An ego straddling both lanes is in both.
        let mid = EgoBody {
            rect: Rect {
                cy: 4.0,
                ..ego.rect
            },
            ..ego
        };
        let mut tr = Traffic::new(&s);
        tr.step(0.0, 0.1, &mid);
        assert!(tr.cars[0].accel < -1.0 && tr.cars[1].accel < -1.0);
    }

    #[test]
    fn mobil_overtakes_a_slow_leader_when_enabled() {
        let mut s = Scenario::s1();
        s.road.length = 1e5;
        s.vehicles = vec![spec(1, 0.0, 2.0, 30.0), spec(2, 40.0, 2.0, 20.0)];
        s.traffic.mobil = true;
        let mut tr = Traffic::new(&s);
        for i in 0..200 {
            tr.step(i as f64 * 0.1, 0.1, &far_ego());
        }
        assert_eq!(tr.cars[0].lane, 1);
        assert!((tr.cars[0].y - 6.0).abs() < 1e-9);
        assert!(tr.cars[0].x > tr.cars[1].x, "it passed");
        s.traffic.mobil = false;
        let mut tr = Traffic::new(&s);
        for i in 0..200 {
            tr.step(i as f64 * 0.1, 0.1, &far_ego());
        }
        assert_eq!(tr.cars[0].lane, 0);
    }

    #[test]
    fn mobil_does_not_cut_in_front_of_a_close_faster_ego() {
        // Car 1 (30 m/s) behind a 20 m/s leader wants the left lane; the ego drives there
        // 15 m behind it at 32 m/s: changing would make the ego brake far harder than 2 m/s².
        let mut s = Scenario::s1();
        s.road.length = 1e5;
        s.vehicles = vec![spec(1, 0.0, 2.0, 30.0), spec(2, 40.0, 2.0, 20.0)];
        s.traffic.mobil = true;
        let ego_at = |cx: f64| EgoBody {
            rect: Rect {
                cx,
                cy: 6.0,
                heading: 0.0,
                length: 4.8,
                width: 1.875,
            },
            speed: 32.0,
        };
        let mut tr = Traffic::new(&s);
        tr.step(0.0, 0.1, &ego_at(-20.0));
        assert_eq!(tr.cars[0].lane, 0, "it stays in front of the ego's lane");
        // With the ego far behind, the same change is taken.
        let mut tr = Traffic::new(&s);
        tr.step(0.0, 0.1, &ego_at(-400.0));
        assert_eq!(tr.cars[0].lane, 1);
    }
}
