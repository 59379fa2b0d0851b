//! The same scene and seed give the same plans, bit for bit: a warm-started sequence run twice
//! from scratch produces identical trajectories at every cycle.

use iaplan::bench::{advance_traffic, cycle_inputs, realtime_settings};
use iaplan::formulation::{FormulationSettings, IaProblem, PlanRequest};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::{self, VehicleParams};
use iaplan_optim::{Ocp, SqpSolver, Trajectory};

fn sequence(seed: u64, count: usize, cycles: usize) -> Vec<Trajectory> {
    let params = VehicleParams::default();
    let fs = FormulationSettings::default();
    let mut scene = dense_two_lane(seed, count);
    let desired: Vec<f64> = scene.vehicles.iter().map(|v| v.speed).collect();
    let mut ego = scene.ego;
    let mut a_prev = 0.0;
    let lane = scene.road.nearest_lane(ego[vehicle::Y]);
    let mut solver: Option<SqpSolver> = None;
    let mut plans: Vec<Trajectory> = Vec::new();
    for _ in 0..cycles {
        let (preds, v_pre) = cycle_inputs(&scene, &ego, lane, &fs, &params);
        let req = PlanRequest {
            x0: ego,
            a_prev,
            v_pre: &v_pre,
            y_target: scene.road.lanes[lane].center,
            road: scene.road.edges(),
            obstacles: &preds,
        };
        let p = IaProblem::new(&params, &fs, &req).unwrap();
        let mut t = match plans.last() {
            Some(prev) => p.warm_start(prev),
            None => p.initial_guess(),
        };
        let s = match solver.as_mut() {
            Some(s) => {
                s.shift_curvature();
                s
            }
            None => solver.insert(SqpSolver::new(p.dims(), realtime_settings(3)).unwrap()),
        };
        s.solve(&p, &mut t).unwrap();
        ego.copy_from_slice(&t.xk(1)[..vehicle::NX]);
        a_prev = t.uk(0)[vehicle::ACCEL];
        advance_traffic(&mut scene, &desired, &ego, fs.dt);
        plans.push(t);
    }
    plans
}

#[test]
fn a_sequence_repeats_bit_for_bit() {
    for seed in [2, 5] {
        let a = sequence(seed, 12, 15);
        let b = sequence(seed, 12, 15);
        for (k, (pa, pb)) in a.iter().zip(&b).enumerate() {
            let same =
                pa.x.iter()
                    .chain(&pa.u)
                    .zip(pb.x.iter().chain(&pb.u))
                    .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "seed {seed}: cycle {k} differs");
        }
    }
}
