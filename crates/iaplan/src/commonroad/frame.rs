//! The planner's frame on a joined CommonRoad road.
//!
//! The planner plans on a straight road along +x with lanes at constant lateral offsets
//! (`scene::Road`). On a lanelet road the closed loop hands it the scene in the road's frame
//! and takes the plan back into the world through [`RoadFrame`], the only thing
//! [`super::closed_loop`] knows about the conversion.
//!
//! Two frames implement it. The planner's own straightened Frenet frame
//! (`planner::frame::RoadFrame`, with the station rate and the road's steady-state cornering
//! mapped in both directions) is used wherever it accepts the road (radii of at least
//! `planner::frame::MIN_RADIUS` = 250 m along the whole reference line). A road with a
//! sharper bend somewhere (the joined A9 road has a 183 m radius at station 880, far from
//! where its planning problem drives) gets [`LocalProjection`]: a pose `(x, y, θ)` becomes
//! `(s, d, θ − ψ_ref(s))` by the road's Frenet projection ([`Road::to_frenet`],
//! [`Road::to_world`]), and the lanes the planner sees are the road's
//! lanes present at the ego's station, with their centre offset and width there, held
//! constant over the horizon. Speeds, yaw rate and steering are not changed, so the plan
//! ignores the reference line's curvature: an arc of length `L` at offset `d` on a line of
//! curvature `κ` is `L·(1 − κ·d)` long in the world, and the heading changes by `κ·L` more
//! than planned. The closed loop reports the largest `|κ|` over the stations it drove (the
//! A9 problem: 0.0036 1/m, a 280 m radius) and the tracker corrects the rest.

use crate::planner::frame::RoadFrame as StraightenedFrame;
use crate::road::{Frenet, Road};
use crate::scene;
use crate::vehicle::{self, Input, State, VehicleParams};

/// A pose: position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// x \[m\].
    pub x: f64,
    /// y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
}

/// What the closed loop needs of the planner's frame.
pub trait RoadFrame {
    /// A world pose in the planner's frame.
    fn to_planner(&self, p: Pose) -> Pose;
    /// A pose of the planner's frame in the world.
    fn to_world(&self, p: Pose) -> Pose;
    /// The road the planner sees from planner-frame position `x` (lanes from the right) and,
    /// for each of its lanes, the index of that lane on the joined road.
    fn planner_road(&self, x: f64) -> (scene::Road, Vec<usize>);
    /// Largest |curvature| of the frame's reference line over planner-frame `[x0, x1]`
    /// \[1/m\].
    fn max_curvature(&self, x0: f64, x1: f64) -> f64;
    /// A world CG state in the planner's frame.
    fn state_to_planner(&self, p: &VehicleParams, x: &State) -> State;
    /// A planner-frame plan (CG states, inputs at steps of `dt`) in the world; `world_x0`
    /// is the ego's world state at the plan's start.
    fn plan_to_world(
        &self,
        p: &VehicleParams,
        world_x0: &State,
        states: &[State],
        inputs: &[Input],
        dt: f64,
    ) -> (Vec<State>, Vec<Input>);
    /// Its name in the summary.
    fn name(&self) -> &'static str;
}

fn max_curvature_of(road: &Road, x0: f64, x1: f64) -> f64 {
    let line = road.reference();
    let (a, b) = (x0.max(0.0), x1.min(line.length()));
    let n = (((b - a) / 1.0).ceil() as usize).clamp(1, 100_000);
    (0..=n)
        .map(|i| {
            line.point(a + (b - a) * i as f64 / n as f64)
                .curvature
                .abs()
        })
        .fold(0.0, f64::max)
}

/// The road's straightened Frenet frame of the planner (`planner::frame::RoadFrame`: the
/// station rate and the steady-state cornering mapped in both directions), for roads whose
/// reference line it accepts (radii of at least `planner::frame::MIN_RADIUS`).
impl RoadFrame for StraightenedFrame {
    fn to_planner(&self, p: Pose) -> Pose {
        let f = self.frenet([p.x, p.y], None);
        let psi = self.road().reference().point(f.s).heading;
        Pose {
            x: f.s,
            y: f.d,
            heading: wrap(p.heading - psi),
        }
    }

    fn to_world(&self, p: Pose) -> Pose {
        let w = self.road().to_world(Frenet { s: p.x, d: p.y });
        let psi = self.road().reference().point(p.x).heading;
        Pose {
            x: w[0],
            y: w[1],
            heading: wrap(p.heading + psi),
        }
    }

    fn planner_road(&self, x: f64) -> (scene::Road, Vec<usize>) {
        // Every lane of the road, so indices are the road's.
        let road = self.straight_lanes(x);
        let index = (0..road.lanes.len()).collect();
        (road, index)
    }

