//! The Python module `iaplan._iaplan`: the planning service of SPEC §10 (the same
//! `iaplan::service` types and code as `iaplan plan` and `iaplan serve`), one closed-loop run,
//! E2 batches and their aggregate, and the simulator's traffic for clients that drive the
//! service themselves. The package `iaplan` (python/iaplan/) re-exports everything here.
//!
//! Dicts cross the boundary through serde: a request dict is deserialised into
//! `iaplan::service::Request` (the type `iaplan serve` parses its lines into) with the path of
//! a field that has the wrong type in the error; a response is serialised exactly as the
//! command line prints it (through `serde_json::Value`, so a value JSON cannot hold becomes
//! `None`, as `json.loads` of the command's output gives). The GIL is released while planning
//! and simulating.

use std::sync::Mutex;

use iaplan::formulation::CollisionMode;
use iaplan::planner::PlannerSettings;
use iaplan::service::{Request, Response, Service as CoreService, VehicleMsg};
use iaplan::sim::batch::{aggregate as core_aggregate, merge_seed_runs, run_seed_list_with};
use iaplan::sim::metrics::Metrics;
use iaplan::sim::run::{ia_planner, run as core_run, RunOptions};
use iaplan::sim::scenario::Scenario;
use iaplan::sim::traffic::{EgoBody, Traffic as CoreTraffic};
use iaplan::vehicle::VehicleParams;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyRange, PyString};
use serde::de::DeserializeOwned;
use serde::Serialize;

create_exception!(
    _iaplan,
    RequestError,
    PyValueError,
    "A planning request the service cannot use; the message names the field and its value."
);
create_exception!(
    _iaplan,
    SettingsError,
    PyValueError,
    "Planner settings out of range or unknown; the message names the key."
);
create_exception!(
    _iaplan,
    ScenarioError,
    PyValueError,
    "A scenario that does not parse or validate; the message names the field."
);
create_exception!(
    _iaplan,
    SimError,
    PyRuntimeError,
    "A closed-loop run that could not be done."
);

/// Python object -> `T` through serde, the error naming the path of the offending field.
fn from_py<T: DeserializeOwned>(obj: &Bound<'_, PyAny>) -> Result<T, String> {
    let mut de = pythonize::Depythonizer::from_object(obj);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." || path.is_empty() {
            e.into_inner().to_string()
        } else {
            format!("{path}: {}", e.into_inner())
        }
    })
}

/// `prefix` and a [`from_py`] message joined: `ego` + `.x: …` or `ego: …`.
fn prefixed(prefix: &str, m: &str) -> String {
    if m.starts_with('[') || m.starts_with('.') {
        format!("{prefix}{m}")
    } else {
        format!("{prefix}: {m}")
    }
}

/// `T` -> Python object, as `json.loads` of its JSON text would give it.
fn to_py<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(value)
        .map_err(|e| PyRuntimeError::new_err(format!("cannot encode: {e}")))?;
    pythonize::pythonize(py, &v).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Planner settings from the keys a Python user may set (`None`: the defaults).
fn settings_from(settings: Option<&Bound<'_, PyDict>>) -> PyResult<PlannerSettings> {
    let mut s = PlannerSettings::default();
    let Some(d) = settings else {
        return Ok(s);
    };
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| SettingsError::new_err(format!("settings key {k}: must be a string")))?;
        let float = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
            v.extract::<f64>().map_err(|_| {
                SettingsError::new_err(format!("settings[{key:?}] = {v}: must be a number"))
            })
        };
        let count = |v: &Bound<'_, PyAny>| -> PyResult<usize> {
            v.extract::<usize>().map_err(|_| {
                SettingsError::new_err(format!(
                    "settings[{key:?}] = {v}: must be a non-negative integer"
                ))
            })
        };
        match key.as_str() {
            "horizon_steps" => s.formulation.n = count(&v)?,
            "dt" => s.formulation.dt = float(&v)?,
            "max_iter" => s.solver.max_iter = count(&v)?,
            "cold_max_iter" => s.cold_solver.max_iter = count(&v)?,
            "collision_mode" => {
                let m: String = v.extract().unwrap_or_default();
                s.formulation.collision_mode = match m.as_str() {
                    "instantaneous" => CollisionMode::Instantaneous,
                    "swept" => CollisionMode::Swept,
                    _ => {
                        return Err(SettingsError::new_err(format!(
                            "settings[\"collision_mode\"] = {v}: must be \"instantaneous\" or \"swept\""
                        )))
                    }
                }
            }
            "followers_yield" => {
                s.followers_yield = v.extract::<bool>().map_err(|_| {
                    SettingsError::new_err(format!(
                        "settings[\"followers_yield\"] = {v}: must be a bool"
                    ))
                })?
            }
            "limit_tolerance" => s.limit_tolerance = float(&v)?,
            "near_horizon_s" => s.near_horizon_s = float(&v)?,
            "soft_tolerance" => s.soft_tolerance = float(&v)?,
            "max_position_sigma" => s.max_position_sigma = float(&v)?,
            "max_lateral_sigma" => s.max_lateral_sigma = float(&v)?,
            other => {
                return Err(SettingsError::new_err(format!(
                    "unknown settings key {other:?}; known: {}",
                    SETTINGS_KEYS.join(", ")
                )))
            }
        }
    }
    Ok(s)
}

