//! The soak (`iaplan soak`): many seeded, dense, short closed-loop episodes with random faults,
//! under both traffic models, in parallel; every scene's collisions (at fault and not),
//! panics, errors, off-road time, fallbacks and smallest gap, and the scenes that failed, each
//! of which can be rerun alone.
//!
//! Scene `i` of a seed is a pure function of `(seed, i, traffic)` ([`soak_scene`]):
//!
//! * the paper's two-lane road (1500 m; the straight road is the only one the closed loop
//!   drives); the ego at x = 300 m in a random lane at 15–30 m/s, desired speed 25–33.3 m/s;
//! * traffic in both lanes from x = 0 to 1200 m (so also behind the ego), bumper gaps uniform in
//!   [0.5·g, 1.5·g] with the scene's mean gap g uniform in 20–60 m, speeds uniform in
//!   25–33.3 m/s (right lane) and 19.4–27.8 m/s (left lane), the E2 ranges; no car within 15 m
//!   of the ego's bumpers in its lane or overlapping it in the other;
//! * the traffic model: the given one, or with `both` the paper's for even `i` and the
//!   interactive one (MOBIL, 1.0 s IDM gap) for odd `i`;
//! * each fault of [`crate::sim::faults`] on with probability 0.35, with random parameters in
//!   the ranges of [`soak_faults`] (the cut-in and the braking leader at 2–10 s);
//! * [`SoakSettings::duration_s`] of simulated time (15 s by default).
//!
//! A scene fails when the ego collides (at fault or not), leaves the road, the run returns an
//! error or panics (each scene runs under `catch_unwind`).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use crate::scene::generate::SplitMix64;
use crate::sim::faults::{
    CutInSpec, DropoutSpec, FaultSpec, FrictionSpec, LatencySpec, LeaderBrakeSpec, NoiseSpec,
    PhantomSpec, SkipSpec,
};
use crate::sim::metrics::Metrics;
use crate::sim::run::{run, RunOptions, SimError};
use crate::sim::scenario::{
    Behaviour, EgoSpec, LaneSpec, RoadSpec, Scenario, SimSpec, TrafficSpec, VehicleSpec,
};
use crate::sim::traffic_model::TrafficModel;

/// Which traffic models the scenes use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoakTraffic {
    /// One model for every scene.
    One(TrafficModel),
    /// The paper's for even scenes, the interactive one for odd scenes.
    Both,
}

impl SoakTraffic {
    /// Parses `e2`, `interactive` or `both`.
    pub fn parse(s: &str) -> Result<Self, String> {
        if s == "both" {
            return Ok(Self::Both);
        }
        s.parse::<TrafficModel>()
            .map(Self::One)
            .map_err(|e| format!("{e}, or `both`"))
    }

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::One(m) => m.as_str(),
            Self::Both => "both",
        }
    }

    /// The model of scene `i`.
    pub fn model(self, i: u64) -> TrafficModel {
        match self {
            Self::One(m) => m,
            Self::Both if i % 2 == 0 => TrafficModel::Paper,
            Self::Both => TrafficModel::Interactive,
        }
    }
}

/// What to soak.
#[derive(Debug, Clone, PartialEq)]
pub struct SoakSettings {
    /// Number of scenes.
    pub scenes: u64,
    /// Seed of the scenes.
    pub seed: u64,
    /// Index of the first scene (scenes `first..first + scenes`).
    pub first: u64,
    /// Traffic models.
    pub traffic: SoakTraffic,
    /// Simulated time per scene \[s\].
    pub duration_s: f64,
    /// Worker threads (0: one per core).
    pub jobs: usize,
    /// Only the scenes of `first..first + scenes` with every one of these faults on (preset
    /// names, [`crate::sim::faults::PRESETS`]); empty: no condition.
    pub with_faults: Vec<String>,
    /// … and with none of these on.
    pub without_faults: Vec<String>,
}

impl SoakSettings {
    /// Whether scene `index` is run: its faults include every one of
    /// [`Self::with_faults`] and none of [`Self::without_faults`].
    pub fn selects(&self, index: u64) -> bool {
        if self.with_faults.is_empty() && self.without_faults.is_empty() {
            return true;
        }
        let on = fault_names(&soak_scene(self, index).faults);
        self.with_faults.iter().all(|f| on.contains(&f.as_str()))
            && !self.without_faults.iter().any(|f| on.contains(&f.as_str()))
    }

