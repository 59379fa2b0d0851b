//! Hostile input at scale: seeded cases for the planning service's request lines (SPEC §10)
//! and for scenario files (TOML and JSON), each checked for the properties the project
//! promises of bad input:
//!
//! * no panic (each case runs under `catch_unwind`);
//! * bounded work: a service answer considers at most [`MAX_VEHICLES_PER_LANE`] vehicles per
//!   lane and always the planner's fixed horizon; a scenario that validates is run for
//!   [`SCENARIO_RUN_S`] of simulated time, and one whose validated step sizes would need more
//!   than [`FuzzSettings::max_control_steps`] plant steps for it counts as a timeout (work a
//!   valid input should not be able to ask for), without being run. The time per case (the
//!   CPU time of its thread, so that other work on the machine does not count) is measured
//!   and reported (`timeouts` also counts cases slower than [`FuzzSettings::timeout_ms`]),
//!   never asserted by the tests;
//! * every answer is either a plan with finite numbers (no `null` where a number belongs, a
//!   trajectory of the horizon's length, a known status) or an error that names the field or
//!   the position in the input.
//!
//! A case is a pure function of `(seed, index)`: [`serve_case`] and [`scenario_case`] give the
//! input of any reported case, so each can be replayed alone. Inputs are made from valid
//! requests and scenarios by structural mutations (extreme and non-finite numbers, wrong
//! types, missing, unknown and repeated fields, repeated vehicles, empty and many lanes) and
//! by text mutations (non-finite tokens such as `NaN` and `1e999`, truncation, byte flips,
//! raw bytes). The property-based tests (`tests/fuzz_*.rs`, with `proptest`) search the same
//! properties with shrinking; this module is the entry point for running millions of cases
//! (`iaplan fuzz`).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;
use serde_json::{json, Value};

use crate::planner::PlannerSettings;
use crate::scene::generate::SplitMix64;
use crate::service::{Service, MAX_VEHICLES_PER_LANE};
use crate::sim::run::{run, RunOptions};
use crate::sim::scenario::Scenario;
use crate::vehicle::VehicleParams;

/// Simulated time a fuzzed scenario that validates is run for \[s\].
pub const SCENARIO_RUN_S: f64 = 0.3;

/// What is fuzzed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    /// Request lines of `iaplan serve` (a fresh service per case, one to three lines).
    Serve,
    /// Scenario files (TOML or JSON): parsed, validated and, when valid, run briefly.
    Scenario,
    /// Scenario files with every fault of `sim::faults` on (the cut-in and the braking
    /// leader within the brief run) and their `[faults]` fields mutated.
    Faults,
}

impl Target {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Serve => "serve",
            Self::Scenario => "scenario",
            Self::Faults => "faults",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "serve" => Ok(Self::Serve),
            "scenario" => Ok(Self::Scenario),
            "faults" => Ok(Self::Faults),
            _ => Err(format!(
                "unknown fuzz target {s:?}: serve, scenario or faults"
            )),
        }
    }
}

/// How many cases, from which seed.
#[derive(Debug, Clone, PartialEq)]
pub struct FuzzSettings {
    /// The target.
    pub target: Target,
    /// Number of cases.
    pub cases: u64,
    /// Seed of the cases (case `i` is a function of `(seed, i)`).
    pub seed: u64,
    /// Index of the first case (cases `first..first + cases` are run).
    pub first: u64,
    /// A case that takes more CPU time than this counts as a timeout \[ms\] (measured,
    /// reported).
    pub timeout_ms: f64,
    /// Most plant steps a valid scenario may need for [`SCENARIO_RUN_S`].
    pub max_control_steps: u64,
    /// Worker threads (0: rayon's default).
    pub jobs: usize,
}

impl Default for FuzzSettings {
    fn default() -> Self {
        Self {
            target: Target::Serve,
            cases: 10_000,
            seed: 0,
            first: 0,
            timeout_ms: 1000.0,
            max_control_steps: 10_000,
            jobs: 0,
        }
    }
}

