//! Vehicle parameters (paper Table 1, plus the bounds the planner needs).

use std::f64::consts::FRAC_PI_2;

/// Physical and operational parameters of the controlled vehicle.
///
/// Defaults are the values of the paper's Table 1 where the paper gives one; the remaining
/// defaults are our choices and are marked as such. All quantities are SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Cornering stiffness of ONE front tyre, Cαf \[N/rad\]. Default 250 000.
    /// The front axle carries two tyres, so the axle force is `2·c_af·α_f`.
    pub c_af: f64,
    /// Cornering stiffness of ONE rear tyre, Cαr \[N/rad\]. Default 250 000.
    /// The rear axle carries two tyres, so the axle force is `2·c_ar·α_r`.
    pub c_ar: f64,
    /// Distance from the centre of gravity to the front axle, l1 \[m\]. Default 1.18.
    pub l1: f64,
    /// Distance from the centre of gravity to the rear axle, l2 \[m\]. Default 1.77.
    pub l2: f64,
    /// Height of the centre of gravity above the ground, h_g \[m\]. Default 0.72.
    pub h_g: f64,
    /// Track width W (lateral distance between the wheels of one axle) \[m\]. Default 1.875.
    pub track_width: f64,
    /// Vehicle mass m \[kg\]. Default 1590.
    pub mass: f64,
    /// Yaw moment of inertia about the vertical axis through the CG, Iz \[kg·m²\]. Default 2687.
    pub iz: f64,
    /// Maximum magnitude of the front slip angle, α_f,max \[rad\]. Default 0.052
    /// (the limit of the linear-tyre regime).
    pub alpha_f_max: f64,
    /// Maximum magnitude of the rear slip angle, α_r,max \[rad\]. Default 0.052.
    pub alpha_r_max: f64,
    /// Rollover safety factor η (dimensionless, in (0, 1]). Default 0.5. See
    /// [`VehicleParams::rollover_limit`].
    pub eta: f64,
    /// Upper bound on the commanded longitudinal acceleration, a_max \[m/s²\]. Default 2.0.
    pub a_max: f64,
    /// Lower bound on the commanded longitudinal acceleration used by the planner's
    /// optimisation problem, a_min \[m/s²\] (negative = braking). Default −2.0, i.e. the
    /// paper's symmetric bound |a| ≤ a_max for comfortable planned braking.
    pub a_min: f64,
    /// Maximum braking deceleration available for an emergency stop, as a POSITIVE
    /// magnitude \[m/s²\]. Default 6.0 (our choice). Not used by the optimisation problem,
    /// which is limited by [`a_min`](Self::a_min); intended for fallback manoeuvres and
    /// safety checks. Must be at least `-a_min`.
    pub a_brake_max: f64,
    /// Maximum magnitude of the steering rate, γ_max \[rad/s\]. Default π/2.
    pub gamma_max: f64,
    /// Maximum magnitude of the front steering angle, δ_max \[rad\]. Default 0.5 (our
    /// choice; the paper gives none — at highway speeds the slip-angle and rollover
    /// constraints are far more restrictive).
    pub delta_max: f64,
    /// Lowest longitudinal speed the planner accepts, vx_min \[m/s\]. Default 5.0 (our
    /// choice). The model divides by vx, so it is invalid near standstill.
    pub vx_min: f64,
    /// Highest longitudinal speed the planner accepts, vx_max \[m/s\]. Default 45.0 (our choice).
    pub vx_max: f64,
    /// Overall body length \[m\] (for collision geometry). Default 4.8 (our choice).
    pub length: f64,
    /// Overall body width \[m\] (for collision geometry). Default 1.875 (equal to the track width).
    pub width: f64,
    /// Gravitational acceleration g \[m/s²\]. Default 9.81.
    pub gravity: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            c_af: 250_000.0,
            c_ar: 250_000.0,
            l1: 1.18,
            l2: 1.77,
            h_g: 0.72,
            track_width: 1.875,
            mass: 1590.0,
            iz: 2687.0,
            alpha_f_max: 0.052,
            alpha_r_max: 0.052,
            eta: 0.5,
            a_max: 2.0,
            a_min: -2.0,
            a_brake_max: 6.0,
            gamma_max: FRAC_PI_2,
            delta_max: 0.5,
            vx_min: 5.0,
            vx_max: 45.0,
            length: 4.8,
            width: 1.875,
            gravity: 9.81,
        }
    }
}

/// A parameter set that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VehicleError {
    /// One field has a value outside its admissible range (this includes NaN and ±∞).
    #[error("invalid vehicle parameter {field} = {value}: {requirement}")]
    InvalidParameter {
        /// Name of the offending field of [`VehicleParams`].
        field: &'static str,
        /// Its value.
        value: f64,
        /// What the value must satisfy.
        requirement: &'static str,
    },
    /// Two fields are individually valid but inconsistent with each other.
    #[error(
        "invalid vehicle parameters {field} = {value} and {other} = {other_value}: {requirement}"
    )]
    Inconsistent {
        /// Name of the first field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Name of the second field.
        other: &'static str,
        /// Its value.
        other_value: f64,
        /// The relation the two must satisfy.
        requirement: &'static str,
    },
}

impl VehicleParams {
    /// Wheelbase L = l1 + l2 \[m\].
    pub fn wheelbase(&self) -> f64 {
        self.l1 + self.l2
    }

    /// Admissible lateral acceleration magnitude before rollover, with the safety factor:
    /// `W·g / (2·h_g) · η` \[m/s²\] (≈ 6.39 m/s² with the defaults).
    pub fn rollover_limit(&self) -> f64 {
        self.track_width * self.gravity / (2.0 * self.h_g) * self.eta
    }

