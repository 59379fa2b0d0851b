//! A planner in another process, driven through the planning service's line protocol
//! (SPEC §10, §12): iaplan is the *client*. [`ExternalPlanner::start`] starts the command
//! once (through `sh -c`, so it may carry arguments), and every cycle writes one request line
//! on its stdin and waits at most [`ExternalSettings::timeout`] for one response line on its
//! stdout.
//!
//! The returned trajectory (rectangle centres, heading, speed, acceleration and steering at
//! times relative to the request) is resampled onto a uniform grid of
//! [`ExternalSettings::sample_dt`] (acceleration held from each point, as SPEC §10 says; a
//! response with `"accel_continuous": true` is resampled at [`ExternalSettings::continuous_dt`]
//! with the acceleration interpolated between points) and turned into the CG states and held
//! inputs that the tracker follows, exactly as it follows our own plans. A response that is late, not JSON,
//! an `{"error": …}`, a `fallback` without a trajectory, or a trajectory that is unusable
//! (fewer than two points, times not starting at 0 or not increasing, non-finite values,
//! shorter than [`ExternalSettings::min_horizon_s`]) is a *planner failure*: the cycle returns
//! the last good trajectory while it still covers [`ExternalSettings::keep_last_s`] ahead,
//! else the lane-keeping emergency stop, both with status `fallback` and a solver report
//! whose status says which (`max_time` for late, `failed` for the rest). A process that has
//! exited fails every later cycle the same way. Nothing of this ends the run.
//!
//! A late response is not lost: the next cycle skips the answers still owed to earlier
//! requests before it reads its own.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::{json, Value};

use crate::geometry::ego_centre_offset;
use crate::planner::{
    emergency_stop, FallbackInfo, FallbackKind, FallbackReason, FallbackSettings, Plan, PlanCheck,
    PlanError, PlanStatus, Scene, Timings,
};
use crate::planner::{MotionPlanner, PeerSummary};
use crate::scene::ObservedVehicle;
use crate::vehicle::{self, Input, State, VehicleParams};
use iaplan_optim::{SolveReport, SolveStatus};

/// How the client talks to the external planner.
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalSettings {
    /// The command line (run with `sh -c`).
    pub command: String,
    /// Longest wait for a response. Default 5 s: the planning period is 0.1 s, but a batch on a
    /// loaded machine is not a real-time test, and a peer must not fail because other runs
    /// share its core; the round trip and the peer's own time are reported instead.
    pub timeout: Duration,
    /// Spacing of the grid the trajectory is resampled to \[s\]. Default 0.1.
    pub sample_dt: f64,
    /// Spacing used instead when the response says its acceleration is continuous
    /// (`"accel_continuous": true`): the acceleration is then interpolated linearly between
    /// the points, so the tracker drives what was planned \[s\]. Default 0.01 (the control
    /// step).
    pub continuous_dt: f64,
    /// A usable trajectory spans at least this long \[s\]. Default 1.
    pub min_horizon_s: f64,
    /// After a failure the last good trajectory is kept while it still reaches this far
    /// beyond now \[s\]; then the emergency stop. Default 1.
    pub keep_last_s: f64,
    /// The emergency stop.
    pub fallback: FallbackSettings,
}

impl ExternalSettings {
    /// Defaults for `command`.
    pub fn new(command: impl Into<String>) -> Self {
        Self {
            command: command.into(),
            timeout: Duration::from_secs(5),
            sample_dt: 0.1,
            continuous_dt: 0.01,
            min_horizon_s: 1.0,
            keep_last_s: 1.0,
            fallback: FallbackSettings::default(),
        }
    }
}

/// Why a cycle's response was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FailureKind {
    /// No response within the timeout.
    Late,
    /// Not JSON, or not a response's shape, or an unusable trajectory.
    Malformed,
    /// An `{"error": …}` response, or a fallback without a trajectory.
    Error,
    /// The process has exited (or its pipes closed).
    Exited,
}

impl FailureKind {
    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Late => "late",
            Self::Malformed => "malformed",
            Self::Error => "error",
            Self::Exited => "exited",
        }
    }
}

