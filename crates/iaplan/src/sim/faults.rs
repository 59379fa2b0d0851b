//! Fault injection in the closed loop: what a real car's sensors, computer and road do to a
//! planner that the ideal simulation does not.
//!
//! Every fault is switched on by its table under `[faults]` in the scenario file (TOML or
//! JSON, every field optional with the defaults shown) or by a preset (`--faults
//! noise,latency`, [`FaultSpec::from_presets`]):
//!
//! ```toml
//! [faults]
//! seed = 0                                  # mixed with the scenario's seed
//! noise = { along_m = 0.5, lateral_m = 0.2, speed_mps = 0.3 }   # Gaussian σ per observation
//! dropout = { probability = 0.05, duration_s = 0.5 }   # per cycle: one perceived car missing
//! phantom = { probability = 0.02, gap_min_m = 5.0, gap_max_m = 60.0 }   # a car for one cycle
//! latency = { min_s = 0.1, max_s = 0.2 }    # each plan applied this late (uniform)
//! skip = { probability = 0.05, cycles = 3 } # deadline overruns: no new plan for `cycles`
//! cut_in = { t_s = 4.0, ttc_s = 1.0, closing_mps = 5.0, lateral_s = 2.0 }
//! leader_brake = { t_s = 4.0, decel = 8.0 } # the car ahead brakes to a stop
//! low_friction = { mu = 0.5 }               # the plant's tyres: Fiala with this μ
//! ```
//!
//! * **Perception** ([`Faults::perceive`]) acts on what the planner and its predictor are
//!   given, never on the truth the metrics and the traffic use: noise on each observed car's
//!   position along and across the road and on its speed; a dropout removes one perceived car
//!   (chosen uniformly) for `duration_s`; a phantom is a car that is not there, in a random
//!   lane at a bumper gap in `[gap_min_m, gap_max_m)` ahead of the ego and 50–100 % of its
//!   speed, seen for one planning cycle.
//! * **Latency** ([`Faults::delay`]): a plan computed for the scene at `t` is tracked from
//!   `t + d` on, `d` uniform in `[min_s, max_s]`; until then the previous plan is tracked (the
//!   run's first plan is applied at once: there is nothing else to track).
//! * **Skipped cycles** ([`Faults::skip_cycle`]): with `probability` per planning cycle, this
//!   cycle and the next `cycles − 1` produce no plan (a deadline overrun); the previous plan
//!   keeps being tracked.
//! * **Cut-in** ([`Faults::traffic_before`]): from `t_s` on, at the first step with room, a car
//!   appears in the lane next to the ego (the left one when there is one), `closing_mps`
//!   slower than the ego, and moves into the ego's lane over `lateral_s`; it is placed so that
//!   when its body starts to overlap the ego's laterally the time to collision at constant
//!   speeds is `ttc_s`. There is room when no car of the next lane is within 20 m behind or
//!   10 m ahead of that place and no car of the ego's lane is between the ego and it.
//! * **Leader braking** ([`Faults::traffic_after`]): from `t_s` on, the nearest car ahead in
//!   the ego's lane (within 150 m, the first step there is one) brakes at `decel` to a stop
//!   and stays stopped.
//! * **Low friction**: the plant's tyres become Fiala's with `mu` (the scenario's `sim.tyre`
//!   and `sim.mu` are overridden); the planner still assumes its linear tyres.
//!
//! Every random draw comes from its own stream (one per kind, seeded by the scenario's seed,
//! `faults.seed` and the kind), so a run is the same bit for bit for the same scenario, and
//! turning one fault on does not move the draws of another.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::geometry::Rect;
use crate::planner::Plan;
use crate::scene::generate::SplitMix64;
use crate::scene::idm::{advance, in_lane};
use crate::scene::{ObservedVehicle, Road};
use crate::sim::scenario::{Behaviour, ScenarioError};
use crate::sim::traffic::{Car, EgoBody};

