//! Station–time (X–T) speed heuristic for one lane (SPEC §4): the predicted obstacles are
//! projected into the lane's X–T plane and a Hybrid A* searches for the fastest comfortable
//! station profile `s(t)` that stays out of the occupied regions. The speeds of the found
//! profile at `t_k = k·Δt` are the reference `v_pre`.
//!
//! # Occupancy
//!
//! The ego is described by its front-bumper station `s` (along +x) and its length `ℓ`
//! ([`XtEgo::length`]). An obstacle occupies the lane at step `k` when its rectangle
//! (heading-aware extents) overlaps the lane laterally by more than
//! [`XtParams::min_lateral_overlap`]. Its longitudinal extent is widened on both sides by the
//! uncertainty margin `κ·σx` with `σx = √cov[k][0]`, giving the edges `rear_k`, `front_k`.
//! The ego front `s` at speed `v` is in collision with it when
//!
//! ```text
//! rear − (g0 + T·v)  <  s  <  front + g_b + ℓ
//! ```
//!
//! i.e. the ego must either stay behind it by the speed-dependent gap `g0 + T·v`
//! ([`XtParams::standstill_gap`], [`XtParams::headway`]) or keep its rear bumper ahead of it by
//! the constant gap `g_b` ([`XtParams::behind_gap`]). Thus an obstacle behind the ego is
//! something the ego must stay ahead of, and `s(t)` must lie in a free interval at all times.
//! The gap behind the ego does not grow with the follower's speed: the follower is expected to
//! keep its own headway.
//!
//! Between the steps the edges are interpolated linearly; an obstacle counts as present over
//! `[t_k, t_{k+1}]` if it is in the lane at either end (conservative for cut-ins and
//! cut-outs). Collisions are checked at `t = 0` and at [`XtParams::substeps`] equally spaced
//! times in each step (the last one is `t_{k+1}`). With the default 10 substeps (0.05 s) the
//! occupied intervals (at least `L + ℓ + g0 + g_b` ≈ 17 m wide) cannot be jumped over between
//! two checks at any road speed, so no explicit crossing test is needed. Within a step the
//! edges are linear in `t` and the ego station quadratic, so the distance to an edge exceeds
//! the larger of its two end values by at most `|a|·Δt²/8`; an obstacle whose bound stays
//! outside over the whole step is skipped without evaluating its checks (this only saves
//! time: the penetration is the same as checking it).
//!
//! # Search
//!
//! Nodes carry a continuous `(s, v)` and the acceleration of the step that reached them; they
//! are binned into cells `(k, ⌊(s − s0)/Δs⌋, ⌊v/Δv⌋)` ([`XtParams::cell_s`],
//! [`XtParams::cell_v`]) and only the cheapest node per cell is kept and expanded (Hybrid A*).
//! Actions are [`XtParams::n_actions`] accelerations evenly spaced in `[a_min, a_max]`, held
//! over one `Δt`; an action that would take the speed below 0 or above `max(v, desired)` is
//! shortened to the acceleration that reaches the bound exactly (so above the desired speed
//! the ego can only hold or slow down), and the motion is constant-acceleration within a
//! step. The cost is
//!
//! ```text
//! J = Σ_k [ −w_s·min(s_{k+1} − s_k, v_des·Δt) + w_v·(v_{k+1} − v_des)² + w_a·a_k²
//!           + w_j·(a_k − a_{k−1})² + w_c·Σ_checks penetration ]  +  w_t·Σ_tail penetration
//! ```
//!
//! where `a_{−1}` is the acceleration applied before the cycle and the penetration is the
//! depth (m) by which the ego is inside an occupied interval at a check. Progress beyond the
//! desired speed earns nothing. The terminal tail ([`XtParams::tail_time`]) holds the final
//! speed while the obstacles present at `t_n` keep their last velocity: without it the
//! search would end every blocked profile faster than the leader (the gap runs out only after
//! the horizon). Its weight is small, so it shapes the end of the profile but never trades
//! against a collision inside the horizon, and it does not enter
//! [`XtProfile::collision_free`]. Collisions are a
//! soft, heavily weighted cost rather than a hard pruning, so the search always returns a
//! profile — the least-bad one when the lane is blocked (e.g. the ego already starts inside a
//! gap) — and [`XtProfile::collision_free`] says whether it touches no occupied region.
//!
//! The heuristic is admissible: the remaining progress is at most that of accelerating at
//! `a_max` up to the cap (each step's progress also capped at `v_des·Δt`), and the speed term
//! at each remaining step is at least the squared distance from `v_des` to the speeds
//! reachable by then; the other terms are bounded by 0. Both sums are evaluated in closed
//! form. It ignores the obstacles, so behind a leader the search still expands the
//! near-optimal band of `(s, v)` cells until the leader's cost shows; the coarse default cells
//! (2 m × 1 m/s) keep that band small.
//! The first node popped at depth `n` is therefore the cheapest profile over the pruned graph.
//! The open list is a `BinaryHeap` ordered by `f` (total order) and then by insertion number,
//! and the cell table (dense over the bins reachable from `(s0, v0)` at each step, a hash map
//! beyond) is only looked up, never iterated, so the result is deterministic.
//!
//! The default weights (`w_v = 0.5`, `w_a = 1`, `w_j = 2`) make braking towards a slower
//! leader one smooth, monotone deceleration: with a heavier speed term the search preferred
//! to brake early, speed up again and brake once more (each speed-up buys speed-tracking
//! cost back at the price of the later braking).
//! If [`XtParams::max_expansions`] is reached first, the deepest expanded node (cheapest `f`
//! among those) is completed greedily (one-step look-ahead on stage cost plus heuristic).
//!
//! The heuristic is also consistent (each of its two bounds is the optimum of a relaxation
//! that every step of the search is a step of), so the `f` of the nodes popped never
//! decreases (up to rounding) and the cheapest open `f` bounds the cost of every profile
//! left. [`search_lane_bounded_into`] uses that: given a cost bound, it stops as soon as that
//! `f` exceeds it, and reports the `f` as a lower bound ([`XtProfile::pruned`]). Below the
//! bound it is the same search, bit for bit. The one exception: a search that reaches
//! [`XtParams::max_expansions`] completes its deepest node greedily, and that completion may
//! cost less than the bound; the default 20 000 is about twenty times what a lane of a dense
//! 20-car scene needs.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use thiserror::Error;

use crate::predict::ObstaclePrediction;
use crate::scene::idm::LANE_OVERLAP;
use crate::vehicle::VehicleParams;

/// The ego as the search sees it: its acceleration range and its length. The planner takes
/// them from the vehicle ([`XtEgo::of`]), so they are not part of its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XtEgo {
    /// Lowest acceleration \[m/s²\]. Default −2.
    pub a_min: f64,
    /// Highest acceleration \[m/s²\]. Default 2.
    pub a_max: f64,
    /// Length `ℓ` (front bumper to rear bumper) \[m\]. Default 4.8.
    pub length: f64,
}

impl Default for XtEgo {
    fn default() -> Self {
        Self {
            a_min: -2.0,
            a_max: 2.0,
            length: 4.8,
        }
    }
}

impl XtEgo {
    /// The vehicle's acceleration bounds and length.
    pub fn of(p: &VehicleParams) -> Self {
        Self {
            a_min: p.a_min,
            a_max: p.a_max,
            length: p.length,
        }
    }
}