const SETTINGS_KEYS: [&str; 11] = [
    "horizon_steps",
    "dt",
    "max_iter",
    "cold_max_iter",
    "collision_mode",
    "followers_yield",
    "limit_tolerance",
    "near_horizon_s",
    "soft_tolerance",
    "max_position_sigma",
    "max_lateral_sigma",
];

fn new_service(settings: &PlannerSettings) -> PyResult<CoreService> {
    CoreService::new(VehicleParams::default(), settings.clone())
        .map_err(|e| SettingsError::new_err(e.to_string()))
}

fn request_from(obj: &Bound<'_, PyAny>) -> PyResult<Request> {
    if !obj.is_instance_of::<PyDict>() {
        return Err(PyTypeError::new_err(format!(
            "a request is a dict (SPEC §10), not {}",
            obj.get_type().name()?
        )));
    }
    from_py::<Request>(obj).map_err(|m| RequestError::new_err(format!("malformed request: {m}")))
}

/// Answers `req` with `service` with the GIL released.
fn answer(py: Python<'_>, service: &Mutex<CoreService>, req: &Request) -> PyResult<Response> {
    py.detach(|| {
        let mut s = service.lock().unwrap_or_else(|p| p.into_inner());
        s.handle(req)
    })
    .map_err(|e| RequestError::new_err(e.to_string()))
}

fn answer_json(py: Python<'_>, service: &Mutex<CoreService>, text: &str) -> PyResult<String> {
    let req = Request::parse(text).map_err(|e| RequestError::new_err(e.to_string()))?;
    let resp = answer(py, service, &req)?;
    serde_json::to_string(&resp).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// One scene, one plan: each request is planned on its own, as `iaplan plan` does (no
/// history: vehicles are predicted at constant velocity; no warm start).
///
/// `settings` is `None` (the defaults) or a dict with any of the keys `horizon_steps`, `dt`,
/// `max_iter`, `cold_max_iter`, `collision_mode` (`"instantaneous"` | `"swept"`),
/// `followers_yield`, `limit_tolerance`, `near_horizon_s`, `soft_tolerance`,
/// `max_position_sigma`, `max_lateral_sigma`.
#[pyclass(module = "iaplan")]
struct Planner {
    settings: PlannerSettings,
}

#[pymethods]
impl Planner {
    #[new]
    #[pyo3(signature = (settings=None))]
    fn new(settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let settings = settings_from(settings)?;
        new_service(&settings)?;
        Ok(Self { settings })
    }

    /// Plans one SPEC §10 request (a dict) and returns the response dict. Raises
    /// `RequestError` naming the field for a request it cannot use.
    fn plan<'py>(
        &self,
        py: Python<'py>,
        request: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let req = request_from(request)?;
        let service = Mutex::new(new_service(&self.settings)?);
        to_py(py, &answer(py, &service, &req)?)
    }

    /// Plans one request given as JSON text and returns the response line (no newline),
    /// byte for byte what `iaplan plan` prints.
    fn plan_json(&self, py: Python<'_>, request: &str) -> PyResult<String> {
        let service = Mutex::new(new_service(&self.settings)?);
        answer_json(py, &service, request)
    }

    fn __repr__(&self) -> String {
        "iaplan.Planner()".into()
    }
}

/// The planning service of `iaplan serve`: keeps, per episode, each vehicle's observed
/// history (for the Gaussian-process prediction), the warm start and the held lane.
/// `"reset": true`, a `t` that does not increase, or another ego size start a new episode.
#[pyclass(module = "iaplan")]
struct Service {
    settings: PlannerSettings,
    inner: Mutex<CoreService>,
}

#[pymethods]
impl Service {
    #[new]
    #[pyo3(signature = (settings=None))]
    fn new(settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let settings = settings_from(settings)?;
        let inner = Mutex::new(new_service(&settings)?);
        Ok(Self { settings, inner })
    }

