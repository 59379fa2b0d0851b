//! A self-contained browser replay of one closed-loop run: [`replay_data`] condenses a
//! [`RunResult`] into [`ReplayData`] (a compact JSON document), and [`write_replay_html`]
//! writes one HTML file with the data embedded and a plain-JS canvas player (no network, no
//! libraries, no external fonts or images): a top view that follows the ego, the ego's plan,
//! the predictions it was checked against with their 95 % ellipses, a status badge, and the
//! speed and acceleration charts.
//!
//! # The JSON document (`format = "iaplan-replay/1"`)
//!
//! Units are SI (m, s, m/s, m/s², rad); positions are rectangle centres; y grows to the left
//! of the driving direction (+x). Numbers are rounded to what a picture needs: positions and
//! ellipse axes to 1 cm, speeds to 1 cm/s, accelerations to 1 mm/s², angles to 10⁻⁴ rad.
//!
//! ```text
//! {
//!   "format": "iaplan-replay/1", "scenario": "s1", "seed": 0,
//!   "step_s": 0.1,                       simulation step between frames
//!   "desired_speed": 30,                 the ego's
//!   "statuses": ["optimal", "approximate", "fallback"],   the codes used below
//!   "road": {"length": 1000, "lanes": [{"center": 2, "width": 4}, ...]},   right to left
//!   "vehicles": [{"id": 0, "length": 4.8, "width": 1.9}, ...],   id 0 is the ego
//!   "frames": [{"t": 0.0, "cars": [[id, x, y, heading, speed], ...]}, ...],  every step
//!   "ego": {"speed": [...], "accel": [...], "status": [code, ...], "target_lane": [...]},
//!                                        one entry per frame (the commanded acceleration;
//!                                        the latest plan's status and target lane)
//!   "plan_stride_s": 0.5,
//!   "plans": [{"t", "frame", "dt", "status", "target_lane",
//!              "path": [[x, y, vx], ...],        ego rectangle centre and speed at t + k·dt
//!              "obstacles": [{"id", "length", "width",
//!                             "poses": [[x, y, heading, a, b, angle], ...]}]}]
//! }
//! ```
//!
//! `plans` holds the planning cycles at least `plan_stride_s` (0.5 s) apart, and every
//! fallback cycle: planning runs at 10 Hz, and five times fewer plans keep a 110 s E2 run at
//! about 2 MB while the path on screen changes smoothly enough. The player shows, at each
//! frame, the latest kept plan not after it. The obstacles are the predictions the plan was
//! checked against; `a ≥ b` are the semi-axes of the 95 % ellipse of the position
//! (`κ = 2.447`, √χ²₂(0.95)), `angle` the direction of `a` from +x.
//!
//! When the run kept no trace, the frames hold the ego only.
//!
//! # Use
//!
//! ```text
//! let opts = RunOptions { keep_plans: true, ..Default::default() };
//! let result = iaplan::sim::run::run(&scenario, &opts, &mut |_| {})?;
//! let data = replay_data(&scenario, &result, &opts.vehicle);
//! write_replay_html(Path::new("replay.html"), &data, "E2, seed 0")?;
//! ```
//!
//! The page plays on load. Keys: space play/pause, ←/→ one step (shift: ten), +/− zoom;
//! clicking a chart or the road overview jumps there; the mouse wheel zooms the top view.
//! URL parameters: `autoplay=0` starts paused, `rate=0.25…8` the playback speed, `t=` the start
//! time \[s\], `window=50…1000` the top view's width \[m\], `lateral=1…4` a fixed lateral
//! stretch of the top view (default: ×2 when the road would be thin, one affine map, so
//! rectangles overlap on screen exactly when they do on the road), `debug=1` shows the state
//! line, `selftest=1` runs the page's keyboard and resize self-test (for the headless test).
//! The page writes its state (frame, frames drawn, error count) into `<pre id="state">`.

use std::path::Path;

use serde::Serialize;

use crate::geometry::Rect;
use crate::planner::{Plan, PlanStatus};
use crate::sim::run::RunResult;
use crate::sim::scenario::Scenario;
use crate::sim::trace;
use crate::vehicle::{self, VehicleParams};

