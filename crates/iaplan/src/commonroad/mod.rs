//! CommonRoad scenarios (SPEC §15): reading the XML of the 2018b and 2020a formats into
//! plain types ([`Scenario`]), joining its lanelets into §14 roads ([`join`]), running a
//! planning problem in closed loop ([`run_problem`], [`closed_loop`], in the planner's frame
//! of [`frame`]) and writing its solution ([`solution`]).
//!
//! What is read: the root's `commonRoadVersion` (`2018b` or `2020a`), `benchmarkID` and
//! `timeStepSize`; every `lanelet` (left and right bound polylines, predecessors,
//! successors, left and right neighbours with their driving direction, the 2018b
//! `speedLimit`); obstacles — 2018b `<obstacle>` with `<role>static|dynamic</role>`, 2020a
//! `<staticObstacle>` and `<dynamicObstacle>` — with a rectangle shape, an initial state and
//! (dynamic) a recorded trajectory; planning problems with an initial state and goal states
//! (time interval, and optionally position shapes or lanelets, orientation and velocity
//! intervals). States carry `position`, `orientation`, `time`, `velocity`, `acceleration`,
//! `yawRate`, `slipAngle` and `steeringAngle`, each `exact` or an interval.
//!
//! Read and set aside, because they do not change where a car may drive (each is noted in
//! [`Scenario::notes`]): `location`, `scenarioTags`, a bound's `lineMarking`, `laneletType`,
//! `userOneWay`, `userBidirectional`, `trafficSign` and `trafficSignRef`, an obstacle's
//! signal states, a point's `z`.
//!
//! Everything else is an error naming the element, its id and its line
//! ([`CommonRoadError::Element`]): an unknown element, a traffic light, intersection or stop
//! line (rules the closed loop cannot honour), an occupancy set or probability distribution
//! instead of a trajectory, an obstacle shape other than one centred rectangle, a lanelet
//! without one of its bounds, a reference to a lanelet that does not exist, a missing or
//! malformed number.

pub mod closed_loop;
pub mod frame;
pub mod join;
mod parse;
pub mod solution;

pub use join::{join, JoinedRoad, RoadNetwork};
pub use parse::parse;

use crate::geometry::Rect;
use closed_loop::{goal_holds, lanelet_polygon, on_road, LoopResult, LoopSettings};
use frame::{LocalProjection, RoadFrame};
use solution::{KsResimulation, KsVehicle};

use std::path::Path;

/// What went wrong reading a CommonRoad file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommonRoadError {
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// Not well-formed XML.
    #[error("not well-formed XML: {0}")]
    Xml(String),
    /// An element the importer cannot use, or a wrong value in it.
    #[error("{element} (line {line}): {message}")]
    Element {
        /// Where: the top-level element with its id, then the path inside it, e.g.
        /// `lanelet 31 > leftBound > point[2] > x`.
        element: String,
        /// Line in the file (1-based).
        line: u32,
        /// What is wrong.
        message: String,
    },
    /// The lanelets cannot be joined into roads.
    #[error("joining the lanelets into roads: {0}")]
    Join(String),
}

/// The two formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    /// `commonRoadVersion="2018b"`.
    V2018b,
    /// `commonRoadVersion="2020a"`.
    V2020a,
}

/// A number given `exact`ly or as an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// `<exact>v</exact>`.
    Exact(f64),
    /// `<intervalStart>a</intervalStart><intervalEnd>b</intervalEnd>`, `a ≤ b`.
    Interval(f64, f64),
}

impl Value {
    /// The value, or the middle of the interval.
    pub fn nominal(&self) -> f64 {
        match *self {
            Value::Exact(v) => v,
            Value::Interval(a, b) => 0.5 * (a + b),
        }
    }

    /// The interval `[a, b]` (`[v, v]` for an exact value).
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Value::Exact(v) => (v, v),
            Value::Interval(a, b) => (a, b),
        }
    }

    /// Whether `x` lies in the interval (equals the exact value).
    pub fn contains(&self, x: f64) -> bool {
        let (a, b) = self.bounds();
        a <= x && x <= b
    }
}

