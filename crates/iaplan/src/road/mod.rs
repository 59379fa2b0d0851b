//! Road geometry (SPEC §14): a [reference line](ReferenceLine) with continuous curvature and
//! [lanes](Lane) given by their lateral offsets from it, numbered from the right, each
//! present between a start and an end station (an on-ramp that merges, an exit lane that
//! leaves), and [route demands](RouteDemand) "be in lane k by station s".
//!
//! Coordinates: `s` is the arc length along the reference line, `d` the signed offset to its
//! left (the Frenet frame). Lane `k`'s centre is at `d = center_k(s)`, its width `width_k(s)`;
//! both are piecewise linear in `s` between the lane's [samples](LaneSample) (one sample: a
//! constant). Lane 0 is the rightmost: where two lanes exist at the same station, the one
//! with the higher index lies to the left (or coincides with it, where one forks off the
//! other or merges into it).
//!
//! [`Road::two_lane`] is today's road: the line along +x through the origin, lanes at
//! `d = 2` and `d = 6`, 4 m wide, without ends; on it `s = x` and `d = y` exactly.

pub mod builtin;
pub mod line;
pub mod spec;

pub use line::{Frenet, LinePoint, ReferenceLine};

/// What is wrong with a road, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoadError {
    /// A field is out of range or inconsistent.
    #[error("invalid {field} = {value}: {requirement}")]
    Invalid {
        /// The field, e.g. `reference[3]` or `lanes[1].width`.
        field: String,
        /// Its value as given.
        value: String,
        /// What it must satisfy.
        requirement: String,
    },
}

impl RoadError {
    /// The same error with `prefix.` in front of the field name (`road.reference[3]`).
    pub fn prefixed(self, prefix: &str) -> Self {
        match self {
            RoadError::Invalid {
                field,
                value,
                requirement,
            } => RoadError::Invalid {
                field: if prefix.is_empty() {
                    field
                } else {
                    format!("{prefix}.{field}")
                },
                value,
                requirement,
            },
        }
    }
}

fn invalid(field: String, value: impl ToString, requirement: String) -> RoadError {
    RoadError::Invalid {
        field,
        value: value.to_string(),
        requirement,
    }
}

/// A lane's centre offset and width at one station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneSample {
    /// Station \[m\].
    pub s: f64,
    /// Offset of the lane centre from the reference line, positive to the left \[m\].
    pub center: f64,
    /// Lane width \[m\].
    pub width: f64,
}

/// One lane: its centre offset and width along the road, between `start` and `end`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    /// Samples in increasing station; linear in between, constant beyond the first and
    /// last.
    pub samples: Vec<LaneSample>,
    /// Station where the lane begins (`-∞`: before the road) \[m\].
    pub start: f64,
    /// Station where the lane ends (`+∞`: after the road) \[m\].
    pub end: f64,
}

impl Lane {
    /// A lane at a constant offset and width along the whole road.
    pub fn constant(center: f64, width: f64) -> Self {
        Self {
            samples: vec![LaneSample {
                s: 0.0,
                center,
                width,
            }],
            start: f64::NEG_INFINITY,
            end: f64::INFINITY,
        }
    }

    /// Whether the lane exists at station `s` (`start ≤ s ≤ end`).
    pub fn exists_at(&self, s: f64) -> bool {
        self.start <= s && s <= self.end
    }

    fn interp(&self, s: f64) -> (f64, f64) {
        let v = &self.samples;
        if v.len() == 1 || s <= v[0].s {
            return (v[0].center, v[0].width);
        }
        let last = v[v.len() - 1];
        if s >= last.s {
            return (last.center, last.width);
        }
        let k = v.partition_point(|x| x.s <= s); // 1..len-1
        let (a, b) = (v[k - 1], v[k]);
        let w = (s - a.s) / (b.s - a.s);
        (
            a.center + w * (b.center - a.center),
            a.width + w * (b.width - a.width),
        )
    }

    /// Centre offset at station `s` \[m\].
    pub fn center_at(&self, s: f64) -> f64 {
        self.interp(s).0
    }

    /// Width at station `s` \[m\].
    pub fn width_at(&self, s: f64) -> f64 {
        self.interp(s).1
    }

    /// Right and left edge offsets at station `s` \[m\].
    pub fn edges_at(&self, s: f64) -> (f64, f64) {
        let (c, w) = self.interp(s);
        (c - 0.5 * w, c + 0.5 * w)
    }
}

/// "Be in lane `lane` by station `by_station`" (an exit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteDemand {
    /// Lane index, from the right.
    pub lane: usize,
    /// Station by which the ego must be in it \[m\].
    pub by_station: f64,
}

