//! CommonRoad solution files: the executed trajectory re-simulated on the kinematic
//! single-track model (KS) of vehicle type 2 (BMW 320i), written as an input vector.
//!
//! The official checker (`commonroad_dc.feasibility.solution_checker.valid_solution`)
//! accepts, for the KS model, either states (it then reconstructs an input between each
//! pair of states by SLSQP and needs the next state within 2 cm and 0.03 rad) or inputs (it
//! checks each input against the type's bounds and the friction circle, then simulates the
//! model itself from the planning problem's initial state; goal, collisions and road
//! boundary are judged on that simulation). We write inputs (`inputVector`): feasibility is
//! then a matter of bounds we enforce, not of a minimiser's tolerance.
//!
//! The inputs come from [`resimulate`]: at each step of the file (`timeStepSize`) a
//! steering-rate and acceleration pair steers the KS model towards the executed trajectory
//! at the next step (the executed curvature and speed change as feed-forward, heading,
//! lateral and along-track errors as feedback), bounded as the checker bounds them, and the
//! model is integrated exactly as the checker's (its `vehicle_dynamics_ks` with the
//! steering and acceleration constraints, here by RK4 with 20 substeps; SciPy's `odeint`
//! agrees to well below a millimetre). The model's position (the point the checker's
//! 4.508 m × 1.61 m rectangle is centred on) follows the executed rectangle centre, whose
//! rectangle (the planner's vehicle, 4.8 m × 1.875 m by default) covers the checker's when
//! the deviation is below the margins; [`KsResimulation`] reports the largest deviation.
//!
//! The benchmark id is `KS2:TR1:<scenario id>:<version>` (cost function TR1); the file has
//! no date, so the same run writes the same bytes.

use std::fmt::Write as _;

use super::{CommonRoadError, Version};

/// The KS model's parameters the checker uses for a vehicle type (`vehiclemodels`
/// `parameters_vehicle2`, BMW 320i, for type 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsVehicle {
    /// CommonRoad's vehicle type id (1 Ford Escort, 2 BMW 320i, 3 VW Vanagon).
    pub type_id: u8,
    /// Distance from the centre point to the front axle \[m\].
    pub a: f64,
    /// Distance from the centre point to the rear axle \[m\].
    pub b: f64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// Steering angle bounds \[rad\].
    pub steer_min: f64,
    /// … upper.
    pub steer_max: f64,
    /// Steering rate bounds \[rad/s\].
    pub steer_rate_min: f64,
    /// … upper.
    pub steer_rate_max: f64,
    /// Largest |acceleration| \[m/s²\] (also the friction circle's radius).
    pub a_max: f64,
    /// Speed above which the positive acceleration is limited to `a_max·v_switch/v` \[m/s\].
    pub v_switch: f64,
    /// Speed bounds \[m/s\].
    pub v_min: f64,
    /// … upper.
    pub v_max: f64,
}

impl KsVehicle {
    /// Vehicle type 2, BMW 320i (commonroad-vehicle-models 3.0.2).
    pub const BMW_320I: KsVehicle = KsVehicle {
        type_id: 2,
        a: 1.156_195_706_4,
        b: 1.422_717_093_6,
        length: 4.508,
        width: 1.61,
        steer_min: -1.066,
        steer_max: 1.066,
        steer_rate_min: -0.4,
        steer_rate_max: 0.4,
        a_max: 11.5,
        v_switch: 7.319,
        v_min: -13.9,
        v_max: 50.8,
    };

    /// Wheelbase \[m\].
    pub fn wheelbase(&self) -> f64 {
        self.a + self.b
    }
}

/// KS state: rear axle `x`, `y`, steering angle, speed, orientation (the model's order).
pub type KsState = [f64; 5];

/// Steering rate and acceleration.
pub type KsInput = [f64; 2];

