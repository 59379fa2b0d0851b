//! Routes and lanes that end (SPEC §14), for [`super::frame::InRoadFrame`]: which lane the
//! route demands this cycle, and the ends of lanes as stationary obstacles.
//!
//! The lane choice itself is unchanged: it already weighs a demanded lane
//! ([`super::LaneChoiceSettings::route_cost`] per lane of distance). This module only decides
//! *when* a lane is demanded:
//!
//! * a route demand "lane k by station S" is passed on once the ego's front is within
//!   [`RouteSettings::margin_m`] + [`RouteSettings::route_per_change_m`] · (lanes − 1) of S
//!   (so there is room for every lane change the road may need, in dense traffic; before
//!   that the ego drives as it likes), and as long as lane k goes on;
//! * a lane that ends ahead is left in time: when the lane the ego is in (or is demanded)
//!   ends within `max(end_min_m, end_warning_s · v)` + `per_change_m`, the nearest lane that
//!   goes on beyond the end is demanded instead — unless it is the route's own lane, which
//!   leaves the road with the ego (an exit);
//! * beside a lane that ends soon, has ended or has not begun, the ego's own lane is demanded
//!   (it stays rather than move over into a lane that ends);
//! * the end of a lane (other than the route's) and the start of one are stationary
//!   car-sized obstacles in it ([`lane_walls`]), so the X–T search and the NLP stop short of
//!   them if the ego cannot leave in time.
//!
//! While the route's own lane is demanded, [`route_cycle`] also tells the planner how much
//! road is left for the next lane change towards it ([`RouteCycle`], passed with
//! [`super::MotionPlanner::plan_on_route`]): the IA planner's lane choice then seeks a gap in
//! the next lane and accepts shorter gaps as that road runs out (`planner/lane.rs`).

use crate::predict::ObstaclePrediction;
use crate::road::{Road, RouteDemand};

/// When route demands and lane ends are acted on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteSettings {
    /// Road per lane change that may be needed before a lane that ends \[m\]. Default 500.
    pub per_change_m: f64,
    /// Road per lane change that may be needed before a route's station \[m\]. Default 1000:
    /// in dense traffic a lane change may wait long for a gap it can take (every gap of a
    /// platoon at its own time gap is too short for the ego and a courteous gap behind it),
    /// and a gap in a slow lane drifts by a faster ego only at the speed difference. With
    /// 500 m (the value for lane ends), the `exit` built-in (three lanes, the ego starting in
    /// the left one 2500 m before the station) reached the exit lane in time in 42 of 50
    /// seeds (IA planner), with 750 m in 44, with 1000 m in 50: a driver who knows of an exit
    /// two lane changes away 2.5 km ahead in dense traffic keeps right from the start.
    pub route_per_change_m: f64,
    /// Road kept in reserve before the demanded station \[m\]. Default 500.
    pub margin_m: f64,
    /// A lane that ends within this time at the current speed is left \[s\]. Default 15.
    pub end_warning_s: f64,
    /// ... or within this distance \[m\]. Default 300.
    pub end_min_m: f64,
    /// Lane ends and starts this far ahead become obstacles \[m\]. Default 400.
    pub wall_range_m: f64,
}

impl Default for RouteSettings {
    fn default() -> Self {
        Self {
            per_change_m: 500.0,
            route_per_change_m: 1000.0,
            margin_m: 500.0,
            end_warning_s: 15.0,
            end_min_m: 300.0,
            wall_range_m: 400.0,
        }
    }
}

/// What the route needs of the next lane change in a cycle: the lane it demands and the road
/// left for the next change towards it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteCycle {
    /// The demanded lane (index from the right).
    pub lane: usize,
    /// Road from the ego's front to the station by which the next lane change towards
    /// [`Self::lane`] is due \[m\]: the demand's station less [`RouteSettings::route_per_change_m`]
    /// for every further change (negative once it has passed). In the demanded lane, the road
    /// to the demand's station.
    pub room_m: f64,
}

