//! The reference line of a road: a curvature-continuous curve through given points,
//! evaluated by arc length `s`, and the projection of world points to `(s, d)`.
//!
//! # The curve
//!
//! Two points, or any number of points on one straight line in increasing order, give a
//! [straight line](ReferenceLine::straight): `x(s) = x₀ + s cos θ`, `y(s) = y₀ + s sin θ`,
//! evaluated in closed form (a line along +x through the origin maps `s = x`, `d = y` with
//! no rounding at all).
//!
//! Otherwise the curve is a C² cubic spline `r(t) = (x(t), y(t))` through the points, the
//! parameter `t` being the cumulative chord length, with the end slopes of the parabola
//! through the first (last) three points (Bessel end conditions). Because `r'` and `r''`
//! are continuous at the knots and `|r'|` stays away from zero (checked at construction),
//! the heading and the curvature `κ = (x'y'' − y'x'')/|r'|³` are continuous along the line;
//! `dκ/ds` is piecewise continuous. The spline is reparametrised by arc length: `s(t)` is the
//! 10-point Gauss–Legendre quadrature of `|r'|` over each segment (its error on these smooth
//! integrands is at the level of rounding; the tests compare it with a 2000-interval Simpson
//! rule), and `t(s)` is found by safeguarded Newton on that same quadrature, so `s` and `t`
//! map back and forth consistently to about 1e-12 m.
//!
//! Why this and not a clothoid spline: a clothoid fit through arbitrary points is a
//! nonlinear problem with no guarantee of a solution, while the interpolating cubic spline
//! is one tridiagonal solve, passes through every given point, and already has the property
//! the planner needs (continuous heading and curvature). The price is that its arc length is
//! not the parameter, which the quadrature and the Newton inversion above pay for.
//!
//! Beyond its ends the line goes on straight along its end tangents (curvature 0 there), so
//! points slightly before the start or past the end still have well-defined `(s, d)`, with
//! `s < 0` or `s > length`.
//!
//! # Projection
//!
//! [`ReferenceLine::to_frenet`] finds the nearest foot point. Each spline segment's Bézier
//! control polygon bounds it, which gives a lower bound on the distance from the point to
//! the segment; segments are examined starting from the most promising and skipped once
//! their bound exceeds the best distance found, so the answer is the global nearest foot
//! point, not a local one. Inside a segment the stationary points of `|r(t) − p|²` are
//! bracketed on 8 sub-intervals and refined by Newton's method with bisection fallback. Near
//! a sharp bend the foot point is unique only for `|d| < 1/|κ|` (inside the centre of
//! curvature two foot points are equally near); roads validate that their lanes stay within
//! that bound (see [`super::Road::new`]).

use super::RoadError;

/// A pose on the reference line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePoint {
    /// World x \[m\].
    pub x: f64,
    /// World y \[m\].
    pub y: f64,
    /// Heading of the tangent \[rad\].
    pub heading: f64,
    /// Curvature, positive to the left \[1/m\].
    pub curvature: f64,
    /// Derivative of the curvature along s \[1/m²\].
    pub dcurvature: f64,
}

/// Road coordinates: arc length along the reference line and offset to its left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frenet {
    /// Station: arc length along the reference line \[m\].
    pub s: f64,
    /// Signed lateral offset, positive to the left of the line \[m\].
    pub d: f64,
}

/// A reference line (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceLine {
    kind: Kind,
    length: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Straight {
        origin: [f64; 2],
        /// Unit tangent (cos θ, sin θ).
        dir: [f64; 2],
        heading: f64,
    },
    Spline(Spline),
}

/// Cubic pieces `r(t_i + u) = a + b u + c u² + d u³` for `u` in `[0, h_i]`.
#[derive(Debug, Clone, PartialEq)]
struct Spline {
    /// Knot parameters (cumulative chord length), `n + 1` of them.
    t: Vec<f64>,
    /// Per segment, x coefficients `[a, b, c, d]`.
    cx: Vec<[f64; 4]>,
    /// Per segment, y coefficients.
    cy: Vec<[f64; 4]>,
    /// Arc length at the knots.
    s: Vec<f64>,
    /// Per segment, the bounding box of its Bézier control polygon `[x_min, y_min, x_max, y_max]`.
    bbox: Vec<[f64; 4]>,
}