/// Ids of phantom cars start here (a scenario's ids are far below).
pub const PHANTOM_ID_BASE: u64 = 1 << 40;
/// Id of the cut-in car.
pub const CUT_IN_ID: u64 = (1 << 40) - 1;

/// Perception noise: standard deviations of each observation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSpec {
    /// Along the road (x) \[m\]. Default 0.5.
    pub along_m: f64,
    /// Across the road (y) \[m\]. Default 0.2.
    pub lateral_m: f64,
    /// Speed \[m/s\]. Default 0.3.
    pub speed_mps: f64,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        Self {
            along_m: 0.5,
            lateral_m: 0.2,
            speed_mps: 0.3,
        }
    }
}

/// Dropouts: a perceived car missing for a while.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DropoutSpec {
    /// Probability per planning cycle that one perceived car goes missing. Default 0.05.
    pub probability: f64,
    /// How long it stays missing \[s\]. Default 0.5.
    pub duration_s: f64,
}

impl Default for DropoutSpec {
    fn default() -> Self {
        Self {
            probability: 0.05,
            duration_s: 0.5,
        }
    }
}

/// Phantoms: a car that is not there, seen for one planning cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhantomSpec {
    /// Probability per planning cycle. Default 0.02.
    pub probability: f64,
    /// Smallest bumper gap ahead of the ego \[m\]. Default 5.
    pub gap_min_m: f64,
    /// Largest \[m\]. Default 60.
    pub gap_max_m: f64,
}

impl Default for PhantomSpec {
    fn default() -> Self {
        Self {
            probability: 0.02,
            gap_min_m: 5.0,
            gap_max_m: 60.0,
        }
    }
}

/// Latency: plans applied late.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LatencySpec {
    /// Shortest delay \[s\]. Default 0.1.
    pub min_s: f64,
    /// Longest delay \[s\]. Default 0.2.
    pub max_s: f64,
}

impl Default for LatencySpec {
    fn default() -> Self {
        Self {
            min_s: 0.1,
            max_s: 0.2,
        }
    }
}

/// Skipped planning cycles (deadline overruns).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkipSpec {
    /// Probability per planning cycle that an overrun starts. Default 0.05.
    pub probability: f64,
    /// Cycles without a new plan per overrun. Default 3.
    pub cycles: u32,
}

impl Default for SkipSpec {
    fn default() -> Self {
        Self {
            probability: 0.05,
            cycles: 3,
        }
    }
}

/// A car cutting in ahead of the ego.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CutInSpec {
    /// Earliest time \[s\]. Default 4.
    pub t_s: f64,
    /// Time to collision when it starts to overlap the ego laterally \[s\]. Default 1.
    pub ttc_s: f64,
    /// How much slower than the ego it drives \[m/s\]. Default 5.
    pub closing_mps: f64,
    /// Duration of its lane change, centre to centre \[s\]. Default 2.
    pub lateral_s: f64,
}

impl Default for CutInSpec {
    fn default() -> Self {
        Self {
            t_s: 4.0,
            ttc_s: 1.0,
            closing_mps: 5.0,
            lateral_s: 2.0,
        }
    }
}

/// The car ahead braking hard to a stop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaderBrakeSpec {
    /// Earliest time \[s\]. Default 4.
    pub t_s: f64,
    /// Its deceleration, a positive magnitude \[m/s²\]. Default 8.
    pub decel: f64,
}

impl Default for LeaderBrakeSpec {
    fn default() -> Self {
        Self {
            t_s: 4.0,
            decel: 8.0,
        }
    }
}

/// A slippery road.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionSpec {
    /// Tyre–road friction coefficient of the plant's Fiala tyres. Default 0.5.
    pub mu: f64,
}

impl Default for FrictionSpec {
    fn default() -> Self {
        Self { mu: 0.5 }
    }
}

