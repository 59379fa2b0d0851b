//! Scenario files: everything one closed-loop run is made of, in TOML (or JSON, the same
//! fields). Every field is documented on its struct; an example with every field:
//!
//! ```toml
//! name = "s1"                 # free text, used in reports
//! seed = 0                    # seeds anything random in the run (none of the built-in parts are)
//! duration_s = 20.0           # simulated time limit [s]
//! desired_speed = 30.0        # the ego's desired speed [m/s]
//! route_lane = 0              # optional: the lane the route demands (index from the right)
//! end_x = 3000.0              # optional: the run ends when the ego's centre passes this x [m]
//!                             # (with a road.reference: this station)
//!
//! [road]                      # straight, along +x (without `reference`)
//! length = 3000.0             # [m]; vehicles beyond it leave the simulation
//! lanes = [{ center = 2.0, width = 4.0 }, { center = 6.0, width = 4.0 }]   # from the right
//! # optional (SPEC §14): reference = [[0.0, 0.0], [1000.0, 0.0], [2000.0, 150.0], ...] is the
//! # reference line (lane centres are then offsets to its left, `length` its length or less);
//! # a lane may have `start` and `end` stations; route = { lane = 0, by_station = 2500.0 }
//! # demands a lane by a station (an exit). Vehicle and ego x, y stay world coordinates.
//!
//! [ego]                       # rectangle centre, speed along the heading
//! x = 20.0
//! y = 6.0
//! speed = 30.0
//! heading = 0.0               # optional, default 0
//!
//! [[vehicles]]                # one table per traffic vehicle
//! id = 1                      # unique, not 0 (the ego's)
//! x = 5.0                     # rectangle centre [m]
//! y = 2.0
//! speed = 23.0                # initial speed [m/s]
//! desired_speed = 23.0        # optional, default: the initial speed
//! length = 4.8                # optional, default 4.8 m
//! width = 1.9                 # optional, default 1.9 m
//! behaviour = "cruise"        # optional: "cruise" (default) or "idm", see `Behaviour`
//!
//! [traffic]                   # optional, defaults shown
//! following_range_m = 50.0    # cruising cars follow (IDM) when closer than this to their leader
//! mobil = false               # MOBIL lane changes for traffic
//! idm = { time_headway_s = 1.5, min_gap_m = 2.0, max_accel = 1.0, comfort_decel = 2.0, exponent = 4.0 }
//! mobil_params = { politeness = 0.3, threshold = 0.2, safe_decel = 3.0, min_interval_s = 5.0 }
//!
//! [sim]                       # optional, defaults shown
//! step_s = 0.1                # simulation step: traffic, perception and the trace [s]
//! control_step_s = 0.01       # the ego's tracking controller and plant integration step [s]
//! replan_period_s = 0.1       # planning period (a multiple of step_s) [s]
//! perception_ahead_m = 300.0  # vehicles this far ahead of the ego are observed [m]
//! perception_behind_m = 100.0 # and this far behind [m]
//! tyre = "linear"             # the plant's tyres: "linear" (the planner's model) or "fiala"
//! mu = 1.0                    # friction coefficient of the "fiala" tyre
//! ```
//!
//! Unknown keys are errors naming the key. [`Scenario::validate`] names the field and value of
//! anything else that is wrong: a negative speed, a car off the road, two cars overlapping,
//! a repeated id.

use serde::{Deserialize, Serialize};

use crate::geometry::Rect;
use crate::scene::generate::SplitMix64;
use crate::scene::idm::IdmParams;
use crate::scene::{Lane, Road};

/// One lane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneSpec {
    /// Centre line y \[m\] (with a reference line: the offset to its left).
    pub center: f64,
    /// Width \[m\].
    pub width: f64,
    /// Station where the lane begins; absent: before the road \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
    /// Station where the lane ends; absent: after the road \[m\]. A lane without a start
    /// is an exit lane (it leaves the road there; its cars take the exit), one with a start
    /// an on-ramp whose cars merge into the lane beside it before the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<f64>,
}