/// Widest lane accepted \[m\].
pub const MAX_LANE_WIDTH: f64 = 20.0;

/// Lane edges must keep `1 − κ·d` at least this large: well inside the centre of curvature,
/// where the projection to `(s, d)` is unique and the Frenet map is regular.
pub const MIN_FRENET_SCALE: f64 = 0.2;

/// Where two lanes coincide (one forks off the other, or merges into it), the left one may
/// lie this much right of the right one, for the noise of recorded geometry \[m\].
pub const LANE_ORDER_TOLERANCE: f64 = 0.05;

/// A road: a reference line and its lanes (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    reference: ReferenceLine,
    lanes: Vec<Lane>,
}

impl Road {
    /// A road from its reference line and lanes (index 0 = rightmost).
    ///
    /// # Errors
    /// No lanes; a lane without samples, with non-finite or non-increasing sample stations,
    /// a non-finite centre, a width outside (0, [`MAX_LANE_WIDTH`]), a start not before its
    /// end; two lanes present at the same station out of order (lane `k + 1`'s centre right
    /// of lane `k`'s by more than [`LANE_ORDER_TOLERANCE`]; they may coincide, as at a fork); a lane edge so far to the inside of a bend that `1 − κ·d` falls below
    /// [`MIN_FRENET_SCALE`]. Fields are named `lanes[k]...`.
    pub fn new(reference: ReferenceLine, lanes: Vec<Lane>) -> Result<Self, RoadError> {
        if lanes.is_empty() {
            return Err(invalid(
                "lanes".into(),
                "[]",
                "a road needs at least one lane".into(),
            ));
        }
        for (k, lane) in lanes.iter().enumerate() {
            if lane.samples.is_empty() {
                return Err(invalid(
                    format!("lanes[{k}].samples"),
                    "[]",
                    "a lane needs at least one sample".into(),
                ));
            }
            for (j, smp) in lane.samples.iter().enumerate() {
                let f = |n: &str| format!("lanes[{k}].samples[{j}].{n}");
                if !smp.s.is_finite() {
                    return Err(invalid(f("s"), smp.s, "must be finite".into()));
                }
                if j > 0 && smp.s <= lane.samples[j - 1].s {
                    return Err(invalid(
                        f("s"),
                        smp.s,
                        format!(
                            "must be greater than the previous sample's station {}",
                            lane.samples[j - 1].s
                        ),
                    ));
                }
                if !smp.center.is_finite() {
                    return Err(invalid(f("center"), smp.center, "must be finite".into()));
                }
                if !(smp.width > 0.0 && smp.width < MAX_LANE_WIDTH) {
                    return Err(invalid(
                        f("width"),
                        smp.width,
                        format!("must lie in (0, {MAX_LANE_WIDTH}) m"),
                    ));
                }
            }
            if lane.start.is_nan() {
                return Err(invalid(
                    format!("lanes[{k}].start"),
                    lane.start,
                    "must be a number".into(),
                ));
            }
            if lane.end.is_nan() || lane.end <= lane.start {
                return Err(invalid(
                    format!("lanes[{k}].end"),
                    lane.end,
                    format!("must be a station after the lane's start {}", lane.start),
                ));
            }
        }
        let road = Self { reference, lanes };
        road.check_geometry()?;
        Ok(road)
    }