    fn max_curvature(&self, x0: f64, x1: f64) -> f64 {
        max_curvature_of(self.road(), x0, x1)
    }

    fn state_to_planner(&self, p: &VehicleParams, x: &State) -> State {
        self.state_to_frame(p, x, None)
    }

    fn plan_to_world(
        &self,
        p: &VehicleParams,
        world_x0: &State,
        states: &[State],
        inputs: &[Input],
        dt: f64,
    ) -> (Vec<State>, Vec<Input>) {
        StraightenedFrame::plan_to_world(self, p, world_x0, states, inputs, dt)
    }

    fn name(&self) -> &'static str {
        "straightened-frenet"
    }
}

/// The local Frenet projection (see the module documentation).
#[derive(Debug, Clone)]
pub struct LocalProjection {
    road: Road,
}

impl LocalProjection {
    /// The projection onto `road`.
    pub fn new(road: Road) -> Self {
        Self { road }
    }

    /// The road.
    pub fn road(&self) -> &Road {
        &self.road
    }
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if r.is_finite() {
        r
    } else {
        a
    }
}

impl RoadFrame for LocalProjection {
    fn to_planner(&self, p: Pose) -> Pose {
        let f = self.road.to_frenet([p.x, p.y]);
        let psi = self.road.reference().point(f.s).heading;
        Pose {
            x: f.s,
            y: f.d,
            heading: wrap(p.heading - psi),
        }
    }

    fn to_world(&self, p: Pose) -> Pose {
        let w = self.road.to_world(Frenet { s: p.x, d: p.y });
        let psi = self.road.reference().point(p.x).heading;
        Pose {
            x: w[0],
            y: w[1],
            heading: wrap(p.heading + psi),
        }
    }

    fn planner_road(&self, x: f64) -> (scene::Road, Vec<usize>) {
        let lanes = self.road.lanes();
        let index: Vec<usize> = self.road.lanes_at(x).collect();
        let road = scene::Road {
            lanes: index
                .iter()
                .map(|&k| scene::Lane {
                    center: lanes[k].center_at(x),
                    width: lanes[k].width_at(x),
                })
                .collect(),
        };
        (road, index)
    }

    fn max_curvature(&self, x0: f64, x1: f64) -> f64 {
        max_curvature_of(&self.road, x0, x1)
    }

    fn state_to_planner(&self, _p: &VehicleParams, x: &State) -> State {
        let q = self.to_planner(Pose {
            x: x[vehicle::X],
            y: x[vehicle::Y],
            heading: x[vehicle::THETA],
        });
        let mut y = *x;
        y[vehicle::X] = q.x;
        y[vehicle::Y] = q.y;
        y[vehicle::THETA] = q.heading;
        y
    }

    fn plan_to_world(
        &self,
        _p: &VehicleParams,
        _world_x0: &State,
        states: &[State],
        inputs: &[Input],
        _dt: f64,
    ) -> (Vec<State>, Vec<Input>) {
        let ws = states
            .iter()
            .map(|x| {
                let q = self.to_world(Pose {
                    x: x[vehicle::X],
                    y: x[vehicle::Y],
                    heading: x[vehicle::THETA],
                });
                let mut y = *x;
                y[vehicle::X] = q.x;
                y[vehicle::Y] = q.y;
                y[vehicle::THETA] = q.heading;
                y
            })
            .collect();
        (ws, inputs.to_vec())
    }

    fn name(&self) -> &'static str {
        "local-projection"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::{Lane, ReferenceLine};

    #[test]
    fn round_trip_on_a_bend() {
        let pts: Vec<[f64; 2]> = (0..40)
            .map(|i| {
                let a = i as f64 * 0.02;
                [500.0 * a.sin(), 500.0 * (1.0 - a.cos())]
            })
            .collect();
        let road = Road::new(
            ReferenceLine::through(&pts).unwrap(),
            vec![Lane::constant(-2.0, 4.0), Lane::constant(2.0, 4.0)],
        )
        .unwrap();
        let f = LocalProjection::new(road);
        let p = Pose {
            x: 200.0,
            y: 45.0,
            heading: 0.5,
        };
        let q = f.to_planner(p);
        let r = f.to_world(q);
        assert!(
            (r.x - p.x).abs() < 1e-6 && (r.y - p.y).abs() < 1e-6,
            "{r:?}"
        );
        assert!((r.heading - p.heading).abs() < 1e-9);
        let (sr, idx) = f.planner_road(q.x);
        assert_eq!(idx, vec![0, 1]);
        assert_eq!(sr.lanes[1].center, 2.0);
        // A 500 m radius.
        let k = f.max_curvature(50.0, 300.0);
        assert!((k - 1.0 / 500.0).abs() < 2e-4, "{k}");
    }
}
