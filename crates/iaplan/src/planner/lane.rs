//! Lane choice (SPEC §4): one X–T search per candidate lane (the current one and its
//! neighbours), a score per lane, and hysteresis so that the target does not flip between
//! cycles without a real change in the scene.
//!
//! # Score
//!
//! ```text
//! score = J_xt                                   (progress, speed, comfort, collision depth)
//!       + lane_change_cost · |y_lane − y_ego| / w   (each lane change is a manoeuvre)
//!       + route_cost · |lane − route|               (the route's demand, when it has one)
//!       + risk_cost · [profile not safe, or the merge not courteous]
//! ```
//!
//! `y_lane` is the lane's centre, `y_ego` the ego's and `w` the current lane's width: the
//! lanes still to cross, 0 for the current lane with the ego on its centre and 1 for a
//! neighbour. Counted from the ego's position rather than by lane index, the cost moves
//! continuously from one lane's score to the other's during a lane change (by index it
//! jumped by twice the cost as the ego's centre crossed the line, and at the line a change
//! half done cost nothing to give up and the full cost to finish).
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
//! # Lanes that cannot win
//!
//! The current lane is searched first, then its neighbours, each against the lowest score so
//! far ([`LaneChoiceSettings::prune_losing_lanes`]): the search stops as soon as the cheapest
//! profile it has left, plus the lane's change and route costs, scores above it
//! ([`crate::heuristic::search_lane_bounded_into`]). The search's heuristic is consistent, so
//! that cheapest `f` is a lower bound of the lane's cost, and a lane stopped this way cannot be
//! the lowest score; the hysteresis only ever compares the held lane with the lowest, so the
//! choice is the one every lane searched to the end gives (`tests/planner_prune.rs`: every plan
//! bit for bit, in closed loop). The held lane of a change under way is searched to the end (its
//! score and safety decide whether the change goes on), and so is every lane on a route or with
//! passing on (they search again on what they find). In dense traffic the lane the ego keeps
//! usually scores far below its neighbour's least-bad profile, so the neighbour's search stops
//! after a fraction of its expansions.
//!
//! # Hysteresis
//!
//! The chosen lane is held. A held lane is given up when
//! * it is no longer a candidate (the ego is no longer in or beside it), or
//! * its profile is not collision-free while another lane's is, or
//! * it has been held for at least [`LaneChoiceSettings::min_hold_s`] and another lane's score
//!   has been lower by more than [`LaneChoiceSettings::switch_cost`] on every cycle for at
//!   least [`LaneChoiceSettings::switch_persist_s`] (default 0: at once). With a wait, a
//!   score that jumps for a few cycles (a car in the interactive traffic moving across a lane
//!   line, its prediction briefly in both lanes) does not start a lane change that is given
//!   up once the hold has passed.
//!
//! The last reason does not apply while a change to the held lane is under way: from the
//! moment the ego's centre has covered [`LaneChoiceSettings::commit_fraction`] (a quarter) of
//! the way to the held lane's centre until it is within a tenth of a lane width of it
//! ([`LaneSelector::choose_on`], which the planner calls), a change begun is finished unless its
//! lane becomes unsafe. Giving up for a better score, the interactive traffic's changes turned
//! back on 1.2 decisions per run more than they completed (`iaplan e2 --seeds 0..100 --traffic
//! interactive`), most of them with the ego's centre a few centimetres from the line; with the
//! commitment 0.1, at 113.74 against 113.63 s mean travel time, RMS jerk 0.440 against 0.445
//! m/s³, and the soak's scenes colliding as before (`docs/soak.md`, the firm brake's section).
//!
//! Without a held lane the lowest score wins; ties go to the lane nearer the current one, then
//! the lower index.
//!
//! # Routes
//!
//! A route demand with a station ("lane k by station S", SPEC §14) reaches the lane choice with
//! the road left for the next lane change towards lane k ([`RouteCycle::room_m`], from
//! `planner/route.rs`). The demanded lane's `route_cost` alone is not enough in dense traffic:
//! a lane whose gap is unsafe now is never chosen, and an ego that keeps its own lane's speed
//! (about the target lane's in slow traffic) never sees a gap drift alongside. So, with a
//! [`RouteCycle`]:
//!
//! * **Shorter gaps as the road runs out.** A lane between the current one and lane k
//!   (both included) whose profile is not safe is searched again with the time gap behind a car
//!   shortened towards [`LaneChoiceSettings::merge_headway_s`] and the standstill gap towards
//!   [`LaneChoiceSettings::merge_standstill_gap`], by the urgency `u` (0 while the room is at
//!   least [`LaneChoiceSettings::merge_relax_from_m`], 1 from
//!   [`LaneChoiceSettings::merge_relax_full_m`] on, linear between; the current lane takes
//!   `u = 1`, so that a lane entered at a short gap is not left again because of it). The
//!   second profile is used when it is safe. Every other check stays: the car behind the ego
//!   in the new lane must still need at most [`LaneChoiceSettings::merge_follower_brake`]
//!   (MOBIL's safety criterion, IDM as [`LaneChoiceSettings::follower_idm`]), the profile must
//!   keep out of every car's (shorter) gap over the whole horizon and the plan passes the same
//!   independent check. The comfort band of the search keeps pulling the ego back to
//!   [`XtParams::comfort_headway`] behind its new leader.
//! * **The route's weight grows** from [`LaneChoiceSettings::route_cost`] to
//!   [`LaneChoiceSettings::route_cost_urgent`] per lane with the same urgency, so that a safe
//!   lane towards the route wins over the comfort band's cost of a shorter gap.
//! * **Gap seeking.** While the next lane towards lane k is not safe, the current lane is
//!   searched with a desired speed that lines the ego up with a gap in that lane
//!   ([`gap_speed`]): of the gaps that are long enough at `u = 1` (a time gap of
//!   `merge_headway_s` behind the car ahead, the courtesy gap ahead of the car behind), the
//!   one whose slot needs the least speed change `|v_gap + Δ/T − v|` (`Δ` the distance from
//!   the ego's front to the slot, a point of the gap at least [`GAP_SLACK_M`] inside its
//!   feasible stretch or its middle; `T` the time left for the change at the ego's speed, at
//!   least `τ` = [`LaneChoiceSettings::gap_time_s`] and at most [`GAP_MAX_TIME_S`]; the speed
//!   no higher than the ego's own lane allows); the chosen gap is kept while it stays within
//!   [`GAP_SWITCH_MPS`] of the best. The desired speed becomes
//!   `v_gap + (Δ − T_d·(v − v_gap))/τ` (`T_d` = [`LaneChoiceSettings::gap_damping_s`]), within
//!   [`LaneChoiceSettings::gap_speed_band`] of the gap's speed and not above the ego's own
//!   desired speed: the search slows down or speeds up within its comfort limits and the ego
//!   rides alongside the gap until the next lane is safe to enter.
//!
//! Without a [`RouteCycle`] (no route, a lane demand without a station such as S1's, or a
//! lane demanded because another ends) none of this runs and every lane is searched as
//! before, bit for bit.
//!
//! # Passing
//!
//! A neighbouring lane's own X–T profile only says how fast the ego could go *in* it. A
//! slower lane with a long gap is how a car passes its own lane's leader (in, past, back),
//! and the lane's own profile, which ends behind that lane's slower cars, never shows it.
//! With [`LaneChoiceSettings::passing`] (off by default) and no route demand, while the own
//! lane's profile is limited by a slower car (its mean speed more than 1 m/s below the
//! desired), each neighbour `m` is also judged as compound manoeuvres *own lane for `T_1`,
//! `m` for `T_2`, own lane again* ([`PASS_LEAVE_S`], [`PASS_STAY_S`]; `T_2 = ∞` is a plain
//! change), each one X–T search over [`PASS_HORIZON_S`] in which a lane's cars are present
//! while the ego is in that lane (from the change into it, and for the merge window after
//! leaving it). These searches keep [`PASS_BEHIND_GAP_M`] behind the ego (5 m of bumper gap
//! after a cut-in) and have no comfort band; they are compared with the own lane searched
//! the same way, and a compound's gain (less its lane changes) is taken off the own lane's
//! score: a compound leaving now scores lane `m`, a later one the own lane (its speeds
//! prepare the change), which hands its score to `m` as soon as `m` is safe now with the
//! longer gap behind the ego.