/// What the client measured over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExternalStats {
    /// Requests written.
    pub requests: usize,
    /// Failures by kind, with the time and message of each.
    pub failures: Vec<(f64, FailureKind, String)>,
    /// Round trip of every answered request \[ms\] (write to parsed response).
    pub round_trip_ms: Vec<f64>,
    /// The peer's own `core_ms` of every response that reported one \[ms\].
    pub core_ms: Vec<f64>,
    /// The peer's `solve_ms` of every response that reported one \[ms\].
    pub solve_ms: Vec<f64>,
    /// The peer's `peer` object from its last response, if any (package, version, settings).
    pub peer: Option<Value>,
}

impl ExternalStats {
    /// Failures of one kind.
    pub fn count(&self, kind: FailureKind) -> usize {
        self.failures.iter().filter(|f| f.1 == kind).count()
    }
}

#[derive(Debug, Deserialize)]
struct PointMsg {
    t: f64,
    x: f64,
    y: f64,
    heading: f64,
    speed: f64,
    #[serde(default)]
    accel: f64,
    #[serde(default)]
    steer: f64,
}

#[derive(Debug, Deserialize)]
struct ResponseMsg {
    status: String,
    #[serde(default)]
    target_lane: Option<usize>,
    #[serde(default)]
    trajectory: Vec<PointMsg>,
    #[serde(default)]
    solve_ms: Option<f64>,
    #[serde(default)]
    core_ms: Option<f64>,
    #[serde(default)]
    peer: Option<Value>,
    #[serde(default)]
    accel_continuous: bool,
}

/// The client of one external planner process (one per run).
pub struct ExternalPlanner {
    settings: ExternalSettings,
    params: VehicleParams,
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    /// Responses still owed to earlier (late) requests.
    owed: usize,
    exited: bool,
    observed: Option<(f64, Vec<ObservedVehicle>)>,
    last_good: Option<Plan>,
    last_t: Option<f64>,
    stats: ExternalStats,
}