/// The [`RouteCycle`] of a cycle whose demanded lane ([`route_lane`]) is `lane`, for an ego
/// whose front is at station `s` at offset `d`: `None` unless `lane` is the route's own
/// (a lane demanded because another ends, or the ego's own lane kept, has no deadline here).
pub fn route_cycle(
    road: &Road,
    s: f64,
    d: f64,
    demand: Option<RouteDemand>,
    lane: Option<usize>,
    set: &RouteSettings,
) -> Option<RouteCycle> {
    let dm = demand?;
    if lane != Some(dm.lane) {
        return None;
    }
    let current = road.nearest_lane(s, d)?;
    let further = current.abs_diff(dm.lane).saturating_sub(1) as f64;
    Some(RouteCycle {
        lane: dm.lane,
        room_m: dm.by_station - s - set.route_per_change_m * further,
    })
}

/// Ids of the lane-end obstacles: `WALL_ID_BASE − 2·lane` (end), `− 2·lane − 1` (start).
pub const WALL_ID_BASE: u64 = u64::MAX;

/// Whether an obstacle id is one of [`lane_walls`]'.
pub fn is_wall(id: u64) -> bool {
    id > WALL_ID_BASE - 1000
}

/// The lane the route demands this cycle, for an ego whose front is at station `s` at offset
/// `d` and speed `v`; `given` is a demand of the scene itself (kept when nothing here applies).
pub fn route_lane(
    road: &Road,
    s: f64,
    d: f64,
    v: f64,
    demand: Option<RouteDemand>,
    given: Option<usize>,
    set: &RouteSettings,
) -> Option<usize> {
    let n = road.lanes().len();
    let current = road.nearest_lane(s, d)?;
    let mut want = given;
    if let Some(dm) = demand {
        let goes_on = dm.lane < n && s <= road.lanes()[dm.lane].end;
        let reach = set.margin_m + set.route_per_change_m * (n.saturating_sub(1)) as f64;
        if goes_on && dm.by_station - s <= reach {
            want = Some(dm.lane);
        }
    }
    let lane = want.unwrap_or(current);
    let end = road.lanes()[lane].end;
    let exits = demand.is_some_and(|dm| dm.lane == lane);
    let warn = set.end_min_m.max(set.end_warning_s * v) + set.per_change_m;
    let ends_soon = |k: usize| {
        let (st, e) = (road.lanes()[k].start, road.lanes()[k].end);
        (e.is_finite() && e - s <= warn && demand.is_none_or(|dm| dm.lane != k)) || st > s
    };
    if want.is_none() && !ends_soon(current) {
        // In a lane that goes on beside one that ends soon, has ended or has not begun: stay,
        // rather than move over for a speed gain that ends with the lane.
        let beside = [current.wrapping_sub(1), current + 1];
        if beside.iter().any(|&k| k < n && ends_soon(k)) {
            want = Some(current);
        }
    }
    if end.is_finite() && !exits && end - s <= warn {
        // The nearest lane (to this one) that goes on beyond the end.
        let beyond = end + 1.0;
        let next = (0..n)
            .filter(|&k| road.lanes()[k].exists_at(beyond))
            .min_by_key(|&k| (k.abs_diff(lane), k));
        if next.is_some() {
            want = next;
        }
    }
    want
}