/// Two consecutive points closer than this are "repeated" \[m\].
pub const MIN_POINT_SPACING: f64 = 1e-3;

/// The 10-point Gauss–Legendre nodes on [0, 1] and their weights.
const GL_NODES: [f64; 10] = [
    0.013046735741414128,
    0.06746831665550773,
    0.16029521585048778,
    0.2833023029353764,
    0.4255628305091844,
    0.5744371694908156,
    0.7166976970646236,
    0.8397047841495122,
    0.9325316833444923,
    0.9869532642585859,
];
const GL_WEIGHTS: [f64; 10] = [
    0.033_335_672_154_344_06,
    0.074_725_674_575_290_3,
    0.10954318125799103,
    0.13463335965499818,
    0.14776211235737646,
    0.14776211235737646,
    0.13463335965499818,
    0.10954318125799103,
    0.074_725_674_575_290_3,
    0.033_335_672_154_344_06,
];

fn invalid(field: String, value: String, requirement: &str) -> RoadError {
    RoadError::Invalid {
        field,
        value,
        requirement: requirement.into(),
    }
}

fn fmt_point(p: [f64; 2]) -> String {
    format!("[{}, {}]", p[0], p[1])
}

impl ReferenceLine {
    /// A straight line from `origin` with `heading`, `length` long (it extends beyond both
    /// ends too).
    ///
    /// # Errors
    /// A non-finite origin or heading, or a length that is not positive and finite.
    pub fn straight(origin: [f64; 2], heading: f64, length: f64) -> Result<Self, RoadError> {
        if !(origin[0].is_finite() && origin[1].is_finite()) {
            return Err(invalid(
                "reference.origin".into(),
                fmt_point(origin),
                "must be finite",
            ));
        }
        if !heading.is_finite() {
            return Err(invalid(
                "reference.heading".into(),
                heading.to_string(),
                "must be finite",
            ));
        }
        if !(length > 0.0 && length.is_finite()) {
            return Err(invalid(
                "reference.length".into(),
                length.to_string(),
                "must be positive and finite",
            ));
        }
        // Exact for the axis directions, so a line along +x maps s = x, d = y bit for bit.
        let dir = if heading == 0.0 {
            [1.0, 0.0]
        } else {
            [heading.cos(), heading.sin()]
        };
        Ok(Self {
            kind: Kind::Straight {
                origin,
                dir,
                heading,
            },
            length,
        })
    }

    /// Today's road line: along +x through the origin, `length` long (`s = x`, `d = y`
    /// exactly, also beyond the ends).
    pub fn along_x(length: f64) -> Self {
        Self::straight([0.0, 0.0], 0.0, length).expect("a positive length")
    }