/// The model's right-hand side with its steering and acceleration constraints, as
/// `vehicle_dynamics_ks` computes it.
pub fn ks_dynamics(p: &KsVehicle, x: &KsState, u: &KsInput) -> KsState {
    let (delta, v) = (x[2], x[3]);
    let mut sv = u[0];
    if (delta <= p.steer_min && sv <= 0.0) || (delta >= p.steer_max && sv >= 0.0) {
        sv = 0.0;
    } else if sv <= p.steer_rate_min {
        sv = p.steer_rate_min;
    } else if sv >= p.steer_rate_max {
        sv = p.steer_rate_max;
    }
    let pos_limit = if v > p.v_switch {
        p.a_max * p.v_switch / v
    } else {
        p.a_max
    };
    let mut a = u[1];
    if (v <= p.v_min && a <= 0.0) || (v >= p.v_max && a >= 0.0) {
        a = 0.0;
    } else if a <= -p.a_max {
        a = -p.a_max;
    } else if a >= pos_limit {
        a = pos_limit;
    }
    let (s, c) = x[4].sin_cos();
    [v * c, v * s, sv, a, v / p.wheelbase() * delta.tan()]
}

/// One step of `dt` by RK4 with `substeps` substeps.
pub fn ks_step(p: &KsVehicle, x: &KsState, u: &KsInput, dt: f64, substeps: usize) -> KsState {
    let h = dt / substeps.max(1) as f64;
    let mut x = *x;
    let add = |a: &KsState, k: &KsState, w: f64| {
        let mut o = *a;
        for i in 0..5 {
            o[i] += w * k[i];
        }
        o
    };
    for _ in 0..substeps.max(1) {
        let k1 = ks_dynamics(p, &x, u);
        let k2 = ks_dynamics(p, &add(&x, &k1, 0.5 * h), u);
        let k3 = ks_dynamics(p, &add(&x, &k2, 0.5 * h), u);
        let k4 = ks_dynamics(p, &add(&x, &k3, h), u);
        for i in 0..5 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    x
}

/// The point the checker places the vehicle's rectangle at (`position` of a KS state).
pub fn ks_position(p: &KsVehicle, x: &KsState) -> [f64; 2] {
    let (s, c) = x[4].sin_cos();
    [x[0] + p.b * c, x[1] + p.b * s]
}

/// One sample of the executed trajectory at a step of the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Speed \[m/s\].
    pub speed: f64,
}

/// The re-simulation of an executed trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct KsResimulation {
    /// The vehicle.
    pub vehicle: KsVehicle,
    /// The file's time step \[s\].
    pub dt: f64,
    /// Inputs, one per step of the file.
    pub inputs: Vec<KsInput>,
    /// States, `inputs.len() + 1`, the first from the samples' first.
    pub states: Vec<KsState>,
    /// Largest distance between the model's position and the executed centre \[m\].
    pub max_position_error_m: f64,
    /// Largest heading difference \[rad\].
    pub max_heading_error_rad: f64,
    /// Largest speed difference \[m/s\].
    pub max_speed_error_mps: f64,
}