    /// Checks the fault filters: each a preset name.
    pub fn validate(&self) -> Result<(), String> {
        for (flag, list) in [
            ("--with-faults", &self.with_faults),
            ("--without-faults", &self.without_faults),
        ] {
            if let Some(bad) = list
                .iter()
                .find(|f| !crate::sim::faults::PRESETS.contains(&f.as_str()))
            {
                return Err(format!(
                    "invalid {flag} entry {bad:?}: expected a comma-separated list of {}",
                    crate::sim::faults::PRESETS.join(", ")
                ));
            }
        }
        Ok(())
    }
}

impl Default for SoakSettings {
    fn default() -> Self {
        Self {
            scenes: 100,
            seed: 0,
            first: 0,
            traffic: SoakTraffic::Both,
            duration_s: 15.0,
            jobs: 0,
            with_faults: Vec::new(),
            without_faults: Vec::new(),
        }
    }
}

/// How one scene ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneOutcome {
    /// Its index.
    pub index: u64,
    /// Its traffic model.
    pub traffic: &'static str,
    /// The faults that were on.
    pub faults: Vec<&'static str>,
    /// Its metrics, when the run finished.
    pub metrics: Option<Metrics>,
    /// The error or panic message, when it did not.
    pub error: Option<String>,
    /// Whether it panicked.
    pub panicked: bool,
}

/// One failed scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SoakFailure {
    /// The scene's index.
    pub index: u64,
    /// Its traffic model.
    pub traffic: &'static str,
    /// The faults that were on.
    pub faults: Vec<&'static str>,
    /// What failed (`at fault ×2`, `off-road 0.4 s`, `panic: …`).
    pub what: String,
}

/// The soak's totals.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SoakReport {
    /// The seed.
    pub seed: u64,
    /// Index of the first scene.
    pub first: u64,
    /// The traffic models.
    pub traffic: &'static str,
    /// Index after the last scene considered (scenes `first..end`).
    pub end: u64,
    /// The fault filters (`--with-faults`, `--without-faults`; empty: none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub with_faults: Vec<String>,
    /// …
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub without_faults: Vec<String>,
    /// Scenes run.
    pub scenes: u64,
    /// … with the paper's traffic.
    pub scenes_e2: u64,
    /// … with the interactive traffic.
    pub scenes_interactive: u64,
    /// At-fault collisions.
    pub collisions_at_fault: u64,
    /// Scenes with one.
    pub scenes_at_fault: u64,
    /// Not-at-fault collisions.
    pub collisions_not_at_fault: u64,
    /// Scenes with one.
    pub scenes_not_at_fault: u64,
    /// Runs that panicked.
    pub panics: u64,
    /// Runs that returned an error.
    pub errors: u64,
    /// Scenes with the ego partly off the road.
    pub scenes_offroad: u64,
    /// Total off-road time \[s\].
    pub offroad_s: f64,
    /// Fallback plans.
    pub fallbacks: u64,
    /// Scenes with one.
    pub scenes_with_fallbacks: u64,
    /// Planning cycles.
    pub plans: u64,
    /// The smallest gap to a car in the ego's lane over all scenes \[m\].
    pub worst_min_gap_m: Option<f64>,
    /// Its scene.
    pub worst_min_gap_scene: Option<u64>,
    /// Scenes in which each fault was on, in [`crate::sim::faults::PRESETS`] order.
    pub fault_scenes: Vec<(&'static str, u64)>,
    /// Every failed scene, in index order.
    pub failures: Vec<SoakFailure>,
}