/// How one case ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every answer was a plan or a clear error; `plans` of them were plans.
    Ok {
        /// Answers that were plans (a valid scenario that ran counts as one).
        plans: usize,
        /// Answers that were errors.
        errors: usize,
    },
    /// A property failed.
    Violation(String),
    /// The work the input asks for exceeds the bound.
    WorkBound(String),
    /// It panicked.
    Panic(String),
}

/// The outcome of a fuzzing run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FuzzReport {
    /// The target.
    pub target: Target,
    /// The seed.
    pub seed: u64,
    /// Cases run.
    pub cases: u64,
    /// Answers that were plans.
    pub plans: u64,
    /// Answers that were errors.
    pub errors: u64,
    /// Cases that panicked.
    pub panics: u64,
    /// Cases slower than the time limit or over the work bound.
    pub timeouts: u64,
    /// Cases with an answer that broke a property (non-finite number, error naming nothing).
    pub violations: u64,
    /// The slowest case's time \[ms\].
    pub slowest_ms: f64,
    /// The slowest case's index.
    pub slowest_case: u64,
    /// Failures (index and what): panics and violations first seen, a few overruns.
    pub failures: Vec<(u64, String)>,
}

impl FuzzReport {
    /// One line of counts, the slowest case and `elapsed_s`, for progress and the final report.
    pub fn summary_line(&self, elapsed_s: f64) -> String {
        format!(
            "{} (seed {}): {} cases, {} plans, {} errors, {} panics, {} timeouts, {} violations, slowest case {} ({:.1} ms), {:.0} s",
            self.target.name(),
            self.seed,
            self.cases,
            self.plans,
            self.errors,
            self.panics,
            self.timeouts,
            self.violations,
            self.slowest_case,
            self.slowest_ms,
            elapsed_s
        )
    }
}

/// Runs `settings.cases` cases; `progress(&so_far)` is called after every 1000 cases with
/// the totals so far (so a long run that is stopped still has its figures).
pub fn run_fuzz(settings: &FuzzSettings, progress: &(dyn Fn(&FuzzReport) + Sync)) -> FuzzReport {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.jobs)
        .build()
        .expect("a thread pool");
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let total = Mutex::new(empty_report(settings));
    let chunk = 1000u64;
    let chunks = settings.cases.div_ceil(chunk);
    pool.install(|| {
        (0..chunks).into_par_iter().for_each(|c| {
            let mut r = empty_report(settings);
            let (lo, hi) = (c * chunk, ((c + 1) * chunk).min(settings.cases));
            let (lo, hi) = (settings.first + lo, settings.first + hi);
            for i in lo..hi {
                let (verdict, ms) = timed_ms(|| run_case(settings, i));
                record(&mut r, i, verdict, ms, settings.timeout_ms);
            }
            let snapshot = {
                let mut t = total.lock().unwrap_or_else(|e| e.into_inner());
                merge(&mut t, r);
                t.clone()
            };
            progress(&snapshot);
        })
    });
    std::panic::set_hook(hook);
    let mut t = total.into_inner().unwrap_or_else(|e| e.into_inner());
    t.failures.sort_by_key(|f| f.0);
    t
}

fn merge(total: &mut FuzzReport, p: FuzzReport) {
    total.cases += p.cases;
    total.plans += p.plans;
    total.errors += p.errors;
    total.panics += p.panics;
    total.timeouts += p.timeouts;
    total.violations += p.violations;
    if p.slowest_ms > total.slowest_ms {
        total.slowest_ms = p.slowest_ms;
        total.slowest_case = p.slowest_case;
    }
    for f in p.failures {
        let overrun = f.1.starts_with("took ") || f.1.starts_with("valid scenario asks");
        if total.failures.len() < if overrun { 20 } else { 60 } {
            total.failures.push(f);
        }
    }
}

