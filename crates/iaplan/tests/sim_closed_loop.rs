//! The closed loop end to end: determinism of the trace, scenario files that load back to
//! the identical run, S1 in closed loop against the open-loop S1 checks, and E2 over 20 seeds
//! (a statistical test).

mod common;

use common::check::*;
use iaplan::sim::batch::{aggregate, run_seeds};
use iaplan::sim::run::{run, RunOptions};
use iaplan::sim::scenario::{Scenario, TyreSpec};
use iaplan::sim::trace;
use iaplan::vehicle::{VehicleParams, VX};

#[test]
fn the_same_scenario_gives_a_byte_identical_trace() {
    let mut s = Scenario::e2(5);
    s.duration_s = 20.0;
    let opts = RunOptions::default();
    let a = run(&s, &opts, &mut |_| {}).unwrap();
    let b = run(&s, &opts, &mut |_| {}).unwrap();
    let (ta, tb) = (a.trace.unwrap(), b.trace.unwrap());
    assert!(ta.rows() > 200 * 20);
    assert_eq!(ta.as_str(), tb.as_str());
    // A generated scenario written to a file loads back to the identical run.
    let dir = std::env::temp_dir().join(format!("iaplan-scn-{}", std::process::id()));
    let path = dir.join("e2.toml");
    s.save(&path).unwrap();
    let back = Scenario::load(&path).unwrap();
    assert_eq!(back, s);
    let c = run(&back, &opts, &mut |_| {}).unwrap();
    assert_eq!(c.trace.unwrap().as_str(), ta.as_str());
    std::fs::remove_dir_all(&dir).unwrap();
    // The trace reads back with the SPEC §9 columns.
    let rows = trace::parse(ta.as_str()).unwrap();
    assert_eq!(rows.len(), ta.rows());
    assert!(rows.iter().filter(|r| r.id == 0).count() >= 200);
}

#[test]
fn s1_in_closed_loop_meets_the_open_loop_checks() {
    let p = VehicleParams::default();
    for tyre in [TyreSpec::Linear, TyreSpec::Fiala] {
        let mut s = Scenario::s1();
        s.sim.tyre = tyre;
        let r = run(&s, &RunOptions::default(), &mut |_| {}).unwrap();
        let m = &r.metrics;
        assert_eq!(m.collisions, 0, "{tyre:?}");
        assert_eq!(m.offroad_s, 0.0, "{tyre:?}");
        let at10 = r.ego.iter().find(|e| (e.t - 10.0).abs() < 1e-9).unwrap();
        let y = at10.state[1] + EGO_RECT_OFFSET * at10.state[2].sin();
        assert!((y - 2.0).abs() < 0.3, "{tyre:?}: y(10 s) = {y}");
        let v = at10.state[VX];
        assert!((23.0..=25.0).contains(&v), "{tyre:?}: v(10 s) = {v}");
        // Rectangles against the cars' true positions, every step, from the trace.
        let rows = trace::parse(r.trace.as_ref().unwrap().as_str()).unwrap();
        let mut min_gap = f64::INFINITY;
        for e in rows.iter().filter(|r| r.id == 0) {
            let er = Rect {
                cx: e.x,
                cy: e.y,
                th: e.heading,
                hl: EGO_LENGTH / 2.0,
                hw: EGO_WIDTH / 2.0,
            };
            for c in rows.iter().filter(|c| c.id != 0 && c.t == e.t) {
                let cr = Rect {
                    cx: c.x,
                    cy: c.y,
                    th: c.heading,
                    hl: c.length / 2.0,
                    hw: c.width / 2.0,
                };
                min_gap = min_gap.min(rect_gap(&er, &cr));
            }
        }
        assert!(min_gap > 0.0, "{tyre:?}: overlap {min_gap}");
        let mut a_prev = 0.0;
        for e in &r.ego {
            assert!(
                e.accel.abs() <= A_MAX + 0.1,
                "{tyre:?}: a = {} at {}",
                e.accel,
                e.t
            );
            let (af, ar) = slip(&p, &e.state);
            assert!(
                af.abs() <= SLIP_MAX * 1.1 && ar.abs() <= SLIP_MAX * 1.1,
                "{tyre:?}: slip at {}",
                e.t
            );
            assert!(
                lateral_accel(&p, &e.state).abs() <= rollover_limit(),
                "{tyre:?}: a_y at {}",
                e.t
            );
            // Acceleration continuous as in the open-loop check: no change between samples above
            // the plan's step bound jerk_max·Δt = 4 m/s³ · 0.5 s (the planned acceleration is
            // held per 0.5 s step, so a new step may start with a change of up to that).
            assert!(
                (e.accel - a_prev).abs() <= JERK_STEP + 0.05,
                "{tyre:?}: jerk at {}: {a_prev} -> {}",
                e.t,
                e.accel
            );
            a_prev = e.accel;
        }
        eprintln!(
            "S1 closed loop ({tyre:?}): y(10 s) {y:.3} m, v(10 s) {v:.2} m/s, smallest gap {min_gap:.2} m, max |a| {:.2}, RMS jerk {:.2}",
            m.max_abs_accel, m.rms_jerk
        );
    }
}

#[test]
fn e2_over_twenty_seeds_is_collision_free_and_reaches_the_end() {
    let m = run_seeds(0..20, &Scenario::e2, &RunOptions::default(), 0, &|_, _| {}).unwrap();
    let agg = aggregate("iaplan", &m);
    for x in &m {
        eprintln!(
            "seed {:2}: travel {:?} s, mean speed {:.2}, lane changes {}, collisions {}, min gap {:?}, fallbacks {}, p99 {:.2} ms",
            x.seed, x.travel_time_s, x.mean_speed, x.lane_changes, x.collisions, x.min_gap_m, x.fallbacks, x.plan_p99_ms
        );
    }
    assert_eq!(agg.collisions, 0);
    assert_eq!(agg.offroad_s.worst, 0.0);
    assert_eq!(agg.reached_end, 20);
}