/// The `[faults]` table of a scenario: each fault is on when its table is present.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSpec {
    /// Mixed with the scenario's seed for the faults' draws.
    pub seed: u64,
    /// Perception noise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
    /// Perceived cars missing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropout: Option<DropoutSpec>,
    /// Cars seen that are not there.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phantom: Option<PhantomSpec>,
    /// Plans applied late.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<LatencySpec>,
    /// Planning cycles without a new plan.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skip: Option<SkipSpec>,
    /// A car cutting in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cut_in: Option<CutInSpec>,
    /// The leader braking to a stop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leader_brake: Option<LeaderBrakeSpec>,
    /// Low friction.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub low_friction: Option<FrictionSpec>,
}

/// The presets of `--faults`, in the order they are listed.
pub const PRESETS: [&str; 8] = [
    "noise", "dropout", "phantom", "latency", "skip", "cut-in", "brake", "low-mu",
];

fn invalid(field: &str, value: f64, requirement: &str) -> ScenarioError {
    ScenarioError::Invalid {
        field: format!("faults.{field}"),
        value,
        requirement: requirement.into(),
    }
}

fn within(field: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<(), ScenarioError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(
            field,
            v,
            &format!("must lie in [{lo}, {hi}] {what}"),
        ))
    }
}

fn above(field: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<(), ScenarioError> {
    if v > lo && v <= hi {
        Ok(())
    } else {
        Err(invalid(
            field,
            v,
            &format!("must lie in ({lo}, {hi}] {what}"),
        ))
    }
}

impl FaultSpec {
    /// No fault is on.
    pub fn is_empty(&self) -> bool {
        !self.any() && self.seed == 0
    }

    /// Whether any fault is on (the seed alone is none).
    pub fn any(&self) -> bool {
        self.noise.is_some()
            || self.dropout.is_some()
            || self.phantom.is_some()
            || self.latency.is_some()
            || self.skip.is_some()
            || self.cut_in.is_some()
            || self.leader_brake.is_some()
            || self.low_friction.is_some()
    }

    /// The faults of a comma-separated list of presets (`noise`, `dropout`, `phantom`,
    /// `latency`, `skip`, `cut-in`, `brake`, `low-mu`, or `all`), each with its defaults.
    pub fn from_presets(list: &str) -> Result<Self, String> {
        let mut f = Self::default();
        for name in list.split(',').map(str::trim) {
            f.add_preset(name)?;
        }
        Ok(f)
    }

    /// Switches on one preset (with its defaults).
    pub fn add_preset(&mut self, name: &str) -> Result<(), String> {
        match name {
            "noise" => self.noise = Some(NoiseSpec::default()),
            "dropout" => self.dropout = Some(DropoutSpec::default()),
            "phantom" => self.phantom = Some(PhantomSpec::default()),
            "latency" => self.latency = Some(LatencySpec::default()),
            "skip" => self.skip = Some(SkipSpec::default()),
            "cut-in" => self.cut_in = Some(CutInSpec::default()),
            "brake" => self.leader_brake = Some(LeaderBrakeSpec::default()),
            "low-mu" => self.low_friction = Some(FrictionSpec::default()),
            "all" => {
                for p in PRESETS {
                    self.add_preset(p)?;
                }
            }
            other => {
                return Err(format!(
                "invalid --faults preset {other:?}: expected a comma-separated list of {} or all",
                PRESETS.join(", ")
            ))
            }
        }
        Ok(())
    }

    /// Adds the faults that are on in `other` (its tables replace this one's).
    pub fn merge(&mut self, other: &Self) {
        macro_rules! take {
            ($($f:ident),*) => {$(if other.$f.is_some() { self.$f = other.$f; })*};
        }
        take!(
            noise,
            dropout,
            phantom,
            latency,
            skip,
            cut_in,
            leader_brake,
            low_friction
        );
    }

    /// Checks every field; the error names it (`faults.latency.max_s`) and its value.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if let Some(n) = &self.noise {
            within("noise.along_m", n.along_m, 0.0, 10.0, "m")?;
            within("noise.lateral_m", n.lateral_m, 0.0, 2.0, "m")?;
            within("noise.speed_mps", n.speed_mps, 0.0, 10.0, "m/s")?;
        }
        if let Some(d) = &self.dropout {
            within("dropout.probability", d.probability, 0.0, 1.0, "")?;
            above("dropout.duration_s", d.duration_s, 0.0, 60.0, "s")?;
        }
        if let Some(p) = &self.phantom {
            within("phantom.probability", p.probability, 0.0, 1.0, "")?;
            within("phantom.gap_min_m", p.gap_min_m, 0.0, 300.0, "m")?;
            if !(p.gap_max_m > p.gap_min_m && p.gap_max_m <= 300.0) {
                return Err(invalid(
                    "phantom.gap_max_m",
                    p.gap_max_m,
                    "must lie above phantom.gap_min_m and at most 300 m",
                ));
            }
        }
        if let Some(l) = &self.latency {
            within("latency.min_s", l.min_s, 0.0, 2.0, "s")?;
            if !(l.max_s >= l.min_s && l.max_s <= 2.0) {
                return Err(invalid(
                    "latency.max_s",
                    l.max_s,
                    "must lie in [latency.min_s, 2] s",
                ));
            }
        }
        if let Some(s) = &self.skip {
            within("skip.probability", s.probability, 0.0, 1.0, "")?;
            if !(1..=100).contains(&s.cycles) {
                return Err(invalid(
                    "skip.cycles",
                    f64::from(s.cycles),
                    "must lie in [1, 100]",
                ));
            }
        }
        if let Some(c) = &self.cut_in {
            within("cut_in.t_s", c.t_s, 0.0, 3600.0, "s")?;
            above("cut_in.ttc_s", c.ttc_s, 0.0, 10.0, "s")?;
            above("cut_in.closing_mps", c.closing_mps, 0.0, 30.0, "m/s")?;
            within("cut_in.lateral_s", c.lateral_s, 0.5, 10.0, "s")?;
        }
        if let Some(b) = &self.leader_brake {
            within("leader_brake.t_s", b.t_s, 0.0, 3600.0, "s")?;
            above(
                "leader_brake.decel",
                b.decel,
                0.0,
                crate::sim::traffic::MAX_DECEL,
                "m/s² (a car's limit)",
            )?;
        }
        if let Some(f) = &self.low_friction {
            within("low_friction.mu", f.mu, 0.1, 1.5, "")?;
        }
        Ok(())
    }

    /// The plant's friction coefficient when the low-friction fault is on.
    pub fn mu(&self) -> Option<f64> {
        self.low_friction.map(|f| f.mu)
    }
}

