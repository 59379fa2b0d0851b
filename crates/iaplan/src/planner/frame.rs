//! Planning on any road (SPEC §14): the planner's problem mapped into the road's frame, any
//! [`MotionPlanner`] run on the straightened problem, and its plan mapped back to the world and
//! checked there with rectangles.
//!
//! # The choice: the straightened Frenet frame
//!
//! The planners (the IA planner and the baseline) plan on a straight road along +x. On a
//! general road ([`crate::road::Road`]) [`InRoadFrame`] gives them the road *straightened*:
//! world points become road coordinates `(s, d)` (station along the reference line, offset to
//! its left) and are used as if they were `(x, y)`. So the planner's dynamics are the Frenet
//! dynamics approximated: the bicycle model is integrated in `(s, d)` as if the road were
//! straight. What this leaves out, at curvature `κ` and offset `d`:
//!
//! * the station rate: a car at speed `v` at offset `d` covers `ds/dt = v/(1 − κ·d)`. The
//!   frame's speed is that station rate (the ego's `vx` is divided by `1 − κ·d` going in and
//!   multiplied by it coming back, its acceleration likewise), so positions and speeds of the
//!   mapped plan agree; the price is that the desired speed and the speed limits apply to the
//!   station rate, and the car drives `κ·d` slower than it on the inside of a bend (faster on
//!   the outside);
//! * the turning of the frame: following the road needs the yaw rate `κ·ṡ` and the
//!   steady-state steering, side slip and heading of that cornering, which the straightened
//!   plan does not contain. The map adds them explicitly, in both directions: into the frame
//!   the ego's yaw rate, steering, lateral speed and heading are taken relative to the
//!   steady-state cornering of its point of the road ([`cornering`], solved on the planner's
//!   own model), and back in the world the plan's states get them added (and its inputs the
//!   steering rate of the changing curvature and the cornering's longitudinal drag), so the
//!   tracker's reference carries the curvature feed-forward;
//! * the stretching of the station: a world displacement `(l_t, l_n)` along and across the
//!   road at offset `d` is `(l_t/(1 − κ·d), l_n)` in the frame. The heading map straightens
//!   the car's velocity the same way (its direction `χ` relative to the tangent becomes
//!   `tan χ_f = (1 − κ·d)·tan χ`, and the frame's heading is that less the frame's own body
//!   slip), and the yaw rate relative to the road's is scaled by `1 − κ·d`; so a world state
//!   moves across the road at the rate its frame state says, and a mapped plan's positions,
//!   headings and yaw rates agree with each other. (Without it, in a lane change in a bend a
//!   tracker that holds the positions drove headings `1/(1 − κ·d)` times the plan's, and each
//!   10 Hz cycle took them back into the frame as a larger heading than the last plan had:
//!   on `e2-curved` seed 8 a change to the outside of the first 400 m bend overshot the lane
//!   centre by 0.43 m, against 0.20 m for the same change on the straight road.) The frame's
//!   speed `vx/(1 − κ·d)` also changes while the scale does (crossing the road, or a
//!   curvature that changes under the car): the accelerations carry that term both ways;
//! * the lateral acceleration `v²·κ` of that cornering in the slip and rollover limits of the
//!   planner's own model. The world check below judges the mapped plan with it.
//!
//! The smallest radius the frame accepts is [`MIN_RADIUS`] (250 m). The error there is
//! measured by `tests/road_frame.rs`: lane keeping at 30 m/s in the lane 6 m left of the line
//! on the inside of a 250 m arc, planned in the frame as the straight road's lane keeping:
//! the mapped plan lies on the lane centre (to 1e-6 m) at `1 − κ·d = 0.976` of the frame's
//! speed (2.4 %), and the world model integrated with the mapped inputs from the mapped start
//! stays within 0.003 m along and 0.005 m across of the mapped states over the 10 s horizon.
//!
//! Lanes become straight lanes at their offset and width at the ego's station (a lane whose
//! offset changes along the road is straightened at its value there).
//!
//! # What stays in the world
//!
//! Collisions are judged on the mapped plan in world coordinates, with rectangles, against the
//! predictions in world coordinates (the followers' as the planner capped them); the road by
//! projecting every corner of the ego's rectangle and comparing with the true edges at its
//! station ([`crate::road::Road::edges_at`], lanes that have ended no longer count). A plan
//! the planner accepted but that fails this check becomes a lane-keeping emergency stop
//! (planned in the frame, mapped back), with the world check as its reason.
//!
//! # The straight road along +x
//!
//! On the reference line along +x through the origin the frame is the identity, and
//! [`InRoadFrame`] passes the scene and the plan through untouched: bit for bit the plan of the
//! inner planner.