impl KsResimulation {
    /// The model's position and speed at each step.
    pub fn positions(&self) -> Vec<([f64; 2], f64, f64)> {
        self.states
            .iter()
            .map(|x| (ks_position(&self.vehicle, x), x[4], x[3]))
            .collect()
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Substeps of the integration per step of the file.
pub const SUBSTEPS: usize = 20;

/// Re-simulates `samples` (the executed trajectory at the file's steps `dt`, the first
/// being the planning problem's initial state) on `p`: see the module documentation.
/// The first state has zero steering angle, as the checker starts it.
pub fn resimulate(p: &KsVehicle, samples: &[Sample], dt: f64) -> KsResimulation {
    let l = p.wheelbase();
    let first = samples.first().copied().unwrap_or(Sample {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        speed: 0.0,
    });
    let (s0, c0) = first.heading.sin_cos();
    let mut x: KsState = [
        first.x - p.b * c0,
        first.y - p.b * s0,
        0.0,
        first.speed,
        first.heading,
    ];
    let mut states = vec![x];
    let mut inputs = Vec::with_capacity(samples.len().saturating_sub(1));
    // Margins below the checker's bounds (it compares inputs rounded to 4 decimals).
    let rate_max = p.steer_rate_max - 1e-3;
    let rate_min = p.steer_rate_min + 1e-3;
    for k in 0..samples.len().saturating_sub(1) {
        let (cur, next) = (samples[k], samples[(k + 2).min(samples.len() - 1)]);
        let target = samples[k + 1];
        // Feed-forward curvature over the next step(s), from the executed headings.
        let span = if k + 2 < samples.len() { 2.0 } else { 1.0 };
        let ds = (cur.speed.max(0.5) * span * dt).max(1e-3);
        let kappa = wrap(next.heading - cur.heading) / ds;
        // Errors now, in the executed trajectory's frame.
        let pos = ks_position(p, &x);
        let (sh, ch) = cur.heading.sin_cos();
        let (ex, ey) = (cur.x - pos[0], cur.y - pos[1]);
        let e_lat = -sh * ex + ch * ey;
        let e_lon = ch * ex + sh * ey;
        let e_head = wrap(cur.heading - x[4]);
        let v = x[3].max(1.0);
        let delta_des = (l * kappa).atan() + 0.8 * e_head + (0.5 * e_lat / v).atan();
        let delta_des = delta_des.clamp(p.steer_min + 0.01, p.steer_max - 0.01);
        let rate = ((delta_des - x[2]) / dt).clamp(rate_min, rate_max);
        // Speed: reach the next sample's speed, and close the along-track error over ~2 s.
        let mut a = (target.speed - x[3]) / dt + 0.5 * e_lon;
        let pos_limit = if x[3] > p.v_switch {
            p.a_max * p.v_switch / x[3]
        } else {
            p.a_max
        };
        a = a.clamp(-p.a_max + 0.01, pos_limit - 0.01);
        // Never backwards.
        a = a.max(-x[3] / dt);
        // The friction circle a² + (v·ψ̇)² ≤ a_max², with margin.
        let psi_dot = x[3] / l * x[2].tan();
        let lat = x[3] * psi_dot;
        let room = (0.98 * p.a_max).powi(2) - lat * lat;
        if room > 0.0 {
            let r = room.sqrt();
            a = a.clamp(-r, r);
        } else {
            a = 0.0;
        }
        let u = [rate, a];
        x = ks_step(p, &x, &u, dt, SUBSTEPS);
        inputs.push(u);
        states.push(x);
    }
    let mut max_pos: f64 = 0.0;
    let mut max_head: f64 = 0.0;
    let mut max_speed: f64 = 0.0;
    for (s, x) in samples.iter().zip(&states) {
        let q = ks_position(p, x);
        max_pos = max_pos.max((q[0] - s.x).hypot(q[1] - s.y));
        max_head = max_head.max(wrap(x[4] - s.heading).abs());
        max_speed = max_speed.max((x[3] - s.speed).abs());
    }
    KsResimulation {
        vehicle: *p,
        dt,
        inputs,
        states,
        max_position_error_m: max_pos,
        max_heading_error_rad: max_head,
        max_speed_error_mps: max_speed,
    }
}

/// One planning problem's solution.
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemSolution {
    /// The planning problem's id.
    pub problem_id: u64,
    /// Its initial time step.
    pub initial_time_step: i64,
    /// The re-simulated inputs.
    pub ks: KsResimulation,
}

/// The benchmark id of a solution for `scenario_id` in `version`: `KS2:TR1:ID:2018b`, with
/// one `KS2` and one `TR1` per planning problem in brackets when there are several.
pub fn benchmark_id(scenario_id: &str, version: Version, vehicle: &KsVehicle, n: usize) -> String {
    let v = match version {
        Version::V2018b => "2018b",
        Version::V2020a => "2020a",
    };
    let model = format!("KS{}", vehicle.type_id);
    if n <= 1 {
        format!("{model}:TR1:{scenario_id}:{v}")
    } else {
        let models = vec![model; n].join(",");
        let costs = vec!["TR1"; n].join(",");
        format!("[{models}]:[{costs}]:{scenario_id}:{v}")
    }
}

fn num(x: f64) -> String {
    // Shortest round-trip form; no "-0".
    let x = if x == 0.0 { 0.0 } else { x };
    format!("{x}")
}

/// The `CommonRoadSolution` XML of `solutions` (one `inputVector` per planning problem).
pub fn solution_xml(scenario_id: &str, version: Version, solutions: &[ProblemSolution]) -> String {
    let vehicle = solutions
        .first()
        .map_or(KsVehicle::BMW_320I, |s| s.ks.vehicle);
    let id = benchmark_id(scenario_id, version, &vehicle, solutions.len());
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" ?>\n");
    let _ = writeln!(out, "<CommonRoadSolution benchmark_id=\"{id}\">");
    for s in solutions {
        let _ = writeln!(out, "  <inputVector planningProblem=\"{}\">", s.problem_id);
        for (k, u) in s.ks.inputs.iter().enumerate() {
            let _ = writeln!(
                out,
                "    <input>\n      <steeringAngleSpeed>{}</steeringAngleSpeed>\n      <acceleration>{}</acceleration>\n      <time>{}</time>\n    </input>",
                num(u[0]),
                num(u[1]),
                s.initial_time_step + k as i64
            );
        }
        out.push_str("  </inputVector>\n");
    }
    out.push_str("</CommonRoadSolution>\n");
    out
}

/// One input read back: `(time step, steering rate, acceleration)`.
pub type ParsedInput = (i64, f64, f64);

/// A solution file read back: the benchmark id and, per planning problem, its inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedSolution {
    /// `benchmark_id`.
    pub benchmark_id: String,
    /// Per `inputVector`: the planning problem id and its inputs.
    pub problems: Vec<(u64, Vec<ParsedInput>)>,
}