/// Parameters of the X–T search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XtParams {
    /// Number of accelerations evenly spaced in `[a_min, a_max]` ([`XtEgo`]) (≥ 2). Default 5.
    pub n_actions: usize,
    /// Time headway `T` of the gap kept behind an obstacle \[s\]. Default 1.5 (the traffic's
    /// own IDM time gap).
    pub headway: f64,
    /// Comfortable time headway `T_c ≥ T` \[s\]: between `T_c·v` and `T·v` behind an obstacle
    /// the profile pays [`Self::w_comfort`]`·d²/w` per check at depth `d` into the band of
    /// width `w = (T_c − T)·v` (it is not a collision). Default 2.5. It makes the search approach a slower
    /// leader early and settle at a comfortable gap, instead of holding its speed until the
    /// hard gap forces full braking — which, replanned every cycle, never settles.
    pub comfort_headway: f64,
    /// Weight of the comfort band per check (per metre at full depth). Default 1.0. Without
    /// the band the search holds its speed until the hard gap forces braking, and replanned
    /// every 0.1 s that approach never settles: S1 in closed loop was still at 26.9 m/s behind
    /// a 25 m/s leader at 10 s; with the band (and the tail paying for it too) 24.5 m/s.
    pub w_comfort: f64,
    /// Standstill gap `g0` kept behind an obstacle \[m\]. Default 5.
    pub standstill_gap: f64,
    /// Gap `g_b` between the ego's rear bumper and an obstacle behind it \[m\]. Default 2.
    pub behind_gap: f64,
    /// Uncertainty margin factor `κ` on `σx` (one-sided 95 %). Default 1.645.
    pub kappa: f64,
    /// Lateral overlap with the lane below which an obstacle does not occupy it \[m\].
    /// Default [`LANE_OVERLAP`] = 0.3 (as [`super::follow_lane`]).
    pub min_lateral_overlap: f64,
    /// Station cell size \[m\]. Default 2.
    pub cell_s: f64,
    /// Speed cell size \[m/s\]. Default 1.
    pub cell_v: f64,
    /// Collision checks per step (≥ 1, the last at the step's end). Default 10.
    pub substeps: usize,
    /// Length of the terminal tail \[s\] (see the module doc; 0 disables it). Default 10.
    pub tail_time: f64,
    /// Collision checks in the tail (≥ 1). Default 20.
    pub tail_checks: usize,
    /// Weight per metre of penetration per tail check. Default 10 (well below
    /// [`Self::w_collision`], so a tail conflict never buys a collision inside the horizon).
    pub w_tail_collision: f64,
    /// Bound on node expansions. Default 20000.
    pub max_expansions: usize,
    /// Progress weight `w_s` per metre. Default 1.
    pub w_progress: f64,
    /// Speed-tracking weight `w_v` per (m/s)² per step. Default 0.5.
    pub w_speed: f64,
    /// Acceleration weight `w_a` per (m/s²)² per step. Default 1.
    pub w_accel: f64,
    /// Acceleration-change weight `w_j` per (m/s²)² per step. Default 2.
    pub w_jerk: f64,
    /// Collision weight `w_c` per metre of penetration per check. Default 1000.
    pub w_collision: f64,
    /// An obstacle in the lane over the whole horizon whose rear lies ahead of the ego's
    /// front at `t = 0` stays ahead: the penetration into its interval is counted from behind
    /// only, however far the station goes, instead of from the nearer edge (a car that leaves
    /// the lane within the horizon keeps the nearer edge: the ego may pass it once it has
    /// left; one that enters it is [`Self::keep_behind_entering`]'s). Default true. It
    /// changes only profiles that are in collision anyway (a collision-free profile never
    /// enters an interval, and the depth only grows), but it changes which of those is the
    /// least bad: with the nearer edge, an ego that starts inside a leader's headway gap (a
    /// cut-in, a dense start) found it cheaper to accelerate through the leader and out of its
    /// front edge than to brake, because the gap `T·v` behind it is deeper than the car and
    /// its front gap.
    pub keep_behind_leaders: bool,
    /// The same for an obstacle that enters the lane within the horizon and stays in it from
    /// then on: its rear ahead of the ego's front at `t = 0`, its interval has no front edge
    /// while it is in the lane (one that leaves the lane keeps the nearer edge: the ego may
    /// pass it once it has left). Default true. With the nearer edge, the least-bad profile
    /// behind a car cutting in a few metres ahead often accelerated to get in front of it
    /// before it was over the line (soak scene 24: 2 m/s² towards a car 13 m ahead and
    /// 6.6 m/s slower that was crossing into the ego's lane); in the interactive traffic a
    /// car changing into the ego's lane ahead of it came within 4.9 m (`e2 --traffic
    /// interactive`, seed 58).
    pub keep_behind_entering: bool,
}

impl Default for XtParams {
    fn default() -> Self {
        Self {
            n_actions: 5,
            headway: 1.5,
            comfort_headway: 2.5,
            w_comfort: 1.0,
            standstill_gap: 5.0,
            behind_gap: 2.0,
            kappa: 1.645,
            min_lateral_overlap: LANE_OVERLAP,
            cell_s: 2.0,
            cell_v: 1.0,
            substeps: 10,
            tail_time: 10.0,
            tail_checks: 20,
            w_tail_collision: 10.0,
            max_expansions: 20_000,
            w_progress: 1.0,
            w_speed: 0.5,
            w_accel: 1.0,
            w_jerk: 2.0,
            w_collision: 1000.0,
            keep_behind_leaders: true,
            keep_behind_entering: true,
        }
    }
}

/// The profile found for one lane.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct XtProfile {
    /// Front-bumper station at `t_k`, `k = 0..=n` \[m\].
    pub s: Vec<f64>,
    /// Speed at `t_k`, `k = 0..=n` (this is `v_pre`) \[m/s\].
    pub v: Vec<f64>,
    /// Acceleration held over `[t_k, t_{k+1}]`, `k = 0..n` \[m/s²\].
    pub a: Vec<f64>,
    /// No collision check of the profile is inside an occupied region.
    pub collision_free: bool,
    /// Total penetration over all checks \[m\] (0 when collision-free).
    pub violation: f64,
    /// Cost `J` of the profile (comparable between lanes with the same parameters).
    pub cost: f64,
    /// Nodes expanded.
    pub expansions: usize,
    /// The search stopped at [`XtParams::max_expansions`] and the profile was completed
    /// greedily.
    pub truncated: bool,
    /// The search stopped because every profile left costs more than the bound it was
    /// given ([`search_lane_bounded_into`]): [`Self::cost`] is then a lower bound of the
    /// lane's cost (above the bound), not a profile's; the vectors hold the path to the
    /// cheapest node reached, then that node's speed held, and [`Self::collision_free`] is
    /// false.
    pub pruned: bool,
}

