//! The claims of `iaplan compare` (README: over 50 E2 seeds neither planner collides or
//! leaves the road, and both reach the end every time), asserted on a CI-sized seed range:
//! the IA planner and the Werling+MPDM baseline on identical traffic, in the same closed loop
//! with the same options as `compare`.

use iaplan::report::compare::compare;
use iaplan::report::PlannerKind;
use iaplan::sim::run::RunOptions;
use iaplan::sim::scenario::Scenario;

/// Seeds 0..10: a fifth of the README's 50, every seed run for both planners.
const SEEDS: std::ops::Range<u64> = 0..10;

#[test]
fn both_planners_are_collision_free_on_the_road_and_reach_the_end() {
    let c = compare(
        &[PlannerKind::Ia, PlannerKind::Baseline],
        SEEDS,
        &Scenario::e2,
        &RunOptions::default(),
        0,
        &|_, _, _| {},
    )
    .expect("valid scenarios");
    assert_eq!(c.planners.len(), 2);
    let mut failures = Vec::new();
    for (kind, runs) in &c.planners {
        assert_eq!(runs.len(), SEEDS.count());
        for m in runs {
            eprintln!(
                "{} seed {:2}: travel {:?} s, collisions {}, off-road {:.2} s, min gap {:?} m, fallbacks {}",
                kind.name(),
                m.seed,
                m.travel_time_s,
                m.collisions,
                m.offroad_s,
                m.min_gap_m,
                m.fallbacks
            );
            if m.collisions != 0 || m.offroad_s != 0.0 || !m.reached_end {
                failures.push(format!(
                    "{} seed {}: collisions {}, off-road {} s, reached the end {}",
                    kind.name(),
                    m.seed,
                    m.collisions,
                    m.offroad_s,
                    m.reached_end
                ));
            }
        }
    }
    for a in c.aggregates() {
        assert_eq!(a.seeds, SEEDS.collect::<Vec<_>>(), "{}", a.planner);
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
