//! The planning loop allocates nothing per solver iteration: once a solver has seen a problem
//! of a given size, solving it again (warm-started, as every receding-horizon cycle does)
//! performs no heap allocation at all — neither in the solver nor in the formulation's
//! evaluation. The whole planning cycle is held at the allocations it was measured with.
//! Counted with a global allocator that tallies every allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use iaplan::bench::{cycle_inputs, realtime_settings};
use iaplan::formulation::{FormulationSettings, IaProblem, PlanRequest};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::{self, VehicleParams};
use iaplan_optim::{Ocp, SqpSettings, SqpSolver};

/// Allocations per steady planning cycle through [`Planner::plan_into`] (see
/// `a_steady_planning_cycle_allocates_no_more_than_measured`): none.
const S1_MEASURED: usize = 0;
const DENSE_MEASURED: usize = 0;
/// The same through [`Planner::plan`], which returns a new answer each cycle (its states,
/// inputs, `v_pre` and checked predictions: two vectors per car).
const PLAN_S1_MEASURED: usize = 17;
const PLAN_DENSE_MEASURED: usize = 51;

struct Counting;

thread_local! {
    /// This thread's allocations (per thread, so that tests running in parallel do not count
    /// each other's; a `const` cell without destructor, so reading it never allocates).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn a_repeated_solve_allocates_nothing() {
    let params = VehicleParams::default();
    let fs = FormulationSettings::default();
    let scene = dense_two_lane(3, 20);
    let lane = scene.road.nearest_lane(scene.ego[vehicle::Y]);
    let (preds, v_pre) = cycle_inputs(&scene, &scene.ego, lane, &fs, &params);
    let req = PlanRequest {
        x0: scene.ego,
        a_prev: 0.0,
        v_pre: &v_pre,
        y_target: scene.road.lanes[lane].center,
        road: scene.road.edges(),
        obstacles: &preds,
    };
    let problem = IaProblem::new(&params, &fs, &req).unwrap();
    assert!(problem.stats().collision_rows > 0);
    for settings in [SqpSettings::default(), realtime_settings(3)] {
        let mut solver = SqpSolver::new(problem.dims(), settings).unwrap();
        let mut first = problem.initial_guess();
        let r = solver.solve(&problem, &mut first).unwrap();
        assert!(r.iterations >= 1);
        // Same size again, from a perturbed guess so that the solver really iterates.
        let mut again = problem.initial_guess();
        for (k, v) in again.u.iter_mut().enumerate() {
            *v += 1e-3 * ((k % 7) as f64 - 3.0);
        }
        let mut iterations = 0;
        let n = allocations_during(|| {
            let r = solver.solve(&problem, &mut again).unwrap();
            iterations = r.iterations;
        });
        assert!(iterations >= 1);
        assert_eq!(
            n, 0,
            "{n} allocations in a solve of {iterations} iterations"
        );
    }
}

/// Allocations of each [`Planner::plan_into`] call (with `reuse`, else [`Planner::plan`]) of
/// a warm-started closed loop on `scene` after `warm_up` cycles (the ego moved to each plan's
/// next state, the traffic on at constant speed, as `iaplan bench` drives it).
fn plan_allocations(
    mut scene: iaplan::scene::generate::DenseScene,
    warm_up: usize,
    cycles: usize,
    reuse: bool,
) -> Vec<usize> {
    use iaplan::bench::{advance_traffic, keep_in_window};
    use iaplan::planner::{PlanStatus, Planner, PlannerSettings, Scene};
    use iaplan::predict::{constant_velocity, CvNoise};
    let params = VehicleParams::default();
    let mut planner = Planner::new(params, PlannerSettings::default()).unwrap();
    let (n, dt) = (
        planner.settings().formulation.n,
        planner.settings().formulation.dt,
    );
    let desired: Vec<f64> = scene.vehicles.iter().map(|v| v.speed).collect();
    let (mut ego, mut a_prev) = (scene.ego, 0.0);
    let mut counts = Vec::new();
    let mut answer: Option<iaplan::planner::Plan> = None;
    for cycle in 0..warm_up + cycles {
        keep_in_window(&mut scene, ego[vehicle::X]);
        let preds: Vec<_> = scene
            .vehicles
            .iter()
            .map(|v| constant_velocity(v, n, dt, CvNoise::default()))
            .collect();
        let sc = Scene {
            t: cycle as f64 * dt,
            road: &scene.road,
            ego,
            a_prev,
            obstacles: &preds,
            desired_speed: scene.desired_speed,
            route_lane: None,
        };
        // The answer is written over the last one, as a loop that keeps one `Plan` does.
        let count = allocations_during(|| match answer.as_mut().filter(|_| reuse) {
            Some(p) => planner.plan_into(&sc, p).unwrap(),
            None => answer = Some(planner.plan(&sc).unwrap()),
        });
        let plan = answer.as_ref().unwrap();
        assert_ne!(plan.status, PlanStatus::Fallback, "cycle {cycle}");
        if cycle >= warm_up {
            counts.push(count);
        }
        ego = plan.states[1];
        ego[vehicle::VX] = ego[vehicle::VX].clamp(params.vx_min, params.vx_max);
        a_prev = plan.inputs[0][vehicle::ACCEL];
        advance_traffic(&mut scene, &desired, &ego, dt);
    }
    counts
}

