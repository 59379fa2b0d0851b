//! `iaplan sumo`'s replay page: a SUMO episode ([`SumoRun`]) as the browser replay of `sim`
//! (`replay.html` beside each episode's trace), with the road, the ego, every SUMO vehicle
//! the context subscription saw, and the kept plans with their predictions.
//!
//! The frames are the trace's (SPEC §9: the ego and the vehicles within 300 m of it, every
//! 0.1 s); the ego's series come from the trace's extra columns (commanded acceleration,
//! target lane, status). A run driven by SUMO's own car has no plans: its frames carry
//! status `optimal` and the lane of the car's centre as the target lane.

use std::path::Path;

use crate::planner::PlanStatus;
use crate::replay::{
    self, m, round_to, CarPose, EgoSeries, Frame, ReplayData, ReplayLane, ReplayPlan, ReplayRoad,
    VehicleSize,
};
use crate::sim::trace;
use crate::sumo::batch::{command_with, SumoArgs};
use crate::sumo::run::SumoRun;
use crate::vehicle::VehicleParams;

fn status_code(s: &str) -> u8 {
    match s {
        "approximate" => 1,
        "fallback" => 2,
        _ => 0,
    }
}

/// What the player shows of `run` (the vehicle `params` draw the plans' ego rectangles).
pub fn replay_data(run: &SumoRun, params: &VehicleParams) -> Result<ReplayData, String> {
    let text = run.trace.as_str();
    let rows = trace::parse(text).map_err(|e| format!("the SUMO trace: {e}"))?;
    let mut vehicles = vec![VehicleSize {
        id: 0,
        length: params.length,
        width: params.width,
    }];
    let mut seen = std::collections::BTreeSet::from([0u64]);
    let mut frames: Vec<Frame> = Vec::new();
    let mut ego = EgoSeries::default();
    // The extra columns of the ego rows, in the same order as the parsed rows.
    let mut extra = text.lines().skip(1).map(|l| l.split(',').skip(8));
    for r in rows {
        let mut cols = extra.next().expect("one line per parsed row");
        let t = round_to(r.t, 1e-6);
        if r.id == 0 {
            frames.push(Frame {
                t,
                cars: Vec::new(),
            });
            let accel = cols.next().and_then(|a| a.parse().ok()).unwrap_or(0.0);
            let lane = cols
                .next()
                .and_then(|l| l.parse().ok())
                .unwrap_or_else(|| run.road.nearest_lane(r.y));
            let status = cols.next().map_or(0, status_code);
            ego.speed.push(m(r.speed));
            ego.accel.push(round_to(accel, 1e-3));
            ego.status.push(status);
            ego.target_lane.push(lane);
        }
        if seen.insert(r.id) {
            vehicles.push(VehicleSize {
                id: r.id,
                length: m(r.length),
                width: m(r.width),
            });
        }
        let Some(f) = frames.last_mut() else {
            return Err("the SUMO trace does not start with an ego row".into());
        };
        f.cars.push(CarPose(
            r.id,
            m(r.x),
            m(r.y),
            round_to(r.heading, 1e-4),
            m(r.speed),
        ));
    }
    let t0 = frames.first().map_or(0.0, |f| f.t);
    let last_frame = frames.len().saturating_sub(1);
    let step = crate::sumo::run::STEP_S;
    let mut plans: Vec<ReplayPlan> = Vec::new();
    let mut last_kept = f64::NEG_INFINITY;
    for p in &run.plans {
        let due = p.t >= last_kept + replay::PLAN_STRIDE_S - 1e-6;
        if due || p.status == PlanStatus::Fallback {
            let frame = (((p.t - t0) / step).round().max(0.0) as usize).min(last_frame);
            plans.push(replay::replay_plan(p, frame, params));
            if due {
                last_kept = p.t;
            }
        }
    }
    Ok(ReplayData {
        format: replay::FORMAT,
        scenario: run.summary.metrics.scenario.clone(),
        seed: run.summary.metrics.seed,
        step_s: step,
        desired_speed: run.desired_speed,
        statuses: [
            PlanStatus::Optimal.as_str(),
            PlanStatus::Approximate.as_str(),
            PlanStatus::Fallback.as_str(),
        ],
        road: ReplayRoad {
            length: run.road_length,
            lanes: run
                .road
                .lanes
                .iter()
                .map(|l| ReplayLane {
                    center: l.center,
                    width: l.width,
                })
                .collect(),
            edges: Vec::new(),
        },
        vehicles,
        frames,
        ego,
        plan_stride_s: replay::PLAN_STRIDE_S,
        plans,
    })
}

/// Writes `replay.html` for `run` into `dir`.
pub fn write_replay(run: &SumoRun, dir: &Path, params: &VehicleParams) -> Result<(), String> {
    let data = replay_data(run, params)?;
    let s = &run.summary;
    let title = format!(
        "{}, seed {}: {}",
        s.metrics.scenario,
        s.metrics.seed,
        match s.driver {
            crate::sumo::run::Driver::Ia => "IA planner",
            crate::sumo::run::Driver::Sumo => "SUMO car, the ego's limits",
            crate::sumo::run::Driver::SumoDefault => "SUMO car, SUMO's default limits",
        }
    );
    let path = dir.join("replay.html");
    replay::write_replay_html(&path, &data, &title)
        .map_err(|e| format!("writing {}: {e}", path.display()))
}

/// `iaplan sumo`: the co-simulation with a replay page beside every episode's trace.
pub fn command(a: &SumoArgs) -> anyhow::Result<String> {
    let params = VehicleParams::default();
    command_with(a, true, &move |run, dir| write_replay(run, dir, &params))
}
