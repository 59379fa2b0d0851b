//! The paper's baseline (SPEC §6, paper Sec. V-C): the Frenet-frame trajectory generator of
//! Werling et al. ([`werling`]) under the multipolicy decision-making behaviour layer of
//! Galceran et al. ([`mpdm`]), behind the same call and output types as the IA planner, so
//! that the simulator and the tests can run either.
//!
//! ```text
//! Scene ──► MPDM: roll out keep / left / right with IDM traffic, score, choose ──► lane
//!       ──► Werling: lateral quintics to the lane × longitudinal quartics (velocity keeping)
//!           and quintics (following the lane's leader), ranked by cost
//!       ──► checks in order of cost (speed, acceleration, curvature, collisions, road):
//!           the first valid candidate ──► Plan { states, inputs, target lane, status, … }
//!                                  └─ none valid: previous plan if still collision-free,
//!                                     else the emergency stop (as the IA planner)
//! ```
//!
//! # What the papers say and what we chose
//!
//! * Werling et al. plan `d(t)` and `s(t)` of one reference point in the road's Frenet frame
//!   ([`frenet`]; the road is straight along +x here, `s = x`, `d = y`, read through
//!   [`frenet::ReferenceLine`]). We plan the CG. The start state is the measured one (the
//!   paper starts from the previous trajectory while the car tracks it, "low-level
//!   stabilisation"; the IA planner starts from the measurement too, so both answer the same
//!   question each cycle). The start acceleration is the previous command clamped to the
//!   vehicle's limits, the lateral one the model's lateral acceleration.
//! * Costs and sampling are the paper's (see [`werling`] for the formulas); the numbers are
//!   listed, with their sources, in [`werling::WerlingSettings`].
//! * MPDM's policies, forward model, metrics and normalised score are described in
//!   [`mpdm`]; weights in [`mpdm::MpdmWeights`]. The chosen policy hands its lane and its
//!   target speed ([`mpdm::Outcome::target_speed`]: the ego's speed at the end of the
//!   policy's rollout) to Werling's velocity keeping; the following mode follows the
//!   nearest car ahead in that lane (whenever there is one).
//! * Cars behind the ego in its lane are checked as the IA planner checks them
//!   ([`BaselineSettings::followers_yield`], SPEC §7: traffic follows whatever leads it):
//!   predicted no faster than the candidate. This is a property of the traffic both planners
//!   are given, not an improvement of the baseline.
//! * Output: the trajectory resampled at the plan's steps (`n = 20`, `Δt = 0.5` s) as full
//!   vehicle states of a kinematic car: position and heading from the path, `δ = atan(L·κ)`,
//!   `vx` the path speed, `vy = 0`, `r = vx·κ`; state 0 is the measured state. Inputs:
//!   `γ_k = (δ_{k+1} − δ_k)/Δt` and `a_k = (v_{k+1} − v_k)/Δt` (the mean acceleration of the
//!   step, so that the speeds integrate exactly).
//!
//! # Statuses
//!
//! [`PlanStatus::Optimal`] when a candidate passed the checks and [`check_plan`] confirms it;
//! otherwise [`PlanStatus::Fallback`] with the reason [`FallbackReason::Unsafe`] carrying the
//! check of the cheapest candidate (no candidate passed; the cheapest may have failed a
//! kinematic limit or the safety margin and still pass the rectangle check), or the IA
//! planner's early reasons (already in collision, slower than `vx_min`). MPDM's choice is
//! not revisited when Werling finds nothing in its lane. [`Plan::solver`] is always `None`;
//! [`Plan::lanes`] has one entry per evaluated policy (its rollout's front-bumper stations,
//! speeds and accelerations, its MPDM score, and whether the rollout was collision-free).
//!
//! Timings: `heuristic_ms` is MPDM, `formulation_ms` the generation of the candidate sets,
//! `solve_ms` ranking and checking, `check_ms` the final check and any fallback.

pub mod frenet;
pub mod mpdm;
pub mod polynomial;
pub mod werling;

use std::time::Instant;

use crate::geometry::{ego_centre_offset, Rect};
use crate::heuristic::{XtParams, XtProfile};
use crate::planner::route::RouteCycle;
use crate::planner::{
    check_fields, check_plan, choose_fallback, early_exit, followers_of, gap_speed, invalid, ms,
    shorter_gaps, urgency, validate_scene, Allowed, EgoStation, FallbackKind, FallbackReason,
    FallbackSettings, GapKey, GapSearch, LaneChoiceSettings, LaneOption, MotionPlanner, Plan,
    PlanCheck, PlanError, PlanStatus, Scene, Timings,
};
use crate::predict::interaction::{with_followers, yield_to_leader};
use crate::predict::ObstaclePrediction;
use crate::scene::idm::in_lane;
use crate::scene::RoadEdges;
use crate::vehicle::{self, Input, State, VehicleParams};