/// Stationary obstacles (`n + 1` poses), one car-sized block (5 m × 2 m on the lane's centre
/// line) just beyond the end of each lane that ends within 50 m behind and
/// [`RouteSettings::wall_range_m`] ahead of station `s` (not the route's lane, which leaves the
/// road with the ego), and one just before the start of each lane that begins there. Short
/// blocks, because the NLP covers every obstacle with a few circles: a long wall's circles
/// would cover the neighbouring lanes too. Beyond the block, a lane that has ended is kept
/// out of by [`route_lane`] (the ego stays in its lane beside it) and by the world check of
/// the plan against the true edges.
pub fn lane_walls(
    road: &Road,
    s: f64,
    demand: Option<RouteDemand>,
    n: usize,
    set: &RouteSettings,
) -> Vec<ObstaclePrediction> {
    let mut out = Vec::new();
    let wall = |id: u64, from: f64, d: f64| ObstaclePrediction {
        id,
        length: 5.0,
        width: 2.0,
        poses: vec![[from + 2.5, d, 0.0]; n + 1],
        cov: vec![[0.0, 0.0, 0.0]; n + 1],
    };
    let (lo, hi) = (s - 50.0, s + set.wall_range_m);
    for (k, lane) in road.lanes().iter().enumerate() {
        let id = WALL_ID_BASE - 2 * k as u64;
        let exits = demand.is_some_and(|dm| dm.lane == k);
        let e = lane.end;
        if e.is_finite() && !exits && (lo..=hi).contains(&e) {
            out.push(wall(id, e, lane.center_at(e)));
        }
        let st = lane.start;
        if st.is_finite() && (lo..=hi).contains(&st) {
            out.push(wall(id - 1, st - 5.0, lane.center_at(st)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::builtin;

    #[test]
    fn the_exit_is_demanded_with_room_for_every_lane_change_and_kept() {
        let (road, route) = builtin::exit();
        let set = RouteSettings::default();
        let at = |s: f64, d: f64| route_lane(&road, s, d, 30.0, Some(route), None, &set);
        // The demand is passed on 500 m + 1000 m per lane change before the station: on a
        // three-lane road 2500 m, so a station farther away leaves the ego free.
        let far = RouteDemand {
            lane: 0,
            by_station: 2600.0,
        };
        let far_at = |s: f64| route_lane(&road, s, 10.0, 30.0, Some(far), None, &set);
        assert_eq!(
            far_at(99.0),
            None,
            "far from the exit the ego drives as it likes"
        );
        assert_eq!(
            far_at(101.0),
            Some(0),
            "2500 m before the station: two changes"
        );
        assert_eq!(at(1.0, 10.0), Some(0));
        assert_eq!(at(2600.0, 2.0), Some(0), "the exit lane is kept to its end");
        // No walls for the route's own lane.
        assert!(lane_walls(&road, 2500.0, Some(route), 20, &set).is_empty());
        // The room for the next change: from the left lane, one change more follows it.
        let cycle = |s: f64, d: f64| {
            let lane = at(s, d);
            route_cycle(&road, s, d, Some(route), lane, &set)
        };
        let c = cycle(1001.0, 10.0).unwrap();
        assert_eq!((c.lane, c.room_m), (0, 2500.0 - 1001.0 - 1000.0));
        assert_eq!(cycle(1200.0, 6.0).unwrap().room_m, 1300.0);
        assert_eq!(cycle(2600.0, 2.0).unwrap().room_m, -100.0);
        // A lane demanded because another ends has no deadline here.
        assert_eq!(route_cycle(&road, 2300.0, 2.0, None, Some(1), &set), None);
    }

    #[test]
    fn a_lane_that_ends_is_left_in_time_and_walled() {
        let (road, _) = builtin::exit();
        let set = RouteSettings::default();
        // Without the route, lane 0 is an ordinary lane that ends at 2700 m.
        assert_eq!(route_lane(&road, 1000.0, 2.0, 30.0, None, None, &set), None);
        let warn = 2700.0 - (15.0 * 30.0 + 500.0);
        assert_eq!(
            route_lane(&road, warn + 1.0, 2.0, 30.0, None, None, &set),
            Some(1)
        );
        assert_eq!(
            route_lane(&road, warn + 1.0, 2.0, 30.0, None, Some(0), &set),
            Some(1),
            "a scene's demand for the ending lane gives way"
        );
        let w = lane_walls(&road, 2400.0, None, 20, &set);
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].poses[0], [2702.5, 2.0, 0.0]);
        assert!(is_wall(w[0].id));
        assert!(lane_walls(&road, 2200.0, None, 20, &set).is_empty());
        // Past the end, the ego in the middle lane stays there (lane 0 has gone).
        assert!(lane_walls(&road, 2800.0, None, 20, &set).is_empty());
        assert_eq!(
            route_lane(&road, 2800.0, 6.0, 30.0, None, None, &set),
            Some(1)
        );
    }
}
