//! The Frenet frame of a reference line: arc length `s` along it, signed offset `d` to its
//! left. Werling et al. plan `s(t)` and `d(t)` separately and map the pair back to the world.
//!
//! Only [`StraightLine`] is implemented (the road runs along +x: `s = x`, `d = y`), but the
//! planner reads the line through [`ReferenceLine`], and [`to_cartesian`] is the general
//! map for a line with curvature `κ_r(s)` (the standard Frenet–Cartesian relations, as in
//! Werling et al. Sec. II and its follow-ups), so a curved line only needs `point` and
//! `to_frenet`.

/// A point of the reference line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    /// World x \[m\].
    pub x: f64,
    /// World y \[m\].
    pub y: f64,
    /// Tangent heading θ_r \[rad\].
    pub theta: f64,
    /// Curvature κ_r \[1/m\].
    pub kappa: f64,
    /// Curvature derivative dκ_r/ds \[1/m²\].
    pub dkappa: f64,
}

/// A time-parameterised Frenet state: `(s, ṡ, s̈)` along, `(d, ḋ, d̈)` across.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrenetState {
    /// Arc length, its rate and acceleration.
    pub s: [f64; 3],
    /// Offset, its rate and acceleration.
    pub d: [f64; 3],
}

/// A world-frame point of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianPoint {
    /// x \[m\].
    pub x: f64,
    /// y \[m\].
    pub y: f64,
    /// Heading of the velocity \[rad\].
    pub theta: f64,
    /// Path curvature \[1/m\].
    pub kappa: f64,
    /// Speed \[m/s\].
    pub v: f64,
    /// Tangential acceleration \[m/s²\].
    pub a: f64,
}

/// A line the trajectories are planned along.
pub trait ReferenceLine: std::fmt::Debug {
    /// The line's point at arc length `s`.
    fn point(&self, s: f64) -> RefPoint;
    /// The Frenet state of a world point moving with velocity `vel` and acceleration `acc`
    /// (world-frame vectors).
    fn to_frenet(&self, pos: [f64; 2], vel: [f64; 2], acc: [f64; 2]) -> FrenetState;
}

/// A straight reference line through `origin` with heading `heading`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightLine {
    /// The point at `s = 0`.
    pub origin: [f64; 2],
    /// Heading \[rad\].
    pub heading: f64,
}

impl StraightLine {
    /// The road's line: along +x through the origin (`s = x`, `d = y`).
    pub fn along_x() -> Self {
        Self {
            origin: [0.0, 0.0],
            heading: 0.0,
        }
    }
}

impl ReferenceLine for StraightLine {
    fn point(&self, s: f64) -> RefPoint {
        let (sn, cs) = self.heading.sin_cos();
        RefPoint {
            x: self.origin[0] + s * cs,
            y: self.origin[1] + s * sn,
            theta: self.heading,
            kappa: 0.0,
            dkappa: 0.0,
        }
    }

    fn to_frenet(&self, pos: [f64; 2], vel: [f64; 2], acc: [f64; 2]) -> FrenetState {
        let (sn, cs) = self.heading.sin_cos();
        let along = |v: [f64; 2]| v[0] * cs + v[1] * sn;
        let across = |v: [f64; 2]| -v[0] * sn + v[1] * cs;
        let rel = [pos[0] - self.origin[0], pos[1] - self.origin[1]];
        FrenetState {
            s: [along(rel), along(vel), along(acc)],
            d: [across(rel), across(vel), across(acc)],
        }
    }
}

/// Below this `ṡ` \[m/s\] the path's shape is undefined; the point takes the line's heading.
const MIN_S_DOT: f64 = 0.1;