    /// The line through `points` in order (see the module documentation).
    ///
    /// # Errors
    /// Fewer than two points, a non-finite coordinate, two consecutive points closer than
    /// [`MIN_POINT_SPACING`], or points that make the curve turn back on itself; the error
    /// names `reference[i]`.
    pub fn through(points: &[[f64; 2]]) -> Result<Self, RoadError> {
        if points.len() < 2 {
            return Err(invalid(
                "reference".into(),
                format!("{} point(s)", points.len()),
                "needs at least two points",
            ));
        }
        for (i, p) in points.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(invalid(
                    format!("reference[{i}]"),
                    fmt_point(*p),
                    "must be finite",
                ));
            }
        }
        let mut chord = Vec::with_capacity(points.len());
        chord.push(0.0);
        for i in 1..points.len() {
            let h = dist(points[i - 1], points[i]);
            if h < MIN_POINT_SPACING {
                return Err(invalid(
                    format!("reference[{i}]"),
                    fmt_point(points[i]),
                    &format!(
                        "repeats reference[{}] = {} (closer than {MIN_POINT_SPACING} m)",
                        i - 1,
                        fmt_point(points[i - 1])
                    ),
                ));
            }
            chord.push(chord[i - 1] + h);
        }
        // Turning back: consecutive chords at more than 90° to each other.
        for i in 1..points.len() - 1 {
            let a = sub(points[i], points[i - 1]);
            let b = sub(points[i + 1], points[i]);
            if dot(a, b) <= 0.0 {
                return Err(invalid(
                    format!("reference[{}]", i + 1),
                    fmt_point(points[i + 1]),
                    &format!(
                        "turns back by more than 90° at reference[{i}]; a reference line must go forward"
                    ),
                ));
            }
        }
        let total = chord[chord.len() - 1];
        let first = points[0];
        let last = points[points.len() - 1];
        let dir = [(last[0] - first[0]) / total, (last[1] - first[1]) / total];
        let straight_len = dist(first, last);
        let collinear = points.iter().all(|p| {
            let q = sub(*p, first);
            (dir[0] * q[1] - dir[1] * q[0]).abs() <= 1e-9 * total.max(1.0)
        }) && (straight_len - total).abs() <= 1e-9 * total.max(1.0);
        if collinear {
            let heading = dir[1].atan2(dir[0]);
            return Self::straight(first, heading, straight_len);
        }
        let spline = Spline::fit(points, chord)?;
        let length = *spline.s.last().expect("knots");
        Ok(Self {
            kind: Kind::Spline(spline),
            length,
        })
    }

    /// Arc length from the first point to the last \[m\].
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Whether this is a straight line (evaluated in closed form).
    pub fn is_straight(&self) -> bool {
        matches!(self.kind, Kind::Straight { .. })
    }

    /// Stations of the given points (the knots) along the line; for a straight line the
    /// start and the end.
    pub fn knot_stations(&self) -> Vec<f64> {
        match &self.kind {
            Kind::Straight { .. } => vec![0.0, self.length],
            Kind::Spline(sp) => sp.s.clone(),
        }
    }

    /// The line's pose at station `s` (beyond the ends: on the end tangents).
    pub fn point(&self, s: f64) -> LinePoint {
        match &self.kind {
            Kind::Straight {
                origin,
                dir,
                heading,
            } => LinePoint {
                x: origin[0] + s * dir[0],
                y: origin[1] + s * dir[1],
                heading: *heading,
                curvature: 0.0,
                dcurvature: 0.0,
            },
            Kind::Spline(sp) => sp.point(s, self.length),
        }
    }

    /// The world point at road coordinates `(s, d)`.
    pub fn to_world(&self, f: Frenet) -> [f64; 2] {
        match &self.kind {
            Kind::Straight { origin, dir, .. } => [
                origin[0] + f.s * dir[0] - f.d * dir[1],
                origin[1] + f.s * dir[1] + f.d * dir[0],
            ],
            Kind::Spline(_) => {
                let p = self.point(f.s);
                let (sin, cos) = p.heading.sin_cos();
                [p.x - f.d * sin, p.y + f.d * cos]
            }
        }
    }

    /// The road coordinates of world point `p`: the nearest foot point on the line (or its
    /// straight extensions beyond the ends) and the signed distance to it.
    pub fn to_frenet(&self, p: [f64; 2]) -> Frenet {
        match &self.kind {
            Kind::Straight { origin, dir, .. } => {
                let q = [p[0] - origin[0], p[1] - origin[1]];
                Frenet {
                    s: q[0] * dir[0] + q[1] * dir[1],
                    d: dir[0] * q[1] - dir[1] * q[0],
                }
            }
            Kind::Spline(sp) => sp.project(p, self.length),
        }
    }
}