use crate::geometry::Rect;
use crate::planner::route::{self, RouteSettings};
use crate::planner::{
    emergency_stop, FallbackInfo, FallbackKind, FallbackReason, FallbackSettings, MotionPlanner,
    PeerSummary, Plan, PlanCheck, PlanError, PlanStatus, PlannerSettings, Scene,
};
use crate::predict::ObstaclePrediction;
use crate::road::{Frenet, Road, RouteDemand};
use crate::scene::{self, ObservedVehicle, RoadEdges};
use crate::vehicle::{self, Input, State, VehicleParams};

/// The smallest radius of the reference line the frame accepts \[m\] (see the module
/// documentation for the error there).
pub const MIN_RADIUS: f64 = 250.0;

/// The curvature may exceed `1/MIN_RADIUS` by this fraction: a spline through points sampled
/// off an arc of exactly that radius overshoots it by a little.
const RADIUS_TOLERANCE: f64 = 1e-3;

/// Half-width of the window a point is projected in around its hinted station \[m\].
const WINDOW_M: f64 = 100.0;

/// An angle in [−π, π).
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

/// The direction of a body velocity `(vx, vy)`, `atan2(vy, vx)` (0 at rest).
fn slip(vx: f64, vy: f64) -> f64 {
    if vx == 0.0 && vy == 0.0 {
        0.0
    } else {
        vy.atan2(vx)
    }
}

/// How much the straightening turns a direction `chi` relative to the tangent at a point
/// where `scale = 1 − κ·d`: a displacement `(l_t, l_n)` there is `(l_t/scale, l_n)` in the
/// frame, so `tan χ_f = scale·tan χ`; returns `χ_f − χ` (small, continuous across ±π).
fn straightened_turn(chi: f64, scale: f64) -> f64 {
    let (sn, cs) = chi.sin_cos();
    wrap((scale * sn).atan2(cs) - chi)
}

/// The inverse of [`straightened_turn`]: `χ − χ_f` for a frame direction `chi_f`.
fn unstraightened_turn(chi_f: f64, scale: f64) -> f64 {
    let (sn, cs) = chi_f.sin_cos();
    wrap(sn.atan2(scale * cs) - chi_f)
}

/// The steady-state cornering of the planner's bicycle model at speed `vx` and yaw rate `r`:
/// the `(δ, v_y)` with `v̇_y = ṙ = 0`, from the small-angle solution refined by Newton steps on
/// the model itself.
pub fn cornering(p: &VehicleParams, vx: f64, r: f64) -> (f64, f64) {
    if vx <= 0.0 || r == 0.0 {
        return (0.0, 0.0);
    }
    let l = p.wheelbase();
    let (cf, cr) = (2.0 * p.c_af, 2.0 * p.c_ar);
    // Total side force m·vx·r, split by the moment balance.
    let f_yf = p.mass * vx * r * p.l2 / l;
    let f_yr = p.mass * vx * r * p.l1 / l;
    let mut vy = p.l2 * r - vx * f_yr / cr;
    let mut delta = f_yf / cf + (vy + p.l1 * r) / vx;
    let residual = |delta: f64, vy: f64| {
        let mut x = [0.0; vehicle::NX];
        x[vehicle::DELTA] = delta;
        x[vehicle::VX] = vx;
        x[vehicle::VY] = vy;
        x[vehicle::R] = r;
        let d = vehicle::derivative(p, &x, &[0.0, 0.0]);
        [d[vehicle::VY], d[vehicle::R]]
    };
    for _ in 0..3 {
        let f0 = residual(delta, vy);
        let h = 1e-7;
        let fd = residual(delta + h, vy);
        let fv = residual(delta, vy + h);
        let j = [
            [(fd[0] - f0[0]) / h, (fv[0] - f0[0]) / h],
            [(fd[1] - f0[1]) / h, (fv[1] - f0[1]) / h],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !(det.abs() > 0.0 && det.is_finite()) {
            break;
        }
        delta -= (j[1][1] * f0[0] - j[0][1] * f0[1]) / det;
        vy -= (-j[1][0] * f0[0] + j[0][0] * f0[1]) / det;
    }
    (delta, vy)
}

/// How the road turns under a car (see [`RoadFrame::turn`]).
#[derive(Debug, Clone, Copy, Default)]
struct Turn {
    scale: f64,
    r0: f64,
    delta: f64,
    vy: f64,
    drift: f64,
}

/// The road's frame: maps between the world and the straightened road (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct RoadFrame {
    road: Road,
    identity: bool,
}