use frenet::{CartesianPoint, ReferenceLine, StraightLine};
use mpdm::{Decision, DecisionInput, MpdmSettings};
use werling::{LeaderTrack, WerlingSettings};

/// Everything the baseline can be tuned with.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineSettings {
    /// Number of plan steps n. Default 20 (as the IA planner).
    pub n: usize,
    /// Plan step Δt \[s\]. Default 0.5 (as the IA planner).
    pub dt: f64,
    /// The trajectory generator.
    pub werling: WerlingSettings,
    /// The behaviour layer.
    pub mpdm: MpdmSettings,
    /// The emergency stop and the reuse of the previous plan (the IA planner's defaults).
    pub fallback: FallbackSettings,
    /// Cars behind the ego in its lane are checked no faster than the candidate (the IA
    /// planner's treatment, SPEC §7). Default true.
    pub followers_yield: bool,
    /// The steps of [`PlanCheck::near_limit_ratio`] \[s\]. Default 2 (as the IA planner). The
    /// baseline reports the slip and rollover ratios but does not act on them: Werling et al.
    /// check curvature and acceleration only.
    pub near_horizon_s: f64,
    /// On a route with a station (a [`RouteCycle`] given to
    /// [`MotionPlanner::plan_on_route`]), MPDM's route weight grows from
    /// [`mpdm::MpdmWeights::route`] to this with the urgency of the next lane change (the IA
    /// planner's urgency, [`LaneChoiceSettings::merge_relax_from_m`] to
    /// [`LaneChoiceSettings::merge_relax_full_m`]), as the IA planner's route cost grows.
    /// Default 10: above the sum of every other normalised weight (2.6), so that a valid
    /// (collision-free) rollout into the route's lane wins once the road runs out.
    pub route_weight_urgent: f64,
}

impl Default for BaselineSettings {
    fn default() -> Self {
        Self {
            n: 20,
            dt: 0.5,
            werling: WerlingSettings::default(),
            mpdm: MpdmSettings::default(),
            fallback: FallbackSettings::default(),
            followers_yield: true,
            near_horizon_s: 2.0,
            route_weight_urgent: 10.0,
        }
    }
}

impl BaselineSettings {
    /// Checks every field for `params`; the error names the first bad one.
    pub fn validate(&self, params: &VehicleParams) -> Result<(), PlanError> {
        if self.n == 0 {
            return Err(invalid("n", 0.0, "must be at least 1"));
        }
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return Err(invalid("dt", self.dt, "must be positive and finite"));
        }
        let horizon = self.n as f64 * self.dt;
        self.werling.validate(horizon)?;
        self.mpdm.validate()?;
        self.fallback.validate(params)?;
        check_fields(
            "",
            Allowed::Positive,
            &[("near_horizon_s", self.near_horizon_s)],
        )?;
        check_fields(
            "",
            Allowed::NonNegative,
            &[("route_weight_urgent", self.route_weight_urgent)],
        )?;
        Ok(())
    }
}

/// The previous cycle.
#[derive(Debug, Clone)]
struct Memory {
    t: f64,
    states: Vec<State>,
    inputs: Vec<Input>,
    lane: usize,
}

/// Werling et al. + MPDM: call [`BaselinePlanner::plan`] once per cycle.
#[derive(Debug)]
pub struct BaselinePlanner {
    params: VehicleParams,
    settings: BaselineSettings,
    memory: Option<Memory>,
    decision: Option<Decision>,
    checked: usize,
    chosen: Option<Choice>,
    /// The route's next lane change, for the call under way ([`Self::plan_on_route`]).
    route: Option<RouteCycle>,
    /// The gap that gap seeking lines the ego up with, kept between cycles.
    gap: Option<GapKey>,
}

/// The candidate a cycle returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// Its longitudinal mode.
    pub mode: werling::LonMode,
    /// Duration of its lateral movement \[s\].
    pub t_lat: f64,
    /// Duration of its longitudinal movement \[s\].
    pub t_lon: f64,
    /// Its lateral end offset \[m\].
    pub d_end: f64,
    /// Its end speed \[m/s\].
    pub v_end: f64,
    /// Its combined cost.
    pub cost: f64,
    /// The target speed handed to velocity keeping \[m/s\].
    pub v_target: f64,
}

/// A candidate's trajectory at the check times.
struct Candidate {
    points: Vec<CartesianPoint>,
}

/// What the behaviour stage decided: the target lane, every policy's lane option, the chosen
/// rollout's speeds (the fallback's `v_pre`) and the speed the candidates aim for.
struct Behaviour {
    target_lane: usize,
    lanes: Vec<LaneOption>,
    mpdm_v: Vec<f64>,
    v_target: f64,
}