/// The faults of a scene: each preset on with probability 0.35; parameters: noise σ 0.5–1.5
/// times the preset's, dropout probability 0.02–0.1 per cycle for 0.5 s, phantom probability
/// 0.01–0.05, latency from 100–200 ms, overruns with probability 0.02–0.1 lasting 1–5 cycles,
/// a cut-in at 2–10 s at 1 s time to collision, closing at 3–8 m/s, the leader braking at
/// 8 m/s² at 2–10 s, friction μ = 0.5.
pub fn soak_faults(rng: &mut SplitMix64) -> FaultSpec {
    let mut on = || rng.uniform(0.0, 1.0) < 0.35;
    let pick = [on(), on(), on(), on(), on(), on(), on(), on()];
    let mut f = FaultSpec {
        seed: rng.next_u64() >> 11,
        ..FaultSpec::default()
    };
    if pick[0] {
        let k = rng.uniform(0.5, 1.5);
        let d = NoiseSpec::default();
        f.noise = Some(NoiseSpec {
            along_m: d.along_m * k,
            lateral_m: d.lateral_m * k,
            speed_mps: d.speed_mps * k,
        });
    }
    if pick[1] {
        f.dropout = Some(DropoutSpec {
            probability: rng.uniform(0.02, 0.1),
            duration_s: 0.5,
        });
    }
    if pick[2] {
        f.phantom = Some(PhantomSpec {
            probability: rng.uniform(0.01, 0.05),
            ..PhantomSpec::default()
        });
    }
    if pick[3] {
        let min_s = rng.uniform(0.1, 0.2);
        f.latency = Some(LatencySpec {
            min_s,
            max_s: rng.uniform(min_s, 0.2),
        });
    }
    if pick[4] {
        f.skip = Some(SkipSpec {
            probability: rng.uniform(0.02, 0.1),
            cycles: 1 + (rng.uniform(0.0, 5.0) as u32).min(4),
        });
    }
    if pick[5] {
        f.cut_in = Some(CutInSpec {
            t_s: rng.uniform(2.0, 10.0),
            closing_mps: rng.uniform(3.0, 8.0),
            ..CutInSpec::default()
        });
    }
    if pick[6] {
        f.leader_brake = Some(LeaderBrakeSpec {
            t_s: rng.uniform(2.0, 10.0),
            decel: 8.0,
        });
    }
    if pick[7] {
        f.low_friction = Some(FrictionSpec { mu: 0.5 });
    }
    f
}

/// The preset names of the faults that are on.
pub fn fault_names(f: &FaultSpec) -> Vec<&'static str> {
    let on = [
        f.noise.is_some(),
        f.dropout.is_some(),
        f.phantom.is_some(),
        f.latency.is_some(),
        f.skip.is_some(),
        f.cut_in.is_some(),
        f.leader_brake.is_some(),
        f.low_friction.is_some(),
    ];
    crate::sim::faults::PRESETS
        .iter()
        .zip(on)
        .filter_map(|(n, o)| o.then_some(*n))
        .collect()
}