    /// Plans one request of the episode (a dict) and returns the response dict.
    fn plan<'py>(
        &self,
        py: Python<'py>,
        request: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let req = request_from(request)?;
        to_py(py, &answer(py, &self.inner, &req)?)
    }

    /// Plans one request given as JSON text; returns the response line.
    fn plan_json(&self, py: Python<'_>, request: &str) -> PyResult<String> {
        answer_json(py, &self.inner, request)
    }

    /// One line of the protocol, answered as `iaplan serve` answers it: the response line or
    /// an `{"error": "..."}` line (never raises for bad input).
    fn handle_line(&self, py: Python<'_>, line: &str) -> String {
        py.detach(|| {
            let mut s = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            s.handle_line(line)
        })
    }

    /// Drops all episode state (as `"reset": true` does).
    fn reset(&self) -> PyResult<()> {
        let fresh = new_service(&self.settings)?;
        *self.inner.lock().unwrap_or_else(|p| p.into_inner()) = fresh;
        Ok(())
    }

    fn __repr__(&self) -> String {
        "iaplan.Service()".into()
    }
}

fn scenario_from(obj: &Bound<'_, PyAny>) -> PyResult<Scenario> {
    if obj.is_instance_of::<PyDict>() {
        let v: serde_json::Value = from_py(obj).map_err(ScenarioError::new_err)?;
        return Scenario::from_json(&v.to_string())
            .map_err(|e| ScenarioError::new_err(e.to_string()));
    }
    let path: std::path::PathBuf = obj.extract().map_err(|_| {
        PyTypeError::new_err("a scenario is a dict or the path of a .toml/.json scenario file")
    })?;
    Scenario::load(&path).map_err(|e| ScenarioError::new_err(e.to_string()))
}

/// Runs one scenario in closed loop (as `iaplan sim` does) and returns its summary: every
/// SPEC §8 metric, the dict `iaplan sim --json` prints. `scenario` is a dict in the scenario
/// file's format or the path of a `.toml`/`.json` file.
#[pyfunction]
fn run<'py>(py: Python<'py>, scenario: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let s = scenario_from(scenario)?;
    let opts = RunOptions {
        trace: false,
        ..RunOptions::default()
    };
    let r = py
        .detach(|| core_run(&s, &opts, &mut |_| {}))
        .map_err(|e| SimError::new_err(e.to_string()))?;
    to_py(py, &r.metrics)
}

/// Seeds from a `range` (step 1: one batch) or an iterable of ints.
fn seed_list(seeds: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
    let v: Vec<u64> = if let Ok(r) = seeds.cast::<PyRange>() {
        let (start, stop, step): (i64, i64, i64) = (
            r.getattr("start")?.extract()?,
            r.getattr("stop")?.extract()?,
            r.getattr("step")?.extract()?,
        );
        if start < 0 || step <= 0 {
            return Err(PyValueError::new_err(format!(
                "seeds = range({start}, {stop}, {step}): seeds are non-negative and ascending"
            )));
        }
        (start..stop.max(start))
            .step_by(step as usize)
            .map(|s| s as u64)
            .collect()
    } else if seeds.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(
            "seeds: a range or a list of ints, not a string",
        ));
    } else {
        seeds
            .try_iter()?
            .map(|s| {
                s.and_then(|s| s.extract::<u64>()).map_err(|_| {
                    PyValueError::new_err("seeds: every seed must be a non-negative int")
                })
            })
            .collect::<PyResult<_>>()?
    };
    if v.is_empty() {
        return Err(PyValueError::new_err("seeds: no seed given"));
    }
    if v.len() > 10_000 {
        return Err(PyValueError::new_err("seeds: at most 10000 seeds"));
    }
    Ok(v)
}

/// The paper's E2 (3000 m, 40 cars) over `seeds` in closed loop with the IA planner, as
/// `iaplan e2` runs it; returns one summary dict per seed, in the order given. `jobs` runs
/// at most that many at a time (0 = one per core).
#[pyfunction]
#[pyo3(signature = (seeds, jobs=0))]
fn e2<'py>(py: Python<'py>, seeds: &Bound<'py, PyAny>, jobs: usize) -> PyResult<Bound<'py, PyAny>> {
    let seeds = seed_list(seeds)?;
    let opts = RunOptions::default();
    let metrics = py
        .detach(|| run_seed_list_with(&ia_planner, &seeds, &Scenario::e2, &opts, jobs, &|_, _| {}))
        .map_err(|e| SimError::new_err(e.to_string()))?;
    to_py(py, &metrics)
}