/// A shape in world coordinates (goal regions, uncertain positions).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A rectangle: `length` along `orientation`, `width` across, around `center`.
    Rectangle {
        /// Length \[m\].
        length: f64,
        /// Width \[m\].
        width: f64,
        /// Orientation \[rad\] (0 when absent).
        orientation: f64,
        /// Centre \[m\] (the origin when absent).
        center: [f64; 2],
    },
    /// A circle.
    Circle {
        /// Radius \[m\].
        radius: f64,
        /// Centre \[m\] (the origin when absent).
        center: [f64; 2],
    },
    /// A polygon (at least three points).
    Polygon(Vec<[f64; 2]>),
}

impl Shape {
    /// The shape's centre (a polygon's vertex mean).
    pub fn center(&self) -> [f64; 2] {
        match self {
            Shape::Rectangle { center, .. } | Shape::Circle { center, .. } => *center,
            Shape::Polygon(p) => {
                let n = p.len() as f64;
                [
                    p.iter().map(|q| q[0]).sum::<f64>() / n,
                    p.iter().map(|q| q[1]).sum::<f64>() / n,
                ]
            }
        }
    }

    /// Whether the world point `p` lies in the shape (boundary included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        match self {
            Shape::Rectangle {
                length,
                width,
                orientation,
                center,
            } => {
                let (s, c) = orientation.sin_cos();
                let (dx, dy) = (p[0] - center[0], p[1] - center[1]);
                let along = c * dx + s * dy;
                let across = -s * dx + c * dy;
                along.abs() <= 0.5 * length && across.abs() <= 0.5 * width
            }
            Shape::Circle { radius, center } => {
                (p[0] - center[0]).hypot(p[1] - center[1]) <= *radius
            }
            Shape::Polygon(v) => {
                // Even–odd rule.
                let mut inside = false;
                let n = v.len();
                for i in 0..n {
                    let (a, b) = (v[i], v[(i + 1) % n]);
                    if (a[1] > p[1]) != (b[1] > p[1]) {
                        let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                        if p[0] < x {
                            inside = !inside;
                        }
                    }
                }
                inside
            }
        }
    }
}

/// Where a state is.
#[derive(Debug, Clone, PartialEq)]
pub enum Position {
    /// An exact point.
    Point([f64; 2]),
    /// Somewhere in one of these shapes.
    Shapes(Vec<Shape>),
    /// On one of these lanelets.
    Lanelets(Vec<u64>),
}

impl Position {
    /// The point, or the centre of a single shape; `None` for several shapes or lanelets.
    pub fn center(&self) -> Option<[f64; 2]> {
        match self {
            Position::Point(p) => Some(*p),
            Position::Shapes(s) if s.len() == 1 => Some(s[0].center()),
            _ => None,
        }
    }
}

/// One state of an obstacle or a planning problem.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Time step (an integer; `time · timeStepSize` seconds), exact or an interval.
    pub time: Value,
    /// Position.
    pub position: Position,
    /// Orientation \[rad\].
    pub orientation: Option<Value>,
    /// Speed \[m/s\].
    pub velocity: Option<Value>,
    /// Acceleration \[m/s²\].
    pub acceleration: Option<Value>,
    /// Yaw rate \[rad/s\].
    pub yaw_rate: Option<Value>,
    /// Slip angle \[rad\].
    pub slip_angle: Option<Value>,
    /// Steering angle \[rad\].
    pub steering_angle: Option<Value>,
}

/// A lanelet's neighbour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Adjacent {
    /// The neighbour's id.
    pub id: u64,
    /// Whether it is driven in the same direction.
    pub same_direction: bool,
}

/// One lanelet.
#[derive(Debug, Clone, PartialEq)]
pub struct Lanelet {
    /// Id.
    pub id: u64,
    /// Left bound, in driving order.
    pub left: Vec<[f64; 2]>,
    /// Right bound, in driving order (as many points as the left bound).
    pub right: Vec<[f64; 2]>,
    /// Lanelets leading into this one.
    pub predecessors: Vec<u64>,
    /// Lanelets this one leads into.
    pub successors: Vec<u64>,
    /// The neighbour on the left.
    pub adjacent_left: Option<Adjacent>,
    /// The neighbour on the right.
    pub adjacent_right: Option<Adjacent>,
    /// Speed limit \[m/s\] (2018b).
    pub speed_limit: Option<f64>,
    /// Line in the file, for later messages.
    pub line: u32,
}