/// Invalid input to [`search_lane`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum XtError {
    /// A value is NaN or infinite.
    #[error("`{field}` must be finite, got {value}")]
    NotFinite {
        /// Offending field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A value must be strictly positive.
    #[error("`{field}` must be positive, got {value}")]
    NotPositive {
        /// Offending field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A value must be non-negative.
    #[error("`{field}` must be non-negative, got {value}")]
    Negative {
        /// Offending field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The acceleration limits do not bracket zero.
    #[error("acceleration limits must satisfy a_min < 0 < a_max, got [{a_min}, {a_max}]")]
    AccelLimits {
        /// Lower limit.
        a_min: f64,
        /// Upper limit.
        a_max: f64,
    },
    /// A count parameter is too small.
    #[error("`{field}` must be at least {min}, got {value}")]
    TooFew {
        /// Offending field.
        field: &'static str,
        /// Smallest allowed.
        min: usize,
        /// Its value.
        value: usize,
    },
    /// An obstacle's prediction is shorter than the horizon.
    #[error("obstacle {index} has {poses} poses and {cov} covariances, need {needed}")]
    ShortPrediction {
        /// Index into the obstacle slice.
        index: usize,
        /// Poses given.
        poses: usize,
        /// Covariances given.
        cov: usize,
        /// `n + 1`.
        needed: usize,
    },
}

fn finite(field: &'static str, value: f64) -> Result<f64, XtError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(XtError::NotFinite { field, value })
    }
}

fn positive(field: &'static str, value: f64) -> Result<f64, XtError> {
    if finite(field, value)? > 0.0 {
        Ok(value)
    } else {
        Err(XtError::NotPositive { field, value })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<f64, XtError> {
    if finite(field, value)? >= 0.0 {
        Ok(value)
    } else {
        Err(XtError::Negative { field, value })
    }
}

fn at_least(field: &'static str, min: usize, value: usize) -> Result<usize, XtError> {
    if value >= min {
        Ok(value)
    } else {
        Err(XtError::TooFew { field, min, value })
    }
}

fn validate(
    s0: f64,
    v0: f64,
    a0: f64,
    desired: f64,
    lane_y: f64,
    lane_w: f64,
    obstacles: &[ObstaclePrediction],
    n: usize,
    dt: f64,
    ego: &XtEgo,
    p: &XtParams,
) -> Result<(), XtError> {
    finite("s0", s0)?;
    non_negative("v0", v0)?;
    finite("a0", a0)?;
    positive("desired", desired)?;
    finite("lane_y", lane_y)?;
    positive("lane_w", lane_w)?;
    positive("dt", dt)?;
    finite("a_min", ego.a_min)?;
    finite("a_max", ego.a_max)?;
    if !(ego.a_min < 0.0 && ego.a_max > 0.0) {
        return Err(XtError::AccelLimits {
            a_min: ego.a_min,
            a_max: ego.a_max,
        });
    }
    at_least("n_actions", 2, p.n_actions)?;
    at_least("substeps", 1, p.substeps)?;
    non_negative("tail_time", p.tail_time)?;
    non_negative("w_tail_collision", p.w_tail_collision)?;
    at_least("tail_checks", 1, p.tail_checks)?;
    at_least("max_expansions", 1, p.max_expansions)?;
    non_negative("headway", p.headway)?;
    non_negative("w_comfort", p.w_comfort)?;
    if !(p.comfort_headway.is_finite() && p.comfort_headway >= p.headway) {
        return Err(XtError::NotFinite {
            field: "comfort_headway (must be finite and at least headway)",
            value: p.comfort_headway,
        });
    }
    non_negative("standstill_gap", p.standstill_gap)?;
    non_negative("behind_gap", p.behind_gap)?;
    non_negative("ego_length", ego.length)?;
    non_negative("kappa", p.kappa)?;
    finite("min_lateral_overlap", p.min_lateral_overlap)?;
    positive("cell_s", p.cell_s)?;
    positive("cell_v", p.cell_v)?;
    non_negative("w_progress", p.w_progress)?;
    non_negative("w_speed", p.w_speed)?;
    non_negative("w_accel", p.w_accel)?;
    non_negative("w_jerk", p.w_jerk)?;
    non_negative("w_collision", p.w_collision)?;
    for (index, o) in obstacles.iter().enumerate() {
        if o.poses.len() < n + 1 || o.cov.len() < n + 1 {
            return Err(XtError::ShortPrediction {
                index,
                poses: o.poses.len(),
                cov: o.cov.len(),
                needed: n + 1,
            });
        }
        non_negative("obstacles[].length", o.length)?;
        non_negative("obstacles[].width", o.width)?;
        for k in 0..=n {
            for &x in &o.poses[k] {
                finite("obstacles[].poses", x)?;
            }
            finite("obstacles[].cov", o.cov[k][0])?;
        }
    }
    Ok(())
}

/// `max(a, b)` for values that are never NaN (the occupancy's edges and the ego's motion are
/// finite): a compare and select, without `f64::max`'s NaN handling.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// `min(a, b)` for values that are never NaN (see [`fmax`]).
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Slack of the per-step candidate test in [`Occupancy::step_depth`] \[m\]: far above the
/// rounding of the check positions, far below any distance that matters.
const BOUND_SLACK: f64 = 1e-6;

/// Room of the tail's screening in [`Occupancy::tail_sums`] \[m\]: far above the rounding of
/// the tail's positions, far below any distance that matters.
const TAIL_SLACK: f64 = 1e-6;

/// The upper edge of an obstacle the ego must stay behind ([`XtParams::keep_behind_leaders`])
/// \[m\]: beyond any station, finite so that the edges' interpolation and sums stay finite.
const NO_FRONT_EDGE: f64 = 1e9;

/// Most checks per step for which [`Occupancy::step_depth`] keeps per-check sums on the
/// stack (more take the general loop).
const MAX_CHECKS: usize = 16;

/// Extra room of the bisection bounds in [`Occupancy::step_depth`] over the exact test's
/// (which rounds differently by far less) \[m\].
const SCREEN_SLACK: f64 = 1e-6;

/// Occupied intervals of the ego front station at every collision check.
///
/// The checks inside step `k` are grouped per obstacle present in that step ("spans"): each
/// span stores its `m` check intervals and its edges at both ends of the step, so that a
/// motion that provably stays outside the span over the whole step skips it without
/// evaluating a check (see [`Occupancy::step_depth`]).
struct Occupancy {
    /// Checks per step.
    m: usize,
    headway: f64,
    comfort_headway: f64,
    /// `[rear − g0, front + g_b + ℓ]` of the obstacles present at `t = 0`.
    init: Vec<[f64; 2]>,
    /// Step `k` owns spans `step[k]..step[k + 1]`.
    step: Vec<usize>,
    /// Per span: lower base and upper edge at `t_k` and at `t_{k+1}`.
    ends: Vec<[f64; 4]>,
    /// The spans of step `k` (`step[k]..step[k + 1]`) by their lowest base
    /// (`min(ends[·][0], ends[·][1])`), ascending: `order` holds span indices, `low` those
    /// bases and `reach` the running maximum of the upper edges (`max(ends[·][2], ends[·][3])`)
    /// along that order, so that [`Occupancy::step_depth`] finds the spans a motion can touch
    /// by bisection instead of testing every span of the step.
    order: Vec<u32>,
    low: Vec<f64>,
    reach: Vec<f64>,
    /// Per span, its `m` check intervals: span `i` owns `edges[i·m..(i + 1)·m]`.
    edges: Vec<[f64; 2]>,
    /// Tail check `q` owns `tail[tail_start[q]..tail_start[q + 1]]`.
    tail: Vec<[f64; 2]>,
    tail_start: Vec<usize>,
    /// Time of check `j` within a step, `Δt·j/m`, `j = 1..=m` (index `j − 1`).
    taus: Vec<f64>,
    /// The first [`MAX_CHECKS`] of `taus`, zero beyond `m`: a fixed-size copy for the
    /// unrolled sums of [`Occupancy::span_sums`].
    taus_fixed: [f64; MAX_CHECKS],
}

impl Occupancy {
    /// The occupancy, built in the buffers of `ws` (their contents are replaced).
    #[allow(clippy::too_many_arguments)]
    fn new(
        s0: f64,
        lane_y: f64,
        lane_w: f64,
        obstacles: &[ObstaclePrediction],
        n: usize,
        dt: f64,
        ego: &XtEgo,
        p: &XtParams,
        ws: &mut Workspace,
    ) -> Self {
        // Per obstacle and step: present, lower bound base, upper bound.
        let per = &mut ws.per;
        per.clear();
        per.reserve(obstacles.len() * (n + 1));
        let half_length = |pose: [f64; 3], o: &ObstaclePrediction| {
            let th = pose[2];
            0.5 * (o.length * th.cos().abs() + o.width * th.sin().abs())
        };
        let in_lane = |pose: [f64; 3], o: &ObstaclePrediction| {
            let th = pose[2];
            let hw = 0.5 * (o.length * th.sin().abs() + o.width * th.cos().abs());
            (pose[1] - lane_y).abs() < 0.5 * lane_w + hw - p.min_lateral_overlap
        };
        for o in obstacles {
            let first = per.len();
            for k in 0..=n {
                let x = o.poses[k][0];
                let hl = half_length(o.poses[k], o);
                let present = in_lane(o.poses[k], o);
                let m = p.kappa * o.cov[k][0].max(0.0).sqrt();
                per.push((
                    present,
                    x - hl - m - p.standstill_gap,
                    x + hl + m + p.behind_gap + ego.length,
                ));
            }
            // Ahead of the ego's front at t = 0 and, once in the lane, in it to the horizon's
            // end (over the whole horizon, or entering it): its interval has no front edge to
            // leave by.
            let own = &mut per[first..];
            let in_all = own.iter().all(|e| e.0);
            let enters = !own[0].0 && own[n].0 && own.windows(2).all(|w| w[1].0 || !w[0].0);
            let ahead = o.poses[0][0] - half_length(o.poses[0], o) >= s0
                && ((p.keep_behind_leaders && in_all) || (p.keep_behind_entering && enters));
            if ahead {
                for e in own.iter_mut() {
                    e.2 = NO_FRONT_EDGE;
                }
            }
        }
        let per = &ws.per;
        let at = |i: usize, k: usize| per[i * (n + 1) + k];
        let m = p.substeps;
        let mut init = std::mem::take(&mut ws.init);
        init.clear();
        init.extend(
            (0..obstacles.len())
                .map(|i| at(i, 0))
                .filter(|e| e.0)
                .map(|e| [e.1, e.2]),
        );
        let mut step = std::mem::take(&mut ws.step);
        let mut ends = std::mem::take(&mut ws.ends);
        let mut edges = std::mem::take(&mut ws.edges);
        step.clear();
        ends.clear();
        edges.clear();
        step.push(0);
        for k in 0..n {
            for i in 0..obstacles.len() {
                let (a, b) = (at(i, k), at(i, k + 1));
                if !(a.0 || b.0) {
                    continue;
                }
                for j in 1..=m {
                    let w = j as f64 / m as f64;
                    edges.push([a.1 + w * (b.1 - a.1), a.2 + w * (b.2 - a.2)]);
                }
                ends.push([a.1, b.1, a.2, b.2]);
            }
            step.push(ends.len());
        }
        let (mut order, mut low, mut reach) = (
            std::mem::take(&mut ws.order),
            std::mem::take(&mut ws.low),
            std::mem::take(&mut ws.reach),
        );
        order.clear();
        low.clear();
        reach.clear();
        order.extend(0..ends.len() as u32);
        let base = |e: &[f64; 4]| fmin(e[0], e[1]);
        for k in 0..n {
            let seg = &mut order[step[k]..step[k + 1]];
            seg.sort_unstable_by(|&a, &b| {
                base(&ends[a as usize])
                    .total_cmp(&base(&ends[b as usize]))
                    .then(a.cmp(&b))
            });
            let mut top = f64::NEG_INFINITY;
            for &i in seg.iter() {
                let e = &ends[i as usize];
                low.push(base(e));
                top = fmax(top, fmax(e[2], e[3]));
                reach.push(top);
            }
        }
        // Terminal tail: the obstacles present at t_n continue at their last velocity.
        let mut tail = std::mem::take(&mut ws.tail);
        let mut tail_start = std::mem::take(&mut ws.tail_start);
        tail.clear();
        tail_start.clear();
        tail_start.push(0);
        if p.tail_time > 0.0 {
            for q in 1..=p.tail_checks {
                let tau = p.tail_time * q as f64 / p.tail_checks as f64;
                for (i, o) in obstacles.iter().enumerate() {
                    let e = at(i, n);
                    if e.0 {
                        let vel = if n > 0 {
                            (o.poses[n][0] - o.poses[n - 1][0]) / dt
                        } else {
                            0.0
                        };
                        tail.push([e.1 + vel * tau, e.2 + vel * tau]);
                    }
                }
                tail_start.push(tail.len());
            }
        }
        Self {
            m,
            headway: p.headway,
            comfort_headway: p.comfort_headway,
            init,
            step,
            ends,
            order,
            low,
            reach,
            edges,
            tail,
            tail_start,
            taus_fixed: std::array::from_fn(|q| {
                if q < m {
                    dt * (q + 1) as f64 / m as f64
                } else {
                    0.0
                }
            }),
            taus: {
                let mut taus = std::mem::take(&mut ws.taus);
                taus.clear();
                taus.extend((1..=m).map(|j| dt * j as f64 / m as f64));
                taus
            },
        }
    }

    /// Hands the buffers back to `ws` for the next search.
    fn recycle(self, ws: &mut Workspace) {
        ws.init = self.init;
        ws.step = self.step;
        ws.ends = self.ends;
        ws.order = self.order;
        ws.low = self.low;
        ws.reach = self.reach;
        ws.edges = self.edges;
        ws.tail = self.tail;
        ws.tail_start = self.tail_start;
        ws.taus = self.taus;
    }

    /// Summed penetration depth of front station `s` at speed `v` into `intervals`.
    #[inline]
    fn depth(&self, intervals: &[[f64; 2]], s: f64, v: f64) -> f64 {
        let mut d = 0.0;
        for e in intervals {
            let lo = e[0] - self.headway * v;
            if s > lo && s < e[1] {
                d += (s - lo).min(e[1] - s);
            }
        }
        d
    }

    /// Penetration at `t = 0`.
    fn initial_depth(&self, s: f64, v: f64) -> f64 {
        self.depth(&self.init, s, v)
    }

    /// Penetration and comfort-band depth cost `d²/w` (see [`XtParams::comfort_headway`])
    /// at tail check `q` (from 0), in one pass over its intervals: all of them, or only those
    /// numbered in `only` (by their place among the check's intervals, ascending).
    #[inline]
    fn tail_terms(&self, q: usize, s: f64, v: f64, only: Option<&[u32]>) -> (f64, f64) {
        let w = ((self.comfort_headway - self.headway) * v).max(1.0);
        let (lo_h, lo_c) = (self.headway * v, self.comfort_headway * v);
        let (mut d, mut c) = (0.0, 0.0);
        let mut add = |e: &[f64; 2]| {
            if s < e[1] {
                let lo = e[0] - lo_h;
                if s > lo {
                    d += (s - lo).min(e[1] - s);
                }
                let lo_c = e[0] - lo_c;
                if s > lo_c {
                    let x = (s - lo_c).min(w);
                    c += x * x / w;
                }
            }
        };
        let intervals = &self.tail[self.tail_start[q]..self.tail_start[q + 1]];
        match only {
            None => intervals.iter().for_each(&mut add),
            Some(js) => js.iter().for_each(|&j| add(&intervals[j as usize])),
        }
        (d, c)
    }

    /// The tail's summed penetration and comfort-band depth cost of the ego front at
    /// `s + v·τ_q`, `τ_q = tail_time·q/checks`, `q = 1..=checks` (the layout
    /// [`Occupancy::new`] built with the same `tail_time` and `checks`).
    ///
    /// An obstacle's tail edges and the ego's station are both linear in `τ`, so an obstacle
    /// that the ego is clear of (ahead of its upper edge, or behind its comfort-band edge) at
    /// the first and the last check with room to spare is clear of it at every check and adds
    /// nothing: only the others are summed, in their order (the same sums bit for bit).
    fn tail_sums(&self, s: f64, v: f64, tail_time: f64, checks: usize) -> (f64, f64) {
        const MAX_TAIL: usize = 64;
        let tau = |i: usize| tail_time * i as f64 / checks as f64;
        let count = self.tail_start[1] - self.tail_start[0];
        let mut only = [0u32; MAX_TAIL];
        let mut nc = 0;
        if count <= MAX_TAIL {
            let (sa, sb) = (s + v * tau(1), s + v * tau(checks));
            let lo_c = self.comfort_headway * v;
            let last = self.tail_start[checks - 1];
            for j in 0..count {
                let (ea, eb) = (self.tail[j], self.tail[last + j]);
                let ahead = sa - ea[1] > TAIL_SLACK && sb - eb[1] > TAIL_SLACK;
                let behind = (ea[0] - lo_c) - sa > TAIL_SLACK && (eb[0] - lo_c) - sb > TAIL_SLACK;
                if !(ahead || behind) {
                    only[nc] = j as u32;
                    nc += 1;
                }
            }
        }
        let only = (count <= MAX_TAIL).then_some(&only[..nc]);
        let (mut pen, mut soft) = (0.0, 0.0);
        for i in 1..=checks {
            let (d, c) = self.tail_terms(i - 1, s + v * tau(i), v, only);
            pen += d;
            soft += c;
        }
        (pen, soft)
    }

    /// The sums of [`Self::step_depth`] over `m ≤ M` checks per step, span by span: the
    /// candidate spans `cand`, or all of `spans` if `nc` is `usize::MAX`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn span_sums<const M: usize>(
        &self,
        m: usize,
        s: f64,
        v: f64,
        a: f64,
        spans: std::ops::Range<usize>,
        cand: &[u32],
        nc: usize,
    ) -> (f64, f64) {
        let band = self.comfort_headway - self.headway;
        let (mut pen, mut soft) = (0.0, 0.0);
        // Span by span over the checks, each check's sums kept apart: every check's
        // depth adds its spans' terms in span order from zero, as the loop below, and
        // the checks add up in check order, so the result is the same bit for bit.
        // Terms that do not apply add nothing (+0.0, and every sum is ≥ +0.0).
        let (mut sj, mut lo_h, mut lo_c, mut w) = ([0.0; M], [0.0; M], [0.0; M], [1.0; M]);
        // Over all `M` checks (those beyond `m` are not summed), so that the loop unrolls.
        for (q, &tau) in self.taus_fixed.iter().enumerate().take(M) {
            sj[q] = s + v * tau + 0.5 * a * tau * tau;
            let vj = v + a * tau;
            w[q] = fmax(band * vj, 1.0);
            lo_h[q] = self.headway * vj;
            lo_c[q] = self.comfort_headway * vj;
        }
        let (mut dq, mut cq) = ([0.0; M], [0.0; M]);
        let mut add = |i: usize| {
            let es = &self.edges[i * m..(i + 1) * m];
            for q in 0..m {
                let e = es[q];
                let (sq, up) = (sj[q], e[1]);
                let lo = e[0] - lo_h[q];
                dq[q] += if sq > lo && sq < up {
                    fmin(sq - lo, up - sq)
                } else {
                    0.0
                };
                let lc = e[0] - lo_c[q];
                let wq = w[q];
                let d = fmin(sq - lc, wq);
                cq[q] += if sq > lc && sq < up { d * d / wq } else { 0.0 };
            }
        };
        if nc == usize::MAX {
            spans.for_each(&mut add);
        } else {
            cand.iter().for_each(|&i| add(i as usize));
        }
        for q in 0..m {
            pen += dq[q];
            soft += cq[q];
        }
        (pen, soft)
    }

    /// Summed penetration over the checks of step `k` of the motion from `(s, v)` with
    /// acceleration `a`, which ends at `(s1, v1)`.
    ///
    /// Within the step the lower edge `base(t) − T·v(t)` and the upper edge are linear in
    /// `t` and `s(t)` is quadratic with `s'' = a`, so the signed distances to the edges are
    /// quadratics whose maximum over the step exceeds the larger end value by at most
    /// `max(0, ∓a)·Δt²/8`. A span whose distance bound stays below zero contributes nothing.
    /// The bound uses the comfort headway, so the comfort band is skipped the same way.
    /// Returns the collision penetration and the comfort-band depth.
    #[inline]
    fn step_depth(
        &self,
        k: usize,
        dt: f64,
        s: f64,
        v: f64,
        a: f64,
        s1: f64,
        v1: f64,
    ) -> (f64, f64) {
        const MAX_CAND: usize = 16;
        let bulge = 0.125 * dt * dt;
        let (t, pa, na) = (
            self.comfort_headway,
            a.max(0.0) * bulge,
            (-a).max(0.0) * bulge,
        );
        let mut cand = [0u32; MAX_CAND];
        let mut nc = 0;
        let (first, last) = (self.step[k], self.step[k + 1]);
        // Only a span whose lowest base lies below `s_max + T·v_max + na` and whose highest
        // upper edge lies above `s_min − pa` (each with room for rounding) can pass the test
        // below: the first are a prefix of the step's spans by base, and walking that prefix
        // down stops where the running maximum of the upper edges falls short.
        let above = fmax(s + t * v, s1 + t * v1) + na + BOUND_SLACK + SCREEN_SLACK;
        let below = fmin(s, s1) - pa - BOUND_SLACK - SCREEN_SLACK;
        let mut j = first + self.low[first..last].partition_point(|&b| b <= above);
        while j > first && self.reach[j - 1] >= below {
            j -= 1;
            let i = self.order[j];
            let e = &self.ends[i as usize];
            // Into the span from behind: s − (base − T·v); from ahead: upper − s.
            let behind = fmax(s - e[0] + t * v, s1 - e[1] + t * v1) + na;
            let ahead = fmax(e[2] - s, e[3] - s1) + pa;
            if behind > -BOUND_SLACK && ahead > -BOUND_SLACK {
                if nc == MAX_CAND {
                    nc = usize::MAX;
                    break;
                }
                // Kept in span order (inserted in place; there are few), so that the depths
                // add up in the same order as over all spans.
                let mut at = nc;
                while at > 0 && cand[at - 1] > i {
                    cand[at] = cand[at - 1];
                    at -= 1;
                }
                cand[at] = i;
                nc += 1;
            }
        }
        if nc == 0 {
            return (0.0, 0.0);
        }
        let m = self.m;
        let band = self.comfort_headway - self.headway;
        let (mut pen, mut soft) = (0.0, 0.0);
        if nc == 1 && m != 10 {
            // One span: the loop below with its sums over one term, without the indirection
            // (the default 10 checks take the unrolled sums, faster even for one span).
            let i = cand[0] as usize;
            for (&tau, e) in self.taus.iter().zip(&self.edges[i * m..(i + 1) * m]) {
                let sj = s + v * tau + 0.5 * a * tau * tau;
                let vj = v + a * tau;
                let w = fmax(band * vj, 1.0);
                let (mut d, mut c) = (0.0, 0.0);
                let lo = e[0] - self.headway * vj;
                if sj > lo && sj < e[1] {
                    d += fmin(sj - lo, e[1] - sj);
                }
                let lo_c = e[0] - self.comfort_headway * vj;
                if sj > lo_c && sj < e[1] {
                    let d = fmin(sj - lo_c, w);
                    c += d * d / w;
                }
                pen += d;
                soft += c;
            }
            return (pen, soft);
        }
        // The default 10 checks get their own copy with fixed-size arrays (unrolled loops).
        if m == 10 {
            return self.span_sums::<10>(10, s, v, a, first..last, &cand[..nc.min(MAX_CAND)], nc);
        }
        if m <= MAX_CHECKS {
            return self.span_sums::<MAX_CHECKS>(
                m,
                s,
                v,
                a,
                first..last,
                &cand[..nc.min(MAX_CAND)],
                nc,
            );
        }
        // `taus` holds `Δt·j/m` for the search's Δt, the `dt` passed here.
        for (j, &tau) in (1..=m).zip(&self.taus) {
            let sj = s + v * tau + 0.5 * a * tau * tau;
            let vj = v + a * tau;
            let w = fmax(band * vj, 1.0);
            let (mut d, mut c) = (0.0, 0.0);
            let mut add = |i: usize| {
                let e = self.edges[i * m + j - 1];
                let lo = e[0] - self.headway * vj;
                if sj > lo && sj < e[1] {
                    d += fmin(sj - lo, e[1] - sj);
                }
                let lo_c = e[0] - self.comfort_headway * vj;
                if sj > lo_c && sj < e[1] {
                    // Quadratic in the depth (a spring towards the comfortable gap), so the
                    // approach is one smooth deceleration rather than brake, recover, brake.
                    let d = fmin(sj - lo_c, w);
                    c += d * d / w;
                }
            };
            if nc == usize::MAX {
                (first..last).for_each(&mut add);
            } else {
                cand[..nc].iter().for_each(|&i| add(i as usize));
            }
            pen += d;
            soft += c;
        }
        (pen, soft)
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    s: f64,
    v: f64,
    a: f64,
    g: f64,
    f: f64,
    viol: f64,
    k: u32,
    parent: u32,
}

/// An open-list entry: the node `idx` under its `f` as an ordered integer ([`order_key`]).
/// Node indices are handed out in push order, so they double as the insertion number that
/// breaks ties.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Open {
    key: u64,
    idx: u32,
}

impl Open {
    fn new(f: f64, idx: u32) -> Self {
        Self {
            key: order_key(f),
            idx,
        }
    }
}

/// `f` as an integer with the order of [`f64::total_cmp`] (the same bit transform, made
/// unsigned), so that the heap compares integers.
#[inline]
fn order_key(f: f64) -> u64 {
    let b = f.to_bits() as i64;
    ((b ^ (((b >> 63) as u64) >> 1) as i64) as u64) ^ (1 << 63)
}

impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    /// Reversed so the max-heap pops the smallest `f`, then the earliest insertion.
    fn cmp(&self, o: &Self) -> Ordering {
        o.key.cmp(&self.key).then(o.idx.cmp(&self.idx))
    }
}

/// Multiplicative hash for the integer cell keys (the table is never iterated).
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type CellKey = (u32, i64, i64);

/// Cell entry: node index, with [`CLOSED`] set once expanded; [`EMPTY`] if none.
const EMPTY: u32 = u32::MAX;
const CLOSED: u32 = 1 << 31;

/// Largest dense cell table (entries); beyond it every cell goes to the hash map.
const MAX_DENSE: usize = 1 << 21;

/// The cell table: dense over the bins reachable at each step (bounded by braking and
/// accelerating flat out from `(s0, v0)`), with a hash map for anything outside (only if the
/// table would be too large, or by rounding at the edges).
struct Cells {
    /// Per step: first station bin, number of station bins, first speed bin, number of speed
    /// bins, offset into `dense`.
    layout: Vec<(i64, i64, i64, i64, usize)>,
    dense: Vec<u32>,
    sparse: HashMap<CellKey, u32, BuildHasherDefault<CellHasher>>,
}

impl Cells {
    /// The table, in the buffers of `ws` (their contents are replaced).
    #[allow(clippy::too_many_arguments)]
    fn new(
        v0: f64,
        v_des: f64,
        n: usize,
        dt: f64,
        ego: &XtEgo,
        p: &XtParams,
        ws: &mut Workspace,
    ) -> Self {
        let cap = v0.max(v_des);
        let mut layout = std::mem::take(&mut ws.layout);
        layout.clear();
        let mut size = 0usize;
        for k in 0..=n {
            let t = k as f64 * dt;
            let t_stop = v0 / -ego.a_min;
            let s_lo = if t >= t_stop {
                0.5 * v0 * t_stop
            } else {
                v0 * t + 0.5 * ego.a_min * t * t
            };
            let s_hi = (v0 * t + 0.5 * ego.a_max * t * t).min(cap * t);
            let v_lo = (v0 + ego.a_min * t).max(0.0);
            let v_hi = (v0 + ego.a_max * t).min(cap);
            let sb0 = (s_lo / p.cell_s).floor() as i64 - 1;
            let sb1 = (s_hi / p.cell_s).floor() as i64 + 1;
            let vb0 = (v_lo / p.cell_v).floor() as i64 - 1;
            let vb1 = (v_hi / p.cell_v).floor() as i64 + 1;
            let (ns, nv) = (sb1 - sb0 + 1, vb1 - vb0 + 1);
            layout.push((sb0, ns, vb0, nv, size));
            size = size.saturating_add((ns as usize).saturating_mul(nv as usize));
        }
        let mut dense = std::mem::take(&mut ws.dense);
        dense.clear();
        if size <= MAX_DENSE {
            dense.resize(size, EMPTY);
        } else {
            layout.iter_mut().for_each(|l| (l.1, l.3) = (0, 0));
        }
        let mut sparse = std::mem::take(&mut ws.sparse);
        sparse.clear();
        Self {
            layout,
            dense,
            sparse,
        }
    }

    /// Hands the buffers back to `ws` for the next search.
    fn recycle(self, ws: &mut Workspace) {
        ws.layout = self.layout;
        ws.dense = self.dense;
        ws.sparse = self.sparse;
    }

    #[inline]
    fn slot(&self, key: CellKey) -> Option<usize> {
        let (sb0, ns, vb0, nv, off) = self.layout[key.0 as usize];
        let (i, j) = (key.1 - sb0, key.2 - vb0);
        if i >= 0 && i < ns && j >= 0 && j < nv {
            Some(off + (i * nv + j) as usize)
        } else {
            None
        }
    }

    #[inline]
    fn get(&self, key: CellKey) -> u32 {
        match self.slot(key) {
            Some(i) => self.dense[i],
            None => self.sparse.get(&key).copied().unwrap_or(EMPTY),
        }
    }

    #[inline]
    fn set(&mut self, key: CellKey, e: u32) {
        match self.slot(key) {
            Some(i) => self.dense[i] = e,
            None => {
                self.sparse.insert(key, e);
            }
        }
    }
}

/// The buffers of one search, kept per thread between searches so that a search in steady
/// state (same horizon, similar traffic) allocates nothing but its result.
#[derive(Default)]
struct Workspace {
    per: Vec<(bool, f64, f64)>,
    init: Vec<[f64; 2]>,
    step: Vec<usize>,
    ends: Vec<[f64; 4]>,
    order: Vec<u32>,
    low: Vec<f64>,
    reach: Vec<f64>,
    edges: Vec<[f64; 2]>,
    tail: Vec<[f64; 2]>,
    tail_start: Vec<usize>,
    taus: Vec<f64>,
    actions: Vec<f64>,
    nodes: Vec<Node>,
    heap: BinaryHeap<Open>,
    layout: Vec<(i64, i64, i64, i64, usize)>,
    dense: Vec<u32>,
    sparse: HashMap<CellKey, u32, BuildHasherDefault<CellHasher>>,
}

thread_local! {
    /// This thread's search buffers (taken for the length of a search, then put back).
    static WORKSPACE: std::cell::RefCell<Workspace> = std::cell::RefCell::default();
}

/// `⌊x⌋` as an integer (`f64::floor` is a library call on the baseline target).
#[inline]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

struct Search<'a> {
    occ: &'a Occupancy,
    ego: &'a XtEgo,
    p: &'a XtParams,
    n: usize,
    dt: f64,
    v_des: f64,
    s0: f64,
}

