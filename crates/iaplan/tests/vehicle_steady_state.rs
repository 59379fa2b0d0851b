//! Known answers: steady-state cornering of the linear bicycle model and the rollover limit.

use iaplan::vehicle::{
    derivative, integrate_fine, lateral_accel, slip_angles, State, VehicleParams, DELTA, R, VX, VY,
};

/// Exact steady state of the model (with the cos δ factor) at speed vx and steering δ:
/// returns (r, vy).
///
/// With axle stiffnesses C_f = 2·Cαf, C_r = 2·Cαr and c = cos δ, ṙ = 0 gives
/// l1·C_f·c·α_f = l2·C_r·α_r and v̇y + r·vx = a_y = r·vx gives C_f·c·α_f + C_r·α_r = m·r·vx,
/// hence C_f·c·α_f = m·r·vx·l2/L and C_r·α_r = m·r·vx·l1/L. With α_f − α_r = δ − L·r/vx:
/// r = vx·δ / (L + K_c·vx²), K_c = m/L·(l2/(C_f·c) − l1/C_r); vy = l2·r − vx·α_r.
fn steady_state(p: &VehicleParams, vx: f64, delta: f64) -> (f64, f64) {
    let l = p.wheelbase();
    let (cf, cr) = (2.0 * p.c_af, 2.0 * p.c_ar);
    let kc = p.mass / l * (p.l2 / (cf * delta.cos()) - p.l1 / cr);
    let r = vx * delta / (l + kc * vx * vx);
    let alpha_r = p.mass * r * vx * p.l1 / (l * cr);
    (r, p.l2 * r - vx * alpha_r)
}

/// Acceleration command that holds vx at the steady state: v̇x = a + r·vy − F_yf·sinδ/m = 0
/// with F_yf = m·r·vx·l2/(L·cos δ) (from the steady-state force balance above).
fn holding_accel(p: &VehicleParams, vx: f64, delta: f64, r: f64, vy: f64) -> f64 {
    r * vx * p.l2 * delta.tan() / p.wheelbase() - r * vy
}

/// Small-angle understeer gradient for two tyres per axle, K = m/L·(l2/(2Cαf) − l1/(2Cαr)) [s²/m].
fn understeer_gradient(p: &VehicleParams) -> f64 {
    p.mass / p.wheelbase() * (p.l2 / (2.0 * p.c_af) - p.l1 / (2.0 * p.c_ar))
}

#[test]
fn understeer_gradient_value() {
    let p = VehicleParams::default();
    let k = understeer_gradient(&p);
    // 1590 / 2.95 · 0.59 / 500 000 = 6.36e-4 s²/m: understeer (l1 < l2, equal stiffness).
    assert!((k - 6.36e-4).abs() < 1e-9, "{k}");
}

#[test]
fn analytic_steady_state_is_an_equilibrium() {
    let p = VehicleParams::default();
    for (vx, delta) in [(10.0, 0.05), (20.0, 0.02), (30.0, 0.01), (40.0, -0.005)] {
        let (r, vy) = steady_state(&p, vx, delta);
        let x: State = [0.0, 0.0, 0.0, delta, vx, vy, r];
        let f = derivative(&p, &x, &[0.0, holding_accel(&p, vx, delta, r, vy)]);
        assert!(
            f[VY].abs() < 1e-10 && f[R].abs() < 1e-10 && f[VX].abs() < 1e-12,
            "{f:?}"
        );
    }
}

#[test]
fn steady_state_cornering_matches_yaw_rate_gain() {
    let p = VehicleParams::default();
    let k = understeer_gradient(&p);
    for (vx0, delta) in [(10.0, 0.05), (20.0, 0.02), (30.0, 0.01), (40.0, 0.006)] {
        // Start driving straight with the wheel already turned; hold vx with the acceleration
        // that makes v̇x = 0 at the steady state.
        let (r0, vy0) = steady_state(&p, vx0, delta);
        let x0: State = [0.0, 0.0, 0.0, delta, vx0, 0.0, 0.0];
        let a = holding_accel(&p, vx0, delta, r0, vy0);
        let x = integrate_fine(&p, &x0, &[0.0, a], 5.0, 1e-3);
        let vx = x[VX];
        // the transient front force costs a little speed before the steady state settles
        assert!((vx - vx0).abs() < 5e-2, "vx drifted to {vx}");
        assert_eq!(x[DELTA], delta);

        let (r_exact, vy_exact) = steady_state(&p, vx, delta);
        assert!(
            (x[R] - r_exact).abs() < 1e-6 * r_exact.abs(),
            "vx {vx}: r {} vs {r_exact}",
            x[R]
        );
        assert!(
            (x[VY] - vy_exact).abs() < 1e-6 * r_exact.abs() * p.l2,
            "vx {vx}: vy {} vs {vy_exact}",
            x[VY]
        );

        // Lateral acceleration at steady state is r·vx (centripetal).
        let ay = lateral_accel(&p, &x);
        assert!(
            (ay - r_exact * vx).abs() < 1e-5 * ay.abs(),
            "ay {ay} vs {}",
            r_exact * vx
        );

        // Textbook small-angle gain r = vx·δ/(L + K·vx²): cos δ ≈ 1 − δ²/2 changes it by < 0.1 %.
        let r_small = vx * delta / (p.wheelbase() + k * vx * vx);
        assert!(
            (x[R] - r_small).abs() < 1e-3 * r_small.abs(),
            "r {} vs small-angle {r_small}",
            x[R]
        );

        // Linear-tyre regime.
        let [af, ar] = slip_angles(&p, &x);
        assert!(af.abs() < p.alpha_f_max && ar.abs() < p.alpha_r_max);
        assert!(af.abs() > ar.abs(), "understeer: front slips more");
    }
}

#[test]
fn rollover_limit_default() {
    let p = VehicleParams::default();
    assert!(
        (p.rollover_limit() - 6.39).abs() < 5e-3,
        "{}",
        p.rollover_limit()
    );
}
