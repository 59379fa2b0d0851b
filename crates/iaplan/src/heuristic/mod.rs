//! Heuristic reference speed `v_pre` (SPEC §4). [`follow_lane`] is the car-following
//! reference for one lane (the intelligent driver model against the predicted leader).
//! [`search_lane`] is the station–time Hybrid A* for one lane: the fastest comfortable
//! `s(t)` that stays out of the obstacles' predicted occupancy (with time-headway gaps).
mod follow;
mod xt;

pub use follow::{follow_lane, reference_idm};
pub use xt::{
    search_lane, search_lane_bounded_into, search_lane_into, XtEgo, XtError, XtParams, XtProfile,
};