/// The whole planning cycle in steady state, on S1 and on a dense scene with 20 cars, the
/// answer written over the last one ([`Planner::plan_into`]): it allocates nothing. The X–T
/// profiles are found in the vectors of the last answer's scored lanes (and the scored lanes
/// in that answer's vector), the lane choice's copy of the predictions for a neighbouring
/// lane's merge window, the planner's copies of the predictions (capped, searched, checked
/// with the followers at the plan's speed), the answer's states, inputs and `v_pre`, the
/// remembered plan and warm start, the NLP (rebuilt in place), the solver, the X–T search's
/// working memory and the formulation's circle coverings in their own kept allocations.
/// Through [`Planner::plan`] (a new answer each cycle) the count is 51 at 20 cars and 17 on
/// S1. This test holds both counts where they were measured, so that a new allocation in the
/// loop is seen.
#[test]
fn a_steady_planning_cycle_allocates_no_more_than_measured() {
    let params = VehicleParams::default();
    let s1 = iaplan::scene::scenarios::s1(&params);
    let s1 = iaplan::scene::generate::DenseScene {
        road: s1.road,
        ego: s1.ego,
        vehicles: s1.vehicles,
        desired_speed: s1.desired_speed,
    };
    for (name, scene, most, most_plan) in [
        ("S1", s1, S1_MEASURED, PLAN_S1_MEASURED),
        (
            "20 cars",
            dense_two_lane(3, 20),
            DENSE_MEASURED,
            PLAN_DENSE_MEASURED,
        ),
    ] {
        for (call, reuse, most) in [("plan_into", true, most), ("plan", false, most_plan)] {
            let counts = plan_allocations(scene.clone(), 5, 15, reuse);
            let worst = *counts.iter().max().unwrap();
            eprintln!("{name}, {call}: allocations per cycle {counts:?}");
            assert!(
                worst <= most,
                "{name}, {call}: {worst} allocations in a cycle, more than the {most} measured: \
                 {counts:?}"
            );
        }
    }
}

/// The X–T search keeps its working memory per thread: searched again (the next cycle's
/// traffic, the other lane), it allocates only the three vectors of the profile it returns.
#[test]
fn a_repeated_xt_search_allocates_only_its_profile() {
    use iaplan::heuristic::{search_lane, XtEgo, XtParams};
    let params = VehicleParams::default();
    let fs = FormulationSettings::default();
    let scene = dense_two_lane(3, 20);
    let (preds, _) = cycle_inputs(&scene, &scene.ego, 0, &fs, &params);
    let (ego, xt) = (XtEgo::of(&params), XtParams::default());
    let search = |lane: usize, s0: f64| {
        let l = scene.road.lanes[lane];
        search_lane(
            s0,
            scene.ego[vehicle::VX],
            0.0,
            scene.desired_speed,
            l.center,
            l.width,
            &preds,
            fs.n,
            fs.dt,
            &ego,
            &xt,
        )
        .unwrap()
    };
    let x0 = scene.ego[vehicle::X];
    // Warm-up: each lane once (the buffers grow to what the searches need).
    for lane in [0, 1] {
        let first = search(lane, x0);
        assert!(first.expansions > 10, "{}", first.expansions);
    }
    for (lane, s0) in [(0, x0), (1, x0), (0, x0 + 0.5), (1, x0 - 0.5)] {
        let n = allocations_during(|| {
            std::hint::black_box(search(lane, s0));
        });
        assert_eq!(n, 3, "lane {lane} from {s0}: {n} allocations");
    }
    // Written into a profile of an earlier search, it allocates nothing, and finds the same.
    let mut out = search(0, x0);
    for (lane, s0) in [(1, x0), (0, x0 + 0.5), (1, x0 - 0.5)] {
        let l = scene.road.lanes[lane];
        let n = allocations_during(|| {
            iaplan::heuristic::search_lane_into(
                s0,
                scene.ego[vehicle::VX],
                0.0,
                scene.desired_speed,
                l.center,
                l.width,
                &preds,
                fs.n,
                fs.dt,
                &ego,
                &xt,
                &mut out,
            )
            .unwrap();
        });
        assert_eq!(n, 0, "lane {lane} from {s0}: {n} allocations");
        assert_eq!(out, search(lane, s0));
    }
}

/// The planner rebuilds each cycle's NLP in the last one's allocations: the rebuilt problem is
/// the one `IaProblem::new` builds, field for field and bit for bit, and rebuilding at a size
/// it has held before allocates nothing.
#[test]
fn a_rebuilt_problem_is_the_new_one_and_allocates_nothing() {
    let params = VehicleParams::default();
    let fs = FormulationSettings::default();
    let request_of = |seed: u64, cars: usize| {
        let scene = dense_two_lane(seed, cars);
        let lane = scene.road.nearest_lane(scene.ego[vehicle::Y]);
        let (preds, v_pre) = cycle_inputs(&scene, &scene.ego, lane, &fs, &params);
        (scene, lane, preds, v_pre)
    };
    let (sa, la, pa, va) = request_of(3, 20);
    let (sb, lb, pb, vb) = request_of(5, 10);
    let req = |s: &iaplan::scene::generate::DenseScene, l: usize, p, v| PlanRequest {
        x0: s.ego,
        a_prev: 0.3,
        v_pre: v,
        y_target: s.road.lanes[l].center,
        road: s.road.edges(),
        obstacles: p,
    };
    let (ra, rb) = (req(&sa, la, &pa, &va), req(&sb, lb, &pb, &vb));
    let mut p = IaProblem::new(&params, &fs, &ra).unwrap();
    p.rebuild(&params, &fs, &rb).unwrap();
    let fresh = IaProblem::new(&params, &fs, &rb).unwrap();
    assert_ne!(p.dims(), IaProblem::new(&params, &fs, &ra).unwrap().dims());
    assert_eq!(format!("{p:?}"), format!("{fresh:?}"));
    let n = allocations_during(|| p.rebuild(&params, &fs, &ra).unwrap());
    assert_eq!(n, 0, "{n} allocations in a rebuild");
    assert_eq!(
        format!("{p:?}"),
        format!("{:?}", IaProblem::new(&params, &fs, &ra).unwrap())
    );
}
