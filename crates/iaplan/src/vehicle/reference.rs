//! Fine-step reference integrator (for tests and for the simulated plant).

use super::dynamics::derivative;
use super::params::VehicleParams;
use super::state::{Input, State, NX};

/// Integrate the continuous model from `x` for `duration` seconds with `u` held constant,
/// using classic RK4 with step `h` (e.g. 1 ms). The last step is shortened so that exactly
/// `duration` is covered. `duration ≤ 0` returns `x` unchanged.
///
/// # Panics
/// If `h` is not positive and finite.
pub fn integrate_fine(p: &VehicleParams, x: &State, u: &Input, duration: f64, h: f64) -> State {
    assert!(
        h.is_finite() && h > 0.0,
        "integrate_fine: step h = {h} must be positive"
    );
    let mut s = *x;
    if duration.is_nan() || duration <= 0.0 {
        return s;
    }
    let n = (duration / h).ceil().max(1.0) as usize;
    let hs = duration / n as f64;
    for _ in 0..n {
        s = rk4(p, &s, u, hs);
    }
    s
}

#[inline]
fn rk4(p: &VehicleParams, x: &State, u: &Input, h: f64) -> State {
    let k1 = derivative(p, x, u);
    let k2 = derivative(p, &add(x, 0.5 * h, &k1), u);
    let k3 = derivative(p, &add(x, 0.5 * h, &k2), u);
    let k4 = derivative(p, &add(x, h, &k3), u);
    let mut out = *x;
    for i in 0..NX {
        out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

#[inline(always)]
fn add(x: &State, h: f64, k: &State) -> State {
    let mut out = *x;
    for i in 0..NX {
        out[i] += h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::state::{VX, X};

    #[test]
    fn straight_acceleration_is_exact() {
        let p = VehicleParams::default();
        let x = [0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0];
        let s = integrate_fine(&p, &x, &[0.0, 1.5], 2.0, 1e-3);
        assert!((s[VX] - 13.0).abs() < 1e-12);
        assert!((s[X] - (20.0 + 0.75 * 4.0)).abs() < 1e-9);
    }

    #[test]
    fn covers_exact_duration_with_non_dividing_step() {
        let p = VehicleParams::default();
        let x = [0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0];
        let s = integrate_fine(&p, &x, &[0.0, 0.0], 0.0105, 1e-3);
        assert!((s[X] - 0.105).abs() < 1e-12);
        assert_eq!(integrate_fine(&p, &x, &[0.0, 1.0], 0.0, 1e-3), x);
    }
}