/// The road: straight along +x, or along a reference line (SPEC §14).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSpec {
    /// Length \[m\] (with a reference line: stations beyond it leave the simulation).
    pub length: f64,
    /// Lanes from the right.
    pub lanes: Vec<LaneSpec>,
    /// Points of the reference line `[[x, y], ...]`; absent: along +x through the origin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<[f64; 2]>>,
    /// A route demand "lane k by station s".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route: Option<crate::road::spec::RouteDemandSpec>,
}

impl RoadSpec {
    /// Whether this is the straight road of the first round: no reference line, no lane
    /// starts or ends, no route demand (run exactly as before).
    pub fn is_plain(&self) -> bool {
        self.reference.is_none()
            && self.route.is_none()
            && self
                .lanes
                .iter()
                .all(|l| l.start.is_none() && l.end.is_none())
    }

    /// The road model and its route demand.
    ///
    /// # Errors
    /// A field of the road, named `road.…`.
    pub fn geometry(
        &self,
    ) -> Result<(crate::road::Road, Option<crate::road::RouteDemand>), ScenarioError> {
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
        spec.build("road", self.length).map_err(|e| match e {
            crate::road::RoadError::Invalid {
                field,
                value,
                requirement,
            } => ScenarioError::Road {
                field,
                value,
                requirement,
            },
        })
    }
}

/// The ego's initial state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoSpec {
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Speed along the heading \[m/s\].
    pub speed: f64,
    /// Heading \[rad\].
    #[serde(default)]
    pub heading: f64,
}

/// How a traffic vehicle drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Behaviour {
    /// Constant speed at its desired speed; the IDM when closer than
    /// [`TrafficSpec::following_range_m`] behind the vehicle ahead in its lane, the ego
    /// included (SPEC §7).
    #[default]
    Cruise,
    /// The IDM at all times.
    Idm,
}

/// One traffic vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// Identifier (unique, not 0).
    pub id: u64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Initial speed \[m/s\].
    pub speed: f64,
    /// Desired speed \[m/s\]; the initial speed when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub desired_speed: Option<f64>,
    /// Length \[m\].
    #[serde(default = "default_length")]
    pub length: f64,
    /// Width \[m\].
    #[serde(default = "default_width")]
    pub width: f64,
    /// Behaviour.
    #[serde(default)]
    pub behaviour: Behaviour,
}

fn default_length() -> f64 {
    4.8
}
fn default_width() -> f64 {
    1.9
}

/// MOBIL lane-change parameters (Kesting, Treiber, Helbing 2007). Defaults: politeness 0.3,
/// threshold 0.2 m/s², safe deceleration 3 m/s² for the new follower, at most one change
/// per car per 5 s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MobilParams {
    /// Politeness factor p.
    pub politeness: f64,
    /// Advantage threshold Δa_th \[m/s²\].
    pub threshold: f64,
    /// Largest deceleration imposed on the new follower, b_safe \[m/s²\].
    pub safe_decel: f64,
    /// Shortest time between two changes of one car \[s\].
    pub min_interval_s: f64,
}

impl Default for MobilParams {
    fn default() -> Self {
        Self {
            politeness: 0.3,
            threshold: 0.2,
            safe_decel: 3.0,
            min_interval_s: 5.0,
        }
    }
}

/// Traffic behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrafficSpec {
    /// A cruising car follows its leader when the gap is below this \[m\]. Default 50 (SPEC §7).
    pub following_range_m: f64,
    /// MOBIL lane changes. Default false (off in E2).
    pub mobil: bool,
    /// Car following.
    pub idm: IdmParams,
    /// Lane changing.
    pub mobil_params: MobilParams,
}

impl Default for TrafficSpec {
    fn default() -> Self {
        Self {
            following_range_m: 50.0,
            mobil: false,
            idm: IdmParams::default(),
            mobil_params: MobilParams::default(),
        }
    }
}