fn empty_report(s: &FuzzSettings) -> FuzzReport {
    FuzzReport {
        target: s.target,
        seed: s.seed,
        cases: 0,
        plans: 0,
        errors: 0,
        panics: 0,
        timeouts: 0,
        violations: 0,
        slowest_ms: 0.0,
        slowest_case: 0,
        failures: Vec::new(),
    }
}

fn record(r: &mut FuzzReport, i: u64, v: Verdict, ms: f64, timeout_ms: f64) {
    r.cases += 1;
    if ms > r.slowest_ms {
        r.slowest_ms = ms;
        r.slowest_case = i;
    }
    // Panics and violations are always listed (up to 20 of each kind in a chunk), time and
    // work overruns only the first few, so that a rare panic is not hidden behind them.
    let fail = |r: &mut FuzzReport, what: String| {
        let overrun = what.starts_with("took ") || what.starts_with("valid scenario asks");
        let overruns = r
            .failures
            .iter()
            .filter(|f| f.1.starts_with("took ") || f.1.starts_with("valid scenario asks"))
            .count();
        if (overrun && overruns < 3) || (!overrun && r.failures.len() < 40) {
            r.failures.push((i, what));
        }
    };
    match v {
        Verdict::Ok { plans, errors } => {
            r.plans += plans as u64;
            r.errors += errors as u64;
            if ms > timeout_ms {
                r.timeouts += 1;
                fail(r, format!("took {ms:.1} ms (limit {timeout_ms} ms)"));
            }
        }
        Verdict::WorkBound(m) => {
            r.timeouts += 1;
            fail(r, m);
        }
        Verdict::Violation(m) => {
            r.violations += 1;
            fail(r, m);
        }
        Verdict::Panic(m) => {
            r.panics += 1;
            fail(r, format!("panic: {m}"));
        }
    }
}

/// Runs `f` and returns its result with the CPU time of this thread it took \[ms\]: a
/// loaded machine does not make a case slow (the wall clock where the platform gives no
/// thread CPU time).
fn timed_ms<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let wall = Instant::now();
    let cpu = cpu_time::ThreadTime::try_now().ok();
    let out = f();
    let ms = cpu
        .and_then(|c| c.try_elapsed().ok())
        .unwrap_or_else(|| wall.elapsed())
        .as_secs_f64()
        * 1e3;
    (out, ms)
}

/// Runs case `index` of `settings` (catching panics).
pub fn run_case(settings: &FuzzSettings, index: u64) -> Verdict {
    let result = catch_unwind(AssertUnwindSafe(|| match settings.target {
        Target::Serve => check_serve(&serve_case(settings.seed, index)),
        Target::Scenario => {
            let (text, json) = scenario_case(settings.seed, index);
            check_scenario(&text, json, settings.max_control_steps)
        }
        Target::Faults => {
            let (text, json) = faults_case(settings.seed, index);
            check_scenario(&text, json, settings.max_control_steps)
        }
    }));
    result.unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".into());
        Verdict::Panic(msg)
    })
}

