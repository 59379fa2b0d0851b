use iaplan::bench::*;
use iaplan::formulation::*;
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::VehicleParams;
use iaplan_optim::*;
fn main() {
    let params = VehicleParams::default();
    let fs = FormulationSettings::default();
    let mut rec = Vec::new();
    for seed in 0..5u64 {
        let mut scene = dense_two_lane(seed, 20);
        let desired: Vec<f64> = scene.vehicles.iter().map(|v| v.speed).collect();
        let mut ego = scene.ego; let mut a_prev = 0.0;
        let lane = scene.road.nearest_lane(ego[1]);
        let mut prev: Option<Trajectory> = None; let mut s: Option<SqpSolver> = None;
        for cyc in 0..40 {
            for v in &mut scene.vehicles { let rel = v.x - ego[0]; if rel > 250.0 { v.x -= 310.0 } else if rel < -60.0 { v.x += 310.0 } }
            let t0 = std::time::Instant::now();
            let (preds, v_pre) = cycle_inputs(&scene, &ego, lane, &fs, &params);
            let req = PlanRequest { x0: ego, a_prev, v_pre: &v_pre, y_target: scene.road.lanes[lane].center, road: scene.road.edges(), obstacles: &preds };
            let p = IaProblem::new(&params, &fs, &req).unwrap();
            let t1 = t0.elapsed().as_secs_f64()*1e3;
            let mut t = match &prev { Some(t) => p.warm_start(t), None => p.initial_guess() };
            let sol = s.get_or_insert_with(|| SqpSolver::new(p.dims(), realtime_settings(3)).unwrap());
            if prev.is_some() { sol.shift_curvature(); }
            let r = sol.solve(&p, &mut t).unwrap();
            rec.push((t0.elapsed().as_secs_f64()*1e3, t1, r.iterations, r.qp_iterations, p.stats().rows, r.max_soft_violation, seed, cyc));
            ego.copy_from_slice(&t.xk(1)[..7]); a_prev = t.uk(0)[1];
            advance_traffic(&mut scene, &desired, &ego, 0.5);
            prev = Some(t);
        }
    }
    rec.sort_by(|a, b| b.0.total_cmp(&a.0));
    for r in rec.iter().take(8) { println!("{:.2} ms (build {:.2}) sqp {} qp {} rows {} soft {:.2} seed {} cyc {}", r.0, r.1, r.2, r.3, r.4, r.5, r.6, r.7); }
    let n = rec.len(); let med = &rec[n/2]; println!("median {:.2} ms sqp {} qp {} rows {}", med.0, med.2, med.3, med.4);
}
