//! The planning loop allocates nothing per solver iteration: once a solver has seen a problem
//! of a given size, solving it again (warm-started, as every receding-horizon cycle does)
//! performs no heap allocation at all — neither in the solver nor in the formulation's
//! evaluation. Counted with a global allocator that tallies every allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use iaplan::bench::{cycle_inputs, realtime_settings};
use iaplan::formulation::{FormulationSettings, IaProblem, PlanRequest};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::{self, VehicleParams};
use iaplan_optim::{Ocp, SqpSettings, SqpSolver};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    f();
    ALLOCATIONS.load(Ordering::SeqCst) - before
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