    /// Check every field for a physically meaningful, finite value, and the pairs of bounds
    /// for consistency. The error names the first offending field and its value.
    pub fn validate(&self) -> Result<(), VehicleError> {
        const POS: &str = "must be positive and finite";
        let positive: [(&'static str, f64); 20] = [
            ("c_af", self.c_af),
            ("c_ar", self.c_ar),
            ("l1", self.l1),
            ("l2", self.l2),
            ("h_g", self.h_g),
            ("track_width", self.track_width),
            ("mass", self.mass),
            ("iz", self.iz),
            ("alpha_f_max", self.alpha_f_max),
            ("alpha_r_max", self.alpha_r_max),
            ("eta", self.eta),
            ("a_max", self.a_max),
            ("a_brake_max", self.a_brake_max),
            ("gamma_max", self.gamma_max),
            ("delta_max", self.delta_max),
            ("vx_min", self.vx_min),
            ("vx_max", self.vx_max),
            ("length", self.length),
            ("width", self.width),
            ("gravity", self.gravity),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(invalid(field, value, POS));
            }
        }
        if !(self.a_min.is_finite() && self.a_min < 0.0) {
            return Err(invalid(
                "a_min",
                self.a_min,
                "must be negative (a braking bound) and finite",
            ));
        }
        if self.eta > 1.0 {
            return Err(invalid("eta", self.eta, "must be at most 1"));
        }
        if self.delta_max >= FRAC_PI_2 {
            return Err(invalid("delta_max", self.delta_max, "must be below π/2"));
        }
        if self.alpha_f_max >= FRAC_PI_2 {
            return Err(invalid(
                "alpha_f_max",
                self.alpha_f_max,
                "must be below π/2",
            ));
        }
        if self.alpha_r_max >= FRAC_PI_2 {
            return Err(invalid(
                "alpha_r_max",
                self.alpha_r_max,
                "must be below π/2",
            ));
        }
        if self.vx_min >= self.vx_max {
            return Err(VehicleError::Inconsistent {
                field: "vx_min",
                value: self.vx_min,
                other: "vx_max",
                other_value: self.vx_max,
                requirement: "vx_min must be less than vx_max",
            });
        }
        if self.a_brake_max < -self.a_min {
            return Err(VehicleError::Inconsistent {
                field: "a_brake_max",
                value: self.a_brake_max,
                other: "a_min",
                other_value: self.a_min,
                requirement: "the emergency braking capability must cover the planned bound (a_brake_max >= -a_min)",
            });
        }
        Ok(())
    }
}

fn invalid(field: &'static str, value: f64, requirement: &'static str) -> VehicleError {
    VehicleError::InvalidParameter {
        field,
        value,
        requirement,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(p: &VehicleParams) -> String {
        p.validate().expect_err("must be rejected").to_string()
    }

    #[test]
    fn defaults_are_valid() {
        assert_eq!(VehicleParams::default().validate(), Ok(()));
    }

    #[test]
    fn rollover_limit_default() {
        let lim = VehicleParams::default().rollover_limit();
        // 1.875 · 9.81 / (2 · 0.72) · 0.5 = 6.386 71...
        assert!((lim - 6.386_718_75).abs() < 1e-9, "{lim}");
        assert!((lim - 6.39).abs() < 0.01);
    }

    #[test]
    fn rejects_nan() {
        let p = VehicleParams {
            iz: f64::NAN,
            ..Default::default()
        };
        let m = message(&p);
        assert!(m.contains("iz = NaN"), "{m}");
    }

    #[test]
    fn rejects_infinite() {
        let p = VehicleParams {
            l2: f64::INFINITY,
            ..Default::default()
        };
        let m = message(&p);
        assert!(m.contains("l2 = inf"), "{m}");
    }

    #[test]
    fn rejects_negative_mass() {
        let p = VehicleParams {
            mass: -3.0,
            ..Default::default()
        };
        assert_eq!(
            message(&p),
            "invalid vehicle parameter mass = -3: must be positive and finite"
        );
    }

    #[test]
    fn rejects_zero_stiffness() {
        let p = VehicleParams {
            c_ar: 0.0,
            ..Default::default()
        };
        let m = message(&p);
        assert!(m.contains("c_ar = 0"), "{m}");
        let p = VehicleParams {
            c_af: 0.0,
            ..Default::default()
        };
        let m = message(&p);
        assert!(m.contains("c_af = 0"), "{m}");
    }

    #[test]
    fn rejects_nonpositive_vx_min() {
        for v in [0.0, -1.0] {
            let p = VehicleParams {
                vx_min: v,
                ..Default::default()
            };
            let m = message(&p);
            assert!(m.contains(&format!("vx_min = {v}")), "{m}");
        }
    }

    #[test]
    fn rejects_vx_min_not_below_vx_max() {
        for v in [45.0, 50.0] {
            let p = VehicleParams {
                vx_min: v,
                ..Default::default()
            };
            let m = message(&p);
            assert!(
                m.contains(&format!("vx_min = {v}")) && m.contains("vx_max = 45"),
                "{m}"
            );
        }
    }

    #[test]
    fn rejects_other_bounds() {
        let p = VehicleParams {
            a_min: 1.0,
            ..Default::default()
        };
        assert!(message(&p).contains("a_min = 1"));
        let p = VehicleParams {
            eta: 1.5,
            ..Default::default()
        };
        assert!(message(&p).contains("eta = 1.5"));
        let p = VehicleParams {
            a_brake_max: 1.0,
            ..Default::default()
        };
        assert!(message(&p).contains("a_brake_max = 1"));
        let p = VehicleParams {
            delta_max: 2.0,
            ..Default::default()
        };
        assert!(message(&p).contains("delta_max = 2"));
    }
}
