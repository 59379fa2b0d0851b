//! IA Planner: motion planning by instantaneous analysis for automated cars in dense highway
//! traffic. See `ARCHITECTURE.md` for the pipeline and where each stage lives.

pub mod baseline;
pub mod bench;
pub mod commonroad;
pub mod demo;
pub mod formulation;
pub mod geometry;
pub mod heuristic;
pub mod io;
pub mod planner;
pub mod plot;
pub mod predict;
pub mod replay;
pub mod report;
pub mod road;
pub mod scene;
pub mod service;
pub mod sim;
pub mod stats;
pub mod sumo;
pub mod tracking;
pub mod vehicle;

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../../../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