impl Search<'_> {
    /// Applies `a` over step `k` from `(s, v)`; returns `(s', v', a_eff, penetration,
    /// comfort-band depth)`.
    #[inline]
    fn step(&self, k: usize, s: f64, v: f64, a: f64) -> (f64, f64, f64, f64, f64) {
        let (s1, v1, a) = self.motion(s, v, a);
        let (pen, soft) = self.occ.step_depth(k, self.dt, s, v, a, s1, v1);
        (s1, v1, a, pen, soft)
    }

    /// The motion of one step from `(s, v)` with `a`, shortened at the speed bounds:
    /// `(s', v', a_eff)`.
    #[inline]
    fn motion(&self, s: f64, v: f64, a: f64) -> (f64, f64, f64) {
        let dt = self.dt;
        let mut a = a;
        let v1 = v + a * dt;
        let cap = v.max(self.v_des);
        if v1 < 0.0 {
            a = -v / dt;
        } else if v1 > cap {
            a = (cap - v) / dt;
        }
        let v1 = (v + a * dt).clamp(0.0, cap);
        let s1 = s + v * dt + 0.5 * a * dt * dt;
        (s1, v1, a)
    }

    fn stage_cost(
        &self,
        s: f64,
        s1: f64,
        v1: f64,
        a: f64,
        a_prev: f64,
        pen: f64,
        soft: f64,
    ) -> f64 {
        let p = self.p;
        p.w_comfort * soft - p.w_progress * (s1 - s).min(self.v_des * self.dt)
            + p.w_speed * (v1 - self.v_des).powi(2)
            + p.w_accel * a * a
            + p.w_jerk * (a - a_prev).powi(2)
            + p.w_collision * pen
    }

    /// Bounds over the `m` remaining steps from speed `v`, ignoring the obstacles: the
    /// largest capped progress (accelerating at `a_max` up to `max(v, v_des)`) and the
    /// smallest `Σ (v_j − v_des)²` (each `v_j` as close to `v_des` as `a_min`, `a_max`
    /// allow). Closed forms of the per-step sums.
    fn free_bounds(&self, m: usize, v: f64) -> (f64, f64) {
        let (ego, dt, vd) = (self.ego, self.dt, self.v_des);
        let m = m as f64;
        // Σ_{j=1}^{J} (r − j)² and Σ_{j=1}^{J} (r − j) with J = min(jmax, ⌊r⌋).
        let sums = |r: f64, jmax: f64| {
            let j = r.floor().clamp(0.0, jmax.max(0.0));
            let sq = j * r * r - r * j * (j + 1.0) + j * (j + 1.0) * (2.0 * j + 1.0) / 6.0;
            let lin = j * r - 0.5 * j * (j + 1.0);
            (sq, lin)
        };
        if v > vd {
            // Held at v (capped at v_des per step); the speed can only come down at a_min.
            let b = -ego.a_min * dt;
            let (sq, _) = sums((v - vd) / b, m);
            (m * vd * dt, b * b * sq)
        } else {
            // v_j = min(v + j·A, v_des), A = a_max·Δt, i.e. v_des − A·max(0, r − j).
            let a = ego.a_max * dt;
            let r = (vd - v) / a;
            let (sq, _) = sums(r, m);
            let (_, lin) = sums(r, m - 1.0);
            let deficit = 0.5 * r + lin + 0.5 * (r - m).max(0.0);
            ((m * vd - a * deficit) * dt, a * a * sq)
        }
    }

    /// Cost-to-go bound from `(s, v)` at step `k` (see the module doc).
    fn heuristic(&self, k: usize, _s: f64, v: f64) -> f64 {
        let p = self.p;
        if k == self.n {
            return 0.0;
        }
        let (prog, speed) = self.free_bounds(self.n - k, v);
        -p.w_progress * prog + p.w_speed * speed
    }

    /// Terminal cost of ending at `(s, v)`: the tail of [`XtParams::tail_time`] at constant
    /// speed, with its collisions and comfort band.
    fn terminal(&self, s: f64, v: f64) -> f64 {
        let p = self.p;
        if p.tail_time <= 0.0 {
            return 0.0;
        }
        let (pen, soft) = self.occ.tail_sums(s, v, p.tail_time, p.tail_checks);
        // The comfort band costs the same per second in the tail as inside the horizon.
        let per_second = (p.tail_time / p.tail_checks as f64) / (self.dt / p.substeps as f64);
        p.w_tail_collision * pen + p.w_comfort * per_second * soft
    }

    #[inline]
    fn cell(&self, k: usize, s: f64, v: f64) -> CellKey {
        (
            k as u32,
            floor_i64((s - self.s0) / self.p.cell_s),
            floor_i64(v / self.p.cell_v),
        )
    }
}