impl ReferenceLine {
    /// [`to_frenet`](Self::to_frenet) for a point known to be near station `s_hint`: only
    /// the line within `window` metres of it is searched, which is cheaper on long lines and
    /// keeps to the hinted leg of a hairpin. When the nearest foot point found lies on the
    /// window's edge or at an end of the line, the whole line is searched instead.
    pub fn to_frenet_near(&self, p: [f64; 2], s_hint: f64, window: f64) -> Frenet {
        match &self.kind {
            Kind::Straight { .. } => self.to_frenet(p),
            Kind::Spline(sp) => sp
                .project_near(p, s_hint, window, self.length)
                .unwrap_or_else(|| sp.project(p, self.length)),
        }
    }
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Slopes of the C² cubic spline through `(t_i, y_i)` with Bessel end slopes.
fn spline_slopes(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = t.len() - 1; // segments, at least 2 here
    let h: Vec<f64> = (0..n).map(|i| t[i + 1] - t[i]).collect();
    let del: Vec<f64> = (0..n).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
    let m0 = ((2.0 * h[0] + h[1]) * del[0] - h[0] * del[1]) / (h[0] + h[1]);
    let mn =
        ((2.0 * h[n - 1] + h[n - 2]) * del[n - 1] - h[n - 1] * del[n - 2]) / (h[n - 1] + h[n - 2]);
    let mut m = vec![0.0; n + 1];
    m[0] = m0;
    m[n] = mn;
    if n >= 2 {
        // Interior equations i = 1..n-1:
        // h_i m_{i-1} + 2(h_{i-1} + h_i) m_i + h_{i-1} m_{i+1} = 3(h_i δ_{i-1} + h_{i-1} δ_i).
        let k = n - 1;
        let mut diag = vec![0.0; k];
        let mut rhs = vec![0.0; k];
        let mut lower = vec![0.0; k];
        let mut upper = vec![0.0; k];
        for j in 0..k {
            let i = j + 1;
            diag[j] = 2.0 * (h[i - 1] + h[i]);
            rhs[j] = 3.0 * (h[i] * del[i - 1] + h[i - 1] * del[i]);
            lower[j] = h[i];
            upper[j] = h[i - 1];
        }
        rhs[0] -= lower[0] * m0;
        rhs[k - 1] -= upper[k - 1] * mn;
        // Thomas algorithm (the matrix is strictly diagonally dominant).
        for j in 1..k {
            let w = lower[j] / diag[j - 1];
            diag[j] -= w * upper[j - 1];
            rhs[j] -= w * rhs[j - 1];
        }
        m[k] = rhs[k - 1] / diag[k - 1];
        for j in (0..k - 1).rev() {
            m[j + 1] = (rhs[j] - upper[j] * m[j + 2]) / diag[j];
        }
    }
    m
}

fn coefficients(t: &[f64], y: &[f64], m: &[f64]) -> Vec<[f64; 4]> {
    (0..t.len() - 1)
        .map(|i| {
            let h = t[i + 1] - t[i];
            let del = (y[i + 1] - y[i]) / h;
            [
                y[i],
                m[i],
                (3.0 * del - 2.0 * m[i] - m[i + 1]) / h,
                (m[i] + m[i + 1] - 2.0 * del) / (h * h),
            ]
        })
        .collect()
}

fn poly(c: &[f64; 4], u: f64) -> [f64; 4] {
    [
        c[0] + u * (c[1] + u * (c[2] + u * c[3])),
        c[1] + u * (2.0 * c[2] + 3.0 * c[3] * u),
        2.0 * c[2] + 6.0 * c[3] * u,
        6.0 * c[3],
    ]
}

/// Position and derivatives of one segment at local parameter `u`.
#[derive(Debug, Clone, Copy)]
struct Eval {
    r: [f64; 2],
    d1: [f64; 2],
    d2: [f64; 2],
    d3: [f64; 2],
}

impl Spline {
    fn fit(points: &[[f64; 2]], t: Vec<f64>) -> Result<Self, RoadError> {
        let (xs, ys): (Vec<f64>, Vec<f64>) = points.iter().map(|p| (p[0], p[1])).unzip();
        let cx = coefficients(&t, &xs, &spline_slopes(&t, &xs));
        let cy = coefficients(&t, &ys, &spline_slopes(&t, &ys));
        let n = t.len() - 1;
        let mut sp = Self {
            t,
            cx,
            cy,
            s: Vec::with_capacity(n + 1),
            bbox: Vec::with_capacity(n),
        };
        // The speed |r'| must stay away from zero, or heading and curvature are undefined.
        for i in 0..n {
            let h = sp.h(i);
            for j in 0..=16 {
                let u = h * j as f64 / 16.0;
                let e = sp.eval(i, u);
                let speed = e.d1[0].hypot(e.d1[1]);
                if speed < 0.2 {
                    return Err(invalid(
                        format!("reference[{}]", i + 1),
                        fmt_point(points[i + 1]),
                        &format!(
                            "the curve between reference[{i}] and reference[{}] nearly stops (|dr/dt| = {speed:.3}); space the points more evenly",
                            i + 1
                        ),
                    ));
                }
            }
        }
        sp.s.push(0.0);
        for i in 0..n {
            let l = sp.seg_len(i, sp.h(i));
            sp.s.push(sp.s[i] + l);
            sp.bbox.push(sp.control_box(i));
        }
        Ok(sp)
    }

    fn h(&self, i: usize) -> f64 {
        self.t[i + 1] - self.t[i]
    }