/// The world point of the Frenet state `f` on a line whose point at `f.s[0]` is `r`:
///
/// ```text
/// x = x_r − d·sin θ_r,  y = y_r + d·cos θ_r
/// d' = ḋ/ṡ,  d'' = (d̈ − d'·s̈)/ṡ²                          (derivatives in s)
/// Δθ = atan(d' / (1 − κ_r d)),  θ = θ_r + Δθ
/// κ = ((d'' + (κ_r' d + κ_r d')·tanΔθ)·cos²Δθ/(1 − κ_r d) + κ_r)·cosΔθ/(1 − κ_r d)
/// v = ṡ·(1 − κ_r d)/cosΔθ
/// a = s̈·(1 − κ_r d)/cosΔθ + ṡ²/cosΔθ·((1 − κ_r d)·tanΔθ·Δθ' − (κ_r' d + κ_r d')),
///     Δθ' = κ·(1 − κ_r d)/cosΔθ − κ_r
/// ```
pub fn to_cartesian(r: &RefPoint, f: &FrenetState) -> CartesianPoint {
    let [_, s_d, s_dd] = f.s;
    let [d, d_d, d_dd] = f.d;
    let (sn, cs) = r.theta.sin_cos();
    let (x, y) = (r.x - d * sn, r.y + d * cs);
    let one = 1.0 - r.kappa * d;
    if s_d.abs() < MIN_S_DOT {
        return CartesianPoint {
            x,
            y,
            theta: r.theta,
            kappa: 0.0,
            v: (s_d * one).hypot(d_d),
            a: s_dd * one,
        };
    }
    let dp = d_d / s_d;
    let dpp = (d_dd - dp * s_dd) / (s_d * s_d);
    let dtheta = dp.atan2(one);
    let (tan_dt, cos_dt) = (dtheta.tan(), dtheta.cos());
    let kr_d = r.dkappa * d + r.kappa * dp;
    let kappa = ((dpp + kr_d * tan_dt) * cos_dt * cos_dt / one + r.kappa) * cos_dt / one;
    let v = s_d * one / cos_dt;
    let dtheta_p = kappa * one / cos_dt - r.kappa;
    let a = s_dd * one / cos_dt + s_d * s_d / cos_dt * (one * tan_dt * dtheta_p - kr_d);
    CartesianPoint {
        x,
        y,
        theta: r.theta + dtheta,
        kappa,
        v,
        a,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rotated_line_round_trips_and_matches_finite_differences() {
        let line = StraightLine {
            origin: [3.0, -1.0],
            heading: 0.4,
        };
        // d(t) = 0.3 t², s(t) = 20 t + 0.25 t².
        let at = |t: f64| FrenetState {
            s: [20.0 * t + 0.25 * t * t, 20.0 + 0.5 * t, 0.5],
            d: [0.3 * t * t, 0.6 * t, 0.6],
        };
        let cart = |t: f64| {
            let f = at(t);
            to_cartesian(&line.point(f.s[0]), &f)
        };
        let (t, h) = (1.3, 1e-4);
        let (p0, pm, pp) = (cart(t), cart(t - h), cart(t + h));
        let vx = (pp.x - pm.x) / (2.0 * h);
        let vy = (pp.y - pm.y) / (2.0 * h);
        assert!((vx.hypot(vy) - p0.v).abs() < 1e-6);
        assert!((vy.atan2(vx) - p0.theta).abs() < 1e-7);
        assert!(((pp.v - pm.v) / (2.0 * h) - p0.a).abs() < 1e-5);
        let kappa = (pp.theta - pm.theta) / (2.0 * h) / p0.v;
        assert!((kappa - p0.kappa).abs() < 1e-7);
        let ax = (pp.x - 2.0 * p0.x + pm.x) / (h * h);
        let ay = (pp.y - 2.0 * p0.y + pm.y) / (h * h);
        let back = line.to_frenet([p0.x, p0.y], [vx, vy], [ax, ay]);
        let f = at(t);
        for i in 0..3 {
            assert!((back.s[i] - f.s[i]).abs() < 1e-3, "s[{i}]");
            assert!((back.d[i] - f.d[i]).abs() < 1e-3, "d[{i}]");
        }
    }
}
