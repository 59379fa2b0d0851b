//! A road other than the straight one along +x (SPEC §14) as the run figures draw it: its
//! surface, edges, lines between lanes and lane centres as polylines, in road coordinates
//! `(s, d)` for Fig. 13 and in the world for the top view of the road
//! ([`super::write_run_figures`] with [`RunFigure::shape`](super::RunFigure::shape)).
//!
//! [`RoadShape::of`] fills it from a [`Road`]; the struct itself is plain data.

use crate::road::{Frenet, Road};

/// Spacing of the stations the markings are sampled at \[m\].
pub const MARKING_STEP_M: f64 = 5.0;

/// Length of road the detail panel of the top view shows \[m\].
pub const DETAIL_LENGTH_M: f64 = 300.0;

/// What a polyline of a road drawing is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkingKind {
    /// The road surface: a closed polygon, filled.
    Surface,
    /// An outer edge of the road: solid.
    Edge,
    /// The line between two lanes: dashed.
    Divider,
    /// A lane's centre line: faint and dotted.
    Centre,
}

/// One polyline of a road drawing.
#[derive(Debug, Clone, PartialEq)]
pub struct Marking {
    /// What it is.
    pub kind: MarkingKind,
    /// Its points, `[s, d]` or `[x, y]` \[m\].
    pub points: Vec<[f64; 2]>,
}

/// A road along a reference line, with lanes that may begin and end, as the run figures draw
/// it. With it, Fig. 13 draws each run's offset `d` over its station `s` (the runs' `x` and
/// `y` hold them), and a third figure, `road_world`, draws the road and the runs' `paths` in
/// the world: the whole road, and a detail of [`DETAIL_LENGTH_M`] of it.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadShape {
    /// The markings in road coordinates `[s, d]`.
    pub frenet: Vec<Marking>,
    /// The same markings in the world `[x, y]`.
    pub world: Vec<Marking>,
    /// Each run's rectangle centre in the world, in the order of the runs, one point per
    /// sample.
    pub paths: Vec<Vec<[f64; 2]>>,
    /// The world window of the detail panel, `[x_lo, x_hi, y_lo, y_hi]` \[m\].
    pub detail: [f64; 4],
    /// What the detail panel shows, e.g. `"stations 300–600 m: the first of the sharpest
    /// bends, radius 400 m"`.
    pub detail_label: String,
}

/// Splits `(s, value)` samples into runs of consecutive `Some`s.
fn segments(samples: &[(f64, Option<f64>)]) -> Vec<Vec<[f64; 2]>> {
    let mut out: Vec<Vec<[f64; 2]>> = Vec::new();
    let mut open = false;
    for &(s, v) in samples {
        match v {
            Some(d) => {
                if !open {
                    out.push(Vec::new());
                    open = true;
                }
                if let Some(seg) = out.last_mut() {
                    seg.push([s, d]);
                }
            }
            None => open = false,
        }
    }
    out.retain(|seg| seg.len() >= 2);
    out
}

impl RoadShape {
    /// The drawing of `road` over stations `0..=length`, with the runs' world `paths`. The
    /// detail panel shows [`DETAIL_LENGTH_M`] around the sharpest bend; on a road without
    /// bends, around the first station where a lane begins or ends, else the road's start.
    pub fn of(road: &Road, length: f64, paths: Vec<Vec<[f64; 2]>>) -> Self {
        let length = if length.is_finite() && length > 0.0 {
            length
        } else {
            road.reference().length()
        };
        let steps = (length / MARKING_STEP_M).ceil().max(1.0) as usize;
        let stations: Vec<f64> = (0..=steps)
            .map(|i| length * i as f64 / steps as f64)
            .collect();
        let sample = |f: &dyn Fn(f64) -> Option<f64>| -> Vec<(f64, Option<f64>)> {
            stations.iter().map(|&s| (s, f(s))).collect()
        };
        let mut frenet = Vec::new();
        // The surface and the outer edges, per stretch where some lane exists.
        let right = segments(&sample(&|s| road.edges_at(s).map(|e| e.0)));
        let left = segments(&sample(&|s| road.edges_at(s).map(|e| e.1)));
        for (r, l) in right.iter().zip(&left) {
            let mut poly = r.clone();
            poly.extend(l.iter().rev());
            frenet.push(Marking {
                kind: MarkingKind::Surface,
                points: poly,
            });
        }
        for seg in right.into_iter().chain(left) {
            frenet.push(Marking {
                kind: MarkingKind::Edge,
                points: seg,
            });
        }
        // Between lanes: a lane's left edge where a lane to its left exists too.
        let lanes = road.lanes();
        for k in 0..lanes.len().saturating_sub(1) {
            let lane = &lanes[k];
            for seg in segments(&sample(&|s| {
                let next = lanes.iter().skip(k + 1).any(|l| l.exists_at(s));
                (lane.exists_at(s) && next).then(|| lane.edges_at(s).1)
            })) {
                frenet.push(Marking {
                    kind: MarkingKind::Divider,
                    points: seg,
                });
            }
        }
        for lane in lanes {
            for seg in segments(&sample(&|s| lane.exists_at(s).then(|| lane.center_at(s)))) {
                frenet.push(Marking {
                    kind: MarkingKind::Centre,
                    points: seg,
                });
            }
        }
        let world = frenet
            .iter()
            .map(|m| Marking {
                kind: m.kind,
                points: m
                    .points
                    .iter()
                    .map(|p| road.to_world(Frenet { s: p[0], d: p[1] }))
                    .collect(),
            })
            .collect();
        let (detail, detail_label) = detail_window(road, length, &stations);
        Self {
            frenet,
            world,
            paths,
            detail,
            detail_label,
        }
    }
}