/// Searches the X–T plane of the lane centred at `lane_y` (width `lane_w`) for the ego with
/// front-bumper station `s0`, speed `v0` and previous acceleration `a0`, aiming at the
/// `desired` speed, against the `obstacles` predicted at `t_k = k·dt`, `k = 0..=n`.
///
/// Inputs are validated, not clamped: NaN or infinite values, a negative `v0`, a non-positive
/// `desired`, `lane_w` or `dt`, invalid parameters or predictions shorter than `n + 1` steps
/// give an [`XtError`] naming the field. `n = 0` gives the one-point profile.
#[allow(clippy::too_many_arguments)]
pub fn search_lane(
    s0: f64,
    v0: f64,
    a0: f64,
    desired: f64,
    lane_y: f64,
    lane_w: f64,
    obstacles: &[ObstaclePrediction],
    n: usize,
    dt: f64,
    ego: &XtEgo,
    p: &XtParams,
) -> Result<XtProfile, XtError> {
    let mut out = XtProfile::default();
    search_lane_into(
        s0, v0, a0, desired, lane_y, lane_w, obstacles, n, dt, ego, p, &mut out,
    )?;
    Ok(out)
}

/// [`search_lane`], writing the profile into `out` in its vectors' allocations (a planning
/// cycle that passes the last cycle's profiles back allocates nothing here). On an error
/// `out` is left as it was.
#[allow(clippy::too_many_arguments)]
pub fn search_lane_into(
    s0: f64,
    v0: f64,
    a0: f64,
    desired: f64,
    lane_y: f64,
    lane_w: f64,
    obstacles: &[ObstaclePrediction],
    n: usize,
    dt: f64,
    ego: &XtEgo,
    p: &XtParams,
    out: &mut XtProfile,
) -> Result<(), XtError> {
    search_lane_bounded_into(
        s0,
        v0,
        a0,
        desired,
        lane_y,
        lane_w,
        obstacles,
        n,
        dt,
        ego,
        p,
        f64::INFINITY,
        out,
    )
}