fn case_rng(seed: u64, index: u64) -> SplitMix64 {
    let mut r = SplitMix64(seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    r.next_u64();
    r
}

fn below(rng: &mut SplitMix64, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

fn chance(rng: &mut SplitMix64, p: f64) -> bool {
    rng.uniform(0.0, 1.0) < p
}

/// Numbers a mutation puts in place of a value.
fn extreme(rng: &mut SplitMix64) -> Value {
    const X: [f64; 16] = [
        0.0,
        -0.0,
        -1.0,
        1.0,
        1e308,
        -1e308,
        5e-324,
        1e15,
        -1e15,
        45.000_000_1,
        100.0,
        -100.0,
        0.5,
        30.0,
        1e-9,
        4e9,
    ];
    match below(rng, 4) {
        0 => json!(X[below(rng, X.len())]),
        1 => json!(rng.uniform(-1e6, 1e6)),
        2 => json!(rng.next_u64()),
        _ => json!(rng.uniform(-50.0, 50.0)),
    }
}

/// A value of the wrong type.
fn wrong_type(rng: &mut SplitMix64) -> Value {
    match below(rng, 6) {
        0 => json!("x"),
        1 => json!(true),
        2 => Value::Null,
        3 => json!([]),
        4 => json!({}),
        _ => json!([1.0, 2.0]),
    }
}

/// A valid request: 1–4 lanes, the ego in one of them, up to 40 vehicles.
pub fn valid_request(rng: &mut SplitMix64, t: f64) -> Value {
    let lanes = 1 + below(rng, 4).min(below(rng, 4));
    let width = rng.uniform(3.0, 4.5);
    let lane_list: Vec<Value> = (0..lanes)
        .map(|i| json!({"center": width * (i as f64 + 0.5), "width": width}))
        .collect();
    let ego_lane = below(rng, lanes);
    let y = |lane: usize| width * (lane as f64 + 0.5);
    let count = below(rng, 41);
    let vehicles: Vec<Value> = (0..count)
        .map(|i| {
            json!({
                "id": i as u64 + 1,
                "x": rng.uniform(-150.0, 300.0),
                "y": y(below(rng, lanes)) + rng.uniform(-0.5, 0.5),
                "heading": rng.uniform(-0.05, 0.05),
                "speed": rng.uniform(0.0, 40.0),
                "length": 4.8,
                "width": 1.9
            })
        })
        .collect();
    json!({
        "t": t,
        "reset": chance(rng, 0.1),
        "road": {"lanes": lane_list},
        "ego": {
            "x": 0.0, "y": y(ego_lane) + rng.uniform(-0.3, 0.3),
            "heading": rng.uniform(-0.05, 0.05),
            "vx": rng.uniform(0.0, 45.0), "vy": rng.uniform(-0.3, 0.3),
            "yaw_rate": rng.uniform(-0.05, 0.05), "steer": rng.uniform(-0.02, 0.02),
            "accel": rng.uniform(-2.0, 2.0)
        },
        "vehicles": vehicles,
        "desired_speed": rng.uniform(1.0, 45.0),
        "target_lane": if chance(rng, 0.3) { json!(below(rng, lanes)) } else { Value::Null }
    })
}

/// Paths to every leaf of `v` (object keys and array indices).
fn leaves(v: &Value, path: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                path.push(PathStep::Key(k.clone()));
                leaves(x, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(PathStep::Index(i));
                leaves(x, path, out);
                path.pop();
            }
        }
        _ => out.push(path.clone()),
    }
}

#[derive(Debug, Clone)]
enum PathStep {
    Key(String),
    Index(usize),
}

fn at<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    let mut cur = v;
    for s in path {
        cur = match s {
            PathStep::Key(k) => cur.get_mut(k.as_str())?,
            PathStep::Index(i) => cur.get_mut(*i)?,
        };
    }
    Some(cur)
}

