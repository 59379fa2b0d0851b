#![cfg(feature = "ipopt")]
mod common;
use common::first_cycle;
use iaplan::formulation::*;
use iaplan::vehicle;
use iaplan_optim::ipopt::{self, IpoptSettings};
use iaplan_optim::{evaluate, Ocp, SqpSettings, SqpSolver, Trajectory};
fn breakdown(p: &IaProblem, t: &Trajectory, yt: f64) -> String {
    let w = Weights::default();
    let n = p.dims().n;
    let (mut ca, mut cg, mut cj, mut cv, mut cl) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut ay: f64 = 0.0;
    let mut dy: f64 = 0.0;
    let mut rvy = 0.0;
    for k in 0..n {
        let u = t.uk(k);
        let x = t.xk(k);
        ca += w.accel * u[1] * u[1];
        cg += w.steer_rate * u[0] * u[0];
        cj += w.jerk * (u[1] - x[7]).powi(2);
        if k > 0 {
            cl += w.lane * (x[1] - yt).powi(2);
        }
    }
    let mut speed = 0.0;
    for k in 1..=n {
        let x = t.xk(k);
        let xs: vehicle::State = x[..7].try_into().unwrap();
        ay = ay.max(vehicle::lateral_accel(&vehicle::VehicleParams::default(), &xs).abs());
        dy = dy.max((x[1] - yt).abs());
        rvy += x[6] * x[5] * 0.5;
        speed += x[4];
    }
    let _ = cv;
    let e = evaluate(p, t);
    format!("obj {:.4} | a {ca:.3} gamma {cg:.3} jerk {cj:.3} lane {cl:.3} rest(speed+terminal) {:.3} | max|ay| {ay:.3} max|dy| {dy:.3} sum r*vy*dt {rvy:.4} mean vx {:.4} a-sum {:.4}", e.objective(), e.objective()-ca-cg-cj-cl, speed/n as f64, (0..n).map(|k| t.uk(k)[1]*0.5).sum::<f64>())
}
#[test]
fn dbg() {
    let fs = FormulationSettings::default();
    for seed in [10u64, 20, 24, 28, 30, 31, 36, 40, 41] {
        let count = [4, 8, 12, 16, 20][seed as usize % 5];
        let c = first_cycle(seed, count, &fs);
        let p = &c.problem;
        let g = p.initial_guess();
        let st = SqpSettings {
            max_iter: 200,
            ..Default::default()
        };
        let mut t = g.clone();
        SqpSolver::new(p.dims(), st.clone())
            .unwrap()
            .solve(p, &mut t)
            .unwrap();
        let mut ti = g.clone();
        ipopt::solve(p, &mut ti, &IpoptSettings::default()).unwrap();
        println!("seed {seed} ours  {}", breakdown(p, &t, c.y_target));
        println!("seed {seed} ipopt {}", breakdown(p, &ti, c.y_target));
    }
}
