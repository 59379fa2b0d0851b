//! The planning service's messages (SPEC §10, a public interface): a request is one scene,
//! a response one plan. [`Service`] keeps what lives between requests of an episode (the
//! planner's warm start and held lane) and answers [`Service::handle_line`] with exactly one
//! JSON line, an `{"error": "…"}` for input it cannot use.
//!
//! Conventions of the wire format: SI units and radians; the road is straight along +x with
//! lanes listed from the right; `x`, `y` are rectangle centres for every vehicle, the ego
//! included (the planner converts to its centre of gravity); trajectory times are relative to
//! the request's `t`; `speed` is the speed along the body axis (`vx`), `accel` the planned
//! acceleration held from that point, `steer` the front steering angle. When the plan's
//! acceleration ramps between points
//! ([`crate::formulation::FormulationSettings::continuous_accel`], the default), `accel` is
//! its mean over the interval that starts there, so that a client holding it reaches the
//! planned speed at the next point. (Another planner's response may say
//! `"accel_continuous": true`: its `accel` is then the value at each point, linear between.)
//!
//! Fields beyond the minimum of SPEC §10 are allowed in both directions. A request field the
//! service does not know is ignored and named in the response's `warnings`. The response adds
//! `fallback` (what was returned instead of the optimiser's plan, and why), `timings` (per
//! stage, ms) and `lanes` (each candidate lane's score). `solve_ms` is the time of the whole
//! planning call (heuristic, formulation, solve and check).
//!
//! State between requests: the planner's warm start and held lane, and each vehicle's
//! observed history (by `id`) for the Gaussian-process prediction. `reset: true`, a request
//! whose `t` does not increase, a different ego size or a road with another number of lanes
//! (the held lane would index the old road) start a new episode.
//!
//! Bounded work per request: vehicle ids must be unique within a request (a repeated id is an
//! error naming both entries: the history kept by id could not tell the entries apart, and
//! dropping either could drop a real car). Of each lane's vehicles (a vehicle belongs to the
//! lane whose centre is nearest to its `y`) only the [`MAX_VEHICLES_PER_LANE`] nearest to the
//! ego along the road are predicted and planned around; the response says how many were
//! (`vehicles_considered`) and warns when some were left out.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::geometry::ego_centre_offset;
use crate::planner::{FallbackKind, FallbackReason, Plan, PlanError, Planner, Scene};
use crate::predict::ObstaclePrediction;
use crate::predict::{constant_velocity, CvNoise};
use crate::scene::{Lane, ObservedVehicle, Road};
use crate::vehicle::{self, State, VehicleParams};

/// One lane of the request's road.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneMsg {
    /// Lateral position of the centre line \[m\] (with `road.reference`: the offset to the
    /// line's left).
    pub center: f64,
    /// Width \[m\].
    pub width: f64,
    /// Station where the lane begins (SPEC §14); absent: before the road \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
    /// Station where the lane ends; absent: after the road \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<f64>,
}

/// The request's road.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadMsg {
    /// Lanes from the right.
    pub lanes: Vec<LaneMsg>,
    /// The reference line `[[x, y], ...]` (SPEC §14); absent: along +x through the origin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<[f64; 2]>>,
    /// A route demand `{"lane": k, "by_station": s}`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route: Option<crate::road::spec::RouteDemandSpec>,
}

impl RoadMsg {
    /// Whether this is the straight road of SPEC §10 (no reference, no lane ends, no route).
    pub fn is_plain(&self) -> bool {
        self.reference.is_none()
            && self.route.is_none()
            && self
                .lanes
                .iter()
                .all(|l| l.start.is_none() && l.end.is_none())
    }