impl std::fmt::Debug for ExternalPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExternalPlanner")
            .field("command", &self.settings.command)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl ExternalPlanner {
    /// Starts `settings.command`. Fails only when the command cannot be spawned or a setting
    /// is out of range.
    pub fn start(params: VehicleParams, settings: ExternalSettings) -> Result<Self, PlanError> {
        let bad = |field: &str, value: f64, requirement: &str| PlanError::Invalid {
            field: field.into(),
            value,
            requirement: requirement.into(),
        };
        if settings.command.trim().is_empty() {
            return Err(PlanError::Road(
                "external planner: the command is empty (external:CMD)".into(),
            ));
        }
        if !(settings.sample_dt.is_finite() && settings.sample_dt > 0.0) {
            return Err(bad(
                "external.sample_dt",
                settings.sample_dt,
                "must be positive",
            ));
        }
        if !(settings.continuous_dt.is_finite() && settings.continuous_dt > 0.0) {
            return Err(bad(
                "external.continuous_dt",
                settings.continuous_dt,
                "must be positive",
            ));
        }
        if !(settings.min_horizon_s.is_finite() && settings.min_horizon_s >= settings.sample_dt) {
            return Err(bad(
                "external.min_horizon_s",
                settings.min_horizon_s,
                "must be at least sample_dt",
            ));
        }
        if !(settings.keep_last_s.is_finite() && settings.keep_last_s >= 0.0) {
            return Err(bad(
                "external.keep_last_s",
                settings.keep_last_s,
                "must be >= 0",
            ));
        }
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(&settings.command)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| {
                PlanError::Road(format!(
                    "external planner: cannot start `{}`: {e}",
                    settings.command
                ))
            })?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().expect("piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            loop {
                let mut line = String::new();
                match r.read_line(&mut line) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        if tx.send(line).is_err() {
                            break;
                        }
                    }
                }
            }
        });
        Ok(Self {
            settings,
            params,
            child: Some(child),
            stdin,
            lines: rx,
            owed: 0,
            exited: false,
            observed: None,
            last_good: None,
            last_t: None,
            stats: ExternalStats::default(),
        })
    }

    /// The vehicles perceived at `t`, sent with the next request of the same `t` (without
    /// them, the request's vehicles are the predictions' first poses, with the speed of
    /// their first predicted step).
    pub fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        self.observed = Some((t, vehicles.to_vec()));
    }

    /// What was measured so far.
    pub fn stats(&self) -> &ExternalStats {
        &self.stats
    }

    /// The §10 request for `sc`.
    pub fn request(&self, sc: &Scene<'_>, reset: bool) -> Value {
        let p = &self.params;
        let off = ego_centre_offset(p);
        let x = &sc.ego;
        let (sn, cs) = x[vehicle::THETA].sin_cos();
        let vehicles: Vec<Value> = match &self.observed {
            Some((t, v)) if (*t - sc.t).abs() < 1e-9 => v
                .iter()
                .map(|v| {
                    json!({"id": v.id, "x": v.x, "y": v.y, "heading": v.heading,
                           "speed": v.speed, "length": v.length, "width": v.width})
                })
                .collect(),
            _ => sc
                .obstacles
                .iter()
                .filter_map(|o| {
                    let &[x0, y0, h0] = o.poses.first()?;
                    let dt = sc_dt(sc);
                    let speed = match o.poses.get(1) {
                        Some(&[x1, y1, _]) if dt > 0.0 => (x1 - x0).hypot(y1 - y0) / dt,
                        _ => 0.0,
                    };
                    Some(json!({"id": o.id, "x": x0, "y": y0, "heading": h0,
                                "speed": speed, "length": o.length, "width": o.width}))
                })
                .collect(),
        };
        json!({
            "t": sc.t,
            "reset": reset,
            "road": {"lanes": sc.road.lanes.iter()
                .map(|l| json!({"center": l.center, "width": l.width})).collect::<Vec<_>>()},
            "ego": {
                "x": x[vehicle::X] + off * cs, "y": x[vehicle::Y] + off * sn,
                "heading": x[vehicle::THETA], "vx": x[vehicle::VX], "vy": x[vehicle::VY],
                "yaw_rate": x[vehicle::R], "steer": x[vehicle::DELTA], "accel": sc.a_prev,
                "length": p.length, "width": p.width,
            },
            "vehicles": vehicles,
            "desired_speed": sc.desired_speed,
            "target_lane": sc.route_lane,
        })
    }

    /// One cycle: request, response (or failure), plan.
    pub fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        let start = Instant::now();
        let reset = self.last_t.is_none_or(|t| sc.t <= t);
        if reset {
            self.last_good = None;
        }
        self.last_t = Some(sc.t);
        let line = self.request(sc, reset).to_string();
        self.stats.requests += 1;
        let outcome = self.exchange(&line);
        let rt = start.elapsed().as_secs_f64() * 1e3;
        let result = outcome.and_then(|r| {
            self.stats.round_trip_ms.push(rt);
            if let Some(c) = r.core_ms.filter(|c| c.is_finite()) {
                self.stats.core_ms.push(c);
            }
            if let Some(c) = r.solve_ms.filter(|c| c.is_finite()) {
                self.stats.solve_ms.push(c);
            }
            if r.peer.is_some() {
                self.stats.peer = r.peer.clone();
            }
            self.to_plan(sc, &r)
        });
        let mut plan = match result {
            Ok(plan) => {
                self.last_good = Some(plan.clone());
                plan
            }
            Err((kind, why)) => {
                self.stats.failures.push((sc.t, kind, why));
                self.failure_plan(sc, kind)
            }
        };
        plan.timings.total_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(plan)
    }

    fn exchange(&mut self, line: &str) -> Result<ResponseMsg, (FailureKind, String)> {
        if self.exited {
            return Err((FailureKind::Exited, "the process has exited".into()));
        }
        let written = self.stdin.as_mut().is_some_and(|w| {
            w.write_all(line.as_bytes()).is_ok() && w.write_all(b"\n").is_ok() && w.flush().is_ok()
        });
        if !written {
            self.exited = true;
            return Err((FailureKind::Exited, "cannot write the request".into()));
        }
        let deadline = Instant::now() + self.settings.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(answer) => {
                    if self.owed > 0 {
                        self.owed -= 1;
                        continue;
                    }
                    return parse_response(&answer);
                }
                Err(RecvTimeoutError::Timeout) => {
                    self.owed += 1;
                    return Err((
                        FailureKind::Late,
                        format!("no response within {:?}", self.settings.timeout),
                    ));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    self.exited = true;
                    return Err((FailureKind::Exited, "the process closed its output".into()));
                }
            }
        }
    }

    /// The response's trajectory as a plan at `sample_dt`.
    fn to_plan(&self, sc: &Scene<'_>, r: &ResponseMsg) -> Result<Plan, (FailureKind, String)> {
        let malformed = |m: String| (FailureKind::Malformed, m);
        let pts = &r.trajectory;
        if !matches!(r.status.as_str(), "optimal" | "approximate" | "fallback") {
            return Err(malformed(format!("unknown status {:?}", r.status)));
        }
        if pts.is_empty() && r.status == "fallback" {
            return Err((FailureKind::Error, "fallback without a trajectory".into()));
        }
        if pts.len() < 2 {
            return Err(malformed(format!("{} trajectory points", pts.len())));
        }
        for (k, q) in pts.iter().enumerate() {
            let vals = [q.t, q.x, q.y, q.heading, q.speed, q.accel, q.steer];
            if vals.iter().any(|v| !v.is_finite()) {
                return Err(malformed(format!("trajectory[{k}] is not finite")));
            }
            if k > 0 && q.t <= pts[k - 1].t {
                return Err(malformed(format!(
                    "trajectory[{k}].t = {} does not increase",
                    q.t
                )));
            }
        }
        if pts[0].t.abs() > 1e-6 {
            return Err(malformed(format!(
                "trajectory[0].t = {}: must be 0",
                pts[0].t
            )));
        }
        let span = pts[pts.len() - 1].t;
        if span < self.settings.min_horizon_s - 1e-9 {
            return Err(malformed(format!(
                "trajectory spans {span} s, less than {} s",
                self.settings.min_horizon_s
            )));
        }
        let n_lanes = sc.road.lanes.len();
        if let Some(l) = r.target_lane.filter(|&l| l >= n_lanes) {
            return Err(malformed(format!(
                "target_lane = {l}: the road has {n_lanes} lanes"
            )));
        }
        let dt = if r.accel_continuous {
            self.settings.continuous_dt
        } else {
            self.settings.sample_dt
        };
        let (states, inputs) = resample(&self.params, pts, dt, r.accel_continuous);
        let target_lane = r
            .target_lane
            .unwrap_or_else(|| sc.road.nearest_lane(states[states.len() - 1][vehicle::Y]));
        let status = match r.status.as_str() {
            "optimal" => PlanStatus::Optimal,
            "approximate" => PlanStatus::Approximate,
            _ => PlanStatus::Fallback,
        };
        Ok(Plan {
            t: sc.t,
            dt,
            states,
            inputs,
            accel: vehicle::AccelProfile::Held,
            target_lane,
            v_pre: Vec::new(),
            lanes: Vec::new(),
            status,
            fallback: (status == PlanStatus::Fallback).then(|| FallbackInfo {
                kind: FallbackKind::PreviousPlan,
                reason: FallbackReason::External("its own fallback".into()),
            }),
            solver: None,
            check: unchecked(),
            predictions: Vec::new(),
            timings: Timings::default(),
            deadline: None,
        })
    }

    /// The last good plan while it reaches far enough, else the emergency stop.
    fn failure_plan(&self, sc: &Scene<'_>, kind: FailureKind) -> Plan {
        let status = if kind == FailureKind::Late {
            SolveStatus::MaxTime
        } else {
            SolveStatus::Failed
        };
        let report = SolveReport {
            status,
            iterations: 0,
            qp_iterations: 0,
            objective: f64::NAN,
            max_violation: f64::NAN,
            max_soft_violation: f64::NAN,
            solve_time_s: 0.0,
            timings: Default::default(),
            full_step: false,
        };
        if let Some(last) = &self.last_good {
            let end = last.t + last.dt * last.inputs.len() as f64;
            if sc.t - last.t >= 0.0 && end - sc.t >= self.settings.keep_last_s {
                let mut plan = last.clone();
                plan.status = PlanStatus::Fallback;
                plan.fallback = Some(FallbackInfo {
                    kind: FallbackKind::PreviousPlan,
                    reason: FallbackReason::Solver(status),
                });
                plan.solver = Some(report);
                return plan;
            }
        }
        let lane = sc.road.nearest_lane(sc.ego[vehicle::Y]);
        let dt = self.settings.sample_dt;
        let n = ((5.0 / dt).round() as usize).max(1);
        let (states, inputs) = emergency_stop(
            &self.params,
            &sc.ego,
            sc.a_prev,
            sc.road.lanes[lane].center,
            n,
            dt,
            &self.settings.fallback,
        );
        Plan {
            t: sc.t,
            dt,
            states,
            inputs,
            accel: vehicle::AccelProfile::Held,
            target_lane: lane,
            v_pre: Vec::new(),
            lanes: Vec::new(),
            status: PlanStatus::Fallback,
            fallback: Some(FallbackInfo {
                kind: FallbackKind::EmergencyStop,
                reason: FallbackReason::Solver(status),
            }),
            solver: Some(report),
            check: unchecked(),
            predictions: Vec::new(),
            timings: Timings::default(),
            deadline: None,
        }
    }
}