/// Reads a solution file of the form [`solution_xml`] writes (input vectors only).
///
/// # Errors
/// Not XML, or an element or value other than those of an input vector, named.
pub fn parse_solution(xml: &str) -> Result<ParsedSolution, CommonRoadError> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| CommonRoadError::Xml(e.to_string()))?;
    let root = doc.root_element();
    let err = |n: roxmltree::Node<'_, '_>, what: &str, message: String| CommonRoadError::Element {
        element: what.to_string(),
        line: doc.text_pos_at(n.range().start).row,
        message,
    };
    if root.tag_name().name() != "CommonRoadSolution" {
        return Err(err(
            root,
            root.tag_name().name(),
            "the root element must be CommonRoadSolution".into(),
        ));
    }
    let benchmark_id = root
        .attribute("benchmark_id")
        .ok_or_else(|| err(root, "CommonRoadSolution", "no benchmark_id".into()))?
        .to_string();
    let mut problems = Vec::new();
    for tv in root.children().filter(|n| n.is_element()) {
        if tv.tag_name().name() != "inputVector" {
            return Err(err(
                tv,
                tv.tag_name().name(),
                "only inputVector trajectories are read".into(),
            ));
        }
        let pp = tv
            .attribute("planningProblem")
            .and_then(|v| v.parse::<u64>().ok())
            .ok_or_else(|| err(tv, "inputVector", "planningProblem must be an id".into()))?;
        let mut inputs = Vec::new();
        for inp in tv.children().filter(|n| n.is_element()) {
            let field = |name: &str| -> Result<String, CommonRoadError> {
                inp.children()
                    .find(|c| c.has_tag_name(name))
                    .and_then(|c| c.text())
                    .map(|t| t.trim().to_string())
                    .ok_or_else(|| {
                        err(
                            inp,
                            &format!("inputVector {pp} > input"),
                            format!("no {name}"),
                        )
                    })
            };
            let bad = |name: &str, v: &str| {
                err(
                    inp,
                    &format!("inputVector {pp} > input > {name}"),
                    format!("not a number: {v:?}"),
                )
            };
            let sv = field("steeringAngleSpeed")?;
            let ac = field("acceleration")?;
            let tm = field("time")?;
            inputs.push((
                tm.parse::<i64>().map_err(|_| bad("time", &tm))?,
                sv.parse::<f64>()
                    .map_err(|_| bad("steeringAngleSpeed", &sv))?,
                ac.parse::<f64>().map_err(|_| bad("acceleration", &ac))?,
            ));
        }
        problems.push((pp, inputs));
    }
    Ok(ParsedSolution {
        benchmark_id,
        problems,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ks_step_matches_a_circle() {
        // Constant steering and speed: a circle of radius L / tan δ about the rear axle.
        let p = KsVehicle::BMW_320I;
        let delta: f64 = 0.05;
        let r = p.wheelbase() / delta.tan();
        let v = 10.0;
        let mut x: KsState = [0.0, 0.0, delta, v, 0.0];
        for _ in 0..100 {
            x = ks_step(&p, &x, &[0.0, 0.0], 0.1, SUBSTEPS);
        }
        let th = v * 10.0 / r;
        assert!((x[4] - th).abs() < 1e-9, "{} vs {th}", x[4]);
        assert!((x[0] - r * th.sin()).abs() < 1e-6);
        assert!((x[1] - r * (1.0 - th.cos())).abs() < 1e-6);
    }

    #[test]
    fn resimulation_follows_a_lane_change() {
        let p = KsVehicle::BMW_320I;
        let dt = 0.1;
        // A 3.5 m lane change over 5 s at 20 m/s, decelerating to 18 m/s.
        let samples: Vec<Sample> = (0..=80)
            .map(|k| {
                let t = k as f64 * dt;
                let tau = (t / 5.0).min(1.0);
                let y = 3.5 * (10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5));
                let dy = 3.5 * (30.0 * tau.powi(2) - 60.0 * tau.powi(3) + 30.0 * tau.powi(4)) / 5.0
                    * f64::from(u8::from(t < 5.0));
                let vx = 20.0 - 0.25 * t;
                let x = 20.0 * t - 0.125 * t * t;
                Sample {
                    x,
                    y,
                    heading: dy.atan2(vx),
                    speed: vx.hypot(dy),
                }
            })
            .collect();
        let r = resimulate(&p, &samples, dt);
        assert_eq!(r.inputs.len(), 80);
        // Measured 0.053 m; the planner's rectangle covers the checker's by 0.13 m.
        assert!(r.max_position_error_m < 0.08, "{}", r.max_position_error_m);
        assert!(
            r.max_heading_error_rad < 0.01,
            "{}",
            r.max_heading_error_rad
        );
        assert!(r
            .inputs
            .iter()
            .all(|u| u[0].abs() <= 0.4 && u[1].abs() <= 11.5));
    }

    #[test]
    fn xml_round_trip() {
        let p = KsVehicle::BMW_320I;
        let samples: Vec<Sample> = (0..4)
            .map(|k| Sample {
                x: 10.0 * k as f64 * 0.1,
                y: 0.0,
                heading: 0.0,
                speed: 10.0,
            })
            .collect();
        let ks = resimulate(&p, &samples, 0.1);
        let sol = ProblemSolution {
            problem_id: 7,
            initial_time_step: 0,
            ks,
        };
        let xml = solution_xml(
            "USA_US101-3_3_T-1",
            Version::V2018b,
            std::slice::from_ref(&sol),
        );
        let back = parse_solution(&xml).unwrap();
        assert_eq!(back.benchmark_id, "KS2:TR1:USA_US101-3_3_T-1:2018b");
        assert_eq!(back.problems.len(), 1);
        assert_eq!(back.problems[0].0, 7);
        let got: Vec<(i64, f64, f64)> = back.problems[0].1.clone();
        let want: Vec<(i64, f64, f64)> = sol
            .ks
            .inputs
            .iter()
            .enumerate()
            .map(|(k, u)| (k as i64, u[0], u[1]))
            .collect();
        assert_eq!(got, want);
        assert!(parse_solution(
            "<CommonRoadSolution benchmark_id=\"x\"><ksTrajectory/></CommonRoadSolution>"
        )
        .unwrap_err()
        .to_string()
        .contains("ksTrajectory"));
    }
}