    /// The road model and the route demand.
    ///
    /// # Errors
    /// An invalid field, named `road.…`.
    pub fn geometry(
        &self,
    ) -> Result<(crate::road::Road, Option<crate::road::RouteDemand>), RequestError> {
        let spec = crate::road::spec::RoadGeometrySpec {
            reference: self.reference.clone(),
            lanes: self
                .lanes
                .iter()
                .map(|l| crate::road::spec::LaneGeometrySpec {
                    center: l.center,
                    width: l.width,
                    start: l.start,
                    end: l.end,
                })
                .collect(),
            route: self.route,
        };
        spec.build("road", crate::road::builtin::LENGTH)
            .map_err(|e| RequestError::Malformed(e.to_string()))
    }
}

/// The ego as the request gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EgoMsg {
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Body-frame longitudinal speed \[m/s\].
    pub vx: f64,
    /// Body-frame lateral speed \[m/s\].
    pub vy: f64,
    /// Yaw rate \[rad/s\].
    pub yaw_rate: f64,
    /// Front steering angle \[rad\].
    pub steer: f64,
    /// Current longitudinal acceleration \[m/s²\].
    pub accel: f64,
    /// Length \[m\]; defaults to the planner's vehicle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
    /// Width \[m\]; defaults to the planner's vehicle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
}

/// Another vehicle as the request gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleMsg {
    /// Identifier, stable within an episode.
    pub id: u64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Speed along the heading \[m/s\].
    pub speed: f64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
}

/// A planning request (SPEC §10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Request {
    /// Time \[s\], increasing within an episode.
    pub t: f64,
    /// Start a new episode (drop all state).
    #[serde(default)]
    pub reset: bool,
    /// The road.
    pub road: RoadMsg,
    /// The ego.
    pub ego: EgoMsg,
    /// The other vehicles.
    #[serde(default)]
    pub vehicles: Vec<VehicleMsg>,
    /// Desired speed \[m/s\].
    pub desired_speed: f64,
    /// A lane the route demands, or null.
    #[serde(default)]
    pub target_lane: Option<usize>,
    /// Anything else (ignored, named in the response's warnings).
    #[serde(flatten, skip_serializing)]
    pub extra: Map<String, Value>,
}

/// One point of the planned trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// Time relative to the request's `t` \[s\].
    pub t: f64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Body-frame longitudinal speed \[m/s\].
    pub speed: f64,
    /// Acceleration held from this point \[m/s²\] (the last point repeats the last input).
    pub accel: f64,
    /// Front steering angle \[rad\].
    pub steer: f64,
}

/// What was returned instead of the optimiser's plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FallbackMsg {
    /// `brake` (checked in-lane braking up to 3 m/s²), `previous_plan` or `emergency_stop`.
    pub kind: String,
    /// Why, in words.
    pub reason: String,
}

/// Per-stage times \[ms\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimingsMsg {
    /// X–T searches and lane choice.
    pub heuristic_ms: f64,
    /// Building the NLP.
    pub formulation_ms: f64,
    /// The solve.
    pub solve_ms: f64,
    /// The independent check and fallback.
    pub check_ms: f64,
}

/// One candidate lane's evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneMsgOut {
    /// Lane index.
    pub lane: usize,
    /// Score (lower is better).
    pub score: f64,
    /// The lane's speed profile keeps clear of every predicted obstacle (within the lane
    /// choice's tolerance of 0.1 m of summed penetration).
    pub collision_free: bool,
    /// Speed the lane's profile reaches at the horizon \[m/s\].
    pub end_speed: f64,
    /// The lane's search stopped once it could not beat the chosen lane
    /// (`LaneChoiceSettings::prune_losing_lanes`): `score` is then a lower bound of its score,
    /// `collision_free` is false and `end_speed` is that of the cheapest partial profile.
    /// Absent when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub pruned: bool,
}