/// How often each fault acted in a run (in the summary, when any fault was on).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FaultCounts {
    /// Cars that went missing.
    pub dropouts: usize,
    /// Phantom cars shown.
    pub phantoms: usize,
    /// Plans applied late.
    pub late_plans: usize,
    /// Planning cycles skipped.
    pub skipped_cycles: usize,
    /// When the cut-in car appeared \[s\] (null: it did not).
    pub cut_in_t_s: Option<f64>,
    /// When the leader started braking \[s\] (null: it did not).
    pub leader_brake_t_s: Option<f64>,
}

/// The state of the faults during one run.
#[derive(Debug, Clone)]
pub struct Faults {
    spec: FaultSpec,
    rng: [SplitMix64; 5],
    missing: Vec<(u64, f64)>,
    skip_left: u32,
    pending: VecDeque<(f64, Plan)>,
    braking: Option<u64>,
    counts: FaultCounts,
}

const NOISE: usize = 0;
const DROPOUT: usize = 1;
const PHANTOM: usize = 2;
const LATENCY: usize = 3;
const SKIP: usize = 4;

/// One draw of a standard normal (Box–Muller).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u1 = 1.0 - rng.uniform(0.0, 1.0); // (0, 1]
    let u2 = rng.uniform(0.0, 1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Faults {
    /// The faults of `spec` for a scenario with seed `scenario_seed`.
    pub fn new(spec: &FaultSpec, scenario_seed: u64) -> Self {
        let base = scenario_seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(spec.seed.wrapping_mul(0xD1B5_4A32_D192_ED03))
            ^ 0xFA17_0000_0000_0000;
        let rng = std::array::from_fn(|k| {
            let mut r = SplitMix64(base.wrapping_add((k as u64 + 1) << 56));
            r.next_u64();
            r
        });
        Self {
            spec: spec.clone(),
            rng,
            missing: Vec::new(),
            skip_left: 0,
            pending: VecDeque::new(),
            braking: None,
            counts: FaultCounts::default(),
        }
    }

    /// Whether any fault is on.
    pub fn any(&self) -> bool {
        self.spec.any()
    }

    /// What the faults did so far.
    pub fn counts(&self) -> FaultCounts {
        self.counts
    }

    /// Whether the planning cycle at this step is skipped (never the run's first).
    pub fn skip_cycle(&mut self, first: bool) -> bool {
        let Some(s) = self.spec.skip else {
            return false;
        };
        if first {
            return false;
        }
        if self.skip_left == 0 && self.rng[SKIP].uniform(0.0, 1.0) < s.probability {
            self.skip_left = s.cycles;
        }
        if self.skip_left > 0 {
            self.skip_left -= 1;
            self.counts.skipped_cycles += 1;
            true
        } else {
            false
        }
    }

    /// Perception faults on the cars observed at `t` (in id order, and so they stay): noise,
    /// dropouts and phantoms. `ego` is the ego's true rectangle and `ego_speed` its speed.
    pub fn perceive(
        &mut self,
        t: f64,
        ego: &Rect,
        ego_speed: f64,
        road: &Road,
        observed: &mut Vec<ObservedVehicle>,
    ) {
        if let Some(d) = self.spec.dropout {
            self.missing.retain(|&(_, until)| until > t + 1e-9);
            let rng = &mut self.rng[DROPOUT];
            if rng.uniform(0.0, 1.0) < d.probability {
                let present: Vec<u64> = observed
                    .iter()
                    .map(|o| o.id)
                    .filter(|id| self.missing.iter().all(|m| m.0 != *id))
                    .collect();
                if !present.is_empty() {
                    let k = ((rng.uniform(0.0, 1.0) * present.len() as f64) as usize)
                        .min(present.len() - 1);
                    self.missing.push((present[k], t + d.duration_s));
                    self.counts.dropouts += 1;
                }
            }
            let missing = &self.missing;
            observed.retain(|o| missing.iter().all(|m| m.0 != o.id));
        }
        if let Some(n) = self.spec.noise {
            let rng = &mut self.rng[NOISE];
            for o in observed.iter_mut() {
                o.x += n.along_m * normal(rng);
                o.y += n.lateral_m * normal(rng);
                o.speed = (o.speed + n.speed_mps * normal(rng)).max(0.0);
            }
        }
        if let Some(p) = self.spec.phantom {
            let rng = &mut self.rng[PHANTOM];
            if rng.uniform(0.0, 1.0) < p.probability && !road.lanes.is_empty() {
                let lane = ((rng.uniform(0.0, 1.0) * road.lanes.len() as f64) as usize)
                    .min(road.lanes.len() - 1);
                let gap = rng.uniform(p.gap_min_m, p.gap_max_m);
                let speed = ego_speed * rng.uniform(0.5, 1.0);
                let (length, width) = (4.8, 1.9);
                observed.push(ObservedVehicle {
                    id: PHANTOM_ID_BASE + self.counts.phantoms as u64,
                    x: ego.cx + 0.5 * ego.length + gap + 0.5 * length,
                    y: road.lanes[lane].center,
                    heading: 0.0,
                    speed,
                    length,
                    width,
                });
                self.counts.phantoms += 1;
            }
        }
    }

    /// When a plan computed at `t` is applied: `None` at once, else the later time.
    pub fn delay(&mut self, t: f64, first: bool) -> Option<f64> {
        let l = self.spec.latency?;
        if first {
            return None;
        }
        self.counts.late_plans += 1;
        Some(t + self.rng[LATENCY].uniform(l.min_s, l.max_s.max(l.min_s)))
    }

    /// Holds `plan` until `at`.
    pub fn hold(&mut self, at: f64, plan: Plan) {
        self.pending.push_back((at, plan));
    }

    /// The latest held plan that is due at `t` (the ones due before it are dropped).
    pub fn due(&mut self, t: f64) -> Option<Plan> {
        let mut out = None;
        while self.pending.front().is_some_and(|(at, _)| *at <= t + 1e-9) {
            out = self.pending.pop_front().map(|(_, p)| p);
        }
        out
    }

    /// Traffic faults before the traffic step at `t`: the cut-in car appears.
    pub fn traffic_before(&mut self, t: f64, ego: &EgoBody, road: &Road, cars: &mut Vec<Car>) {
        let Some(c) = self.spec.cut_in else {
            return;
        };
        if self.counts.cut_in_t_s.is_some() || t + 1e-9 < c.t_s || road.lanes.len() < 2 {
            return;
        }
        let own = road.nearest_lane(ego.rect.cy);
        let next = if own + 1 < road.lanes.len() {
            own + 1
        } else {
            own - 1
        };
        let speed = ego.speed - c.closing_mps;
        if speed < 1.0 {
            return;
        }
        let (length, width) = (4.8, 1.9);
        let y0 = road.lanes[next].center;
        let dy = (y0 - ego.rect.cy).abs();
        let lateral_speed = (road.lanes[own].center - y0) / c.lateral_s;
        let t_enter = (dy - 0.5 * (width + ego.rect.width)).max(0.0) / lateral_speed.abs();
        let gap = c.closing_mps * (c.ttc_s + t_enter);
        let x = ego.rect.cx + 0.5 * ego.rect.length + gap + 0.5 * length;
        let next_lane = road.lanes[next];
        let own_lane = road.lanes[own];
        let blocked = cars.iter().any(|car| {
            let (lo, hi) = car.rect().y_extent();
            (in_lane(lo, hi, next_lane) && car.x > x - 20.0 - length && car.x < x + 10.0 + length)
                || (in_lane(lo, hi, own_lane) && car.x > ego.rect.cx && car.x < x + length)
        });
        if blocked {
            return;
        }
        cars.push(Car {
            id: CUT_IN_ID,
            x,
            y: y0,
            speed,
            accel: 0.0,
            desired: speed,
            length,
            width,
            behaviour: Behaviour::Cruise,
            lane: own,
            lateral_speed,
            last_change: t,
        });
        self.counts.cut_in_t_s = Some(t);
    }

    /// Traffic faults after the traffic step that started at `t` (`before`: the cars at its
    /// start): the braking leader's motion over the step at its deceleration.
    pub fn traffic_after(
        &mut self,
        t: f64,
        dt: f64,
        ego: &EgoBody,
        road: &Road,
        before: &[Car],
        cars: &mut [Car],
    ) {
        let Some(b) = self.spec.leader_brake else {
            return;
        };
        if self.braking.is_none() && t + 1e-9 >= b.t_s {
            let lane = road.lanes[road.nearest_lane(ego.rect.cy)];
            let front = ego.rect.cx + 0.5 * ego.rect.length;
            self.braking = before
                .iter()
                .filter(|c| {
                    let (lo, hi) = c.rect().y_extent();
                    in_lane(lo, hi, lane) && c.x - 0.5 * c.length > front
                })
                .filter(|c| c.x - 0.5 * c.length - front < 150.0)
                .min_by(|a, b| a.x.total_cmp(&b.x))
                .map(|c| c.id);
            if self.braking.is_some() {
                self.counts.leader_brake_t_s = Some(t);
            }
        }
        let Some(id) = self.braking else {
            return;
        };
        let (Some(old), Some(car)) = (
            before.iter().find(|c| c.id == id),
            cars.iter_mut().find(|c| c.id == id),
        ) else {
            return;
        };
        let (mut x, mut v) = (old.x, old.speed);
        advance(&mut x, &mut v, -b.decel, dt);
        car.x = x;
        car.speed = v;
        car.accel = if old.speed > 0.0 { -b.decel } else { 0.0 };
        car.desired = 0.0;
    }
}

/// A car between two traffic steps: `before` at the step's start and `after` at its end,
/// `tau` seconds into the step of `dt` (the same constant-acceleration motion along the road,
/// stopping at zero speed; across it, linear).
pub fn car_between(before: &Car, after: &Car, tau: f64, dt: f64) -> Car {
    let (mut x, mut v) = (before.x, before.speed);
    advance(&mut x, &mut v, after.accel, tau);
    let f = if dt > 0.0 {
        (tau / dt).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let y = before.y + (after.y - before.y) * f;
    Car {
        x,
        y,
        speed: v,
        lateral_speed: if after.y != before.y {
            (after.y - before.y) / dt
        } else {
            0.0
        },
        ..*after
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_unknown_ones_are_named() {
        let f = FaultSpec::from_presets("noise,latency").unwrap();
        assert!(f.noise.is_some() && f.latency.is_some() && f.dropout.is_none());
        let all = FaultSpec::from_presets("all").unwrap();
        assert!(all.any() && all.low_friction == Some(FrictionSpec { mu: 0.5 }));
        all.validate().unwrap();
        let e = FaultSpec::from_presets("noise,rain").unwrap_err();
        assert!(e.contains("\"rain\"") && e.contains("cut-in"), "{e}");
        assert!(FaultSpec::default().is_empty() && !FaultSpec::default().any());
    }

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut r = SplitMix64(7);
        let v: Vec<f64> = (0..20_000).map(|_| normal(&mut r)).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / v.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn skipped_cycles_come_in_runs_and_never_first() {
        let spec = FaultSpec {
            skip: Some(SkipSpec {
                probability: 1.0,
                cycles: 3,
            }),
            ..FaultSpec::default()
        };
        let mut f = Faults::new(&spec, 0);
        assert!(!f.skip_cycle(true));
        assert!((0..6).all(|_| f.skip_cycle(false)));
        assert_eq!(f.counts().skipped_cycles, 6);
    }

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
            lane: usize::from(y > 4.0),
            lateral_speed: 0.0,
            last_change: 0.0,
        }
    }

    fn ego_at(x: f64, y: f64, speed: f64) -> EgoBody {
        EgoBody {
            rect: Rect {
                cx: x,
                cy: y,
                heading: 0.0,
                length: 4.8,
                width: 1.875,
            },
            speed,
        }
    }

    #[test]
    fn the_cut_in_is_placed_at_its_time_to_collision_and_waits_for_room() {
        let road = Road::two_lane();
        let spec = FaultSpec {
            cut_in: Some(CutInSpec::default()),
            ..FaultSpec::default()
        };
        let mut f = Faults::new(&spec, 0);
        let ego = ego_at(100.0, 2.0, 25.0);
        let mut cars = Vec::new();
        f.traffic_before(3.9, &ego, &road, &mut cars);
        assert!(cars.is_empty(), "not before t_s");
        cars.push(car(1, 125.0, 6.0, 25.0));
        f.traffic_before(4.0, &ego, &road, &mut cars);
        assert_eq!(cars.len(), 1, "no room in the next lane");
        cars.clear();
        f.traffic_before(4.1, &ego, &road, &mut cars);
        assert_eq!(f.counts().cut_in_t_s, Some(4.1));
        let c = cars[0];
        assert_eq!((c.id, c.speed, c.y, c.lane), (CUT_IN_ID, 20.0, 6.0, 0));
        assert_eq!(c.lateral_speed, -2.0);
        // At constant speeds its side meets the ego's after (4 − (1.9 + 1.875)/2)/2 s; the
        // bumper gap then over the closing speed is 1 s.
        let t_enter = (4.0 - 0.5 * (1.9 + 1.875)) / 2.0;
        let gap = (c.x + 20.0 * t_enter - 2.4) - (100.0 + 25.0 * t_enter + 2.4);
        assert!((gap / 5.0 - 1.0).abs() < 1e-9, "{gap}");
        f.traffic_before(4.2, &ego, &road, &mut Vec::new());
        assert_eq!(f.counts().cut_in_t_s, Some(4.1), "once");
    }

    #[test]
    fn perception_faults_drop_add_and_blur_cars() {
        let road = Road::two_lane();
        let ego = ego_at(0.0, 2.0, 20.0);
        let seen = |n: usize| -> Vec<ObservedVehicle> {
            (1..=n as u64)
                .map(|i| car(i, 20.0 * i as f64, 2.0, 20.0).observed())
                .collect()
        };
        let spec = FaultSpec {
            dropout: Some(DropoutSpec {
                probability: 1.0,
                duration_s: 0.5,
            }),
            ..FaultSpec::default()
        };
        let mut f = Faults::new(&spec, 0);
        let mut missing = Vec::new();
        for k in 0..5 {
            let mut o = seen(10);
            f.perceive(k as f64 * 0.1, &ego.rect, 20.0, &road, &mut o);
            assert_eq!(
                o.len(),
                10 - (k + 1),
                "one more each cycle, none back before 0.5 s"
            );
            missing = (1..=10).filter(|i| o.iter().all(|v| v.id != *i)).collect();
        }
        let mut o = seen(10);
        f.perceive(0.5, &ego.rect, 20.0, &road, &mut o);
        assert_eq!(
            o.len(),
            5,
            "the first is back after 0.5 s, another goes: {missing:?}"
        );
        let spec = FaultSpec {
            phantom: Some(PhantomSpec {
                probability: 1.0,
                ..PhantomSpec::default()
            }),
            noise: Some(NoiseSpec::default()),
            ..FaultSpec::default()
        };
        let mut f = Faults::new(&spec, 0);
        let mut o = seen(3);
        f.perceive(0.0, &ego.rect, 20.0, &road, &mut o);
        assert_eq!(o.len(), 4);
        let ph = o[3];
        assert!(ph.id >= PHANTOM_ID_BASE);
        let gap = (ph.x - 2.4) - 2.4;
        assert!((5.0..60.0).contains(&gap) && (10.0..=20.0).contains(&ph.speed));
        assert!(o[..3].iter().zip(seen(3)).all(|(a, b)| a.id == b.id
            && a.x != b.x
            && (a.x - b.x).abs() < 5.0
            && (a.y - b.y).abs() < 2.0));
    }

    #[test]
    fn a_car_between_steps_moves_as_the_step_does() {
        let mut c = Car {
            id: 1,
            x: 0.0,
            y: 2.0,
            speed: 10.0,
            accel: 0.0,
            desired: 10.0,
            length: 4.8,
            width: 1.9,
            behaviour: Behaviour::Cruise,
            lane: 0,
            lateral_speed: 0.0,
            last_change: 0.0,
        };
        let mut after = c;
        after.accel = -8.0;
        advance(&mut after.x, &mut after.speed, -8.0, 0.1);
        let end = car_between(&c, &after, 0.1, 0.1);
        assert!((end.x - after.x).abs() < 1e-12 && (end.speed - after.speed).abs() < 1e-12);
        let mid = car_between(&c, &after, 0.05, 0.1);
        assert!((mid.x - (0.5 - 0.5 * 8.0 * 0.0025)).abs() < 1e-12);
        // A car stopping within the step stays where it stopped.
        c.speed = 0.2;
        let mut after = c;
        after.accel = -8.0;
        advance(&mut after.x, &mut after.speed, -8.0, 0.1);
        let late = car_between(&c, &after, 0.08, 0.1);
        assert_eq!((late.x, late.speed), (after.x, 0.0));
    }
}
