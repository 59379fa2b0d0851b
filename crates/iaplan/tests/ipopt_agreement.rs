//! Our SQP solver against IPOPT on the IA formulation of seeded dense two-lane scenes.
//!
//! * (a) From the same initial guess our objective is no worse than IPOPT's (relative 1e-3).
//! * (b) Both solutions meet every constraint within 1e-4, judged by a checker written here
//!   from the trajectory alone, independent of both solvers and of the formulation's row code:
//!   dynamics through `vehicle::step`, slip and lateral acceleration from the formulas typed
//!   out below, road edges, boxes, jerk, circle clearance (plain distance, a necessary form of
//!   the chance-constrained row), and oriented-rectangle overlap by the separating axis test.
//!   Scenes where both solvers pay for a soft violation are infeasible scenes: counted,
//!   excluded from (b), and at most 10 % of the scenes.
//! * (c) Warm-started receding-horizon sequences: every cycle's status is usable.
//!
//! Run with `cargo test --release -p iaplan --features ipopt --test ipopt_agreement -- --nocapture`.
#![cfg(feature = "ipopt")]

mod common;

use std::time::Instant;

use common::{build_cycle, first_cycle, Cycle};
use iaplan::formulation::collision::circle_covering;
use iaplan::formulation::{FormulationSettings, IaProblem, A_PREV};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::{self, VehicleParams, DELTA, R, THETA, VX, VY, X, Y};
use iaplan_optim::ipopt::{self, IpoptSettings};
use iaplan_optim::{evaluate, Ocp, SolveReport, SqpSettings, SqpSolver, Trajectory};

/// Constraint tolerance of the independent check.
const TOL: f64 = 1e-4;
/// Soft violation above which a solver is said to have given up a soft row.
const SOFT_TOL: f64 = 1e-4;
/// Obstacle counts the scenes cycle through.
const COUNTS: [usize; 5] = [4, 8, 12, 16, 20];

// The requirements, typed out (SPEC §2–3, the paper's Table 1).
const SLIP_MAX: f64 = 0.052;
const A_MIN: f64 = -2.0;
const A_MAX: f64 = 2.0;
const GAMMA_MAX: f64 = std::f64::consts::FRAC_PI_2;
const DELTA_MAX: f64 = 0.5;
const VX_MIN: f64 = 5.0;
const JERK_STEP: f64 = 4.0 * 0.5;
const ROAD_Y_MIN: f64 = 0.0;
const ROAD_Y_MAX: f64 = 8.0;
const MARGIN: f64 = 0.2;
const EGO_LENGTH: f64 = 4.8;
const EGO_WIDTH: f64 = 1.875;
/// Ego rectangle centre relative to the CG along the heading: midway between the axles,
/// (l1 − l2)/2 = (1.18 − 1.77)/2.
const EGO_RECT_OFFSET: f64 = -0.295;

fn rollover_limit() -> f64 {
    // W·g/(2·h_g)·η
    1.875 * 9.81 / (2.0 * 0.72) * 0.5
}

/// Slip angles of the bicycle model: α_f = δ − (vy + l1·r)/vx, α_r = (l2·r − vy)/vx.
fn slip(p: &VehicleParams, x: &[f64]) -> (f64, f64) {
    let af = x[DELTA] - (x[VY] + p.l1 * x[R]) / x[VX];
    let ar = (p.l2 * x[R] - x[VY]) / x[VX];
    (af, ar)
}

/// Lateral acceleration a_y = (F_yf·cosδ + F_yr)/m with F_y = 2·Cα·α (two tyres per axle).
fn lateral_accel(p: &VehicleParams, x: &[f64]) -> f64 {
    let (af, ar) = slip(p, x);
    (2.0 * p.c_af * af * x[DELTA].cos() + 2.0 * p.c_ar * ar) / p.mass
}

/// An oriented rectangle: centre, heading, half length, half width.
#[derive(Debug, Clone, Copy)]
struct Rect {
    cx: f64,
    cy: f64,
    th: f64,
    hl: f64,
    hw: f64,
}

