//! The `iaplan` command line: definitions and glue only; the work lives in the library.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use iaplan::bench::{self, BenchConfig, BenchSolver};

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
    Serve(ServeArgs),
    /// Run one closed-loop scenario (a scenario file, or the built-in s1 / e2).
    #[command(
        after_help = "Examples:\n  iaplan sim --builtin s1\n  iaplan sim --builtin e2 --seed 3 --out out/e2-3\n  iaplan sim my_scenario.toml --json\n  iaplan sim --builtin e2 --seed 3 --write-scenario e2-3.toml   # then: iaplan sim e2-3.toml\n\nWrites trace.csv (SPEC §9), summary.json (SPEC §8 metrics) and scenario.toml into --out."
    )]
    Sim(SimArgs),
    /// The paper's E2 over a seed range, in parallel, with an aggregated table.
    #[command(
        after_help = "Examples:\n  iaplan e2 --seeds 0..20\n  iaplan e2 --seeds 0..50 --jobs 2 --out out/e2 --json\n  iaplan e2 --seeds 0..1000 --shard 3/8 --out out/e2-3   # every 8th seed from the 4th; then iaplan merge"
    )]
    E2(E2Args),
    /// Combine the output folders of `e2` or `compare` shards (or of any e2 batches) into the
    /// files and aggregate of one run over all their seeds.
    #[command(
        after_help = "Examples:\n  iaplan merge out/e2-0 out/e2-1 out/e2-2 --out out/e2\n  iaplan merge out/e2-shards/*/ --out out/e2 --json\n  iaplan merge out/compare-0 out/compare-1 --out out/compare\n\nReads each folder's e2_per_seed.json or compare_per_seed.json (exact per-seed metrics), puts\nthem in seed order and writes what one run over the same seeds writes, with the same numbers:\ne2_per_seed.csv, e2_per_seed.json and e2_summary.json, or compare's table, JSON, per-seed\nfiles and figures. The folders must be parts of one batch (same command, planners, traffic,\nplot seed and ablation); a seed in two folders, or a seed of the range in none, is an error."
    )]
    Merge(MergeArgs),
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
        after_help = "Examples:\n  iaplan compare --seeds 0..50 --out docs/compare\n  iaplan compare --seeds 0..10 --ablation-seeds 0..5 --json\n  iaplan compare --seeds 0..50 --shard 1/4 --out out/compare-1   # then iaplan merge\n\nWrites compare_per_seed.csv, compare_summary.json, compare_table.md, compare_per_seed.json\n(exact per-seed metrics), Fig. 13/14 for --plot-seed and the distributions over all seeds into\n--out. The ablation runs the IA planner with swept space-time collision rows on\n--ablation-seeds. A shard writes the tables and per-seed files of its seeds (no figures);\n`iaplan merge` of all shards writes what the whole run writes."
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
    /// A CommonRoad scenario's planning problem in closed loop, with its solution file
    /// (check it: bash tools/commonroad/setup.sh, then tools/commonroad/check.py).
    #[command(
        after_help = "Examples:\n  iaplan commonroad crates/iaplan/tests/data/commonroad/USA_US101-3_3_T-1.xml --out out/us101\n  iaplan commonroad scenario.xml --problem 1 --json\n\nWrites trace.csv (SPEC §9), summary.json, solution.xml (CommonRoadSolution, KS model of\nvehicle type 2, input vector) and replay.html into --out."
    )]
    Commonroad(iaplan::report::commonroad::CommonRoadArgs),
    /// Hostile input at scale: seeded request lines or scenario files, every answer checked.
    #[command(
        after_help = "Examples:\n  iaplan fuzz --cases 10000\n  iaplan fuzz --cases 1000000 --target scenario --jobs 2\n  iaplan fuzz --cases 1 --first 7596 --show\n\nPrints cases, plans, errors, panics, timeouts (more CPU time than --timeout-ms, or a valid scenario\nasking for more plant steps than the bound), violations (a non-finite number in a plan, an\nerror naming no field) and the slowest case; exits non-zero on a panic or violation.\nCase i of a seed is always the same input: --first i --cases 1 --show prints it."
    )]
    Fuzz(FuzzArgs),
    /// Many seeded dense short episodes with random faults, both traffic models, in parallel.
    #[command(
        after_help = "Examples:\n  iaplan soak --scenes 1000\n  iaplan soak --scenes 10000 --jobs 2 --json > soak.json\n  iaplan soak --first 17 --scenes 1 --out out/soak-scene-17   # one scene alone, with its files\n  iaplan soak --scenes 1000 --with-faults brake --without-faults cut-in   # a subset\n\nPrints collisions at fault and not at fault, panics, errors, off-road time, fallbacks, the\nworst min gap and every failed scene with the command that reruns it alone. Scene i of a seed\nis always the same scene; with --out, --scenes 1 writes its trace.csv, summary.json and\nscenario.toml (with its [faults]: `iaplan sim out/.../scenario.toml` runs it again).\nExits non-zero on an at-fault collision, a panic or an error."
    )]
    Soak(SoakArgs),
}