impl RoadFrame {
    /// The frame of `road`.
    ///
    /// # Errors
    /// A reference line sharper than [`MIN_RADIUS`] anywhere (`PlanError::Road` naming the
    /// station and radius).
    pub fn new(road: Road) -> Result<Self, PlanError> {
        let line = road.reference();
        let len = line.length();
        let steps = (len.ceil() as usize).clamp(1, 200_000);
        for i in 0..=steps {
            let s = len * i as f64 / steps as f64;
            let k = line.point(s).curvature;
            if k.abs() * MIN_RADIUS > 1.0 + RADIUS_TOLERANCE {
                return Err(PlanError::Road(format!(
                    "the reference line's radius at station {s:.1} m is {:.1} m; the planner accepts radii of at least {MIN_RADIUS} m",
                    1.0 / k.abs()
                )));
            }
        }
        let identity = line.is_straight() && {
            let a = line.point(0.0);
            a.x == 0.0 && a.y == 0.0 && a.heading == 0.0
        };
        Ok(Self { road, identity })
    }

    /// The road.
    pub fn road(&self) -> &Road {
        &self.road
    }

    /// Whether the frame is the identity (the reference line along +x through the origin).
    pub fn is_identity(&self) -> bool {
        self.identity
    }

    /// Road coordinates of a world point, searched near `hint` when given.
    pub fn frenet(&self, p: [f64; 2], hint: Option<f64>) -> Frenet {
        match hint {
            Some(h) if h.is_finite() => self.road.reference().to_frenet_near(p, h, WINDOW_M),
            _ => self.road.to_frenet(p),
        }
    }

    /// The lanes as straight lanes at their offsets and widths at station `s`, every lane of
    /// the road (present there or not), so lane indices are the road's.
    pub fn straight_lanes(&self, s: f64) -> scene::Road {
        scene::Road {
            lanes: self
                .road
                .lanes()
                .iter()
                .map(|l| scene::Lane {
                    center: l.center_at(s),
                    width: l.width_at(s),
                })
                .collect(),
        }
    }

    /// How the road turns under a car at `(s, d)` with world speed `vx` along its heading:
    /// `(scale, r0, δ_ss, vy_ss, drift)`, with `scale = 1 − κ·d` (the station rate
    /// per metre travelled is `1/scale`), the yaw rate of following the road
    /// `r0 = κ·vx / scale`, its steady-state steering and lateral speed ([`cornering`]), and
    /// `drift`, the longitudinal acceleration that cornering makes (`r·vy − F_yf·sin δ / m`)
    /// without any input.
    fn turn(&self, p: &VehicleParams, f: Frenet, vx: f64) -> Turn {
        let k = self.road.reference().point(f.s).curvature;
        let scale = (1.0 - k * f.d).max(crate::road::MIN_FRENET_SCALE);
        if k == 0.0 {
            return Turn {
                scale,
                ..Turn::default()
            };
        }
        let r0 = k * vx / scale;
        let (delta, vy) = cornering(p, vx, r0);
        let drift = if vx > 0.0 {
            let mut x = [0.0; vehicle::NX];
            x[vehicle::DELTA] = delta;
            x[vehicle::VX] = vx;
            x[vehicle::VY] = vy;
            x[vehicle::R] = r0;
            vehicle::derivative(p, &x, &[0.0, 0.0])[vehicle::VX]
        } else {
            0.0
        };
        Turn {
            scale,
            r0,
            delta,
            vy,
            drift,
        }
    }