impl Lanelet {
    /// The centre polyline: the midpoints of the paired bound points.
    pub fn center(&self) -> Vec<[f64; 2]> {
        self.left
            .iter()
            .zip(&self.right)
            .map(|(l, r)| [0.5 * (l[0] + r[0]), 0.5 * (l[1] + r[1])])
            .collect()
    }
}

/// Static or dynamic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleRole {
    /// Does not move.
    Static,
    /// Moves along its trajectory.
    Dynamic,
}

/// One obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Id.
    pub id: u64,
    /// Static or dynamic.
    pub role: ObstacleRole,
    /// Its `type` (`car`, `truck`, `parkedVehicle`, ...).
    pub kind: String,
    /// Rectangle length \[m\].
    pub length: f64,
    /// Rectangle width \[m\].
    pub width: f64,
    /// State at time step 0.
    pub initial: State,
    /// Recorded states, in increasing time steps (empty for a static obstacle).
    pub trajectory: Vec<State>,
    /// Line in the file, for later messages.
    pub line: u32,
}

/// One goal state of a planning problem (the ego must satisfy every field given).
#[derive(Debug, Clone, PartialEq)]
pub struct GoalState {
    /// Time steps `[a, b]` within which the goal must be reached.
    pub time: (i64, i64),
    /// Where.
    pub position: Option<Position>,
    /// Orientation interval \[rad\].
    pub orientation: Option<(f64, f64)>,
    /// Speed interval \[m/s\].
    pub velocity: Option<(f64, f64)>,
}

/// A planning problem.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningProblem {
    /// Id.
    pub id: u64,
    /// The ego's initial state (exact values).
    pub initial: State,
    /// Reaching any one of these solves the problem.
    pub goals: Vec<GoalState>,
    /// Line in the file, for later messages.
    pub line: u32,
}

/// A CommonRoad scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The format.
    pub version: Version,
    /// `benchmarkID`.
    pub benchmark_id: String,
    /// `timeStepSize` \[s\].
    pub time_step: f64,
    /// Lanelets in file order.
    pub lanelets: Vec<Lanelet>,
    /// Obstacles in file order.
    pub obstacles: Vec<Obstacle>,
    /// Planning problems in file order.
    pub planning_problems: Vec<PlanningProblem>,
    /// What was read and set aside (element, id, why).
    pub notes: Vec<String>,
}