/// Separating-axis test: the largest gap along the four face normals (positive = separated
/// along that axis, so the rectangles are disjoint; negative = they overlap by that much).
fn rect_gap(a: &Rect, b: &Rect) -> f64 {
    let axes = |r: &Rect| {
        let (s, c) = r.th.sin_cos();
        [(c, s), (-s, c)]
    };
    let (aa, ba) = (axes(a), axes(b));
    let (dx, dy) = (b.cx - a.cx, b.cy - a.cy);
    let radius = |r: &Rect, ax: [(f64, f64); 2], n: (f64, f64)| {
        r.hl * (ax[0].0 * n.0 + ax[0].1 * n.1).abs() + r.hw * (ax[1].0 * n.0 + ax[1].1 * n.1).abs()
    };
    aa.iter()
        .chain(ba.iter())
        .map(|&n| (dx * n.0 + dy * n.1).abs() - radius(a, aa, n) - radius(b, ba, n))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// What the independent check found: the largest violation per requirement (0 = met).
#[derive(Debug, Clone, Copy, Default)]
struct Check {
    dynamics: f64,
    slip: f64,
    rollover: f64,
    road: f64,
    bounds: f64,
    jerk: f64,
    /// Largest shortfall of the plain centre distance below r_e + r_o + margin.
    clearance: f64,
    /// Smallest separating-axis gap between the ego and any obstacle rectangle (negative = overlap).
    rect_gap: f64,
    /// Where the worst clearance shortfall is: (step, obstacle).
    clearance_at: (usize, usize),
}

impl Check {
    fn soft_worst(&self) -> f64 {
        self.slip
            .max(self.rollover)
            .max(self.road)
            .max(self.jerk)
            .max(self.clearance)
    }
    fn hard_worst(&self) -> f64 {
        self.dynamics.max(self.bounds)
    }
    fn ok(&self) -> bool {
        self.hard_worst() <= TOL && self.soft_worst() <= TOL && self.rect_gap >= 0.0
    }
}

/// Recomputes every requirement from the trajectory alone.
fn independent_check(c: &Cycle, fs: &FormulationSettings, t: &Trajectory) -> Check {
    let p = VehicleParams::default();
    let problem = &c.problem;
    let n = problem.dims().n;
    let x0 = problem.x0();
    let mut ck = Check {
        rect_gap: f64::INFINITY,
        ..Check::default()
    };
    // dynamics, x_0 included; the 8th state is the previous acceleration
    for (a, b) in t.xk(0).iter().zip(x0) {
        ck.dynamics = ck.dynamics.max((a - b).abs());
    }
    for k in 0..n {
        let xk: vehicle::State = t.xk(k)[..vehicle::NX].try_into().unwrap();
        let uk: vehicle::Input = t.uk(k).try_into().unwrap();
        let next = vehicle::step(&p, &problem.discretisation(k), &xk, &uk);
        let x1 = t.xk(k + 1);
        for i in 0..vehicle::NX {
            ck.dynamics = ck.dynamics.max((next[i] - x1[i]).abs());
        }
        ck.dynamics = ck.dynamics.max((x1[A_PREV] - uk[vehicle::ACCEL]).abs());
    }
    // inputs and jerk
    let mut a_before = x0[A_PREV];
    for k in 0..n {
        let u = t.uk(k);
        let (g, a) = (u[vehicle::GAMMA], u[vehicle::ACCEL]);
        ck.bounds = ck
            .bounds
            .max(g.abs() - GAMMA_MAX)
            .max(A_MIN - a)
            .max(a - A_MAX);
        ck.jerk = ck.jerk.max((a - a_before).abs() - JERK_STEP);
        a_before = a;
    }
    // the ego's circles: the formulation's offsets must be the covering of the ego rectangle
    let (offsets, r_e) = problem.ego_circles();
    let (rect_off, r_cover) = circle_covering(EGO_LENGTH, EGO_WIDTH, fs.ego_circles);
    assert!(
        (r_e - r_cover).abs() < 1e-12,
        "ego radius {r_e} vs covering {r_cover}"
    );
    for (o, ro) in offsets.iter().zip(&rect_off) {
        assert!(
            (o - (ro + EGO_RECT_OFFSET)).abs() < 1e-12,
            "ego offsets {offsets:?}"
        );
    }
    let obstacle_circles: Vec<(Vec<f64>, f64)> = c
        .preds
        .iter()
        .map(|o| circle_covering(o.length, o.width, fs.obstacle_circles))
        .collect();
    let ay_max = rollover_limit();
    for k in 0..=n {
        let x = t.xk(k);
        ck.bounds = ck
            .bounds
            .max(x[DELTA].abs() - DELTA_MAX)
            .max(VX_MIN - x[VX]);
        let (af, ar) = slip(&p, x);
        ck.slip = ck.slip.max(af.abs() - SLIP_MAX).max(ar.abs() - SLIP_MAX);
        ck.rollover = ck.rollover.max(lateral_accel(&p, x).abs() - ay_max);
        let (s, co) = x[THETA].sin_cos();
        let ego_centres: Vec<(f64, f64)> = offsets
            .iter()
            .map(|o| (x[X] + o * co, x[Y] + o * s))
            .collect();
        for &(_, ey) in &ego_centres {
            ck.road = ck
                .road
                .max(ROAD_Y_MIN + r_e - ey)
                .max(ey - (ROAD_Y_MAX - r_e));
        }
        let ego_rect = Rect {
            cx: x[X] + EGO_RECT_OFFSET * co,
            cy: x[Y] + EGO_RECT_OFFSET * s,
            th: x[THETA],
            hl: 0.5 * EGO_LENGTH,
            hw: 0.5 * EGO_WIDTH,
        };
        for (oi, o) in c.preds.iter().enumerate() {
            let [px, py, th] = o.poses[k];
            let (os, oc) = th.sin_cos();
            let (ref offs, r_o) = obstacle_circles[oi];
            let need = r_e + r_o + MARGIN;
            for &(ex, ey) in &ego_centres {
                for oo in offs {
                    let d = ((ex - px - oo * oc).powi(2) + (ey - py - oo * os).powi(2)).sqrt();
                    if need - d > ck.clearance {
                        ck.clearance = need - d;
                        ck.clearance_at = (k, oi);
                    }
                }
            }
            let orect = Rect {
                cx: px,
                cy: py,
                th,
                hl: 0.5 * o.length,
                hw: 0.5 * o.width,
            };
            ck.rect_gap = ck.rect_gap.min(rect_gap(&ego_rect, &orect));
        }
    }
    ck
}

fn sqp_settings() -> SqpSettings {
    SqpSettings {
        max_iter: 200,
        ..SqpSettings::default()
    }
}

/// Largest |lateral acceleration| and |y − y_target| over the plan (to tell a solution that
/// weaves from one that drives straight).
fn lateral_summary(c: &Cycle, t: &Trajectory) -> (f64, f64) {
    let p = VehicleParams::default();
    (1..=t.n()).fold((0.0f64, 0.0f64), |(ay, dy), k| {
        let x = t.xk(k);
        (ay.max(lateral_accel(&p, x).abs()), dy.max((x[Y] - c.y_target).abs()))
    })
}

#[derive(Debug)]
struct SceneResult {
    seed: u64,
    count: usize,
    ours: SolveReport,
    theirs: SolveReport,
    obj_ours: f64,
    obj_theirs: f64,
    check_ours: Check,
    check_theirs: Check,
    t_ours: f64,
    t_theirs: f64,
    lat_ours: (f64, f64),
    lat_theirs: (f64, f64),
}

fn solve_scene(seed: u64, count: usize, fs: &FormulationSettings) -> SceneResult {
    let c = first_cycle(seed, count, fs);
    let problem: &IaProblem = &c.problem;
    let guess = problem.initial_guess();

    let mut ours_t = guess.clone();
    let mut solver = SqpSolver::new(problem.dims(), sqp_settings()).expect("valid settings");
    let start = Instant::now();
    let ours = solver
        .solve(problem, &mut ours_t)
        .expect("our solver accepts the problem");
    let t_ours = start.elapsed().as_secs_f64();

    let mut theirs_t = guess.clone();
    let start = Instant::now();
    let theirs = ipopt::solve(problem, &mut theirs_t, &IpoptSettings::default())
        .expect("IPOPT accepts the problem");
    let t_theirs = start.elapsed().as_secs_f64();

    SceneResult {
        seed,
        count,
        obj_ours: evaluate(problem, &ours_t).objective(),
        obj_theirs: evaluate(problem, &theirs_t).objective(),
        lat_ours: lateral_summary(&c, &ours_t),
        lat_theirs: lateral_summary(&c, &theirs_t),
        check_ours: independent_check(&c, fs, &ours_t),
        check_theirs: independent_check(&c, fs, &theirs_t),
        ours,
        theirs,
        t_ours,
        t_theirs,
    }
}

#[test]
fn sqp_matches_or_beats_ipopt_and_both_solutions_are_feasible() {
    let fs = FormulationSettings::default();
    let scenes = 50u64;
    let mut failures: Vec<String> = Vec::new();
    let mut infeasible = Vec::new();
    let (mut max_gap, mut min_gap) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut t_ours, mut t_theirs) = (0.0, 0.0);
    let (mut it_ours, mut it_theirs) = (0, 0);
    let mut ipopt_unusable = 0;
    let mut min_rect_gap = f64::INFINITY;
    for seed in 0..scenes {
        let count = COUNTS[seed as usize % COUNTS.len()];
        let r = solve_scene(seed, count, &fs);
        t_ours += r.t_ours;
        t_theirs += r.t_theirs;
        it_ours += r.ours.iterations;
        it_theirs += r.theirs.iterations;
        let tag = format!("seed {} ({} cars)", r.seed, r.count);
        eprintln!(
            "{tag}: ours {} obj {:.6} soft {:.2e} [{} it, {:.1} ms] | ipopt {} obj {:.6} soft {:.2e} [{} it, {:.1} ms]",
            r.ours.status,
            r.obj_ours,
            r.ours.max_soft_violation,
            r.ours.iterations,
            1e3 * r.t_ours,
            r.theirs.status,
            r.obj_theirs,
            r.theirs.max_soft_violation,
            r.theirs.iterations,
            1e3 * r.t_theirs
        );
        if !r.ours.status.is_usable() {
            failures.push(format!(
                "{tag}: our status {} ({:?})",
                r.ours.status, r.ours
            ));
        }
        if !r.theirs.status.is_usable() {
            ipopt_unusable += 1;
        }
        // (a) objective
        let gap = (r.obj_ours - r.obj_theirs) / r.obj_theirs.abs().max(1e-12);
        max_gap = max_gap.max(gap);
        min_gap = min_gap.min(gap);
        if r.obj_ours > r.obj_theirs * (1.0 + 1e-3) + 1e-6 {
            failures.push(format!(
                "{tag}: (a) our objective {:.9} > IPOPT's {:.9} (relative gap {gap:.3e}; ours {}, IPOPT {}; max |a_y| / max |y − y_target|: ours {:.3} m/s² / {:.3} m, IPOPT {:.3} m/s² / {:.3} m)",
                r.obj_ours, r.obj_theirs, r.ours.status, r.theirs.status,
                r.lat_ours.0, r.lat_ours.1, r.lat_theirs.0, r.lat_theirs.1
            ));
        }
        // (b) feasibility, unless both agree the scene is infeasible
        let both_soft =
            r.ours.max_soft_violation > SOFT_TOL && r.theirs.max_soft_violation > SOFT_TOL;
        if both_soft {
            infeasible.push(seed);
            eprintln!(
                "{tag}: infeasible for both (soft {:.3e} / {:.3e}); ours {:?}, IPOPT {:?}",
                r.ours.max_soft_violation,
                r.theirs.max_soft_violation,
                r.check_ours,
                r.check_theirs
            );
            continue;
        }
        for (who, ck) in [("ours", &r.check_ours), ("IPOPT", &r.check_theirs)] {
            min_rect_gap = min_rect_gap.min(ck.rect_gap);
            if !ck.ok() {
                failures.push(format!("{tag}: (b) {who} violates a constraint: {ck:?}"));
            }
        }
    }
    let infeasible_share = infeasible.len() as f64 / scenes as f64;
    if infeasible_share > 0.10 {
        failures.push(format!(
            "{} of {scenes} scenes infeasible for both solvers (more than 10 %): seeds {infeasible:?}",
            infeasible.len()
        ));
    }
    eprintln!(
        "SUMMARY scenes {scenes} | max relative objective gap (ours − IPOPT)/IPOPT {max_gap:.3e} (min {min_gap:.3e}) | infeasible for both {} {infeasible:?} | IPOPT unusable {ipopt_unusable} | smallest rectangle gap {min_rect_gap:.3} m | time ours {:.3} s ({} it), IPOPT {:.3} s ({} it)",
        infeasible.len(),
        t_ours,
        it_ours,
        t_theirs,
        it_theirs
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn warm_started_sequences_stay_usable() {
    let fs = FormulationSettings::default();
    let params = VehicleParams::default();
    let (seeds, cycles) = (10u64, 50usize);
    let mut failures = Vec::new();
    let mut total = 0.0;
    let mut solves = 0;
    let mut max_ms: f64 = 0.0;
    let mut soft_cycles = 0;
    let mut overlaps = 0;
    for seed in 0..seeds {
        let count = COUNTS[seed as usize % COUNTS.len()];
        let mut scene = dense_two_lane(seed, count);
        let mut ego = scene.ego;
        let mut a_prev = 0.0;
        let lane = scene.road.nearest_lane(ego[Y]);
        let mut solver =
            SqpSolver::new(first_cycle(seed, count, &fs).problem.dims(), sqp_settings())
                .expect("valid settings");
        let mut previous: Option<Trajectory> = None;
        for cycle in 0..cycles {
            // keep the traffic within −60 … +250 m of the ego (as the benchmark does)
            for v in &mut scene.vehicles {
                let rel = v.x - ego[X];
                if rel > 250.0 {
                    v.x -= 310.0;
                } else if rel < -60.0 {
                    v.x += 310.0;
                }
            }
            let c = build_cycle(&scene, &ego, a_prev, lane, &params, &fs);
            let problem = &c.problem;
            let mut traj = match previous.take() {
                Some(prev) => {
                    solver.shift_curvature();
                    problem.warm_start(&prev)
                }
                None => problem.initial_guess(),
            };
            let start = Instant::now();
            let report = solver.solve(problem, &mut traj).expect("valid problem");
            let dt = start.elapsed().as_secs_f64();
            total += dt;
            max_ms = max_ms.max(1e3 * dt);
            solves += 1;
            if !report.status.is_usable() {
                failures.push(format!(
                    "seed {seed} ({count} cars) cycle {cycle}: status {} ({report:?}); independent check {:?}",
                    report.status,
                    independent_check(&c, &fs, &traj)
                ));
            }
            let ck = independent_check(&c, &fs, &traj);
            if report.max_soft_violation > SOFT_TOL {
                soft_cycles += 1;
            }
            if ck.rect_gap < 0.0 {
                overlaps += 1;
            }
            if report.max_soft_violation > SOFT_TOL || ck.rect_gap < 0.0 {
                eprintln!(
                    "seed {seed} ({count} cars) cycle {cycle}: {} soft {:.3e}, rectangle gap {:.3} m, clearance shortfall {:.3} m at (step, obstacle) {:?}",
                    report.status, report.max_soft_violation, ck.rect_gap, ck.clearance, ck.clearance_at
                );
            }
            if report.status.is_usable() && ck.hard_worst() > TOL {
                failures.push(format!(
                    "seed {seed} cycle {cycle}: usable status but hard violation {ck:?}"
                ));
            }
            // advance: the ego to the plan's x_1, traffic at constant speed
            ego.copy_from_slice(&traj.xk(1)[..vehicle::NX]);
            ego[VX] = ego[VX].clamp(params.vx_min, params.vx_max);
            a_prev = traj.uk(0)[vehicle::ACCEL];
            for v in &mut scene.vehicles {
                v.x += v.speed * fs.dt;
            }
            previous = Some(traj);
        }
    }
    eprintln!(
        "SUMMARY warm-started: {seeds} sequences × {cycles} cycles = {solves} solves | unusable {} | cycles with soft violation > {SOFT_TOL:e}: {soft_cycles} | plans with a rectangle overlap: {overlaps} | ours total {:.3} s, mean {:.2} ms, max {:.2} ms",
        failures.len(),
        total,
        1e3 * total / solves as f64,
        max_ms
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
