//! A PID loop with output limits and anti-windup.

/// Gains and limits of one PID loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (per second).
    pub ki: f64,
    /// Derivative gain (seconds), acting on the finite difference of the error.
    pub kd: f64,
    /// Bound on the magnitude of the integral term's contribution `ki·∫e` (same unit as the
    /// output).
    pub i_limit: f64,
}

/// One PID loop. Anti-windup by conditional integration: the integrator does not move while
/// the output is saturated and the error would drive it further into saturation, and its
/// contribution is clamped to `±i_limit`.
#[derive(Debug, Clone)]
pub struct Pid {
    g: PidGains,
    /// `ki·∫e` (kept as the contribution, so a gain change does not make it jump).
    integral: f64,
    prev_error: Option<f64>,
}

impl Pid {
    /// A loop with cleared state.
    pub fn new(g: PidGains) -> Self {
        Self {
            g,
            integral: 0.0,
            prev_error: None,
        }
    }

    /// Clears the integrator and the derivative memory.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.prev_error = None;
    }

    /// The integral term's current contribution.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// The output for error `e` after `dt` seconds since the last update (`dt = 0`: no
    /// integration and no derivative, e.g. on the first call), clamped to `[lo, hi]`.
    /// `integrate = false` holds the integrator (e.g. while a downstream loop saturates).
    pub fn update(&mut self, e: f64, dt: f64, lo: f64, hi: f64, integrate: bool) -> f64 {
        let e = if e.is_finite() { e } else { 0.0 };
        let d = match self.prev_error {
            Some(pe) if dt > 0.0 => self.g.kd * (e - pe) / dt,
            _ => 0.0,
        };
        self.prev_error = Some(e);
        let p = self.g.kp * e;
        if integrate && dt > 0.0 && self.g.ki != 0.0 {
            let trial = (self.integral + self.g.ki * e * dt).clamp(-self.g.i_limit, self.g.i_limit);
            let out = p + trial + d;
            // Integrate unless that pushes a saturated output further out.
            let winding = (out > hi && e * self.g.ki > 0.0) || (out < lo && e * self.g.ki < 0.0);
            if !winding {
                self.integral = trial;
            }
        }
        (p + self.integral + d).clamp(lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g() -> PidGains {
        PidGains {
            kp: 1.0,
            ki: 1.0,
            kd: 0.0,
            i_limit: 10.0,
        }
    }

    #[test]
    fn tracking_pid_integrates_and_clamps() {
        let mut pid = Pid::new(g());
        assert_eq!(pid.update(1.0, 0.0, -5.0, 5.0, true), 1.0);
        let out = pid.update(1.0, 0.5, -5.0, 5.0, true);
        assert!((out - 1.5).abs() < 1e-12);
        pid.reset();
        assert_eq!(pid.integral(), 0.0);
    }

    #[test]
    fn tracking_pid_does_not_wind_up_when_saturated() {
        let mut pid = Pid::new(g());
        for _ in 0..1000 {
            assert_eq!(pid.update(3.0, 0.01, -2.0, 2.0, true), 2.0);
        }
        // The integrator stopped once the output saturated, so a sign change of the error
        // is felt immediately.
        assert!(pid.integral() < 0.01, "{}", pid.integral());
        assert!(pid.update(-1.0, 0.01, -2.0, 2.0, true) < 0.0);
    }
}