impl Scenario {
    /// Reads and parses a file.
    ///
    /// # Errors
    /// The file cannot be read, or [`parse`] fails.
    pub fn load(path: &Path) -> Result<Self, CommonRoadError> {
        let text = std::fs::read_to_string(path).map_err(|e| CommonRoadError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        parse(&text)
    }

    /// The lanelet with this id.
    pub fn lanelet(&self, id: u64) -> Option<&Lanelet> {
        self.lanelets.iter().find(|l| l.id == id)
    }

    /// The planning problem with this id.
    pub fn planning_problem(&self, id: u64) -> Option<&PlanningProblem> {
        self.planning_problems.iter().find(|p| p.id == id)
    }
}

/// The planner's frame for a planning problem: the road of the joined network whose lanes
/// hold the ego's initial position, and the lane on it of the goal's first lanelet (a goal
/// given as lanelets), if that lanelet is on the same road.
///
/// The frame is the planner's straightened Frenet frame (`planner::frame::RoadFrame`) when
/// it accepts the road, else [`LocalProjection`] (see [`frame`]).
///
/// # Errors
/// The initial position on no road's lanes.
pub fn planner_frame(
    sc: &Scenario,
    net: &RoadNetwork,
    pp: &PlanningProblem,
) -> Result<(Box<dyn RoadFrame>, Option<usize>), CommonRoadError> {
    let start = pp.initial.position.center().unwrap_or([f64::NAN, f64::NAN]);
    let on = |jr: &JoinedRoad| {
        let f = jr.road.to_frenet(start);
        jr.road.lane_at(f.s, f.d).is_some()
    };
    let from_lanelet = sc
        .lanelets
        .iter()
        .find(|l| lanelet_polygon(l).contains(start))
        .and_then(|l| net.lane_of(l.id))
        .map(|(r, _)| r);
    let road = from_lanelet
        .or_else(|| net.roads.iter().position(on))
        .ok_or_else(|| CommonRoadError::Element {
            element: format!("planningProblem {} > initialState > position", pp.id),
            line: pp.line,
            message: format!(
                "({}, {}) is on no lanelet and no lane of the joined roads",
                start[0], start[1]
            ),
        })?;
    let route = pp.goals.iter().find_map(|g| match &g.position {
        Some(Position::Lanelets(ids)) => ids
            .iter()
            .find_map(|id| net.lane_of(*id).and_then(|(r, k)| (r == road).then_some(k))),
        _ => None,
    });
    let road = net.roads[road].road.clone();
    let frame: Box<dyn RoadFrame> = match crate::planner::frame::RoadFrame::new(road.clone()) {
        Ok(f) => Box::new(f),
        Err(_) => Box::new(LocalProjection::new(road)),
    };
    Ok((frame, route))
}

/// One planning problem run in closed loop, with its solution.
#[derive(Debug, Clone)]
pub struct ProblemRun {
    /// The closed loop.
    pub run: LoopResult,
    /// The planner's frame ([`RoadFrame::name`]).
    pub frame: String,
    /// The executed trajectory re-simulated on the KS model (the solution's inputs).
    pub ks: KsResimulation,
    /// Whether the re-simulated trajectory reaches the goal (as the checker tests it).
    pub ks_goal_reached: bool,
    /// Time steps at which the KS vehicle's rectangle overlaps a recorded obstacle.
    pub ks_collision_steps: usize,
    /// Time steps at which it is partly off the lanelets.
    pub ks_offroad_steps: usize,
}

impl ProblemRun {
    /// The run succeeded: goal reached in its time interval, no collision, never off the
    /// lanelets, and the same for the re-simulated solution.
    pub fn success(&self) -> bool {
        self.run.outcome.goal_reached
            && self.run.outcome.collisions == 0
            && self.run.outcome.offroad_s == 0.0
            && self.ks_goal_reached
            && self.ks_collision_steps == 0
            && self.ks_offroad_steps == 0
    }
}

/// Runs planning problem `pp` of `sc` (lanelets joined by [`join`]) in closed loop and
/// re-simulates it for the solution file.
///
/// # Errors
/// As [`join`], [`planner_frame`] and [`closed_loop::run`].
pub fn run_problem(
    sc: &Scenario,
    pp: &PlanningProblem,
    st: &LoopSettings,
) -> Result<ProblemRun, CommonRoadError> {
    let net = join(sc)?;
    let (frame, route) = planner_frame(sc, &net, pp)?;
    let run = closed_loop::run(sc, pp, frame.as_ref(), route, st)?;
    let vehicle = KsVehicle::BMW_320I;
    let ks = solution::resimulate(&vehicle, &run.samples, sc.time_step);
    let tracks = closed_loop::tracks(sc)?;
    let polygons: Vec<Shape> = sc.lanelets.iter().map(lanelet_polygon).collect();
    let k0 = pp.initial.time.nominal().round() as i64;
    let (mut goal, mut coll, mut off) = (false, 0, 0);
    for (j, (pos, heading, speed)) in ks.positions().into_iter().enumerate() {
        let k = k0 + j as i64;
        goal |= goal_holds(sc, pp, k, pos, heading, speed);
        let r = Rect {
            cx: pos[0],
            cy: pos[1],
            heading,
            length: vehicle.length,
            width: vehicle.width,
        };
        let t = k as f64 * sc.time_step;
        if tracks
            .iter()
            .any(|tr| tr.rect(t).is_some_and(|o| r.overlaps(&o)))
        {
            coll += 1;
        }
        if !on_road(&polygons, &r) {
            off += 1;
        }
    }
    Ok(ProblemRun {
        run,
        frame: frame.name().to_string(),
        ks,
        ks_goal_reached: goal,
        ks_collision_steps: coll,
        ks_offroad_steps: off,
    })
}
