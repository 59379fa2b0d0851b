//! One co-simulation episode: SUMO moves the traffic, we drive the ego.
//!
//! ```text
//! sumo --remote-port P (step 0.1 s, continuous lane changes over 3 s, collisions warned)
//! warm-up         the flows fill the road (default: length / 25 m/s + 20 s)
//! insert          vehicle.add("ego", free lane, at the start, SUMO's safe speed)
//! every 0.1 s     context subscription: the vehicles within 300 m of the ego
//!                 -> trace rows, metrics on the true rectangles, SUMO's collision list
//!                 -> a §10 request through `service::Service` (300 m ahead, 100 m behind)
//!                 -> the plan's first input integrated for 0.1 s on the planner's own model
//!                 -> moveToXY(keepRoute = 2) to that pose and setSpeed to its speed
//!                    (while its body straddles a lane line: moveTo on the lane it leaves)
//! end             the ego's centre passes `end_x` (default: 50 m before the road's end)
//! ```
//!
//! Tracking is ideal: the ego is placed exactly where its plan says it is 0.1 s later (the
//! plan's first input integrated on the planner's own vehicle model), so that what is measured
//! is the planner against SUMO's traffic; the tracking controller and plant are measured in our
//! own simulator (`sim`). SUMO's speed checks and lane changes are off for the ego.
//!
//! The ghost: in SUMO 1.28, a vehicle moved with `moveToXY(keepRoute = 2)` while continuous
//! lane changes are on keeps a stale shadow on the lane it left after a lane change, and the
//! traffic on that lane keeps following it. The workaround ([`SumoOptions::ghost_workaround`],
//! on by default): once the ego's body is wholly inside one lane other than the last lane it
//! was wholly inside, it is re-placed: removed, added again at the same pose and speed, its
//! modes and context subscription restored; the trace does not see the difference.
//!
//! The lane it leaves ([`SumoOptions::hold_lane`], on by default): SUMO keeps a vehicle moved
//! by `moveToXY` on one lane, the lane its front bumper is on (the lane index given as a hint
//! is ignored once the point is more than half a lane from that lane's centre), and it gives
//! such a vehicle no shadow on the lane it reaches into. So when the ego's front crossed a
//! lane line, the car behind it in the lane it was leaving lost it as a leader though its body
//! still reached up to a metre into that lane (SUMO's getLeader: the next car, 108.9 m ahead),
//! accelerated for a step and braked the step after (seed 0 of the built-in highway: +1.89,
//! then −3.03 m/s²).
//! While the ego's body straddles a lane line and reaches into the lane it was last wholly
//! inside, it is therefore kept on that lane: `moveTo` there at its front bumper's position
//! along it (less the step SUMO then drives at `setSpeed`'s speed), `setLateralLanePosition`
//! at its front bumper's offset from that lane's centre. SUMO's position of the ego (its front
//! bumper) stays the plan's; its heading is its lane's while held (SUMO has no way to set it
//! other than `moveToXY`), so the centre computed from SUMO's pose is off by up to half the
//! length times the sine of the plan's heading (`ego_check.csv`: `held`). Once the body is
//! wholly inside the new lane it is moved by `moveToXY` (and re-placed) there. The cost: a car
//! behind the ego in the lane it enters sees it only then, not from the moment its front
//! crossed the line (SUMO gives it no shadow there either way).
//!
//! With [`Driver::Sumo`], the same route is driven by a SUMO car (type `reference`: the ego's
//! size, desired speed and acceleration bounds, SUMO's Krauss and LC2013), inserted the same
//! way at the same time, and measured with the same metrics; [`Driver::SumoDefault`] is the
//! same car with SUMO's default passenger acceleration and deceleration (2.6 and 4.5 m/s²).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::network::{self, Highway};
use super::process::{find_binary, Sumo, SumoError};
use super::traci::{self, ContextResult, Departure, MoveToXy, TraciError};
use crate::geometry::{ego_centre_offset, Rect};
use crate::planner::{Plan, PlannerSettings};
use crate::scene::{Lane, ObservedVehicle, Road};
use crate::service::{EgoMsg, LaneMsg, Request, RoadMsg, Service, VehicleMsg};
use crate::sim::courtesy::ego_followers;
use crate::sim::metrics::{Metrics, MetricsRecorder};
use crate::sim::scenario::Behaviour;
use crate::sim::trace::{Row, Trace};
use crate::sim::traffic::Car;
use crate::vehicle::{self, State, VehicleParams};

/// The SUMO step and our planning period \[s\].
pub const STEP_S: f64 = 0.1;
/// The context subscription's radius \[m\].
pub const CONTEXT_RANGE_M: f64 = 300.0;
/// Perception ahead of the ego \[m\].
pub const PERCEPTION_AHEAD_M: f64 = 300.0;
/// Perception behind the ego \[m\].
pub const PERCEPTION_BEHIND_M: f64 = 100.0;
/// The ego's SUMO id.
pub const EGO_ID: &str = "ego";

/// Who drives the ego's route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Driver {
    /// Our planner.
    Ia,
    /// SUMO's own car following and lane changing (the reference), with the ego's size,
    /// desired speed and acceleration bounds.
    Sumo,
    /// The same with SUMO's default passenger car's acceleration (2.6 m/s²) and deceleration
    /// (4.5 m/s²).
    SumoDefault,
}