use super::route::RouteCycle;
use crate::heuristic::{
    search_lane, search_lane_bounded_into, XtEgo, XtError, XtParams, XtProfile,
};
use crate::predict::ObstaclePrediction;
use crate::scene::idm::IdmParams;
use crate::scene::{Lane, Road};

/// How lanes are scored and how long a choice is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneChoiceSettings {
    /// Cost per lane of lateral distance from the ego's centre to a lane's centre (the
    /// distance over the current lane's width): 0 for the current lane with the ego on its
    /// centre, this much for a neighbour. Measured from where the ego is, so a lane change
    /// half done costs as much to finish as to give up, and neither lane's score jumps as
    /// the ego crosses the line. Default 30 (a lane change must gain about 1 m/s over 10 s
    /// to be worth it).
    pub lane_change_cost: f64,
    /// Cost of each lane of distance from the route's lane, when the route demands one.
    /// Default 3000: it outweighs any speed gain, but not a collision.
    pub route_cost: f64,
    /// The route's cost per lane of distance when its next lane change is fully urgent (module
    /// doc, "Routes"; between [`Self::route_cost`] and this by the urgency). Default 1e5: a
    /// lane entered at a short gap pays the search's comfort band (several thousand), which
    /// [`Self::route_cost`] alone did not outweigh, but still not a collision.
    pub route_cost_urgent: f64,
    /// Cost added to a lane whose profile is not safe. Default 1e6.
    pub risk_cost: f64,
    /// Total penetration (summed over the collision checks) up to which a profile is safe
    /// \[m\]. Default 0.1 (the occupied regions include a time gap of `T·v` ≈ 30 m).
    pub violation_tolerance: f64,
    /// A held lane is given up only for a score lower by more than this. Default 100.
    pub switch_cost: f64,
    /// A chosen lane is held at least this long unless it becomes unsafe \[s\]. Default 3.
    pub min_hold_s: f64,
    /// Another lane must be better by [`Self::switch_cost`] on every cycle for at least this
    /// long before a held lane is given up for it, unless the held lane is unsafe \[s\].
    /// Default 0 (no wait). Measured with 1 s (`iaplan e2 --seeds 0..50 --json`, with and
    /// without `--traffic interactive`): decision switches beyond lane changes per run 0.98 →
    /// 0.40 in the interactive traffic (0.64 over seeds 0..100), travel time and jerk within
    /// noise in both traffic models; but the soak (`iaplan soak --scenes 1000`) had 49
    /// at-fault collisions against 41 without the wait (14 scenes newly colliding, 5 no
    /// longer), so it is off.
    pub switch_persist_s: f64,
    /// A lane change under way is given up only when its lane is unsafe (not for a lower
    /// score) once the ego's centre has covered this fraction of the way to its lane's
    /// centre, until it is within a tenth of a lane width of it ([`LaneSelector::choose_on`]).
    /// Default 0.25 (1 m of a 4 m lane); 1 never commits.
    pub commit_fraction: f64,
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
    /// The shortest time gap behind a car that a lane on the way to a route's lane is entered
    /// with, when its room has run out (module doc, "Routes") \[s\]. Default 0.6: a 50 m gap
    /// (bumper to bumper) at 23 m/s then leaves room for the 4.8 m ego, 2 + 0.6·23 m ahead of
    /// it and the 26 m that the car behind (IDM, time gap 1.5 s) needs to brake at most 2 m/s²
    /// at the same speed.
    pub merge_headway_s: f64,
    /// The standstill gap behind a car at full urgency \[m\]. Default 2 (IDM's jam distance).
    pub merge_standstill_gap: f64,
    /// The courtesy limit for a lane on the way to a route's lane that the ego is already
    /// moving into (the held target) \[m/s²\]. Default 3 (the interactive traffic's own MOBIL
    /// limit): a change begun at [`Self::merge_follower_brake`] is not given up when the car
    /// behind would need a little more a cycle later.
    pub merge_commit_brake: f64,
    /// Room for the next lane change above which gaps are judged as usual \[m\]. Default 1000.
    pub merge_relax_from_m: f64,
    /// Room below which the shortest gaps are accepted \[m\]. Default 500.
    pub merge_relax_full_m: f64,
    /// Time in which gap seeking means to close the distance to its slot \[s\]. Default 5.
    pub gap_time_s: f64,
    /// Gap seeking's desired speed stays within this of the gap's speed \[m/s\]. Default 4.
    pub gap_speed_band: f64,
    /// Gap seeking's damping: the distance to the slot counts less by this time times the
    /// ego's speed relative to the gap \[s\]. Default 3.
    pub gap_damping_s: f64,
    /// Judge compound manoeuvres (a pass through a neighbour's gap and back, a lane change
    /// prepared by the speed; module doc, "Passing"). Default false: measured on E2 seeds
    /// 0..20 (`iaplan e2 --seeds 0..20 --jobs 2 --json`, a build with it on) it gains 0.1 s
    /// of mean travel time (109.42 s against 109.54 s) for 0.5 more decision switches per
    /// run and several times the heuristic's time.
    pub passing: bool,
    /// Stop a neighbouring lane's search as soon as it cannot be the best lane: once its
    /// X–T search's cheapest open node, with the lane's change and route costs, scores above
    /// the best lane searched so far (the current lane is searched first). The choice is the
    /// same as with every lane searched to the end (the search's heuristic is consistent, so
    /// the cost it stops at is a lower bound); such a lane's [`LaneOption`] then carries that
    /// lower bound as its score, is not safe, and its profile is marked
    /// [`XtProfile::pruned`]. The lane held by a lane change under way, and every lane on a
    /// route or with passing on, are always searched to the end. Default true.
    pub prune_losing_lanes: bool,
    /// A lower score makes the held lane give way only to a lane that is safe: between two
    /// lanes whose profiles both intrude (or whose merge is not courteous) the held one is
    /// kept and braked in, instead of a change into the other intrusion. Default false
    /// (measured, not shipped; `docs/soak.md`, "A car cutting in ahead, kept behind"): over
    /// seeds 0..100 of the interactive traffic it took the RMS jerk from 0.44 to 0.38 m/s³
    /// (seeds 56 and 79: 3.59 and 4.13 → 0.49 and 0.46, whose emergency stops followed such
    /// changes) and the smallest gap from 5.30 to 5.69 m, but added a hard-brake event (seed
    /// 2), and over soak scenes 0..1000 it raised the fallback plans by two fifths.
    pub safe_switches_only: bool,
}

