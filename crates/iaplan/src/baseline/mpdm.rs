//! Multipolicy decision-making (Cunningham, Galceran, Eustice, Olson, ICRA 2015; Galceran,
//! Cunningham, Eustice, Olson, RSS 2015 / Autonomous Robots 2017) as the behaviour layer.
//!
//! MPDM chooses among a small set of closed-loop policies for the ego. Each candidate
//! policy is forward-simulated together with the other cars (each running its own
//! lane-keeping policy and reacting to the ego) over a horizon; each rollout is scored by a
//! weighted sum of metrics, and the best policy is executed until the next decision. Here:
//!
//! * **Policies**: keep lane, change left, change right (those whose lane exists). The ego's
//!   policy steers from its lateral state to the policy lane's centre along a quintic over
//!   `lane_change_s · |Δy| / lane width` (at least `min_lateral_s`), and sets its speed with
//!   the IDM towards the desired speed behind the nearest car ahead in any lane its body
//!   overlaps or the policy's lane.
//! * **Other cars**: the IDM (the traffic's parameters) in their current lanes, at their
//!   current speed as the desired speed, behind the nearest car ahead — the ego included —
//!   in any lane their body overlaps, started from the predictions' first poses (their
//!   speeds from the first prediction step). Lane changes of others are not anticipated (the
//!   papers infer them by changepoint detection of the history; our predictions carry none).
//! * **Metrics** (lower is better): progress (negated distance travelled: the papers'
//!   distance to the goal, on a highway with the goal far ahead), comfort (maximum |a| and
//!   |jerk| of the ego, Cunningham et al.; maximum yaw rate, Galceran et al.), safety (the
//!   worst time-to-collision and gap shortfalls to cars in the ego's lanes; a collision makes
//!   the rollout invalid), policy cost (1 for a lane change, Galceran et al.'s "simple policy
//!   cost"), and lane bias (lanes away from the route's lane, Galceran et al.'s lane choice
//!   bias).
//! * **Score**: as Galceran et al., each metric is normalised over the candidate rollouts of
//!   the decision (min–max to \[0, 1\], a metric equal for all candidates contributes 0), and
//!   the weighted sum of the normalised metrics is minimised.
//!
//! Normalising over two or three rollouts makes the choice scale-free but also makes small
//! differences count fully: the decision may switch back and forth when two policies are
//! nearly equal. That is the published method; [`MpdmSettings::switch_penalty`] (off by
//! default) is an optional hysteresis.

use super::frenet::ReferenceLine;
use crate::geometry::{ego_centre_offset, Rect};
use crate::planner::{check_fields, invalid, Allowed, PlanError};
use crate::predict::ObstaclePrediction;
use crate::scene::idm::{advance, in_lane, IdmParams};
use crate::scene::{Lane, Road};
use crate::vehicle::{self, State, VehicleParams};

/// A closed-loop policy of the ego.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Policy {
    /// Follow the current lane.
    KeepLane,
    /// Change to the lane on the left.
    ChangeLeft,
    /// Change to the lane on the right.
    ChangeRight,
}

impl Policy {
    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::KeepLane => "keep_lane",
            Self::ChangeLeft => "change_left",
            Self::ChangeRight => "change_right",
        }
    }
}

/// Weights of the normalised metrics (our choices; the papers report their metrics but not
/// weights for this setting).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpdmWeights {
    /// Progress. Default 1.
    pub progress: f64,
    /// Maximum |longitudinal acceleration|. Default 0.1.
    pub accel: f64,
    /// Maximum |jerk|. Default 0.1.
    pub jerk: f64,
    /// Maximum |yaw rate|. Default 0.1.
    pub yaw_rate: f64,
    /// Safety (time-to-collision and gap shortfall). Default 1.
    pub safety: f64,
    /// Policy cost (a lane change). Default 0.3.
    pub lane_change: f64,
    /// Lanes away from the route's lane at the end of the rollout. Default 2 (so that a
    /// route demand outweighs progress).
    pub route: f64,
}

impl Default for MpdmWeights {
    fn default() -> Self {
        Self {
            progress: 1.0,
            accel: 0.1,
            jerk: 0.1,
            yaw_rate: 0.1,
            safety: 1.0,
            lane_change: 0.3,
            route: 2.0,
        }
    }
}