/// A planning response (SPEC §10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    /// `optimal`, `approximate` or `fallback`.
    pub status: String,
    /// The lane the plan drives to.
    pub target_lane: usize,
    /// `n + 1` points at steps of Δt from the request's time.
    pub trajectory: Vec<TrajectoryPoint>,
    /// Time of the whole planning call \[ms\].
    pub solve_ms: f64,
    /// Set when `status` is `fallback`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback: Option<FallbackMsg>,
    /// Per-stage times.
    pub timings: TimingsMsg,
    /// The candidate lanes.
    pub lanes: Vec<LaneMsgOut>,
    /// Ignored request fields and other remarks.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// How many of the request's vehicles were predicted and planned around (at most
    /// [`MAX_VEHICLES_PER_LANE`] per lane, nearest first).
    #[serde(default)]
    pub vehicles_considered: usize,
    /// Set when the planner's deadline (`iaplan serve --deadline-ms`) had passed: where the
    /// cycle found it (`before_heuristic`, `before_formulation`, `before_solve` or
    /// `during_solve`). Absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline: Option<String>,
}

/// The most vehicles per lane a request's plan considers: the nearest to the ego along the
/// road. Dense traffic in a 300 m perception range holds about a dozen cars per lane; a car
/// beyond the sixteenth nearest in its lane is shielded by the ones before it.
pub const MAX_VEHICLES_PER_LANE: usize = 16;

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// Not JSON, or not the request's shape.
    #[error("malformed request: {0}")]
    Malformed(String),
    /// A field has an invalid value.
    #[error("invalid {field} = {value}: {requirement}")]
    Invalid {
        /// The field, as a path into the request.
        field: String,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: String,
    },
    /// The planner refused the scene.
    #[error(transparent)]
    Plan(#[from] PlanError),
}

fn invalid(field: String, value: f64, requirement: &str) -> RequestError {
    RequestError::Invalid {
        field,
        value,
        requirement: requirement.into(),
    }
}

fn check_finite(field: &str, v: f64) -> Result<(), RequestError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field.into(), v, "must be finite"))
    }
}

/// Largest |x|, |y| of a position or lane centre \[m\] (map coordinates such as UTM fit; the
/// differences the planner takes cannot overflow).
pub const MAX_POSITION: f64 = 1e7;

/// `v` finite with |v| ≤ `max`.
fn check_within(field: &str, v: f64, max: f64, unit: &str) -> Result<(), RequestError> {
    check_finite(field, v)?;
    if v.abs() <= max {
        Ok(())
    } else {
        Err(invalid(
            field.into(),
            v,
            &format!("must lie within ±{max:e} {unit}"),
        ))
    }
}

impl Request {
    /// Parses one JSON line.
    pub fn parse(line: &str) -> Result<Self, RequestError> {
        serde_json::from_str(line).map_err(|e| RequestError::Malformed(e.to_string()))
    }