/// Gap seeking keeps its gap unless another needs a speed change smaller by this \[m/s\].
pub const GAP_SWITCH_MPS: f64 = 1.0;

/// Gap seeking judges the speed change to a gap over the time left for the lane change, at
/// most this long \[s\].
pub const GAP_MAX_TIME_S: f64 = 30.0;

/// Gap seeking lines the ego up at least this far inside a gap's feasible stretch \[m\].
pub const GAP_SLACK_M: f64 = 10.0;

impl Default for LaneChoiceSettings {
    fn default() -> Self {
        Self {
            lane_change_cost: 30.0,
            route_cost: 3000.0,
            route_cost_urgent: 1e5,
            risk_cost: 1e6,
            violation_tolerance: 0.1,
            switch_cost: 100.0,
            min_hold_s: 3.0,
            switch_persist_s: 0.0,
            commit_fraction: 0.25,
            merge_window_s: 4.0,
            merge_follower_brake: 2.0,
            follower_idm: IdmParams::default(),
            merge_headway_s: 0.6,
            merge_standstill_gap: 2.0,
            merge_commit_brake: 3.0,
            merge_relax_from_m: 1000.0,
            merge_relax_full_m: 500.0,
            gap_time_s: 5.0,
            gap_speed_band: 4.0,
            gap_damping_s: 3.0,
            passing: false,
            prune_losing_lanes: true,
            safe_switches_only: false,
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

/// What one cycle's lane search is given besides the lanes: the obstacles, the horizon, the
/// ego's search parameters and the settings.
#[derive(Clone, Copy)]
pub(crate) struct LaneSearch<'a> {
    pub obstacles: &'a [ObstaclePrediction],
    pub n: usize,
    pub dt: f64,
    pub xt_ego: &'a XtEgo,
    pub xt: &'a XtParams,
    pub settings: &'a LaneChoiceSettings,
}

/// Runs the search for every candidate lane: the current lane and its neighbours. With a
/// [`RouteCycle`] (`route`), the route's lanes are searched again at a shorter gap when not
/// safe, and while the next lane towards the route's is not safe the current lane's profile
/// lines the ego up with a gap in it (module doc, "Routes"; `gap` is the gap kept between
/// cycles).
pub(crate) fn evaluate_lanes(
    road: &Road,
    ego: EgoStation,
    desired: f64,
    route_lane: Option<usize>,
    route: Option<RouteCycle>,
    held: Option<usize>,
    gap: &mut Option<GapKey>,
    ls: &LaneSearch<'_>,
    merged: &mut Vec<ObstaclePrediction>,
    out: &mut Vec<LaneOption>,
    pool: &mut Vec<XtProfile>,
) -> Result<(), XtError> {
    let current = road.nearest_lane(ego.y);
    let lo = current.saturating_sub(1);
    let hi = (current + 1).min(road.lanes.len() - 1);
    // The last cycle's options give their profiles' vectors to this cycle's searches.
    pool.extend(out.drain(..).map(|o| o.profile));
    let route = route.filter(|r| route_lane == Some(r.lane));
    let s = ls.settings;
    // The route's cost per lane grows with the urgency of its next change.
    let route_cost = match route {
        Some(r) => {
            let u = urgency(r.room_m, s);
            s.route_cost + u * (s.route_cost_urgent - s.route_cost).max(0.0)
        }
        None => s.route_cost,
    };
    let route_lane = route_lane.map(|r| (r, route_cost));
    // The parameters each lane's profile was found with (at most three lanes).
    let mut used = [*ls.xt; 3];
    // Lanes that cannot win need not be searched to the end: the current lane first, then
    // its neighbours against the best score so far.
    let prune = s.prune_losing_lanes && route.is_none() && !s.passing;
    let mut best = f64::INFINITY;
    let first = if prune { current } else { lo };
    let order = std::iter::once(first).chain((lo..=hi).filter(|&l| l != first));
    for lane in order {
        let mut xt = *ls.xt;
        let brake = s.merge_follower_brake;
        let bound = if prune && lane != current && held != Some(lane) {
            best
        } else {
            f64::INFINITY
        };
        let mut o = lane_option(
            road, lane, current, ego, desired, route_lane, &xt, brake, bound, ls, merged, pool,
        )?;
        best = best.min(o.score);
        if let Some(r) = route.filter(|r| !o.safe && on_the_way(lane, current, r.lane)) {
            // The lane the ego is in, or is moving into, is judged at full urgency (and the
            // one moved into at the commit limit), so that a change begun is not given up
            // because the gap is short.
            let committed = lane != current && held == Some(lane);
            let u = if lane == current || committed {
                1.0
            } else {
                urgency(r.room_m, s)
            };
            let brake = if committed {
                s.merge_follower_brake.max(s.merge_commit_brake)
            } else {
                s.merge_follower_brake
            };
            if u > 0.0 {
                let shorter = shorter_gaps(ls.xt, u, s);
                let again = lane_option(
                    road,
                    lane,
                    current,
                    ego,
                    desired,
                    route_lane,
                    &shorter,
                    brake,
                    f64::INFINITY,
                    ls,
                    merged,
                    pool,
                )?;
                if again.safe {
                    pool.push(std::mem::replace(&mut o, again).profile);
                    xt = shorter;
                } else {
                    pool.push(again.profile);
                }
            }
        }
        used[lane - lo] = xt;
        out.push(o);
    }
    // Back in lane order.
    out.sort_unstable_by_key(|o| o.lane);
    if s.passing && route.is_none() && route_lane.is_none() {
        pass_options(
            road, ego, desired, route_lane, current, out, ls, merged, pool,
        )?;
    }
    let Some(r) = route.filter(|r| r.lane != current) else {
        *gap = None;
        return Ok(());
    };
    let next = if r.lane > current {
        current + 1
    } else {
        current - 1
    };
    let next_safe = out.iter().any(|o| o.lane == next && o.safe);
    let seek = if next_safe {
        None
    } else {
        let full = shorter_gaps(ls.xt, 1.0, s);
        let ego_length = ls.xt_ego.length;
        let own = &out[current - lo].profile;
        let gs = GapSearch {
            obstacles: ls.obstacles,
            dt: ls.dt,
            xt: &full,
            settings: s,
            room_m: r.room_m,
            v_cap: own.v.iter().fold(ego.v0, |m, &v| m.max(v)),
        };
        gap_speed(road.lanes[next], ego, ego_length, desired, &gs, gap)
    };
    match seek {
        None => *gap = None,
        Some(v) => {
            let i = current - lo;
            let seeking = lane_option(
                road,
                current,
                current,
                ego,
                desired.min(v),
                route_lane,
                &used[i],
                s.merge_follower_brake,
                f64::INFINITY,
                ls,
                merged,
                pool,
            )?;
            pool.push(std::mem::replace(&mut out[i], seeking).profile);
        }
    }
    Ok(())
}

/// Whether `lane` lies between `current` and `target` (both included).
fn on_the_way(lane: usize, current: usize, target: usize) -> bool {
    (current.min(target)..=current.max(target)).contains(&lane)
}

/// How urgent the next lane change of a route is, 0 to 1, by the road left for it
/// (module doc, "Routes").
pub(crate) fn urgency(room_m: f64, s: &LaneChoiceSettings) -> f64 {
    let span = s.merge_relax_from_m - s.merge_relax_full_m;
    if span <= 0.0 {
        return if room_m < s.merge_relax_from_m {
            1.0
        } else {
            0.0
        };
    }
    ((s.merge_relax_from_m - room_m) / span).clamp(0.0, 1.0)
}

/// `xt` with the time gap and standstill gap behind a car shortened by the urgency `u`
/// towards [`LaneChoiceSettings::merge_headway_s`] and
/// [`LaneChoiceSettings::merge_standstill_gap`] (never lengthened).
pub(crate) fn shorter_gaps(xt: &XtParams, u: f64, s: &LaneChoiceSettings) -> XtParams {
    let towards = |from: f64, to: f64| from - u * (from - to).max(0.0);
    XtParams {
        headway: towards(xt.headway, s.merge_headway_s),
        standstill_gap: towards(xt.standstill_gap, s.merge_standstill_gap),
        ..*xt
    }
}

/// One lane's search and score (module doc, "Score"): a lane other than `current` with the
/// current lane's obstacles moved into it for the merge window (`merged` is scratch space);
/// `route` is the demanded lane and its cost per lane of distance, `follower_brake` the
/// courtesy limit of the merge. The search stops once the score is certain to exceed
/// `score_bound` ([`LaneChoiceSettings::prune_losing_lanes`]; infinity searches to the end).
#[allow(clippy::too_many_arguments)]
fn lane_option(
    road: &Road,
    lane: usize,
    current: usize,
    ego: EgoStation,
    desired: f64,
    route: Option<(usize, f64)>,
    xt: &XtParams,
    follower_brake: f64,
    score_bound: f64,
    ls: &LaneSearch<'_>,
    merged: &mut Vec<ObstaclePrediction>,
    pool: &mut Vec<XtProfile>,
) -> Result<LaneOption, XtError> {
    let (obstacles, n, dt, s) = (ls.obstacles, ls.n, ls.dt, ls.settings);
    let k_merge = ((s.merge_window_s / dt).round() as usize).min(n);
    let l = road.lanes[lane];
    let searched: &[ObstaclePrediction] = if lane == current || k_merge == 0 {
        obstacles
    } else {
        // Obstacles of the current lane, moved into this one for the merge window.
        let cur = road.lanes[current];
        // Copied into the scratch's own allocations, kept from the cycle before.
        let inside = |o: &&ObstaclePrediction| (o.poses[0][1] - cur.center).abs() < 0.5 * cur.width;
        super::copy_predictions(
            merged,
            obstacles.iter().chain(obstacles.iter().filter(inside)),
        );
        for p in &mut merged[obstacles.len()..] {
            for (k, q) in p.poses.iter_mut().enumerate() {
                // Beyond the window the copy sits far off the road, so it occupies nothing.
                q[1] = if k <= k_merge { l.center } else { 1e6 };
            }
        }
        merged
    };
    // The lanes still to cross, measured from where the ego is: continuous as its centre
    // crosses a line, so a lane change half done costs as much to finish as to give up.
    let lanes_away = (l.center - ego.y).abs() / road.lanes[current].width;
    let score_of = |cost: f64| {
        let mut score = cost + s.lane_change_cost * lanes_away;
        if let Some((r, route_cost)) = route {
            score += route_cost * lane.abs_diff(r) as f64;
        }
        score
    };
    // Found in the vectors of a profile of an earlier cycle.
    let mut profile = pool.pop().unwrap_or_default();
    search_lane_bounded_into(
        ego.s0,
        ego.v0,
        ego.a0,
        desired,
        l.center,
        l.width,
        searched,
        n,
        dt,
        ls.xt_ego,
        xt,
        score_bound - score_of(0.0),
        &mut profile,
    )?;
    let mut score = score_of(profile.cost);
    if profile.pruned {
        return Ok(LaneOption {
            lane,
            profile,
            score,
            safe: false,
        });
    }
    let courteous = lane == current
        || merge_follower_brake(l, ego, ls.xt_ego.length, obstacles, dt, &s.follower_idm)
            <= follower_brake;
    let safe = profile.violation <= s.violation_tolerance && courteous;
    if !safe {
        score += s.risk_cost;
    }
    Ok(LaneOption {
        lane,
        profile,
        score,
        safe,
    })
}

/// When a compound manoeuvre of [`pass_options`] leaves the own lane \[s\]: now, or after
/// the ego has prepared the change with its speed.
pub const PASS_LEAVE_S: [f64; 2] = [0.0, 3.0];

/// How long a compound manoeuvre of [`pass_options`] stays in the other lane before it
/// returns \[s\]; infinity: it does not return (a lane change).
pub const PASS_STAY_S: [f64; 3] = [7.0, 11.0, f64::INFINITY];

/// How far [`pass_options`] looks ahead \[s\]: a pass takes longer than the plan's horizon.
/// The predictions are continued at their last velocity.
pub const PASS_HORIZON_S: f64 = 16.0;

/// The gap kept between the ego's rear bumper and a car behind it in a compound manoeuvre of
/// [`pass_options`] \[m\]: 5 m of bumper gap (the least this planner accepts next to another
/// car) and 2 m for the lane change's lateral movement and the prediction's spread.
pub const PASS_BEHIND_GAP_M: f64 = 7.0;

/// Compound manoeuvres (module doc, "Passing"): where the ego's own lane `c` is limited by a
/// slower car, each neighbouring lane `m` is judged as *stay in `c` for `T_1`, then in `m`
/// for `T_2`, then back in `c`* for the `T_1` of [`PASS_LEAVE_S`] and `T_2` of
/// [`PASS_STAY_S`], over [`PASS_HORIZON_S`], without the comfort band (a pass does not
/// settle behind anyone) and with [`PASS_BEHIND_GAP_M`] behind the ego, against the own
/// lane's plain profile searched the same way. A compound that gains on it by more than the
/// lane changes it costs is an option: one leaving now (`T_1 = 0`) for lane `m`, scored as
/// the own lane's option less the gain; a later one for the own lane (its speeds prepare
/// the change). A change that the own lane's compound prepares is made as soon as lane `m`,
/// searched with the longer gap behind the ego, is safe now: `m` then carries the
/// compound's score and the own lane keeps its plain option.
#[allow(clippy::too_many_arguments)]
fn pass_options(
    road: &Road,
    ego: EgoStation,
    desired: f64,
    route_lane: Option<(usize, f64)>,
    current: usize,
    out: &mut [LaneOption],
    ls: &LaneSearch<'_>,
    merged: &mut Vec<ObstaclePrediction>,
    pool: &mut Vec<XtProfile>,
) -> Result<(), XtError> {
    let s = ls.settings;
    let Some(ci) = out.iter().position(|o| o.lane == current) else {
        return Ok(());
    };
    if out.len() < 2 || !out[ci].safe {
        return Ok(());
    }
    let own = &out[ci].profile;
    let mean = own.v.iter().sum::<f64>() / own.v.len().max(1) as f64;
    if mean >= desired - 1.0 {
        return Ok(());
    }
    let xt = XtParams {
        behind_gap: ls.xt.behind_gap.max(PASS_BEHIND_GAP_M),
        w_comfort: 0.0,
        ..*ls.xt
    };
    let n_ext = ((PASS_HORIZON_S / ls.dt).round() as usize).max(ls.n);
    let never = usize::MAX / 4;
    // The own lane alone over the longer horizon: what a compound must gain on.
    let base = compound_option(
        road, current, current, never, never, n_ext, ego, desired, None, &xt, ls, merged,
    )?
    .profile
    .cost;
    let plain_own = out[ci].clone();
    let mut own_best: Option<(LaneOption, usize)> = None;
    for mi in 0..out.len() {
        let m = out[mi].lane;
        if m == current {
            continue;
        }
        for t1 in PASS_LEAVE_S {
            for t2 in PASS_STAY_S {
                let k1 = (t1 / ls.dt).round() as usize;
                let k2 = if t2.is_finite() {
                    k1 + (t2 / ls.dt).round() as usize
                } else {
                    never
                };
                let mut o = compound_option(
                    road, current, m, k1, k2, n_ext, ego, desired, route_lane, &xt, ls, merged,
                )?;
                o.score += plain_own.score - base;
                if !o.safe {
                    continue;
                }
                if k1 == 0 {
                    if o.score < out[mi].score {
                        out[mi] = LaneOption {
                            lane: m,
                            ..cut(o, ls.n)
                        };
                    }
                } else if own_best.as_ref().is_none_or(|b| o.score < b.0.score) {
                    own_best = Some((o, mi));
                }
            }
        }
    }
    let Some((o, mi)) = own_best.filter(|b| b.0.score < plain_own.score) else {
        return Ok(());
    };
    let o = cut(o, ls.n);
    // The change the compound prepares, if it can be made now with the longer gap behind.
    let m = out[mi].lane;
    let now = lane_option(
        road,
        m,
        current,
        ego,
        desired,
        route_lane,
        &xt,
        s.merge_follower_brake,
        f64::INFINITY,
        ls,
        merged,
        pool,
    )?;
    if now.safe {
        if o.score < out[mi].score {
            out[mi] = LaneOption {
                score: o.score,
                ..now
            };
        }
    } else {
        out[ci] = o;
    }
    Ok(())
}

/// `o` with its profile cut to the plan's `n` steps.
fn cut(mut o: LaneOption, n: usize) -> LaneOption {
    o.profile.s.truncate(n + 1);
    o.profile.v.truncate(n + 1);
    o.profile.a.truncate(n);
    o
}

/// One compound manoeuvre's search and score over `n_ext` steps: the ego in `current` until
/// step `k1`, in `other` until step `k2`, then back in `current`. A car of either lane is
/// present while the ego is in its lane or moving over (the merge window on each change),
/// the predictions continued at their last velocity beyond their end. The score pays a lane
/// change for each change and the route's cost of the lanes used; the option is safe when
/// its profile is and, when it leaves now (`k1 = 0`), the merge is courteous.
#[allow(clippy::too_many_arguments)]
fn compound_option(
    road: &Road,
    current: usize,
    other: usize,
    k1: usize,
    k2: usize,
    n_ext: usize,
    ego: EgoStation,
    desired: f64,
    route: Option<(usize, f64)>,
    xt: &XtParams,
    ls: &LaneSearch<'_>,
    merged: &mut Vec<ObstaclePrediction>,
) -> Result<LaneOption, XtError> {
    let (obstacles, n, dt, s) = (ls.obstacles, ls.n, ls.dt, ls.settings);
    let w = ((s.merge_window_s / dt).round() as usize).min(n);
    let c = road.lanes[current];
    let m = road.lanes[other];
    merged.clear();
    for o in obstacles {
        let y0 = o.poses[0][1];
        let in_c = (y0 - c.center).abs() < 0.5 * c.width;
        let in_m = other != current && (y0 - m.center).abs() < 0.5 * m.width;
        if !(in_c || in_m) || o.poses.len() < n + 1 {
            continue;
        }
        let last = o.poses[n];
        let vx = if n > 0 {
            (last[0] - o.poses[n - 1][0]) / dt
        } else {
            0.0
        };
        let cov_last = o.cov.get(n).copied().unwrap_or([0.0; 3]);
        let mut p = ObstaclePrediction {
            id: o.id,
            length: o.length,
            width: o.width,
            poses: Vec::with_capacity(n_ext + 1),
            cov: Vec::with_capacity(n_ext + 1),
        };
        for k in 0..=n_ext {
            let mut q = if k <= n {
                o.poses[k]
            } else {
                [last[0] + vx * (k - n) as f64 * dt, last[1], last[2]]
            };
            // As in a plain lane change: the lane moved into counts from the change on, the
            // lane left for the merge window after it.
            let present = if in_c {
                k < k1 + w || k >= k2
            } else {
                k >= k1 && k < k2.saturating_add(w)
            };
            // Outside its window a car sits far off the road, so it occupies nothing.
            q[1] = if present { c.center } else { 1e6 };
            p.poses.push(q);
            p.cov.push(o.cov.get(k).copied().unwrap_or(cov_last));
        }
        merged.push(p);
    }
    let profile = search_lane(
        ego.s0, ego.v0, ego.a0, desired, c.center, c.width, merged, n_ext, dt, ls.xt_ego, xt,
    )?;
    let changes = if k1 >= n_ext || other == current {
        0
    } else if k2 >= n_ext {
        1
    } else {
        2
    };
    let mut score = profile.cost + s.lane_change_cost * changes as f64;
    if let Some((r, route_cost)) = route {
        let far = if changes > 0 { other.abs_diff(r) } else { 0 };
        score += route_cost * (current.abs_diff(r) + far) as f64;
    }
    let courteous = k1 > 0
        || merge_follower_brake(m, ego, ls.xt_ego.length, obstacles, dt, &s.follower_idm)
            <= s.merge_follower_brake;
    let safe = profile.violation <= s.violation_tolerance && courteous;
    if !safe {
        score += s.risk_cost;
    }
    Ok(LaneOption {
        lane: current,
        profile,
        score,
        safe,
    })
}

/// A gap in a lane: the ids of the cars behind and ahead of it (`None` at an open end).
pub(crate) type GapKey = (Option<u64>, Option<u64>);

/// What [`gap_speed`] judges gaps with.
pub(crate) struct GapSearch<'a> {
    /// The predictions (the lane's cars at `t = 0`, their speeds over the first step).
    pub obstacles: &'a [ObstaclePrediction],
    /// The predictions' step \[s\].
    pub dt: f64,
    /// The search parameters the lane will be entered with (the gaps behind a car, `g_b`
    /// and `κ`).
    pub xt: &'a XtParams,
    /// The courtesy limit and follower model, `gap_time_s`, `gap_speed_band`.
    pub settings: &'a LaneChoiceSettings,
    /// The road left for the lane change \[m\] ([`RouteCycle::room_m`]).
    pub room_m: f64,
    /// The highest speed the ego's own lane allows over the horizon \[m/s\] (its profile's).
    pub v_cap: f64,
}

/// The desired speed that lines the ego up with a gap in `lane` (module doc, "Routes"), or
/// `None` when no gap there is long enough. `held` is the gap chosen before (kept while
/// within [`GAP_SWITCH_MPS`] of the best) and becomes the one chosen now. Allocates nothing.
pub(crate) fn gap_speed(
    lane: Lane,
    ego: EgoStation,
    ego_length: f64,
    desired: f64,
    gs: &GapSearch<'_>,
    held: &mut Option<GapKey>,
) -> Option<f64> {
    let (obs, xt, s) = (gs.obstacles, gs.xt, gs.settings);
    let t_left = (gs.room_m / ego.v0.max(1.0)).clamp(s.gap_time_s, GAP_MAX_TIME_S);
    let in_lane = |o: &ObstaclePrediction| (o.poses[0][1] - lane.center).abs() < 0.5 * lane.width;
    let speed = |o: &ObstaclePrediction| match o.poses.get(1) {
        Some(q) if gs.dt > 0.0 => ((q[0] - o.poses[0][0]) / gs.dt).max(0.0),
        _ => 0.0,
    };
    // The spread at the start: later, larger spreads the ego's profile makes room for by
    // slowing a little within the gap.
    let sigma = |o: &ObstaclePrediction| xt.kappa * o.cov[0][0].max(0.0).sqrt();
    // The car ahead of car `i` in the lane (the nearest by station; ties by index).
    let ahead_of = |i: Option<usize>| -> Option<usize> {
        let x0 = i.map_or(f64::NEG_INFINITY, |i| obs[i].poses[0][0]);
        let mut best: Option<usize> = None;
        for (j, o) in obs.iter().enumerate() {
            let x = o.poses[0][0];
            let after = x > x0 || (i.is_some_and(|i| x == x0 && j > i));
            if Some(j) != i && in_lane(o) && after && best.is_none_or(|b| x < obs[b].poses[0][0]) {
                best = Some(j);
            }
        }
        best
    };
    // (cost, v_ref, key) of the gap behind car `f` (None: the gap behind the rearmost car).
    let judge = |f: Option<usize>| -> Option<(f64, f64, GapKey)> {
        let l = ahead_of(f);
        if f.is_none() && l.is_none() {
            return None;
        }
        let vf = f.map(|i| speed(&obs[i]));
        let vl = l.map(|j| speed(&obs[j]));
        let v_gap = match (vf, vl) {
            (Some(a), Some(b)) => 0.5 * (a + b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => return None,
        };
        let lo = f.map_or(f64::NEG_INFINITY, |i| {
            let o = &obs[i];
            let courtesy = courtesy_gap(speed(o), v_gap, s);
            let behind = xt.behind_gap + sigma(o);
            o.poses[0][0] + 0.5 * o.length + courtesy.max(behind) + ego_length
        });
        let hi = l.map_or(f64::INFINITY, |j| {
            let o = &obs[j];
            o.poses[0][0] - 0.5 * o.length - sigma(o) - xt.standstill_gap - xt.headway * v_gap
        });
        if hi < lo {
            return None;
        }
        // The point of the gap nearest the ego at least GAP_SLACK_M inside it (its middle if
        // it is shorter), so that the lane is entered with room to both sides.
        let slack = (0.5 * (hi - lo)).min(GAP_SLACK_M);
        let slot = ego.s0.clamp(lo + slack, hi - slack);
        // The mean speed that reaches the slot in the time left (at least `τ`), within what
        // the ego's own lane allows.
        let delta = slot - ego.s0;
        let mean = v_gap + delta / t_left;
        let reachable = mean.clamp(0.0, gs.v_cap.min(desired));
        let cost = (reachable - ego.v0).abs() + 10.0 * (mean - reachable).abs();
        // Towards the slot, damped by the speed relative to the gap (a PD law on the position
        // in the gap: the ego's speed follows its reference with a lag of a few seconds, and
        // the feasible stretch of a dense lane's gap is a few metres long).
        let v_ref = (v_gap + (delta - s.gap_damping_s * (ego.v0 - v_gap)) / s.gap_time_s)
            .clamp(v_gap - s.gap_speed_band, v_gap + s.gap_speed_band)
            .clamp(0.0, desired);
        let id = |i: Option<usize>| i.map(|i| obs[i].id);
        Some((cost, v_ref, (id(f), id(l))))
    };
    let mut best: Option<(f64, f64, GapKey)> = None;
    let mut kept: Option<(f64, f64, GapKey)> = None;
    let candidates =
        std::iter::once(None).chain((0..obs.len()).filter(|&i| in_lane(&obs[i])).map(Some));
    for f in candidates {
        // The open gap behind the rearmost car is `f = None`; every car is the follower of
        // the gap ahead of it.
        let Some(g) = judge(f) else { continue };
        if best.is_none_or(|b| g.0 < b.0) {
            best = Some(g);
        }
        if *held == Some(g.2) {
            kept = Some(g);
        }
    }
    let best = best?;
    let chosen = match kept {
        Some(k) if k.0 <= best.0 + GAP_SWITCH_MPS => k,
        _ => best,
    };
    *held = Some(chosen.2);
    Some(chosen.1)
}

/// The shortest bumper gap behind the ego at which a car at `v_follower` following the ego at
/// `v_ego` needs to brake at most [`LaneChoiceSettings::merge_follower_brake`] (the same IDM as
/// [`merge_follower_brake`]) \[m\]; 0 when any gap will do.
fn courtesy_gap(v_follower: f64, v_ego: f64, s: &LaneChoiceSettings) -> f64 {
    let brake = |g: f64| {
        (-s.follower_idm
            .accel(v_follower, v_follower, Some((g, v_ego))))
        .max(0.0)
    };
    let limit = s.merge_follower_brake;
    if !limit.is_finite() || brake(0.0) <= limit {
        return 0.0;
    }
    let (mut a, mut b) = (0.0, 1.0);
    while brake(b) > limit && b < 1e4 {
        b *= 2.0;
    }
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if brake(m) > limit {
            a = m;
        } else {
            b = m;
        }
    }
    b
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
    /// The lane that has been better than the held one by the switching cost on every cycle
    /// since the time given.
    challenger: Option<(usize, f64)>,
    /// The gap that gap seeking lines the ego up with (module doc, "Routes").
    gap: Option<GapKey>,
}

impl LaneSelector {
    /// Forgets the held lane (and the gap sought).
    pub fn reset(&mut self) {
        self.held = None;
        self.challenger = None;
        self.gap = None;
    }