/// The plant's tyre model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TyreSpec {
    /// Linear tyres: the planner's own model.
    #[default]
    Linear,
    /// Fiala's saturating tyre with friction coefficient `mu` (model mismatch).
    Fiala,
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSpec {
    /// Simulation step: traffic, perception and the trace \[s\]. Default 0.1.
    pub step_s: f64,
    /// The ego's controller and plant step \[s\]. Default 0.01.
    pub control_step_s: f64,
    /// Planning period \[s\], a multiple of `step_s`. Default 0.1 (10 Hz).
    pub replan_period_s: f64,
    /// Perception range ahead of the ego \[m\]. Default 300.
    pub perception_ahead_m: f64,
    /// Perception range behind the ego \[m\]. Default 100.
    pub perception_behind_m: f64,
    /// Tyre model of the plant. Default linear.
    pub tyre: TyreSpec,
    /// Friction coefficient of the Fiala tyre. Default 1.0.
    pub mu: f64,
}

impl Default for SimSpec {
    fn default() -> Self {
        Self {
            step_s: 0.1,
            control_step_s: 0.01,
            replan_period_s: 0.1,
            perception_ahead_m: 300.0,
            perception_behind_m: 100.0,
            tyre: TyreSpec::Linear,
            mu: 1.0,
        }
    }
}

/// A closed-loop scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Seed of anything random in the run.
    #[serde(default)]
    pub seed: u64,
    /// Simulated time limit \[s\].
    pub duration_s: f64,
    /// The ego's desired speed \[m/s\].
    pub desired_speed: f64,
    /// The lane the route demands.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route_lane: Option<usize>,
    /// The run ends when the ego passes this x \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_x: Option<f64>,
    /// The road.
    pub road: RoadSpec,
    /// The ego.
    pub ego: EgoSpec,
    /// Traffic vehicles.
    #[serde(default)]
    pub vehicles: Vec<VehicleSpec>,
    /// Traffic behaviour.
    #[serde(default)]
    pub traffic: TrafficSpec,
    /// Simulation settings.
    #[serde(default)]
    pub sim: SimSpec,
    /// Injected faults ([`crate::sim::faults`]); none by default.
    #[serde(
        default,
        skip_serializing_if = "crate::sim::faults::FaultSpec::is_empty"
    )]
    pub faults: crate::sim::faults::FaultSpec,
}

/// A scenario that cannot be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// Not TOML/JSON, or an unknown or missing key.
    #[error("{0}")]
    Parse(String),
    /// A field is out of range.
    #[error("invalid {field} = {value}: {requirement}")]
    Invalid {
        /// The field.
        field: String,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: String,
    },
    /// The road's geometry is invalid.
    #[error("invalid {field} = {value}: {requirement}")]
    Road {
        /// The field, e.g. `road.reference[3]`.
        field: String,
        /// Its value as written.
        value: String,
        /// What it must satisfy.
        requirement: String,
    },
    /// Two vehicles overlap at the start.
    #[error("{a} overlaps {b} at the start")]
    Overlap {
        /// One.
        a: String,
        /// The other.
        b: String,
    },
    /// An id is used twice (or is the ego's 0).
    #[error("vehicles[{index}].id = {id} is already used (ids are unique and 0 is the ego)")]
    DuplicateId {
        /// Position in `vehicles`.
        index: usize,
        /// The id.
        id: u64,
    },
    /// The file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

fn invalid(field: impl Into<String>, value: f64, requirement: &str) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        value,
        requirement: requirement.into(),
    }
}

fn positive(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, v, "must be positive and finite"))
    }
}

fn finite(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, v, "must be finite"))
    }
}

fn speed(field: &str, v: f64) -> Result<(), ScenarioError> {
    if (0.0..100.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, v, "must lie in [0, 100) m/s"))
    }
}