/// One structural mutation of `v`.
fn mutate(rng: &mut SplitMix64, v: &mut Value) {
    let mut all = Vec::new();
    leaves(v, &mut Vec::new(), &mut all);
    let pick = |rng: &mut SplitMix64| all.get(below(rng, all.len())).cloned();
    match below(rng, 8) {
        0 | 1 => {
            if let Some(p) = pick(rng) {
                if let Some(x) = at(v, &p) {
                    *x = extreme(rng);
                }
            }
        }
        2 => {
            if let Some(p) = pick(rng) {
                if let Some(x) = at(v, &p) {
                    *x = wrong_type(rng);
                }
            }
        }
        3 => {
            // delete a key
            if let Some(mut p) = pick(rng) {
                let last = p.pop();
                if let (Some(PathStep::Key(k)), Some(Value::Object(m))) = (last, at(v, &p)) {
                    m.remove(&k);
                }
            }
        }
        4 => {
            if let Value::Object(m) = v {
                m.insert(format!("extra{}", below(rng, 3)), extreme(rng));
            }
        }
        5 => {
            // repeat the vehicle list (ids repeated or renumbered)
            if let Some(Value::Array(a)) = v.get_mut("vehicles") {
                // at most about 3000 entries: the input's size, not its content, would
                // dominate beyond that (parsing is linear in it)
                let times = (1 + below(rng, 50)).min(3000 / a.len().max(1)).max(1);
                let renumber = chance(rng, 0.5);
                let base = a.clone();
                for k in 1..times {
                    for (j, x) in base.iter().enumerate() {
                        let mut x = x.clone();
                        if renumber {
                            if let Some(id) = x.get_mut("id") {
                                *id = json!((k * 1000 + j) as u64 + 1);
                            }
                        }
                        a.push(x);
                    }
                }
            }
        }
        6 => {
            // no lanes, or many
            if let Some(Value::Array(a)) = v.pointer_mut("/road/lanes") {
                if chance(rng, 0.5) {
                    a.clear();
                } else {
                    let n = 1 + below(rng, 200);
                    *a = (0..n)
                        .map(|i| json!({"center": 4.0 * i as f64 + 2.0, "width": 4.0}))
                        .collect();
                }
            }
        }
        _ => {
            // the ego onto a vehicle, or everything at one point
            let target = v
                .pointer("/vehicles/0")
                .map(|c| (c["x"].clone(), c["y"].clone()));
            if let (Some((x, y)), Some(e)) = (target, v.get_mut("ego")) {
                e["x"] = x;
                e["y"] = y;
            }
        }
    }
}

/// Tokens a text mutation puts in place of a number: JSON cannot carry non-finite values,
/// so these are what a client sends when it tries.
const BAD_TOKENS: [&str; 12] = [
    "NaN",
    "Infinity",
    "-Infinity",
    "1e999",
    "-1e999",
    "1e-999",
    "nan",
    "00",
    "1.",
    "-",
    "0x10",
    "18446744073709551616",
];

/// One text mutation of `s`.
fn mutate_text(rng: &mut SplitMix64, s: &str) -> String {
    let bytes = s.as_bytes();
    match below(rng, 5) {
        0 | 1 => {
            // a number token replaced
            let starts: Vec<usize> = (0..bytes.len())
                .filter(|&i| {
                    (bytes[i].is_ascii_digit() || bytes[i] == b'-')
                        && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric() && bytes[i - 1] != b'.')
                })
                .collect();
            if starts.is_empty() {
                return s.to_string();
            }
            let i = starts[below(rng, starts.len())];
            let mut j = i + 1;
            while j < bytes.len()
                && (bytes[j].is_ascii_digit()
                    || matches!(bytes[j], b'.' | b'e' | b'E' | b'-' | b'+'))
            {
                j += 1;
            }
            format!(
                "{}{}{}",
                &s[..i],
                BAD_TOKENS[below(rng, BAD_TOKENS.len())],
                &s[j..]
            )
        }
        2 => {
            let cut = below(rng, bytes.len() + 1);
            String::from_utf8_lossy(&bytes[..cut]).into_owned()
        }
        3 => {
            let mut b = bytes.to_vec();
            for _ in 0..1 + below(rng, 4) {
                if !b.is_empty() {
                    let i = below(rng, b.len());
                    b[i] = (rng.next_u64() & 0xFF) as u8;
                }
            }
            String::from_utf8_lossy(&b).into_owned()
        }
        _ => {
            let n = below(rng, 64);
            let b: Vec<u8> = (0..n).map(|_| (rng.next_u64() & 0xFF) as u8).collect();
            String::from_utf8_lossy(&b).into_owned()
        }
    }
}

/// The lines of serve case `index`: one to three requests for a fresh service.
pub fn serve_case(seed: u64, index: u64) -> Vec<String> {
    let mut rng = case_rng(seed, index);
    let lines = 1 + below(&mut rng, 3);
    let mut t = rng.uniform(-10.0, 100.0);
    (0..lines)
        .map(|_| {
            t += if chance(&mut rng, 0.9) { 0.1 } else { -1.0 };
            let mut v = valid_request(&mut rng, t);
            for _ in 0..below(&mut rng, 4) {
                mutate(&mut rng, &mut v);
            }
            let text = v.to_string();
            if chance(&mut rng, 0.3) {
                mutate_text(&mut rng, &text)
            } else {
                text
            }
        })
        .collect()
}