    /// The gap sought, kept between cycles.
    pub(crate) fn gap_mut(&mut self) -> &mut Option<GapKey> {
        &mut self.gap
    }

    /// The lane held, if any.
    pub fn held(&self) -> Option<usize> {
        self.held.map(|h| h.0)
    }

    /// Chooses the target lane at time `t` among `options` (the ego is nearest to `current`)
    /// and returns its position in `options`. The hysteresis of the module doc, without
    /// [`LaneChoiceSettings::commit_fraction`] (which needs the ego's position:
    /// [`Self::choose_on`]).
    pub fn choose(
        &mut self,
        t: f64,
        current: usize,
        options: &[LaneOption],
        s: &LaneChoiceSettings,
    ) -> usize {
        self.choose_committed(t, current, options, s, false)
    }

    /// [`Self::choose`] for the ego's centre at `ego_y` on `road`: while a change to the held
    /// lane is under way (the ego's centre has covered at least
    /// [`LaneChoiceSettings::commit_fraction`] of the way from a neighbouring lane's centre
    /// to the held lane's and is not yet within a tenth of a lane width of it), the held lane
    /// is given up only when it is unsafe and another lane is safe, not for a lower score:
    /// a change begun is finished unless it has become a risk.
    pub fn choose_on(
        &mut self,
        t: f64,
        road: &Road,
        ego_y: f64,
        options: &[LaneOption],
        s: &LaneChoiceSettings,
    ) -> usize {
        let current = road.nearest_lane(ego_y);
        let w = road.lanes[current].width;
        let under_way = self.held.is_some_and(|(lane, _)| {
            road.lanes.get(lane).is_some_and(|l| {
                let away = (l.center - ego_y).abs() / w;
                away > 0.1 && away <= 1.0 - s.commit_fraction
            })
        });
        self.choose_committed(t, current, options, s, under_way)
    }