/// Scene `index` of the soak (module documentation).
pub fn soak_scene(settings: &SoakSettings, index: u64) -> Scenario {
    let mut rng = SplitMix64(
        settings
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(index.wrapping_mul(0xBF58_476D_1CE4_E5B9))
            ^ 0x50A4_0000_0000_0000,
    );
    rng.next_u64();
    let lanes = vec![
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
    ];
    let ego_lane = usize::from(rng.uniform(0.0, 1.0) < 0.5);
    let ego = EgoSpec {
        x: 300.0,
        y: lanes[ego_lane].center,
        speed: round3(rng.uniform(15.0, 30.0)),
        heading: 0.0,
    };
    let desired_speed = round3(rng.uniform(25.0, 120.0 / 3.6));
    let mean_gap = rng.uniform(20.0, 60.0);
    let kmh = 1.0 / 3.6;
    let mut vehicles = Vec::new();
    for (lane, (lo, hi)) in [(0usize, (90.0, 120.0)), (1, (70.0, 100.0))] {
        let y = lanes[lane].center;
        let mut rear = 0.0;
        loop {
            let x = round3(rear + 2.4);
            if x > 1200.0 {
                break;
            }
            rear = x + 2.4 + rng.uniform(0.5 * mean_gap, 1.5 * mean_gap);
            let speed = round3(rng.uniform(lo * kmh, hi * kmh));
            // Clear of the ego: 15 m to its bumpers in its lane, 2 m in the other.
            let clear = if lane == ego_lane { 15.0 } else { 2.0 };
            if (x - ego.x).abs() < 4.8 + clear {
                continue;
            }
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
    let faults = soak_faults(&mut rng);
    let mut s = Scenario {
        name: format!("soak-seed{}-scene{index}", settings.seed),
        seed: index,
        duration_s: settings.duration_s,
        desired_speed,
        route_lane: None,
        end_x: None,
        road: RoadSpec {
            length: 1500.0,
            lanes,
            reference: None,
            route: None,
        },
        ego,
        vehicles,
        traffic: TrafficSpec::default(),
        sim: SimSpec::default(),
        faults,
    };
    settings.traffic.model(index).apply(&mut s);
    s
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// Runs scene `index` under `catch_unwind` (the caller silences the panic hook).
pub fn run_scene(settings: &SoakSettings, index: u64) -> SceneOutcome {
    let scene = soak_scene(settings, index);
    let opts = RunOptions {
        trace: false,
        ..RunOptions::default()
    };
    let result: Result<Result<Metrics, SimError>, _> = catch_unwind(AssertUnwindSafe(|| {
        run(&scene, &opts, &mut |_| {}).map(|r| r.metrics)
    }));
    let mut out = SceneOutcome {
        index,
        traffic: settings.traffic.model(index).as_str(),
        faults: fault_names(&scene.faults),
        metrics: None,
        error: None,
        panicked: false,
    };
    match result {
        Ok(Ok(m)) => out.metrics = Some(m),
        Ok(Err(e)) => out.error = Some(e.to_string()),
        Err(p) => {
            out.panicked = true;
            out.error = Some(
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic".into()),
            );
        }
    }
    out
}

/// Runs the soak; `progress(done, total)` after every scene.
pub fn run_soak(
    settings: &SoakSettings,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SoakReport, SimError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.jobs)
        .build()?;
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let done = AtomicUsize::new(0);
    let chosen: Vec<u64> = (settings.first..settings.first + settings.scenes)
        .filter(|&i| settings.selects(i))
        .collect();
    let total = chosen.len();
    let outcomes: Vec<SceneOutcome> = pool.install(|| {
        chosen
            .into_par_iter()
            .map(|i| {
                let o = run_scene(settings, i);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                o
            })
            .collect()
    });
    std::panic::set_hook(hook);
    Ok(report(settings, &outcomes))
}

/// The totals of the scenes' outcomes (in index order).
pub fn report(settings: &SoakSettings, outcomes: &[SceneOutcome]) -> SoakReport {
    let mut r = SoakReport {
        seed: settings.seed,
        first: settings.first,
        traffic: settings.traffic.name(),
        end: settings.first + settings.scenes,
        with_faults: settings.with_faults.clone(),
        without_faults: settings.without_faults.clone(),
        scenes: outcomes.len() as u64,
        scenes_e2: 0,
        scenes_interactive: 0,
        collisions_at_fault: 0,
        scenes_at_fault: 0,
        collisions_not_at_fault: 0,
        scenes_not_at_fault: 0,
        panics: 0,
        errors: 0,
        scenes_offroad: 0,
        offroad_s: 0.0,
        fallbacks: 0,
        scenes_with_fallbacks: 0,
        plans: 0,
        worst_min_gap_m: None,
        worst_min_gap_scene: None,
        fault_scenes: crate::sim::faults::PRESETS
            .iter()
            .map(|p| (*p, 0))
            .collect(),
        failures: Vec::new(),
    };
    for o in outcomes {
        if o.traffic == TrafficModel::Paper.as_str() {
            r.scenes_e2 += 1;
        } else {
            r.scenes_interactive += 1;
        }
        for f in &o.faults {
            if let Some(e) = r.fault_scenes.iter_mut().find(|e| e.0 == *f) {
                e.1 += 1;
            }
        }
        let mut what = Vec::new();
        if let Some(e) = &o.error {
            if o.panicked {
                r.panics += 1;
                what.push(format!("panic: {e}"));
            } else {
                r.errors += 1;
                what.push(format!("error: {e}"));
            }
        }
        if let Some(m) = &o.metrics {
            r.collisions_at_fault += m.collisions_at_fault as u64;
            r.collisions_not_at_fault += m.collisions_not_at_fault as u64;
            r.scenes_at_fault += u64::from(m.collisions_at_fault > 0);
            r.scenes_not_at_fault += u64::from(m.collisions_not_at_fault > 0);
            r.fallbacks += m.fallbacks as u64;
            r.scenes_with_fallbacks += u64::from(m.fallbacks > 0);
            r.plans += m.plans as u64;
            r.offroad_s += m.offroad_s;
            r.scenes_offroad += u64::from(m.offroad_s > 0.0);
            if let Some(g) = m.min_gap_m {
                if r.worst_min_gap_m.is_none_or(|w| g < w) {
                    r.worst_min_gap_m = Some(g);
                    r.worst_min_gap_scene = Some(o.index);
                }
            }
            if m.collisions_at_fault > 0 {
                what.push(format!("at fault ×{}", m.collisions_at_fault));
            }
            if m.collisions_not_at_fault > 0 {
                what.push(format!("not at fault ×{}", m.collisions_not_at_fault));
            }
            if m.offroad_s > 0.0 {
                what.push(format!("off-road {:.2} s", m.offroad_s));
            }
        }
        if !what.is_empty() {
            r.failures.push(SoakFailure {
                index: o.index,
                traffic: o.traffic,
                faults: o.faults.clone(),
                what: what.join(", "),
            });
        }
    }
    r
}

impl SoakReport {
    /// The command that reruns scene `index` alone and writes its files into `out/scene-I`.
    pub fn rerun_command(&self, index: u64) -> String {
        format!(
            "iaplan soak --seed {} --traffic {} --first {index} --scenes 1 --out out/soak-scene-{index}",
            self.seed, self.traffic
        )
    }

    /// The summary table and the failures, each with its rerun command.
    pub fn summary(&self, duration_s: f64) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let mut filter = String::new();
        if !self.with_faults.is_empty() {
            let _ = write!(filter, ", with {}", self.with_faults.join(","));
        }
        if !self.without_faults.is_empty() {
            let _ = write!(filter, ", without {}", self.without_faults.join(","));
        }
        let _ = writeln!(
            s,
            "soak (seed {}, scenes {}..{}{filter}, {:.0} s each): {} scenes ({} e2, {} interactive), {} planning cycles",
            self.seed,
            self.first,
            self.end,
            duration_s,
            self.scenes,
            self.scenes_e2,
            self.scenes_interactive,
            self.plans
        );
        let faults: Vec<String> = self
            .fault_scenes
            .iter()
            .map(|(n, k)| format!("{n} {k}"))
            .collect();
        let _ = writeln!(s, "  scenes per fault:        {}", faults.join(", "));
        let _ = writeln!(
            s,
            "  collisions at fault:     {} (in {} scenes)",
            self.collisions_at_fault, self.scenes_at_fault
        );
        let _ = writeln!(
            s,
            "  collisions not at fault: {} (in {} scenes)",
            self.collisions_not_at_fault, self.scenes_not_at_fault
        );
        let _ = writeln!(s, "  panics: {}, errors: {}", self.panics, self.errors);
        let _ = writeln!(
            s,
            "  off-road:                {} scenes, {:.2} s in all",
            self.scenes_offroad, self.offroad_s
        );
        let _ = writeln!(
            s,
            "  fallbacks:               {} (in {} scenes)",
            self.fallbacks, self.scenes_with_fallbacks
        );
        match (self.worst_min_gap_m, self.worst_min_gap_scene) {
            (Some(g), Some(i)) => {
                let _ = writeln!(s, "  worst min gap:           {g:.2} m (scene {i})");
            }
            _ => {
                let _ = writeln!(
                    s,
                    "  worst min gap:           none (never a car in the ego's lane)"
                );
            }
        }
        if !self.failures.is_empty() {
            let _ = writeln!(s, "failures ({}):", self.failures.len());
            for f in &self.failures {
                let _ = writeln!(
                    s,
                    "  scene {} ({}; faults: {}): {}\n    rerun: {}",
                    f.index,
                    f.traffic,
                    if f.faults.is_empty() {
                        "none".to_string()
                    } else {
                        f.faults.join(",")
                    },
                    f.what,
                    self.rerun_command(f.index)
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_valid_seeded_and_use_both_models() {
        let st = SoakSettings::default();
        let mut with_faults = 0;
        for i in 0..200 {
            let s = soak_scene(&st, i);
            s.validate().unwrap_or_else(|e| panic!("scene {i}: {e}"));
            assert_eq!(s, soak_scene(&st, i));
            assert_eq!(s.traffic.mobil, i % 2 == 1);
            assert!(s.vehicles.len() >= 30, "dense: {}", s.vehicles.len());
            assert!(s.vehicles.iter().any(|v| v.x < s.ego.x), "cars behind");
            with_faults += usize::from(s.faults.any());
            let back = Scenario::from_toml(&s.to_toml()).unwrap();
            assert_eq!(back, s, "scene {i} round-trips through its file");
        }
        assert!(with_faults > 150, "{with_faults}");
        assert_ne!(soak_scene(&st, 0), soak_scene(&st, 2));
        let other = SoakSettings {
            seed: 1,
            ..SoakSettings::default()
        };
        assert_ne!(soak_scene(&st, 0), soak_scene(&other, 0));
        assert_eq!(SoakTraffic::parse("both").unwrap(), SoakTraffic::Both);
        assert!(SoakTraffic::parse("x").unwrap_err().contains("both"));
    }
}
