//! The `iaplan` command line: definitions and glue only; the work lives in the library.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use iaplan::bench::{self, BenchConfig, BenchRow, BenchSolver};

#[derive(Parser, Debug)]
#[command(
    name = "iaplan",
    version,
    about = "IA Planner: motion planning by instantaneous analysis for automated cars in dense highway traffic",
    after_help = "Examples:\n  iaplan demo\n  iaplan plan request.json\n  iaplan bench --quick\n  iaplan bench --obstacles 0,10,20 --sequences 10 --json"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The paper's S1: plan the merge, write the request, the answer and Fig. 9-11.
    #[command(after_help = "Examples:\n  iaplan demo\n  iaplan demo --out my-folder --json")]
    Demo(DemoArgs),
    /// Answer one planning request (SPEC §10's JSON) with one response line.
    #[command(
        after_help = "Examples:\n  iaplan plan request.json\n  iaplan plan - < request.json\n  iaplan plan --s1 > s1_request.json\n\nThe request is one JSON object: t, road.lanes[{center, width}], ego{x, y, heading, vx, vy,\nyaw_rate, steer, accel}, vehicles[{id, x, y, heading, speed, length, width}],\ndesired_speed, target_lane (null or a lane index). x, y are rectangle centres."
    )]
    Plan(PlanArgs),
    /// Planning time per cycle versus obstacles in range (the paper's Fig. 15).
    #[command(
        after_help = "Examples:\n  iaplan bench --quick\n  iaplan bench --mode converged\n  iaplan bench --solver all --json > bench.json\n  iaplan bench --obstacles 20 --sequences 20 --cycles 60"
    )]
    Bench(BenchArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SolverArg {
    /// The pure-Rust SQP solver.
    Sqp,
    /// IPOPT (needs a build with `--features ipopt`).
    Ipopt,
    /// The whole planning cycle: X-T searches, lane choice, NLP, solve and check.
    Planner,
    /// Every solver this build has.
    All,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ModeArg {
    /// At most `--max-iter` (default 3) SQP iterations per cycle.
    Realtime,
    /// Iterate to the tolerances (at most `--max-iter`, default 50).
    Converged,
}

#[derive(clap::Args, Debug)]
struct BenchArgs {
    /// Obstacle counts, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![0usize, 2, 4, 6, 8, 10, 15, 20, 30])]
    obstacles: Vec<usize>,
    /// Warm-started sequences (scene seeds) per obstacle count.
    #[arg(long, default_value_t = 5)]
    sequences: usize,
    /// Planning cycles per sequence.
    #[arg(long, default_value_t = 40)]
    cycles: usize,
    /// Seed of the first sequence.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Which solvers to time.
    #[arg(long, value_enum, default_value_t = SolverArg::All)]
    solver: SolverArg,
    /// A short run: 2 sequences of 20 cycles.
    #[arg(long)]
    quick: bool,
    /// How each cycle is solved: `realtime` caps the SQP iterations (the next cycle goes on
    /// from the warm start) and returns a capped solve's inputs with the states they produce;
    /// `converged` iterates until the solution meets the tolerances.
    #[arg(long, value_enum, default_value_t = ModeArg::Realtime)]
    mode: ModeArg,
    /// Cap on SQP iterations per cycle. Default 3 in real-time mode, 50 when converging.
    #[arg(long)]
    max_iter: Option<usize>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Also write the JSON object to this file (written atomically).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct PlanArgs {
    /// The request file, or `-` for standard input.
    #[arg(required_unless_present = "s1")]
    request: Option<PathBuf>,
    /// Print S1's request instead of answering one.
    #[arg(long, conflicts_with = "request")]
    s1: bool,
    /// Also write the response to this file (written atomically).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => cmd_demo(a),
        Command::Plan(a) => cmd_plan(a),
        Command::Bench(a) => cmd_bench(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn cmd_demo(a: DemoArgs) -> Result<()> {
    let report = iaplan::demo::run_s1(&a.out)?;
    let plan = &report.plan;
    let last = plan.states.last().context("empty plan")?;
    let centre = iaplan::geometry::Rect::ego(&iaplan::vehicle::VehicleParams::default(), last);
    let files: Vec<String> = report
        .files
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    if a.json {
        let json = serde_json::json!({
            "scenario": "s1",
            "status": plan.status.as_str(),
            "target_lane": plan.target_lane,
            "y_end_m": centre.cy,
            "speed_end_mps": last[iaplan::vehicle::VX],
            "min_gap_m": plan.check.min_gap,
            "plan_ms": plan.timings.total_ms,
            "files": files,
        });
        println!("{json}");
        return Ok(());
    }
    println!("S1 (merge right between car1 and car2 for the exit):");
    println!(
        "  status {}, target lane {} (0 = right), planned in {:.2} ms",
        plan.status.as_str(),
        plan.target_lane,
        plan.timings.total_ms
    );
    println!(
        "  at t = 10 s: y = {:.2} m, speed {:.2} m/s; smallest gap to any car {:.2} m",
        centre.cy,
        last[iaplan::vehicle::VX],
        plan.check.min_gap
    );
    println!("  wrote:");
    for f in files {
        println!("    {f}");
    }
    Ok(())
}

fn cmd_plan(a: PlanArgs) -> Result<()> {
    let params = iaplan::vehicle::VehicleParams::default();
    if a.s1 {
        let req = iaplan::service::Request::from_snapshot(
            &iaplan::scene::scenarios::s1(&params),
            &params,
        );
        println!("{}", serde_json::to_string_pretty(&req)?);
        return Ok(());
    }
    let path = a.request.context("a request file or `-` is needed")?;
    let text = if path.as_os_str() == "-" {
        std::io::read_to_string(std::io::stdin()).context("reading the request from stdin")?
    } else {
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?
    };
    let mut service =
        iaplan::service::Service::new(params, iaplan::planner::PlannerSettings::default())?;
    let request = iaplan::service::Request::parse(&text)?;
    let response = service.handle(&request)?;
    let line = serde_json::to_string(&response)?;
    if let Some(out) = &a.out {
        iaplan::io::write_atomic(out, format!("{line}\n").as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
    }
    println!("{line}");
    Ok(())
}

fn cmd_bench(a: BenchArgs) -> Result<()> {
    let mut cfg = BenchConfig {
        obstacles: a.obstacles,
        sequences: a.sequences,
        cycles: a.cycles,
        seed: a.seed,
        ..BenchConfig::default()
    };
    if a.max_iter == Some(0) {
        bail!("--max-iter 0: at least one SQP iteration is needed");
    }
    cfg.sqp = match a.mode {
        ModeArg::Realtime => bench::realtime_settings(a.max_iter.unwrap_or(3)),
        ModeArg::Converged => iaplan_optim::SqpSettings {
            max_iter: a.max_iter.unwrap_or(50),
            ..bench::planner_settings()
        },
    };
    if a.quick {
        cfg.sequences = 2;
        cfg.cycles = 20;
    }
    if cfg.sequences == 0 || cfg.cycles == 0 || cfg.obstacles.is_empty() {
        bail!("--sequences, --cycles and --obstacles must be non-empty and positive");
    }
    if let Some(&big) = cfg.obstacles.iter().find(|&&c| c > 60) {
        bail!("--obstacles {big}: at most 60 cars fit the benchmark's 310 m two-lane window");
    }
    cfg.solvers = match a.solver {
        SolverArg::Sqp => vec![BenchSolver::Sqp],
        SolverArg::Ipopt if !cfg!(feature = "ipopt") => {
            bail!("--solver ipopt: this build has no IPOPT; rebuild with `--features ipopt`")
        }
        SolverArg::Ipopt => vec![BenchSolver::Ipopt],
        SolverArg::Planner => vec![BenchSolver::Planner],
        SolverArg::All => cfg.solvers,
    };
    let mut progress = |done: usize, total: usize| {
        let width = 30;
        let filled = done * width / total.max(1);
        eprint!(
            "\r[{}{}] {done}/{total} sequences",
            "#".repeat(filled),
            " ".repeat(width - filled)
        );
        if done == total {
            eprintln!();
        }
    };
    let rows = bench::run(&cfg, &mut progress);
    let json = bench_json(&cfg, &rows);
    if let Some(path) = &a.out {
        iaplan::io::write_atomic(path, serde_json::to_string_pretty(&json)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&json)?);
    } else {
        print_table(&rows);
    }
    Ok(())
}

fn bench_json(cfg: &BenchConfig, rows: &[BenchRow]) -> serde_json::Value {
    let rows: Vec<_> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "solver": r.solver,
                "obstacles": r.obstacles,
                "samples": r.samples,
                "p50_ms": r.p50_ms,
                "p95_ms": r.p95_ms,
                "p99_ms": r.p99_ms,
                "max_ms": r.max_ms,
                "mean_iterations": r.mean_iterations,
                "failures": r.failures,
                "converged": r.converged,
                "soft_violations": r.soft_violations,
                "heuristic_p50_ms": r.heuristic_p50_ms,
            })
        })
        .collect();
    serde_json::json!({
        "rows": rows,
        "sequences": cfg.sequences,
        "cycles": cfg.cycles,
        "seed": cfg.seed,
        "max_sqp_iterations": cfg.sqp.max_iter,
        "horizon_steps": cfg.formulation.n,
        "dt_s": cfg.formulation.dt,
    })
}

fn print_table(rows: &[BenchRow]) {
    println!(
        "{:<14} {:>9} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>6} {:>5} {:>5} {:>5} {:>9}",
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
        println!(
            "{:<14} {:>9} {:>7} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>6.2} {:>5} {:>5} {:>5} {:>9}",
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
        );
    }
    println!(
        "conv: cycles converged (planner: optimal); soft: cycles paying a soft violation; fail: unusable solves (planner: fallbacks)"
    );
}