    fn eval(&self, i: usize, u: f64) -> Eval {
        let x = poly(&self.cx[i], u);
        let y = poly(&self.cy[i], u);
        Eval {
            r: [x[0], y[0]],
            d1: [x[1], y[1]],
            d2: [x[2], y[2]],
            d3: [x[3], y[3]],
        }
    }

    fn speed(&self, i: usize, u: f64) -> f64 {
        let x = poly(&self.cx[i], u);
        let y = poly(&self.cy[i], u);
        x[1].hypot(y[1])
    }

    /// Arc length of segment `i` from `u = 0` to `u` (Gauss–Legendre).
    fn seg_len(&self, i: usize, u: f64) -> f64 {
        let mut acc = 0.0;
        for (x, w) in GL_NODES.iter().zip(GL_WEIGHTS.iter()) {
            acc += w * self.speed(i, x * u);
        }
        acc * u
    }

    fn control_box(&self, i: usize) -> [f64; 4] {
        let h = self.h(i);
        let ctrl = |c: &[f64; 4]| {
            let (a, b, cc, d) = (c[0], c[1] * h, c[2] * h * h, c[3] * h * h * h);
            [a, a + b / 3.0, a + 2.0 * b / 3.0 + cc / 3.0, a + b + cc + d]
        };
        let px = ctrl(&self.cx[i]);
        let py = ctrl(&self.cy[i]);
        let fold = |v: &[f64; 4], f: fn(f64, f64) -> f64| v.iter().copied().reduce(f).unwrap();
        [
            fold(&px, f64::min),
            fold(&py, f64::min),
            fold(&px, f64::max),
            fold(&py, f64::max),
        ]
    }

    /// Segment and local parameter of station `s` in `[0, length]`.
    fn locate(&self, s: f64) -> (usize, f64) {
        let n = self.cx.len();
        // Last knot station ≤ s.
        let i = match self.s.binary_search_by(|v| v.total_cmp(&s)) {
            Ok(k) => k.min(n - 1),
            Err(k) => k.saturating_sub(1).min(n - 1),
        };
        let target = s - self.s[i];
        let h = self.h(i);
        let seg = self.s[i + 1] - self.s[i];
        let (mut lo, mut hi) = (0.0, h);
        let mut u = (target / seg * h).clamp(0.0, h);
        for _ in 0..50 {
            let g = self.seg_len(i, u) - target;
            if g > 0.0 {
                hi = u;
            } else {
                lo = u;
            }
            let step = g / self.speed(i, u);
            let mut next = u - step;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - u).abs() <= 1e-14 * h.max(1.0) {
                u = next;
                break;
            }
            u = next;
        }
        (i, u)
    }

    fn point(&self, s: f64, length: f64) -> LinePoint {
        let n = self.cx.len();
        let (base_s, i, u) = if s < 0.0 {
            (0.0, 0, 0.0)
        } else if s > length {
            (length, n - 1, self.h(n - 1))
        } else {
            let (i, u) = self.locate(s);
            (s, i, u)
        };
        let e = self.eval(i, u);
        let sp2 = dot(e.d1, e.d1);
        let sp = sp2.sqrt();
        let heading = e.d1[1].atan2(e.d1[0]);
        if s < 0.0 || s > length {
            let ds = s - base_s;
            return LinePoint {
                x: e.r[0] + ds * e.d1[0] / sp,
                y: e.r[1] + ds * e.d1[1] / sp,
                heading,
                curvature: 0.0,
                dcurvature: 0.0,
            };
        }
        let cross = e.d1[0] * e.d2[1] - e.d1[1] * e.d2[0];
        let curvature = cross / (sp2 * sp);
        let dcross = e.d1[0] * e.d3[1] - e.d1[1] * e.d3[0];
        let dk_dt = (dcross * sp2 - 3.0 * cross * dot(e.d1, e.d2)) / (sp2 * sp2 * sp);
        LinePoint {
            x: e.r[0],
            y: e.r[1],
            heading,
            curvature,
            dcurvature: dk_dt / sp,
        }
    }

    /// Lower bound on the distance from `p` to segment `i`.
    fn lower_bound(&self, i: usize, p: [f64; 2]) -> f64 {
        let b = self.bbox[i];
        let dx = (b[0] - p[0]).max(p[0] - b[2]).max(0.0);
        let dy = (b[1] - p[1]).max(p[1] - b[3]).max(0.0);
        dx.hypot(dy)
    }

