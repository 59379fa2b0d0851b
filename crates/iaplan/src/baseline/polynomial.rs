//! The jerk-optimal polynomials of Werling et al.: quintics between two fully specified
//! states (lateral motion, following), quartics with a free end position (velocity keeping),
//! and their jerk integrals `J_t = ∫₀ᵀ x⃛(t)² dt` in closed form.
//!
//! Beyond its duration `T` a polynomial is continued at its end velocity with zero
//! acceleration ("hold"): every end state planned here has zero end acceleration, so the
//! continuation is C² wherever the polynomial ends at rest in acceleration.

/// A polynomial `x(t) = Σ cᵢ tⁱ` (degree ≤ 5) on `[0, T]`, held at its end velocity after.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Poly {
    /// Coefficients `c₀ … c₅`.
    pub c: [f64; 6],
    /// Duration `T` \[s\].
    pub duration: f64,
}

impl Poly {
    /// The quintic from `(x0, v0, a0)` at `t = 0` to `(x1, v1, a1)` at `t = T` (Werling et
    /// al., the jerk-optimal connection between two states; lateral moves and following).
    ///
    /// # Panics
    /// If `T` is not positive.
    pub fn quintic(start: [f64; 3], end: [f64; 3], t: f64) -> Self {
        assert!(t > 0.0, "a polynomial needs a positive duration, got {t}");
        let [x0, v0, a0] = start;
        let [x1, v1, a1] = end;
        let (c0, c1, c2) = (x0, v0, 0.5 * a0);
        // Residuals of the end conditions left to c₃ … c₅.
        let h = x1 - (c0 + c1 * t + c2 * t * t);
        let dv = v1 - (c1 + 2.0 * c2 * t);
        let da = a1 - 2.0 * c2;
        let (t2, t3) = (t * t, t * t * t);
        let c3 = (10.0 * h - 4.0 * dv * t + 0.5 * da * t2) / t3;
        let c4 = (-15.0 * h + 7.0 * dv * t - da * t2) / (t3 * t);
        let c5 = (6.0 * h - 3.0 * dv * t + 0.5 * da * t2) / (t3 * t2);
        Self {
            c: [c0, c1, c2, c3, c4, c5],
            duration: t,
        }
    }

    /// The quartic from `(x0, v0, a0)` to the end velocity and acceleration `(v1, a1)` at
    /// `t = T`, end position free (Werling et al., velocity keeping).
    ///
    /// # Panics
    /// If `T` is not positive.
    pub fn quartic(start: [f64; 3], end_va: [f64; 2], t: f64) -> Self {
        assert!(t > 0.0, "a polynomial needs a positive duration, got {t}");
        let [x0, v0, a0] = start;
        let [v1, a1] = end_va;
        let (c0, c1, c2) = (x0, v0, 0.5 * a0);
        let dv = v1 - (c1 + 2.0 * c2 * t);
        let da = a1 - 2.0 * c2;
        let c3 = (3.0 * dv - da * t) / (3.0 * t * t);
        let c4 = (da * t - 2.0 * dv) / (4.0 * t * t * t);
        Self {
            c: [c0, c1, c2, c3, c4, 0.0],
            duration: t,
        }
    }

    /// Position, velocity, acceleration and jerk at `t ∈ [0, T]` (no hold).
    pub fn eval_raw(&self, t: f64) -> [f64; 4] {
        let c = &self.c;
        let x = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        let v = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5])));
        let a = 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]));
        let j = 6.0 * c[3] + t * (24.0 * c[4] + t * 60.0 * c[5]);
        [x, v, a, j]
    }

    /// Position, velocity and acceleration at `t ≥ 0`; beyond `T` the end velocity is held
    /// (position extrapolated linearly, acceleration 0).
    pub fn eval(&self, t: f64) -> [f64; 3] {
        if t <= self.duration {
            let [x, v, a, _] = self.eval_raw(t);
            [x, v, a]
        } else {
            let [x, v, _, _] = self.eval_raw(self.duration);
            [x + v * (t - self.duration), v, 0.0]
        }
    }

    /// The state at the end of the polynomial, `(x, v, a)` at `T`.
    pub fn end(&self) -> [f64; 3] {
        let [x, v, a, _] = self.eval_raw(self.duration);
        [x, v, a]
    }

    /// `J_t = ∫₀ᵀ x⃛(t)² dt`. With `x⃛ = A + B·t + C·t²` (A = 6c₃, B = 24c₄, C = 60c₅):
    /// `A²T + AB·T² + (B² + 2AC)·T³/3 + BC·T⁴/2 + C²·T⁵/5`.
    pub fn jerk_integral(&self) -> f64 {
        let (a, b, c) = (6.0 * self.c[3], 24.0 * self.c[4], 60.0 * self.c[5]);
        let t = self.duration;
        let (t2, t3) = (t * t, t * t * t);
        a * a * t
            + a * b * t2
            + (b * b + 2.0 * a * c) * t3 / 3.0
            + b * c * t2 * t2 / 2.0
            + c * c * t3 * t2 / 5.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_quintic_has_the_textbook_jerk_integral() {
        // x = h(10τ³ − 15τ⁴ + 6τ⁵), τ = t/T: J = 720 h² / T⁵.
        let (h, t) = (3.5, 4.0);
        let p = Poly::quintic([0.0, 0.0, 0.0], [h, 0.0, 0.0], t);
        let want = 720.0 * h * h / t.powi(5);
        assert!((p.jerk_integral() - want).abs() < 1e-12 * want.max(1.0));
    }

    #[test]
    fn the_hold_continues_at_the_end_speed() {
        let p = Poly::quartic([0.0, 20.0, 0.5], [25.0, 0.0], 5.0);
        let [x5, v5, _] = p.end();
        let [x7, v7, a7] = p.eval(7.0);
        assert!((v7 - v5).abs() < 1e-12 && a7 == 0.0);
        assert!((x7 - (x5 + 2.0 * v5)).abs() < 1e-9);
    }
}
