//! One CommonRoad planning problem in closed loop (SPEC §15).
//!
//! ```text
//! every 0.1 s:  recorded obstacles at t (the file's states, linear in between)
//!               -> trace rows, goal test (at the file's steps), world collisions and road
//!               -> perception (300 m ahead, 100 m behind along the road) in the planner's
//!                  frame (RoadFrame) -> GP prediction -> Planner::plan, or the low-speed mode
//!               -> plan into the world
//! every 10 ms:  Tracker::command -> Plant::step (world frame)
//! ```
//!
//! The obstacles do not react (CommonRoad's own benchmark). An obstacle exists from its
//! initial time step to its last recorded one. The run lasts until the end of the
//! planning problem's latest goal time interval; the goal is reached at the first step of the
//! file where the ego's rectangle centre, speed and heading satisfy a goal state inside its
//! time interval (the checker's rule: any state of the trajectory). Collisions are
//! rectangle overlaps with the recorded obstacles in the world; off-road is a corner or edge
//! midpoint of the ego's rectangle outside every lanelet.
//!
//! **Low-speed mode.** The planner's dynamic model needs `vx ≥ vx_min` (5 m/s): it can
//! neither start from rest nor stop behind a queue (below `vx_min` it returns its emergency
//! stop). Every cycle the loop rolls out the IDM ([`LowSpeed::idm`]: 1.0 s time gap, 2 m
//! jam distance) in the ego's lane against the same GP predictions, from the acceleration
//! being driven and jerk-limited ([`LowSpeed::jerk`], 4 m/s³), braking up to `a_brake_max`
//! and fading its braking out before a stop. While the ego or that profile anywhere over
//! the horizon is below `vx_min + LowSpeed::enter_margin`, the loop drives it along the
//! lane centre, kinematic (no slip, as the plant blends to below 3 m/s), its acceleration
//! ramping between the knots from the one being driven, through the same tracker; the
//! planner takes over again when both are above `vx_min + LowSpeed::exit_margin`, and
//! its plan starts from the acceleration being driven too (`Scene::a_prev`), so neither
//! hand-over steps the acceleration. An answer `TooSlow` of the planner also switches.
//! Such cycles have status `low-speed` in the trace.
//!
//! The low-speed plans are checked as the planner's are: the ego's rectangles at the
//! plan's world states against the predicted mean rectangles mapped into the world, over
//! steps `1..=n`, and the frame's road edges. A plan that fails is replaced by a stop on
//! the lane (braking built up at the planner's fallback jerk to its fallback deceleration,
//! else to `a_brake_max`, whichever keeps the larger gap, or the IDM plan when it keeps
//! more); such cycles have status `low-speed-fallback`. Predicted mean poses are held
//! where the car stops ([`hold_reversing`]): the GP extrapolates a braking car's
//! deceleration into reversing, which recorded highway traffic does not do.

use crate::geometry::{ego_centre_offset, Rect};
use crate::planner::{
    FallbackReason, MotionPlanner, Plan, PlanStatus, Planner, PlannerSettings, Scene,
};
use crate::predict::{GpParams, ObstaclePrediction, Predictor};
use crate::scene::idm::{IdmParams, LANE_OVERLAP};
use crate::scene::{self, ObservedVehicle};
use crate::sim::metrics::{Metrics, MetricsRecorder};
use crate::sim::plant::{Plant, PlantSettings};
use crate::sim::scenario::Behaviour;
use crate::sim::trace::{Row, Trace};
use crate::sim::traffic::Car;
use crate::tracking::{Reference, Tracker, TrackerSettings};
use crate::vehicle::{self, Input, State, VehicleParams};

use serde::Serialize;

use super::frame::{Pose, RoadFrame};
use super::solution::Sample;
use super::{CommonRoadError, GoalState, ObstacleRole, PlanningProblem, Position, Scenario, Shape};

/// The low-speed mode: when it takes over, how it follows and how it blends in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowSpeed {
    /// Take over below `vx_min + enter_margin` \[m/s\]. Default 0.5.
    pub enter_margin: f64,
    /// Give back above `vx_min + exit_margin` \[m/s\]. Default 1.5.
    pub exit_margin: f64,
    /// Time constant of the return to the lane centre \[s\]. Default 2.
    pub centring_s: f64,
    /// The car-following model. Default: the textbook IDM as calibrated for congested
    /// traffic (Treiber & Kesting, *Traffic Flow Dynamics*, 2013, Table 11.2): time gap
    /// 1.0 s, jam distance 2 m, the vehicle's 2 m/s² maximum acceleration, comfortable
    /// deceleration 2 m/s², exponent 4.
    pub idm: IdmParams,
    /// Jerk limit of the mode's acceleration \[m/s³\]: it starts from the acceleration
    /// being driven and changes at most this fast, so a hand-over from the planner is a
    /// ramp, not a step. Default 4 (the planner's `jerk_max`).
    pub jerk: f64,
}

impl Default for LowSpeed {
    fn default() -> Self {
        Self {
            enter_margin: 0.5,
            exit_margin: 1.5,
            centring_s: 2.0,
            idm: IdmParams {
                time_headway_s: 1.0,
                min_gap_m: 2.0,
                max_accel: 2.0,
                comfort_decel: 2.0,
                exponent: 4.0,
            },
            jerk: 4.0,
        }
    }
}