    /// `(distance², u)` of the nearest point of segment `i` to `p`.
    fn nearest_in_segment(&self, i: usize, p: [f64; 2]) -> (f64, f64) {
        let h = self.h(i);
        // f(u) = ½|r(u) − p|², f' = (r − p)·r', f'' = r'·r' + (r − p)·r''.
        let df = |u: f64| {
            let e = self.eval(i, u);
            let q = sub(e.r, p);
            (dot(q, e.d1), dot(e.d1, e.d1) + dot(q, e.d2), dot(q, q))
        };
        let mut best = {
            let a = df(0.0).2;
            let b = df(h).2;
            if a <= b {
                (a, 0.0)
            } else {
                (b, h)
            }
        };
        const K: usize = 8;
        let mut u0 = 0.0;
        let mut f0 = df(0.0).0;
        for j in 1..=K {
            let u1 = h * j as f64 / K as f64;
            let f1 = df(u1).0;
            if f0 <= 0.0 && f1 > 0.0 {
                // A minimum in [u0, u1]: Newton with bisection fallback.
                let (mut lo, mut hi) = (u0, u1);
                let mut u = if f0 == 0.0 {
                    u0
                } else {
                    u0 + (u1 - u0) * f0 / (f0 - f1)
                };
                for _ in 0..60 {
                    let (g, dg, _) = df(u);
                    if g > 0.0 {
                        hi = u;
                    } else {
                        lo = u;
                    }
                    let mut next = if dg > 0.0 { u - g / dg } else { f64::NAN };
                    if !(next >= lo && next <= hi) {
                        next = 0.5 * (lo + hi);
                    }
                    let done = (next - u).abs() <= 1e-15 * h.max(1.0) || hi - lo <= 1e-15;
                    u = next;
                    if done {
                        break;
                    }
                }
                let d2 = df(u).2;
                if d2 < best.0 {
                    best = (d2, u);
                }
            }
            u0 = u1;
            f0 = f1;
        }
        best
    }

    /// Newton steps on `(r − p)·r' = 0` from `(i, u)`, moving across knots, kept while they
    /// reduce that residual without moving away from `p`.
    fn polish(&self, p: [f64; 2], mut i: usize, mut u: f64, mut d2: f64) -> (usize, f64) {
        let n = self.cx.len();
        for _ in 0..4 {
            let e = self.eval(i, u);
            let q = sub(e.r, p);
            let g = dot(q, e.d1);
            let dg = dot(e.d1, e.d1) + dot(q, e.d2);
            if dg.is_nan() || dg <= 0.0 || g == 0.0 {
                break;
            }
            let (mut j, mut v) = (i, u - g / dg);
            while v < 0.0 && j > 0 {
                j -= 1;
                v += self.h(j);
            }
            while v > self.h(j) && j + 1 < n {
                v -= self.h(j);
                j += 1;
            }
            let v = v.clamp(0.0, self.h(j));
            let e2 = self.eval(j, v);
            let q2 = sub(e2.r, p);
            let nd2 = dot(q2, q2);
            // The distance is flat at the foot point: judge by the stationarity residual,
            // and only refuse steps that really move away.
            let ng = dot(q2, e2.d1);
            if ng.abs() >= g.abs() || nd2 > d2 * (1.0 + 1e-12) {
                break;
            }
            let moved = j != i || (v - u).abs() > 0.0;
            (i, u, d2) = (j, v, nd2);
            if !moved {
                break;
            }
        }
        (i, u)
    }