/// The 95 % quantile of a 2-D Gaussian in standard deviations, `√χ²₂(0.95) = √(−2 ln 0.05)`.
pub const KAPPA_95: f64 = 2.447;

/// The shortest time between two kept planning cycles \[s\].
pub const PLAN_STRIDE_S: f64 = 0.5;

/// The format tag of the JSON document.
pub const FORMAT: &str = "iaplan-replay/1";

/// Everything the player shows; see the module documentation for the JSON layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayData {
    /// `"iaplan-replay/1"`.
    pub format: &'static str,
    /// Scenario name.
    pub scenario: String,
    /// Scenario seed.
    pub seed: u64,
    /// Time between frames \[s\].
    pub step_s: f64,
    /// The ego's desired speed \[m/s\].
    pub desired_speed: f64,
    /// The names of the status codes used in [`EgoSeries::status`] and [`ReplayPlan::status`].
    pub statuses: [&'static str; 3],
    /// The road.
    pub road: ReplayRoad,
    /// Every vehicle's size, the ego (id 0) first.
    pub vehicles: Vec<VehicleSize>,
    /// One frame per simulation step.
    pub frames: Vec<Frame>,
    /// The ego's series, one entry per frame.
    pub ego: EgoSeries,
    /// The shortest time between two kept plans \[s\].
    pub plan_stride_s: f64,
    /// The kept planning cycles, in time order.
    pub plans: Vec<ReplayPlan>,
}

/// The road: straight along +x from x = 0, or (with `edges`) along a reference line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayRoad {
    /// Length \[m\].
    pub length: f64,
    /// Lanes, right to left (on a reference line: their offsets from it).
    pub lanes: Vec<ReplayLane>,
    /// On a road with a reference line (SPEC §14): the lane edges as world polylines (every
    /// 5 m, where the lane exists), the outer edges first (right, left), then the lines between
    /// lanes; empty on the straight road, which is drawn from `lanes`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub edges: Vec<Vec<[f64; 2]>>,
}

/// The lane edges of a road with a reference line as world polylines, every 5 m where the
/// lane exists: the road's right and left edge, then every lane's left edge but the leftmost.
pub fn edge_polylines(road: &crate::road::Road, length: f64) -> Vec<Vec<[f64; 2]>> {
    let m = |v: f64| (v * 1e2).round() / 1e2;
    let steps = (length / 5.0).ceil().max(1.0) as usize;
    let stations: Vec<f64> = (0..=steps)
        .map(|i| length * i as f64 / steps as f64)
        .collect();
    let line = |d_at: &dyn Fn(f64) -> Option<f64>| -> Vec<[f64; 2]> {
        stations
            .iter()
            .filter_map(|&s| {
                d_at(s).map(|d| {
                    let w = road.to_world(crate::road::Frenet { s, d });
                    [m(w[0]), m(w[1])]
                })
            })
            .collect()
    };
    let mut out = vec![
        line(&|s| road.edges_at(s).map(|e| e.0)),
        line(&|s| road.edges_at(s).map(|e| e.1)),
    ];
    let n = road.lanes().len();
    for k in 0..n.saturating_sub(1) {
        let lane = &road.lanes()[k];
        out.push(line(&|s| {
            let next = road.lanes().iter().skip(k + 1).any(|l| l.exists_at(s));
            (lane.exists_at(s) && next).then(|| lane.edges_at(s).1)
        }));
    }
    out
}

/// One lane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayLane {
    /// Centre line y \[m\].
    pub center: f64,
    /// Width \[m\].
    pub width: f64,
}

/// A vehicle's rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehicleSize {
    /// Identifier (0 = ego).
    pub id: u64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
}

/// Every vehicle at one simulation step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Time \[s\].
    pub t: f64,
    /// The vehicles, the ego first.
    pub cars: Vec<CarPose>,
}

