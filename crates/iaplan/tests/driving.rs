//! How the IA planner drives, asserted on a CI-sized seed set of both traffic models (the
//! paper's E2, and `--traffic interactive`: MOBIL lane changes, IDM time gap 1.0 s). The
//! 100-seed tables in `docs/compare/` are benchmarks; these are the same figures on 10 seeds
//! each: safety (no collision, on the road, every run finishes), the gap kept, courtesy (how
//! hard the cars the ego leads brake) and comfort (RMS jerk of the plant's acceleration).

use iaplan::sim::batch::run_seeds;
use iaplan::sim::metrics::Metrics;
use iaplan::sim::run::RunOptions;
use iaplan::sim::traffic_model::TrafficModel;

const SEEDS: std::ops::Range<u64> = 0..10;

fn runs(model: TrafficModel) -> Vec<Metrics> {
    let runs = run_seeds(
        SEEDS,
        &|seed| model.e2(seed),
        &RunOptions::default(),
        0,
        &|_, _| {},
    )
    .expect("valid scenarios");
    for m in &runs {
        eprintln!(
            "{model} seed {:2}: travel {:?} s, collisions {}, off-road {:.2} s, min gap {:?} m, \
             follower brake {:.2} m/s² ({} hard), rms jerk {:.2} m/s³, lane changes {}, \
             switches {}, fallbacks {}",
            m.seed,
            m.travel_time_s,
            m.collisions,
            m.offroad_s,
            m.min_gap_m,
            m.max_follower_brake_mps2,
            m.hard_brake_events,
            m.rms_jerk,
            m.lane_changes,
            m.decision_switches,
            m.fallbacks
        );
    }
    runs
}

fn safety(model: TrafficModel, runs: &[Metrics]) -> Vec<String> {
    runs.iter()
        .filter(|m| m.collisions != 0 || m.offroad_s != 0.0 || !m.reached_end)
        .map(|m| {
            format!(
                "{model} seed {}: collisions {}, off-road {} s, reached the end {}",
                m.seed, m.collisions, m.offroad_s, m.reached_end
            )
        })
        .collect()
}

fn mean(runs: &[Metrics], f: impl Fn(&Metrics) -> f64) -> f64 {
    runs.iter().map(f).sum::<f64>() / runs.len() as f64
}

#[test]
fn e2_is_safe_courteous_and_smooth() {
    let model = TrafficModel::Paper;
    let runs = runs(model);
    let failures = safety(model, &runs);
    assert!(failures.is_empty(), "{failures:#?}");
    for m in &runs {
        let gap = m.min_gap_m.unwrap_or(f64::INFINITY);
        assert!(gap >= 5.0, "seed {}: min gap {gap} m", m.seed);
        assert!(
            m.max_follower_brake_mps2 <= 3.0 && m.hard_brake_events == 0,
            "seed {}: a car the ego leads brakes {} m/s² ({} hard)",
            m.seed,
            m.max_follower_brake_mps2,
            m.hard_brake_events
        );
    }
    let jerk = mean(&runs, |m| m.rms_jerk);
    assert!(jerk <= 0.5, "mean RMS jerk {jerk} m/s³");
    // Decisions held: at most half a target-lane switch per run more than the lane changes
    // made. Seed 3 once started a lane change at 10.9 s, for a car 176 m ahead predicted to
    // brake on below its own leader's speed, and turned back at 13.9 s.
    let switches = mean(&runs, |m| m.decision_switches as f64);
    let changes = mean(&runs, |m| m.lane_changes as f64);
    assert!(
        switches <= changes + 0.5,
        "{switches} decision switches per run for {changes} lane changes"
    );
    let s3 = runs.iter().find(|m| m.seed == 3).expect("seed 3 ran");
    assert_eq!(s3.decision_switches, 0, "seed 3 switches");
}

#[test]
fn interactive_traffic_is_safe_and_keeps_its_gap() {
    let model = TrafficModel::Interactive;
    let runs = runs(model);
    let failures = safety(model, &runs);
    assert!(failures.is_empty(), "{failures:#?}");
    for m in &runs {
        let gap = m.min_gap_m.unwrap_or(f64::INFINITY);
        assert!(gap >= 5.0, "seed {}: min gap {gap} m", m.seed);
    }
    // Smooth where the traffic changes lanes around the ego too (measured: mean RMS jerk
    // 0.37 m/s³).
    let jerk = mean(&runs, |m| m.rms_jerk);
    assert!(jerk <= 0.5, "mean RMS jerk {jerk} m/s³");
    // Decisions held here too: a lane change under way is finished unless its lane turns
    // unsafe (`LaneChoiceSettings::commit_fraction`). Measured 3.3 switches per run for 3.2
    // lane changes; giving changes up for a better score, 3.9 for 3.3 (most of the excess
    // changes turned back with the ego's centre a few centimetres from the line).
    let switches = mean(&runs, |m| m.decision_switches as f64);
    let changes = mean(&runs, |m| m.lane_changes as f64);
    assert!(
        switches <= changes + 0.5,
        "{switches} decision switches per run for {changes} lane changes"
    );
}
