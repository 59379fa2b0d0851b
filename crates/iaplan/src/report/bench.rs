//! The benchmark's table as `iaplan bench` prints it.

use crate::bench::{BenchRow, BenchSolver};

/// One line per row: times, iterations, converged, soft and failed cycles, and the 99th
/// percentile against our solver's at the same count; a legend line at the end.
pub fn bench_table(rows: &[BenchRow]) -> String {
    let mut s = format!(
        "{:<14} {:>9} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>6} {:>5} {:>5} {:>5} {:>9}\n",
        "solver",
        "obstacles",
        "cycles",
        "p50 ms",
        "p95 ms",
        "p99 ms",
        "max ms",
        "heur p50",
        "iters",
        "conv",
        "soft",
        "fail",
        "p99/sqp"
    );
    for r in rows {
        let ours = rows
            .iter()
            .find(|o| o.obstacles == r.obstacles && o.solver == BenchSolver::Sqp.name());
        let ratio = ours.map_or(String::from("-"), |o| {
            format!("{:.1}x", r.p99_ms / o.p99_ms)
        });
        let heur = r
            .heuristic_p50_ms
            .map_or(String::from("-"), |h| format!("{h:.3}"));
        s.push_str(&format!(
            "{:<14} {:>9} {:>7} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>6.2} {:>5} {:>5} {:>5} {:>9}\n",
            r.solver,
            r.obstacles,
            r.samples,
            r.p50_ms,
            r.p95_ms,
            r.p99_ms,
            r.max_ms,
            heur,
            r.mean_iterations,
            r.converged,
            r.soft_violations,
            r.failures,
            ratio
        ));
    }
    s.push_str(
        "conv: cycles converged or ended on a full feasible step (planner: optimal, or approximate on such a step); soft: cycles paying a soft violation; fail: unusable solves (planner: fallbacks)\n",
    );
    for r in rows {
        if let (Some(over), Some(plans)) = (r.over_deadline, r.deadline_plans) {
            s.push_str(&format!(
                "deadline, {} at {} obstacles: {over} of {} cycles over it, {plans} plans from the deadline path\n",
                r.solver, r.obstacles, r.samples
            ));
        }
    }
    s
}