/// Whether an error message names a field or a position of the input.
pub fn names_a_field(msg: &str) -> bool {
    let invalid = msg
        .strip_prefix("invalid ")
        .and_then(|r| r.split_once(" = "))
        .is_some_and(|(field, _)| !field.is_empty());
    let positioned = msg.contains(" at line ") && msg.contains(" column ");
    let named = msg.contains('`') || msg.contains("road.lanes") || msg.contains("vehicles[");
    !msg.trim().is_empty() && (invalid || positioned || named || msg.starts_with("invalid road:"))
}

/// Every number finite and no `null`: `Err(path)` of the first that is not.
fn all_finite(v: &Value, path: &str) -> Result<(), String> {
    match v {
        Value::Null => Err(format!("{path} is null")),
        Value::Number(n) => match n.as_f64() {
            Some(x) if x.is_finite() => Ok(()),
            _ => Err(format!("{path} = {n} is not finite")),
        },
        Value::Array(a) => a
            .iter()
            .enumerate()
            .try_for_each(|(i, x)| all_finite(x, &format!("{path}[{i}]"))),
        Value::Object(m) => m
            .iter()
            .try_for_each(|(k, x)| all_finite(x, &format!("{path}.{k}"))),
        _ => Ok(()),
    }
}

/// Checks one answer line of the service to `request`.
pub fn check_answer(request: &str, answer: &str) -> Result<bool, String> {
    let v: Value =
        serde_json::from_str(answer).map_err(|e| format!("answer is not JSON ({e}): {answer}"))?;
    let Value::Object(m) = &v else {
        return Err(format!("answer is not an object: {answer}"));
    };
    if let Some(e) = m.get("error") {
        let msg = e.as_str().ok_or("error is not a string")?;
        if !names_a_field(msg) {
            return Err(format!("error names no field: {msg}"));
        }
        return Ok(false);
    }
    all_finite(&v, "response")?;
    let status = m.get("status").and_then(Value::as_str).unwrap_or("");
    if !matches!(status, "optimal" | "approximate" | "fallback") {
        return Err(format!("status {status:?}"));
    }
    let n = PlannerSettings::default().formulation.n;
    let traj = m
        .get("trajectory")
        .and_then(Value::as_array)
        .ok_or("no trajectory")?;
    if traj.len() != n + 1 {
        return Err(format!("trajectory of {} points", traj.len()));
    }
    let req: Value = serde_json::from_str(request).map_err(|e| format!("{e}"))?;
    let lanes = req
        .pointer("/road/lanes")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    let considered = m
        .get("vehicles_considered")
        .and_then(Value::as_u64)
        .ok_or("no vehicles_considered")? as usize;
    if considered > MAX_VEHICLES_PER_LANE * lanes {
        return Err(format!(
            "{considered} vehicles considered on {lanes} lanes (cap {MAX_VEHICLES_PER_LANE} per lane)"
        ));
    }
    let target = m
        .get("target_lane")
        .and_then(Value::as_u64)
        .ok_or("no target_lane")? as usize;
    if target >= lanes {
        return Err(format!("target_lane {target} on {lanes} lanes"));
    }
    Ok(true)
}

/// Runs the lines of one serve case through a fresh service and checks every answer.
pub fn check_serve(lines: &[String]) -> Verdict {
    let mut service = match Service::new(VehicleParams::default(), PlannerSettings::default()) {
        Ok(s) => s,
        Err(e) => return Verdict::Violation(format!("service: {e}")),
    };
    let (mut plans, mut errors) = (0, 0);
    for (k, line) in lines.iter().enumerate() {
        let answer = service.handle_line(line);
        if answer.contains('\n') {
            return Verdict::Violation(format!("line {k}: the answer spans lines"));
        }
        match check_answer(line, &answer) {
            Ok(true) => plans += 1,
            Ok(false) => errors += 1,
            Err(e) => return Verdict::Violation(format!("line {k}: {e}")),
        }
    }
    Verdict::Ok { plans, errors }
}