#[derive(clap::Args, Debug)]
struct SoakArgs {
    /// Number of scenes.
    #[arg(long, default_value_t = 100)]
    scenes: u64,
    /// Seed of the scenes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Index of the first scene (to rerun one: --first I --scenes 1).
    #[arg(long, default_value_t = 0)]
    first: u64,
    /// Traffic model: e2, interactive, or both (e2 for even scenes, interactive for odd).
    #[arg(long, default_value = "both")]
    traffic: String,
    /// Simulated time per scene [s].
    #[arg(long, default_value_t = 15.0)]
    duration: f64,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Output folder: soak.json, and with --scenes 1 the scene's run files.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
    /// Run only the scenes with every one of these faults on (comma-separated presets:
    /// noise, dropout, phantom, latency, skip, cut-in, brake, low-mu).
    #[arg(long, value_delimiter = ',')]
    with_faults: Vec<String>,
    /// Run only the scenes with none of these faults on.
    #[arg(long, value_delimiter = ',')]
    without_faults: Vec<String>,
}

#[derive(clap::Args, Debug)]
struct FuzzArgs {
    /// Number of cases.
    #[arg(long, default_value_t = 10_000)]
    cases: u64,
    /// What to fuzz: serve (request lines), scenario (TOML and JSON files) or faults
    /// (scenario files with every injected fault on and its fields mutated).
    #[arg(long, default_value = "serve")]
    target: String,
    /// Seed of the cases.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Index of the first case (to replay one: --first I --cases 1).
    #[arg(long, default_value_t = 0)]
    first: u64,
    /// A case that takes more CPU time than this counts as a timeout [ms].
    #[arg(long, default_value_t = 1000.0)]
    timeout_ms: f64,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Print each case's input before running it (with --cases 1 to replay one).
    #[arg(long)]
    show: bool,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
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
    /// Instead of the table, the planner's stage times per obstacle count (median and 99th
    /// percentile of the prediction, X-T searches with lane choice, NLP build, each SQP
    /// iteration's sensitivities, QP and line search, check and fallback).
    #[arg(long, conflicts_with_all = ["json", "out"])]
    profile: bool,
    /// A time budget per planning cycle of the planner rows [ms]; the table then counts the
    /// cycles over it and the plans that came from the deadline path.
    #[arg(long, value_name = "MS")]
    deadline_ms: Option<f64>,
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
struct ServeArgs {
    /// A time budget per planning cycle [ms]: the planner returns its best checked plan, the
    /// previous plan or the emergency stop once it has passed (results then depend on the
    /// machine; without it a run is reproducible bit for bit).
    #[arg(long, value_name = "MS")]
    deadline_ms: Option<f64>,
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
    /// E2 on a road with bends down to 400 m radius (SPEC §14).
    #[value(name = "e2-curved")]
    E2Curved,
    /// E2 on three lanes, the third at 100–130 km/h (SPEC §14).
    #[value(name = "e2-3lane")]
    E23lane,
    /// Three lanes; the route demands the rightmost (an exit lane, dense) by station 2500 m.
    Exit,
}

impl BuiltinArg {
    fn name(self) -> &'static str {
        match self {
            Self::S1 => "s1",
            Self::E2 => "e2",
            Self::E2Curved => "e2-curved",
            Self::E23lane => "e2-3lane",
            Self::Exit => "exit",
        }
    }
}