/// The behaviour layer's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MpdmSettings {
    /// Rollout horizon \[s\]. Default 10 (the plan's horizon).
    pub horizon_s: f64,
    /// Rollout step \[s\]. Default 0.25.
    pub step_s: f64,
    /// Duration of a full-lane lateral move of the ego's policy \[s\]. Default 4 (the
    /// simulator's traffic changes lanes in 4 s).
    pub lane_change_s: f64,
    /// Shortest lateral move \[s\]. Default 1.
    pub min_lateral_s: f64,
    /// The ego's IDM in the rollouts. Default: time gap 1.5 s, jam distance 2 m, maximum
    /// acceleration 2 m/s² (the vehicle's `a_max`), comfortable deceleration 2 m/s², exponent
    /// 4. Its acceleration is limited to `[−a_brake_max, a_max]`.
    pub ego_idm: IdmParams,
    /// The other cars' IDM. Default the traffic's (1.5 s, 2 m, 1 m/s², 2 m/s², 4).
    pub traffic_idm: IdmParams,
    /// Hardest braking of the other cars in a rollout \[m/s²\]. Default 9 (the simulator's).
    pub traffic_max_decel: f64,
    /// The time-to-collision below which the safety metric grows \[s\]. Default 4 (our choice).
    pub ttc_ref_s: f64,
    /// The time gap below which the safety metric grows \[s\]. Default 1 (our choice).
    pub gap_ref_s: f64,
    /// Metric weights.
    pub weights: MpdmWeights,
    /// Normalise each metric over the decision's rollouts (Galceran et al.). Default true;
    /// false scores the raw weighted sum.
    pub normalise: bool,
    /// Hysteresis, not in the papers: added to the score of a policy whose lane differs from
    /// the previous decision's. Default 0 (off).
    pub switch_penalty: f64,
}

impl Default for MpdmSettings {
    fn default() -> Self {
        Self {
            horizon_s: 10.0,
            step_s: 0.25,
            lane_change_s: 4.0,
            min_lateral_s: 1.0,
            ego_idm: IdmParams {
                max_accel: 2.0,
                ..IdmParams::default()
            },
            traffic_idm: IdmParams::default(),
            traffic_max_decel: 9.0,
            ttc_ref_s: 4.0,
            gap_ref_s: 1.0,
            weights: MpdmWeights::default(),
            normalise: true,
            switch_penalty: 0.0,
        }
    }
}

impl MpdmSettings {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlanError> {
        let w = &self.weights;
        check_fields(
            "mpdm.",
            Allowed::Positive,
            &[
                ("horizon_s", self.horizon_s),
                ("step_s", self.step_s),
                ("lane_change_s", self.lane_change_s),
                ("min_lateral_s", self.min_lateral_s),
                ("traffic_max_decel", self.traffic_max_decel),
                ("ttc_ref_s", self.ttc_ref_s),
                ("gap_ref_s", self.gap_ref_s),
            ],
        )?;
        if self.step_s > self.horizon_s {
            return Err(invalid(
                "mpdm.step_s",
                self.step_s,
                "must not exceed the horizon",
            ));
        }
        for (f, idm) in [
            ("ego_idm", &self.ego_idm),
            ("traffic_idm", &self.traffic_idm),
        ] {
            for (_, v) in idm.fields() {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(invalid(
                        &format!("mpdm.{f}"),
                        v,
                        "every IDM parameter must be positive and finite",
                    ));
                }
            }
        }
        check_fields(
            "mpdm.weights.",
            Allowed::NonNegative,
            &[
                ("progress", w.progress),
                ("accel", w.accel),
                ("jerk", w.jerk),
                ("yaw_rate", w.yaw_rate),
                ("safety", w.safety),
                ("lane_change", w.lane_change),
                ("route", w.route),
                ("switch_penalty", self.switch_penalty),
            ],
        )
    }
}

/// The raw metrics of one rollout (lower is better).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// Negated distance travelled \[m\].
    pub progress: f64,
    /// Maximum |acceleration| \[m/s²\].
    pub accel: f64,
    /// Maximum |jerk| \[m/s³\].
    pub jerk: f64,
    /// Maximum |yaw rate| \[rad/s\].
    pub yaw_rate: f64,
    /// Worst `max(0, 1 − TTC/ttc_ref) + max(0, 1 − gap/gap_ref)` over the rollout.
    pub safety: f64,
    /// 1 for a lane change.
    pub lane_change: f64,
    /// Lanes between the final lane and the route's.
    pub route: f64,
}