impl Driver {
    /// Its name in tables.
    pub fn as_str(&self) -> &'static str {
        match self {
            Driver::Ia => "ia",
            Driver::Sumo => "sumo",
            Driver::SumoDefault => "sumo-default",
        }
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct SumoOptions {
    /// The `sumo` binary (else found as [`find_binary`] says).
    pub sumo: Option<PathBuf>,
    /// TraCI port (0: a free one).
    pub port: u16,
    /// A user's `.sumocfg` instead of the built-in highway.
    pub config: Option<PathBuf>,
    /// The ego's route on a user's network (edge ids); the built-in one drives its only edge.
    pub route: Vec<String>,
    /// The built-in highway and its traffic.
    pub highway: Highway,
    /// SUMO's random seed (arrivals and desired speeds).
    pub seed: u64,
    /// Who drives.
    pub driver: Driver,
    /// Simulated time before the ego is inserted \[s\] (None: length / 25 m/s + 20 s).
    pub warmup_s: Option<f64>,
    /// Longest episode after the insertion \[s\].
    pub duration_s: f64,
    /// Where the ego's run ends, in the road frame \[m\] (None: 50 m before the route's end).
    pub end_x: Option<f64>,
    /// The ego's desired speed \[m/s\].
    pub desired_speed: f64,
    /// Re-place the ego after lane changes (see the module).
    pub ghost_workaround: bool,
    /// Keep the ego on the lane it is leaving while its body still reaches into it (see the
    /// module).
    pub hold_lane: bool,
    /// Where the scenario files and SUMO's log go.
    pub work_dir: PathBuf,
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// The planner's settings.
    pub planner: PlannerSettings,
    /// Keep every plan (for replays).
    pub keep_plans: bool,
    /// Bound on every TraCI read.
    pub read_timeout: Duration,
    /// Keep every planning request (SPEC §10 lines, replayable with `iaplan serve`).
    pub keep_requests: bool,
}

impl Default for SumoOptions {
    fn default() -> Self {
        Self {
            sumo: None,
            port: 0,
            config: None,
            route: Vec::new(),
            highway: Highway::default(),
            seed: 0,
            driver: Driver::Ia,
            warmup_s: None,
            duration_s: 300.0,
            end_x: None,
            desired_speed: 120.0 / 3.6,
            ghost_workaround: true,
            hold_lane: true,
            work_dir: PathBuf::from("out/sumo"),
            vehicle: VehicleParams::default(),
            planner: PlannerSettings::default(),
            keep_plans: false,
            read_timeout: Duration::from_secs(30),
            keep_requests: false,
        }
    }
}

/// The summary of one episode: SPEC §8 and §13 metrics, and what SUMO says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SumoSummary {
    /// The metrics of `sim` (collisions from our rectangles).
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Who drove.
    pub driver: Driver,
    /// Collisions involving the ego in SUMO's own list.
    pub sumo_collisions: usize,
    /// Every collision in SUMO's list (traffic among itself included).
    pub sumo_collisions_all: usize,
    /// Largest distance between the ego's rectangle centre in SUMO (from SUMO's position and
    /// heading) and the plan's \[m\].
    pub max_placement_error_m: f64,
    /// Largest distance between SUMO's position of the ego (its front bumper, the point it is
    /// placed by) and the plan's front bumper \[m\].
    #[serde(default)]
    pub max_front_error_m: f64,
    /// Re-placements of the ego against the ghost.
    pub ghost_replacements: usize,
    /// Steps at which the ego was kept on the lane it was leaving (see the module).
    #[serde(default)]
    pub lane_hold_steps: usize,
    /// Circles covering each obstacle in the planner's collision rows.
    pub obstacle_circles: usize,
    /// SUMO time at which the ego was inserted \[s\].
    pub inserted_at_s: f64,
    /// SUMO's version string.
    pub sumo_version: String,
    /// Every step at which a car the ego led (by SPEC §13's rule) braked harder than
    /// 3 m/s², with SUMO's own view of that car's leader.
    #[serde(default)]
    pub hard_brakes: Vec<HardBrake>,
}

/// A car the ego led braking harder than SPEC §13's 3 m/s², and whom SUMO had it follow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HardBrake {
    /// Episode time at the step's end \[s\].
    pub t: f64,
    /// The braking car's SUMO id.
    pub follower: String,
    /// Its deceleration over the step \[m/s²\].
    pub brake_mps2: f64,
    /// Its leader in SUMO after the step (`getLeader` within 200 m; "" for none): the ego
    /// only when SUMO's car follows it, whatever its body covers.
    pub sumo_leader: String,
    /// The gap to that leader \[m\] (SUMO's, net of the follower's minGap; None for none).
    pub sumo_leader_gap_m: Option<f64>,
    /// How far the ego's body reached into the braking car's lane (the widest overlap over
    /// the lanes the car was in) at the step's start \[m\].
    pub ego_overlap_m: f64,
}

/// The ego in SUMO and in its plan, every step (for the placement check).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoCheck {
    /// Episode time \[s\].
    pub t: f64,
    /// Rectangle centre SUMO reports \[m\].
    pub sumo: (f64, f64),
    /// Rectangle centre the plan put it at \[m\].
    pub plan: (f64, f64),
    /// The ego was re-placed against the ghost before this step.
    pub replaced: bool,
    /// The ego was kept on the lane it was leaving (`moveTo`) before this step: SUMO then
    /// draws it along that lane, its own heading the lane's.
    pub held: bool,
    /// SUMO's position of the ego (its front bumper) \[m\].
    pub sumo_front: (f64, f64),
    /// The front bumper of the plan's rectangle \[m\].
    pub plan_front: (f64, f64),
    /// The speed SUMO reports for the ego \[m/s\].
    pub sumo_speed: f64,
    /// The speed of the plan \[m/s\].
    pub plan_speed: f64,
}

/// What an episode produced.
#[derive(Debug, Clone)]
pub struct SumoRun {
    /// The summary.
    pub summary: SumoSummary,
    /// The trace (SPEC §9): the ego and every vehicle within 300 m of it, every 0.1 s.
    pub trace: Trace,
    /// SUMO's and the plan's ego position, every step.
    pub checks: Vec<EgoCheck>,
    /// Every plan, when kept.
    pub plans: Vec<Plan>,
    /// The road in our frame.
    pub road: Road,
    /// Its length (the route's first edge) \[m\].
    pub road_length: f64,
    /// The ego's desired speed \[m/s\].
    pub desired_speed: f64,
    /// Every planning request as one JSON line, when kept.
    pub requests: String,
}

/// Why an episode could not be run.
#[derive(Debug, thiserror::Error)]
pub enum SumoRunError {
    /// SUMO (the process, the connection or a file).
    #[error(transparent)]
    Sumo(#[from] SumoError),
    /// Bad input.
    #[error("{0}")]
    Invalid(String),
    /// The planner refused its input.
    #[error("planning at t = {t} s: {message}")]
    Plan {
        /// Episode time.
        t: f64,
        /// Why.
        message: String,
    },
}

/// A rigid frame: the road's along +x, its right edge at y = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Origin in SUMO's coordinates.
    pub origin: (f64, f64),
    /// Unit direction of the road.
    pub dir: (f64, f64),
}

impl Frame {
    /// SUMO coordinates to ours.
    pub fn to_local(&self, p: (f64, f64)) -> (f64, f64) {
        let (dx, dy) = (p.0 - self.origin.0, p.1 - self.origin.1);
        (
            dx * self.dir.0 + dy * self.dir.1,
            -dx * self.dir.1 + dy * self.dir.0,
        )
    }
    /// Ours to SUMO's.
    pub fn to_world(&self, p: (f64, f64)) -> (f64, f64) {
        (
            self.origin.0 + p.0 * self.dir.0 - p.1 * self.dir.1,
            self.origin.1 + p.0 * self.dir.1 + p.1 * self.dir.0,
        )
    }
    /// The road's heading in SUMO's frame \[rad\].
    pub fn heading(&self) -> f64 {
        self.dir.1.atan2(self.dir.0)
    }
}