/// The seeded built-in scenarios a batch (`e2`, `compare`) runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BatchBuiltinArg {
    /// The paper's E2.
    E2,
    /// E2 with bends down to 400 m radius.
    #[value(name = "e2-curved")]
    E2Curved,
    /// E2 on three lanes.
    #[value(name = "e2-3lane")]
    E23lane,
    /// The exit: the rightmost lane by station 2500 m.
    Exit,
}

impl BatchBuiltinArg {
    fn name(self) -> &'static str {
        match self {
            Self::E2 => "e2",
            Self::E2Curved => "e2-curved",
            Self::E23lane => "e2-3lane",
            Self::Exit => "exit",
        }
    }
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
    /// Seed of the built-in E2 (and of the other seeded built-ins).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl ScenarioArgs {
    fn load(&self) -> Result<iaplan::sim::scenario::Scenario> {
        use iaplan::sim::scenario::Scenario;
        Ok(match (&self.scenario, self.builtin) {
            (Some(path), _) => Scenario::load(path)?,
            (None, Some(b)) => Scenario::builtin(b.name(), self.seed).expect("a built-in name"),
            (None, None) => {
                bail!("give a scenario file or --builtin s1|e2|e2-curved|e2-3lane|exit")
            }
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
    /// The planner: ia, baseline, ia-swept or external:CMD (a program speaking the planning
    /// service's line protocol, started once per run with `sh -c CMD`).
    #[arg(long, default_value = "ia")]
    planner: String,
    /// Traffic model of the built-in E2: e2 (the paper's) or interactive (MOBIL lane
    /// changes, IDM time gap 1.0 s).
    #[arg(long, default_value = "e2")]
    traffic: String,
    /// Inject faults, a comma-separated list of presets: noise, dropout, phantom, latency,
    /// skip, cut-in, brake, low-mu, or all (added to the scenario's [faults]).
    #[arg(long)]
    faults: Option<String>,
    /// A time budget per planning cycle [ms]: the planner returns its best checked plan, the
    /// previous plan or the emergency stop once it has passed (results then depend on the
    /// machine; without it a run is reproducible bit for bit).
    #[arg(long, value_name = "MS")]
    deadline_ms: Option<f64>,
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
    /// Comma-separated planners (ia, baseline, ia-swept, external:CMD), in table order;
    /// without it, the IA planner and the baseline.
    #[arg(long)]
    planners: Option<String>,
    /// Traffic model: e2 (the paper's) or interactive (MOBIL lane changes, IDM time gap
    /// 1.0 s).
    #[arg(long, default_value = "e2")]
    traffic: String,
    /// Run only shard K of N (K from 0): every N-th seed of --seeds from the K-th, for every
    /// planner, and likewise of --ablation-seeds (a shard may have none of those); the plot
    /// seed's runs go with the shard that runs it (shard 0 when it is outside --seeds).
    /// `iaplan merge` combines the shards' folders.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// A time budget per planning cycle [ms]: the planner returns its best checked plan, the
    /// previous plan or the emergency stop once it has passed (results then depend on the
    /// machine; without it a run is reproducible bit for bit).
    #[arg(long, value_name = "MS")]
    deadline_ms: Option<f64>,
    /// The seeded built-in scenario: e2, e2-curved, e2-3lane or exit (SPEC §14).
    #[arg(long, value_enum, default_value = "e2")]
    builtin: BatchBuiltinArg,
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
    /// The scenario the traces ran on, for its road (default: the scenario.toml beside the
    /// first --trace, which `iaplan sim` writes; without one, the paper's two-lane road). A
    /// road along a reference line is drawn with its lane markings: Fig. 13 in road
    /// coordinates (station, offset) and `road_world`, the road and the runs in the world.
    #[arg(long)]
    scenario: Option<PathBuf>,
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
    /// Run only shard K of N (K from 0): every N-th seed of the range from the K-th, for a
    /// job array; `iaplan merge` combines the shards' folders.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Output folder for e2_per_seed.csv, e2_per_seed.json and e2_summary.json.
    #[arg(long, default_value = "out/e2")]
    out: PathBuf,
    /// The planner: ia, baseline, ia-swept or external:CMD.
    #[arg(long, default_value = "ia")]
    planner: String,
    /// Traffic model: e2 (the paper's) or interactive (MOBIL lane changes, IDM time gap
    /// 1.0 s).
    #[arg(long, default_value = "e2")]
    traffic: String,
    /// A time budget per planning cycle [ms]: the planner returns its best checked plan, the
    /// previous plan or the emergency stop once it has passed (results then depend on the
    /// machine; without it a run is reproducible bit for bit).
    #[arg(long, value_name = "MS")]
    deadline_ms: Option<f64>,
    /// The seeded built-in scenario: e2, e2-curved, e2-3lane or exit (SPEC §14).
    #[arg(long, value_enum, default_value = "e2")]
    builtin: BatchBuiltinArg,
    /// Print the aggregate as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct MergeArgs {
    /// Output folders of `iaplan e2` or of `iaplan compare` (shards or whole runs).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder of the merged batch (default out/e2, or out/compare for comparisons).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the aggregate as one JSON object (as `e2 --json` or `compare --json`).
    #[arg(long)]
    json: bool,
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => cmd_demo(a),
        Command::Plan(a) => cmd_plan(a),
        Command::Sim(a) => cmd_sim(a),
        Command::Serve(a) => cmd_serve(a),
        Command::Replay(a) => cmd_replay(a),
        Command::Plot(a) => cmd_plot(a),
        Command::Compare(a) => cmd_compare(a),
        Command::E2(a) => cmd_e2(a),
        Command::Merge(a) => cmd_merge(a),
        Command::Bench(a) => cmd_bench(a),
        Command::Sumo(a) => iaplan::report::sumo::command(&a).map(|s| println!("{s}")),
        Command::Commonroad(a) => iaplan::report::commonroad::command(&a).map(|s| println!("{s}")),
        Command::Fuzz(a) => cmd_fuzz(a),
        Command::Soak(a) => cmd_soak(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn cmd_demo(a: DemoArgs) -> Result<()> {
    let s1 = iaplan::demo::run_s1(&a.out)?;
    let quiet = a.json || !show_progress();
    let mut progress = |t: f64| {
        if !quiet {
            eprint!("\r  E2 seed {}: simulated {t:4.0} s", a.seed);
        }
    };
    let e2 = iaplan::demo::run_e2(&a.out, a.seed, &mut progress)?;
    if !quiet {
        eprintln!();
    }
    let summary = iaplan::demo::DemoSummary::new(&s1, &e2, a.seed);
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        print!("{}", summary.text());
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
    use iaplan::report::compare::{write_comparison, CompareConfig};
    let cfg = CompareConfig {
        seeds: a.seeds,
        ablation_seeds: a.ablation_seeds,
        plot_seed: a.plot_seed,
        jobs: a.jobs,
        out: a.out,
        planners: a
            .planners
            .as_deref()
            .map(iaplan::report::PlannerKind::parse_list)
            .transpose()
            .map_err(anyhow::Error::msg)?,
        traffic: a.traffic.parse().map_err(anyhow::Error::msg)?,
        shard: match &a.shard {
            Some(s) => iaplan::sim::batch::Shard::parse(s)?,
            None => iaplan::sim::batch::Shard::WHOLE,
        },
        builtin: a.builtin.name().to_string(),
    };
    let quiet = a.json;
    let progress = |k: &iaplan::report::PlannerKind, done: usize, total: usize| {
        if !quiet {
            progress_bar(&format!("{:<14} ", k.name()), done, total, "seeds");
        }
    };
    let out = write_comparison(&cfg, &run_options(a.deadline_ms)?, &progress)?;
    print_compare(&out, a.json)
}

fn print_compare(out: &iaplan::report::compare::CompareOutput, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(&out.report)?);
        return Ok(());
    }
    println!("{}", out.table);
    for f in &out.files {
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
        written.extend(iaplan::report::write_bench_figure(&a.out, &v)?);
    }
    if !a.trace.is_empty() {
        let mut traces = Vec::new();
        for (i, path) in a.trace.iter().enumerate() {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let label = a.label.get(i).cloned().unwrap_or_else(|| {
                path.parent().and_then(|p| p.file_name()).map_or_else(
                    || format!("run {}", i + 1),
                    |n| n.to_string_lossy().into_owned(),
                )
            });
            traces.push((label, text));
        }
        let beside = a.trace[0].with_file_name("scenario.toml");
        let scenario = match &a.scenario {
            Some(path) => Some(iaplan::sim::scenario::Scenario::load(path)?),
            None if beside.is_file() => Some(
                iaplan::sim::scenario::Scenario::load(&beside)
                    .with_context(|| format!("reading the road of {}", beside.display()))?,
            ),
            None => None,
        };
        written.extend(iaplan::report::write_trace_figures_on(
            &a.out,
            &a.title,
            &traces,
            scenario.as_ref(),
        )?);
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
    let quiet = !show_progress();
    let result = iaplan::sim::run::run(&scenario, &opts, &mut |t| {
        if !quiet {
            eprint!("\r  simulated {t:5.0} s of at most {duration:.0} s");
        }
    })?;
    if !quiet {
        eprintln!();
    }
    let data = iaplan::replay::replay_data(&scenario, &result, &opts.vehicle);
    let title = format!("{} (seed {}): IA planner", scenario.name, scenario.seed);
    iaplan::replay::write_replay_html(&a.out, &data, &title)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("wrote {}", a.out.display());
    Ok(())
}

fn cmd_serve(a: ServeArgs) -> Result<()> {
    use std::io::{BufRead, Write};
    let mut service = iaplan::service::Service::new(
        iaplan::vehicle::VehicleParams::default(),
        planner_settings(a.deadline_ms)?,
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
    let kind = iaplan::report::PlannerKind::parse(&a.planner).map_err(anyhow::Error::msg)?;
    let traffic: iaplan::sim::traffic_model::TrafficModel =
        a.traffic.parse().map_err(anyhow::Error::msg)?;
    let mut scenario = a.scenario.load()?;
    if a.scenario
        .builtin
        .is_some_and(|b| !matches!(b, BuiltinArg::S1))
    {
        traffic.apply(&mut scenario);
    }
    if let Some(t) = a.tyre {
        scenario.sim.tyre = match t {
            TyreArg::Linear => TyreSpec::Linear,
            TyreArg::Fiala => TyreSpec::Fiala,
        };
    }
    if let Some(list) = &a.faults {
        let presets =
            iaplan::sim::faults::FaultSpec::from_presets(list).map_err(anyhow::Error::msg)?;
        scenario.faults.merge(&presets);
    }
    if let Some(path) = &a.write_scenario {
        scenario.save(path)?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    let opts = iaplan::sim::run::with_latency(&scenario, &run_options(a.deadline_ms)?);
    let duration = scenario.duration_s;
    let quiet = a.json || !show_progress();
    let mut progress = |t: f64| {
        if !quiet {
            eprint!("\r  simulated {t:5.0} s of at most {duration:.0} s");
        }
    };
    let mut planner = kind.planner(&opts)?;
    let result = iaplan::sim::run::run_with(&scenario, &opts, planner.as_mut(), &mut progress)?;
    drop(planner);
    if !quiet {
        eprintln!();
    }
    iaplan::report::runs::write_run(&a.out, &scenario, &result)?;
    let m = &result.metrics;
    if a.json {
        println!("{}", serde_json::to_string(m)?);
        return Ok(());
    }
    print!("{}", iaplan::report::runs::run_summary(m, &a.out));
    Ok(())
}

fn cmd_e2(a: E2Args) -> Result<()> {
    let quiet = a.json;
    let progress = |done: usize, total: usize| {
        if !quiet {
            progress_bar("", done, total, "seeds");
        }
    };
    let opts = run_options(a.deadline_ms)?;
    let shard = match &a.shard {
        Some(s) => iaplan::sim::batch::Shard::parse(s)?,
        None => iaplan::sim::batch::Shard::WHOLE,
    };
    let kind = iaplan::report::PlannerKind::parse(&a.planner).map_err(anyhow::Error::msg)?;
    let traffic = a.traffic.parse().map_err(anyhow::Error::msg)?;
    let e2 = iaplan::report::runs::write_builtin_with(
        &kind,
        a.builtin.name(),
        traffic,
        &a.seeds,
        shard,
        a.jobs,
        &a.out,
        &opts,
        &progress,
    )?;
    print_e2(&e2, &a.out, a.json);
    Ok(())
}

fn cmd_merge(a: MergeArgs) -> Result<()> {
    use iaplan::report::merge::{merge_read, read_parts, Merged};
    let parts = read_parts(&a.dirs)?;
    let out = a.out.unwrap_or_else(|| match parts[0].1.command.as_str() {
        "compare" => PathBuf::from("out/compare"),
        _ => PathBuf::from("out/e2"),
    });
    match merge_read(&parts, &out)? {
        Merged::E2(e2) => print_e2(&e2, &out, a.json),
        Merged::Compare(c) => print_compare(&c, a.json)?,
    }
    Ok(())
}

fn print_e2(e2: &iaplan::report::runs::E2Output, out: &std::path::Path, json: bool) {
    if json {
        println!("{}", e2.json);
        return;
    }
    print!("{}", e2.table());
    println!(
        "wrote {}/{{e2_per_seed.csv, e2_per_seed.json, e2_summary.json}}",
        out.display()
    );
}

/// The default planner settings with `--deadline-ms`, checked (a bad value is an error
/// naming `deadline_ms`).
fn planner_settings(deadline_ms: Option<f64>) -> Result<iaplan::planner::PlannerSettings> {
    let s = iaplan::planner::PlannerSettings {
        deadline_ms,
        ..Default::default()
    };
    s.validate(&iaplan::vehicle::VehicleParams::default())
        .context("--deadline-ms")?;
    Ok(s)
}

/// The default run options with `--deadline-ms` in the planner's settings.
fn run_options(deadline_ms: Option<f64>) -> Result<iaplan::sim::run::RunOptions> {
    let mut opts = iaplan::sim::run::RunOptions::default();
    opts.planner.deadline_ms = deadline_ms;
    opts.planner
        .validate(&opts.vehicle)
        .context("--deadline-ms")?;
    Ok(opts)
}

/// Whether progress is drawn: only when stderr is a terminal, so logs get no `\r` lines.
fn show_progress() -> bool {
    std::io::stderr().is_terminal()
}

/// A progress bar on stderr: `prefix [####    ] done/total unit`, a newline when done; nothing
/// when stderr is not a terminal.
fn progress_bar(prefix: &str, done: usize, total: usize, unit: &str) {
    if !show_progress() {
        return;
    }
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
        deadline_ms: a.deadline_ms,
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
    cfg.validate()?;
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
    if a.profile {
        print!(
            "{}",
            bench::format_profile(&bench::profile(&cfg, &mut progress))
        );
        return Ok(());
    }
    let report = bench::BenchReport::new(&cfg, bench::run(&cfg, &mut progress));
    if let Some(path) = &a.out {
        iaplan::report::write_file(path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", iaplan::report::bench::bench_table(&report.rows));
    }
    Ok(())
}

fn cmd_fuzz(a: FuzzArgs) -> Result<()> {
    use iaplan::fuzz::{case_input, run_fuzz, FuzzSettings, Target};
    let target = Target::parse(&a.target).map_err(anyhow::Error::msg)?;
    let settings = FuzzSettings {
        target,
        cases: a.cases,
        seed: a.seed,
        first: a.first,
        timeout_ms: a.timeout_ms,
        jobs: a.jobs,
        ..FuzzSettings::default()
    };
    if a.show {
        for i in a.first..a.first + a.cases.min(100) {
            println!("case {i}:\n{}", case_input(&settings, i));
        }
    }
    let start = std::time::Instant::now();
    let line = |r: &iaplan::fuzz::FuzzReport| r.summary_line(start.elapsed().as_secs_f64());
    let r = run_fuzz(&settings, &|r| {
        if r.cases % 10_000 == 0 {
            eprintln!("{}", line(r));
        }
    });
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("{}", line(&r));
        for (i, what) in &r.failures {
            let cut: String = what.chars().take(300).collect();
            println!("  case {i}: {cut}");
        }
    }
    if r.panics + r.violations > 0 {
        bail!("{} panics, {} violations", r.panics, r.violations);
    }
    Ok(())
}

fn cmd_soak(a: SoakArgs) -> Result<()> {
    use iaplan::sim::soak::{run_soak, soak_scene, SoakSettings, SoakTraffic};
    if !(a.duration > 0.0 && a.duration <= 3600.0) {
        bail!(
            "invalid --duration = {}: must lie in (0, 3600] s",
            a.duration
        );
    }
    let settings = SoakSettings {
        scenes: a.scenes,
        seed: a.seed,
        first: a.first,
        traffic: SoakTraffic::parse(&a.traffic).map_err(anyhow::Error::msg)?,
        duration_s: a.duration,
        jobs: a.jobs,
        with_faults: a.with_faults,
        without_faults: a.without_faults,
    };
    settings.validate().map_err(anyhow::Error::msg)?;
    let quiet = a.json;
    let progress = |done: usize, total: usize| {
        if !quiet {
            progress_bar("", done, total, "scenes");
        }
    };
    let report = run_soak(&settings, &progress)?;
    if let Some(out) = &a.out {
        let text = serde_json::to_string_pretty(&report)?;
        iaplan::io::write_atomic(&out.join("soak.json"), format!("{text}\n").as_bytes())
            .with_context(|| format!("writing {}", out.join("soak.json").display()))?;
        if a.scenes == 1 {
            // The one scene again, with its trace (the same run: runs are deterministic).
            let scene = soak_scene(&settings, a.first);
            let opts = iaplan::sim::run::RunOptions::default();
            let result = iaplan::sim::run::run(&scene, &opts, &mut |_| {})?;
            iaplan::report::runs::write_run(out, &scene, &result)?;
        }
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", report.summary(a.duration));
        if let Some(out) = &a.out {
            println!("wrote {}/soak.json", out.display());
            if a.scenes == 1 {
                println!(
                    "wrote {}/{{trace.csv, summary.json, scenario.toml}}",
                    out.display()
                );
            }
        }
    }
    if report.collisions_at_fault + report.panics + report.errors > 0 {
        bail!(
            "{} at-fault collisions, {} panics, {} errors",
            report.collisions_at_fault,
            report.panics,
            report.errors
        );
    }
    Ok(())
}
