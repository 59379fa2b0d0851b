//! The world the planner sees: a straight multi-lane road along +x and the vehicles on it.

pub mod generate;
pub mod idm;
pub mod scenarios;

/// Lateral extent of the drivable road (straight road along +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadEdges {
    /// Right edge y \[m\].
    pub y_min: f64,
    /// Left edge y \[m\].
    pub y_max: f64,
}

/// One lane of a straight road along +x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lane {
    /// Lateral position of the lane centre \[m\].
    pub center: f64,
    /// Lane width \[m\].
    pub width: f64,
}

/// A straight road along +x; lanes are listed by index from the right (lowest y).
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// The lanes, right to left.
    pub lanes: Vec<Lane>,
}

impl Road {
    /// The paper's road: two 4 m lanes, centres at y = 2 and y = 6, edges at 0 and 8.
    pub fn two_lane() -> Self {
        Self {
            lanes: vec![
                Lane {
                    center: 2.0,
                    width: 4.0,
                },
                Lane {
                    center: 6.0,
                    width: 4.0,
                },
            ],
        }
    }

    /// Outer edges of the drivable area.
    pub fn edges(&self) -> RoadEdges {
        let y_min = self
            .lanes
            .iter()
            .map(|l| l.center - 0.5 * l.width)
            .fold(f64::INFINITY, f64::min);
        let y_max = self
            .lanes
            .iter()
            .map(|l| l.center + 0.5 * l.width)
            .fold(f64::NEG_INFINITY, f64::max);
        RoadEdges { y_min, y_max }
    }

    /// Index of the lane whose centre is nearest to `y`.
    pub fn nearest_lane(&self, y: f64) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, l) in self.lanes.iter().enumerate() {
            let d = (l.center - y).abs();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }
}

/// A vehicle as perceived: pose of its rectangle's centre, speed along its heading, size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedVehicle {
    /// Identifier.
    pub id: u64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Speed along the heading \[m/s\].
    pub speed: f64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
}
