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
    /// The paper's S1 (one plan, Fig. 9-11) and one E2 seed in closed loop, into --out.
    #[command(after_help = "Examples:\n  iaplan demo\n  iaplan demo --out my-folder --json")]
    Demo(DemoArgs),
    /// Answer one planning request (SPEC §10's JSON) with one response line.
    #[command(
        after_help = "Examples:\n  iaplan plan request.json\n  iaplan plan - < request.json\n  iaplan plan --s1 > s1_request.json\n\nThe request is one JSON object: t, road.lanes[{center, width}], ego{x, y, heading, vx, vy,\nyaw_rate, steer, accel}, vehicles[{id, x, y, heading, speed, length, width}],\ndesired_speed, target_lane (null or a lane index). x, y are rectangle centres."
    )]
    Plan(PlanArgs),
    /// The planning service (SPEC §10): one JSON request per line on stdin, one JSON response
    /// per line on stdout.
    #[command(
        after_help = "Examples:\n  iaplan serve < requests.jsonl > responses.jsonl\n  iaplan plan --s1 | tr -d '\\n' | iaplan serve\n\nState is kept between requests (histories for prediction, the warm start, the held lane);\n\"reset\": true starts a new episode. A line that cannot be used gets {\"error\": \"...\"}."
    )]
    Serve,
    /// Run one closed-loop scenario (a scenario file, or the built-in s1 / e2).
    #[command(
        after_help = "Examples:\n  iaplan sim --builtin s1\n  iaplan sim --builtin e2 --seed 3 --out out/e2-3\n  iaplan sim my_scenario.toml --json\n  iaplan sim --builtin e2 --seed 3 --write-scenario e2-3.toml   # then: iaplan sim e2-3.toml\n\nWrites trace.csv (SPEC §9), summary.json (SPEC §8 metrics) and scenario.toml into --out."
    )]
    Sim(SimArgs),
    /// The paper's E2 over a seed range, in parallel, with an aggregated table.
    #[command(
        after_help = "Examples:\n  iaplan e2 --seeds 0..20\n  iaplan e2 --seeds 0..50 --jobs 2 --out out/e2 --json"
    )]
    E2(E2Args),
    /// Draw the paper's figures from run outputs: Fig. 13/14 from traces, Fig. 15 from a
    /// benchmark.
    #[command(
        after_help = "Examples:\n  iaplan bench --json > bench.json && iaplan plot --bench bench.json\n  iaplan sim --builtin e2 --seed 3 --out out/e2-3 && iaplan plot --trace out/e2-3/trace.csv\n  iaplan plot --trace a/trace.csv --label IA --trace b/trace.csv --label other --out figs"
    )]
    Plot(PlotArgs),
    /// Run a scenario and write its browser replay (one self-contained HTML file).
    #[command(
        after_help = "Examples:\n  iaplan replay --builtin e2 --seed 3 --out out/e2-3.html\n  iaplan replay my_scenario.toml --out my.html\n\nOpen the file in any browser (no network needed): play/pause (space), speed, scrubber, zoom."
    )]
    Replay(ReplayArgs),
    /// The IA planner against the paper's baseline (Werling + MPDM) on identical E2 traffic.
    #[command(
        after_help = "Examples:\n  iaplan compare --seeds 0..50 --out docs/compare\n  iaplan compare --seeds 0..10 --ablation-seeds 0..5 --json\n\nWrites compare_per_seed.csv, compare_summary.json, compare_table.md, Fig. 13/14 for --plot-seed\nand the distributions over all seeds into --out. The ablation runs the IA planner with swept\nspace-time collision rows on --ablation-seeds."
    )]
    Compare(CompareArgs),
    /// Planning time per cycle versus obstacles in range (the paper's Fig. 15).
    #[command(
        after_help = "Examples:\n  iaplan bench --quick\n  iaplan bench --mode converged\n  iaplan bench --solver all --json > bench.json\n  iaplan bench --obstacles 20 --sequences 20 --cycles 60"
    )]
    Bench(BenchArgs),
    /// The ego in SUMO's traffic over TraCI (install SUMO: bash tools/sumo/setup.sh).
    #[command(
        after_help = "Examples:\n  iaplan sumo --seed 3 --out out/sumo-3\n  iaplan sumo --seeds 0..10 --out out/sumo\n  iaplan sumo --config my.sumocfg --route E1,E2"
    )]
    Sumo(iaplan::sumo::batch::SumoArgs),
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
    /// Seed of the E2 run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BuiltinArg {
    /// The paper's S1 in closed loop (20 s).
    S1,
    /// The paper's E2 dense traffic (3000 m), seeded by --seed.
    E2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TyreArg {
    /// The planner's own linear tyres.
    Linear,
    /// Fiala's saturating tyres (model mismatch).
    Fiala,
}