    /// Checks what the planner does not: sizes and speeds of the vehicles.
    pub fn validate(&self) -> Result<(), RequestError> {
        check_within("t", self.t, 1e9, "s")?;
        if self.road.lanes.is_empty() {
            return Err(RequestError::Malformed(
                "road.lanes is empty: a road needs at least one lane".into(),
            ));
        }
        for (i, l) in self.road.lanes.iter().enumerate() {
            check_within(
                &format!("road.lanes[{i}].center"),
                l.center,
                MAX_POSITION,
                "m",
            )?;
            if !(l.width > 0.0 && l.width < 20.0) {
                return Err(invalid(
                    format!("road.lanes[{i}].width"),
                    l.width,
                    "must lie in (0, 20) m",
                ));
            }
        }
        let e = &self.ego;
        // Bounds far beyond any car's, so that every later step stays finite (a steering
        // angle of 1e19 rad is finite, and made the emergency stop's states NaN).
        for (name, v, max, unit) in [
            ("x", e.x, MAX_POSITION, "m"),
            ("y", e.y, MAX_POSITION, "m"),
            ("heading", e.heading, 1e3, "rad"),
            ("vy", e.vy, 50.0, "m/s"),
            ("yaw_rate", e.yaw_rate, 10.0, "rad/s"),
            ("steer", e.steer, std::f64::consts::FRAC_PI_2, "rad"),
            ("accel", e.accel, 100.0, "m/s²"),
        ] {
            check_within(&format!("ego.{name}"), v, max, unit)?;
        }
        check_finite("ego.vx", e.vx)?;
        for (name, v) in [("length", e.length), ("width", e.width)] {
            if let Some(v) = v {
                if !(v > 0.5 && v < 30.0) {
                    return Err(invalid(format!("ego.{name}"), v, "must lie in (0.5, 30) m"));
                }
            }
        }
        for (i, v) in self.vehicles.iter().enumerate() {
            for (name, x, max, unit) in [
                ("x", v.x, MAX_POSITION, "m"),
                ("y", v.y, MAX_POSITION, "m"),
                ("heading", v.heading, 1e3, "rad"),
            ] {
                check_within(&format!("vehicles[{i}].{name}"), x, max, unit)?;
            }
            if !(v.speed >= 0.0 && v.speed < 100.0) {
                return Err(invalid(
                    format!("vehicles[{i}].speed"),
                    v.speed,
                    "must lie in [0, 100) m/s",
                ));
            }
            for (name, x) in [("length", v.length), ("width", v.width)] {
                if !(x > 0.0 && x < 30.0) {
                    return Err(invalid(
                        format!("vehicles[{i}].{name}"),
                        x,
                        "must lie in (0, 30) m",
                    ));
                }
            }
        }
        check_finite("desired_speed", self.desired_speed)?;
        let mut first: HashMap<u64, usize> = HashMap::with_capacity(self.vehicles.len());
        for (i, v) in self.vehicles.iter().enumerate() {
            if let Some(&j) = first.get(&v.id) {
                return Err(RequestError::Invalid {
                    field: format!("vehicles[{i}].id"),
                    value: v.id as f64,
                    requirement: format!(
                        "repeats vehicles[{j}].id (ids must be unique within a request)"
                    ),
                });
            }
            first.insert(v.id, i);
        }
        Ok(())
    }

