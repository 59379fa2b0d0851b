//! The closed loop on a road with a reference line, lanes that end or a route demand
//! (SPEC §14): what [`super::run`] does differently there, in one place.
//!
//! * The planner is wrapped in [`InRoadFrame`] (the scene goes in world coordinates).
//! * Traffic lives in road coordinates ([`super::traffic`]); perception takes the cars within
//!   the windows along the road (stations) and the GP predicts them in road coordinates (so a
//!   car in a bend is predicted along its lane); the predictions are handed to the planner in
//!   the world, and the perceived vehicles too.
//! * The ego's plant, its tracker and the trace stay in the world. For traffic, gaps and
//!   lane changes the ego's rectangle is taken into road coordinates (its station rate
//!   `vx / (1 − κ·d)` as its speed); collisions are the world rectangles' overlaps, and
//!   off-road is any corner outside the true edges at its station (or where no lane exists).
//! * The run ends when the ego's station passes `end_x`.

use crate::geometry::Rect;
use crate::planner::frame::RoadFrame;
use crate::planner::PlanError;
use crate::predict::ObstaclePrediction;
use crate::road::{Frenet, Road};
use crate::scene::ObservedVehicle;
use crate::sim::scenario::Scenario;
use crate::vehicle::{self, State};

pub use crate::planner::frame::InRoadFrame;

/// The road of a run that is not the plain straight road.
#[derive(Debug, Clone)]
pub struct OnRoad {
    frame: RoadFrame,
    route: Option<crate::road::RouteDemand>,
}

impl OnRoad {
    /// `None` for the plain road (the run is as before); else the road model.
    ///
    /// # Errors
    /// The road is refused by the planner's frame (radius below its minimum).
    pub fn of(s: &Scenario) -> Result<Option<Self>, PlanError> {
        if s.road.is_plain() {
            return Ok(None);
        }
        let (road, route) = match s.road.geometry() {
            Ok(g) => g,
            Err(e) => return Err(PlanError::Road(e.to_string())),
        };
        Ok(Some(Self {
            frame: RoadFrame::new(road)?,
            route,
        }))
    }

    /// The road.
    pub fn road(&self) -> &Road {
        self.frame.road()
    }

    /// The route demand of the road.
    pub fn route(&self) -> Option<crate::road::RouteDemand> {
        self.route
    }

    /// The road's frame.
    pub fn frame(&self) -> &RoadFrame {
        &self.frame
    }

    /// A world rectangle in road coordinates (centre at `(s, d)`, heading relative to the
    /// road).
    pub fn rect_on_road(&self, world: &Rect, hint: Option<f64>) -> Rect {
        let f = self.frame.frenet([world.cx, world.cy], hint);
        let psi = self.road().reference().point(f.s).heading;
        Rect {
            cx: f.s,
            cy: f.d,
            heading: world.heading - psi,
            ..*world
        }
    }

    /// The station rate of a CG state's motion along its heading \[m/s\].
    pub fn station_rate(&self, x: &State, on_road: &Rect) -> f64 {
        let k = self.road().reference().point(on_road.cx).curvature;
        let scale = (1.0 - k * on_road.cy).max(crate::road::MIN_FRENET_SCALE);
        x[vehicle::VX] * on_road.heading.cos() / scale
    }

    /// Whether any corner of the world rectangle lies outside the true edges at its station.
    pub fn offroad(&self, world: &Rect, hint: Option<f64>) -> bool {
        world.corners().iter().any(|&c| {
            let f: Frenet = self.frame.frenet(c, hint);
            match self.road().edges_at(f.s) {
                Some((r, l)) => !(f.d >= r && f.d <= l),
                None => true,
            }
        })
    }

    /// Predictions made in road coordinates, in the world.
    pub fn predictions_to_world(&self, preds: &[ObstaclePrediction]) -> Vec<ObstaclePrediction> {
        preds
            .iter()
            .map(|o| self.frame.prediction_to_world(o))
            .collect()
    }

    /// Perceived vehicles in road coordinates, in the world.
    pub fn observed_to_world(&self, v: &[ObservedVehicle]) -> Vec<ObservedVehicle> {
        v.iter()
            .map(|o| {
                let w = self.road().to_world(Frenet { s: o.x, d: o.y });
                let lp = self.road().reference().point(o.x);
                ObservedVehicle {
                    x: w[0],
                    y: w[1],
                    heading: o.heading + lp.heading,
                    speed: o.speed * (1.0 - lp.curvature * o.y),
                    ..*o
                }
            })
            .collect()
    }
}
