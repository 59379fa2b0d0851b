//! The road as scenario files and the §10 request write it (serde types, validated into a
//! [`Road`]).
//!
//! ```toml
//! [road]
//! reference = [[0.0, 0.0], [500.0, 0.0], [900.0, 60.0]]   # optional; absent: along +x
//! lanes = [
//!   { center = 2.0, width = 4.0 },                         # offset from the line, from the right
//!   { center = 6.0, width = 4.0, start = 100.0, end = 800.0 },   # optional stations
//! ]
//! route = { lane = 0, by_station = 700.0 }                 # optional route demand
//! ```
//!
//! Without `reference` the line runs along +x through the origin, so a lane's `center` is its
//! `y`, exactly as in today's files: every existing road keeps its meaning. With it, `center`
//! is the signed offset `d` to the left of the line through those points.

use serde::{Deserialize, Serialize};

use super::{Lane, LaneSample, ReferenceLine, Road, RoadError, RouteDemand};

/// One lane as written: a constant offset and width, and where it begins and ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneGeometrySpec {
    /// Offset of the lane centre from the reference line (its `y` without one) \[m\].
    pub center: f64,
    /// Width \[m\].
    pub width: f64,
    /// Station where the lane begins; absent: it always exists before \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
    /// Station where the lane ends; absent: it goes on \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<f64>,
}

/// A route demand as written.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteDemandSpec {
    /// Lane index from the right.
    pub lane: usize,
    /// Station by which the lane must be reached \[m\].
    pub by_station: f64,
}

/// The road's geometry as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadGeometrySpec {
    /// Points of the reference line in driving order, `[[x, y], ...]`; absent: along +x.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<[f64; 2]>>,
    /// The lanes, from the right.
    pub lanes: Vec<LaneGeometrySpec>,
    /// The route demand, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteDemandSpec>,
}

impl RoadGeometrySpec {
    /// Builds and validates the road. `prefix` names where the spec sits in its file
    /// (`"road"`), and `length` is the road's length when no reference is given.
    ///
    /// # Errors
    /// Any invalid field, named with the prefix (`road.reference[2]`, `road.lanes[1].width`,
    /// `road.route.lane`).
    pub fn build(
        &self,
        prefix: &str,
        length: f64,
    ) -> Result<(Road, Option<RouteDemand>), RoadError> {
        let line = match &self.reference {
            Some(points) => ReferenceLine::through(points).map_err(|e| e.prefixed(prefix))?,
            None => ReferenceLine::straight([0.0, 0.0], 0.0, length).map_err(|e| {
                // The length is the file's own field beside `lanes`.
                let RoadError::Invalid {
                    value, requirement, ..
                } = e;
                RoadError::Invalid {
                    field: "length".into(),
                    value,
                    requirement,
                }
                .prefixed(prefix)
            })?,
        };
        let lanes = self
            .lanes
            .iter()
            .map(|l| Lane {
                samples: vec![LaneSample {
                    s: 0.0,
                    center: l.center,
                    width: l.width,
                }],
                start: l.start.unwrap_or(f64::NEG_INFINITY),
                end: l.end.unwrap_or(f64::INFINITY),
            })
            .collect();
        let road = Road::new(line, lanes).map_err(|e| rename_samples(e).prefixed(prefix))?;
        let route = match self.route {
            None => None,
            Some(r) => {
                let demand = RouteDemand {
                    lane: r.lane,
                    by_station: r.by_station,
                };
                road.check_route(&demand).map_err(|e| e.prefixed(prefix))?;
                Some(demand)
            }
        };
        Ok((road, route))
    }
}

/// A written lane has one sample: `lanes[k].samples[0].width` is `lanes[k].width` in the file.
fn rename_samples(e: RoadError) -> RoadError {
    match e {
        RoadError::Invalid {
            field,
            value,
            requirement,
        } => RoadError::Invalid {
            field: field.replace(".samples[0]", ""),
            value,
            requirement,
        },
    }
}