impl Scenario {
    /// Parses TOML and validates.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let s: Self = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Parses JSON and validates.
    pub fn from_json(text: &str) -> Result<Self, ScenarioError> {
        let s: Self =
            serde_json::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Reads a `.toml` or `.json` file.
    pub fn load(path: &std::path::Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let parsed = if path.extension().is_some_and(|e| e == "json") {
            Self::from_json(&text)
        } else {
            Self::from_toml(&text)
        };
        parsed.map_err(|e| match e {
            ScenarioError::Parse(m) => ScenarioError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The TOML text of this scenario (loads back to an equal scenario).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Writes the scenario atomically as TOML (or JSON for a `.json` path).
    pub fn save(&self, path: &std::path::Path) -> Result<(), ScenarioError> {
        let text = if path.extension().is_some_and(|e| e == "json") {
            serde_json::to_string_pretty(self).unwrap_or_default()
        } else {
            self.to_toml()
        };
        crate::io::write_atomic(path, text.as_bytes()).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })
    }

    /// The road as the planner sees it.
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

    /// Checks every field; errors name the field and value.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        positive("duration_s", self.duration_s)?;
        if self.duration_s > 3600.0 {
            return Err(invalid(
                "duration_s",
                self.duration_s,
                "must be at most 3600 s",
            ));
        }
        if !(self.desired_speed > 0.0 && self.desired_speed <= 60.0) {
            return Err(invalid(
                "desired_speed",
                self.desired_speed,
                "must lie in (0, 60] m/s",
            ));
        }
        positive("road.length", self.road.length)?;
        if self.road.lanes.is_empty() {
            return Err(invalid("road.lanes", 0.0, "needs at least one lane"));
        }
        for (i, l) in self.road.lanes.iter().enumerate() {
            finite(&format!("road.lanes[{i}].center"), l.center)?;
            if !(l.width > 1.0 && l.width < 10.0) {
                return Err(invalid(
                    format!("road.lanes[{i}].width"),
                    l.width,
                    "must lie in (1, 10) m",
                ));
            }
        }
        if let Some(r) = self.route_lane {
            if r >= self.road.lanes.len() {
                return Err(invalid(
                    "route_lane",
                    r as f64,
                    &format!("must be a lane index below {}", self.road.lanes.len()),
                ));
            }
        }
        let e = &self.ego;
        finite("ego.x", e.x)?;
        finite("ego.y", e.y)?;
        let general = if self.road.is_plain() {
            None
        } else {
            let (road, _) = self.road.geometry()?;
            Some(road)
        };
        if let Some(x) = self.end_x {
            finite("end_x", x)?;
            let ego_s = general
                .as_ref()
                .map_or(self.ego.x, |r| r.to_frenet([e.x, e.y]).s);
            if x <= ego_s {
                return Err(invalid("end_x", x, "must lie ahead of the ego"));
            }
        }
        finite("ego.heading", e.heading)?;
        let rel_heading = general.as_ref().map_or(e.heading, |g| {
            let psi = g.reference().point(g.to_frenet([e.x, e.y]).s).heading;
            e.heading - psi
        });
        if rel_heading.abs() > 0.5 {
            return Err(invalid(
                "ego.heading",
                e.heading,
                "must lie within ±0.5 rad of the road",
            ));
        }
        speed("ego.speed", e.speed)?;
        let vx_max = crate::vehicle::VehicleParams::default().vx_max;
        if e.speed > vx_max {
            // the planner refuses a faster ego: the run would stop at its first cycle
            return Err(invalid(
                "ego.speed",
                e.speed,
                &format!("must be at most the planner's vx_max = {vx_max} m/s"),
            ));
        }
        let t = &self.traffic;
        positive("traffic.following_range_m", t.following_range_m)?;
        for (f, v) in t.idm.fields() {
            positive(&format!("traffic.idm.{f}"), v)?;
        }
        positive("traffic.mobil_params.safe_decel", t.mobil_params.safe_decel)?;
        finite("traffic.mobil_params.politeness", t.mobil_params.politeness)?;
        finite("traffic.mobil_params.threshold", t.mobil_params.threshold)?;
        finite(
            "traffic.mobil_params.min_interval_s",
            t.mobil_params.min_interval_s,
        )?;
        let s = &self.sim;
        positive("sim.step_s", s.step_s)?;
        positive("sim.control_step_s", s.control_step_s)?;
        positive("sim.replan_period_s", s.replan_period_s)?;
        // Bounded work: at most 3600 s / 1 ms steps and 10 plant steps of at least 0.1 ms
        // each per millisecond. Without the lower bounds a control step of 5e-324 s passed
        // (the ratio below was infinite, and the whole-steps test NaN) and the run never ended.
        if !(1e-3..=1.0).contains(&s.step_s) {
            return Err(invalid("sim.step_s", s.step_s, "must lie in [0.001, 1] s"));
        }
        if s.control_step_s < 1e-4 {
            return Err(invalid(
                "sim.control_step_s",
                s.control_step_s,
                "must be at least 0.0001 s",
            ));
        }
        let ratio = s.step_s / s.control_step_s;
        let whole = (ratio - ratio.round()).abs() <= 1e-9; // false for NaN
        if s.control_step_s > s.step_s || !whole {
            return Err(invalid(
                "sim.control_step_s",
                s.control_step_s,
                "must divide sim.step_s into whole steps",
            ));
        }
        let ratio = s.replan_period_s / s.step_s;
        let whole = ratio >= 1.0 - 1e-9 && (ratio - ratio.round()).abs() <= 1e-9;
        if !whole {
            return Err(invalid(
                "sim.replan_period_s",
                s.replan_period_s,
                "must be a whole multiple of sim.step_s",
            ));
        }
        positive("sim.perception_ahead_m", s.perception_ahead_m)?;
        positive("sim.perception_behind_m", s.perception_behind_m)?;
        positive("sim.mu", s.mu)?;
        self.faults.validate()?;

        let road = self.road();
        let plain_edges = road.edges();
        // The rectangle in road coordinates (the identity on the plain road; the heading
        // relative to the road) and the edges at its station (NaN where no lane exists).
        let on_road = |r: Rect| -> (Rect, f64, f64) {
            match &general {
                None => (r, plain_edges.y_min, plain_edges.y_max),
                Some(g) => {
                    let f = g.to_frenet([r.cx, r.cy]);
                    let psi = g.reference().point(f.s).heading;
                    let (lo, hi) = g.edges_at(f.s).unwrap_or((f64::NAN, f64::NAN));
                    let rr = Rect {
                        cx: f.s,
                        cy: f.d,
                        heading: r.heading - psi,
                        ..r
                    };
                    (rr, lo, hi)
                }
            }
        };
        let ego_size = crate::vehicle::VehicleParams::default();
        let (ego_rect, y_min, y_max) = on_road(Rect {
            cx: e.x,
            cy: e.y,
            heading: e.heading,
            length: ego_size.length,
            width: ego_size.width,
        });
        let (lo, hi) = ego_rect.y_extent();
        // Written so that NaN edges fail too.
        if !(lo >= y_min && hi <= y_max) {
            return Err(invalid("ego.y", e.y, "puts the ego off the road"));
        }
        let mut rects = vec![("the ego".to_string(), ego_rect)];
        let mut ids = std::collections::BTreeSet::new();
        for (i, v) in self.vehicles.iter().enumerate() {
            let name = |f: &str| format!("vehicles[{i}].{f}");
            if v.id == 0 || !ids.insert(v.id) {
                return Err(ScenarioError::DuplicateId { index: i, id: v.id });
            }
            finite(&name("x"), v.x)?;
            finite(&name("y"), v.y)?;
            speed(&name("speed"), v.speed)?;
            if let Some(d) = v.desired_speed {
                speed(&name("desired_speed"), d)?;
            }
            for (f, x) in [("length", v.length), ("width", v.width)] {
                if !(x > 0.5 && x < 30.0) {
                    return Err(invalid(name(f), x, "must lie in (0.5, 30) m"));
                }
            }
            // Traffic drives along its lane: heading 0 relative to the road.
            let (r, y_min, y_max) = on_road(Rect {
                cx: v.x,
                cy: v.y,
                heading: 0.0,
                length: v.length,
                width: v.width,
            });
            let r = Rect { heading: 0.0, ..r };
            let (lo, hi) = r.y_extent();
            if !(lo >= y_min && hi <= y_max) {
                return Err(invalid(name("y"), v.y, "puts the vehicle off the road"));
            }
            rects.push((format!("vehicles[{i}] (id {})", v.id), r));
        }
        for i in 0..rects.len() {
            for j in i + 1..rects.len() {
                if rects[i].1.overlaps(&rects[j].1) {
                    return Err(ScenarioError::Overlap {
                        a: rects[j].0.clone(),
                        b: rects[i].0.clone(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The paper's S1 in closed loop (SPEC §7): the scene of
    /// [`crate::scene::scenarios::s1`], 20 s, traffic cruising (and following under 50 m).
    pub fn s1() -> Self {
        let car = |id: u64, x: f64, y: f64, speed: f64| VehicleSpec {
            id,
            x,
            y,
            speed,
            desired_speed: None,
            length: 4.8,
            width: 1.9,
            behaviour: Behaviour::Cruise,
        };
        Self {
            name: "s1".into(),
            seed: 0,
            duration_s: 20.0,
            desired_speed: 30.0,
            route_lane: Some(0),
            end_x: None,
            road: two_lane(1000.0),
            ego: EgoSpec {
                x: 20.0,
                y: 6.0,
                speed: 30.0,
                heading: 0.0,
            },
            vehicles: vec![
                car(1, 5.0, 2.0, 23.0),
                car(2, 100.0, 2.0, 25.0),
                car(3, 70.0, 6.0, 30.0),
            ],
            traffic: TrafficSpec::default(),
            sim: SimSpec::default(),
            faults: Default::default(),
        }
    }

    /// The paper's E2 (SPEC §7): a 3000 m two-lane road, 20 cars per lane with spacings
    /// uniform in 50–150 m (bumper to bumper) starting ahead of the ego, left-lane speeds
    /// uniform in 70–100 km/h, right-lane 90–120 km/h, cruising with following under 50 m and
    /// no lane changes; the ego at x = 0 in the right lane at 25 m/s, desired speed 120 km/h,
    /// until it passes x = 3000 m (at most 400 s).
    pub fn e2(seed: u64) -> Self {
        let mut rng = SplitMix64(seed ^ 0xE2E2_0000);
        let road = two_lane(3000.0);
        let mut vehicles = Vec::with_capacity(40);
        let kmh = 1.0 / 3.6;
        for (lane, (lo, hi)) in [(0usize, (90.0, 120.0)), (1, (70.0, 100.0))] {
            let y = road.lanes[lane].center;
            // The first car's rear bumper is a spacing ahead of the ego's front bumper.
            let mut front = 2.4;
            for _ in 0..20 {
                // Millimetres and mm/s: short decimals, so the TOML text loads back exactly.
                let gap = rng.uniform(50.0, 150.0);
                let x = ((front + gap + 2.4) * 1e3).round() / 1e3;
                front = x + 2.4;
                let speed = (rng.uniform(lo, hi) * kmh * 1e3).round() / 1e3;
                vehicles.push(VehicleSpec {
                    id: vehicles.len() as u64 + 1,
                    x,
                    y,
                    speed,
                    desired_speed: None,
                    length: 4.8,
                    width: 1.9,
                    behaviour: Behaviour::Cruise,
                });
            }
        }
        Self {
            name: format!("e2-seed{seed}"),
            seed,
            duration_s: 400.0,
            desired_speed: 120.0 * kmh,
            route_lane: None,
            end_x: Some(3000.0),
            road,
            ego: EgoSpec {
                x: 0.0,
                y: 2.0,
                speed: 25.0,
                heading: 0.0,
            },
            vehicles,
            traffic: TrafficSpec::default(),
            sim: SimSpec::default(),
            faults: Default::default(),
        }
    }
}

/// The built-in scenarios' names (`--builtin`), SPEC §7 and §14.
pub const BUILTIN_NAMES: [&str; 5] = ["s1", "e2", "e2-curved", "e2-3lane", "exit"];

impl Scenario {
    /// A built-in scenario by name ([`BUILTIN_NAMES`]; `s1` ignores the seed), or `None`.
    pub fn builtin(name: &str, seed: u64) -> Option<Self> {
        Some(match name {
            "s1" => Self::s1(),
            "e2" => Self::e2(seed),
            "e2-curved" => Self::e2_curved(seed),
            "e2-3lane" => Self::e2_3lane(seed),
            "exit" => Self::exit(seed),
            _ => return None,
        })
    }

    /// `e2-curved` (SPEC §14): E2's road bent ([`crate::road::builtin::e2_curved`]: bends
    /// down to 400 m radius, same length), E2's traffic generated along its lanes (the same
    /// stations, offsets and speeds as E2 of the same seed), written in world coordinates;
    /// the run ends at station 3000 m.
    pub fn e2_curved(seed: u64) -> Self {
        let mut s = Self::e2(seed);
        s.name = format!("e2-curved-seed{seed}");
        let points = crate::road::builtin::integrate_curve(
            crate::road::builtin::e2_curved_curvature,
            crate::road::builtin::LENGTH,
            10.0,
        );
        // Millimetres, so the file loads back exactly.
        let points: Vec<[f64; 2]> = points
            .iter()
            .map(|p| [(p[0] * 1e3).round() / 1e3, (p[1] * 1e3).round() / 1e3])
            .collect();
        s.road.reference = Some(points);
        let (road, _) = s.road.geometry().expect("a valid built-in road");
        place_on(&road, &mut s);
        s
    }

    /// `e2-3lane` (SPEC §14): E2 on three 4 m lanes (centres y = 2, 6, 10), 20 cars per lane;
    /// right lane 90–120 km/h, middle 70–100 km/h (E2's two lanes), the third (left)
    /// 100–130 km/h.
    pub fn e2_3lane(seed: u64) -> Self {
        let kmh = 1.0 / 3.6;
        let lanes = [(2.0, 90.0, 120.0), (6.0, 70.0, 100.0), (10.0, 100.0, 130.0)];
        let mut s = Self::e2(seed);
        s.name = format!("e2-3lane-seed{seed}");
        s.road.lanes = lanes.iter().map(|&(c, _, _)| lane(c)).collect();
        s.vehicles = generate_lanes(
            SplitMix64(seed ^ 0xE2E3_0000),
            &lanes.map(|(c, lo, hi)| (c, lo * kmh, hi * kmh, 20, 50.0, 150.0)),
        );
        s
    }

    /// `exit` (SPEC §14): three 4 m lanes along +x; the rightmost is an exit lane that leaves
    /// the road at station 2700 m, and the route demands it by station 2500 m
    /// ([`crate::road::builtin::exit`]). Dense traffic in it (30 cars 40–100 m apart, bumper
    /// to bumper, 80–100 km/h: denser than E2's 50–150 m, but with gaps a planner that keeps
    /// a time gap to both its new leader and follower can merge into; at 15–45 m the ego
    /// found none in seed 0 and stayed in the middle lane), 20 cars in each other lane (middle 90–120 km/h, left
    /// 100–130 km/h, 50–150 m apart). The ego starts in the left lane at 25 m/s, desired
    /// speed 120 km/h; the run ends at station 2600 m.
    pub fn exit(seed: u64) -> Self {
        let kmh = 1.0 / 3.6;
        let mut s = Self::e2(seed);
        s.name = format!("exit-seed{seed}");
        s.road.lanes = [2.0, 6.0, 10.0].map(lane).to_vec();
        s.road.lanes[0].end = Some(crate::road::builtin::EXIT_LANE_END);
        s.road.route = Some(crate::road::spec::RouteDemandSpec {
            lane: 0,
            by_station: crate::road::builtin::EXIT_STATION,
        });
        s.vehicles = generate_lanes(
            SplitMix64(seed ^ 0xE717_0000),
            &[
                (2.0, 80.0 * kmh, 100.0 * kmh, 30, 40.0, 100.0),
                (6.0, 90.0 * kmh, 120.0 * kmh, 20, 50.0, 150.0),
                (10.0, 100.0 * kmh, 130.0 * kmh, 20, 50.0, 150.0),
            ],
        );
        s.ego.y = 10.0;
        s.end_x = Some(2600.0);
        s
    }
}

fn lane(center: f64) -> LaneSpec {
    LaneSpec {
        center,
        width: 4.0,
        start: None,
        end: None,
    }
}

/// Cars per lane `(centre, v_lo, v_hi, count, gap_lo, gap_hi)`: the first car's rear bumper
/// a gap ahead of the ego's front bumper (the ego's centre at x = 0), gaps and speeds uniform,
/// in millimetres and mm/s.
fn generate_lanes(
    mut rng: SplitMix64,
    lanes: &[(f64, f64, f64, usize, f64, f64)],
) -> Vec<VehicleSpec> {
    let mut vehicles = Vec::new();
    for &(y, lo, hi, count, g_lo, g_hi) in lanes {
        let mut front = 2.4;
        for _ in 0..count {
            let gap = rng.uniform(g_lo, g_hi);
            let x = ((front + gap + 2.4) * 1e3).round() / 1e3;
            front = x + 2.4;
            let speed = (rng.uniform(lo, hi) * 1e3).round() / 1e3;
            vehicles.push(VehicleSpec {
                id: vehicles.len() as u64 + 1,
                x,
                y,
                speed,
                desired_speed: None,
                length: 4.8,
                width: 1.9,
                behaviour: Behaviour::Cruise,
            });
        }
    }
    vehicles
}

/// Moves the scenario's ego and vehicles, written as stations and offsets, to the world
/// points of `road` (millimetres), heading along the road.
fn place_on(road: &crate::road::Road, s: &mut Scenario) {
    let world = |x: f64, y: f64| {
        let w = road.to_world(crate::road::Frenet { s: x, d: y });
        [(w[0] * 1e3).round() / 1e3, (w[1] * 1e3).round() / 1e3]
    };
    let e = world(s.ego.x, s.ego.y);
    s.ego.heading = road.reference().point(s.ego.x).heading;
    s.ego.x = e[0];
    s.ego.y = e[1];
    for v in &mut s.vehicles {
        let w = world(v.x, v.y);
        v.x = w[0];
        v.y = w[1];
    }
}

fn two_lane(length: f64) -> RoadSpec {
    RoadSpec {
        length,
        lanes: vec![
            LaneSpec {
                center: 2.0,
                width: 4.0,
                start: None,
                end: None,
            },
            LaneSpec {
                center: 6.0,
                width: 4.0,
                start: None,
                end: None,
            },
        ],
        reference: None,
        route: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_scenarios_are_valid_and_round_trip() {
        for s in [Scenario::s1(), Scenario::e2(0), Scenario::e2(17)] {
            s.validate().unwrap();
            let back = Scenario::from_toml(&s.to_toml()).unwrap();
            assert_eq!(back, s);
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(Scenario::from_json(&json).unwrap(), s);
        }
        let e2 = Scenario::e2(3);
        assert_eq!(e2.vehicles.len(), 40);
        assert!(e2.vehicles.iter().all(|v| v.x > e2.ego.x));
        assert_ne!(Scenario::e2(3), Scenario::e2(4));
    }

    #[test]
    fn the_module_doc_example_loads() {
        let doc = include_str!("scenario.rs");
        let start = doc.find("//! ```toml\n").unwrap() + 12;
        let end = start + doc[start..].find("//! ```").unwrap();
        let text: String = doc[start..end]
            .lines()
            .map(|l| {
                l.strip_prefix("//! ")
                    .or(l.strip_prefix("//!"))
                    .unwrap_or(l)
            })
            .collect::<Vec<_>>()
            .join("\n");
        let s = Scenario::from_toml(&text).unwrap();
        assert_eq!(s.vehicles.len(), 1);
        assert_eq!(s.end_x, Some(3000.0));
    }

    #[test]
    fn errors_name_the_field_and_value() {
        let base = Scenario::s1().to_toml();
        let cases = [
            (
                base.replace("speed = 30.0\nheading", "speed = -3.0\nheading"),
                "ego.speed = -3",
            ),
            (
                base.replacen("y = 2.0", "y = 7.5", 1),
                "vehicles[0].y = 7.5",
            ),
            (base.replacen("x = 100.0", "x = 7.0", 1), "overlaps"),
            (base.replacen("id = 2", "id = 1", 1), "vehicles[1].id = 1"),
            (
                base.replace("duration_s = 20.0", "duration_s = 20.0\nbogus = 1"),
                "bogus",
            ),
            (
                base.replace("duration_s = 20.0", "duration_s = 0.0"),
                "duration_s = 0",
            ),
        ];
        for (text, want) in cases {
            let e = Scenario::from_toml(&text).expect_err(want).to_string();
            assert!(e.contains(want), "want {want:?} in {e:?}");
        }
    }
}