    /// The vehicles the plan considers: per lane (the lane whose centre is nearest to the
    /// vehicle's `y`) the `cap` nearest to the ego by |Δx| (ties by position in the request),
    /// in the request's order; and how many were left out.
    pub fn considered(&self, cap: usize) -> (Vec<ObservedVehicle>, usize) {
        let road = self.road();
        let mut by_lane: Vec<Vec<(f64, usize)>> = vec![Vec::new(); road.lanes.len()];
        for (i, v) in self.vehicles.iter().enumerate() {
            by_lane[road.nearest_lane(v.y)].push(((v.x - self.ego.x).abs(), i));
        }
        let mut keep = vec![false; self.vehicles.len()];
        for lane in &mut by_lane {
            if lane.len() > cap {
                lane.select_nth_unstable_by(cap, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                lane.truncate(cap);
            }
            for &(_, i) in lane.iter() {
                keep[i] = true;
            }
        }
        let all = self.observed();
        let kept: Vec<ObservedVehicle> = all
            .into_iter()
            .zip(&keep)
            .filter(|(_, &k)| k)
            .map(|(v, _)| v)
            .collect();
        let left_out = self.vehicles.len() - kept.len();
        (kept, left_out)
    }

    /// The road.
    pub fn road(&self) -> Road {
        Road {
            lanes: self
                .road
                .lanes
                .iter()
                .map(|l| Lane {
                    center: l.center,
                    width: l.width,
                })
                .collect(),
        }
    }

    /// The other vehicles as observed.
    pub fn observed(&self) -> Vec<ObservedVehicle> {
        self.vehicles
            .iter()
            .map(|v| ObservedVehicle {
                id: v.id,
                x: v.x,
                y: v.y,
                heading: v.heading,
                speed: v.speed,
                length: v.length,
                width: v.width,
            })
            .collect()
    }

    /// The ego's CG state for vehicle `p` (whose size the request may override).
    pub fn ego_state(&self, p: &VehicleParams) -> State {
        let e = &self.ego;
        let off = ego_centre_offset(p);
        let (s, c) = e.heading.sin_cos();
        let mut x = [0.0; vehicle::NX];
        x[vehicle::X] = e.x - off * c;
        x[vehicle::Y] = e.y - off * s;
        x[vehicle::THETA] = e.heading;
        x[vehicle::DELTA] = e.steer;
        x[vehicle::VX] = e.vx;
        x[vehicle::VY] = e.vy;
        x[vehicle::R] = e.yaw_rate;
        x
    }

    /// A request for a snapshot of a scene (e.g. [`crate::scene::scenarios::s1`]).
    pub fn from_snapshot(s: &crate::scene::scenarios::Snapshot, p: &VehicleParams) -> Self {
        let off = ego_centre_offset(p);
        let (sn, cs) = s.ego[vehicle::THETA].sin_cos();
        Self {
            t: 0.0,
            reset: true,
            road: RoadMsg {
                lanes: s
                    .road
                    .lanes
                    .iter()
                    .map(|l| LaneMsg {
                        center: l.center,
                        width: l.width,
                        start: None,
                        end: None,
                    })
                    .collect(),
                reference: None,
                route: None,
            },
            ego: EgoMsg {
                x: s.ego[vehicle::X] + off * cs,
                y: s.ego[vehicle::Y] + off * sn,
                heading: s.ego[vehicle::THETA],
                vx: s.ego[vehicle::VX],
                vy: s.ego[vehicle::VY],
                yaw_rate: s.ego[vehicle::R],
                steer: s.ego[vehicle::DELTA],
                accel: s.a_prev,
                length: Some(p.length),
                width: Some(p.width),
            },
            vehicles: s
                .vehicles
                .iter()
                .map(|v| VehicleMsg {
                    id: v.id,
                    x: v.x,
                    y: v.y,
                    heading: v.heading,
                    speed: v.speed,
                    length: v.length,
                    width: v.width,
                })
                .collect(),
            desired_speed: s.desired_speed,
            target_lane: s.route_lane,
            extra: Map::new(),
        }
    }
}

impl Response {
    /// The wire form of `plan` for vehicle `p`.
    pub fn from_plan(plan: &Plan, p: &VehicleParams, warnings: Vec<String>) -> Self {
        let off = ego_centre_offset(p);
        let trajectory = plan
            .states
            .iter()
            .enumerate()
            .map(|(k, x)| {
                let (s, c) = x[vehicle::THETA].sin_cos();
                // Held from this point (SPEC §10). When the plan's acceleration ramps, the
                // interval's mean: held, it reaches the planned speed at the next point.
                let j = k.min(plan.inputs.len().saturating_sub(1));
                let accel = match (plan.accel.ramp_start(&plan.inputs, j), plan.inputs.get(j)) {
                    (_, None) => 0.0,
                    (None, Some(u)) => u[vehicle::ACCEL],
                    (Some(a0), Some(u)) => 0.5 * (a0 + u[vehicle::ACCEL]),
                };
                TrajectoryPoint {
                    t: k as f64 * plan.dt,
                    x: x[vehicle::X] + off * c,
                    y: x[vehicle::Y] + off * s,
                    heading: x[vehicle::THETA],
                    speed: x[vehicle::VX],
                    accel,
                    steer: x[vehicle::DELTA],
                }
            })
            .collect();
        let fallback = plan.fallback.as_ref().map(|f| FallbackMsg {
            kind: match f.kind {
                FallbackKind::PreviousPlan => "previous_plan",
                FallbackKind::EmergencyStop => "emergency_stop",
                FallbackKind::Brake => "brake",
            }
            .into(),
            reason: describe(&f.reason),
        });
        let t = &plan.timings;
        Self {
            status: plan.status.as_str().into(),
            target_lane: plan.target_lane,
            trajectory,
            solve_ms: t.total_ms,
            fallback,
            timings: TimingsMsg {
                heuristic_ms: t.heuristic_ms,
                formulation_ms: t.formulation_ms,
                solve_ms: t.solve_ms,
                check_ms: t.check_ms,
            },
            lanes: plan
                .lanes
                .iter()
                .map(|o| LaneMsgOut {
                    lane: o.lane,
                    score: o.score,
                    collision_free: o.safe,
                    end_speed: o.profile.v.last().copied().unwrap_or(0.0),
                    pruned: o.profile.pruned,
                })
                .collect(),
            warnings,
            vehicles_considered: plan.predictions.len(),
            deadline: plan.deadline.map(|d| d.as_str().to_string()),
        }
    }
}

/// A fallback reason in words.
pub fn describe(r: &FallbackReason) -> String {
    match r {
        FallbackReason::InCollision => "the ego already overlaps another vehicle".into(),
        FallbackReason::TooSlow => "the ego is slower than the planner's lowest speed".into(),
        FallbackReason::Solver(s) => format!("the solver ended {s}"),
        FallbackReason::Unsafe(c) => format!(
            "the optimised plan failed the check (gap {:.2} m, road margin {:.2} m, slip {:.2}, rollover {:.2} of the limits)",
            c.min_gap, c.road_margin, c.slip_ratio, c.rollover_ratio
        ),
        FallbackReason::NoWayOut(c) => format!(
            "the optimised plan passed the check (gap {:.2} m) but leaves no way out: braking at the car's limit from its next step would come too close to a car ahead",
            c.min_gap
        ),
        FallbackReason::Formulation(e) => format!("the problem could not be built: {e}"),
        FallbackReason::SolverInput(e) => format!("the solver refused the problem: {e}"),
        FallbackReason::External(why) => format!("the external planner: {why}"),
        FallbackReason::Deadline(stage) => format!(
            "the planning deadline had passed {} (no solved plan to check)",
            stage.as_str().replace('_', " ")
        ),
        FallbackReason::Detour { deviation, previous } => format!(
            "the solve stopped at its cap with a plan {deviation:.2} m from the target lane's centre (the previous plan {previous:.2} m); the previous plan is kept"
        ),
    }
}

/// Predictions of the observed vehicles over the planner's horizon.
pub fn predict(vehicles: &[ObservedVehicle], n: usize, dt: f64) -> Vec<ObstaclePrediction> {
    vehicles
        .iter()
        .map(|v| constant_velocity(v, n, dt, CvNoise::default()))
        .collect()
}

/// Why a [`Service`] could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServiceError {
    /// The planner refused the vehicle or its settings.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The predictor refused its settings.
    #[error(transparent)]
    Prediction(#[from] crate::predict::GpParamsError),
}

/// The planning service: one planner and one predictor kept across the requests of an
/// episode. Vehicles are predicted by the Gaussian-process predictor over the histories the
/// requests build up (constant velocity until a vehicle has a few observations).
#[derive(Debug)]
pub struct Service {
    base: VehicleParams,
    settings: crate::planner::PlannerSettings,
    planner: Planner,
    predictor: crate::predict::Predictor,
    last_t: Option<f64>,
    last_lanes: usize,
    /// The last request's road when it was not the plain one, and its frame and route.
    road: Option<(
        RoadMsg,
        crate::planner::frame::RoadFrame,
        Option<crate::road::RouteDemand>,
    )>,
}

impl Service {
    /// A service planning for vehicle `params` with `settings`.
    pub fn new(
        params: VehicleParams,
        settings: crate::planner::PlannerSettings,
    ) -> Result<Self, ServiceError> {
        let planner = Planner::new(params, settings.clone())?;
        Ok(Self {
            base: params,
            settings,
            planner,
            predictor: crate::predict::Predictor::new(crate::predict::GpParams::default())?,
            last_t: None,
            last_lanes: 0,
            road: None,
        })
    }

