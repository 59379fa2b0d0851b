//! State and input layout of the vehicle model.

/// Number of state components.
pub const NX: usize = 7;
/// Number of input components.
pub const NU: usize = 2;

/// World-frame x position of the centre of gravity \[m\].
pub const X: usize = 0;
/// World-frame y position of the centre of gravity \[m\].
pub const Y: usize = 1;
/// Heading θ, angle of the body x axis from the world x axis, counter-clockwise \[rad\].
pub const THETA: usize = 2;
/// Front steering angle δ, positive = turning left \[rad\].
pub const DELTA: usize = 3;
/// Longitudinal body-frame velocity of the CG, vx \[m/s\] (must stay positive).
pub const VX: usize = 4;
/// Lateral body-frame velocity of the CG, vy, positive to the left \[m/s\].
pub const VY: usize = 5;
/// Yaw rate r = θ̇, positive counter-clockwise \[rad/s\].
pub const R: usize = 6;

/// Input index: steering rate γ = δ̇ \[rad/s\].
pub const GAMMA: usize = 0;
/// Input index: longitudinal acceleration command a \[m/s²\].
pub const ACCEL: usize = 1;

/// Vehicle state `[x, y, θ, δ, vx, vy, r]`, indexed by [`X`] … [`R`].
pub type State = [f64; NX];
/// Vehicle input `[γ, a]`, indexed by [`GAMMA`] and [`ACCEL`].
pub type Input = [f64; NU];
