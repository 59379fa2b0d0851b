//! The closed loop (SPEC §5): scenario files, traffic, the ego's plant, perception, the
//! planner and tracking at their rates, ground-truth metrics and the trace.

pub mod batch;
pub mod courtesy;
pub mod external;
pub mod faults;
pub mod metrics;
pub mod on_road;
pub mod plant;
pub mod run;
pub mod scenario;
pub mod soak;
pub mod trace;
pub mod traffic;
pub mod traffic_model;
