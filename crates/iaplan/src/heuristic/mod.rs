//! Heuristic reference speed `v_pre` (SPEC §4). [`follow_lane`] is the car-following
//! reference for one lane (the intelligent driver model against the predicted leader).
mod follow;

pub use follow::{follow_lane, FollowParams};
