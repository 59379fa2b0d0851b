//! `iaplan-optim`: a structure-exploiting solver for stage-wise optimal control problems.
//!
//! The problem class is [`Ocp`]: least-squares stage costs, multiple-shooting dynamics, general
//! nonlinear rows (hard, or soft with an exact L1 penalty) and box bounds. The default solver
//! is [`SqpSolver`]: Gauss–Newton SQP whose QP subproblems are solved by a primal–dual
//! interior-point method that factorises the KKT system stage by stage with a Riccati
//! recursion, so one iteration costs `O(N·(nx+nu)³)` and not `O((N·(nx+nu))³)`.
//! With the `ipopt` feature, [`ipopt::solve`] solves the identical NLP with IPOPT for reference.
//!
//! This crate knows nothing about vehicles: a planner is one client of it.
//!
//! # Error policy
//! Bad input (dimension mismatch, NaN in the data, inverted bounds, invalid settings) is an
//! [`OptimError`]. Not converging is not an error: it is a [`SolveStatus`] inside `Ok`, with the
//! best point found left in the caller's trajectory. Nothing in this crate panics on numerical
//! trouble.
//!
//! # Allocation
//! [`SqpSolver`] allocates its workspace when it is created, and again only when a problem with
//! larger dimensions arrives; an SQP or interior-point iteration allocates nothing.

mod dense;
mod error;
mod ipm;
mod problem;
mod riccati;
mod settings;
mod sqp;
mod status;

#[cfg(feature = "ipopt")]
pub mod ipopt;

pub use error::OptimError;
pub use problem::{evaluate, Evaluation, Ocp, OcpDims, RowBounds, Trajectory};
pub use settings::SqpSettings;
pub use sqp::SqpSolver;
pub use status::{IterationTiming, SolveReport, SolveStatus, SolveTimings, TIMED_ITERATIONS};