impl MotionPlanner for ExternalPlanner {
    fn plan(&mut self, sc: &Scene<'_>) -> Result<Plan, PlanError> {
        ExternalPlanner::plan(self, sc)
    }

    fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        ExternalPlanner::observe(self, t, vehicles);
    }

    fn peer_summary(&self) -> Option<PeerSummary> {
        let s = &self.stats;
        Some(PeerSummary {
            peer: s.peer.clone(),
            core_ms: s.core_ms.clone(),
            round_trip_ms: s.round_trip_ms.clone(),
            failures: s.failures.len(),
        })
    }
}

impl Drop for ExternalPlanner {
    fn drop(&mut self) {
        // Closing stdin ends a well-behaved service; one that does not stop is killed.
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let until = Instant::now() + Duration::from_millis(500);
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < until => {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                    _ => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
    }
}

/// Step of the scene's predictions: the predictions carry `n + 1` poses; the scene does not
/// say its Δt, so the planner's default grid (0.5 s) is assumed.
fn sc_dt(_sc: &Scene<'_>) -> f64 {
    0.5
}

fn unchecked() -> PlanCheck {
    PlanCheck {
        finite: true,
        min_gap: f64::INFINITY,
        road_margin: f64::INFINITY,
        slip_ratio: 0.0,
        rollover_ratio: 0.0,
        near_limit_ratio: 0.0,
    }
}

fn parse_response(line: &str) -> Result<ResponseMsg, (FailureKind, String)> {
    let v: Value = serde_json::from_str(line.trim())
        .map_err(|e| (FailureKind::Malformed, format!("not JSON: {e}")))?;
    if let Some(e) = v.get("error") {
        return Err((FailureKind::Error, format!("error response: {e}")));
    }
    serde_json::from_value(v).map_err(|e| (FailureKind::Malformed, format!("not a response: {e}")))
}

/// `a` wrapped to (−π, π].
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).ceil() + t
}