/// One vehicle in a frame, written as the array `[id, x, y, heading, speed]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CarPose(
    /// Identifier.
    pub u64,
    /// Rectangle centre x \[m\].
    pub f64,
    /// Rectangle centre y \[m\].
    pub f64,
    /// Heading \[rad\].
    pub f64,
    /// Speed \[m/s\].
    pub f64,
);

/// The ego's series for the charts and the badge, one entry per frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct EgoSeries {
    /// Longitudinal speed `vx` \[m/s\].
    pub speed: Vec<f64>,
    /// Commanded acceleration \[m/s²\].
    pub accel: Vec<f64>,
    /// The latest plan's status code (an index into [`ReplayData::statuses`]).
    pub status: Vec<u8>,
    /// The latest plan's target lane (index from the right).
    pub target_lane: Vec<usize>,
}

/// One kept planning cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayPlan {
    /// When it was planned \[s\].
    pub t: f64,
    /// The frame it was planned at.
    pub frame: usize,
    /// Step between the path's points \[s\].
    pub dt: f64,
    /// Status code.
    pub status: u8,
    /// Target lane.
    pub target_lane: usize,
    /// The ego's rectangle centre and speed `[x, y, vx]` at `t + k·dt`.
    pub path: Vec<[f64; 3]>,
    /// The predictions the plan was checked against.
    pub obstacles: Vec<ReplayObstacle>,
}

/// One predicted obstacle of a plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayObstacle {
    /// Identifier.
    pub id: u64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// `[x, y, heading, a, b, angle]` at `t + k·dt`: the mean pose and the 95 % ellipse
    /// (semi-axes `a ≥ b` \[m\], `angle` of `a` from +x \[rad\]).
    pub poses: Vec<[f64; 6]>,
}

