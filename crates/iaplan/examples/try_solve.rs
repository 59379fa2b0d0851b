use iaplan::formulation::*;
use iaplan::predict::{constant_velocity, CvNoise};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::VehicleParams;
use iaplan_optim::*;

fn main() {
    let params = VehicleParams::default();
    let settings = FormulationSettings::default();
    for seed in 0..10 {
        let count = 20;
        let sc = dense_two_lane(seed, count);
        let preds: Vec<_> = sc
            .vehicles
            .iter()
            .map(|v| constant_velocity(v, settings.n, settings.dt, CvNoise::default()))
            .collect();
        let lane = sc.road.nearest_lane(sc.ego[1]);
        let v_pre = iaplan::heuristic::follow_lane(
            sc.ego[0],
            params.l1 + 1.0,
            sc.ego[4],
            sc.desired_speed,
            sc.road.lanes[lane].center,
            4.0,
            &preds,
            settings.n,
            settings.dt,
            params.a_min,
            params.a_max,
            &Default::default(),
        );
        let req = PlanRequest {
            x0: sc.ego,
            a_prev: 0.0,
            v_pre: &v_pre,
            y_target: sc.road.lanes[lane].center,
            road: sc.road.edges(),
            obstacles: &preds,
        };
        let t0 = std::time::Instant::now();
        let p = IaProblem::new(&params, &settings, &req).unwrap();
        let build = t0.elapsed().as_secs_f64() * 1e3;
        let mut s = SqpSolver::new(p.dims(), SqpSettings::default()).unwrap();
        let g = p.initial_guess();
        let mut t = g.clone();
        let r = s.solve(&p, &mut t).unwrap();
        println!("seed {seed} stats {:?} build {build:.3} ms  SQP {:?} {:.3} ms obj {:.4} viol {:.2e} soft {:.2e} it {} qp {}", p.stats(), r.status, r.solve_time_s*1e3, r.objective, r.max_violation, r.max_soft_violation, r.iterations, r.qp_iterations);
        #[cfg(feature = "ipopt")]
        {
            let mut t2 = g.clone();
            let r2 = iaplan_optim::ipopt::solve(
                &p,
                &mut t2,
                &iaplan_optim::ipopt::IpoptSettings::default(),
            )
            .unwrap();
            println!(
                "         IPOPT {:?} {:.3} ms obj {:.4} viol {:.2e} soft {:.2e} it {}",
                r2.status,
                r2.solve_time_s * 1e3,
                r2.objective,
                r2.max_violation,
                r2.max_soft_violation,
                r2.iterations
            );
        }
    }
}