/// The candidate sets of one cycle: the movements, their samples at the check times, the
/// ranked combinations `(cost, lateral, longitudinal)`, which obstacles follow the ego, the
/// others' poses at the check times, and the speed aimed for.
struct Candidates {
    lat: Vec<werling::Movement>,
    lon: Vec<werling::Movement>,
    lat_samples: Vec<Vec<[f64; 3]>>,
    lon_samples: Vec<Vec<[f64; 3]>>,
    ranked: Vec<(f64, u32, u32)>,
    followers: Vec<bool>,
    fixed: Vec<Vec<[f64; 3]>>,
    times: Vec<f64>,
    v_target: f64,
}

impl MotionPlanner for BaselinePlanner {
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        BaselinePlanner::plan(self, sc)
    }

    fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<RouteCycle>,
    ) -> Result<Plan, PlanError> {
        BaselinePlanner::plan_on_route(self, sc, route)
    }
}

impl BaselinePlanner {
    /// A baseline planner for the vehicle `params`. Settings are validated here.
    pub fn new(params: VehicleParams, settings: BaselineSettings) -> Result<Self, PlanError> {
        params.validate()?;
        settings.validate(&params)?;
        Ok(Self {
            params,
            settings,
            memory: None,
            decision: None,
            checked: 0,
            chosen: None,
            route: None,
            gap: None,
        })
    }

    /// The vehicle parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The settings.
    pub fn settings(&self) -> &BaselineSettings {
        &self.settings
    }

    /// The last cycle's MPDM decision (every policy's rollout and score).
    pub fn last_decision(&self) -> Option<&Decision> {
        self.decision.as_ref()
    }

    /// How many candidates the last cycle checked before it found a valid one (or all).
    pub fn last_checked(&self) -> usize {
        self.checked
    }

    /// The candidate the last cycle returned (`None` after a fallback).
    pub fn last_choice(&self) -> Option<Choice> {
        self.chosen
    }

    /// Drops everything kept between cycles (a new episode).
    pub fn reset(&mut self) {
        self.memory = None;
        self.decision = None;
        self.checked = 0;
        self.chosen = None;
        self.gap = None;
    }