    /// A CG state in the frame: `(s, d)`, the heading relative to the tangent, the speed as
    /// the station rate it makes (`vx / (1 − κ·d)`, at most `vx_max`), and the yaw rate,
    /// steering and lateral speed relative to the steady-state cornering of the road there.
    pub fn state_to_frame(&self, p: &VehicleParams, x: &State, hint: Option<f64>) -> State {
        if self.identity {
            return *x;
        }
        let f = self.frenet([x[vehicle::X], x[vehicle::Y]], hint);
        let psi = self.road.reference().point(f.s).heading;
        let vx = x[vehicle::VX];
        let t = self.turn(p, f, vx);
        let vx_f = (vx / t.scale).min(p.vx_max);
        let vy_f = x[vehicle::VY] - t.vy;
        // The frame's heading is the one that gives the frame's velocity (its lateral speed
        // relative to the cornering's) the direction of the car's velocity straightened: the
        // direction χ relative to the tangent mapped as a displacement is, with the station
        // stretched by 1/(1 − κ·d): tan χ_f = (1 − κ·d)·tan χ.
        let chi = wrap(x[vehicle::THETA] - psi) + slip(vx, x[vehicle::VY]);
        let th = wrap(chi + straightened_turn(chi, t.scale) - slip(vx_f, vy_f));
        let mut y = *x;
        y[vehicle::X] = f.s;
        y[vehicle::Y] = f.d;
        y[vehicle::THETA] = th;
        y[vehicle::DELTA] = x[vehicle::DELTA] - t.delta;
        y[vehicle::VX] = vx_f;
        y[vehicle::VY] = vy_f;
        y[vehicle::R] = (x[vehicle::R] - t.r0) * t.scale;
        y
    }

    /// The acceleration in the frame of a world acceleration `a` at world state `x`: the
    /// frame's speed `vx / (1 − κ·d)` changes with the car's speed, with the cornering's drift
    /// and with the scale itself as the car moves across the road (or the curvature under it
    /// changes).
    pub fn accel_to_frame(&self, p: &VehicleParams, x: &State, a: f64, hint: Option<f64>) -> f64 {
        if self.identity {
            return a;
        }
        let f = self.frenet([x[vehicle::X], x[vehicle::Y]], hint);
        let t = self.turn(p, f, x[vehicle::VX]);
        (a + t.drift - self.scale_rate(x, f, t.scale) * x[vehicle::VX] / t.scale) / t.scale
    }

    /// The world acceleration of a frame acceleration `a_f` at world state `x` (the inverse
    /// of [`Self::accel_to_frame`]).
    pub fn accel_to_world(&self, p: &VehicleParams, x: &State, a_f: f64, hint: Option<f64>) -> f64 {
        if self.identity {
            return a_f;
        }
        let f = self.frenet([x[vehicle::X], x[vehicle::Y]], hint);
        let t = self.turn(p, f, x[vehicle::VX]);
        a_f * t.scale - t.drift + self.scale_rate(x, f, t.scale) * x[vehicle::VX] / t.scale
    }

    /// The rate of `1 − κ·d` for a world state at `f`: `−κ'·ṡ·d − κ·ḋ`.
    fn scale_rate(&self, x: &State, f: Frenet, scale: f64) -> f64 {
        let lp = self.road.reference().point(f.s);
        let alpha = x[vehicle::THETA] - lp.heading;
        let (sn, cs) = alpha.sin_cos();
        let (vx, vy) = (x[vehicle::VX], x[vehicle::VY]);
        let s_dot = (vx * cs - vy * sn) / scale;
        let d_dot = vx * sn + vy * cs;
        -lp.dcurvature * s_dot * f.d - lp.curvature * d_dot
    }

    /// A frame state back in the world (the inverse of [`Self::state_to_frame`]), with the
    /// heading continued from `theta_offset` (a multiple of 2π, so plans stay continuous with
    /// the ego's own heading).
    pub fn state_to_world(&self, p: &VehicleParams, y: &State, theta_offset: f64) -> State {
        self.state_and_turn_to_world(p, y, theta_offset).0
    }