impl Metrics {
    fn values(&self) -> [f64; 7] {
        [
            self.progress,
            self.accel,
            self.jerk,
            self.yaw_rate,
            self.safety,
            self.lane_change,
            self.route,
        ]
    }
}

/// One policy's rollout and score.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The policy.
    pub policy: Policy,
    /// Its lane.
    pub lane: usize,
    /// No collision in the rollout.
    pub valid: bool,
    /// Raw metrics.
    pub metrics: Metrics,
    /// Score (lower is better; +∞ when invalid).
    pub score: f64,
    /// The ego's front-bumper arc length at the plan's steps \[m\].
    pub s: Vec<f64>,
    /// The ego's speed at the plan's steps \[m/s\].
    pub v: Vec<f64>,
    /// The ego's acceleration over each plan step \[m/s²\].
    pub a: Vec<f64>,
}

impl Outcome {
    /// The policy's target speed: the ego's speed at the end of its rollout, at most
    /// `desired` (the desired speed on a free lane, about the leader's behind a slower car;
    /// continuous in the scene, unlike a threshold on the leader's distance).
    pub fn target_speed(&self, desired: f64) -> f64 {
        self.v.last().map_or(desired, |&v| v.clamp(0.0, desired))
    }
}

/// A decision: every evaluated policy and the chosen one.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The evaluated policies, in the order keep, left, right.
    pub outcomes: Vec<Outcome>,
    /// Index of the chosen outcome.
    pub chosen: usize,
}

impl Decision {
    /// The chosen outcome.
    pub fn best(&self) -> &Outcome {
        &self.outcomes[self.chosen]
    }
}

/// What a decision is made from.
#[derive(Debug, Clone, Copy)]
pub struct DecisionInput<'a> {
    /// The road.
    pub road: &'a Road,
    /// The reference line the progress is measured along.
    pub line: &'a dyn ReferenceLine,
    /// Ego CG state.
    pub ego: &'a State,
    /// The ego's acceleration before this cycle \[m/s²\].
    pub a_prev: f64,
    /// The predictions (first poses and speeds are used).
    pub obstacles: &'a [ObstaclePrediction],
    /// Step of the predictions \[s\].
    pub pred_dt: f64,
    /// Desired speed \[m/s\].
    pub desired_speed: f64,
    /// The route's lane, if any.
    pub route_lane: Option<usize>,
    /// The previous decision's lane (for the optional hysteresis).
    pub previous_lane: Option<usize>,
    /// Step of the plan the profiles are sampled at \[s\].
    pub plan_dt: f64,
}

/// A body in a rollout (rectangle centre, along the road).
#[derive(Debug, Clone, Copy)]
struct Body {
    s: f64,
    d: f64,
    v: f64,
    length: f64,
    width: f64,
    desired: f64,
}

impl Body {
    fn in_lane(&self, l: Lane) -> bool {
        in_lane(self.d - 0.5 * self.width, self.d + 0.5 * self.width, l)
    }
}

/// Nearest body ahead of `bodies[i]` in any of `lanes` (gap, speed).
fn leader_of(bodies: &[Body], i: usize, lanes: &[Lane]) -> Option<(f64, f64)> {
    let me = bodies[i];
    let mut best: Option<(f64, f64)> = None;
    for (j, b) in bodies.iter().enumerate() {
        if j == i || b.s <= me.s || !lanes.iter().any(|&l| b.in_lane(l)) {
            continue;
        }
        let gap = (b.s - 0.5 * b.length) - (me.s + 0.5 * me.length);
        if best.is_none_or(|x| gap < x.0) {
            best = Some((gap, b.v));
        }
    }
    best
}