    /// [`Self::plan`] on a route: `route` is what the route needs of the next lane change
    /// towards the scene's `route_lane`. With it, the IA planner's route handling
    /// (`planner/lane.rs`, "Routes") in MPDM's terms: while the ego is not in the route's
    /// lane, the desired speed MPDM's policies drive at lines the ego up with a gap in the
    /// next lane towards it (the IA planner's gap seeking, judged with its shortest gaps), and
    /// the route's weight grows with the urgency of the change
    /// ([`BaselineSettings::route_weight_urgent`]). Every check stays: MPDM's rollouts with
    /// reacting traffic, Werling's kinematic and collision checks, the final check. Without
    /// it (or for another lane than the scene's) this is [`Self::plan`].
    pub fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<RouteCycle>,
    ) -> Result<Plan, PlanError> {
        self.route = route.filter(|r| sc.route_lane == Some(r.lane));
        let plan = self.plan(sc);
        self.route = None;
        plan
    }

    /// Plans one cycle. Returns an error only for invalid input; otherwise always a plan
    /// with finite values, whose status says whether it is a checked Werling trajectory.
    ///
    /// The stages: the early exits (the IA planner's), the behaviour ([`Self::decide`]: MPDM),
    /// the candidate sets ([`Self::candidates`]), the checks in order of cost
    /// ([`Self::select`]) and the plan with its final check or the fallback
    /// ([`Self::finish`]).
    pub fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        let start = Instant::now();
        validate_scene(&self.params, self.settings.n, sc)?;
        if self.memory.as_ref().is_some_and(|m| sc.t <= m.t) {
            self.reset();
        }
        let current = sc.road.nearest_lane(sc.ego[vehicle::Y]);
        let mut timings = Timings::default();
        self.checked = 0;
        self.chosen = None;

        if let Some(reason) = early_exit(&self.params, sc) {
            self.decision = None;
            let lane = self.memory.as_ref().map_or(current, |m| m.lane);
            let plan = self.fallback(sc, reason, lane, Vec::new(), Vec::new(), start, timings);
            return Ok(self.remember(plan));
        }
        let line = StraightLine::along_x();

        let t0 = Instant::now();
        let behaviour = self.decide(sc, &line);
        timings.heuristic_ms = ms(t0);

        let t1 = Instant::now();
        let cands = self.candidates(sc, &line, current, &behaviour);
        timings.formulation_ms = ms(t1);

        let t2 = Instant::now();
        let mut points = Vec::with_capacity(cands.times.len());
        let chosen = self.select(sc, &line, &cands, &mut points);
        timings.solve_ms = ms(t2);

        Ok(self.finish(sc, &line, behaviour, &cands, chosen, points, timings, start))
    }

    /// The behaviour: MPDM's decision among keep lane / change left / change right, kept for
    /// [`Self::last_decision`].
    fn decide(&mut self, sc: &Scene<'_>, line: &StraightLine) -> Behaviour {
        let p = self.params;
        let dt = self.settings.dt;
        let (desired, mpdm_settings) = self.route_handling(sc);
        let mpdm_settings = mpdm_settings.as_ref().unwrap_or(&self.settings.mpdm);
        let decision = mpdm::decide(
            &p,
            &DecisionInput {
                road: sc.road,
                line,
                ego: &sc.ego,
                a_prev: sc.a_prev,
                obstacles: sc.obstacles,
                pred_dt: dt,
                desired_speed: desired,
                route_lane: sc.route_lane,
                previous_lane: self.memory.as_ref().map(|m| m.lane),
                plan_dt: dt,
            },
            mpdm_settings,
        );
        let behaviour = Behaviour {
            target_lane: decision.best().lane,
            lanes: decision.outcomes.iter().map(lane_option).collect(),
            mpdm_v: decision.best().v.clone(),
            v_target: decision.best().target_speed(desired.min(p.vx_max)),
        };
        self.decision = Some(decision);
        behaviour
    }

    /// The route handling of a cycle ([`Self::plan_on_route`]): the desired speed MPDM is
    /// given (the scene's, or lower to line up with a gap in the next lane towards the
    /// route's) and, with a route, MPDM's settings with the route's weight raised by the
    /// urgency. `(scene's desired speed, None)` without a route.
    fn route_handling(&mut self, sc: &Scene<'_>) -> (f64, Option<MpdmSettings>) {
        let Some(r) = self.route else {
            self.gap = None;
            return (sc.desired_speed, None);
        };
        let p = self.params;
        let lanes = LaneChoiceSettings::default();
        let mut m = self.settings.mpdm.clone();
        let u = urgency(r.room_m, &lanes);
        let w = &mut m.weights;
        w.route += u * (self.settings.route_weight_urgent - w.route).max(0.0);
        let current = sc.road.nearest_lane(sc.ego[vehicle::Y]);
        if r.lane == current {
            self.gap = None;
            return (sc.desired_speed, Some(m));
        }
        let next = if r.lane > current {
            current + 1
        } else {
            current - 1
        };
        let (sn, cs) = sc.ego[vehicle::THETA].sin_cos();
        let off = ego_centre_offset(&p);
        let ego = EgoStation {
            s0: sc.ego[vehicle::X] + (off + 0.5 * p.length) * cs,
            v0: sc.ego[vehicle::VX],
            a0: sc.a_prev.clamp(p.a_min, p.a_max),
            y: sc.ego[vehicle::Y] + off * sn,
        };
        let desired = sc.desired_speed.min(p.vx_max);
        // The highest speed the ego's own lane allows: its leader's (within the plan's
        // reach at the desired speed), at least the ego's own.
        let own = sc.road.lanes[current];
        let reach = desired * self.settings.n as f64 * self.settings.dt;
        let dt = self.settings.dt;
        let v_cap = sc
            .obstacles
            .iter()
            .filter(|o| {
                let [x, y, _] = o.poses[0];
                (y - own.center).abs() < 0.5 * own.width && x > ego.s0 && x - ego.s0 < reach
            })
            .min_by(|a, b| a.poses[0][0].total_cmp(&b.poses[0][0]))
            .and_then(|o| o.poses.get(1).map(|q| (q[0] - o.poses[0][0]) / dt))
            .map_or(desired, |v| v.max(ego.v0).min(desired));
        let xt = shorter_gaps(&XtParams::default(), 1.0, &lanes);
        let gs = GapSearch {
            obstacles: sc.obstacles,
            dt,
            xt: &xt,
            settings: &lanes,
            room_m: r.room_m,
            v_cap,
        };
        let v = gap_speed(
            sc.road.lanes[next],
            ego,
            p.length,
            desired,
            &gs,
            &mut self.gap,
        );
        (
            v.map_or(sc.desired_speed, |v| sc.desired_speed.min(v)),
            Some(m),
        )
    }

    /// The candidate sets: Werling's lateral and longitudinal movements from the ego's Frenet
    /// state towards the behaviour's lane and speed (behind its leader), sampled at the check
    /// times, and their combinations ranked by cost.
    fn candidates(
        &self,
        sc: &Scene<'_>,
        line: &StraightLine,
        current: usize,
        behaviour: &Behaviour,
    ) -> Candidates {
        let p = self.params;
        let (n, dt) = (self.settings.n, self.settings.dt);
        let w = &self.settings.werling;
        let (sn, cs) = sc.ego[vehicle::THETA].sin_cos();
        let (vx, vy) = (sc.ego[vehicle::VX], sc.ego[vehicle::VY]);
        let a_long = sc.a_prev.clamp(p.a_min, p.a_max);
        let a_lat = if vx >= p.vx_min {
            vehicle::lateral_accel(&p, &sc.ego)
        } else {
            0.0
        };
        let f0 = line.to_frenet(
            [sc.ego[vehicle::X], sc.ego[vehicle::Y]],
            [vx * cs - vy * sn, vx * sn + vy * cs],
            [a_long * cs - a_lat * sn, a_long * sn + a_lat * cs],
        );
        let mut s_start = f0.s;
        s_start[1] = s_start[1].max(0.0);
        s_start[2] = s_start[2].clamp(p.a_min, p.a_max);
        let front = ego_centre_offset(&p) + 0.5 * p.length;
        let ego_front = f0.s[0] + front;
        let target_lane = behaviour.target_lane;
        let v_target = behaviour.v_target;
        let leader = leader_track(sc, line, target_lane, ego_front, n, dt);
        let lat = werling::lateral_set(f0.d, sc.road.lanes[target_lane].center, w);
        let lon_all =
            werling::longitudinal_set(s_start, v_target, p.vx_max, leader.as_ref(), front, w);
        let sub = w.check_substeps;
        let h = dt / sub as f64;
        let times: Vec<f64> = (0..=n * sub).map(|j| j as f64 * h).collect();
        // ṡ outside [0, v_max] fails any combination (the speed is at least ṡ on a straight
        // line): such longitudinal movements are dropped before combining.
        let mut lon = Vec::with_capacity(lon_all.len());
        let mut lon_samples = Vec::with_capacity(lon_all.len());
        for m in lon_all {
            let smp = werling::sample(&m, &times);
            if smp[1..]
                .iter()
                .all(|x| x[1] >= -1e-9 && x[1] <= p.vx_max + 1e-9)
            {
                lon.push(m);
                lon_samples.push(smp);
            }
        }
        let lat_samples: Vec<Vec<[f64; 3]>> =
            lat.iter().map(|m| werling::sample(m, &times)).collect();
        let ranked = werling::ranked_pairs(&lat, &lon, w);
        let followers = followers_of(&self.params, sc, current, self.settings.followers_yield);
        let fixed: Vec<Vec<[f64; 3]>> = sc
            .obstacles
            .iter()
            .map(|o| interpolate_poses(&o.poses, sub))
            .collect();
        Candidates {
            lat,
            lon,
            lat_samples,
            lon_samples,
            ranked,
            followers,
            fixed,
            times,
            v_target,
        }
    }

    /// The checks in order of cost: the first combination within the kinematic limits and
    /// collision-free is chosen (kept for [`Self::last_choice`]); `points` is the scratch the
    /// combinations are built in.
    fn select(
        &mut self,
        sc: &Scene<'_>,
        line: &StraightLine,
        c: &Candidates,
        points: &mut Vec<CartesianPoint>,
    ) -> Option<(u32, u32)> {
        let p = self.params;
        let road_edges = sc.road.edges();
        let kappa_max = p.delta_max.tan() / p.wheelbase();
        for &(cost, i, j) in &c.ranked {
            self.checked += 1;
            werling::combine(
                line,
                &c.lat_samples[i as usize],
                &c.lon_samples[j as usize],
                points,
            );
            if !kinematics_ok(&p, points, kappa_max) {
                continue;
            }
            if self.collision_free(points, sc.obstacles, &c.followers, &c.fixed, road_edges) {
                let (a, b) = (&c.lat[i as usize], &c.lon[j as usize]);
                self.chosen = Some(Choice {
                    mode: b.mode,
                    t_lat: a.poly.duration,
                    t_lon: b.poly.duration,
                    d_end: a.poly.end()[0],
                    v_end: b.poly.end()[1],
                    cost,
                    v_target: c.v_target,
                });
                return Some((i, j));
            }
        }
        None
    }

    /// The plan and its final check: the chosen combination (or, for the fallback's reason,
    /// the cheapest) as vehicle states, checked against the predictions; a chosen
    /// combination that passes is the plan, anything else the fallback.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        sc: &Scene<'_>,
        line: &StraightLine,
        behaviour: Behaviour,
        c: &Candidates,
        chosen: Option<(u32, u32)>,
        mut points: Vec<CartesianPoint>,
        mut timings: Timings,
        start: Instant,
    ) -> Plan {
        let p = self.params;
        let (n, dt) = (self.settings.n, self.settings.dt);
        let sub = self.settings.werling.check_substeps;
        let road_edges = sc.road.edges();
        let Behaviour {
            target_lane,
            lanes,
            mpdm_v,
            ..
        } = behaviour;
        let t3 = Instant::now();
        let near = ((self.settings.near_horizon_s / dt).round() as usize).max(1);
        let pick = chosen.or_else(|| c.ranked.first().map(|&(_, i, j)| (i, j)));
        let built = pick.map(|(i, j)| {
            werling::combine(
                line,
                &c.lat_samples[i as usize],
                &c.lon_samples[j as usize],
                &mut points,
            );
            let cand = Candidate {
                points: points.clone(),
            };
            let (states, inputs) = self.to_vehicle(&sc.ego, &cand);
            let v_pre: Vec<f64> = (0..=n)
                .map(|k| c.lon_samples[j as usize][k * sub][1])
                .collect();
            let speeds: Vec<f64> = states.iter().map(|x| x[vehicle::VX]).collect();
            let preds = with_followers(sc.obstacles, &c.followers, &speeds, dt);
            let check = check_plan(&p, &states, &inputs, &preds, road_edges, near);
            (states, inputs, v_pre, preds, check)
        });
        match (chosen, built) {
            (Some(_), Some((states, inputs, v_pre, predictions, check)))
                if check.collision_free() =>
            {
                timings.check_ms = ms(t3);
                timings.total_ms = ms(start);
                let plan = Plan {
                    t: sc.t,
                    dt,
                    states,
                    inputs,
                    accel: vehicle::AccelProfile::Held,
                    target_lane,
                    v_pre,
                    lanes,
                    status: PlanStatus::Optimal,
                    fallback: None,
                    solver: None,
                    check,
                    predictions,
                    timings,
                    deadline: None,
                };
                self.remember(plan)
            }
            (_, built) => {
                self.chosen = None;
                let check = built.map_or(
                    PlanCheck {
                        finite: false,
                        min_gap: f64::NEG_INFINITY,
                        road_margin: f64::NEG_INFINITY,
                        slip_ratio: f64::INFINITY,
                        rollover_ratio: f64::INFINITY,
                        near_limit_ratio: f64::INFINITY,
                    },
                    |b| b.4,
                );
                let mut plan = self.fallback(
                    sc,
                    FallbackReason::Unsafe(check),
                    target_lane,
                    mpdm_v,
                    lanes,
                    start,
                    timings,
                );
                plan.timings.check_ms = ms(t3);
                self.remember(plan)
            }
        }
    }

    /// Vehicle states and inputs of a candidate at the plan's steps (state 0 the measured).
    fn to_vehicle(&self, ego: &State, c: &Candidate) -> (Vec<State>, Vec<Input>) {
        let (n, dt) = (self.settings.n, self.settings.dt);
        let sub = self.settings.werling.check_substeps;
        let l = self.params.wheelbase();
        let mut states = Vec::with_capacity(n + 1);
        states.push(*ego);
        for k in 1..=n {
            let q = &c.points[k * sub];
            let mut x = [0.0; vehicle::NX];
            x[vehicle::X] = q.x;
            x[vehicle::Y] = q.y;
            x[vehicle::THETA] = q.theta;
            x[vehicle::DELTA] = (l * q.kappa).atan();
            x[vehicle::VX] = q.v;
            x[vehicle::VY] = 0.0;
            x[vehicle::R] = q.v * q.kappa;
            states.push(x);
        }
        let inputs = (0..n)
            .map(|k| {
                let (a, b) = (&states[k], &states[k + 1]);
                [
                    (b[vehicle::DELTA] - a[vehicle::DELTA]) / dt,
                    (b[vehicle::VX] - a[vehicle::VX]) / dt,
                ]
            })
            .collect();
        (states, inputs)
    }

    /// No overlap of the ego's enlarged rectangle with any obstacle at the check times, and
    /// the ego's rectangle on the road.
    fn collision_free(
        &self,
        points: &[CartesianPoint],
        obstacles: &[ObstaclePrediction],
        followers: &[bool],
        fixed: &[Vec<[f64; 3]>],
        road: RoadEdges,
    ) -> bool {
        let p = &self.params;
        let w = &self.settings.werling;
        let (n, dt, sub) = (self.settings.n, self.settings.dt, w.check_substeps);
        let capped: Vec<Option<Vec<[f64; 3]>>> = obstacles
            .iter()
            .zip(followers)
            .map(|(o, &f)| {
                f.then(|| {
                    let speeds: Vec<f64> = (0..=n).map(|k| points[k * sub].v).collect();
                    let mut o = o.clone();
                    yield_to_leader(&mut o, &speeds, dt);
                    interpolate_poses(&o.poses, sub)
                })
            })
            .collect();
        let off = ego_centre_offset(p);
        for (j, q) in points.iter().enumerate().skip(1) {
            let (sn, cs) = q.theta.sin_cos();
            let body = Rect {
                cx: q.x + off * cs,
                cy: q.y + off * sn,
                heading: q.theta,
                length: p.length,
                width: p.width,
            };
            let (lo, hi) = body.y_extent();
            if lo < road.y_min || hi > road.y_max {
                return false;
            }
            let safe = Rect {
                length: p.length + 2.0 * w.margin_long,
                width: p.width + 2.0 * w.margin_lat,
                ..body
            };
            for (i, o) in obstacles.iter().enumerate() {
                let pose = capped[i].as_ref().unwrap_or(&fixed[i])[j];
                let r = Rect {
                    cx: pose[0],
                    cy: pose[1],
                    heading: pose[2],
                    length: o.length,
                    width: o.width,
                };
                if safe.overlaps(&r) {
                    return false;
                }
            }
        }
        true
    }

    /// The previous plan if it is still collision-free and the ego is where it said, else the
    /// lane-keeping emergency stop (the IA planner's fallback).
    #[allow(clippy::too_many_arguments)]
    fn fallback(
        &self,
        sc: &Scene<'_>,
        reason: FallbackReason,
        target_lane: usize,
        v_pre: Vec<f64>,
        lanes: Vec<LaneOption>,
        start: Instant,
        mut timings: Timings,
    ) -> Plan {
        let dt = self.settings.dt;
        let near = ((self.settings.near_horizon_s / dt).round() as usize).max(1);
        let previous = self
            .memory
            .as_ref()
            .map(|m| (m.t, m.states.as_slice(), m.inputs.as_slice()));
        // The baseline's plans are kinematic: a previous plan is reused on its clearance
        // alone, whatever its slip and rollover ratios.
        let choice = choose_fallback(
            &self.params,
            &self.settings.fallback,
            sc,
            &reason,
            previous,
            target_lane,
            self.settings.followers_yield,
            (self.settings.n, dt, near),
            f64::INFINITY,
        );
        timings.total_ms = ms(start);
        choice.into_plan(sc.t, dt, reason, target_lane, v_pre, lanes, None, timings)
    }

    fn remember(&mut self, plan: Plan) -> Plan {
        // A reused previous plan keeps the plan as it was made (see the IA planner's
        // `remember`): the next reuse resamples that, not its resample.
        let reused = matches!(
            plan.fallback.as_ref().map(|f| f.kind),
            Some(FallbackKind::PreviousPlan)
        );
        match self.memory.as_mut() {
            Some(m) if reused => m.lane = plan.target_lane,
            _ => {
                self.memory = Some(Memory {
                    t: plan.t,
                    states: plan.states.clone(),
                    inputs: plan.inputs.clone(),
                    lane: plan.target_lane,
                })
            }
        }
        plan
    }
}