    fn state_and_turn_to_world(
        &self,
        p: &VehicleParams,
        y: &State,
        theta_offset: f64,
    ) -> (State, Turn) {
        if self.identity {
            return (*y, Turn::default());
        }
        let f = Frenet {
            s: y[vehicle::X],
            d: y[vehicle::Y],
        };
        let lp = self.road.reference().point(f.s);
        let w = self.road.to_world(f);
        let scale = (1.0 - lp.curvature * f.d).max(crate::road::MIN_FRENET_SCALE);
        let vx = y[vehicle::VX] * scale;
        let t = self.turn(p, f, vx);
        let vy = y[vehicle::VY] + t.vy;
        // The inverse of the heading map of `state_to_frame`.
        let chi_f = y[vehicle::THETA] + slip(y[vehicle::VX], y[vehicle::VY]);
        let chi = chi_f + unstraightened_turn(chi_f, scale);
        let mut x = *y;
        x[vehicle::X] = w[0];
        x[vehicle::Y] = w[1];
        x[vehicle::THETA] = chi - slip(vx, vy) + lp.heading + theta_offset;
        x[vehicle::DELTA] = y[vehicle::DELTA] + t.delta;
        x[vehicle::VX] = vx;
        x[vehicle::VY] = vy;
        x[vehicle::R] = y[vehicle::R] / t.scale + t.r0;
        (x, t)
    }

    /// A plan's states and inputs back in the world: `world_x0` is the ego's world state
    /// (the plan's state 0); the steering rates get the rate of the cornering steering, the
    /// accelerations the station-rate scale and the cornering's drift.
    pub fn plan_to_world(
        &self,
        p: &VehicleParams,
        world_x0: &State,
        states: &[State],
        inputs: &[Input],
        dt: f64,
    ) -> (Vec<State>, Vec<Input>) {
        if self.identity {
            return (states.to_vec(), inputs.to_vec());
        }
        let offset = match states.first() {
            Some(y0) => {
                let psi0 = self.road.reference().point(y0[vehicle::X]).heading;
                let raw = world_x0[vehicle::THETA] - y0[vehicle::THETA] - psi0;
                std::f64::consts::TAU * (raw / std::f64::consts::TAU).round()
            }
            None => 0.0,
        };
        let (mut out, turns): (Vec<State>, Vec<Turn>) = states
            .iter()
            .map(|y| self.state_and_turn_to_world(p, y, offset))
            .unzip();
        let mut ins: Vec<Input> = inputs.to_vec();
        for (k, u) in ins.iter_mut().enumerate() {
            if let (Some(a), Some(b)) = (turns.get(k), turns.get(k + 1)) {
                u[vehicle::GAMMA] += (b.delta - a.delta) / dt;
                // vx = (1 − κ·d)·vx_f: the change of the scale over the interval is part of
                // the world speed's change (a lane change in a bend, a curvature that changes).
                let scale_change = states[k + 1][vehicle::VX] * (b.scale - a.scale) / dt;
                u[vehicle::ACCEL] = u[vehicle::ACCEL] * a.scale - a.drift + scale_change;
            }
        }
        if let Some(first) = out.first_mut() {
            *first = *world_x0;
        }
        (out, ins)
    }

    /// A world prediction in the frame (poses projected along the road, headings relative to
    /// the tangent, covariances rotated into the tangent's axes).
    pub fn prediction_to_frame(&self, o: &ObstaclePrediction) -> ObstaclePrediction {
        if self.identity {
            return o.clone();
        }
        let mut hint = None;
        let mut out = o.clone();
        for (q, c) in out.poses.iter_mut().zip(out.cov.iter_mut()) {
            let f = self.frenet([q[0], q[1]], hint);
            hint = Some(f.s);
            let psi = self.road.reference().point(f.s).heading;
            let (sn, cs) = psi.sin_cos();
            *q = [f.s, f.d, wrap(q[2] - psi)];
            let [a, b, d] = *c;
            // t = (cs, sn), n = (−sn, cs): Σ' = Rᵀ Σ R.
            let tt = cs * cs * a + 2.0 * cs * sn * b + sn * sn * d;
            let tn = -cs * sn * a + (cs * cs - sn * sn) * b + cs * sn * d;
            let nn = sn * sn * a - 2.0 * cs * sn * b + cs * cs * d;
            *c = [tt, tn, nn];
        }
        out
    }