    /// Answers one request.
    pub fn handle(&mut self, req: &Request) -> Result<Response, RequestError> {
        self.handle_with_plan(req).map(|(r, _)| r)
    }

    /// Answers one request, also returning the plan behind the response.
    pub fn handle_with_plan(&mut self, req: &Request) -> Result<(Response, Plan), RequestError> {
        req.validate()?;
        let mut p = self.base;
        if let Some(l) = req.ego.length {
            p.length = l;
        }
        if let Some(w) = req.ego.width {
            p.width = w;
        }
        if p != *self.planner.params() {
            self.planner = Planner::new(p, self.settings.clone())?;
            self.predictor.reset();
        } else if req.reset
            || self.last_t.is_some_and(|t| req.t <= t)
            || req.road.lanes.len() != self.last_lanes
        {
            self.planner.reset();
            self.predictor.reset();
        }
        self.last_t = Some(req.t);
        self.last_lanes = req.road.lanes.len();
        let road = req.road();
        let fs = &self.settings.formulation;
        let (observed, left_out) = req.considered(MAX_VEHICLES_PER_LANE);
        // A road with a reference line, lane ends or a route (SPEC §14): the vehicles are
        // predicted in road coordinates and the planner plans in the road's frame.
        if req.road.is_plain() {
            self.road = None;
        } else if self.road.as_ref().is_none_or(|r| r.0 != req.road) {
            let (g, route) = req.road.geometry()?;
            let frame = crate::planner::frame::RoadFrame::new(g)
                .map_err(|e| RequestError::Malformed(e.to_string()))?;
            self.road = Some((req.road.clone(), frame, route));
        }
        let frame = self.road.as_ref().map(|r| &r.1);
        let observed = match frame {
            None => observed,
            Some(f) => observed.iter().map(|v| f.observed_to_frame(v)).collect(),
        };
        self.predictor.observe(req.t, &observed);
        let mut preds = self.predictor.predict(fs.n, fs.dt);
        if preds.len() != observed.len() {
            // A vehicle the predictor could not use (it skips unusable samples) is predicted
            // at constant velocity, so that every vehicle of the request is planned around.
            let have: Vec<u64> = preds.iter().map(|o| o.id).collect();
            let missing: Vec<_> = observed
                .iter()
                .filter(|v| !have.contains(&v.id))
                .copied()
                .collect();
            preds.extend(predict(&missing, fs.n, fs.dt));
        }
        if let Some(f) = frame {
            preds = preds.iter().map(|o| f.prediction_to_world(o)).collect();
        }
        let scene = Scene {
            t: req.t,
            road: &road,
            ego: req.ego_state(&p),
            a_prev: req.ego.accel,
            obstacles: &preds,
            desired_speed: req.desired_speed,
            route_lane: req.target_lane,
        };
        let plan = match &self.road {
            None => self.planner.plan(&scene)?,
            Some((_, frame, route)) => crate::planner::frame::InRoadFrame::new(
                &mut self.planner,
                frame.road().clone(),
                p,
                &self.settings,
            )
            .and_then(|f| f.with_route(*route))
            .and_then(|mut f| crate::planner::MotionPlanner::plan(&mut f, &scene))?,
        };
        let mut warnings: Vec<String> = req
            .extra
            .keys()
            .map(|k| format!("unknown field `{k}` ignored"))
            .collect();
        if left_out > 0 {
            warnings.push(format!(
                "{left_out} of the {} vehicles were not considered: at most {MAX_VEHICLES_PER_LANE} per lane, the nearest to the ego",
                req.vehicles.len()
            ));
        }
        let mut response = Response::from_plan(&plan, &p, warnings);
        response.vehicles_considered = observed.len();
        Ok((response, plan))
    }

    /// Answers one line of the protocol with one line (no trailing newline): the response,
    /// or `{"error": "..."}`.
    pub fn handle_line(&mut self, line: &str) -> String {
        let answer = Request::parse(line).and_then(|r| self.handle(&r));
        match answer {
            Ok(r) => serde_json::to_string(&r)
                .unwrap_or_else(|e| error_line(&format!("cannot encode the response: {e}"))),
            Err(e) => error_line(&e.to_string()),
        }
    }
}

/// `{"error": msg}` as one line.
pub fn error_line(msg: &str) -> String {
    serde_json::json!({ "error": msg }).to_string()
}