/// Evaluates every policy and chooses one.
pub fn decide(p: &VehicleParams, input: &DecisionInput<'_>, m: &MpdmSettings) -> Decision {
    let road = input.road;
    let (sn, cs) = input.ego[vehicle::THETA].sin_cos();
    let off = ego_centre_offset(p);
    let (vx, vy) = (input.ego[vehicle::VX], input.ego[vehicle::VY]);
    let pos = [
        input.ego[vehicle::X] + off * cs,
        input.ego[vehicle::Y] + off * sn,
    ];
    let vel = [vx * cs - vy * sn, vx * sn + vy * cs];
    let f = input.line.to_frenet(pos, vel, [0.0, 0.0]);
    let current = road.nearest_lane(f.d[0]);
    let mut policies = vec![(Policy::KeepLane, current)];
    if current + 1 < road.lanes.len() {
        policies.push((Policy::ChangeLeft, current + 1));
    }
    if current > 0 {
        policies.push((Policy::ChangeRight, current - 1));
    }
    let others: Vec<Body> = input
        .obstacles
        .iter()
        .map(|o| {
            let a = o.poses[0];
            let fa = input.line.to_frenet([a[0], a[1]], [0.0, 0.0], [0.0, 0.0]);
            let v = match o.poses.get(1) {
                Some(b) => {
                    let fb = input.line.to_frenet([b[0], b[1]], [0.0, 0.0], [0.0, 0.0]);
                    ((fb.s[0] - fa.s[0]) / input.pred_dt).max(0.0)
                }
                None => 0.0,
            };
            Body {
                s: fa.s[0],
                d: fa.d[0],
                v,
                length: o.length,
                width: o.width,
                desired: v,
            }
        })
        .collect();
    let ego = Body {
        s: f.s[0],
        d: f.d[0],
        v: f.s[1].max(0.0),
        length: p.length,
        width: p.width,
        desired: input.desired_speed.min(p.vx_max),
    };
    let mut outcomes: Vec<Outcome> = policies
        .iter()
        .map(|&(policy, lane)| rollout(p, input, m, ego, f.d[1], &others, policy, lane))
        .collect();
    score(&mut outcomes, m, input.previous_lane);
    // Lowest score; ties keep the earlier policy (keep, left, right).
    let chosen = outcomes
        .iter()
        .enumerate()
        .filter(|(_, o)| o.valid)
        .min_by(|a, b| a.1.score.total_cmp(&b.1.score).then(a.0.cmp(&b.0)))
        .map_or(0, |(i, _)| i);
    Decision { outcomes, chosen }
}