    /// A frame prediction back in the world (the inverse of [`Self::prediction_to_frame`]).
    pub fn prediction_to_world(&self, o: &ObstaclePrediction) -> ObstaclePrediction {
        if self.identity {
            return o.clone();
        }
        let mut out = o.clone();
        for (q, c) in out.poses.iter_mut().zip(out.cov.iter_mut()) {
            let f = Frenet { s: q[0], d: q[1] };
            let w = self.road.to_world(f);
            let psi = self.road.reference().point(f.s).heading;
            let (sn, cs) = psi.sin_cos();
            *q = [w[0], w[1], q[2] + psi];
            let [a, b, d] = *c;
            // Σ = R Σ' Rᵀ.
            let xx = cs * cs * a - 2.0 * cs * sn * b + sn * sn * d;
            let xy = cs * sn * a + (cs * cs - sn * sn) * b - cs * sn * d;
            let yy = sn * sn * a + 2.0 * cs * sn * b + cs * cs * d;
            *c = [xx, xy, yy];
        }
        out
    }

    /// A perceived vehicle in the frame.
    pub fn observed_to_frame(&self, v: &ObservedVehicle) -> ObservedVehicle {
        if self.identity {
            return *v;
        }
        let f = self.road.to_frenet([v.x, v.y]);
        let psi = self.road.reference().point(f.s).heading;
        ObservedVehicle {
            x: f.s,
            y: f.d,
            heading: wrap(v.heading - psi),
            ..*v
        }
    }

    /// The smallest distance of a corner of the ego's rectangle inside the road's true edges
    /// over steps 1..=n (negative: off the road; −∞ where no lane exists).
    pub fn road_margin(&self, p: &VehicleParams, world_states: &[State]) -> f64 {
        self.road_margin_exiting(p, world_states, None)
    }

    /// [`Self::road_margin`], with lane `exit` (a route's exit lane, which leaves the road
    /// with the ego) going on beyond its end at its offsets there.
    pub fn road_margin_exiting(
        &self,
        p: &VehicleParams,
        world_states: &[State],
        exit: Option<usize>,
    ) -> f64 {
        let exit_lane = exit.and_then(|k| self.road.lanes().get(k));
        let mut m = f64::INFINITY;
        let mut hint = None;
        for x in world_states.iter().skip(1) {
            let rect = Rect::ego(p, x);
            let centre = self.frenet([rect.cx, rect.cy], hint);
            hint = Some(centre.s);
            for c in rect.corners() {
                let f = self.frenet(c, hint);
                let mut edges = self.road.edges_at(f.s);
                if let Some(lane) = exit_lane.filter(|l| f.s > l.end) {
                    let (r, l) = lane.edges_at(lane.end);
                    edges = Some(edges.map_or((r, l), |(a, b)| (a.min(r), b.max(l))));
                }
                m = m.min(match edges {
                    Some((r, l)) => (f.d - r).min(l - f.d),
                    None => f64::NEG_INFINITY,
                });
            }
        }
        m
    }

    /// The independent check of a world plan: rectangles against the world predictions, the
    /// road by its true edges, and the limits on the world states.
    pub fn check_world(
        &self,
        p: &VehicleParams,
        states: &[State],
        inputs: &[Input],
        predictions: &[ObstaclePrediction],
        near_steps: usize,
    ) -> PlanCheck {
        self.check_world_exiting(p, states, inputs, predictions, near_steps, None)
    }

    /// [`Self::check_world`] with a route's exit lane going on beyond its end
    /// ([`Self::road_margin_exiting`]).
    pub fn check_world_exiting(
        &self,
        p: &VehicleParams,
        states: &[State],
        inputs: &[Input],
        predictions: &[ObstaclePrediction],
        near_steps: usize,
        exit: Option<usize>,
    ) -> PlanCheck {
        let open = RoadEdges {
            y_min: f64::NEG_INFINITY,
            y_max: f64::INFINITY,
        };
        let mut c = super::check_plan(p, states, inputs, predictions, open, near_steps);
        if c.finite {
            c.road_margin = self.road_margin_exiting(p, states, exit);
        }
        c
    }
}