/// SUMO's angle (degrees clockwise from north) as a heading in the frame \[rad\].
pub fn heading_from_angle(angle_deg: f64, frame: &Frame) -> f64 {
    let h = (90.0 - angle_deg).to_radians() - frame.heading();
    (h + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

/// A heading in the frame as SUMO's angle \[deg\].
pub fn angle_from_heading(h: f64, frame: &Frame) -> f64 {
    (90.0 - (h + frame.heading()).to_degrees()).rem_euclid(360.0)
}

/// One lane as SUMO gives it: id, shape, width.
pub type LaneShape = (String, Vec<(f64, f64)>, f64);

/// The road of an edge from its lanes' shapes: straight and parallel, else an error naming
/// the lane.
pub fn road_from_lanes(shapes: &[LaneShape]) -> Result<(Frame, Road, f64), String> {
    let (id0, s0, w0) = shapes
        .first()
        .ok_or("the route's first edge has no lanes")?;
    if s0.len() < 2 {
        return Err(format!("lane {id0}: its shape has fewer than 2 points"));
    }
    let (a, b) = (s0[0], s0[s0.len() - 1]);
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    if len < 1.0 {
        return Err(format!("lane {id0}: shorter than 1 m"));
    }
    let dir = ((b.0 - a.0) / len, (b.1 - a.1) / len);
    // Right edge of lane 0 at the start: its centre moved right by half its width.
    let origin = (a.0 + 0.5 * w0 * dir.1, a.1 - 0.5 * w0 * dir.0);
    let frame = Frame { origin, dir };
    let mut lanes = Vec::new();
    for (id, s, w) in shapes {
        let c = frame.to_local(s[0]).1;
        for p in s {
            let dev = (frame.to_local(*p).1 - c).abs();
            if dev > 0.05 {
                return Err(format!(
                    "lane {id}: not straight and parallel to lane {id0} (a shape point {dev:.2} m off); \
                     only straight roads are supported"
                ));
            }
        }
        lanes.push(Lane {
            center: c,
            width: *w,
        });
    }
    for w in lanes.windows(2) {
        if w[1].center <= w[0].center {
            return Err("the edge's lanes are not ordered from the right".into());
        }
    }
    Ok((frame, Road { lanes }, len))
}

/// One vehicle of a context result in our frame.
#[derive(Debug, Clone, PartialEq)]
struct Seen {
    sumo_id: String,
    /// SUMO's position of the vehicle: the centre of its front bumper.
    front: (f64, f64),
    rect: Rect,
    speed: f64,
    accel: f64,
}

fn parse_context(c: &ContextResult, frame: &Frame) -> Result<Vec<Seen>, TraciError> {
    let mut out = Vec::with_capacity(c.objects.len());
    for o in &c.objects {
        let front = frame.to_local(o.get(traci::VAR_POSITION)?.as_pos()?);
        let heading = heading_from_angle(o.get(traci::VAR_ANGLE)?.as_f64()?, frame);
        let length = o.get(traci::VAR_LENGTH)?.as_f64()?;
        let width = o.get(traci::VAR_WIDTH)?.as_f64()?;
        let (s, co) = heading.sin_cos();
        out.push(Seen {
            sumo_id: o.id.clone(),
            front,
            rect: Rect {
                cx: front.0 - 0.5 * length * co,
                cy: front.1 - 0.5 * length * s,
                heading,
                length,
                width,
            },
            speed: o.get(traci::VAR_SPEED)?.as_f64()?,
            accel: o.get(traci::VAR_ACCELERATION)?.as_f64()?,
        });
    }
    Ok(out)
}

const CONTEXT_VARS: [u8; 6] = [
    traci::VAR_POSITION,
    traci::VAR_ANGLE,
    traci::VAR_SPEED,
    traci::VAR_LENGTH,
    traci::VAR_WIDTH,
    traci::VAR_ACCELERATION,
];

/// Numeric ids for SUMO's string ids, in order of first sight (the ego is 0).
#[derive(Debug, Default)]
struct Ids(HashMap<String, u64>);

impl Ids {
    fn get(&mut self, s: &str) -> u64 {
        if s == EGO_ID {
            return 0;
        }
        let n = self.0.len() as u64 + 1;
        *self.0.entry(s.to_owned()).or_insert(n)
    }
}

/// Whether the rectangle reaches into lane `lane`'s band.
pub fn overlaps_lane(r: &Rect, road: &Road, lane: usize) -> bool {
    let (lo, hi) = r.y_extent();
    let l = &road.lanes[lane];
    lo < l.center + 0.5 * l.width && hi > l.center - 0.5 * l.width
}

/// The lane whose band holds the whole rectangle, if any.
pub fn lane_holding(r: &Rect, road: &Road) -> Option<usize> {
    let (lo, hi) = r.y_extent();
    road.lanes
        .iter()
        .position(|l| lo >= l.center - 0.5 * l.width && hi <= l.center + 0.5 * l.width)
}

fn car_of(id: u64, s: &Seen, road: &Road) -> Car {
    Car {
        id,
        x: s.rect.cx,
        y: s.rect.cy,
        speed: s.speed,
        accel: s.accel,
        desired: s.speed,
        length: s.rect.length,
        width: s.rect.width,
        behaviour: Behaviour::Cruise,
        // The lane of its centre; a car across a lane line is also in the other lane by
        // the overlap rule of `sim::courtesy`.
        lane: road.nearest_lane(s.rect.cy),
        // Car::heading() is atan(lateral / speed): keep SUMO's heading.
        lateral_speed: s.speed * s.rect.heading.tan(),
        last_change: 0.0,
    }
}

struct Episode {
    sumo: Sumo,
    frame: Frame,
    road: Road,
    /// The route's first edge, whose lanes `road` holds.
    first_edge: String,
    route_id: String,
    vtype: String,
    road_length: f64,
    depart_speed_max: f64,
}

impl Episode {
    fn traci<T>(&mut self, r: Result<T, TraciError>, when: &str) -> Result<T, SumoRunError> {
        r.map_err(|e| SumoRunError::Sumo(self.sumo.explain(e, when)))
    }

    fn sim_time(&mut self) -> Result<f64, SumoRunError> {
        let v = self.sumo.conn.sim_var(traci::VAR_TIME);
        let v = self.traci(v, "reading the time")?;
        self.traci(v.as_f64(), "reading the time")
    }

    fn step(&mut self, when: &str) -> Result<(), SumoRunError> {
        let r = self.sumo.conn.step(0.0);
        self.traci(r, when)
    }

    /// A hard braking of `car` (SUMO's `seen`) the ego at `ego` led: SUMO's leader of it now.
    fn hard_brake(
        &mut self,
        t: f64,
        car: &Car,
        seen: &Seen,
        ego: &Rect,
    ) -> Result<HardBrake, SumoRunError> {
        let mut w = traci::Writer::new();
        w.u8(traci::VAR_LEADER)
            .string(&seen.sumo_id)
            .typed_f64(200.0);
        let cmd = traci::Command {
            id: traci::CMD_GET_VEHICLE_VARIABLE,
            content: w.buf,
        };
        let v = self.sumo.conn.get(&[cmd]);
        let v = self.traci(v, "reading a braking car's leader")?;
        let (leader, gap) = match v.first() {
            Some(traci::Value::Compound(p)) if p.len() == 2 => {
                let id = self.traci(p[0].as_str().map(str::to_owned), "reading a leader")?;
                let gap = self.traci(p[1].as_f64(), "reading a leader's gap")?;
                let gap = (!id.is_empty()).then_some(gap);
                (id, gap)
            }
            other => {
                return Err(SumoRunError::Invalid(format!(
                    "SUMO answered getLeader of {} with {other:?}",
                    seen.sumo_id
                )))
            }
        };
        // Over the lanes the car is in (its centre's, and any its body reaches into), as
        // `sim::courtesy::ego_followers` looks for its leader.
        let (lo, hi) = ego.y_extent();
        let (clo, chi) = car.rect().y_extent();
        let inside = |l: &Lane, a: f64, b: f64| {
            b.min(l.center + 0.5 * l.width) - a.max(l.center - 0.5 * l.width)
        };
        let overlap = self
            .road
            .lanes
            .iter()
            .enumerate()
            .filter(|(i, l)| *i == car.lane || inside(l, clo, chi) > 0.0)
            .map(|(_, l)| inside(l, lo, hi))
            .fold(0.0, f64::max);
        Ok(HardBrake {
            t: (t * 1e6).round() / 1e6,
            follower: seen.sumo_id.clone(),
            brake_mps2: -car.accel,
            sumo_leader: leader,
            sumo_leader_gap_m: gap,
            ego_overlap_m: overlap.max(0.0),
        })
    }

    fn ego_context(&mut self) -> Option<ContextResult> {
        self.sumo
            .conn
            .contexts
            .iter()
            .find(|c| c.ego == EGO_ID)
            .cloned()
    }

    /// Inserts the ego (or the reference car) and waits until SUMO has it on the road.
    fn insert(&mut self, vtype: &str) -> Result<(), SumoRunError> {
        let add = traci::add_vehicle(
            EGO_ID,
            &Departure {
                route: &self.route_id.clone(),
                vtype,
                depart: "now",
                lane: "free",
                pos: "base",
                speed: "max",
            },
        );
        let r = self.sumo.conn.set(&[add]);
        self.traci(r, "adding the ego")?;
        for _ in 0..600 {
            self.step("waiting for the ego's insertion")?;
            let probe = self
                .sumo
                .conn
                .get(&[traci::get_vehicle(traci::VAR_ROAD_ID, EGO_ID)]);
            match probe {
                Ok(_) => return Ok(()),
                Err(TraciError::Refused { .. }) => {}
                Err(e) => return Err(SumoRunError::Sumo(self.sumo.explain(e, "inserting"))),
            }
        }
        Err(SumoRunError::Invalid(
            "SUMO did not insert the ego within 60 s (its first lane stays full)".into(),
        ))
    }

    fn control_commands(&self, x: &State, p: &VehicleParams) -> Vec<traci::Command> {
        let r = Rect::ego(p, x);
        let (s, c) = r.heading.sin_cos();
        let front = self
            .frame
            .to_world((r.cx + 0.5 * r.length * c, r.cy + 0.5 * r.length * s));
        vec![
            traci::move_to_xy(
                EGO_ID,
                &MoveToXy {
                    edge: "",
                    lane: -1,
                    x: front.0,
                    y: front.1,
                    angle: angle_from_heading(r.heading, &self.frame),
                    keep_route: 2,
                    match_threshold: 100.0,
                },
            ),
            traci::set_vehicle_f64(traci::VAR_SPEED, EGO_ID, x[vehicle::VX].max(0.0)),
        ]
    }

    fn take_control(&mut self, vx_max: f64) -> Result<(), SumoRunError> {
        let mut cmds = vec![
            traci::set_vehicle_i32(traci::VAR_SPEEDSETMODE, EGO_ID, 0),
            traci::set_vehicle_i32(traci::VAR_LANECHANGE_MODE, EGO_ID, 0),
            traci::set_vehicle_f64(traci::VAR_MAXSPEED, EGO_ID, vx_max),
        ];
        if self.vtype == network::EGO_TYPE {
            // From now on (re-placements too) the type of the planner's top speed.
            let mut w = traci::Writer::new();
            w.u8(traci::VAR_TYPE)
                .string(EGO_ID)
                .typed_string(network::EGO_CONTROLLED_TYPE);
            cmds.push(traci::Command {
                id: traci::CMD_SET_VEHICLE_VARIABLE,
                content: w.buf,
            });
            self.vtype = network::EGO_CONTROLLED_TYPE.into();
            self.depart_speed_max = vx_max;
        }
        let r = self.sumo.conn.set(&cmds);
        self.traci(r, "taking control of the ego")
    }

    fn subscribe(&mut self) -> Result<ContextResult, SumoRunError> {
        let r = self
            .sumo
            .conn
            .subscribe_context(EGO_ID, CONTEXT_RANGE_M, &CONTEXT_VARS);
        self.traci(r, "subscribing to the ego's surroundings")
    }

    /// While the ego's body straddles a lane line and still reaches into `lane` (the lane it
    /// was last wholly inside): the commands that keep it there, at the pose of `x`, instead
    /// of `moveToXY` (which puts it on the lane of its front bumper). `moveTo` puts it at its
    /// front's position along that lane less the step SUMO then drives at `setSpeed`'s speed
    /// (SUMO's Euler update), `setLateralLanePosition` at its front's offset from the lane's
    /// centre. `prev` is the pose SUMO has it at now.
    fn hold_on_lane(
        &mut self,
        x: &State,
        prev: &State,
        p: &VehicleParams,
        lane: usize,
    ) -> Result<Vec<traci::Command>, SumoRunError> {
        let front = |s: &State| {
            let r = Rect::ego(p, s);
            let (sn, c) = r.heading.sin_cos();
            (r.cx + 0.5 * r.length * c, r.cy + 0.5 * r.length * sn)
        };
        let (f, f0) = (front(x), front(prev));
        let got = self.sumo.conn.get(&[
            traci::get_vehicle(traci::VAR_ROAD_ID, EGO_ID),
            traci::get_vehicle(traci::VAR_LANEPOSITION, EGO_ID),
        ]);
        let got = self.traci(got, "reading the ego's lane position")?;
        let edge = self.traci(got[0].as_str().map(str::to_owned), "reading the ego's edge")?;
        let pos = self.traci(got[1].as_f64(), "reading the ego's lane position")?;
        if edge != self.first_edge {
            // `road` describes the first edge's lanes only.
            return Ok(self.control_commands(x, p));
        }
        let v = x[vehicle::VX].max(0.0);
        let centre = self.road.lanes[lane].center;
        Ok(hold_commands(
            EGO_ID,
            &format!("{edge}_{lane}"),
            pos + (f.0 - f0.0),
            f.1 - centre,
            v,
        ))
    }

    /// Removes the ego and adds it again at the pose of `x` (see the module's ghost).
    fn replace(&mut self, x: &State, p: &VehicleParams, lane: usize) -> Result<(), SumoRunError> {
        let r = Rect::ego(p, x);
        let front_x = r.cx + 0.5 * r.length * r.heading.cos();
        let mut moves = vec![traci::set_vehicle_f64(
            traci::VAR_MAXSPEED,
            EGO_ID,
            p.vx_max,
        )];
        moves.extend(self.control_commands(x, p));
        let cmds = replacement_commands(
            EGO_ID,
            &self.route_id.clone(),
            &self.vtype.clone(),
            lane,
            front_x.max(r.length),
            x[vehicle::VX].min(self.depart_speed_max),
            moves,
        );
        let r = self.sumo.conn.set(&cmds);
        self.traci(r, "re-placing the ego")
    }
}

/// The commands that keep a vehicle on `lane` (a SUMO lane id) instead of moving it with
/// `moveToXY`: at the end of the next step its front bumper is `front_pos` along that lane
/// and `pos_lat` left of its centre, its speed `speed`. `moveTo` puts it `speed` × 0.1 s short
/// of `front_pos` (SUMO's Euler update then drives it there at `setSpeed`'s speed, its speed
/// checks being off) and `setLateralLanePosition` sets the offset (its lane changes off).
/// SUMO gives it its lane's heading.
pub fn hold_commands(
    id: &str,
    lane: &str,
    front_pos: f64,
    pos_lat: f64,
    speed: f64,
) -> Vec<traci::Command> {
    let mut mv = traci::Writer::new();
    mv.u8(traci::VAR_MOVE_TO)
        .string(id)
        .compound(3)
        .typed_string(lane)
        .typed_f64(front_pos - speed * STEP_S)
        .typed_i32(0); // MOVE_AUTOMATIC
    vec![
        traci::Command {
            id: traci::CMD_SET_VEHICLE_VARIABLE,
            content: mv.buf,
        },
        traci::set_vehicle_f64(traci::VAR_LANEPOSITION_LAT, id, pos_lat),
        traci::set_vehicle_f64(traci::VAR_SPEED, id, speed),
    ]
}

/// The commands that re-place a vehicle moved by `moveToXY` (the ghost workaround): remove
/// it, add it again on `lane` at `front_pos` along its route with `speed` (at most its type's
/// maximum), move it with `moves` (its maximum speed, `moveToXY` and speed), and turn SUMO's
/// speed checks and lane changes off again. Its subscriptions must be renewed after the next step.
pub fn replacement_commands(
    id: &str,
    route: &str,
    vtype: &str,
    lane: usize,
    front_pos: f64,
    speed: f64,
    moves: Vec<traci::Command>,
) -> Vec<traci::Command> {
    let mut rm = traci::Writer::new();
    rm.u8(traci::REMOVE).string(id).typed_byte(3); // vaporised
    let mut cmds = vec![traci::Command {
        id: traci::CMD_SET_VEHICLE_VARIABLE,
        content: rm.buf,
    }];
    let (lane_s, pos_s, speed_s) = (
        lane.to_string(),
        format!("{front_pos}"),
        format!("{}", speed.max(0.0)),
    );
    cmds.push(traci::add_vehicle(
        id,
        &Departure {
            route,
            vtype,
            depart: "now",
            lane: &lane_s,
            pos: &pos_s,
            speed: &speed_s,
        },
    ));
    cmds.extend(moves);
    cmds.push(traci::set_vehicle_i32(traci::VAR_SPEEDSETMODE, id, 0));
    cmds.push(traci::set_vehicle_i32(traci::VAR_LANECHANGE_MODE, id, 0));
    cmds
}

fn setup(opts: &SumoOptions) -> Result<Episode, SumoRunError> {
    opts.highway.validate().map_err(SumoRunError::Invalid)?;
    if !(opts.desired_speed > 0.0 && opts.desired_speed <= opts.vehicle.vx_max) {
        return Err(SumoRunError::Invalid(format!(
            "invalid --desired-speed = {}: must lie in (0, {}] m/s",
            opts.desired_speed, opts.vehicle.vx_max
        )));
    }
    if !(opts.duration_s > 0.0 && opts.duration_s.is_finite()) {
        return Err(SumoRunError::Invalid(format!(
            "invalid --duration = {}: must be positive",
            opts.duration_s
        )));
    }
    let sumo_bin = find_binary("sumo", opts.sumo.as_deref())?;
    let dir = &opts.work_dir;
    std::fs::create_dir_all(dir).map_err(|e| SumoError::File {
        path: dir.display().to_string(),
        source: e,
    })?;
    let p = &opts.vehicle;
    let warmup = opts.warmup_s.unwrap_or(opts.highway.length_m / 25.0 + 20.0);
    let (config, route_edges, vtype) = match &opts.config {
        Some(c) => {
            if !c.is_file() {
                return Err(SumoRunError::Invalid(format!(
                    "--config {}: no such file",
                    c.display()
                )));
            }
            if opts.route.is_empty() {
                return Err(SumoRunError::Invalid(
                    "--config needs --route EDGE[,EDGE...]: the edges the ego drives".into(),
                ));
            }
            (c.clone(), opts.route.clone(), "DEFAULT_VEHTYPE".to_string())
        }
        None => {
            let netgen = find_binary("netgenerate", Some(&sumo_bin))
                .or_else(|_| find_binary("netgenerate", None))?;
            let end = warmup + opts.duration_s + 60.0;
            let files = network::write_builtin(
                &netgen,
                dir,
                &opts.highway,
                &network::EgoType::of(p, opts.desired_speed),
                end,
            )?;
            let t = match opts.driver {
                Driver::Ia => network::EGO_TYPE,
                Driver::Sumo => network::REFERENCE_TYPE,
                Driver::SumoDefault => network::REFERENCE_DEFAULT_TYPE,
            };
            (files.config, vec![network::EDGE.to_string()], t.to_string())
        }
    };
    let args: Vec<String> = [
        "-c",
        &config.display().to_string(),
        "--step-length",
        &STEP_S.to_string(),
        "--seed",
        &opts.seed.to_string(),
        "--lanechange.duration",
        "3",
        "--collision.action",
        "warn",
        "--collision.mingap-factor",
        "0",
        "--collision.check-junctions",
        "true",
        "--time-to-teleport",
        "-1",
        "--no-step-log",
        "true",
        "--duration-log.disable",
        "true",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let log = dir.join("sumo.log");
    let sumo = Sumo::start(
        &sumo_bin,
        &args,
        opts.port,
        &log,
        Duration::from_secs(20),
        opts.read_timeout,
    )?;
    let mut ep = Episode {
        sumo,
        frame: Frame {
            origin: (0.0, 0.0),
            dir: (1.0, 0.0),
        },
        road: Road { lanes: Vec::new() },
        first_edge: String::new(),
        route_id: network::EGO_ROUTE.into(),
        vtype,
        road_length: 0.0,
        depart_speed_max: opts.desired_speed,
    };
    let r = ep.sumo.conn.set_order(1);
    ep.traci(r, "setting the client order")?;
    // The road: the lanes of the route's first edge.
    let edge = route_edges[0].clone();
    ep.first_edge = edge.clone();
    let mut shapes = Vec::new();
    for i in 0..16 {
        let lane = format!("{edge}_{i}");
        match ep.sumo.conn.lane_shape(&lane) {
            Ok(s) => {
                let w = ep.sumo.conn.lane_width(&lane);
                let w = ep.traci(w, "reading a lane's width")?;
                shapes.push((lane, s, w));
            }
            Err(TraciError::Refused { .. }) => break,
            Err(e) => return Err(SumoRunError::Sumo(ep.sumo.explain(e, "reading the road"))),
        }
    }
    if shapes.is_empty() {
        return Err(SumoRunError::Invalid(format!(
            "--route: edge {edge} has no lanes in the network"
        )));
    }
    let (frame, road, len) = road_from_lanes(&shapes).map_err(SumoRunError::Invalid)?;
    ep.frame = frame;
    ep.road_length = len;
    ep.road = road;
    if opts.config.is_some() {
        ep.route_id = "iaplan_ego_route".into();
        let edges: Vec<&str> = route_edges.iter().map(String::as_str).collect();
        let r = ep.sumo.conn.set(&[traci::add_route(&ep.route_id, &edges)]);
        ep.traci(r, "adding the ego's route")?;
    }
    if warmup > 0.0 {
        let r = ep.sumo.conn.step(warmup);
        ep.traci(r, "warming up")?;
    }
    Ok(ep)
}

/// The ego's CG state from its rectangle in SUMO.
fn state_from(r: &Rect, speed: f64, p: &VehicleParams) -> State {
    let off = ego_centre_offset(p);
    let mut x = [0.0; vehicle::NX];
    x[vehicle::X] = r.cx - off * r.heading.cos();
    x[vehicle::Y] = r.cy - off * r.heading.sin();
    x[vehicle::THETA] = r.heading;
    x[vehicle::VX] = speed;
    x
}

/// Runs one episode.
pub fn run_episode(
    opts: &SumoOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<SumoRun, SumoRunError> {
    let mut ep = setup(opts)?;
    let sumo_version = ep.sumo.version.clone();
    let p = opts.vehicle;
    let vtype = ep.vtype.clone();
    ep.insert(&vtype)?;
    let t0 = ep.sim_time()?;
    if opts.driver == Driver::Ia {
        ep.take_control(p.vx_max)?;
    }
    let mut ctx = ep.subscribe()?;
    let end_x = opts.end_x.unwrap_or(ep.road_length - 50.0);

    let mut service = Service::new(p, opts.planner.clone()).map_err(|e| SumoRunError::Plan {
        t: 0.0,
        message: e.to_string(),
    })?;
    let mut ids = Ids::default();
    let mut metrics = MetricsRecorder::default();
    // The cars whose leader was the ego at the previous step (SPEC §13, as in `sim`).
    let mut led: Vec<u64> = Vec::new();
    let mut led_at = 0.0;
    let mut led_rect: Option<Rect> = None;
    let mut hard_brakes = Vec::new();
    let hard_mps2 = crate::sim::courtesy::FollowerBrakes::default().hard_mps2;
    let mut trace = Trace::new();
    let mut checks = Vec::new();
    let mut plans = Vec::new();
    let mut requests = String::new();
    let (mut sumo_coll, mut sumo_coll_all) = (0usize, 0usize);
    let mut max_err: f64 = 0.0;
    let mut replacements = 0usize;
    let mut holds = 0usize;
    let mut x: Option<State> = None;
    let mut planned: Option<Rect> = None;
    let mut a_cmd = 0.0;
    let mut clean_lane: Option<usize> = None;
    let mut replaced = false;
    let mut held = false;
    let mut max_front_err: f64 = 0.0;
    let mut next_progress = 1.0;
    let lanes_msg = RoadMsg {
        lanes: ep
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
    };
    let total = (opts.duration_s / STEP_S).round() as usize;
    for i in 0..=total {
        let t = i as f64 * STEP_S;
        let seen = parse_context(&ctx, &ep.frame);
        let seen = ep.traci(seen, "reading the ego's surroundings")?;
        let Some(ego_seen) = seen.iter().find(|s| s.sumo_id == EGO_ID).cloned() else {
            return Err(SumoRunError::Invalid(format!(
                "the ego left SUMO at t = {t:.1} s (removed or arrived)"
            )));
        };
        let others: Vec<&Seen> = seen.iter().filter(|s| s.sumo_id != EGO_ID).collect();
        // Our ego: the state we moved it to (IA), or SUMO's (reference).
        let (ego_rect, speed) = match (opts.driver, x) {
            (Driver::Ia, Some(xs)) => (Rect::ego(&p, &xs), xs[vehicle::VX]),
            _ => (ego_seen.rect, ego_seen.speed),
        };
        if opts.driver == Driver::Ia && x.is_none() {
            x = Some(state_from(&ego_seen.rect, ego_seen.speed, &p));
        }
        if let Some(pr) = planned {
            let e =
                ((ego_seen.rect.cx - pr.cx).powi(2) + (ego_seen.rect.cy - pr.cy).powi(2)).sqrt();
            max_err = max_err.max(e);
            let pf = (
                pr.cx + 0.5 * pr.length * pr.heading.cos(),
                pr.cy + 0.5 * pr.length * pr.heading.sin(),
            );
            let fe = ((ego_seen.front.0 - pf.0).powi(2) + (ego_seen.front.1 - pf.1).powi(2)).sqrt();
            max_front_err = max_front_err.max(fe);
            checks.push(EgoCheck {
                t,
                sumo: (ego_seen.rect.cx, ego_seen.rect.cy),
                plan: (pr.cx, pr.cy),
                replaced,
                held,
                sumo_front: ego_seen.front,
                plan_front: pf,
                sumo_speed: ego_seen.speed,
                plan_speed: x.map_or(f64::NAN, |xs| xs[vehicle::VX]),
            });
        }
        let cars: Vec<Car> = others
            .iter()
            .map(|s| car_of(ids.get(&s.sumo_id), s, &ep.road))
            .collect();
        if i > 0 {
            metrics.step(t, STEP_S, &ego_rect, speed, &cars, &ep.road, Some(end_x));
        }
        // SUMO's accelerations now are the ones its cars applied over the step that ended
        // now: they count for the cars the ego led when it started.
        if i > 0 {
            metrics.followers(led_at, &led, &cars);
            if let Some(prev) = &led_rect {
                for (c, s) in cars.iter().zip(&others) {
                    if led.contains(&c.id) && -c.accel > hard_mps2 {
                        hard_brakes.push(ep.hard_brake(t, c, s, prev)?);
                    }
                }
            }
        }
        led.clear();
        ego_followers(&ep.road, &cars, &ego_rect, &mut led);
        led_at = t;
        led_rect = Some(ego_rect);
        let ended = ego_rect.cx >= end_x;
        // Plan (IA) before writing the ego's row, so the row carries this cycle's plan.
        let mut status = None;
        let mut target = None;
        let mut next: Option<State> = None;
        if opts.driver == Driver::Ia && !ended && i < total {
            let xs = x.expect("set above");
            let off = ego_centre_offset(&p);
            let (sn, cs) = xs[vehicle::THETA].sin_cos();
            let vehicles: Vec<VehicleMsg> = cars
                .iter()
                .filter(|c| {
                    c.x - ego_rect.cx <= PERCEPTION_AHEAD_M
                        && ego_rect.cx - c.x <= PERCEPTION_BEHIND_M
                })
                .map(|c| {
                    let o: ObservedVehicle = c.observed();
                    VehicleMsg {
                        id: o.id,
                        x: o.x,
                        y: o.y,
                        heading: o.heading,
                        speed: o.speed,
                        length: o.length,
                        width: o.width,
                    }
                })
                .collect();
            let req = Request {
                t,
                reset: i == 0,
                road: lanes_msg.clone(),
                ego: EgoMsg {
                    x: xs[vehicle::X] + off * cs,
                    y: xs[vehicle::Y] + off * sn,
                    heading: xs[vehicle::THETA],
                    vx: xs[vehicle::VX],
                    vy: xs[vehicle::VY],
                    yaw_rate: xs[vehicle::R],
                    steer: xs[vehicle::DELTA],
                    accel: a_cmd,
                    length: Some(p.length),
                    width: Some(p.width),
                },
                vehicles,
                desired_speed: opts.desired_speed,
                target_lane: None,
                extra: Default::default(),
            };
            if opts.keep_requests {
                requests.push_str(&serde_json::to_string(&req).expect("a request serialises"));
                requests.push('\n');
            }
            let (_resp, plan) = service
                .handle_with_plan(&req)
                .map_err(|e| SumoRunError::Plan {
                    t,
                    message: e.to_string(),
                })?;
            let failed = plan.solver.is_some_and(|r| !r.status.is_usable());
            metrics.plan(
                plan.timings.total_ms,
                plan.target_lane,
                plan.status == crate::planner::PlanStatus::Fallback,
                failed,
            );
            let disc = vehicle::Discretisation::for_speed(&p, xs[vehicle::VX], STEP_S);
            // The plan's first STEP_S: its acceleration held, or ramping from the plan's
            // start towards its first input (then the next request starts where this ends).
            let (xn, u) = match plan.accel.ramp_start(&plan.inputs, 0) {
                None => (
                    vehicle::step(&p, &disc, &xs, &plan.inputs[0]),
                    plan.inputs[0],
                ),
                Some(a0) => {
                    let u = [
                        plan.inputs[0][vehicle::GAMMA],
                        plan.accel_at(plan.t + STEP_S),
                    ];
                    (vehicle::step_ramp(&p, &disc, &xs, &u, a0), u)
                }
            };
            a_cmd = u[vehicle::ACCEL];
            let ay = if xn[vehicle::VX] > p.vx_min {
                vehicle::lateral_accel(&p, &xn)
            } else {
                0.0
            };
            metrics.control(a_cmd, ay, STEP_S);
            // The plan being executed, at this instant (SPEC §13's second jerk).
            metrics.planned(plan.accel_at(plan.t), STEP_S);
            status = Some(plan.status.as_str());
            target = Some(plan.target_lane);
            next = Some(xn);
            if opts.keep_plans {
                plans.push(plan);
            }
        } else if opts.driver != Driver::Ia {
            a_cmd = ego_seen.accel;
            metrics.control(a_cmd, 0.0, STEP_S);
        }
        trace.push(&Row {
            t,
            id: 0,
            x: ego_rect.cx,
            y: ego_rect.cy,
            heading: ego_rect.heading,
            speed,
            length: ego_rect.length,
            width: ego_rect.width,
            accel: a_cmd,
            target_lane: target,
            status,
        });
        for c in &cars {
            trace.push(&Row::traffic(t, c));
        }
        if ended || i == total {
            break;
        }
        // Move the ego, step SUMO.
        replaced = false;
        held = false;
        if let Some(xn) = next {
            let rn = Rect::ego(&p, &xn);
            let holding = lane_holding(&rn, &ep.road);
            let lane_change_done = match (holding, clean_lane) {
                (Some(l), Some(c)) => l != c,
                _ => false,
            };
            if holding.is_some() {
                clean_lane = holding;
            }
            if opts.ghost_workaround && lane_change_done {
                ep.replace(&xn, &p, holding.expect("some"))?;
                replacements += 1;
                replaced = true;
            } else {
                let straddling = match (holding, clean_lane, x.as_ref()) {
                    (None, Some(c), Some(_)) => overlaps_lane(&rn, &ep.road, c),
                    _ => false,
                };
                let cmds = match (opts.hold_lane && straddling, x.as_ref()) {
                    (true, Some(prev)) => {
                        holds += 1;
                        held = true;
                        ep.hold_on_lane(&xn, prev, &p, clean_lane.expect("some"))?
                    }
                    _ => ep.control_commands(&xn, &p),
                };
                let r = ep.sumo.conn.set(&cmds);
                ep.traci(r, "moving the ego")?;
            }
            planned = Some(rn);
            x = Some(xn);
        }
        ep.step("stepping the simulation")?;
        if replaced {
            // The re-added ego is a new vehicle for SUMO: subscribe again.
            ctx = ep.subscribe()?;
        } else {
            ctx = ep.ego_context().ok_or_else(|| {
                SumoRunError::Invalid(format!(
                    "the ego left SUMO at t = {:.1} s (removed or arrived)",
                    t + STEP_S
                ))
            })?;
        }
        let coll = ep.sumo.conn.collisions();
        let coll = ep.traci(coll, "reading the collisions")?;
        sumo_coll_all += coll.len();
        sumo_coll += coll
            .iter()
            .filter(|c| c.collider == EGO_ID || c.victim == EGO_ID)
            .count();
        if t + STEP_S >= next_progress {
            progress(t + STEP_S);
            next_progress += 1.0;
        }
    }
    let label = if opts.config.is_some() {
        "sumo-config"
    } else {
        "sumo-highway"
    };
    let summary = SumoSummary {
        metrics: metrics.finish(label, opts.seed),
        driver: opts.driver,
        sumo_collisions: sumo_coll,
        sumo_collisions_all: sumo_coll_all,
        max_placement_error_m: max_err,
        max_front_error_m: max_front_err,
        ghost_replacements: replacements,
        lane_hold_steps: holds,
        obstacle_circles: opts.planner.formulation.obstacle_circles,
        inserted_at_s: t0,
        sumo_version,
        hard_brakes,
    };
    let _ = ep.sumo.close();
    Ok(SumoRun {
        summary,
        trace,
        checks,
        plans,
        road: ep.road.clone(),
        road_length: ep.road_length,
        desired_speed: opts.desired_speed,
        requests,
    })
}

/// Writes `trace.csv`, `summary.json` and `ego_check.csv` into `dir`.
pub fn write_outputs(run: &SumoRun, dir: &Path) -> Result<(), SumoError> {
    let file = |p: &Path| {
        let p = p.display().to_string();
        move |e| SumoError::File { path: p, source: e }
    };
    std::fs::create_dir_all(dir).map_err(file(dir))?;
    let tp = dir.join("trace.csv");
    crate::io::write_atomic(&tp, run.trace.as_str().as_bytes()).map_err(file(&tp))?;
    let sp = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&run.summary).expect("summary serialises");
    crate::io::write_atomic(&sp, json.as_bytes()).map_err(file(&sp))?;
    let cp = dir.join("ego_check.csv");
    let mut s = String::from(
        "t,sumo_x,sumo_y,plan_x,plan_y,replaced,sumo_speed,plan_speed,held,sumo_front_x,sumo_front_y,plan_front_x,plan_front_y\n",
    );
    for c in &run.checks {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            (c.t * 1e6).round() / 1e6,
            c.sumo.0,
            c.sumo.1,
            c.plan.0,
            c.plan.1,
            u8::from(c.replaced),
            c.sumo_speed,
            c.plan_speed,
            u8::from(c.held),
            c.sumo_front.0,
            c.sumo_front.1,
            c.plan_front.0,
            c.plan_front.1
        ));
    }
    crate::io::write_atomic(&cp, s.as_bytes()).map_err(file(&cp))?;
    if !run.requests.is_empty() {
        let rp = dir.join("requests.jsonl");
        crate::io::write_atomic(&rp, run.requests.as_bytes()).map_err(file(&rp))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold_commands_move_the_vehicle_one_step_short_of_where_it_must_be() {
        let cmds = hold_commands("ego", "E_1", 100.0, -1.5, 25.0);
        assert_eq!(cmds.len(), 3);
        assert!(cmds.iter().all(|c| c.id == traci::CMD_SET_VEHICLE_VARIABLE));
        // moveTo: variable, id, compound of lane, position, reason.
        let mut r = traci::Reader::new(&cmds[0].content);
        assert_eq!(r.u8().unwrap(), traci::VAR_MOVE_TO);
        assert_eq!(r.string().unwrap(), "ego");
        let traci::Value::Compound(v) = r.value().unwrap() else {
            panic!("moveTo takes a compound")
        };
        assert_eq!(v[0].as_str().unwrap(), "E_1");
        // SUMO's Euler step then drives 25 m/s × 0.1 s.
        assert!((v[1].as_f64().unwrap() - 97.5).abs() < 1e-12);
        assert_eq!(v[2].as_i32().unwrap(), 0);
        assert_eq!(r.remaining(), 0);
        let mut r = traci::Reader::new(&cmds[1].content);
        assert_eq!(r.u8().unwrap(), traci::VAR_LANEPOSITION_LAT);
        assert_eq!(r.string().unwrap(), "ego");
        assert_eq!(r.value().unwrap().as_f64().unwrap(), -1.5);
        let mut r = traci::Reader::new(&cmds[2].content);
        assert_eq!(r.u8().unwrap(), traci::VAR_SPEED);
    }

    #[test]
    fn frame_and_angles_round_trip() {
        let f = Frame {
            origin: (10.0, -12.0),
            dir: (0.6, 0.8),
        };
        let p = (3.0, 4.0);
        let w = f.to_world(p);
        let back = f.to_local(w);
        assert!((back.0 - p.0).abs() < 1e-12 && (back.1 - p.1).abs() < 1e-12);
        let straight = Frame {
            origin: (0.0, 0.0),
            dir: (1.0, 0.0),
        };
        // East is 90° in SUMO.
        assert!((heading_from_angle(90.0, &straight)).abs() < 1e-12);
        assert!((angle_from_heading(0.1, &straight) - (90.0 - 0.1f64.to_degrees())).abs() < 1e-9);
        assert!((heading_from_angle(angle_from_heading(-0.2, &f), &f) + 0.2).abs() < 1e-12);
    }

    #[test]
    fn road_from_netgenerate_lanes() {
        // netgenerate's three 4 m lanes of edge A0B0: centres at y = -10, -6, -2.
        let shapes: Vec<_> = [-10.0, -6.0, -2.0]
            .iter()
            .enumerate()
            .map(|(i, y)| (format!("A0B0_{i}"), vec![(0.0, *y), (3000.0, *y)], 4.0))
            .collect();
        let (f, road, len) = road_from_lanes(&shapes).unwrap();
        assert_eq!(len, 3000.0);
        assert_eq!(f.origin, (0.0, -12.0));
        let c: Vec<f64> = road.lanes.iter().map(|l| l.center).collect();
        assert_eq!(c, vec![2.0, 6.0, 10.0]);
        let mut bent = shapes.clone();
        bent[1].1.insert(1, (1500.0, -5.0));
        let e = road_from_lanes(&bent).unwrap_err();
        assert!(e.contains("lane A0B0_1"), "{e}");
        let r = Rect {
            cx: 50.0,
            cy: 6.2,
            heading: 0.0,
            length: 4.8,
            width: 1.875,
        };
        assert_eq!(lane_holding(&r, &road), Some(1));
        assert_eq!(lane_holding(&Rect { cy: 4.0, ..r }, &road), None);
    }
}