/// CG states and held inputs on a uniform grid of `dt` from the points (rectangle centres):
/// position, heading, speed and steering interpolated linearly, the acceleration held from
/// the point at or before each grid time (or, when `continuous`, interpolated linearly too);
/// yaw rate from the steering (kinematic), no lateral speed.
fn resample(
    p: &VehicleParams,
    pts: &[PointMsg],
    dt: f64,
    continuous: bool,
) -> (Vec<State>, Vec<Input>) {
    let span = pts[pts.len() - 1].t;
    let m = ((span / dt) + 1e-9).floor() as usize;
    let off = ego_centre_offset(p);
    let l = p.wheelbase();
    let mut states = Vec::with_capacity(m + 1);
    let mut accels = Vec::with_capacity(m + 1);
    let mut j = 0;
    for k in 0..=m {
        let t = k as f64 * dt;
        while j + 2 < pts.len() && pts[j + 1].t <= t {
            j += 1;
        }
        let (a, b) = (&pts[j], &pts[(j + 1).min(pts.len() - 1)]);
        let w = if b.t > a.t {
            ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let lerp = |u: f64, v: f64| u + w * (v - u);
        let dh = wrap(b.heading - a.heading);
        let heading = a.heading + w * dh;
        let (sn, cs) = heading.sin_cos();
        let delta = lerp(a.steer, b.steer);
        let v = lerp(a.speed, b.speed);
        let mut x = [0.0; vehicle::NX];
        x[vehicle::X] = lerp(a.x, b.x) - off * cs;
        x[vehicle::Y] = lerp(a.y, b.y) - off * sn;
        x[vehicle::THETA] = heading;
        x[vehicle::DELTA] = delta;
        x[vehicle::VX] = v;
        x[vehicle::R] = v * delta.tan() / l;
        states.push(x);
        accels.push(if continuous {
            lerp(a.accel, b.accel)
        } else if w >= 1.0 {
            b.accel
        } else {
            a.accel
        });
    }
    let inputs = (0..m)
        .map(|k| {
            [
                (states[k + 1][vehicle::DELTA] - states[k][vehicle::DELTA]) / dt,
                accels[k],
            ]
        })
        .collect();
    (states, inputs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, x: f64, speed: f64, accel: f64) -> PointMsg {
        PointMsg {
            t,
            x,
            y: 2.0,
            heading: 0.0,
            speed,
            accel,
            steer: 0.0,
        }
    }

    #[test]
    fn resampling_keeps_positions_and_holds_the_acceleration() {
        let p = VehicleParams::default();
        // 0.5 s points of a car accelerating at 1 m/s² from 20 m/s.
        let pts: Vec<PointMsg> = (0..=4)
            .map(|k| {
                let t = 0.5 * k as f64;
                pt(t, 20.0 * t + 0.5 * t * t, 20.0 + t, 1.0)
            })
            .collect();
        let (xs, us) = resample(&p, &pts, 0.1, false);
        assert_eq!(xs.len(), 21);
        assert_eq!(us.len(), 20);
        let off = ego_centre_offset(&p);
        // t = 1.0 s is a given point: exact.
        assert!((xs[10][vehicle::X] + off - 20.5).abs() < 1e-12);
        // t = 0.3 s lies between points: linear interpolation of x.
        let lin = 0.6 * (10.0 + 0.125);
        assert!((xs[3][vehicle::X] + off - lin).abs() < 1e-12);
        assert!((xs[3][vehicle::VX] - 20.3).abs() < 1e-12);
        assert!(us.iter().all(|u| u[vehicle::ACCEL] == 1.0));
        // A continuous acceleration ramp is interpolated, not held.
        let ramp: Vec<PointMsg> = (0..=2)
            .map(|k| pt(0.5 * k as f64, 10.0 * k as f64, 20.0, k as f64))
            .collect();
        let (_, us) = resample(&p, &ramp, 0.01, true);
        assert_eq!(us.len(), 100);
        assert!((us[25][vehicle::ACCEL] - 0.5).abs() < 1e-12);
        assert!((us[75][vehicle::ACCEL] - 1.5).abs() < 1e-12);
    }

    #[test]
    fn responses_that_cannot_be_used_are_named() {
        assert_eq!(
            parse_response("garbage").unwrap_err().0,
            FailureKind::Malformed
        );
        assert_eq!(
            parse_response(r#"{"error": "no"}"#).unwrap_err().0,
            FailureKind::Error
        );
        assert_eq!(
            parse_response(r#"{"trajectory": []}"#).unwrap_err().0,
            FailureKind::Malformed
        );
        assert!(parse_response(r#"{"status": "optimal", "trajectory": []}"#).is_ok());
    }

    fn scene_plan(cmd: &str, timeout_ms: u64, cycles: usize) -> (Vec<Plan>, ExternalStats) {
        let p = VehicleParams::default();
        let mut s = ExternalSettings::new(cmd);
        s.timeout = Duration::from_millis(timeout_ms);
        let mut ext = ExternalPlanner::start(p, s).expect("starts");
        let road = crate::scene::Road::two_lane();
        let mut plans = Vec::new();
        for k in 0..cycles {
            let mut ego = [0.0; vehicle::NX];
            ego[vehicle::X] = 2.5 * k as f64;
            ego[vehicle::Y] = 2.0;
            ego[vehicle::VX] = 25.0;
            let sc = Scene {
                t: 0.1 * k as f64,
                road: &road,
                ego,
                a_prev: 0.0,
                obstacles: &[],
                desired_speed: 30.0,
                route_lane: None,
            };
            plans.push(ext.plan(&sc).expect("never an error"));
        }
        (plans, ext.stats().clone())
    }

    const GOOD: &str = r#"{"status":"optimal","target_lane":1,"core_ms":0.5,"trajectory":[{"t":0,"x":0,"y":2,"heading":0,"speed":25,"accel":0.5,"steer":0},{"t":1,"x":25.25,"y":2,"heading":0,"speed":25.5,"accel":0.5,"steer":0},{"t":2,"x":51,"y":2,"heading":0,"speed":26,"accel":0.5,"steer":0}]}"#;

    #[test]
    fn a_working_peer_is_followed_and_its_times_are_kept() {
        let cmd = format!("while read l; do echo '{GOOD}'; done");
        let (plans, st) = scene_plan(&cmd, 2000, 3);
        assert!(plans.iter().all(|p| p.status == PlanStatus::Optimal));
        assert_eq!(plans[0].target_lane, 1);
        assert_eq!(plans[0].states.len(), 21);
        assert!((plans[0].states[10][vehicle::VX] - 25.5).abs() < 1e-12);
        assert_eq!(st.requests, 3);
        assert!(st.failures.is_empty());
        assert_eq!(st.core_ms, vec![0.5; 3]);
    }

    #[test]
    fn garbage_errors_and_exits_are_failures_with_the_emergency_stop() {
        for (cmd, kind) in [
            (
                "while read l; do echo garbage; done",
                FailureKind::Malformed,
            ),
            (
                r#"while read l; do echo '{"error": "no"}'; done"#,
                FailureKind::Error,
            ),
            ("read l; exit 0", FailureKind::Exited),
            ("exit 3", FailureKind::Exited),
        ] {
            let (plans, st) = scene_plan(cmd, 2000, 3);
            assert_eq!(st.failures.len(), 3, "{cmd}");
            assert!(
                st.failures.iter().all(|f| f.1 == kind),
                "{cmd}: {:?}",
                st.failures
            );
            for p in &plans {
                assert_eq!(p.status, PlanStatus::Fallback);
                let f = p.fallback.as_ref().unwrap();
                assert_eq!(f.kind, FallbackKind::EmergencyStop, "{cmd}");
                assert!(p.inputs[p.inputs.len() - 1][vehicle::ACCEL] < -1.0);
            }
        }
    }

    #[test]
    fn after_a_good_answer_a_late_one_keeps_the_last_trajectory_then_stops() {
        // Answers the first request at once, every later one after 0.4 s.
        let cmd = format!("read l; echo '{GOOD}'; while read l; do sleep 0.4; echo '{GOOD}'; done");
        let (plans, st) = scene_plan(&cmd, 150, 13);
        assert_eq!(plans[0].status, PlanStatus::Optimal);
        assert!(st.count(FailureKind::Late) >= 1, "{:?}", st.failures);
        // The second cycle keeps the first plan (it still reaches 1.9 s ahead).
        let f = plans[1].fallback.as_ref().unwrap();
        assert_eq!(f.kind, FallbackKind::PreviousPlan);
        assert_eq!(f.reason, FallbackReason::Solver(SolveStatus::MaxTime));
        assert_eq!(plans[1].t, 0.0);
        // Answers that come too late are skipped, not taken for later requests': no cycle
        // whose own answer was late is ever marked optimal with another cycle's plan.
        for (k, p) in plans.iter().enumerate() {
            if p.status == PlanStatus::Optimal {
                assert!((p.t - 0.1 * k as f64).abs() < 1e-12);
            }
        }
        // More than 1 s after the last good plan's start, the emergency stop.
        let last_good = plans
            .iter()
            .filter(|p| p.status == PlanStatus::Optimal)
            .map(|p| p.t)
            .fold(0.0, f64::max);
        for (k, p) in plans.iter().enumerate() {
            let t = 0.1 * k as f64;
            if p.status == PlanStatus::Fallback && t - last_good > 1.0 + 1e-9 {
                assert_eq!(
                    p.fallback.as_ref().unwrap().kind,
                    FallbackKind::EmergencyStop
                );
            }
        }
    }
}
