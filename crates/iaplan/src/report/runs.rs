//! The summaries of one closed-loop run (`iaplan sim`) and of an E2 batch (`iaplan e2`).

use std::path::Path;

use crate::sim::batch::{Aggregate, Stat};
use crate::sim::metrics::Metrics;

/// The text `iaplan sim` prints for one run whose files went to `out`.
pub fn run_summary(m: &Metrics, out: &Path) -> String {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    let mut s = String::new();
    s.push_str(&format!(
        "{} (seed {}): {:.1} s simulated, {:.0} m driven\n",
        m.scenario, m.seed, m.duration_s, m.distance_m
    ));
    s.push_str(&format!(
        "  travel time {} s, mean speed {:.2} m/s (std {:.2})\n",
        opt(m.travel_time_s),
        m.mean_speed,
        m.speed_std
    ));
    s.push_str(&format!(
        "  collisions {}, off-road {:.2} s, smallest gap {} m, smallest TTC {} s\n",
        m.collisions,
        m.offroad_s,
        opt(m.min_gap_m),
        opt(m.min_ttc_s)
    ));
    s.push_str(&format!(
        "  lane changes {}, decision switches {}, RMS jerk {:.2} m/s³, max |a_y| {:.2} m/s²\n",
        m.lane_changes, m.decision_switches, m.rms_jerk, m.max_abs_lat_accel
    ));
    s.push_str(&format!(
        "  plans {}: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; fallbacks {}\n",
        m.plans, m.plan_p50_ms, m.plan_p99_ms, m.plan_max_ms, m.fallbacks
    ));
    s.push_str(&format!(
        "  wrote {}/{{trace.csv, summary.json, scenario.toml}}\n",
        out.display()
    ));
    s
}

/// The table `iaplan e2` prints: the aggregate (mean and worst per metric), then one line
/// per seed.
pub fn e2_table(agg: &Aggregate, m: &[Metrics]) -> String {
    let rows: [(&str, &Stat); 12] = [
        ("travel time [s]", &agg.travel_time_s),
        ("mean speed [m/s]", &agg.mean_speed),
        ("speed std [m/s]", &agg.speed_std),
        ("lane changes", &agg.lane_changes),
        ("decision switches", &agg.decision_switches),
        ("RMS jerk [m/s³]", &agg.rms_jerk),
        ("max |a_y| [m/s²]", &agg.max_abs_lat_accel),
        ("min gap [m]", &agg.min_gap_m),
        ("min TTC [s]", &agg.min_ttc_s),
        ("plan p50 [ms]", &agg.plan_p50_ms),
        ("plan p99 [ms]", &agg.plan_p99_ms),
        ("fallbacks", &agg.fallbacks),
    ];
    let mut s = format!(
        "E2, {} seeds: {} collisions, {} of {} reached x = 3000 m, off-road worst {:.2} s\n",
        m.len(),
        agg.collisions,
        agg.reached_end,
        m.len(),
        agg.offroad_s.worst
    );
    s.push_str(&format!(
        "{:<20} {:>10} {:>10}\n",
        "metric", "mean", "worst"
    ));
    for (name, st) in rows {
        s.push_str(&format!(
            "{name:<20} {:>10.2} {:>10.2}\n",
            st.mean, st.worst
        ));
    }
    s.push_str(&format!(
        "{:>5} {:>8} {:>8} {:>6} {:>6} {:>8} {:>8} {:>9}\n",
        "seed", "travel", "speed", "lanes", "coll", "gap", "p99 ms", "fallback"
    ));
    for x in m {
        s.push_str(&format!(
            "{:>5} {:>8} {:>8.2} {:>6} {:>6} {:>8} {:>8.2} {:>9}\n",
            x.seed,
            x.travel_time_s.map_or("-".into(), |v| format!("{v:.1}")),
            x.mean_speed,
            x.lane_changes,
            x.collisions,
            x.min_gap_m.map_or("-".into(), |v| format!("{v:.1}")),
            x.plan_p99_ms,
            x.fallbacks
        ));
    }
    s
}