/// Any [`MotionPlanner`] on a general road (module documentation): the scene is mapped into
/// the road's frame, the inner planner plans there, and the plan comes back in world
/// coordinates, checked in the world.
///
/// The scene given to [`MotionPlanner::plan`] is in world coordinates; its `road` is not used
/// (the frame's road is the road).
#[derive(Debug)]
pub struct InRoadFrame<P> {
    inner: P,
    frame: RoadFrame,
    params: VehicleParams,
    fallback: FallbackSettings,
    n: usize,
    dt: f64,
    near: usize,
    /// The ego's station at the previous cycle (the projection's hint).
    last_s: Option<f64>,
    /// The route demand, if any.
    route: Option<RouteDemand>,
    /// When the route and lane ends are acted on.
    route_settings: RouteSettings,
    /// Whether any lane begins or ends, or a route demand is set (else the scene's
    /// `route_lane` is passed on unchanged and no lane walls are added).
    lane_logic: bool,
}

impl<P: MotionPlanner> InRoadFrame<P> {
    /// `inner` planning on `road`; `params` and `settings` are the vehicle and settings the
    /// world check and its emergency stop use (the horizon, the near horizon and the
    /// fallback's deceleration).
    ///
    /// # Errors
    /// The road's radius below [`MIN_RADIUS`].
    pub fn new(
        inner: P,
        road: Road,
        params: VehicleParams,
        settings: &PlannerSettings,
    ) -> Result<Self, PlanError> {
        let dt = settings.formulation.dt;
        Ok(Self {
            inner,
            frame: RoadFrame::new(road)?,
            params,
            fallback: settings.fallback,
            n: settings.formulation.n,
            dt,
            near: ((settings.near_horizon_s / dt).round() as usize).max(1),
            last_s: None,
            route: None,
            route_settings: RouteSettings::default(),
            lane_logic: false,
        }
        .with_lane_logic())
    }

    /// The same, with the route demand "lane k by station s" ([`super::route`]).
    ///
    /// # Errors
    /// The lane or station is not on the road.
    pub fn with_route(mut self, route: Option<RouteDemand>) -> Result<Self, PlanError> {
        if let Some(r) = &route {
            self.frame
                .road
                .check_route(r)
                .map_err(|e| PlanError::Road(e.to_string()))?;
        }
        self.route = route;
        Ok(self.with_lane_logic())
    }

    fn with_lane_logic(mut self) -> Self {
        self.lane_logic = self.route.is_some()
            || self
                .frame
                .road
                .lanes()
                .iter()
                .any(|l| l.start.is_finite() || l.end.is_finite());
        self
    }

    /// The frame.
    pub fn frame(&self) -> &RoadFrame {
        &self.frame
    }

    /// The inner planner.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The inner planner, mutably.
    pub fn inner_mut(&mut self) -> &mut P {
        &mut self.inner
    }

    /// The world plan from the frame's plan (and its check, and the emergency stop when the
    /// world check fails a plan the planner accepted).
    fn to_world(
        &self,
        sc: &Scene<'_>,
        frame_x0: &State,
        frame_a_prev: f64,
        mut plan: Plan,
    ) -> Plan {
        let p = self.params;
        let (states, inputs) =
            self.frame
                .plan_to_world(&p, &sc.ego, &plan.states, &plan.inputs, plan.dt);
        let predictions: Vec<ObstaclePrediction> = plan
            .predictions
            .iter()
            .map(|o| self.frame.prediction_to_world(o))
            .collect();
        let exit = self.route.map(|r| r.lane);
        let check =
            self.frame
                .check_world_exiting(&p, &states, &inputs, &predictions, self.near, exit);
        plan.states = states;
        plan.inputs = inputs;
        plan.predictions = predictions;
        plan.check = check;
        if let vehicle::AccelProfile::Ramp { start } = plan.accel {
            // The ramp starts from the world acceleration the frame's start stands for.
            plan.accel = vehicle::AccelProfile::Ramp {
                start: self.frame.accel_to_world(&p, &sc.ego, start, self.last_s),
            };
        }
        if plan.status != PlanStatus::Fallback && !check.collision_free() {
            let lane_d = self
                .frame
                .road
                .lanes()
                .get(plan.target_lane)
                .map_or(frame_x0[vehicle::Y], |l| l.center_at(frame_x0[vehicle::X]));
            let (fs, fu) = emergency_stop(
                &p,
                frame_x0,
                frame_a_prev,
                lane_d,
                self.n,
                self.dt,
                &self.fallback,
            );
            let (ws, wu) = self.frame.plan_to_world(&p, &sc.ego, &fs, &fu, self.dt);
            plan.check =
                self.frame
                    .check_world_exiting(&p, &ws, &wu, &plan.predictions, self.near, exit);
            plan.states = ws;
            plan.inputs = wu;
            plan.status = PlanStatus::Fallback;
            plan.fallback = Some(FallbackInfo {
                kind: FallbackKind::EmergencyStop,
                reason: FallbackReason::Unsafe(check),
            });
        }
        plan
    }
}