/// What the loop runs with.
#[derive(Debug, Clone)]
pub struct LoopSettings {
    /// The planner.
    pub planner: PlannerSettings,
    /// The ego (planner and plant).
    pub vehicle: VehicleParams,
    /// The GP predictor.
    pub gp: GpParams,
    /// The tracker.
    pub tracking: TrackerSettings,
    /// Planning period and simulation step \[s\]. Default 0.1.
    pub step_s: f64,
    /// Perception range ahead and behind along the road \[m\]. Default 300 and 100.
    pub perception_m: (f64, f64),
    /// The low-speed mode.
    pub low_speed: LowSpeed,
    /// Desired speed \[m/s\]; `None`: from the goal's speed interval, else the lanelets'
    /// speed limit, else the initial speed.
    pub desired_speed: Option<f64>,
    /// Keep every plan (in the world frame).
    pub keep_plans: bool,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            // Recorded traffic follows its recording: a car behind the ego does not brake for
            // it, so it is planned around like any other car, not as a follower that yields.
            planner: PlannerSettings {
                followers_yield: false,
                ..PlannerSettings::default()
            },
            vehicle: VehicleParams::default(),
            gp: GpParams::default(),
            tracking: TrackerSettings::default(),
            step_s: 0.1,
            perception_m: (300.0, 100.0),
            low_speed: LowSpeed::default(),
            desired_speed: None,
            keep_plans: false,
        }
    }
}

/// An obstacle's recorded motion, by time.
#[derive(Debug, Clone)]
pub struct Track {
    /// Id.
    pub id: u64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// `(t, x, y, heading, speed)` in increasing time.
    pub states: Vec<[f64; 5]>,
    /// Never moves.
    pub is_static: bool,
}

impl Track {
    /// The pose and speed at `t`, `None` outside its recording (a static obstacle is always
    /// there).
    pub fn at(&self, t: f64) -> Option<[f64; 4]> {
        let s = &self.states;
        let first = s.first()?;
        if self.is_static {
            return Some([first[1], first[2], first[3], 0.0]);
        }
        let last = s[s.len() - 1];
        if t < first[0] - 1e-9 || t > last[0] + 1e-9 {
            return None;
        }
        let k = s.partition_point(|q| q[0] <= t);
        if k == 0 {
            return Some([first[1], first[2], first[3], first[4]]);
        }
        if k >= s.len() {
            return Some([last[1], last[2], last[3], last[4]]);
        }
        let (a, b) = (s[k - 1], s[k]);
        let w = ((t - a[0]) / (b[0] - a[0])).clamp(0.0, 1.0);
        let dh = wrap(b[3] - a[3]);
        Some([
            a[1] + w * (b[1] - a[1]),
            a[2] + w * (b[2] - a[2]),
            wrap(a[3] + w * dh),
            a[4] + w * (b[4] - a[4]),
        ])
    }

    /// The rectangle at `t`.
    pub fn rect(&self, t: f64) -> Option<Rect> {
        self.at(t).map(|q| Rect {
            cx: q[0],
            cy: q[1],
            heading: q[2],
            length: self.length,
            width: self.width,
        })
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn point_of(pos: &Position, what: &str, line: u32) -> Result<[f64; 2], CommonRoadError> {
    match pos {
        Position::Point(p) => Ok(*p),
        _ => pos.center().ok_or_else(|| CommonRoadError::Element {
            element: what.to_string(),
            line,
            message: "the closed loop needs an exact position (a point or one shape)".into(),
        }),
    }
}

/// The recorded obstacles of a scenario as tracks.
///
/// # Errors
/// An obstacle state without a usable position, named.
pub fn tracks(sc: &Scenario) -> Result<Vec<Track>, CommonRoadError> {
    let dt = sc.time_step;
    let mut out = Vec::with_capacity(sc.obstacles.len());
    for o in &sc.obstacles {
        let mut states = Vec::with_capacity(o.trajectory.len() + 1);
        for (i, st) in std::iter::once(&o.initial)
            .chain(o.trajectory.iter())
            .enumerate()
        {
            let what = if i == 0 {
                format!("obstacle {} > initialState", o.id)
            } else {
                format!("obstacle {} > trajectory > state[{}]", o.id, i - 1)
            };
            let p = point_of(&st.position, &what, o.line)?;
            let t = st.time.nominal() * dt;
            let heading = st.orientation.map_or(0.0, |v| v.nominal());
            let speed = st.velocity.map_or(0.0, |v| v.nominal());
            if states.last().is_some_and(|q: &[f64; 5]| t <= q[0]) {
                continue;
            }
            states.push([t, p[0], p[1], heading, speed]);
        }
        out.push(Track {
            id: o.id,
            length: o.length,
            width: o.width,
            states,
            is_static: o.role == ObstacleRole::Static,
        });
    }
    Ok(out)
}

/// A lanelet's outline: its left bound, then its right bound reversed.
pub fn lanelet_polygon(l: &super::Lanelet) -> Shape {
    let mut v = l.left.clone();
    v.extend(l.right.iter().rev());
    Shape::Polygon(v)
}

/// Whether a state at time step `k` satisfies goal state `g`.
pub fn in_goal(
    sc: &Scenario,
    g: &GoalState,
    k: i64,
    p: [f64; 2],
    heading: f64,
    speed: f64,
) -> bool {
    if k < g.time.0 || k > g.time.1 {
        return false;
    }
    if let Some((a, b)) = g.velocity {
        if speed < a || speed > b {
            return false;
        }
    }
    if let Some((a, b)) = g.orientation {
        // Angles: shift the heading into [a, a + 2π).
        let h = a + (heading - a).rem_euclid(std::f64::consts::TAU);
        if h > b {
            return false;
        }
    }
    match &g.position {
        None => true,
        Some(Position::Point(q)) => (q[0] - p[0]).hypot(q[1] - p[1]) < 1e-6,
        Some(Position::Shapes(shapes)) => shapes.iter().any(|s| s.contains(p)),
        Some(Position::Lanelets(ids)) => ids.iter().any(|id| {
            sc.lanelet(*id)
                .is_some_and(|l| lanelet_polygon(l).contains(p))
        }),
    }
}

/// Whether any goal state of `pp` holds.
pub fn goal_holds(
    sc: &Scenario,
    pp: &PlanningProblem,
    k: i64,
    p: [f64; 2],
    heading: f64,
    speed: f64,
) -> bool {
    pp.goals
        .iter()
        .any(|g| in_goal(sc, g, k, p, heading, speed))
}

/// The points of a rectangle tested against the road: corners and edge midpoints.
fn outline(r: &Rect) -> [[f64; 2]; 8] {
    let c = r.corners();
    let mid = |a: [f64; 2], b: [f64; 2]| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
    [
        c[0],
        c[1],
        c[2],
        c[3],
        mid(c[0], c[1]),
        mid(c[1], c[2]),
        mid(c[2], c[3]),
        mid(c[3], c[0]),
    ]
}

/// Whether the rectangle lies on the lanelets (each outline point in some lanelet).
pub fn on_road(polygons: &[Shape], r: &Rect) -> bool {
    outline(r)
        .iter()
        .all(|q| polygons.iter().any(|s| s.contains(*q)))
}

/// One cycle's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The planner's plan.
    Planner(PlanStatus),
    /// The low-speed mode's.
    LowSpeed,
    /// The low-speed mode's plan failed its check: a stop on the lane (or the IDM plan,
    /// when it keeps the larger gap).
    LowSpeedFallback,
}

impl Mode {
    /// The trace's status word.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Planner(s) => s.as_str(),
            Mode::LowSpeed => "low-speed",
            Mode::LowSpeedFallback => "low-speed-fallback",
        }
    }
}