    fn project(&self, p: [f64; 2], length: f64) -> Frenet {
        let n = self.cx.len();
        // Start from the segment with the smallest lower bound, then visit the others that
        // could still be nearer.
        let mut first = 0;
        let mut first_lb = f64::INFINITY;
        for i in 0..n {
            let lb = self.lower_bound(i, p);
            if lb < first_lb {
                first_lb = lb;
                first = i;
            }
        }
        let (mut best_d2, mut best_u) = self.nearest_in_segment(first, p);
        let mut best_i = first;
        for i in 0..n {
            if i == first {
                continue;
            }
            let lb = self.lower_bound(i, p);
            if lb * lb >= best_d2 {
                continue;
            }
            let (d2, u) = self.nearest_in_segment(i, p);
            if d2 < best_d2 {
                best_d2 = d2;
                best_u = u;
                best_i = i;
            }
        }
        // The straight extensions beyond the ends.
        let ends = [
            (0usize, 0.0, 0.0, -1.0),
            (n - 1, self.h(n - 1), length, 1.0),
        ];
        for (i, u, s_end, sign) in ends {
            let e = self.eval(i, u);
            let sp = e.d1[0].hypot(e.d1[1]);
            let tan = [e.d1[0] / sp, e.d1[1] / sp];
            let q = sub(p, e.r);
            let along = dot(q, tan);
            if along * sign > 0.0 {
                let d = tan[0] * q[1] - tan[1] * q[0];
                if d * d <= best_d2 * (1.0 + 1e-12) {
                    return Frenet {
                        s: s_end + along,
                        d,
                    };
                }
            }
        }
        // A foot point within rounding of a knot can escape both segments' brackets (f' is
        // continuous there but evaluated from two polynomials): polish with Newton steps that
        // may cross the knot.
        let (best_i, best_u) = self.polish(p, best_i, best_u, best_d2);
        self.frenet_at(best_i, best_u, p)
    }

    fn frenet_at(&self, i: usize, u: f64, p: [f64; 2]) -> Frenet {
        let e = self.eval(i, u);
        let q = sub(p, e.r);
        let sp = e.d1[0].hypot(e.d1[1]);
        Frenet {
            s: self.s[i] + self.seg_len(i, u),
            d: (e.d1[0] * q[1] - e.d1[1] * q[0]) / sp,
        }
    }

    /// The segment holding station `s` (clamped to the line).
    fn segment_of(&self, s: f64) -> usize {
        let n = self.cx.len();
        self.s
            .partition_point(|v| *v <= s)
            .saturating_sub(1)
            .min(n - 1)
    }

    /// The nearest foot point among the segments within `window` of `s_hint`, or `None` when
    /// it lies on the window's edge (the true one may be outside) or at an end of the line.
    fn project_near(&self, p: [f64; 2], s_hint: f64, window: f64, length: f64) -> Option<Frenet> {
        if !(s_hint >= 0.0 && s_hint <= length && window >= 0.0) {
            return None;
        }
        let lo = self.segment_of(s_hint - window);
        let hi = self.segment_of(s_hint + window);
        let (mut best_d2, mut best_i, mut best_u) = (f64::INFINITY, lo, 0.0);
        for i in lo..=hi {
            let (d2, u) = self.nearest_in_segment(i, p);
            if d2 < best_d2 {
                (best_d2, best_i, best_u) = (d2, i, u);
            }
        }
        let (i, u) = self.polish(p, best_i, best_u, best_d2);
        if (i == lo && u == 0.0) || (i == hi && u == self.h(hi)) || i < lo || i > hi {
            return None;
        }
        Some(self.frenet_at(i, u, p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parabola_is_reproduced_by_three_points() {
        // y = x²/100 through x = 0, 10, 20: the Bessel spline is the parabola in t, which is
        // not the same curve as y(x) but must pass through the three points.
        let pts = [[0.0, 0.0], [10.0, 1.0], [20.0, 4.0]];
        let line = ReferenceLine::through(&pts).unwrap();
        for k in line.knot_stations().iter().zip(pts.iter()) {
            let p = line.point(*k.0);
            assert!((p.x - k.1[0]).abs() < 1e-9 && (p.y - k.1[1]).abs() < 1e-9);
        }
    }

    #[test]
    fn locate_inverts_arc_length() {
        let pts: Vec<[f64; 2]> = (0..20)
            .map(|i| {
                let a = i as f64 * 0.1;
                [100.0 * a.sin(), 100.0 * (1.0 - a.cos())]
            })
            .collect();
        let line = ReferenceLine::through(&pts).unwrap();
        let Kind::Spline(sp) = &line.kind else {
            panic!("a spline")
        };
        for j in 0..200 {
            let s = line.length() * j as f64 / 199.0;
            let (i, u) = sp.locate(s);
            let back = sp.s[i] + sp.seg_len(i, u);
            assert!((back - s).abs() < 1e-9, "s {s} back {back}");
        }
    }
}