/// Which scenario to run: a file, or a built-in one.
#[derive(clap::Args, Debug)]
struct ScenarioArgs {
    /// A scenario file (.toml or .json).
    #[arg(required_unless_present = "builtin", conflicts_with = "builtin")]
    scenario: Option<PathBuf>,
    /// A built-in scenario instead of a file.
    #[arg(long, value_enum)]
    builtin: Option<BuiltinArg>,
    /// Seed of the built-in E2.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl ScenarioArgs {
    fn load(&self) -> Result<iaplan::sim::scenario::Scenario> {
        use iaplan::sim::scenario::Scenario;
        Ok(match (&self.scenario, self.builtin) {
            (Some(path), _) => Scenario::load(path)?,
            (None, Some(BuiltinArg::S1)) => Scenario::s1(),
            (None, Some(BuiltinArg::E2)) => Scenario::e2(self.seed),
            (None, None) => bail!("give a scenario file or --builtin s1|e2"),
        })
    }
}

#[derive(clap::Args, Debug)]
struct SimArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Override the plant's tyre model.
    #[arg(long, value_enum)]
    tyre: Option<TyreArg>,
    /// Output folder.
    #[arg(long, default_value = "out/sim")]
    out: PathBuf,
    /// Write the scenario (e.g. the generated E2) to this file and stop.
    #[arg(long)]
    write_scenario: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct CompareArgs {
    /// Seeds, half-open: 0..50 is fifty seeds.
    #[arg(long, default_value = "0..50")]
    seeds: String,
    /// Seeds of the swept-rows ablation (slower), half-open; empty to skip.
    #[arg(long, default_value = "0..10")]
    ablation_seeds: String,
    /// The seed drawn in Fig. 13 and 14.
    #[arg(long, default_value_t = 0)]
    plot_seed: u64,
    /// Parallel runs (0 = one per core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Output folder.
    #[arg(long, default_value = "out/compare")]
    out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct PlotArgs {
    /// `bench --json` output: draws Fig. 15 (planning time vs obstacles).
    #[arg(long)]
    bench: Option<PathBuf>,
    /// A trace.csv: its ego drawn in Fig. 13 (lane vs position) and Fig. 14 (speed); repeat
    /// for several runs on the same road.
    #[arg(long)]
    trace: Vec<PathBuf>,
    /// A legend label per --trace, in order (default: the file's folder name).
    #[arg(long)]
    label: Vec<String>,
    /// Title of the figures.
    #[arg(long, default_value = "closed-loop run")]
    title: String,
    /// Output folder.
    #[arg(long, default_value = "out/plots")]
    out: PathBuf,
}

#[derive(clap::Args, Debug)]
struct ReplayArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The HTML file to write.
    #[arg(long, default_value = "out/replay.html")]
    out: PathBuf,
}