/// Speed, tangential acceleration and curvature within the vehicle's limits at every check
/// time after the start.
fn kinematics_ok(p: &VehicleParams, points: &[CartesianPoint], kappa_max: f64) -> bool {
    const TOL: f64 = 1e-9;
    points.iter().skip(1).all(|q| {
        q.v >= -TOL
            && q.v <= p.vx_max + TOL
            && q.a >= p.a_min - TOL
            && q.a <= p.a_max + TOL
            && q.kappa.abs() <= kappa_max
    })
}

/// The nearest obstacle ahead of the ego's front bumper whose body overlaps `lane` now, as a
/// rear-bumper track along the line.
fn leader_track(
    sc: &Scene<'_>,
    line: &dyn ReferenceLine,
    lane: usize,
    ego_front: f64,
    n: usize,
    dt: f64,
) -> Option<LeaderTrack> {
    let l = sc.road.lanes[lane];
    let mut best: Option<(f64, &ObstaclePrediction)> = None;
    for o in sc.obstacles {
        let [x, y, th] = o.poses[0];
        let rect = Rect {
            cx: x,
            cy: y,
            heading: th,
            length: o.length,
            width: o.width,
        };
        let (lo, hi) = rect.y_extent();
        let s = line.to_frenet([x, y], [0.0; 2], [0.0; 2]).s[0];
        let rear = s - 0.5 * o.length;
        if in_lane(lo, hi, l) && rear > ego_front && best.is_none_or(|b| rear < b.0) {
            best = Some((rear, o));
        }
    }
    best.map(|(_, o)| LeaderTrack {
        id: o.id,
        s_rear: o
            .poses
            .iter()
            .take(n + 1)
            .map(|q| line.to_frenet([q[0], q[1]], [0.0; 2], [0.0; 2]).s[0] - 0.5 * o.length)
            .collect(),
        dt,
    })
}