/// The ego at one simulation step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoStep {
    /// Time \[s\].
    pub t: f64,
    /// World CG state.
    pub state: State,
    /// Rectangle centre and heading in the world.
    pub rect: Rect,
    /// Commanded acceleration \[m/s²\].
    pub accel: f64,
    /// The cycle's mode.
    pub mode: Mode,
    /// Target lane (index on the joined road).
    pub target_lane: usize,
    /// Planner-frame `(x, y)` of the rectangle centre (station, offset).
    pub frame_xy: [f64; 2],
}

/// A kept plan in the world frame.
#[derive(Debug, Clone)]
pub struct WorldPlan {
    /// When.
    pub t: f64,
    /// Step.
    pub dt: f64,
    /// The mode.
    pub mode: Mode,
    /// Target lane (joined road).
    pub target_lane: usize,
    /// World CG states.
    pub states: Vec<State>,
    /// The planner-frame plan (for replays in the road frame).
    pub frame_states: Vec<State>,
    /// The planner-frame predictions it was checked against.
    pub predictions: Vec<ObstaclePrediction>,
}

/// How a run ended: the fields of the command's summary of the same names, in its order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// Goal reached in its time interval.
    pub goal_reached: bool,
    /// Time from the initial state to the first step in the goal \[s\].
    pub time_to_goal_s: Option<f64>,
    /// Time step of the file at which it was first reached.
    pub goal_step: Option<i64>,
    /// The run's last time step of the file (the end of the goal's time interval).
    pub last_step: i64,
    /// Collision events with recorded obstacles (world rectangles).
    pub collisions: usize,
    /// The obstacles collided with.
    pub collided_with: Vec<u64>,
    /// Time with the ego's rectangle partly off the lanelets \[s\].
    pub offroad_s: f64,
    /// Smallest gap between the ego's rectangle and any obstacle's (world) \[m\].
    pub min_distance_m: Option<f64>,
    /// Cycles in the low-speed mode.
    pub low_speed_cycles: usize,
    /// Smallest gap between the low-speed mode's driven plans' rectangles and the
    /// predicted mean rectangles over their horizons, in the world (every predicted car, a
    /// follower behind at its own speed included) \[m\]; `None` without such cycles.
    pub low_speed_min_planned_gap_m: Option<f64>,
    /// Low-speed cycles whose IDM plan failed that check (status `low-speed-fallback`).
    pub low_speed_fallbacks: usize,
    /// Cycles whose plan was the planner's emergency stop.
    pub emergency_stops: usize,
    /// Every fallback of the planner: time and reason (`Debug` form).
    pub fallbacks: Vec<(f64, String)>,
    /// The desired speed used \[m/s\].
    pub desired_speed: f64,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct LoopResult {
    /// The planning problem's id.
    pub problem_id: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Largest |curvature| of the planner frame's line over the stations driven \[1/m\].
    pub max_curvature: f64,
    /// §8 metrics; gaps, TTC and lane changes in the road frame, collisions and off-road
    /// time from the world (as the outcome's).
    pub metrics: Metrics,
    /// The trace (world frame).
    pub trace: Trace,
    /// The ego at every simulation step.
    pub ego: Vec<EgoStep>,
    /// The executed trajectory at the file's steps (for the solution).
    pub samples: Vec<Sample>,
    /// Plans, when kept.
    pub plans: Vec<WorldPlan>,
}

/// The desired speed of a problem: just inside the upper end of the goal's speed interval
/// (1 m/s below it, not below its lower end), else the speed limit of the lanelet the ego
/// starts on, else its initial speed.
pub fn desired_speed(sc: &Scenario, pp: &PlanningProblem, start_lanelet: Option<u64>) -> f64 {
    let v0 = pp.initial.velocity.map_or(0.0, |v| v.nominal());
    if let Some((a, b)) = pp.goals.iter().find_map(|g| g.velocity) {
        return (b - 1.0).max(a.max(0.5 * (a + b)).min(b));
    }
    start_lanelet
        .and_then(|id| sc.lanelet(id))
        .and_then(|l| l.speed_limit)
        .unwrap_or(v0)
}

