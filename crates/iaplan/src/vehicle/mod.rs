//! Vehicle model: the dynamic bicycle model with linear tyres (SPEC §2) and its discretisation.
//!
//! # Model
//!
//! State `x = [x, y, θ, δ, vx, vy, r]` ([`State`], indices [`X`] … [`R`]): position of the
//! centre of gravity (CG) in the world frame \[m\], heading \[rad\], front steering angle \[rad\],
//! longitudinal and lateral velocity of the CG in the body frame \[m/s\], yaw rate \[rad/s\].
//! Input `u = [γ, a]` ([`Input`], indices [`GAMMA`], [`ACCEL`]): steering rate \[rad/s\] and
//! longitudinal acceleration command \[m/s²\].
//!
//! ```text
//! α_f = δ − (vy + l1·r)/vx          α_r = (l2·r − vy)/vx
//! F_yf = 2·Cαf·α_f                  F_yr = 2·Cαr·α_r            (two tyres per axle)
//! ẋ = vx·cosθ − vy·sinθ             ẏ = vx·sinθ + vy·cosθ          θ̇ = r        δ̇ = γ
//! v̇x = a + r·vy − F_yf·sinδ/m       v̇y = (F_yf·cosδ + F_yr)/m − r·vx
//! ṙ  = (l1·F_yf·cosδ − l2·F_yr)/Iz
//! a_y = (F_yf·cosδ + F_yr)/m        (lateral acceleration of the CG, = v̇y + r·vx)
//! ```
//!
//! The `−F_yf·sinδ/m` term (the longitudinal component of the front tyre force, standard in
//! the dynamic bicycle model) is not in SPEC §2's equations. Without it, weaving adds kinetic
//! energy: on dense scenes IPOPT found plans that zig-zag at the rollover limit to gain
//! 0.15–0.3 m/s for free and so beat any straight plan on the paper's cost. With it, lateral
//! motion costs speed, as it does on a real car (and the formulation's lateral-acceleration
//! comfort term keeps the optimiser from using weaving as free braking instead).
//!
//! Sign conventions: right-handed world frame, θ measured counter-clockwise from the world x
//! axis; body x forward, body y to the left; positive δ, r, vy, α and a_y all mean "to the
//! left". The model divides by vx and is only meaningful for vx > 0; the planner keeps
//! vx ≥ [`VehicleParams::vx_min`] (5 m/s by default).
//!
//! Constraint outputs with analytic state gradients: [`slip_angles_jacobian`] (bounded by
//! `alpha_f_max`, `alpha_r_max`) and [`lateral_accel_gradient`] (bounded by
//! [`VehicleParams::rollover_limit`]).
//!
//! # Discretisation
//!
//! [`step`] maps the state over one planning interval Δt (0.5 s) with the input held
//! constant, using `substeps` equal RK4 steps; [`step_jacobian`] returns the exact derivative
//! of that map (forward sensitivities through every RK4 stage). The lateral subsystem is stiff
//! at low speed (eigenvalues −113 and −181 s⁻¹ at 5 m/s, −59/−88 at 10, −24.5 ± 8.6i at 30), so
//! a single RK4 step per interval diverges. [`substeps_for`] picks the smallest m with
//! `(Δt/m)·|λ_max(vx_low)| ≤ 2.0` ([`MAX_STEP_EIGEN_PRODUCT`], 72 % of RK4's real-axis
//! stability limit 2.785), with λ_max evaluated analytically from the 2×2 (vy, r) subsystem at
//! `max(vx_low, vx_min)`. The caller passes the lowest speed expected in the interval.
//!
//! Measured on the test manoeuvre (`tests/vehicle_discretisation.rs`: 10 s, a lane change
//! out and back with the steering rate held per 0.5 s interval, acceleration ±0.6 m/s²;
//! reference: RK4 at 1 ms over the same held inputs); error = max over the 20 interval ends of
//! the CG position error:
//!
//! | vx0 \[m/s\] | \|λ_max\| \[1/s\] | substeps | max position error \[m\] | smallest m that stays bounded |
//! |----------:|---------------:|---------:|-----------------------:|------------------------------:|
//! | 5         | 181            | 46       | 2.1e-7                 | 34 (1.0e-6)                   |
//! | 10        | 88             | 22       | 8.7e-7                 | 16 (5.3e-6)                   |
//! | 20        | 37             | 10       | 4.7e-6                 | 8 (1.9e-5)                    |
//! | 30        | 26             | 7        | 7.8e-6                 | 5 (7.0e-5)                    |
//! | 40        | 21             | 6        | 6.7e-6                 | 4 (1.1e-4)                    |
//!
//! Accuracy is never the binding requirement (the 1 cm target is met by three orders of
//! magnitude); the margin below the stability limit is kept for robustness (the speed may
//! fall within an interval, see [`MAX_STEP_EIGEN_PRODUCT`]). Cost in release on the
//! development machine: `step_jacobian` ≈ 1.2–1.5 µs at 6 substeps, ≈ 9 µs at 46; `step`
//! ≈ 0.5 µs at 6 substeps. Regenerate the table with
//! `cargo test --release -p iaplan --test vehicle_discretisation -- --ignored --nocapture`.
//!
//! [`integrate_fine`] is the fine-step reference integrator (classic RK4 at a small step).

mod discrete;
mod dynamics;
mod params;
mod reference;
mod state;

pub use discrete::{
    step, step_jacobian, step_jacobian_ramp, step_ramp, substeps_for, DiscreteJacobian,
    Discretisation, MAX_STEP_EIGEN_PRODUCT,
};
pub use dynamics::{
    derivative, derivative_jacobian, lateral_accel, lateral_accel_gradient,
    lateral_eigen_magnitude, slip_angles, slip_angles_jacobian, ContinuousJacobian,
};
pub use params::{VehicleError, VehicleParams};
pub use reference::integrate_fine;
pub use state::{AccelProfile, Input, State, ACCEL, DELTA, GAMMA, NU, NX, R, THETA, VX, VY, X, Y};