/// Poses at `sub` points per step, linear between the prediction's steps.
fn interpolate_poses(poses: &[[f64; 3]], sub: usize) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity((poses.len() - 1) * sub + 1);
    for k in 0..poses.len() - 1 {
        let (a, b) = (poses[k], poses[k + 1]);
        for j in 0..sub {
            let u = j as f64 / sub as f64;
            out.push([
                a[0] + u * (b[0] - a[0]),
                a[1] + u * (b[1] - a[1]),
                a[2] + u * (b[2] - a[2]),
            ]);
        }
    }
    out.push(poses[poses.len() - 1]);
    out
}

/// A policy's rollout as a lane option of the plan.
fn lane_option(o: &mpdm::Outcome) -> LaneOption {
    LaneOption {
        lane: o.lane,
        profile: XtProfile {
            s: o.s.clone(),
            v: o.v.clone(),
            a: o.a.clone(),
            collision_free: o.valid,
            violation: 0.0,
            cost: o.score,
            expansions: 0,
            truncated: false,
            pruned: false,
        },
        score: o.score,
        safe: o.valid,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Road;

    /// A car on a straight lane at constant speed over the plan's steps.
    fn car(id: u64, x: f64, y: f64, v: f64, n: usize, dt: f64) -> ObstaclePrediction {
        ObstaclePrediction {
            id,
            length: 4.8,
            width: 1.9,
            poses: (0..=n).map(|k| [x + v * dt * k as f64, y, 0.0]).collect(),
            cov: vec![[0.0, 0.0, 0.0]; n + 1],
        }
    }

    #[test]
    fn a_reused_previous_plan_is_remembered_as_it_was_made() {
        use crate::planner::{plan_for_tests, FallbackKind};
        let mut planner =
            BaselinePlanner::new(VehicleParams::default(), BaselineSettings::default()).unwrap();
        let at = |y: f64| {
            let mut x = [0.0; vehicle::NX];
            x[vehicle::Y] = y;
            vec![x, x]
        };
        let remembered = |p: &BaselinePlanner| {
            let m = p.memory.as_ref().unwrap();
            (m.t, m.states[1][vehicle::Y])
        };
        planner.remember(plan_for_tests(0.0, at(2.1), None));
        let reused = plan_for_tests(0.1, at(2.5), Some(FallbackKind::PreviousPlan));
        planner.remember(reused);
        assert_eq!(remembered(&planner), (0.0, 2.1));
        planner.remember(plan_for_tests(
            0.2,
            at(2.7),
            Some(FallbackKind::EmergencyStop),
        ));
        assert_eq!(remembered(&planner), (0.2, 2.7));
    }

    #[test]
    fn on_a_route_the_baseline_slows_down_for_a_gap_behind_and_plans_as_before_without_one() {
        let p = VehicleParams::default();
        let s = BaselineSettings::default();
        let (n, dt) = (s.n, s.dt);
        let road = Road::two_lane();
        // The ego in the left lane at 27 m/s, its front at 175 m; the right lane (the route's)
        // at 23 m/s with cars at 53, 98 and 174 m: beside the ego a car.
        let mut ego = [0.0; vehicle::NX];
        ego[vehicle::X] = 175.0 - ego_centre_offset(&p) - 0.5 * p.length;
        ego[vehicle::Y] = 6.0;
        ego[vehicle::VX] = 27.0;
        let cars: Vec<ObstaclePrediction> = [53.0, 98.0, 174.0]
            .iter()
            .enumerate()
            .map(|(i, &x)| car(i as u64 + 1, x, 2.0, 23.0, n, dt))
            .collect();
        let sc = Scene {
            t: 0.0,
            road: &road,
            ego,
            a_prev: 0.0,
            obstacles: &cars,
            desired_speed: 33.0,
            route_lane: Some(0),
        };
        let mut plain = BaselinePlanner::new(p, s.clone()).unwrap();
        let a = plain.plan(&sc).unwrap();
        let mut none = BaselinePlanner::new(p, s.clone()).unwrap();
        let b = none.plan_on_route(&sc, None).unwrap();
        assert_eq!(
            a.states, b.states,
            "without a route cycle: the plan of `plan`"
        );
        assert_eq!(plain.last_choice(), none.last_choice());
        let mut routed = BaselinePlanner::new(p, s.clone()).unwrap();
        let cycle = RouteCycle {
            lane: 0,
            room_m: 600.0,
        };
        let c = routed.plan_on_route(&sc, Some(cycle)).unwrap();
        // Without the route's urgency and gap seeking MPDM keeps the lane at speed; with them
        // it brakes and merges behind the car beside it (the route's weight outweighs
        // progress; the rollouts with reacting traffic, Werling's checks and the final check
        // all pass).
        assert_eq!(a.target_lane, 1, "a car beside the ego: it keeps its lane");
        assert!(plain.last_choice().unwrap().v_target > 27.0);
        assert_eq!((c.target_lane, c.status), (0, PlanStatus::Optimal));
        assert!(routed.gap.is_some(), "a gap is sought");
        assert!(
            routed.last_choice().unwrap().v_target < 23.0,
            "behind the car beside it"
        );
        // A route cycle for another lane than the scene's is not this scene's route.
        let mut other = BaselinePlanner::new(p, BaselineSettings::default()).unwrap();
        let d = other
            .plan_on_route(&sc, Some(RouteCycle { lane: 1, ..cycle }))
            .unwrap();
        assert_eq!(d.states, a.states);
    }
}
