//! Our SQP solver against IPOPT on the IA formulation of seeded dense two-lane scenes.
//!
//! Both solvers start from the same cold initial guess on the same NLP. A solution is
//! *feasible* when its own soft violation (what the L1 penalty pays for) is at most 1e-4.
//! Every scene falls in one of four classes: both feasible, ours only infeasible, IPOPT only
//! infeasible, both infeasible. The cold guess can drive through a car; a local solver may
//! then stop at a local minimum that keeps a soft collision violation, so the classes other
//! than "both feasible" exist and are counted, not hidden. Asserted, per scene:
//!
//! * our status is usable;
//! * (a) where both are feasible, our objective at most 1e-5 (relative) above IPOPT's,
//!   whatever IPOPT's status (a `Failed`/`MaxIterations` IPOPT point is still a point of the
//!   same NLP). Measured: at most 1.3e-6 above (seed 35) and at most 3.6e-12 below (seed 17)
//!   — both solvers stop at their own convergence tolerances, so agreement to 1e-9 does not
//!   hold; the bound is the measurement rounded up to the next decade, the README states the
//!   same;
//! * (b) every solution (either solver) that is feasible by its own measure passes a checker
//!   written here from the trajectory alone, independent of both solvers and of the
//!   formulation's row code: dynamics through `vehicle::step`, slip and lateral acceleration
//!   from the formulas typed out below, road edges, boxes, jerk, circle clearance (plain
//!   distance, and the chance-constraint back-off typed out from the ellipse formula), and
//!   oriented-rectangle overlap by the separating axis test;
//! * (b′) every solution that is infeasible by its own measure is flagged by the checker too
//!   (a soft requirement violated by more than 1e-4 or a rectangle overlap): the two
//!   measurements agree;
//!
//! and over the scenes: every scene is feasible for both solvers (so (a) and (b) hold on all
//! of them). Earlier versions of the scenes (traffic behind the ego predicted at constant
//! speed into it) had infeasible ones; the classification is kept so that a regression shows
//! which scenes and why.
//!
//! * (c) Warm-started receding-horizon sequences: every cycle's status is usable.
//! * (d) IPOPT (Gauss–Newton Hessian, [`IpoptSettings::default`]) converges on every scene.
//!   With the limited-memory Hessian it stalls next to the optimum and ends in its restoration
//!   phase on most of them, after 900–2100 iterations.
//!
//! Run with `cargo test --release -p iaplan --features ipopt --test ipopt_agreement -- --nocapture`.
#![cfg(feature = "ipopt")]

mod common;

use std::time::Instant;

use common::check::*;
use common::{build_cycle, first_cycle, Cycle};
use iaplan::formulation::collision::{circle_covering, obstacle_circle_covering};
use iaplan::formulation::{FormulationSettings, IaProblem, A_PREV};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::{self, VehicleParams, DELTA, THETA, VX, X, Y};
use iaplan_optim::ipopt::{self, IpoptSettings};
use iaplan_optim::{evaluate, Ocp, SolveReport, SolveStatus, SqpSettings, SqpSolver, Trajectory};

/// Constraint tolerance of the independent check.
const TOL: f64 = 1e-4;
/// Soft violation above which a solver is said to have given up a soft row.
const SOFT_TOL: f64 = 1e-4;
/// Largest relative objective gap (ours − IPOPT)/|IPOPT| allowed where both are feasible
/// (the README's claim).
const MAX_REL_GAP: f64 = 1e-5;
/// Obstacle counts the scenes cycle through.
const COUNTS: [usize; 5] = [4, 8, 12, 16, 20];