/// The text of scenario case `index` and whether it is JSON (else TOML).
pub fn scenario_case(seed: u64, index: u64) -> (String, bool) {
    let mut rng = case_rng(seed, index);
    let base = match below(&mut rng, 3) {
        0 => Scenario::s1(),
        1 => {
            let mut s = Scenario::e2(rng.next_u64() % 1000);
            s.vehicles.truncate(below(&mut rng, 12));
            s
        }
        _ => {
            let mut s = Scenario::s1();
            s.vehicles.clear();
            s.traffic.mobil = chance(&mut rng, 0.5);
            s
        }
    };
    let mut v = serde_json::to_value(&base).unwrap_or(Value::Null);
    // scenario-specific knobs as well as the generic mutations
    for _ in 0..below(&mut rng, 4) {
        if chance(&mut rng, 0.4) {
            let key = [
                "step_s",
                "control_step_s",
                "replan_period_s",
                "perception_ahead_m",
                "perception_behind_m",
                "mu",
            ][below(&mut rng, 6)];
            let val = extreme(&mut rng);
            if let Some(Value::Object(m)) = v.get_mut("sim") {
                m.insert(key.into(), val);
            }
        } else if chance(&mut rng, 0.2) {
            if let Some(Value::Object(m)) = v.get_mut("sim") {
                m.insert(
                    "tyre".into(),
                    json!(["linear", "fiala", "x"][below(&mut rng, 3)]),
                );
            }
        } else {
            mutate(&mut rng, &mut v);
        }
    }
    let json_form = chance(&mut rng, 0.5);
    let text = if json_form {
        v.to_string()
    } else {
        toml::to_string(&v).unwrap_or_else(|_| v.to_string())
    };
    let text = if chance(&mut rng, 0.3) {
        mutate_text(&mut rng, &text)
    } else {
        text
    };
    (text, json_form)
}

/// The text of faults case `index` and whether it is JSON (else TOML): a scenario with every
/// fault on (random parameters, the cut-in and the braking leader within the first
/// [`SCENARIO_RUN_S`]), its `[faults]` fields and the rest mutated.
pub fn faults_case(seed: u64, index: u64) -> (String, bool) {
    let mut rng = case_rng(seed ^ 0xFA17_5000_0000_0000, index);
    let mut base = if chance(&mut rng, 0.5) {
        Scenario::s1()
    } else {
        let mut s = Scenario::e2(rng.next_u64() % 1000);
        s.vehicles.truncate(below(&mut rng, 12));
        s
    };
    base.faults = crate::sim::faults::FaultSpec::from_presets("all").unwrap_or_default();
    base.faults.seed = rng.next_u64() >> 11;
    let when = rng.uniform(0.0, SCENARIO_RUN_S);
    if let Some(c) = base.faults.cut_in.as_mut() {
        c.t_s = when;
    }
    if let Some(b) = base.faults.leader_brake.as_mut() {
        b.t_s = when;
    }
    if let Some(p) = base.faults.phantom.as_mut() {
        p.probability = rng.uniform(0.0, 1.0);
    }
    if let Some(d) = base.faults.dropout.as_mut() {
        d.probability = rng.uniform(0.0, 1.0);
    }
    let mut v = serde_json::to_value(&base).unwrap_or(Value::Null);
    for _ in 0..below(&mut rng, 4) {
        if chance(&mut rng, 0.6) {
            let Some(Value::Object(f)) = v.get_mut("faults") else {
                break;
            };
            let keys: Vec<String> = f.keys().cloned().collect();
            let Some(key) = keys.get(below(&mut rng, keys.len())).cloned() else {
                break;
            };
            match f.get_mut(&key) {
                Some(Value::Object(table)) => {
                    let fields: Vec<String> = table.keys().cloned().collect();
                    if let Some(field) = fields.get(below(&mut rng, fields.len())) {
                        table.insert(field.clone(), extreme(&mut rng));
                    }
                }
                Some(x) => *x = extreme(&mut rng),
                None => {}
            }
        } else {
            mutate(&mut rng, &mut v);
        }
    }
    let json_form = chance(&mut rng, 0.5);
    let text = if json_form {
        v.to_string()
    } else {
        toml::to_string(&v).unwrap_or_else(|_| v.to_string())
    };
    let text = if chance(&mut rng, 0.2) {
        mutate_text(&mut rng, &text)
    } else {
        text
    };
    (text, json_form)
}