#[derive(clap::Args, Debug)]
struct E2Args {
    /// Seeds, half-open: 0..20 is twenty seeds.
    #[arg(long, default_value = "0..20")]
    seeds: String,
    /// Parallel runs (0 = one per core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Output folder for e2_per_seed.csv and e2_summary.json.
    #[arg(long, default_value = "out/e2")]
    out: PathBuf,
    /// Print the aggregate as one JSON object.
    #[arg(long)]
    json: bool,
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => cmd_demo(a),
        Command::Plan(a) => cmd_plan(a),
        Command::Sim(a) => cmd_sim(a),
        Command::Serve => cmd_serve(),
        Command::Replay(a) => cmd_replay(a),
        Command::Plot(a) => cmd_plot(a),
        Command::Compare(a) => cmd_compare(a),
        Command::E2(a) => cmd_e2(a),
        Command::Bench(a) => cmd_bench(a),
        Command::Sumo(a) => iaplan::sumo::batch::command(&a).map(|s| println!("{s}")),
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
    let quiet = a.json;
    let mut progress = |t: f64| {
        if !quiet {
            eprint!("\r  E2 seed {}: simulated {t:4.0} s", a.seed);
        }
    };
    let e2 = iaplan::demo::run_e2(&a.out, a.seed, &mut progress)?;
    if !quiet {
        eprintln!();
    }
    let files: Vec<String> = report
        .files
        .iter()
        .chain(&e2.files)
        .map(|f| f.display().to_string())
        .collect();
    let m = &e2.metrics;
    if a.json {
        let json = serde_json::json!({
            "s1": {
                "status": plan.status.as_str(),
                "target_lane": plan.target_lane,
                "y_end_m": centre.cy,
                "speed_end_mps": last[iaplan::vehicle::VX],
                "min_gap_m": plan.check.min_gap,
                "plan_ms": plan.timings.total_ms,
            },
            "e2": m,
            "files": files,
        });
        println!("{json}");
        return Ok(());
    }
    println!("S1 (merge right between car1 and car2 for the exit), one plan:");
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
    println!("E2 (3000 m, 40 cars, seed {}), closed loop:", a.seed);
    println!(
        "  reached x = 3000 m in {} s at {:.1} m/s mean; {} lane changes; {} collisions; plan p50 {:.2} ms, p99 {:.2} ms",
        m.travel_time_s.map_or("-".to_string(), |t| format!("{t:.1}")),
        m.mean_speed,
        m.lane_changes,
        m.collisions,
        m.plan_p50_ms,
        m.plan_p99_ms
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

fn cmd_compare(a: CompareArgs) -> Result<()> {
    use iaplan::sim::batch::{aggregate, parse_seeds, run_seeds_of, PlannerKind};
    use iaplan::sim::compare::{compare, write_seed_figures, CompareReport};
    use iaplan::sim::scenario::Scenario;
    let seeds = parse_seeds(&a.seeds).map_err(anyhow::Error::msg)?;
    let ablation = if a.ablation_seeds.trim().is_empty() {
        None
    } else {
        Some(parse_seeds(&a.ablation_seeds).map_err(anyhow::Error::msg)?)
    };
    let opts = iaplan::sim::run::RunOptions::default();
    let quiet = a.json;
    let progress = |k: PlannerKind, done: usize, total: usize| {
        if !quiet {
            progress_bar(&format!("{:<14} ", k.name()), done, total, "seeds");
        }
    };
    let kinds = [PlannerKind::Ia, PlannerKind::Baseline];
    let cmp = compare(&kinds, seeds, &Scenario::e2, &opts, a.jobs, &progress)?;
    let mut files = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> Result<()> {
        let path = a.out.join(name);
        iaplan::io::write_atomic(&path, bytes)
            .with_context(|| format!("writing {}", path.display()))?;
        files.push(path);
        Ok(())
    };
    write("compare_per_seed.csv", cmp.csv().as_bytes())?;
    let mut table = format!(
        "## IA planner vs Werling + MPDM on E2, seeds {}\n\n",
        a.seeds
    );
    table.push_str(&cmp.markdown());
    let ablation_aggs = match &ablation {
        Some(r) => {
            let swept = run_seeds_of(
                PlannerKind::IaSwept,
                r.clone(),
                &Scenario::e2,
                &opts,
                a.jobs,
                &|d, t| progress(PlannerKind::IaSwept, d, t),
            )?;
            let inst: Vec<_> = cmp.planners[0]
                .1
                .iter()
                .filter(|m| r.contains(&m.seed))
                .cloned()
                .collect();
            let abl = iaplan::sim::compare::Comparison {
                planners: vec![
                    (PlannerKind::Ia, inst.clone()),
                    (PlannerKind::IaSwept, swept.clone()),
                ],
            };
            table.push_str(&format!(
                "\n## Ablation: instantaneous vs swept collision rows, seeds {}\n\n",
                a.ablation_seeds
            ));
            table.push_str(&abl.markdown());
            Some(vec![
                aggregate(PlannerKind::Ia.name(), &inst),
                aggregate(PlannerKind::IaSwept.name(), &swept),
            ])
        }
        None => None,
    };
    write("compare_table.md", table.as_bytes())?;
    let report = CompareReport {
        planners: cmp.aggregates(),
        ablation: ablation_aggs,
    };
    write(
        "compare_summary.json",
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    files.extend(iaplan::plot::write_distributions(
        &a.out,
        "E2: IA planner vs Werling + MPDM, per seed",
        &cmp.distributions(),
    )?);
    files.extend(write_seed_figures(
        &a.out,
        &kinds,
        &Scenario::e2(a.plot_seed),
        &opts,
    )?);
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!("{table}");
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn cmd_plot(a: PlotArgs) -> Result<()> {
    if a.bench.is_none() && a.trace.is_empty() {
        bail!("nothing to draw: give --bench FILE and/or --trace FILE");
    }
    let mut written = Vec::new();
    if let Some(path) = &a.bench {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not the bench --json object", path.display()))?;
        let series = iaplan::plot::bench_series_from_json(&v)?;
        written.extend(iaplan::plot::write_bench_figure(
            &a.out,
            "Planning time per cycle (Fig. 15)",
            &series,
        )?);
    }
    if !a.trace.is_empty() {
        let mut runs = Vec::new();
        for (i, path) in a.trace.iter().enumerate() {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let label = a.label.get(i).cloned().unwrap_or_else(|| {
                path.parent().and_then(|p| p.file_name()).map_or_else(
                    || format!("run {}", i + 1),
                    |n| n.to_string_lossy().into_owned(),
                )
            });
            runs.push(iaplan::plot::run_series_from_trace(&label, &text)?);
        }
        let road = iaplan::scene::Road::two_lane();
        let edges = road.edges();
        let fig = iaplan::plot::RunFigure {
            title: a.title.clone(),
            lane_centres: road.lanes.iter().map(|l| l.center).collect(),
            road_y: (edges.y_min, edges.y_max),
            runs,
        };
        written.extend(iaplan::plot::write_run_figures(&a.out, &fig)?);
    }
    for f in written {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn cmd_replay(a: ReplayArgs) -> Result<()> {
    let scenario = a.scenario.load()?;
    let opts = iaplan::sim::run::RunOptions {
        keep_plans: true,
        ..Default::default()
    };
    let duration = scenario.duration_s;
    let result = iaplan::sim::run::run(&scenario, &opts, &mut |t| {
        eprint!("\r  simulated {t:5.0} s of at most {duration:.0} s");
    })?;
    eprintln!();
    let data = iaplan::replay::replay_data(&scenario, &result, &opts.vehicle);
    let title = format!("{} (seed {}): IA planner", scenario.name, scenario.seed);
    iaplan::replay::write_replay_html(&a.out, &data, &title)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("wrote {}", a.out.display());
    Ok(())
}

fn cmd_serve() -> Result<()> {
    use std::io::{BufRead, Write};
    let mut service = iaplan::service::Service::new(
        iaplan::vehicle::VehicleParams::default(),
        iaplan::planner::PlannerSettings::default(),
    )?;
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let line = match line {
            Ok(l) => l,
            Err(e) => {
                // Not UTF-8: answer and go on.
                writeln!(
                    out,
                    "{}",
                    iaplan::service::error_line(&format!("unreadable line: {e}"))
                )?;
                out.flush()?;
                continue;
            }
        };
        if line.trim().is_empty() {
            continue;
        }
        writeln!(out, "{}", service.handle_line(&line))?;
        out.flush()?;
    }
    Ok(())
}

fn cmd_sim(a: SimArgs) -> Result<()> {
    use iaplan::sim::scenario::TyreSpec;
    let mut scenario = a.scenario.load()?;
    if let Some(t) = a.tyre {
        scenario.sim.tyre = match t {
            TyreArg::Linear => TyreSpec::Linear,
            TyreArg::Fiala => TyreSpec::Fiala,
        };
    }
    if let Some(path) = &a.write_scenario {
        scenario.save(path)?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    let opts = iaplan::sim::run::RunOptions::default();
    let duration = scenario.duration_s;
    let mut progress = |t: f64| {
        if !a.json {
            eprint!("\r  simulated {t:5.0} s of at most {duration:.0} s");
        }
    };
    let result = iaplan::sim::run::run(&scenario, &opts, &mut progress)?;
    if !a.json {
        eprintln!();
    }
    let m = &result.metrics;
    let summary = serde_json::to_string_pretty(m)?;
    iaplan::io::write_atomic(
        &a.out.join("summary.json"),
        format!("{summary}\n").as_bytes(),
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    scenario.save(&a.out.join("scenario.toml"))?;
    if let Some(tr) = &result.trace {
        tr.write(&a.out.join("trace.csv"))
            .with_context(|| format!("writing {}", a.out.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string(m)?);
        return Ok(());
    }
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    println!(
        "{} (seed {}): {:.1} s simulated, {:.0} m driven",
        m.scenario, m.seed, m.duration_s, m.distance_m
    );
    println!(
        "  travel time {} s, mean speed {:.2} m/s (std {:.2})",
        opt(m.travel_time_s),
        m.mean_speed,
        m.speed_std
    );
    println!(
        "  collisions {}, off-road {:.2} s, smallest gap {} m, smallest TTC {} s",
        m.collisions,
        m.offroad_s,
        opt(m.min_gap_m),
        opt(m.min_ttc_s)
    );
    println!(
        "  lane changes {}, decision switches {}, RMS jerk {:.2} m/s³, max |a_y| {:.2} m/s²",
        m.lane_changes, m.decision_switches, m.rms_jerk, m.max_abs_lat_accel
    );
    println!(
        "  plans {}: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; fallbacks {}",
        m.plans, m.plan_p50_ms, m.plan_p99_ms, m.plan_max_ms, m.fallbacks
    );
    println!(
        "  wrote {}/{{trace.csv, summary.json, scenario.toml}}",
        a.out.display()
    );
    Ok(())
}

fn cmd_e2(a: E2Args) -> Result<()> {
    use iaplan::sim::batch::{aggregate, parse_seeds, per_seed_csv, run_seeds};
    let seeds = parse_seeds(&a.seeds).map_err(anyhow::Error::msg)?;
    let opts = iaplan::sim::run::RunOptions::default();
    let quiet = a.json;
    let progress = |done: usize, total: usize| {
        if !quiet {
            progress_bar("", done, total, "seeds");
        }
    };
    let metrics = run_seeds(
        seeds,
        &iaplan::sim::scenario::Scenario::e2,
        &opts,
        a.jobs,
        &progress,
    )?;
    let agg = aggregate("iaplan", &metrics);
    iaplan::io::write_atomic(
        &a.out.join("e2_per_seed.csv"),
        per_seed_csv("iaplan", &metrics).as_bytes(),
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    let json = serde_json::json!({ "planners": [agg] });
    iaplan::io::write_atomic(
        &a.out.join("e2_summary.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    if a.json {
        println!("{json}");
        return Ok(());
    }
    print_e2_table(&agg, &metrics);
    println!(
        "wrote {}/{{e2_per_seed.csv, e2_summary.json}}",
        a.out.display()
    );
    Ok(())
}

fn print_e2_table(agg: &iaplan::sim::batch::Aggregate, m: &[iaplan::sim::metrics::Metrics]) {
    let rows: [(&str, &iaplan::sim::batch::Stat, &str); 12] = [
        ("travel time [s]", &agg.travel_time_s, "max"),
        ("mean speed [m/s]", &agg.mean_speed, "min"),
        ("speed std [m/s]", &agg.speed_std, "max"),
        ("lane changes", &agg.lane_changes, "max"),
        ("decision switches", &agg.decision_switches, "max"),
        ("RMS jerk [m/s³]", &agg.rms_jerk, "max"),
        ("max |a_y| [m/s²]", &agg.max_abs_lat_accel, "max"),
        ("min gap [m]", &agg.min_gap_m, "min"),
        ("min TTC [s]", &agg.min_ttc_s, "min"),
        ("plan p50 [ms]", &agg.plan_p50_ms, "max"),
        ("plan p99 [ms]", &agg.plan_p99_ms, "max"),
        ("fallbacks", &agg.fallbacks, "max"),
    ];
    println!(
        "E2, {} seeds: {} collisions, {} of {} reached x = 3000 m, off-road worst {:.2} s",
        m.len(),
        agg.collisions,
        agg.reached_end,
        m.len(),
        agg.offroad_s.worst
    );
    println!("{:<20} {:>10} {:>10}", "metric", "mean", "worst");
    for (name, st, _) in rows {
        println!("{name:<20} {:>10.2} {:>10.2}", st.mean, st.worst);
    }
    println!(
        "{:>5} {:>8} {:>8} {:>6} {:>6} {:>8} {:>8} {:>9}",
        "seed", "travel", "speed", "lanes", "coll", "gap", "p99 ms", "fallback"
    );
    for x in m {
        println!(
            "{:>5} {:>8} {:>8.2} {:>6} {:>6} {:>8} {:>8.2} {:>9}",
            x.seed,
            x.travel_time_s.map_or("-".into(), |v| format!("{v:.1}")),
            x.mean_speed,
            x.lane_changes,
            x.collisions,
            x.min_gap_m.map_or("-".into(), |v| format!("{v:.1}")),
            x.plan_p99_ms,
            x.fallbacks
        );
    }
}

/// A progress bar on stderr: `prefix [####    ] done/total unit`, a newline when done.
fn progress_bar(prefix: &str, done: usize, total: usize, unit: &str) {
    let width = 30;
    let filled = done * width / total.max(1);
    eprint!(
        "\r{prefix}[{}{}] {done}/{total} {unit}",
        "#".repeat(filled),
        " ".repeat(width - filled)
    );
    if done == total {
        eprintln!();
    }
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
    let mut progress = |done: usize, total: usize| progress_bar("", done, total, "sequences");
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