/// What the independent check found: the largest violation per requirement (0 = met).
#[derive(Debug, Clone, Copy, Default)]
struct Check {
    dynamics: f64,
    slip: f64,
    rollover: f64,
    road: f64,
    bounds: f64,
    jerk: f64,
    /// Largest shortfall of the plain centre distance below D = r_e + r_o + margin.
    clearance: f64,
    /// Largest shortfall of the chance-constrained separation D·√(ΔᵀMΔ) below D, where M
    /// keeps Δ outside the ellipse with semi-axes D + κσᵢ along the covariance's principal
    /// axes (the collision row as specified; reduces to `clearance` without uncertainty).
    backoff: f64,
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
            .max(self.backoff)
    }
    fn hard_worst(&self) -> f64 {
        self.dynamics.max(self.bounds)
    }
    fn ok(&self) -> bool {
        self.hard_worst() <= TOL && self.soft_worst() <= TOL && self.rect_gap >= 0.0
    }
    /// Whether the checker sees a soft requirement violated or a rectangle overlap.
    fn flags_violation(&self) -> bool {
        self.soft_worst() > TOL || self.rect_gap < 0.0
    }
}

/// Chance-constrained separation D·√(ΔᵀMΔ) of Δ = (dx, dy) for covariance [σxx, σxy, σyy]:
/// along the principal axes e₁, e₂ of Σ (standard deviations σ₁, σ₂) the allowed ellipse has
/// semi-axes aᵢ = D + κσᵢ, so ΔᵀMΔ = (Δ·e₁/a₁)² + (Δ·e₂/a₂)².
fn chance_separation(dx: f64, dy: f64, d: f64, cov: [f64; 3]) -> f64 {
    let [sxx, sxy, syy] = cov;
    let mean = 0.5 * (sxx + syy);
    let root = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (s1, s2) = ((mean + root).max(0.0).sqrt(), (mean - root).max(0.0).sqrt());
    // principal direction of the larger eigenvalue
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (e1, e2) = ((phi.cos(), phi.sin()), (-phi.sin(), phi.cos()));
    let (a1, a2) = (d + KAPPA * s1, d + KAPPA * s2);
    let (p1, p2) = (dx * e1.0 + dy * e1.1, dx * e2.0 + dy * e2.1);
    d * ((p1 / a1).powi(2) + (p2 / a2).powi(2)).sqrt()
}

/// Recomputes every requirement from the trajectory alone.
fn independent_check(c: &Cycle, fs: &FormulationSettings, t: &Trajectory) -> Check {
    let p = VehicleParams::default();
    let problem = &c.problem;
    let n = problem.dims().n;
    let x0 = problem.x0();
    assert_eq!(
        fs.probability, PROBABILITY,
        "the checker's κ is typed out for p = {PROBABILITY}"
    );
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
        // the acceleration ramps from the 8th state to the input (`continuous_accel`)
        let d = problem.discretisation_at(k, xk[vehicle::VX]);
        let next = if fs.continuous_accel {
            vehicle::step_ramp(&p, &d, &xk, &uk, t.xk(k)[A_PREV])
        } else {
            vehicle::step(&p, &d, &xk, &uk)
        };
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
        .map(|o| {
            obstacle_circle_covering(
                o.length,
                o.width,
                fs.obstacle_circles,
                fs.obstacle_circle_radius_max,
            )
        })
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
                    let (dx, dy) = (ex - px - oo * oc, ey - py - oo * os);
                    let d = (dx * dx + dy * dy).sqrt();
                    if need - d > ck.clearance {
                        ck.clearance = need - d;
                        ck.clearance_at = (k, oi);
                    }
                    ck.backoff = ck
                        .backoff
                        .max(need - chance_separation(dx, dy, need, o.cov[k]));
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
        (
            ay.max(lateral_accel(&p, x).abs()),
            dy.max((x[Y] - c.y_target).abs()),
        )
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

/// Feasibility class of a scene (by each solver's own soft violation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Class {
    BothFeasible,
    OursOnlyInfeasible,
    IpoptOnlyInfeasible,
    BothInfeasible,
}