    /// Checks lane order and the Frenet bound at stations every ≤ 1 m along the line (and
    /// at every sample, start and end).
    fn check_geometry(&self) -> Result<(), RoadError> {
        let len = self.reference.length();
        let mut stations: Vec<f64> = Vec::new();
        let steps = (len.ceil() as usize).clamp(1, 200_000);
        stations.extend((0..=steps).map(|i| len * i as f64 / steps as f64));
        for lane in &self.lanes {
            stations.extend(lane.samples.iter().map(|x| x.s));
            stations.extend([lane.start, lane.end].into_iter().filter(|v| v.is_finite()));
        }
        stations.sort_by(f64::total_cmp);
        stations.dedup();
        for &s in &stations {
            let kappa = if (0.0..=len).contains(&s) {
                self.reference.point(s).curvature
            } else {
                0.0
            };
            let mut prev: Option<(usize, f64)> = None;
            for (k, lane) in self.lanes.iter().enumerate() {
                if !lane.exists_at(s) {
                    continue;
                }
                let c = lane.center_at(s);
                if let Some((j, cj)) = prev {
                    if c < cj - LANE_ORDER_TOLERANCE {
                        return Err(invalid(
                            format!("lanes[{k}].center"),
                            c,
                            format!(
                                "at station {s:.2} lane {k} must lie left of lane {j} (centre {cj}): lanes are numbered from the right"
                            ),
                        ));
                    }
                }
                prev = Some((k, c));
                let (r, l) = lane.edges_at(s);
                for d in [r, l] {
                    if 1.0 - kappa * d < MIN_FRENET_SCALE {
                        return Err(invalid(
                            format!("lanes[{k}]"),
                            format!("edge at d = {d:.3} m"),
                            format!(
                                "at station {s:.2} the reference line's radius is {:.2} m; lane edges must stay within {:.0} % of it on the inside of a bend",
                                1.0 / kappa.abs(),
                                100.0 * (1.0 - MIN_FRENET_SCALE)
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Today's road: along +x through the origin, two 4 m lanes with centres at `d = y = 2`
    /// and `6`, without ends (the scene's `Road::two_lane`). The line's nominal length is
    /// E2's 3000 m; a straight line goes on unchanged beyond both ends.
    pub fn two_lane() -> Self {
        Self::straight(3000.0, &[(2.0, 4.0), (6.0, 4.0)])
    }

    /// A straight road along +x, `length` long, with constant lanes `(center, width)` from
    /// the right and without ends.
    ///
    /// # Panics
    /// If the length or the lanes are invalid (a programming error in a built-in road).
    pub fn straight(length: f64, lanes: &[(f64, f64)]) -> Self {
        Self::new(
            ReferenceLine::straight([0.0, 0.0], 0.0, length).expect("a positive length"),
            lanes.iter().map(|&(c, w)| Lane::constant(c, w)).collect(),
        )
        .expect("valid built-in lanes")
    }

    /// The reference line.
    pub fn reference(&self) -> &ReferenceLine {
        &self.reference
    }

    /// The lanes, from the right.
    pub fn lanes(&self) -> &[Lane] {
        &self.lanes
    }

    /// Road coordinates of a world point.
    pub fn to_frenet(&self, p: [f64; 2]) -> Frenet {
        self.reference.to_frenet(p)
    }

    /// World point of road coordinates.
    pub fn to_world(&self, f: Frenet) -> [f64; 2] {
        self.reference.to_world(f)
    }

    /// Indices of the lanes present at station `s`, from the right.
    pub fn lanes_at(&self, s: f64) -> impl Iterator<Item = usize> + '_ {
        self.lanes
            .iter()
            .enumerate()
            .filter(move |(_, l)| l.exists_at(s))
            .map(|(k, _)| k)
    }

    /// Outer edges `(right, left)` of the drivable area at station `s` (offsets), or `None`
    /// where no lane exists.
    pub fn edges_at(&self, s: f64) -> Option<(f64, f64)> {
        let mut out: Option<(f64, f64)> = None;
        for k in self.lanes_at(s) {
            let (r, l) = self.lanes[k].edges_at(s);
            out = Some(match out {
                None => (r, l),
                Some((a, b)) => (a.min(r), b.max(l)),
            });
        }
        out
    }

    /// The lane containing offset `d` at station `s`, if any (on an edge two lanes share,
    /// the one on the right).
    pub fn lane_at(&self, s: f64, d: f64) -> Option<usize> {
        self.lanes_at(s).find(|&k| {
            let (r, l) = self.lanes[k].edges_at(s);
            r <= d && d <= l
        })
    }

    /// The lane present at station `s` whose centre is nearest to `d`, if any lane is.
    pub fn nearest_lane(&self, s: f64, d: f64) -> Option<usize> {
        let mut best: Option<(f64, usize)> = None;
        for k in self.lanes_at(s) {
            let e = (self.lanes[k].center_at(s) - d).abs();
            if best.is_none_or(|(b, _)| e < b) {
                best = Some((e, k));
            }
        }
        best.map(|(_, k)| k)
    }

    /// Checks a route demand against this road: the lane exists and is present at the
    /// demanded station.
    ///
    /// # Errors
    /// Names `route.lane` or `route.by_station`.
    pub fn check_route(&self, route: &RouteDemand) -> Result<(), RoadError> {
        if route.lane >= self.lanes.len() {
            return Err(invalid(
                "route.lane".into(),
                route.lane,
                format!("must be a lane index below {}", self.lanes.len()),
            ));
        }
        if !route.by_station.is_finite() {
            return Err(invalid(
                "route.by_station".into(),
                route.by_station,
                "must be finite".into(),
            ));
        }
        let lane = &self.lanes[route.lane];
        if !lane.exists_at(route.by_station) {
            return Err(invalid(
                "route.by_station".into(),
                route.by_station,
                format!(
                    "lane {} exists only between stations {} and {}",
                    route.lane, lane.start, lane.end
                ),
            ));
        }
        Ok(())
    }
}