/// Holds every predicted mean pose where the car stops: from the first step at which its
/// station would decrease, the car stays at the pose before (a GP extrapolating a braking
/// car's deceleration drives it backwards through the queue behind it; recorded highway
/// traffic does not reverse).
pub fn hold_reversing(preds: &mut [ObstaclePrediction]) {
    for o in preds {
        if let Some(k) = (1..o.poses.len()).find(|&k| o.poses[k][0] < o.poses[k - 1][0]) {
            let stop = o.poses[k - 1];
            for q in &mut o.poses[k..] {
                *q = stop;
            }
        }
    }
}

/// The nearest predicted obstacle ahead of a front bumper at station `front` in the lane
/// centred at `lane_y` (width `lane_w`) at time `t`: `(bumper gap, speed)`. An obstacle
/// is in the lane when its rectangle overlaps it by more than [`LANE_OVERLAP`]; poses are
/// interpolated between the prediction's steps `dt` apart.
fn leader_at(
    preds: &[ObstaclePrediction],
    t: f64,
    dt: f64,
    front: f64,
    lane_y: f64,
    lane_w: f64,
) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for o in preds {
        let n = o.poses.len().saturating_sub(1);
        if n == 0 {
            continue;
        }
        let f = (t / dt).clamp(0.0, n as f64);
        let i = (f.floor() as usize).min(n - 1);
        let w = f - i as f64;
        let (a, b) = (o.poses[i], o.poses[i + 1]);
        let (ox, oy) = (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]));
        if (oy - lane_y).abs() > 0.5 * (lane_w + o.width) - LANE_OVERLAP {
            continue;
        }
        let g = ox - 0.5 * o.length - front;
        if g > -0.5 * o.length && best.is_none_or(|(bg, _)| g < bg) {
            best = Some((g, (b[0] - a[0]) / dt));
        }
    }
    best
}