impl Class {
    const ALL: [Class; 4] = [
        Class::BothFeasible,
        Class::OursOnlyInfeasible,
        Class::IpoptOnlyInfeasible,
        Class::BothInfeasible,
    ];
    fn of(ours_feasible: bool, theirs_feasible: bool) -> Self {
        match (ours_feasible, theirs_feasible) {
            (true, true) => Class::BothFeasible,
            (false, true) => Class::OursOnlyInfeasible,
            (true, false) => Class::IpoptOnlyInfeasible,
            (false, false) => Class::BothInfeasible,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Class::BothFeasible => "both feasible",
            Class::OursOnlyInfeasible => "ours-only infeasible",
            Class::IpoptOnlyInfeasible => "IPOPT-only infeasible",
            Class::BothInfeasible => "both infeasible",
        }
    }
}

#[test]
fn sqp_matches_or_beats_ipopt_and_both_solutions_are_feasible() {
    let fs = FormulationSettings::default();
    let scenes = 50u64;
    let mut failures: Vec<String> = Vec::new();
    let mut seeds_of: Vec<(Class, Vec<u64>)> =
        Class::ALL.iter().map(|&c| (c, Vec::new())).collect();
    // relative objective gap (ours − IPOPT)/|IPOPT| over the both-feasible scenes
    let (mut max_gap, mut min_gap) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut t_ours, mut t_theirs) = (0.0, 0.0);
    let (mut it_ours, mut it_theirs) = (0, 0);
    let mut ipopt_unusable: Vec<(u64, String)> = Vec::new();
    let mut compared_unusable = 0;
    let mut min_rect_gap_feasible = f64::INFINITY;
    for seed in 0..scenes {
        let count = COUNTS[seed as usize % COUNTS.len()];
        let r = solve_scene(seed, count, &fs);
        t_ours += r.t_ours;
        t_theirs += r.t_theirs;
        it_ours += r.ours.iterations;
        it_theirs += r.theirs.iterations;
        let tag = format!("seed {} ({} cars)", r.seed, r.count);
        let ours_feasible = r.ours.max_soft_violation <= SOFT_TOL;
        let theirs_feasible = r.theirs.max_soft_violation <= SOFT_TOL;
        let class = Class::of(ours_feasible, theirs_feasible);
        seeds_of
            .iter_mut()
            .find(|(c, _)| *c == class)
            .expect("every class is listed")
            .1
            .push(seed);
        let gap = (r.obj_ours - r.obj_theirs) / r.obj_theirs.abs().max(1e-12);
        eprintln!(
            "{tag}: {} | ours {} obj {:.6} soft {:.2e} (checker soft {:.2e}, rect gap {:.3} m) [{} it, {:.1} ms] | ipopt {} obj {:.6} soft {:.2e} (checker soft {:.2e}, rect gap {:.3} m) [{} it, {:.1} ms] | gap {gap:.3e}",
            class.name(),
            r.ours.status,
            r.obj_ours,
            r.ours.max_soft_violation,
            r.check_ours.soft_worst(),
            r.check_ours.rect_gap,
            r.ours.iterations,
            1e3 * r.t_ours,
            r.theirs.status,
            r.obj_theirs,
            r.theirs.max_soft_violation,
            r.check_theirs.soft_worst(),
            r.check_theirs.rect_gap,
            r.theirs.iterations,
            1e3 * r.t_theirs
        );
        if class != Class::BothFeasible {
            eprintln!(
                "{tag}: {}; max |a_y| / max |y − y_target|: ours {:.3} m/s² / {:.3} m, IPOPT {:.3} m/s² / {:.3} m; ours {:?}, IPOPT {:?}",
                class.name(),
                r.lat_ours.0,
                r.lat_ours.1,
                r.lat_theirs.0,
                r.lat_theirs.1,
                r.check_ours,
                r.check_theirs
            );
        }
        if !r.ours.status.is_usable() {
            failures.push(format!(
                "{tag}: our status {} ({:?})",
                r.ours.status, r.ours
            ));
        }
        if !r.theirs.status.is_usable() {
            ipopt_unusable.push((seed, r.theirs.status.to_string()));
        }
        // (d) the reference itself converges (IPOPT with the Gauss–Newton Hessian, the
        // default): an objective comparison against a stalled reference proves little
        if r.theirs.status != SolveStatus::Converged {
            failures.push(format!("{tag}: (d) IPOPT ended {}", r.theirs.status));
        }
        // (a) objective, where both solutions are feasible; an unusable IPOPT status
        // (Failed, MaxIterations) still returns a feasible point of the same NLP from the same
        // start, so the same bound applies
        if class == Class::BothFeasible {
            max_gap = max_gap.max(gap);
            min_gap = min_gap.min(gap);
            if !r.theirs.status.is_usable() {
                compared_unusable += 1;
            }
            if gap > MAX_REL_GAP {
                failures.push(format!(
                    "{tag}: (a) both feasible, our objective {:.9} > IPOPT's {:.9} (relative gap {gap:.3e}; ours {}, IPOPT {}{}; max |a_y| / max |y − y_target|: ours {:.3} m/s² / {:.3} m, IPOPT {:.3} m/s² / {:.3} m)",
                    r.obj_ours,
                    r.obj_theirs,
                    r.ours.status,
                    r.theirs.status,
                    if r.theirs.status.is_usable() { "" } else { " (not usable)" },
                    r.lat_ours.0,
                    r.lat_ours.1,
                    r.lat_theirs.0,
                    r.lat_theirs.1
                ));
            }
        }
        // (b) a solution that claims feasibility is feasible by the independent check;
        // (b′) a solution that pays for a soft violation is flagged by the checker too
        for (who, report, ck) in [
            ("ours", &r.ours, &r.check_ours),
            ("IPOPT", &r.theirs, &r.check_theirs),
        ] {
            let soft = report.max_soft_violation;
            if soft <= SOFT_TOL {
                min_rect_gap_feasible = min_rect_gap_feasible.min(ck.rect_gap);
                if !ck.ok() {
                    failures.push(format!(
                        "{tag}: (b) {who} ({}) claims soft violation {soft:.3e} ≤ {SOFT_TOL:e} but the checker finds hard {:.3e}, soft {:.3e}, rectangle gap {:.3} m: {ck:?}",
                        report.status,
                        ck.hard_worst(),
                        ck.soft_worst(),
                        ck.rect_gap
                    ));
                }
            } else if !ck.flags_violation() {
                failures.push(format!(
                    "{tag}: (b′) {who} ({}) pays for soft violation {soft:.3e} > {SOFT_TOL:e} but the checker finds none (soft {:.3e}, rectangle gap {:.3} m): {ck:?}",
                    report.status,
                    ck.soft_worst(),
                    ck.rect_gap
                ));
            }
        }
    }
    let count_of = |c: Class| {
        seeds_of
            .iter()
            .find(|(k, _)| *k == c)
            .map_or(0, |(_, s)| s.len())
    };
    let share = |c: Class| count_of(c) as f64 / scenes as f64;
    if share(Class::BothFeasible) < 1.0 {
        failures.push(format!(
            "only {} of {scenes} scenes feasible for both: {seeds_of:?}",
            count_of(Class::BothFeasible)
        ));
    }
    let classes = seeds_of
        .iter()
        .map(|(c, s)| format!("{} {} {s:?}", c.name(), s.len()))
        .collect::<Vec<_>>()
        .join(", ");
    eprintln!(
        "SUMMARY scenes {scenes} | {classes} | both feasible: relative objective gap (ours − IPOPT)/IPOPT max {max_gap:.3e}, min {min_gap:.3e}, {compared_unusable} of them against an unusable IPOPT status | IPOPT unusable {} {ipopt_unusable:?} | smallest rectangle gap of a feasible solution {min_rect_gap_feasible:.3} m | time ours {:.3} s ({} it), IPOPT {:.3} s ({} it)",
        ipopt_unusable.len(),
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
            iaplan::bench::keep_in_window(&mut scene, ego[X]);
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
