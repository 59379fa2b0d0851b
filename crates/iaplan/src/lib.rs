//! IA Planner: motion planning by instantaneous analysis for automated cars in dense highway
//! traffic. See `ARCHITECTURE.md` for the pipeline and where each stage lives.

pub mod bench;
pub mod formulation;
pub mod heuristic;
pub mod predict;
pub mod scene;
pub mod vehicle;
