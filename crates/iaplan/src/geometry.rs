//! Oriented rectangles: the ground-truth shape of every vehicle (SPEC §5). Collisions and
//! road departures are judged here, never with the planner's circles.

use crate::vehicle::{self, VehicleParams};

/// An oriented rectangle: centre, heading, full length and width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Centre x \[m\].
    pub cx: f64,
    /// Centre y \[m\].
    pub cy: f64,
    /// Heading of the long axis \[rad\].
    pub heading: f64,
    /// Length along the heading \[m\].
    pub length: f64,
    /// Width across the heading \[m\].
    pub width: f64,
}

impl Rect {
    /// The ego's body rectangle for a CG state: the rectangle's centre is midway between the
    /// axles, `(l1 − l2)/2` ahead of the CG along the heading.
    pub fn ego(p: &VehicleParams, x: &vehicle::State) -> Self {
        let off = ego_centre_offset(p);
        let (s, c) = x[vehicle::THETA].sin_cos();
        Self {
            cx: x[vehicle::X] + off * c,
            cy: x[vehicle::Y] + off * s,
            heading: x[vehicle::THETA],
            length: p.length,
            width: p.width,
        }
    }

    /// The four corners, counter-clockwise from the front left.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        let at = |l: f64, w: f64| [self.cx + l * c - w * s, self.cy + l * s + w * c];
        [at(hl, hw), at(-hl, hw), at(-hl, -hw), at(hl, -hw)]
    }

    /// Lowest and highest y of the rectangle.
    pub fn y_extent(&self) -> (f64, f64) {
        let (s, c) = self.heading.sin_cos();
        let h = 0.5 * (self.length * s.abs() + self.width * c.abs());
        (self.cy - h, self.cy + h)
    }

    /// Separating-axis gap to `other`: the largest separation along the four face normals.
    /// Positive means the rectangles are disjoint (and at least that far apart along that
    /// axis), negative means they overlap (by at least that much along every axis).
    pub fn gap(&self, other: &Rect) -> f64 {
        let axes = |r: &Rect| {
            let (s, c) = r.heading.sin_cos();
            [[c, s], [-s, c]]
        };
        let (aa, ba) = (axes(self), axes(other));
        let (dx, dy) = (other.cx - self.cx, other.cy - self.cy);
        let radius = |r: &Rect, ax: &[[f64; 2]; 2], n: [f64; 2]| {
            0.5 * r.length * (ax[0][0] * n[0] + ax[0][1] * n[1]).abs()
                + 0.5 * r.width * (ax[1][0] * n[0] + ax[1][1] * n[1]).abs()
        };
        aa.iter()
            .chain(ba.iter())
            .map(|&n| (dx * n[0] + dy * n[1]).abs() - radius(self, &aa, n) - radius(other, &ba, n))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Whether the rectangles overlap (touching counts as not overlapping).
    pub fn overlaps(&self, other: &Rect) -> bool {
        self.gap(other) < 0.0
    }
}

/// Distance from the ego's CG forward to its rectangle's centre, `(l1 − l2)/2` (negative for
/// the default car, whose CG is ahead of the axle midpoint).
pub fn ego_centre_offset(p: &VehicleParams) -> f64 {
    0.5 * (p.l1 - p.l2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(cx: f64, cy: f64, heading: f64) -> Rect {
        Rect {
            cx,
            cy,
            heading,
            length: 4.0,
            width: 2.0,
        }
    }

    #[test]
    fn axis_aligned_gaps_are_the_bumper_distances() {
        let a = r(0.0, 0.0, 0.0);
        assert!((a.gap(&r(5.0, 0.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((a.gap(&r(0.0, 3.5, 0.0)) - 1.5).abs() < 1e-12);
        assert!((a.gap(&r(3.0, 0.0, 0.0)) + 1.0).abs() < 1e-12);
        assert!(a.overlaps(&r(3.9, 1.9, 0.0)));
        assert!(!a.overlaps(&r(4.1, 0.0, 0.0)));
    }

    #[test]
    fn a_rotated_rectangle_is_judged_by_its_corners() {
        // A square of side 2 rotated by 45° has its corner √2 from its centre.
        let sq = Rect {
            cx: 0.0,
            cy: 0.0,
            heading: std::f64::consts::FRAC_PI_4,
            length: 2.0,
            width: 2.0,
        };
        let near = Rect {
            cx: 2.0 + 2f64.sqrt() - 0.05,
            ..r(0.0, 0.0, 0.0)
        };
        let far = Rect {
            cx: 2.0 + 2f64.sqrt() + 0.05,
            ..r(0.0, 0.0, 0.0)
        };
        assert!(sq.overlaps(&near));
        assert!(!sq.overlaps(&far));
        // Agreement with a brute-force point test on a grid of placements.
        let inside = |q: &Rect, p: [f64; 2]| {
            let (s, c) = q.heading.sin_cos();
            let (dx, dy) = (p[0] - q.cx, p[1] - q.cy);
            (dx * c + dy * s).abs() <= 0.5 * q.length && (-dx * s + dy * c).abs() <= 0.5 * q.width
        };
        for i in 0..40 {
            for j in 0..40 {
                let b = r(-4.0 + 0.2 * i as f64, -4.0 + 0.2 * j as f64, 0.3);
                // Sample both boundaries densely; overlap of convex sets shows as a point of
                // one inside the other.
                let samples = |q: &Rect| -> Vec<[f64; 2]> {
                    let c = q.corners();
                    (0..4)
                        .flat_map(|e| {
                            let (p0, p1) = (c[e], c[(e + 1) % 4]);
                            (0..50).map(move |t| {
                                let w = t as f64 / 50.0;
                                [p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1])]
                            })
                        })
                        .collect()
                };
                let brute = samples(&sq).iter().any(|&p| inside(&b, p))
                    || samples(&b).iter().any(|&p| inside(&sq, p));
                let g = sq.gap(&b);
                if g.abs() > 0.05 {
                    assert_eq!(g < 0.0, brute, "placement {i},{j}: gap {g}");
                }
            }
        }
    }

    #[test]
    fn corners_and_extent_agree() {
        let q = r(10.0, 2.0, 0.2);
        let (lo, hi) = q.y_extent();
        let ys: Vec<f64> = q.corners().iter().map(|c| c[1]).collect();
        let (mn, mx) = ys
            .iter()
            .fold((f64::MAX, f64::MIN), |a, &y| (a.0.min(y), a.1.max(y)));
        assert!((lo - mn).abs() < 1e-12 && (hi - mx).abs() < 1e-12);
    }

    #[test]
    fn the_ego_rectangle_sits_between_the_axles() {
        let p = VehicleParams::default();
        let mut x = [0.0; vehicle::NX];
        x[vehicle::X] = 10.0;
        let q = Rect::ego(&p, &x);
        assert!((q.cx - (10.0 + 0.5 * (p.l1 - p.l2))).abs() < 1e-12);
        assert_eq!((q.length, q.width), (p.length, p.width));
    }
}