    fn choose_committed(
        &mut self,
        t: f64,
        current: usize,
        options: &[LaneOption],
        s: &LaneChoiceSettings,
        committed: bool,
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
                    let better =
                        bo.score < ho.score - s.switch_cost && (bo.safe || !s.safe_switches_only);
                    if !better {
                        self.challenger = None;
                    } else if self.challenger.is_none_or(|c| c.0 != bo.lane) {
                        self.challenger = Some((bo.lane, t));
                    }
                    // Cycle times add up with rounding, so allow a microsecond.
                    let persisted = self
                        .challenger
                        .is_some_and(|(_, from)| t - from >= s.switch_persist_s - 1e-6);
                    if unsafe_held || (!committed && held_long && better && persisted) {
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
            self.challenger = None;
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
                pruned: false,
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
    fn shorter_gaps_follow_the_urgency_of_the_route() {
        let s = LaneChoiceSettings::default();
        assert_eq!(urgency(1500.0, &s), 0.0);
        assert_eq!(urgency(1000.0, &s), 0.0);
        assert!((urgency(750.0, &s) - 0.5).abs() < 1e-12);
        assert_eq!(urgency(500.0, &s), 1.0);
        assert_eq!(urgency(-50.0, &s), 1.0);
        let xt = XtParams::default();
        assert_eq!(shorter_gaps(&xt, 0.0, &s), xt);
        let half = shorter_gaps(&xt, 0.5, &s);
        assert!((half.headway - 1.05).abs() < 1e-12, "{}", half.headway);
        assert!((half.standstill_gap - 3.5).abs() < 1e-12);
        let full = shorter_gaps(&xt, 1.0, &s);
        assert_eq!((full.headway, full.standstill_gap), (0.6, 2.0));
        assert_eq!(full.comfort_headway, xt.comfort_headway);
    }

    #[test]
    fn the_courtesy_gap_is_where_the_follower_brakes_at_the_limit() {
        let s = LaneChoiceSettings::default();
        // Same speeds: IDM brakes a·(s*/g)² with s* = 2 + 1.5·23, so g = s*·√(a/b).
        let g = courtesy_gap(23.0, 23.0, &s);
        let want = (2.0 + 1.5 * 23.0) * (1.0f64 / 2.0).sqrt();
        assert!((g - want).abs() < 1e-6, "{g} vs {want}");
        // A faster ego needs less room behind it.
        assert!(courtesy_gap(23.0, 25.0, &s) < g);
    }

    #[test]
    fn gap_seeking_slows_down_for_a_gap_behind_and_keeps_it() {
        let s = LaneChoiceSettings::default();
        let xt = shorter_gaps(&XtParams::default(), 1.0, &s);
        let lane = Lane {
            center: 2.0,
            width: 4.0,
        };
        // Cars at 23 m/s at 53, 98 and 188 m: gaps of 40 m (too short for the ego and the
        // courtesy gap of 25 m behind it) and 85 m bumper to bumper. The ego's front at 175 m,
        // at 27 m/s in a lane that allows no more than 23 m/s ahead: it drops back into the
        // 85 m gap, whose slot is 10 m inside its feasible stretch (front at 159.8 m).
        let mut cars = vec![
            car(98.0, 2.0, 23.0),
            car(53.0, 2.0, 23.0),
            car(188.0, 2.0, 23.0),
        ];
        for (i, c) in cars.iter_mut().enumerate() {
            c.id = i as u64 + 1;
        }
        let ego = EgoStation {
            s0: 175.0,
            v0: 27.0,
            a0: 0.0,
            y: 6.0,
        };
        let gs = GapSearch {
            obstacles: &cars,
            dt: 0.5,
            xt: &xt,
            settings: &s,
            room_m: 600.0,
            v_cap: 23.0,
        };
        let mut held = None;
        let v = gap_speed(lane, ego, 4.8, 33.0, &gs, &mut held).unwrap();
        assert_eq!(held, Some((Some(1), Some(3))));
        // 23 + (159.8 − 175 − 3·(27 − 23))/5 = 17.6, within the band: 19.
        assert!((v - (23.0 - s.gap_speed_band)).abs() < 1e-9, "{v}");
        // Kept on the next cycle when nothing changed.
        let again = gap_speed(lane, ego, 4.8, 33.0, &gs, &mut held).unwrap();
        assert_eq!((again, held), (v, Some((Some(1), Some(3)))));
        // No gap long enough: nothing to seek.
        let dense = [car(98.0, 2.0, 23.0), car(140.0, 2.0, 23.0)];
        let mut none = None;
        let dense_gs = GapSearch {
            obstacles: &dense,
            ..gs
        };
        let v = gap_speed(lane, ego, 4.8, 33.0, &dense_gs, &mut none);
        // Only the open ends are left: behind the rear car or ahead of the front one.
        assert!(v.is_some());
        assert!(
            matches!(none, Some((None, Some(_))) | Some((Some(_), None))),
            "{none:?}"
        );
    }

    /// A car at a constant speed over `n` steps of 0.5 s, with an id.
    fn cruising(id: u64, x: f64, y: f64, v: f64, n: usize) -> ObstaclePrediction {
        ObstaclePrediction {
            id,
            length: 4.8,
            width: 1.9,
            poses: (0..=n).map(|k| [x + v * 0.5 * k as f64, y, 0.0]).collect(),
            cov: vec![[0.0, 0.0, 0.0]; n + 1],
        }
    }

    #[test]
    fn a_pass_through_a_free_lane_gains_and_a_close_car_behind_forbids_it() {
        let road = Road::two_lane();
        let n = 20;
        let s = LaneChoiceSettings {
            passing: true,
            ..LaneChoiceSettings::default()
        };
        let params = crate::vehicle::VehicleParams::default();
        let xt_ego = XtEgo::of(&params);
        let plain = XtParams::default();
        let xt = XtParams {
            behind_gap: PASS_BEHIND_GAP_M,
            w_comfort: 0.0,
            ..plain
        };
        let ego = EgoStation {
            s0: 100.0,
            v0: 25.0,
            a0: 0.0,
            y: 2.0,
        };
        // The own lane: a car 60 m ahead (bumper to bumper) at 22 m/s; the left lane free.
        let own_lane = vec![cruising(1, 100.0 + 60.0 + 2.4, 2.0, 22.0, n)];
        let ls = LaneSearch {
            obstacles: &own_lane,
            n,
            dt: 0.5,
            xt_ego: &xt_ego,
            xt: &plain,
            settings: &s,
        };
        let mut merged = Vec::new();
        let never = usize::MAX / 4;
        let n_ext = (PASS_HORIZON_S / 0.5) as usize;
        // From lane 0 into lane `to` after `leave` steps, back after `back`.
        let compound = |to, leave, back, ls: &LaneSearch, merged: &mut Vec<_>| {
            compound_option(
                &road, 0, to, leave, back, n_ext, ego, 33.0, None, &xt, ls, merged,
            )
            .unwrap()
        };
        let stay = compound(0, never, never, &ls, &mut merged);
        // In now, back after 11 s: past the car and back with the gap behind the ego.
        let pass = compound(1, 0, 22, &ls, &mut merged);
        assert!(
            stay.safe && pass.safe,
            "{} {}",
            stay.profile.violation,
            pass.profile.violation
        );
        assert_eq!(pass.profile.v.len(), n_ext + 1);
        let gain = stay.profile.cost - (pass.score - 2.0 * s.lane_change_cost);
        assert!(gain > 2.0 * s.lane_change_cost, "gain {gain}");
        // It ends ahead of the car it passed, by the longer gap behind the ego.
        let car_end = own_lane[0].poses[n][0] + 22.0 * 0.5 * (n_ext - n) as f64;
        let ego_rear = pass.profile.s[n_ext] - xt_ego.length;
        assert!(
            ego_rear >= car_end + 2.4 + PASS_BEHIND_GAP_M - 1e-6,
            "{ego_rear} vs {car_end}"
        );
        // The own lane's options: with passing the left lane scores lower than without.
        let mut gap = None;
        let opts = |s: &LaneChoiceSettings, gap: &mut Option<GapKey>| {
            let ls = LaneSearch { settings: s, ..ls };
            let mut out = Vec::new();
            evaluate_lanes(
                &road,
                ego,
                33.0,
                None,
                None,
                None,
                gap,
                &ls,
                &mut Vec::new(),
                &mut out,
                &mut Vec::new(),
            )
            .unwrap();
            out
        };
        let off = opts(&LaneChoiceSettings::default(), &mut gap);
        let on = opts(&s, &mut gap);
        assert_eq!(off[0], on[0]);
        assert!(
            on[1].safe && on[1].score < off[1].score,
            "{} vs {}",
            on[1].score,
            off[1].score
        );
        assert_eq!(on[1].profile.v.len(), n + 1);
        // A car close behind in the left lane, faster than the ego: entering now is not
        // courteous, so no compound leaving now is an option.
        let mut both = own_lane.clone();
        both.push(cruising(2, 100.0 - 4.8 - 6.0 - 2.4, 6.0, 30.0, n));
        let ls = LaneSearch {
            obstacles: &both,
            ..ls
        };
        let pass = compound(1, 0, 22, &ls, &mut merged);
        assert!(!pass.safe);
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
    fn a_lane_better_for_a_few_cycles_only_is_not_taken() {
        let mut sel = LaneSelector::default();
        let s = LaneChoiceSettings {
            switch_persist_s: 1.0,
            ..LaneChoiceSettings::default()
        };
        let a = [option(0, 0.0, true), option(1, 50.0, true)];
        let b = [option(0, 500.0, true), option(1, 50.0, true)];
        assert_eq!(sel.choose(0.0, 0, &a, &s), 0);
        // Long after the hold time, lane 1 is better for 0.9 s, then no longer.
        for i in 0..10 {
            assert_eq!(sel.choose(10.0 + 0.1 * i as f64, 0, &b, &s), 0);
        }
        assert_eq!(sel.choose(11.0, 0, &a, &s), 0);
        // Better again: the 1 s count starts anew, and lane 1 is taken once it has passed.
        for i in 0..10 {
            assert_eq!(sel.choose(12.0 + 0.1 * i as f64, 0, &b, &s), 0);
        }
        assert_eq!(sel.choose(13.0, 0, &b, &s), 1);
        assert_eq!(sel.held(), Some(1));
    }

    #[test]
    fn with_safe_switches_only_an_unsafe_lane_gives_way_only_to_a_safe_one() {
        let s = LaneChoiceSettings::default();
        let only = LaneChoiceSettings {
            safe_switches_only: true,
            ..s
        };
        // Lane 0 held and unsafe; after the hold lane 1 scores lower by far more than the
        // switching cost, also unsafe. Is lane 1 taken?
        let switches = |other_safe: bool, s: &LaneChoiceSettings| {
            let mut sel = LaneSelector::default();
            let a = [option(0, 0.0, true), option(1, 500.0, true)];
            assert_eq!(sel.choose(0.0, 0, &a, s), 0);
            let b = [option(0, 2e6, false), option(1, 1e6, other_safe)];
            b[sel.choose(5.0, 0, &b, s)].lane == 1
        };
        assert!(switches(false, &s), "by default the lower score wins");
        assert!(!switches(false, &only), "an unsafe lane for an unsafe one");
        assert!(switches(true, &only), "a safe lane is taken");
    }

    #[test]
    fn a_change_under_way_is_finished_unless_its_lane_turns_unsafe() {
        let road = Road::two_lane();
        let (from, to) = (road.lanes[0].center, road.lanes[1].center);
        let w = road.lanes[0].width;
        let s = LaneChoiceSettings::default();
        // Lane 1 chosen with the ego on lane 0's centre; after the hold, lane 0 is better by
        // far more than the switching cost. Where is the ego then?
        let give_up = |y: f64, held_safe: bool, s: &LaneChoiceSettings| {
            let mut sel = LaneSelector::default();
            let a = [option(0, 500.0, true), option(1, 0.0, true)];
            assert_eq!(sel.choose_on(0.0, &road, from, &a, s), 1);
            let b = [option(0, 0.0, true), option(1, 500.0, held_safe)];
            a[sel.choose_on(5.0, &road, y, &b, s)].lane == 0
        };
        // Not yet a quarter of the way over: given up for the better score, as before.
        assert!(give_up(from + 0.2 * (to - from), true, &s));
        // A quarter and more of the way, up to a tenth of a lane width from the centre: kept.
        for f in [0.25, 0.5, 0.7, 0.85] {
            let y = from + f * (to - from);
            assert!(!give_up(y, true, &s), "{f} of the way");
            // ... unless its lane has become unsafe while the other is safe.
            assert!(give_up(y, false, &s), "{f} of the way, unsafe");
        }
        // Arrived (within a tenth of a width): the usual hysteresis again.
        assert!(give_up(to - 0.05 * w, true, &s));
        // A fraction of 1 never commits.
        let never = LaneChoiceSettings {
            commit_fraction: 1.0,
            ..s
        };
        assert!(give_up(from + 0.5 * (to - from), true, &never));
        // Without the ego's position (`choose`) nothing commits either.
        let mut sel = LaneSelector::default();
        let a = [option(0, 500.0, true), option(1, 0.0, true)];
        let b = [option(0, 0.0, true), option(1, 500.0, true)];
        assert_eq!(sel.choose(0.0, 0, &a, &s), 1);
        assert_eq!(sel.choose(5.0, 0, &b, &s), 0);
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
