//! Analytic derivatives of the vehicle model against central finite differences.

use iaplan::vehicle::{
    derivative, derivative_jacobian, lateral_accel, lateral_accel_gradient, slip_angles,
    slip_angles_jacobian, step, step_jacobian, substeps_for, Discretisation, Input, State,
    VehicleParams, NU, NX, VX,
};

/// splitmix64, uniform in [lo, hi).
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn random_point(rng: &mut Rng) -> (State, Input) {
    let x = [
        rng.uniform(-100.0, 100.0),
        rng.uniform(-100.0, 100.0),
        rng.uniform(-3.1, 3.1),
        rng.uniform(-0.3, 0.3),
        rng.uniform(5.0, 45.0),
        rng.uniform(-1.0, 1.0),
        rng.uniform(-0.5, 0.5),
    ];
    let u = [rng.uniform(-1.5, 1.5), rng.uniform(-2.0, 2.0)];
    (x, u)
}

/// Central difference step for variable value v.
fn fd_step(v: f64) -> f64 {
    1e-6 * v.abs().max(1.0)
}

/// |analytic − fd| ≤ tol · max(1, |analytic|, |fd|).
fn assert_close(what: &str, analytic: f64, fd: f64, tol: f64) {
    let scale = 1.0f64.max(analytic.abs()).max(fd.abs());
    assert!(
        (analytic - fd).abs() <= tol * scale,
        "{what}: analytic {analytic:e} vs finite difference {fd:e}"
    );
}

/// Finite-difference Jacobian of g over z = [x, u] (NX + NU columns).
fn fd_jacobian<const M: usize>(
    x: &State,
    u: &Input,
    g: impl Fn(&State, &Input) -> [f64; M],
) -> Vec<[f64; M]> {
    let mut cols = Vec::new();
    for j in 0..NX + NU {
        let (mut xp, mut up, mut xm, mut um) = (*x, *u, *x, *u);
        let hj = if j < NX {
            fd_step(x[j])
        } else {
            fd_step(u[j - NX])
        };
        if j < NX {
            xp[j] += hj;
            xm[j] -= hj;
        } else {
            up[j - NX] += hj;
            um[j - NX] -= hj;
        }
        let (gp, gm) = (g(&xp, &up), g(&xm, &um));
        let mut col = [0.0; M];
        for i in 0..M {
            col[i] = (gp[i] - gm[i]) / (2.0 * hj);
        }
        cols.push(col);
    }
    cols
}

const POINTS: usize = 25;

#[test]
fn continuous_jacobian_matches_finite_differences() {
    let p = VehicleParams::default();
    let mut rng = Rng(1);
    for n in 0..POINTS {
        let (x, u) = random_point(&mut rng);
        let (f, jac) = derivative_jacobian(&p, &x, &u);
        assert_eq!(f, derivative(&p, &x, &u));
        let fd = fd_jacobian(&x, &u, |x, u| derivative(&p, x, u));
        for i in 0..NX {
            for j in 0..NX + NU {
                assert_close(
                    &format!("point {n}: d f{i} / d z{j}"),
                    jac[i][j],
                    fd[j][i],
                    1e-6,
                );
            }
        }
    }
}

#[test]
fn discrete_jacobian_matches_finite_differences() {
    let p = VehicleParams::default();
    let mut rng = Rng(2);
    for n in 0..POINTS {
        let (x, u) = random_point(&mut rng);
        let base = substeps_for(&p, x[VX], 0.5);
        for substeps in [base, base + 3] {
            let d = Discretisation { dt: 0.5, substeps };
            let (s, jac) = step_jacobian(&p, &d, &x, &u);
            assert_eq!(s, step(&p, &d, &x, &u));
            let fd = fd_jacobian(&x, &u, |x, u| step(&p, &d, x, u));
            for i in 0..NX {
                for j in 0..NX + NU {
                    assert_close(
                        &format!("point {n}, m {substeps}: d F{i} / d z{j}"),
                        jac[i][j],
                        fd[j][i],
                        1e-6,
                    );
                }
            }
        }
    }
}

#[test]
fn discrete_jacobian_other_interval_lengths() {
    let p = VehicleParams::default();
    let mut rng = Rng(3);
    for (dt, substeps) in [(0.1, 1), (0.25, 4), (1.0, 40)] {
        let (x, u) = random_point(&mut rng);
        let d = Discretisation { dt, substeps };
        let (_, jac) = step_jacobian(&p, &d, &x, &u);
        let fd = fd_jacobian(&x, &u, |x, u| step(&p, &d, x, u));
        for i in 0..NX {
            for j in 0..NX + NU {
                assert_close(
                    &format!("dt {dt}: d F{i} / d z{j}"),
                    jac[i][j],
                    fd[j][i],
                    1e-6,
                );
            }
        }
    }
}

#[test]
fn slip_angle_jacobian_matches_finite_differences() {
    let p = VehicleParams::default();
    let mut rng = Rng(4);
    for n in 0..POINTS {
        let (x, u) = random_point(&mut rng);
        let (a, jac) = slip_angles_jacobian(&p, &x);
        assert_eq!(a, slip_angles(&p, &x));
        let fd = fd_jacobian(&x, &u, |x, _| slip_angles(&p, x));
        for i in 0..2 {
            for j in 0..NX {
                // Slip angles are O(0.1) and their derivatives O(1/vx); use an absolute scale.
                assert!(
                    (jac[i][j] - fd[j][i]).abs() <= 1e-8,
                    "point {n}: d alpha{i} / d x{j}: {} vs {}",
                    jac[i][j],
                    fd[j][i]
                );
            }
        }
    }
}

#[test]
fn lateral_accel_gradient_matches_finite_differences() {
    let p = VehicleParams::default();
    let mut rng = Rng(5);
    for n in 0..POINTS {
        let (x, u) = random_point(&mut rng);
        let (ay, g) = lateral_accel_gradient(&p, &x);
        assert_eq!(ay, lateral_accel(&p, &x));
        let fd = fd_jacobian(&x, &u, |x, _| [lateral_accel(&p, x)]);
        for j in 0..NX {
            assert_close(&format!("point {n}: d ay / d x{j}"), g[j], fd[j][0], 1e-6);
        }
    }
}

#[test]
fn lateral_accel_is_vy_dot_plus_r_vx() {
    let p = VehicleParams::default();
    let mut rng = Rng(6);
    for _ in 0..POINTS {
        let (x, u) = random_point(&mut rng);
        let f = derivative(&p, &x, &u);
        let ay = lateral_accel(&p, &x);
        assert!((ay - (f[5] + x[6] * x[4])).abs() < 1e-9 * ay.abs().max(1.0));
    }
}