/// Forward-simulates the ego under `policy` with the other cars.
#[allow(clippy::too_many_arguments)]
fn rollout(
    p: &VehicleParams,
    input: &DecisionInput<'_>,
    m: &MpdmSettings,
    ego: Body,
    d_rate: f64,
    others: &[Body],
    policy: Policy,
    lane: usize,
) -> Outcome {
    let road = input.road;
    let target = road.lanes[lane];
    let dy = target.center - ego.d;
    let t_lat = (m.lane_change_s * dy.abs() / target.width).max(m.min_lateral_s);
    let lat =
        super::polynomial::Poly::quintic([ego.d, d_rate, 0.0], [target.center, 0.0, 0.0], t_lat);
    let steps = (m.horizon_s / m.step_s).round() as usize;
    let h = m.step_s;
    let sample_every = (input.plan_dt / h).round().max(1.0) as usize;
    let mut bodies: Vec<Body> = Vec::with_capacity(others.len() + 1);
    bodies.push(ego);
    bodies.extend_from_slice(others);
    let s0 = ego.s;
    let mut metrics = Metrics {
        lane_change: if policy == Policy::KeepLane { 0.0 } else { 1.0 },
        ..Metrics::default()
    };
    let mut a_prev = input.a_prev;
    let mut heading_prev = d_rate.atan2(ego.v.max(0.1));
    let mut valid = true;
    let (mut s_prof, mut v_prof, mut a_prof) = (vec![ego.s + 0.5 * p.length], vec![ego.v], vec![]);
    let mut acc = vec![0.0; bodies.len()];
    for step in 0..steps {
        let t = step as f64 * h;
        // Accelerations from the current state.
        for i in 0..bodies.len() {
            let b = bodies[i];
            let mut lanes: Vec<Lane> = road
                .lanes
                .iter()
                .copied()
                .filter(|&l| b.in_lane(l))
                .collect();
            if i == 0 {
                if !lanes.contains(&target) {
                    lanes.push(target);
                }
                let a = m
                    .ego_idm
                    .accel(b.v, b.desired, leader_of(&bodies, 0, &lanes));
                acc[0] = a.clamp(-p.a_brake_max, p.a_max);
            } else {
                let own = road.lanes[road.nearest_lane(b.d)];
                if !lanes.contains(&own) {
                    lanes.push(own);
                }
                let a = m
                    .traffic_idm
                    .accel(b.v, b.desired, leader_of(&bodies, i, &lanes));
                acc[i] = a.max(-m.traffic_max_decel);
            }
        }
        // Integrate (constant acceleration over the step, no reversing).
        for (b, &a) in bodies.iter_mut().zip(&acc) {
            advance(&mut b.s, &mut b.v, a, h);
        }
        let t1 = t + h;
        let [d1, dd1, _] = lat.eval(t1);
        bodies[0].d = d1;
        // Metrics of the ego.
        let e = bodies[0];
        let a = acc[0];
        metrics.accel = metrics.accel.max(a.abs());
        metrics.jerk = metrics.jerk.max(((a - a_prev) / h).abs());
        a_prev = a;
        let heading = dd1.atan2(e.v.max(0.1));
        metrics.yaw_rate = metrics.yaw_rate.max(((heading - heading_prev) / h).abs());
        heading_prev = heading;
        let ego_rect = Rect {
            cx: e.s,
            cy: e.d,
            heading,
            length: e.length,
            width: e.width,
        };
        let ego_lanes: Vec<Lane> = road
            .lanes
            .iter()
            .copied()
            .filter(|&l| e.in_lane(l))
            .collect();
        for b in &bodies[1..] {
            let r = Rect {
                cx: b.s,
                cy: b.d,
                heading: 0.0,
                length: b.length,
                width: b.width,
            };
            if ego_rect.overlaps(&r) {
                valid = false;
            }
            if !ego_lanes.iter().any(|&l| b.in_lane(l)) {
                continue;
            }
            let (gap, closing) = if b.s > e.s {
                ((b.s - 0.5 * b.length) - (e.s + 0.5 * e.length), e.v - b.v)
            } else {
                ((e.s - 0.5 * e.length) - (b.s + 0.5 * b.length), b.v - e.v)
            };
            let gap = gap.max(0.0);
            let mut pen = 0.0;
            if closing > 0.0 {
                pen += (1.0 - gap / closing / m.ttc_ref_s).max(0.0);
            }
            let gap_ref = (m.gap_ref_s * e.v).max(m.ego_idm.min_gap_m);
            pen += (1.0 - gap / gap_ref).max(0.0);
            metrics.safety = metrics.safety.max(pen);
        }
        if (step + 1) % sample_every == 0 {
            s_prof.push(e.s + 0.5 * p.length);
            v_prof.push(e.v);
            a_prof.push(0.0);
        }
    }
    // Mean acceleration per plan step from the sampled speeds.
    for k in 0..a_prof.len() {
        a_prof[k] = (v_prof[k + 1] - v_prof[k]) / input.plan_dt;
    }
    metrics.progress = -(bodies[0].s - s0);
    let final_lane = road.nearest_lane(bodies[0].d);
    metrics.route = input
        .route_lane
        .map_or(0.0, |r| (r as f64 - final_lane as f64).abs());
    Outcome {
        policy,
        lane,
        valid,
        metrics,
        score: f64::INFINITY,
        s: s_prof,
        v: v_prof,
        a: a_prof,
    }
}

/// Scores the valid outcomes: the weighted sum of their (normalised) metrics.
fn score(outcomes: &mut [Outcome], m: &MpdmSettings, previous_lane: Option<usize>) {
    let w = &m.weights;
    let weights = [
        w.progress,
        w.accel,
        w.jerk,
        w.yaw_rate,
        w.safety,
        w.lane_change,
        w.route,
    ];
    let valid: Vec<[f64; 7]> = outcomes
        .iter()
        .filter(|o| o.valid)
        .map(|o| o.metrics.values())
        .collect();
    let mut lo = [f64::INFINITY; 7];
    let mut hi = [f64::NEG_INFINITY; 7];
    for v in &valid {
        for q in 0..7 {
            lo[q] = lo[q].min(v[q]);
            hi[q] = hi[q].max(v[q]);
        }
    }
    for o in outcomes.iter_mut().filter(|o| o.valid) {
        let v = o.metrics.values();
        let mut s = 0.0;
        for q in 0..7 {
            let x = if m.normalise {
                let range = hi[q] - lo[q];
                if range > 1e-9 {
                    (v[q] - lo[q]) / range
                } else {
                    0.0
                }
            } else {
                v[q]
            };
            s += weights[q] * x;
        }
        if previous_lane.is_some_and(|l| l != o.lane) {
            s += m.switch_penalty;
        }
        o.score = s;
    }
}