impl<P: MotionPlanner> MotionPlanner for InRoadFrame<P> {
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        let p = self.params;
        if self
            .last_s
            .is_some_and(|_| !sc.ego.iter().all(|v| v.is_finite()))
        {
            self.last_s = None;
        }
        let x0 = self.frame.state_to_frame(&p, &sc.ego, self.last_s);
        let s0 = x0[vehicle::X];
        self.last_s = s0.is_finite().then_some(s0);
        let lanes = self.frame.straight_lanes(s0);
        if self.frame.identity && !self.lane_logic {
            return self.inner.plan(&Scene {
                road: &lanes,
                ..*sc
            });
        }
        // Routes and lane ends (`super::route`): the lane demanded now, the room left for the
        // next change towards the route's lane, the ends as walls.
        let (route_lane, cycle, walls) = if self.lane_logic {
            let front = s0 + crate::geometry::ego_centre_offset(&p) + 0.5 * p.length;
            let road = &self.frame.road;
            let set = &self.route_settings;
            let d = x0[vehicle::Y];
            let lane = route::route_lane(
                road,
                front,
                d,
                x0[vehicle::VX],
                self.route,
                sc.route_lane,
                set,
            );
            let cycle = route::route_cycle(road, front, d, self.route, lane, set);
            let walls = route::lane_walls(road, s0, self.route, self.n, set);
            (lane, cycle, walls)
        } else {
            (sc.route_lane, None, Vec::new())
        };
        if self.frame.identity {
            let obstacles: Vec<ObstaclePrediction> =
                sc.obstacles.iter().cloned().chain(walls).collect();
            let plan = self.inner.plan_on_route(
                &Scene {
                    road: &lanes,
                    obstacles: &obstacles,
                    route_lane,
                    ..*sc
                },
                cycle,
            )?;
            // The check against the true edges (lanes that have ended no longer count).
            return Ok(self.to_world(sc, &x0, sc.a_prev, plan));
        }
        let obstacles: Vec<ObstaclePrediction> = sc
            .obstacles
            .iter()
            .map(|o| self.frame.prediction_to_frame(o))
            .chain(walls)
            .collect();
        let a_prev = self.frame.accel_to_frame(&p, &sc.ego, sc.a_prev, Some(s0));
        let plan = self.inner.plan_on_route(
            &Scene {
                road: &lanes,
                ego: x0,
                a_prev,
                obstacles: &obstacles,
                route_lane,
                ..*sc
            },
            cycle,
        )?;
        Ok(self.to_world(sc, &x0, a_prev, plan))
    }

    fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        if self.frame.identity {
            return self.inner.observe(t, vehicles);
        }
        let v: Vec<ObservedVehicle> = vehicles
            .iter()
            .map(|v| self.frame.observed_to_frame(v))
            .collect();
        self.inner.observe(t, &v);
    }

    fn peer_summary(&self) -> Option<PeerSummary> {
        self.inner.peer_summary()
    }
}

impl<T: MotionPlanner + ?Sized> MotionPlanner for &mut T {
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        (**self).plan(sc)
    }

    fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<route::RouteCycle>,
    ) -> Result<Plan, PlanError> {
        (**self).plan_on_route(sc, route)
    }

    fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        (**self).observe(t, vehicles)
    }

    fn peer_summary(&self) -> Option<PeerSummary> {
        (**self).peer_summary()
    }
}

impl<T: MotionPlanner + ?Sized> MotionPlanner for Box<T> {
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        (**self).plan(sc)
    }

    fn plan_on_route(
        &mut self,
        sc: &Scene<'_>,
        route: Option<route::RouteCycle>,
    ) -> Result<Plan, PlanError> {
        (**self).plan_on_route(sc, route)
    }

    fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        (**self).observe(t, vehicles)
    }

    fn peer_summary(&self) -> Option<PeerSummary> {
        (**self).peer_summary()
    }
}