/// The detail panel's world window and its label (see [`RoadShape::of`]).
fn detail_window(road: &Road, length: f64, stations: &[f64]) -> ([f64; 4], String) {
    let line = road.reference();
    let (mut s_k, mut k_max) = (0.0, 0.0f64);
    for &s in stations {
        let k = line.point(s).curvature.abs();
        if k > k_max + 1e-12 {
            (s_k, k_max) = (s, k);
        }
    }
    let ends: Vec<f64> = road
        .lanes()
        .iter()
        .flat_map(|l| [l.start, l.end])
        .filter(|v| v.is_finite() && (0.0..=length).contains(v))
        .collect();
    let half = 0.5 * DETAIL_LENGTH_M;
    let (centre, what) = if k_max > 1e-5 {
        // The middle of the first of the sharpest arcs: the first stretch of stations whose
        // curvature is within 5 % of the largest (a line through rounded points wobbles by
        // a few per cent), its radius from the mean curvature over it.
        let near = |s: f64| line.point(s).curvature.abs() >= 0.95 * k_max;
        let s_first = stations.iter().copied().find(|&s| near(s)).unwrap_or(s_k);
        let arc: Vec<f64> = stations
            .iter()
            .copied()
            .filter(|&s| s >= s_first)
            .take_while(|&s| near(s))
            .collect();
        let k_mean = arc
            .iter()
            .map(|&s| line.point(s).curvature.abs())
            .sum::<f64>()
            / arc.len().max(1) as f64;
        let s_end = arc.last().copied().unwrap_or(s_first);
        (
            0.5 * (s_first + s_end),
            format!(
                "the first of the sharpest bends, radius {:.0} m",
                1.0 / k_mean
            ),
        )
    } else if let Some(&s) = ends.iter().min_by(|a, b| a.total_cmp(b)) {
        (s, format!("where a lane begins or ends (station {s:.0} m)"))
    } else {
        (half, "the road's start".to_string())
    };
    let lo = (centre - half).clamp(0.0, (length - DETAIL_LENGTH_M).max(0.0));
    let hi = (lo + DETAIL_LENGTH_M).min(length);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let n = 60;
    for i in 0..=n {
        let s = lo + (hi - lo) * i as f64 / n as f64;
        if let Some((r, l)) = road.edges_at(s) {
            for d in [r, l] {
                let w = road.to_world(Frenet { s, d });
                (x0, x1, y0, y1) = (x0.min(w[0]), x1.max(w[0]), y0.min(w[1]), y1.max(w[1]));
            }
        }
    }
    if !x0.is_finite() {
        let w = road.to_world(Frenet { s: lo, d: 0.0 });
        (x0, x1, y0, y1) = (w[0] - half, w[0] + half, w[1] - 10.0, w[1] + 10.0);
    }
    (
        [x0 - 5.0, x1 + 5.0, y0 - 5.0, y1 + 5.0],
        format!("stations {lo:.0}–{hi:.0} m: {what}"),
    )
}

/// Road coordinates `(s, d)` of world points, each projected near the previous one's
/// station (the first globally).
pub fn to_road_frame(road: &Road, x: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut s_out = Vec::with_capacity(x.len());
    let mut d_out = Vec::with_capacity(x.len());
    let mut hint: Option<f64> = None;
    for (&px, &py) in x.iter().zip(y) {
        let f = match hint {
            Some(h) => road.reference().to_frenet_near([px, py], h, 50.0),
            None => road.to_frenet([px, py]),
        };
        hint = Some(f.s);
        s_out.push(f.s);
        d_out.push(f.d);
    }
    (s_out, d_out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::builtin;

    #[test]
    fn segments_split_where_a_value_is_missing() {
        let s = segments(&[
            (0.0, Some(1.0)),
            (1.0, Some(2.0)),
            (2.0, None),
            (3.0, Some(3.0)),
            (4.0, None),
            (5.0, Some(4.0)),
            (6.0, Some(5.0)),
        ]);
        assert_eq!(
            s,
            vec![vec![[0.0, 1.0], [1.0, 2.0]], vec![[5.0, 4.0], [6.0, 5.0]]]
        );
    }

    #[test]
    fn the_exit_lane_ends_in_the_drawing_and_the_bend_is_the_detail() {
        let (road, _) = builtin::exit();
        let shape = RoadShape::of(&road, 3000.0, vec![]);
        let centres: Vec<&Marking> = shape
            .frenet
            .iter()
            .filter(|m| m.kind == MarkingKind::Centre)
            .collect();
        assert_eq!(centres.len(), 3);
        // Lane 0's centre stops at its end, 2700 m.
        let last = centres[0].points.last().unwrap();
        assert!(last[0] <= builtin::EXIT_LANE_END && last[0] > builtin::EXIT_LANE_END - 5.1);
        assert!(
            shape.detail_label.contains("2700"),
            "{}",
            shape.detail_label
        );

        let curved = builtin::e2_curved();
        let shape = RoadShape::of(&curved, 3000.0, vec![]);
        assert!(
            shape.detail_label.contains("radius 400 m"),
            "{}",
            shape.detail_label
        );
        // World markings lie on the road: the right edge 0 m, the left 8 m off the line.
        for m in shape.world.iter().filter(|m| m.kind == MarkingKind::Edge) {
            for p in &m.points {
                let f = curved.to_frenet(*p);
                assert!(f.d.abs() < 1e-6 || (f.d - 8.0).abs() < 1e-6, "{f:?}");
            }
        }
        let (s, d) = to_road_frame(
            &curved,
            &[shape.world[1].points[10][0]],
            &[shape.world[1].points[10][1]],
        );
        assert!((s[0] - shape.frenet[1].points[10][0]).abs() < 1e-6 && d[0].abs() < 1e-6);
    }
}