/// Relative room of the bound in [`search_lane_bounded_into`]: far above the rounding of
/// the nodes' `f`, far below any cost difference that matters.
const BOUND_ROOM: f64 = 1e-9;

/// [`search_lane_into`] that gives up once the lane's cost is certain to exceed `bound`: as
/// soon as the cheapest open node's `f` (a lower bound of every profile left, the heuristic
/// being consistent) exceeds `bound` by more than its rounding, the search stops and returns
/// that `f` as [`XtProfile::cost`] with [`XtProfile::pruned`] set. Otherwise the result is
/// bit for bit [`search_lane_into`]'s. An infinite `bound` never prunes.
#[allow(clippy::too_many_arguments)]
pub fn search_lane_bounded_into(
    s0: f64,
    v0: f64,
    a0: f64,
    desired: f64,
    lane_y: f64,
    lane_w: f64,
    obstacles: &[ObstaclePrediction],
    n: usize,
    dt: f64,
    ego: &XtEgo,
    p: &XtParams,
    bound: f64,
    out: &mut XtProfile,
) -> Result<(), XtError> {
    validate(
        s0, v0, a0, desired, lane_y, lane_w, obstacles, n, dt, ego, p,
    )?;
    if bound.is_nan() {
        return Err(XtError::NotFinite {
            field: "bound",
            value: bound,
        });
    }
    let stop_above = bound + BOUND_ROOM * bound.abs().max(1.0);
    let mut ws = WORKSPACE.take();
    let occ = Occupancy::new(s0, lane_y, lane_w, obstacles, n, dt, ego, p, &mut ws);
    let sr = Search {
        occ: &occ,
        ego,
        p,
        n,
        dt,
        v_des: desired,
        s0,
    };
    let mut actions = std::mem::take(&mut ws.actions);
    actions.clear();
    actions.extend(
        (0..p.n_actions)
            .map(|i| ego.a_min + (ego.a_max - ego.a_min) * i as f64 / (p.n_actions - 1) as f64),
    );

    let pen0 = occ.initial_depth(s0, v0);
    let g0 = p.w_collision * pen0;
    let root = Node {
        s: s0,
        v: v0,
        a: a0,
        g: g0,
        f: g0 + sr.heuristic(0, s0, v0),
        viol: pen0,
        k: 0,
        parent: u32::MAX,
    };
    let mut nodes = std::mem::take(&mut ws.nodes);
    nodes.clear();
    nodes.reserve(4096);
    nodes.push(root);
    let mut cells = Cells::new(v0, desired, n, dt, ego, p, &mut ws);
    cells.set(sr.cell(0, s0, v0), 0);
    let mut heap = std::mem::take(&mut ws.heap);
    heap.clear();
    heap.reserve(1024);
    heap.push(Open::new(root.f, 0));
    let mut expansions = 0usize;
    let mut leaf = None;
    let mut deepest = 0u32;
    let mut pruned = None;
    while let Some(o) = heap.pop() {
        let node = nodes[o.idx as usize];
        let key = sr.cell(node.k as usize, node.s, node.v);
        if cells.get(key) != o.idx {
            continue;
        }
        if node.f > stop_above {
            pruned = Some(o.idx);
            break;
        }
        cells.set(key, o.idx | CLOSED);
        if node.k as usize == n {
            leaf = Some(o.idx);
            break;
        }
        if expansions >= p.max_expansions {
            break;
        }
        expansions += 1;
        let d = nodes[deepest as usize];
        if node.k > d.k || (node.k == d.k && node.f < d.f) {
            deepest = o.idx;
        }
        let k = node.k as usize;
        let mut last_a = f64::NAN;
        for &a in &actions {
            let (s1, v1, a_eff) = sr.motion(node.s, node.v, a);
            if a_eff == last_a {
                continue;
            }
            last_a = a_eff;
            // The cell's verdict before the penetration is evaluated: a closed cell, or one
            // holding a node no dearer than this motion's collision-free cost (penetration,
            // comfort band and tail only add to it), rejects the child whatever it costs.
            let key = sr.cell(k + 1, s1, v1);
            let e = cells.get(key);
            let free = node.g + sr.stage_cost(node.s, s1, v1, a_eff, node.a, 0.0, 0.0);
            if e != EMPTY && (e & CLOSED != 0 || nodes[e as usize].g <= free) {
                continue;
            }
            let (pen, soft) = occ.step_depth(k, dt, node.s, node.v, a_eff, s1, v1);
            let mut g = node.g + sr.stage_cost(node.s, s1, v1, a_eff, node.a, pen, soft);
            if k + 1 == n {
                g += sr.terminal(s1, v1);
            }
            if e != EMPTY && nodes[e as usize].g <= g {
                continue;
            }
            let f = g + sr.heuristic(k + 1, s1, v1);
            let idx = nodes.len() as u32;
            nodes.push(Node {
                s: s1,
                v: v1,
                a: a_eff,
                g,
                f,
                viol: node.viol + pen,
                k: k as u32 + 1,
                parent: o.idx,
            });
            cells.set(key, idx);
            heap.push(Open::new(f, idx));
        }
    }

    let truncated = leaf.is_none() && pruned.is_none();
    let end = match (leaf, pruned) {
        (Some(l), _) => l,
        (None, Some(l)) => l,
        (None, None) => {
            // Complete the deepest node greedily.
            let mut cur = deepest;
            while (nodes[cur as usize].k as usize) < n {
                let node = nodes[cur as usize];
                let k = node.k as usize;
                let mut best: Option<Node> = None;
                for &a in &actions {
                    let (s1, v1, a_eff, pen, soft) = sr.step(k, node.s, node.v, a);
                    let mut g = node.g + sr.stage_cost(node.s, s1, v1, a_eff, node.a, pen, soft);
                    if k + 1 == n {
                        g += sr.terminal(s1, v1);
                    }
                    let f = g + sr.heuristic(k + 1, s1, v1);
                    if best.is_none_or(|b| f < b.f) {
                        best = Some(Node {
                            s: s1,
                            v: v1,
                            a: a_eff,
                            g,
                            f,
                            viol: node.viol + pen,
                            k: k as u32 + 1,
                            parent: cur,
                        });
                    }
                }
                nodes.push(best.expect("at least two actions"));
                cur = nodes.len() as u32 - 1;
            }
            cur
        }
    };

    let (s, v, acc) = (&mut out.s, &mut out.v, &mut out.a);
    for (x, len) in [(&mut *s, n + 1), (&mut *v, n + 1), (&mut *acc, n)] {
        x.clear();
        x.resize(len, 0.0);
    }
    let mut cur = end;
    loop {
        let node = nodes[cur as usize];
        let k = node.k as usize;
        s[k] = node.s;
        v[k] = node.v;
        if k == 0 {
            break;
        }
        acc[k - 1] = node.a;
        cur = node.parent;
    }
    let last = nodes[end as usize];
    // A pruned search's node holds its speed to the horizon.
    for k in last.k as usize + 1..=n {
        s[k] = s[k - 1] + last.v * dt;
        v[k] = last.v;
    }
    ws.actions = actions;
    ws.nodes = nodes;
    ws.heap = heap;
    cells.recycle(&mut ws);
    occ.recycle(&mut ws);
    WORKSPACE.set(ws);
    out.collision_free = last.viol == 0.0 && pruned.is_none();
    out.violation = last.viol;
    out.cost = if pruned.is_some() { last.f } else { last.g };
    out.expansions = expansions;
    out.truncated = truncated;
    out.pruned = pruned.is_some();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_list_order_is_total_cmp_then_insertion() {
        let fs = [
            f64::NEG_INFINITY,
            -3.2e6,
            -1.0,
            -f64::MIN_POSITIVE,
            -0.0,
            0.0,
            f64::MIN_POSITIVE,
            0.5,
            1.0,
            3.2e6,
            f64::INFINITY,
        ];
        for (i, &a) in fs.iter().enumerate() {
            for (j, &b) in fs.iter().enumerate() {
                assert_eq!(
                    order_key(a).cmp(&order_key(b)),
                    a.total_cmp(&b),
                    "{a} vs {b}"
                );
                // Reversed: the max-heap pops the smaller f, then the smaller index.
                let (x, y) = (Open::new(a, i as u32), Open::new(b, j as u32));
                assert_eq!(x.cmp(&y), b.total_cmp(&a).then(j.cmp(&i)));
            }
        }
        let mut heap = BinaryHeap::new();
        for (idx, f) in [2.0, 1.0, 2.0, -0.0, 0.0, 1.0].into_iter().enumerate() {
            heap.push(Open::new(f, idx as u32));
        }
        let popped: Vec<u32> = std::iter::from_fn(|| heap.pop().map(|o| o.idx)).collect();
        assert_eq!(popped, [3, 4, 1, 5, 0, 2]);
    }

    /// Predictions of `count` cars in a row at `n + 1` steps of `dt`, some of them in the lane
    /// at `y = 0`.
    fn row_of_cars(count: usize, n: usize, dt: f64) -> Vec<ObstaclePrediction> {
        (0..count)
            .map(|i| {
                let (x, v) = (-60.0 + 17.0 * i as f64, 18.0 + (i % 5) as f64 * 3.0);
                ObstaclePrediction {
                    id: i as u64,
                    length: 4.8,
                    width: 1.9,
                    poses: (0..=n)
                        .map(|k| [x + v * k as f64 * dt, 0.3 * (i % 3) as f64, 0.0])
                        .collect(),
                    cov: (0..=n)
                        .map(|k| [0.02 * (k as f64 * dt).powi(2), 0.0, 0.01])
                        .collect(),
                }
            })
            .collect()
    }

    /// The occupancy of [`row_of_cars`]`(12, n, dt)` for the ego at station 0 in a 3.5 m lane
    /// at y = 0, default parameters.
    fn row_occupancy(n: usize, dt: f64, ws: &mut Workspace) -> Occupancy {
        let obstacles = row_of_cars(12, n, dt);
        let p = XtParams::default();
        Occupancy::new(0.0, 0.0, 3.5, &obstacles, n, dt, &XtEgo::default(), &p, ws)
    }

    #[test]
    fn the_screened_tail_sums_match_the_sums_over_every_interval_bit_for_bit() {
        let (n, dt) = (20, 0.5);
        let p = XtParams::default();
        let mut ws = Workspace::default();
        let occ = row_occupancy(n, dt, &mut ws);
        let (time, checks) = (p.tail_time, p.tail_checks);
        let mut st = 0x7A11u64;
        let mut next = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (st >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut touched, mut clear) = (0, 0);
        for _ in 0..4000 {
            let (s, v) = (-100.0 + 700.0 * next(), 35.0 * next());
            let screened = occ.tail_sums(s, v, time, checks);
            let (mut pen, mut soft) = (0.0, 0.0);
            for i in 1..=checks {
                let tau = time * i as f64 / checks as f64;
                let (d, c) = occ.tail_terms(i - 1, s + v * tau, v, None);
                pen += d;
                soft += c;
            }
            assert_eq!(screened.0.to_bits(), pen.to_bits(), "{s} {v}");
            assert_eq!(screened.1.to_bits(), soft.to_bits(), "{s} {v}");
            touched += usize::from(pen > 0.0);
            clear += usize::from(soft == 0.0);
        }
        // Both kinds of end must be common for the comparison to say something.
        assert!(touched > 400 && clear > 400, "{touched} {clear}");
    }

    #[test]
    fn fixed_size_span_sums_match_the_general_ones_bit_for_bit() {
        let (n, dt) = (20, 0.5);
        let mut ws = Workspace::default();
        let occ = row_occupancy(n, dt, &mut ws);
        assert_eq!(occ.m, 10);
        let mut st = 0x5EEDu64;
        let mut next = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (st >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut touched = 0;
        for _ in 0..2000 {
            let k = (next() * n as f64) as usize % n;
            let (s, v, a) = (-40.0 + 400.0 * next(), 35.0 * next(), -2.0 + 4.0 * next());
            let spans = occ.step[k]..occ.step[k + 1];
            let fixed = occ.span_sums::<10>(10, s, v, a, spans.clone(), &[], usize::MAX);
            let general = occ.span_sums::<MAX_CHECKS>(10, s, v, a, spans, &[], usize::MAX);
            assert_eq!(fixed.0.to_bits(), general.0.to_bits());
            assert_eq!(fixed.1.to_bits(), general.1.to_bits());
            touched += usize::from(fixed.0 > 0.0 && fixed.1 > 0.0);
        }
        // The comparison says something only if many motions enter the intervals.
        assert!(touched > 200, "{touched}");
    }
}