/// The aggregate `iaplan e2 --json` prints for these per-seed summaries (one entry of its
/// `planners` list): per metric the mean over seeds and the worst seed's value. The
/// summaries are taken in seed order whatever order they come in, so that merged shards give
/// the numbers of one run; a seed given twice is an error.
#[pyfunction]
#[pyo3(signature = (summaries, planner="iaplan"))]
fn aggregate<'py>(
    py: Python<'py>,
    summaries: &Bound<'py, PyAny>,
    planner: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let m: Vec<Metrics> =
        from_py(summaries).map_err(|e| PyValueError::new_err(prefixed("summaries", &e)))?;
    // One part per summary: the library's merge puts them in seed order and refuses a seed
    // given twice, as `iaplan merge` does.
    let m = merge_seed_runs(m.into_iter().map(|x| vec![x]).collect())
        .map_err(|d| PyValueError::new_err(format!("summaries: seed {} appears twice", d.seed)))?;
    to_py(py, &core_aggregate(planner, &m))
}

/// A built-in scenario as a dict in the scenario file's format: `"s1"` or `"e2"` (seeded).
#[pyfunction]
#[pyo3(signature = (name, seed=0))]
fn scenario<'py>(py: Python<'py>, name: &str, seed: u64) -> PyResult<Bound<'py, PyAny>> {
    let s = match name {
        "s1" => Scenario::s1(),
        "e2" => Scenario::e2(seed),
        other => {
            return Err(PyValueError::new_err(format!(
                "scenario {other:?}: built-in ones are \"s1\" and \"e2\""
            )))
        }
    };
    to_py(py, &s)
}

/// S1 as a SPEC §10 request: what `iaplan plan --s1` prints.
#[pyfunction]
fn s1_request(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    let p = VehicleParams::default();
    let req = Request::from_snapshot(&iaplan::scene::scenarios::s1(&p), &p);
    to_py(py, &req)
}

fn vehicle_msg(v: &iaplan::scene::ObservedVehicle) -> VehicleMsg {
    VehicleMsg {
        id: v.id,
        x: v.x,
        y: v.y,
        heading: v.heading,
        speed: v.speed,
        length: v.length,
        width: v.width,
    }
}

/// The simulator's traffic of a scenario (IDM following, the ego included, optional MOBIL),
/// for a client that drives the service with its own ego model. Vehicles come back in the
/// request's `vehicles` format.
#[pyclass(module = "iaplan")]
struct Traffic {
    inner: CoreTraffic,
}

#[derive(serde::Deserialize)]
struct EgoArg {
    x: f64,
    y: f64,
    heading: f64,
    speed: f64,
    length: f64,
    width: f64,
}

#[pymethods]
impl Traffic {
    /// Traffic at t = 0 of `scenario` (a dict or a path, as for `run`).
    #[new]
    fn new(scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self {
            inner: CoreTraffic::new(&scenario_from(scenario)?),
        })
    }

    /// The vehicles within `[x - behind, x + ahead]`, in id order.
    #[pyo3(signature = (x, ahead=300.0, behind=100.0))]
    fn observe<'py>(
        &self,
        py: Python<'py>,
        x: f64,
        ahead: f64,
        behind: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<VehicleMsg> = self
            .inner
            .observe(x, ahead, behind)
            .iter()
            .map(vehicle_msg)
            .collect();
        to_py(py, &v)
    }

    /// Advances by `dt` from time `t` with the ego (a dict `x, y, heading, speed, length,
    /// width`, rectangle centre) as the cars behind it see it.
    fn step(&mut self, t: f64, dt: f64, ego: &Bound<'_, PyAny>) -> PyResult<()> {
        let e: EgoArg = from_py(ego).map_err(|m| PyValueError::new_err(prefixed("ego", &m)))?;
        let body = EgoBody {
            rect: iaplan::geometry::Rect {
                cx: e.x,
                cy: e.y,
                heading: e.heading,
                length: e.length,
                width: e.width,
            },
            speed: e.speed,
        };
        self.inner.step(t, dt, &body);
        Ok(())
    }

    /// Every car still on the road.
    #[getter]
    fn cars<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<VehicleMsg> = self
            .inner
            .cars
            .iter()
            .map(|c| vehicle_msg(&c.observed()))
            .collect();
        to_py(py, &v)
    }
}

/// The IA Planner from Python.
#[pymodule]
fn _iaplan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Planner>()?;
    m.add_class::<Service>()?;
    m.add_class::<Traffic>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(e2, m)?)?;
    m.add_function(wrap_pyfunction!(aggregate, m)?)?;
    m.add_function(wrap_pyfunction!(scenario, m)?)?;
    m.add_function(wrap_pyfunction!(s1_request, m)?)?;
    m.add("RequestError", py.get_type::<RequestError>())?;
    m.add("SettingsError", py.get_type::<SettingsError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SimError", py.get_type::<SimError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