/// Parses, validates and (when valid) briefly runs one scenario text.
pub fn check_scenario(text: &str, json: bool, max_control_steps: u64) -> Verdict {
    let parsed = if json {
        Scenario::from_json(text)
    } else {
        Scenario::from_toml(text)
    };
    let mut s = match parsed {
        Ok(s) => s,
        Err(e) => {
            let msg = e.to_string();
            let named = names_a_field(&msg)
                || msg.contains("TOML parse error")
                || msg.contains("overlaps")
                || msg.contains("missing field")
                || msg.contains("unknown field")
                || msg.contains("unknown variant");
            return if named {
                Verdict::Ok {
                    plans: 0,
                    errors: 1,
                }
            } else {
                Verdict::Violation(format!("error names no field: {msg}"))
            };
        }
    };
    let run_s = s.duration_s.min(SCENARIO_RUN_S);
    let steps = (run_s / s.sim.control_step_s).ceil();
    if steps > max_control_steps as f64 {
        return Verdict::WorkBound(format!(
            "valid scenario asks for {steps:.3e} plant steps in {run_s} s (sim.step_s = {}, sim.control_step_s = {})",
            s.sim.step_s, s.sim.control_step_s
        ));
    }
    s.duration_s = run_s;
    let opts = RunOptions {
        trace: false,
        ..RunOptions::default()
    };
    match run(&s, &opts, &mut |_| {}) {
        Ok(r) => {
            let m = serde_json::to_value(&r.metrics).unwrap_or(Value::Null);
            let mut check = m.clone();
            // optional metrics are null when there was nothing to measure
            strip_nulls(&mut check);
            match all_finite(&check, "metrics") {
                Ok(()) => Verdict::Ok {
                    plans: 1,
                    errors: 0,
                },
                Err(e) => Verdict::Violation(e),
            }
        }
        Err(e) => Verdict::Violation(format!("a valid scenario failed to run: {e}")),
    }
}

/// Removes the null members of every object in `v`.
fn strip_nulls(v: &mut Value) {
    if let Value::Object(o) = v {
        o.retain(|_, x| !x.is_null());
        o.values_mut().for_each(strip_nulls);
    }
}

/// The case's input as one would save it to replay it alone.
pub fn case_input(settings: &FuzzSettings, index: u64) -> String {
    match settings.target {
        Target::Serve => serve_case(settings.seed, index).join("\n"),
        Target::Scenario => scenario_case(settings.seed, index).0,
        Target::Faults => faults_case(settings.seed, index).0,
    }
}

#[cfg(test)]
mod tests {
    /// Waiting takes no CPU time: a case on a loaded machine is not made slow by the wait.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_case_is_timed_by_its_cpu_time_not_the_wall_clock() {
        let ((), ms) =
            super::timed_ms(|| std::thread::sleep(std::time::Duration::from_millis(300)));
        assert!(ms < 150.0, "a 300 ms sleep took {ms} ms of CPU time");
        let (sum, ms) =
            super::timed_ms(|| (0..20_000_000u64).fold(0u64, |a, b| a ^ b.wrapping_mul(b)));
        assert!(sum != 1 && ms > 0.0, "work took no CPU time: {ms} ms");
    }
}
