use iaplan::formulation::*;
use iaplan::predict::{constant_velocity, CvNoise};
use iaplan::scene::generate::dense_two_lane;
use iaplan::vehicle::VehicleParams;
use iaplan_optim::*;

fn main() {
    let params = VehicleParams::default();
    let settings = FormulationSettings::default();
    let sc = dense_two_lane(0, 20);
    println!("ego {:?}", sc.ego);
    for v in &sc.vehicles {
        println!("  car {} x {:.1} y {:.1} v {:.1}", v.id, v.x, v.y, v.speed);
    }
    let preds: Vec<_> = sc
        .vehicles
        .iter()
        .map(|v| constant_velocity(v, settings.n, settings.dt, CvNoise::default()))
        .collect();
    let v_pre = vec![sc.desired_speed; settings.n + 1];
    let lane = sc.road.nearest_lane(sc.ego[1]);
    let req = PlanRequest {
        x0: sc.ego,
        a_prev: 0.0,
        v_pre: &v_pre,
        y_target: sc.road.lanes[lane].center,
        road: sc.road.edges(),
        obstacles: &preds,
    };
    let p = IaProblem::new(&params, &settings, &req).unwrap();
    let g = p.initial_guess();
    #[cfg(feature = "ipopt")]
    {
        let mut t2 = g.clone();
        let r2 =
            iaplan_optim::ipopt::solve(&p, &mut t2, &iaplan_optim::ipopt::IpoptSettings::default())
                .unwrap();
        println!("IPOPT {:?}", r2);
        for k in 0..=p.dims().n {
            let x = t2.xk(k).to_vec();
            let u = if k < p.dims().n {
                t2.uk(k).to_vec()
            } else {
                vec![0.0; 2]
            };
            let mut gv = vec![0.0; p.dims().ng[k]];
            p.constraints(k, &x, &u, &mut gv, None);
            for (j, row) in p.rows(k).iter().enumerate() {
                let viol = (row.lo - gv[j]).max(gv[j] - row.hi);
                if viol > 1e-3 {
                    println!(
                        "k {k} row {:?} g {:.3} lo {:.3} hi {:.3}",
                        row.kind, gv[j], row.lo, row.hi
                    );
                }
            }
            println!(
                "k {k} x {:.2} y {:.2} vx {:.2} a {:.2}",
                x[0], x[1], x[4], u[1]
            );
        }
    }
}