/// `x` rounded to a multiple of `unit`, as the page stores numbers.
pub(crate) fn round_to(x: f64, unit: f64) -> f64 {
    let r = (x / unit).round() * unit;
    // Shortest round-trip printing of the rounded value, and no "-0.0".
    let r: f64 = format!("{r:.6}").parse().unwrap_or(r);
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// Metres to the centimetre.
pub(crate) fn m(x: f64) -> f64 {
    round_to(x, 0.01)
}

fn rad(x: f64) -> f64 {
    round_to(x, 1e-4)
}

fn status_code(s: PlanStatus) -> u8 {
    match s {
        PlanStatus::Optimal => 0,
        PlanStatus::Approximate => 1,
        PlanStatus::Fallback => 2,
    }
}

/// The 95 % ellipse of a position covariance `[σxx, σxy, σyy]`: semi-axes `a ≥ b` and the
/// angle of `a` from +x.
pub fn ellipse_95(cov: [f64; 3]) -> (f64, f64, f64) {
    let [sxx, sxy, syy] = cov;
    let mean = 0.5 * (sxx + syy);
    let half = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (l1, l2) = ((mean + half).max(0.0), (mean - half).max(0.0));
    let angle = if half > 0.0 {
        0.5 * (2.0 * sxy).atan2(sxx - syy)
    } else {
        0.0
    };
    (KAPPA_95 * l1.sqrt(), KAPPA_95 * l2.sqrt(), angle)
}

/// One kept planning cycle as the player shows it (`frame`: the frame it was planned at).
pub fn replay_plan(p: &Plan, frame: usize, params: &VehicleParams) -> ReplayPlan {
    let path = p
        .states
        .iter()
        .map(|x| {
            let r = Rect::ego(params, x);
            [m(r.cx), m(r.cy), m(x[vehicle::VX])]
        })
        .collect();
    let obstacles = p
        .predictions
        .iter()
        .map(|o| ReplayObstacle {
            id: o.id,
            length: m(o.length),
            width: m(o.width),
            poses: o
                .poses
                .iter()
                .zip(&o.cov)
                .map(|(pose, cov)| {
                    let (a, b, angle) = ellipse_95(*cov);
                    [m(pose[0]), m(pose[1]), rad(pose[2]), m(a), m(b), rad(angle)]
                })
                .collect(),
        })
        .collect();
    ReplayPlan {
        t: round_to(p.t, 1e-6),
        frame,
        dt: p.dt,
        status: status_code(p.status),
        target_lane: p.target_lane,
        path,
        obstacles,
    }
}

/// Condenses a run into what the player shows. The frames come from the run's trace (the
/// ego alone when it kept none); the plans from [`RunResult::plans`] (empty unless the run
/// was made with `RunOptions::keep_plans`), at least [`PLAN_STRIDE_S`] apart plus every
/// fallback.
pub fn replay_data(scenario: &Scenario, result: &RunResult, params: &VehicleParams) -> ReplayData {
    let step = scenario.sim.step_s;
    let t0 = result.ego.first().map_or(0.0, |e| e.t);
    let mut vehicles = vec![VehicleSize {
        id: 0,
        length: params.length,
        width: params.width,
    }];
    let mut frames: Vec<Frame> = Vec::with_capacity(result.ego.len());
    let rows = result
        .trace
        .as_ref()
        .and_then(|tr| trace::parse(tr.as_str()).ok());
    if let Some(rows) = rows {
        let mut seen = std::collections::BTreeSet::from([0u64]);
        for r in rows {
            let t = round_to(r.t, 1e-6);
            if r.id == 0 || frames.last().is_none_or(|f| f.t != t) {
                frames.push(Frame {
                    t,
                    cars: Vec::new(),
                });
            }
            if seen.insert(r.id) {
                vehicles.push(VehicleSize {
                    id: r.id,
                    length: m(r.length),
                    width: m(r.width),
                });
            }
            let f = frames.last_mut().expect("pushed above");
            f.cars
                .push(CarPose(r.id, m(r.x), m(r.y), rad(r.heading), m(r.speed)));
        }
    } else {
        frames = result
            .ego
            .iter()
            .map(|e| {
                let r = Rect::ego(params, &e.state);
                Frame {
                    t: round_to(e.t, 1e-6),
                    cars: vec![CarPose(
                        0,
                        m(r.cx),
                        m(r.cy),
                        rad(r.heading),
                        m(e.state[vehicle::VX]),
                    )],
                }
            })
            .collect();
    }
    // The ego log and the trace have one entry per step; keep them aligned.
    frames.truncate(result.ego.len());
    let ego = EgoSeries {
        speed: result.ego[..frames.len()]
            .iter()
            .map(|e| m(e.state[vehicle::VX]))
            .collect(),
        accel: result.ego[..frames.len()]
            .iter()
            .map(|e| round_to(e.accel, 1e-3))
            .collect(),
        status: result.ego[..frames.len()]
            .iter()
            .map(|e| status_code(e.status))
            .collect(),
        target_lane: result.ego[..frames.len()]
            .iter()
            .map(|e| e.target_lane)
            .collect(),
    };
    let last_frame = frames.len().saturating_sub(1);
    let mut plans = Vec::new();
    let mut last_kept = f64::NEG_INFINITY;
    for p in &result.plans {
        let due = p.t >= last_kept + PLAN_STRIDE_S - 1e-6;
        if due || p.status == PlanStatus::Fallback {
            let frame = (((p.t - t0) / step).round().max(0.0) as usize).min(last_frame);
            plans.push(replay_plan(p, frame, params));
            if due {
                last_kept = p.t;
            }
        }
    }
    ReplayData {
        format: FORMAT,
        scenario: scenario.name.clone(),
        seed: scenario.seed,
        step_s: step,
        desired_speed: scenario.desired_speed,
        statuses: [
            PlanStatus::Optimal.as_str(),
            PlanStatus::Approximate.as_str(),
            PlanStatus::Fallback.as_str(),
        ],
        road: ReplayRoad {
            length: scenario.road.length,
            lanes: scenario
                .road()
                .lanes
                .iter()
                .map(|l| ReplayLane {
                    center: l.center,
                    width: l.width,
                })
                .collect(),
            edges: if scenario.road.is_plain() {
                Vec::new()
            } else {
                scenario
                    .road
                    .geometry()
                    .map(|(g, _)| edge_polylines(&g, scenario.road.length))
                    .unwrap_or_default()
            },
        },
        vehicles,
        frames,
        ego,
        plan_stride_s: PLAN_STRIDE_S,
        plans,
    }
}

const PAGE: &str = include_str!("page.html");
const STYLE: &str = include_str!("page.css");
const SCRIPT: &str = include_str!("page.js");

fn escape_html(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// The page's HTML text: the player with `data` embedded as
/// `<script type="application/json" id="replay-data">` (every `<` written `\u003c`, so the
/// block cannot end early).
pub fn replay_html(data: &ReplayData, title: &str) -> String {
    let json = serde_json::to_string(data)
        .expect("the replay data is plain numbers and strings")
        .replace('<', "\\u003c");
    // Placeholders are replaced in one pass, so nothing substituted is scanned again.
    let parts = [
        ("{{TITLE}}", escape_html(title)),
        ("{{STYLE}}", STYLE.to_string()),
        ("{{DATA}}", json),
        ("{{SCRIPT}}", SCRIPT.to_string()),
    ];
    let mut out =
        String::with_capacity(PAGE.len() + parts.iter().map(|p| p.1.len()).sum::<usize>());
    let mut rest = PAGE;
    while let Some(i) = rest.find("{{") {
        out.push_str(&rest[..i]);
        let tail = &rest[i..];
        match parts.iter().find(|(k, _)| tail.starts_with(k)) {
            Some((k, v)) => {
                out.push_str(v);
                rest = &tail[k.len()..];
            }
            None => {
                out.push_str("{{");
                rest = &tail[2..];
            }
        }
    }
    out.push_str(rest);
    out
}

/// Writes the self-contained replay page (atomically).
pub fn write_replay_html(path: &Path, data: &ReplayData, title: &str) -> std::io::Result<()> {
    crate::io::write_atomic(path, replay_html(data, title).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipses_of_simple_covariances() {
        let (a, b, ang) = ellipse_95([4.0, 0.0, 1.0]);
        assert!((a - 2.0 * KAPPA_95).abs() < 1e-12 && (b - KAPPA_95).abs() < 1e-12);
        assert_eq!(ang, 0.0);
        let (a, b, ang) = ellipse_95([1.0, 0.0, 9.0]);
        assert!((a - 3.0 * KAPPA_95).abs() < 1e-12 && (b - KAPPA_95).abs() < 1e-12);
        assert!((ang - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Correlated: the major axis along the diagonal.
        let (a, b, ang) = ellipse_95([2.0, 1.0, 2.0]);
        assert!((a - 3f64.sqrt() * KAPPA_95).abs() < 1e-12 && (b - KAPPA_95).abs() < 1e-12);
        assert!((ang - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let (a, b, _) = ellipse_95([0.0, 0.0, 0.0]);
        assert_eq!((a, b), (0.0, 0.0));
    }

    #[test]
    fn rounding_prints_short_and_without_negative_zero() {
        assert_eq!(m(1234.5678), 1234.57);
        assert_eq!(serde_json::to_string(&m(0.1 + 0.2)).unwrap(), "0.3");
        assert_eq!(serde_json::to_string(&m(-0.001)).unwrap(), "0.0");
        assert_eq!(rad(-0.00012345), -0.0001);
    }

    #[test]
    fn the_page_escapes_the_title_and_the_data() {
        let data = ReplayData {
            format: FORMAT,
            scenario: "</script><b>".into(),
            seed: 0,
            step_s: 0.1,
            desired_speed: 30.0,
            statuses: ["optimal", "approximate", "fallback"],
            road: ReplayRoad {
                length: 100.0,
                lanes: vec![],
                edges: vec![],
            },
            vehicles: vec![],
            frames: vec![],
            ego: EgoSeries::default(),
            plan_stride_s: PLAN_STRIDE_S,
            plans: vec![],
        };
        let html = replay_html(&data, "a <b> & {{DATA}}");
        assert!(html.contains("a &lt;b&gt; &amp; {{DATA}}"));
        assert!(!html.contains("</script><b>"));
        assert!(html.contains("\\u003c/script>\\u003cb>"));
    }
}