/// A speed profile of the low-speed mode at the knots `k·dt`, `k = 0..=n`: stations of the
/// rectangle centre, speeds and accelerations.
#[derive(Debug, Clone, Default)]
struct Profile {
    s: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

/// Integrates at 0.05 s (or the nearest divisor of `dt`) an acceleration that follows
/// `target(t, s, v)` within `[−a_brake_max, a_max]`, starting from `a0` and changing at
/// most `jerk`; braking fades out before a stop (`|a| ≤ √(2·jerk·v)`), so the car comes
/// to rest without a step; it does not reverse.
#[allow(clippy::too_many_arguments)]
fn roll_out(
    p: &VehicleParams,
    s0: f64,
    v0: f64,
    a0: f64,
    jerk: f64,
    n: usize,
    dt: f64,
    mut target: impl FnMut(f64, f64, f64) -> f64,
) -> Profile {
    let sub = ((dt / 0.05).round() as usize).max(1);
    let h = dt / sub as f64;
    let (mut s, mut v, mut a) = (s0, v0.max(0.0), a0.clamp(-p.a_brake_max, p.a_max));
    let mut out = Profile {
        s: Vec::with_capacity(n + 1),
        v: Vec::with_capacity(n + 1),
        a: Vec::with_capacity(n + 1),
    };
    out.s.push(s);
    out.v.push(v);
    out.a.push(a);
    for k in 0..n {
        for j in 0..sub {
            let t = k as f64 * dt + j as f64 * h;
            let want = target(t, s, v)
                .clamp(-p.a_brake_max, p.a_max)
                .max(-(2.0 * jerk * v).sqrt());
            a = want.clamp(a - jerk * h, a + jerk * h);
            let v1 = v + a * h;
            if v1 <= 0.0 {
                if a < 0.0 {
                    s += v * v / (2.0 * -a);
                }
                v = 0.0;
                a = a.max(0.0);
            } else {
                s += v * h + 0.5 * a * h * h;
                v = v1;
            }
        }
        out.s.push(s);
        out.v.push(v);
        out.a.push(a);
    }
    out
}

/// The low-speed mode's lane in the planner's frame: the lane nearest the ego's rectangle
/// centre, its centre offset and width, and that centre's station.
fn low_speed_lane(p: &VehicleParams, xf: &State, road: &scene::Road) -> (usize, f64, f64, f64) {
    let off = ego_centre_offset(p);
    let (sn, cs) = xf[vehicle::THETA].sin_cos();
    let cx = xf[vehicle::X] + off * cs;
    let cy = xf[vehicle::Y] + off * sn;
    let lane = road.nearest_lane(cy);
    (lane, road.lanes[lane].center, road.lanes[lane].width, cx)
}

/// The low-speed mode's speeds: the IDM (`LowSpeed::idm`, desired speed `desired`)
/// following the predicted leader in the lane, from the ego's speed and the acceleration
/// `a0` being driven, jerk-limited (`LowSpeed::jerk`).
#[allow(clippy::too_many_arguments)]
fn idm_profile(
    p: &VehicleParams,
    ls: &LowSpeed,
    xf: &State,
    a0: f64,
    lane: (f64, f64, f64),
    preds: &[ObstaclePrediction],
    desired: f64,
    n: usize,
    dt: f64,
) -> Profile {
    let (yc, w, cx) = lane;
    let front = 0.5 * p.length;
    roll_out(p, cx, xf[vehicle::VX], a0, ls.jerk, n, dt, |t, s, v| {
        ls.idm
            .accel(v, desired, leader_at(preds, t, dt, s + front, yc, w))
    })
}

/// A stop on the lane: braking builds up at `jerk` from `a0` to `decel` and holds it until
/// the car stands.
#[allow(clippy::too_many_arguments)]
fn stop_profile(
    p: &VehicleParams,
    xf: &State,
    a0: f64,
    cx: f64,
    decel: f64,
    jerk: f64,
    n: usize,
    dt: f64,
) -> Profile {
    roll_out(p, cx, xf[vehicle::VX], a0, jerk, n, dt, |_, _, _| -decel)
}

/// The low-speed mode's plan in the planner's frame: the profile `pr` along the lane
/// centre `yc`, kinematic, the offset returning to the centre with time constant
/// `LowSpeed::centring_s`; its acceleration ramps between the knots (starting from the
/// one being driven).
fn low_speed_plan(
    ls: &LowSpeed,
    xf: &State,
    pr: &Profile,
    yc: f64,
    dt: f64,
) -> (Vec<State>, Vec<Input>, vehicle::AccelProfile) {
    let n = pr.v.len() - 1;
    let mut states = Vec::with_capacity(n + 1);
    let mut inputs = Vec::with_capacity(n);
    let y0 = xf[vehicle::Y];
    for k in 0..=n {
        let t = k as f64 * dt;
        let e = (-t / ls.centring_s).exp();
        let y = yc + (y0 - yc) * e;
        let dyds = if pr.v[k] > 0.1 {
            -(y0 - yc) * e / ls.centring_s / pr.v[k]
        } else {
            0.0
        };
        let mut x = [0.0; vehicle::NX];
        x[vehicle::X] = xf[vehicle::X] + (pr.s[k] - pr.s[0]);
        x[vehicle::Y] = y;
        x[vehicle::THETA] = dyds.atan();
        x[vehicle::VX] = pr.v[k];
        states.push(x);
        if k < n {
            inputs.push([0.0, pr.a[k + 1]]);
        }
    }
    (
        states,
        inputs,
        vehicle::AccelProfile::Ramp { start: pr.a[0] },
    )
}

/// The world check of a plan (the IA plans' rectangle test, in the world): the smallest
/// gap over steps `1..=n` between the ego's rectangle at the world states and each
/// obstacle's rectangle at its predicted mean pose mapped into the world.
fn world_min_gap(
    p: &VehicleParams,
    frame: &dyn RoadFrame,
    world_states: &[State],
    preds: &[ObstaclePrediction],
) -> f64 {
    let mut m = f64::INFINITY;
    for (k, x) in world_states.iter().enumerate().skip(1) {
        if !x.iter().all(|v| v.is_finite()) {
            return f64::NEG_INFINITY;
        }
        let ego = Rect::ego(p, x);
        for o in preds {
            if let Some(&[ox, oy, oh]) = o.poses.get(k) {
                let q = frame.to_world(Pose {
                    x: ox,
                    y: oy,
                    heading: oh,
                });
                let r = Rect {
                    cx: q.x,
                    cy: q.y,
                    heading: q.heading,
                    length: o.length,
                    width: o.width,
                };
                m = m.min(ego.gap(&r));
            }
        }
    }
    m
}

/// Runs planning problem `pp` of `sc` with the planner's frame `frame`; `route_lane` is the
/// lane of the frame's road (index from the right) the goal lies in, if any.
///
/// # Errors
/// An obstacle or initial state the loop cannot use, or the planner refusing its input.
pub fn run(
    sc: &Scenario,
    pp: &PlanningProblem,
    frame: &dyn RoadFrame,
    route_lane: Option<usize>,
    st: &LoopSettings,
) -> Result<LoopResult, CommonRoadError> {
    let p = st.vehicle;
    let bad = |m: String| CommonRoadError::Element {
        element: format!("planningProblem {}", pp.id),
        line: pp.line,
        message: m,
    };
    let tracks = tracks(sc)?;
    let polygons: Vec<Shape> = sc.lanelets.iter().map(lanelet_polygon).collect();
    let start = point_of(
        &pp.initial.position,
        &format!("planningProblem {} > initialState", pp.id),
        pp.line,
    )?;
    let heading0 = pp.initial.orientation.map_or(0.0, |v| v.nominal());
    let v0 = pp.initial.velocity.map_or(0.0, |v| v.nominal());
    let k0 = pp.initial.time.nominal().round() as i64;
    if !(v0.is_finite() && v0 >= 0.0 && v0 <= p.vx_max) {
        return Err(bad(format!(
            "initial velocity {v0} m/s: must lie in [0, {}] (the planner's vx_max)",
            p.vx_max
        )));
    }
    let last_step = pp.goals.iter().map(|g| g.time.1).max().unwrap_or(k0);
    if last_step <= k0 {
        return Err(bad(format!(
            "the goal's time interval ends at step {last_step}, not after the initial step {k0}"
        )));
    }
    let dt_file = sc.time_step;
    let step = st.step_s;
    let t0 = k0 as f64 * dt_file;
    let t_end = last_step as f64 * dt_file;
    let total = ((t_end - t0) / step).round() as usize;
    let start_lanelet = sc
        .lanelets
        .iter()
        .find(|l| lanelet_polygon(l).contains(start))
        .map(|l| l.id);
    let desired = st
        .desired_speed
        .unwrap_or_else(|| desired_speed(sc, pp, start_lanelet));

    let planner_impl = Planner::new(p, st.planner.clone()).map_err(|e| bad(e.to_string()))?;
    let mut planner: Box<dyn MotionPlanner> = Box::new(planner_impl);
    let plant = Plant::new(p, PlantSettings::default()).map_err(|e| bad(e.to_string()))?;
    let mut tracker = Tracker::new(&p, st.tracking).map_err(|e| bad(e.to_string()))?;
    let mut gp = Predictor::new(st.gp).map_err(|e| bad(e.to_string()))?;
    let control_step = st.tracking.control_step_s;
    let substeps = ((step / control_step).round() as usize).max(1);
    let h = step / substeps as f64;
    let (n, dt_plan) = (st.planner.formulation.n, st.planner.formulation.dt);

    // The ego: rectangle centre at the initial position, moving along its heading (the KS
    // model's initial state: no slip, straight wheels).
    let off = ego_centre_offset(&p);
    let (s0, c0) = heading0.sin_cos();
    let mut x = [0.0; vehicle::NX];
    x[vehicle::X] = start[0] - off * c0;
    x[vehicle::Y] = start[1] - off * s0;
    x[vehicle::THETA] = heading0;
    x[vehicle::VX] = v0;

    let mut trace = Trace::new();
    let mut metrics = MetricsRecorder::default();
    let mut ego_log = Vec::with_capacity(total + 1);
    let mut samples = Vec::new();
    let mut plans = Vec::new();
    let mut a_cmd = 0.0;
    let mut low = false;
    let mut low_cycles = 0;
    let mut unsafe_low = 0;
    let mut estops = 0;
    let mut fallbacks = Vec::new();
    let mut low_min_gap: Option<f64> = None;
    let mut collisions = 0;
    let mut collided_with: Vec<u64> = Vec::new();
    let mut in_contact: Vec<u64> = Vec::new();
    let mut offroad_s = 0.0;
    let mut min_dist: Option<f64> = None;
    let mut goal_step = None;
    let mut max_kappa: f64 = 0.0;
    let mut frame_x_min = f64::INFINITY;
    let mut frame_x_max = f64::NEG_INFINITY;

    for i in 0..=total {
        let t = t0 + i as f64 * step;
        let rect = Rect::ego(&p, &x);
        let speed = x[vehicle::VX].hypot(x[vehicle::VY]);
        // The file's step, if this is one.
        let kf = (t / dt_file).round();
        let at_file_step = (t - kf * dt_file).abs() < 1e-6;
        if at_file_step {
            samples.push(Sample {
                x: rect.cx,
                y: rect.cy,
                heading: x[vehicle::THETA],
                speed,
            });
            if goal_step.is_none()
                && goal_holds(
                    sc,
                    pp,
                    kf as i64,
                    [rect.cx, rect.cy],
                    x[vehicle::THETA],
                    speed,
                )
            {
                goal_step = Some(kf as i64);
            }
        }
        // World truth: collisions, distance, road.
        let mut contact = Vec::new();
        for tr in &tracks {
            if let Some(r) = tr.rect(t) {
                let d = rect.gap(&r);
                min_dist = Some(min_dist.map_or(d, |m: f64| m.min(d)));
                if rect.overlaps(&r) {
                    contact.push(tr.id);
                    if !in_contact.contains(&tr.id) {
                        collisions += 1;
                        if !collided_with.contains(&tr.id) {
                            collided_with.push(tr.id);
                        }
                    }
                }
            }
        }
        in_contact = contact;
        let offroad_now = !on_road(&polygons, &rect);

        // The planner's frame.
        let xf = frame.state_to_planner(&p, &x);
        let ego_f = frame.to_planner(Pose {
            x: rect.cx,
            y: rect.cy,
            heading: x[vehicle::THETA],
        });
        frame_x_min = frame_x_min.min(ego_f.x);
        frame_x_max = frame_x_max.max(ego_f.x);
        let (sroad, lane_index) = frame.planner_road(ego_f.x);
        if sroad.lanes.is_empty() {
            return Err(bad(format!(
                "at t = {t:.2} s the ego (station {:.1} m) is beyond every lane of its road",
                ego_f.x
            )));
        }
        let mut observed: Vec<ObservedVehicle> = Vec::new();
        let mut cars_f: Vec<Car> = Vec::new();
        for tr in &tracks {
            if let Some(q) = tr.at(t) {
                let f = frame.to_planner(Pose {
                    x: q[0],
                    y: q[1],
                    heading: q[2],
                });
                let ahead = f.x - ego_f.x;
                if ahead > st.perception_m.0 || ahead < -st.perception_m.1 {
                    continue;
                }
                observed.push(ObservedVehicle {
                    id: tr.id,
                    x: f.x,
                    y: f.y,
                    heading: f.heading,
                    speed: q[3],
                    length: tr.length,
                    width: tr.width,
                });
                cars_f.push(Car {
                    id: tr.id,
                    x: f.x,
                    y: f.y,
                    speed: q[3] * f.heading.cos(),
                    accel: 0.0,
                    desired: q[3],
                    length: tr.length,
                    width: tr.width,
                    behaviour: Behaviour::Cruise,
                    lane: 0,
                    lateral_speed: q[3] * f.heading.sin(),
                    last_change: 0.0,
                });
            }
        }
        gp.observe(t, &observed);

        // Plan (every step: the planning period is the simulation step).
        let route_lane = route_lane.and_then(|k| lane_index.iter().position(|&j| j == k));
        let vx_min = p.vx_min;
        let mut preds = gp.predict(n, dt_plan);
        hold_reversing(&mut preds);
        // The low-speed mode drives while the ego, or the traffic it follows over the
        // horizon (its IDM profile), is slower than the planner can plan.
        let ref_started = std::time::Instant::now();
        let (ls_lane, ls_yc, ls_w, ls_cx) = low_speed_lane(&p, &xf, &sroad);
        let profile = idm_profile(
            &p,
            &st.low_speed,
            &xf,
            a_cmd,
            (ls_yc, ls_w, ls_cx),
            &preds,
            desired,
            n,
            dt_plan,
        );
        let ref_ms = ref_started.elapsed().as_secs_f64() * 1e3;
        let slowest = profile.v.iter().copied().fold(xf[vehicle::VX], f64::min);
        if low && slowest > vx_min + st.low_speed.exit_margin {
            low = false;
        }
        if !low && slowest < vx_min + st.low_speed.enter_margin {
            low = true;
        }
        let mut plan: Option<Plan> = None;
        if !low {
            planner.observe(t, &observed);
            let new = planner
                .plan(&Scene {
                    t,
                    road: &sroad,
                    ego: xf,
                    a_prev: a_cmd,
                    obstacles: &preds,
                    desired_speed: desired,
                    route_lane,
                })
                .map_err(|e| bad(format!("planning at t = {t:.2} s: {e}")))?;
            if new
                .fallback
                .as_ref()
                .is_some_and(|f| f.reason == FallbackReason::TooSlow)
            {
                low = true;
            } else {
                plan = Some(new);
            }
        }
        let (mode, target_lane, frame_states, world_states, inputs, checked, accel_profile) =
            if let Some(pl) = plan {
                let failed = pl.solver.is_some_and(|r| !r.status.is_usable());
                metrics.plan(
                    pl.timings.total_ms,
                    pl.target_lane,
                    pl.status == PlanStatus::Fallback,
                    failed,
                );
                if let Some(f) = &pl.fallback {
                    if f.kind == crate::planner::FallbackKind::EmergencyStop {
                        estops += 1;
                    }
                    fallbacks.push((t, format!("{:?}: {:?}", f.kind, f.reason)));
                }
                let (ws, wu) = frame.plan_to_world(&p, &x, &pl.states, &pl.inputs, dt_plan);
                (
                    Mode::Planner(pl.status),
                    lane_index.get(pl.target_lane).copied().unwrap_or(0),
                    pl.states,
                    ws,
                    wu,
                    pl.predictions,
                    pl.accel,
                )
            } else {
                let started = std::time::Instant::now();
                // Judged as the planner's plans are: rectangles against the predicted mean
                // rectangles (here in the world) and the road's edges; a plan that fails is
                // replaced by a stop on the lane, firm, else at full braking, whichever
                // keeps the larger gap (the IDM plan's own if it keeps more).
                let judge = |pr: &Profile| {
                    let (fs, fu, acc) = low_speed_plan(&st.low_speed, &xf, pr, ls_yc, dt_plan);
                    let (ws, wu) = frame.plan_to_world(&p, &x, &fs, &fu, dt_plan);
                    let c = crate::planner::check_plan(&p, &fs, &fu, &preds, sroad.edges(), 1);
                    let gap = world_min_gap(&p, frame, &ws, &preds);
                    let ok = c.finite && gap > 0.0 && c.road_margin >= 0.0;
                    (fs, ws, wu, acc, gap, ok)
                };
                let mut best = judge(&profile);
                let mut mode = Mode::LowSpeed;
                if !best.5 {
                    unsafe_low += 1;
                    mode = Mode::LowSpeedFallback;
                    let fb = &st.planner.fallback;
                    let firm = judge(&stop_profile(
                        &p, &xf, a_cmd, ls_cx, fb.decel, fb.jerk, n, dt_plan,
                    ));
                    if firm.5 {
                        best = firm;
                    } else {
                        let hard = judge(&stop_profile(
                            &p,
                            &xf,
                            a_cmd,
                            ls_cx,
                            p.a_brake_max,
                            fb.jerk,
                            n,
                            dt_plan,
                        ));
                        for c in [firm, hard] {
                            if c.4 > best.4 {
                                best = c;
                            }
                        }
                    }
                }
                let (fs, ws, wu, acc, gap, _) = best;
                low_min_gap = Some(low_min_gap.map_or(gap, |g: f64| g.min(gap)));
                metrics.plan(
                    ref_ms + started.elapsed().as_secs_f64() * 1e3,
                    ls_lane,
                    mode == Mode::LowSpeedFallback,
                    false,
                );
                low_cycles += 1;
                (
                    mode,
                    lane_index.get(ls_lane).copied().unwrap_or(0),
                    fs,
                    ws,
                    wu,
                    Vec::new(),
                    acc,
                )
            };

        trace.push(&Row {
            t,
            id: 0,
            x: rect.cx,
            y: rect.cy,
            heading: x[vehicle::THETA],
            speed: x[vehicle::VX],
            length: p.length,
            width: p.width,
            accel: a_cmd,
            target_lane: Some(target_lane),
            status: Some(mode.as_str()),
        });
        for tr in &tracks {
            if let Some(q) = tr.at(t) {
                trace.push(&Row {
                    t,
                    id: tr.id,
                    x: q[0],
                    y: q[1],
                    heading: q[2],
                    speed: q[3],
                    length: tr.length,
                    width: tr.width,
                    accel: 0.0,
                    target_lane: None,
                    status: None,
                });
            }
        }
        ego_log.push(EgoStep {
            t,
            state: x,
            rect,
            accel: a_cmd,
            mode,
            target_lane,
            frame_xy: [ego_f.x, ego_f.y],
        });
        if i > 0 {
            // Metrics of the step that ended here (the road frame's rectangle and cars).
            let rf = Rect {
                cx: ego_f.x,
                cy: ego_f.y,
                heading: ego_f.heading,
                length: p.length,
                width: p.width,
            };
            metrics.step(t, step, &rf, x[vehicle::VX], &cars_f, &sroad, None);
            if offroad_now {
                offroad_s += step;
            }
        }
        if st.keep_plans {
            plans.push(WorldPlan {
                t,
                dt: dt_plan,
                mode,
                target_lane,
                states: world_states.clone(),
                frame_states: frame_states.clone(),
                predictions: if checked.is_empty() {
                    preds.clone()
                } else {
                    checked.clone()
                },
            });
        }
        if i == total {
            break;
        }
        let reference = Reference {
            t0: t,
            dt: dt_plan,
            states: &world_states,
            inputs: &inputs,
            accel: accel_profile,
        };
        for j in 0..substeps {
            let tc = t + j as f64 * h;
            if !inputs.is_empty() {
                metrics.planned(accel_profile.at_time(&inputs, dt_plan, tc - t), h);
            }
            let u = tracker.command(tc, &x, &reference);
            x = plant.step(&x, &u, h);
            a_cmd = u[vehicle::ACCEL];
            let ay = if x[vehicle::VX] > p.vx_min {
                vehicle::lateral_accel(&p, &x)
            } else {
                0.0
            };
            metrics.control(a_cmd, ay, h);
        }
    }
    if frame_x_max >= frame_x_min {
        max_kappa = max_kappa.max(frame.max_curvature(frame_x_min, frame_x_max));
    }
    let mut m = metrics.finish(&sc.benchmark_id, pp.id);
    m.collisions = collisions;
    m.offroad_s = offroad_s;
    m.reached_end = goal_step.is_some();
    m.travel_time_s = goal_step.map(|k| k as f64 * dt_file - t0);
    Ok(LoopResult {
        problem_id: pp.id,
        outcome: Outcome {
            goal_reached: goal_step.is_some(),
            time_to_goal_s: goal_step.map(|k| k as f64 * dt_file - t0),
            goal_step,
            last_step,
            collisions,
            collided_with,
            offroad_s,
            min_distance_m: min_dist,
            low_speed_cycles: low_cycles,
            low_speed_min_planned_gap_m: low_min_gap,
            low_speed_fallbacks: unsafe_low,
            emergency_stops: estops,
            fallbacks,
            desired_speed: desired,
        },
        max_curvature: max_kappa,
        metrics: m,
        trace,
        ego: ego_log,
        samples,
        plans,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prediction(xs: &[f64]) -> ObstaclePrediction {
        ObstaclePrediction {
            id: 7,
            length: 4.0,
            width: 1.8,
            poses: xs.iter().map(|&x| [x, 0.0, 0.0]).collect(),
            cov: vec![[0.0; 3]; xs.len()],
        }
    }

    #[test]
    fn a_predicted_car_that_would_reverse_is_held_where_it_stops() {
        let mut p = [prediction(&[10.0, 12.0, 13.0, 12.5, 11.0, 14.0])];
        hold_reversing(&mut p);
        let xs: Vec<f64> = p[0].poses.iter().map(|q| q[0]).collect();
        assert_eq!(xs, [10.0, 12.0, 13.0, 13.0, 13.0, 13.0]);
        let mut q = [prediction(&[1.0, 2.0, 3.0])];
        hold_reversing(&mut q);
        assert_eq!(q[0].poses[2][0], 3.0);
    }

    #[test]
    fn the_roll_out_ramps_from_the_driven_acceleration_within_its_jerk() {
        let p = VehicleParams::default();
        // From braking at 3 m/s² towards full acceleration: the acceleration rises at the
        // jerk limit (4 m/s³, 2 m/s² per 0.5 s knot) and never leaves [−a_brake_max, a_max].
        let r = roll_out(&p, 0.0, 5.0, -3.0, 4.0, 6, 0.5, |_, _, _| 10.0);
        assert_eq!(r.a[0], -3.0);
        for w in r.a.windows(2) {
            assert!(w[1] - w[0] <= 4.0 * 0.5 + 1e-9, "{:?}", r.a);
        }
        assert!((r.a[1] + 1.0).abs() < 1e-9, "{:?}", r.a);
        assert!((r.a[6] - p.a_max).abs() < 1e-9, "{:?}", r.a);
        // The speed integrates the substeps' accelerations: −2.8, −2.6, …, −1.0 m/s² over
        // 0.05 s each in the first knot interval.
        assert!((r.v[1] - (5.0 - 0.95)).abs() < 1e-9, "{:?}", r.v);
        assert!(r.s.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn a_stop_fades_its_braking_out_and_does_not_reverse() {
        let p = VehicleParams::default();
        let r = roll_out(&p, 0.0, 4.0, 0.0, 4.0, 20, 0.5, |_, _, _| -4.0);
        // It stands before the horizon ends, without a negative speed, with its braking
        // faded out to zero (no step at the stop), and the stations stop growing.
        let k = r.v.iter().position(|&v| v == 0.0).expect("stands");
        assert!(r.v.iter().all(|&v| v >= 0.0));
        assert!(r.a[k..].iter().all(|&a| a.abs() < 1e-9), "{:?}", r.a);
        // Jerk-limited between knots (2 m/s² per 0.5 s), but for the last substep before the
        // stop, where the fade's √(2·jerk·v) snaps to zero (here 0.1 m/s² more).
        assert!(
            r.a.windows(2).all(|w| (w[1] - w[0]).abs() <= 2.0 + 0.15),
            "{:?}",
            r.a
        );
        assert!(r.s[k..].windows(2).all(|w| (w[1] - w[0]).abs() < 1e-9));
        // Never harder than the target, and never the target's step at the start.
        assert!(r.a.iter().all(|&a| a >= -4.0 - 1e-9));
        assert!(r.a[1] > -2.0 - 1e-9);
    }

    #[test]
    fn the_leader_is_the_nearest_car_ahead_in_the_lane() {
        let mut far = prediction(&[40.0, 45.0]);
        far.id = 1;
        let near = prediction(&[20.0, 20.0]);
        let mut beside = prediction(&[12.0, 12.0]);
        for q in &mut beside.poses {
            q[1] = 3.5;
        }
        let preds = [far, near, beside];
        let (gap, v) = leader_at(&preds, 0.25, 0.5, 10.0, 0.0, 3.5).unwrap();
        assert!((gap - 8.0).abs() < 1e-12 && v.abs() < 1e-12, "{gap} {v}");
        assert!(leader_at(&preds, 0.0, 0.5, 60.0, 0.0, 3.5).is_none());
    }
}
