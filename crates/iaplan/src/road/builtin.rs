//! The built-in roads of SPEC §14: `e2-curved`, `e2-3lane` and `exit`.
//!
//! `e2-curved` is E2's two-lane road bent: its reference line follows a curvature profile made
//! of straights, arcs and clothoid transitions (curvature linear in s over 100 m), sampled
//! every 10 m and passed through [`ReferenceLine::through`]; the sharpest arcs have a 400 m
//! radius (the spline through the samples stays within 0.1 % of the profile's curvature,
//! tested).

use super::{Lane, ReferenceLine, Road, RouteDemand};

/// Length of the built-in roads, E2's \[m\].
pub const LENGTH: f64 = 3000.0;

/// Station by which `exit` demands the rightmost lane \[m\].
pub const EXIT_STATION: f64 = 2500.0;

/// Where the exit lane of `exit` leaves the road \[m\].
pub const EXIT_LANE_END: f64 = 2700.0;

/// `e2-curved`'s curvature profile: `(length, curvature at the end)` pieces, the curvature
/// linear within each piece, starting from 0.
pub const E2_CURVED_PROFILE: [(f64, f64); 13] = [
    (200.0, 0.0),
    (100.0, 1.0 / 400.0), // into a 400 m left bend
    (300.0, 1.0 / 400.0),
    (100.0, 0.0),
    (300.0, 0.0),
    (100.0, -1.0 / 400.0), // a 400 m right bend
    (300.0, -1.0 / 400.0),
    (100.0, 0.0),
    (300.0, 0.0),
    (100.0, 1.0 / 600.0), // a 600 m left bend
    (400.0, 1.0 / 600.0),
    (100.0, 0.0),
    (600.0, 0.0),
];

/// The curvature of [`E2_CURVED_PROFILE`] at station `s`.
pub fn e2_curved_curvature(s: f64) -> f64 {
    let mut s0 = 0.0;
    let mut k0 = 0.0;
    for (len, k1) in E2_CURVED_PROFILE {
        if s <= s0 + len {
            return k0 + (k1 - k0) * ((s - s0) / len).clamp(0.0, 1.0);
        }
        s0 += len;
        k0 = k1;
    }
    k0
}

/// Points every `spacing` metres along a curve with curvature `kappa(s)`, starting at the
/// origin heading +x, `length` long (heading and position integrated with Simpson's rule on
/// 0.05 m steps).
pub fn integrate_curve(kappa: impl Fn(f64) -> f64, length: f64, spacing: f64) -> Vec<[f64; 2]> {
    let h = 0.05;
    let per = (spacing / h).round() as usize;
    let n = (length / h).round() as usize;
    let mut out = vec![[0.0, 0.0]];
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        let s = i as f64 * h;
        // Heading at s, s + h/2, s + h (the curvature is linear within a step but for the
        // profile's corners, which the small step makes negligible).
        let th_mid = th + 0.25 * h * (kappa(s) + kappa(s + 0.5 * h));
        let th_end = th + h / 6.0 * (kappa(s) + 4.0 * kappa(s + 0.5 * h) + kappa(s + h));
        x += h / 6.0 * (th.cos() + 4.0 * th_mid.cos() + th_end.cos());
        y += h / 6.0 * (th.sin() + 4.0 * th_mid.sin() + th_end.sin());
        th = th_end;
        if (i + 1) % per == 0 || i + 1 == n {
            out.push([x, y]);
        }
    }
    out
}

fn e2_lanes() -> Vec<Lane> {
    vec![Lane::constant(2.0, 4.0), Lane::constant(6.0, 4.0)]
}

/// `e2-curved`: E2's two lanes (centres 2 and 6 m left of the line, 4 m wide) on a 3000 m
/// line with bends down to 400 m radius.
pub fn e2_curved() -> Road {
    let pts = integrate_curve(e2_curved_curvature, LENGTH, 10.0);
    let line = ReferenceLine::through(&pts).expect("a valid built-in line");
    Road::new(line, e2_lanes()).expect("valid built-in lanes")
}

/// `e2-3lane`: three 4 m lanes along +x (centres y = 2, 6, 10).
pub fn e2_3lane() -> Road {
    Road::straight(LENGTH, &[(2.0, 4.0), (6.0, 4.0), (10.0, 4.0)])
}

/// `exit`: three 4 m lanes along +x; the rightmost is the exit lane, which leaves the road at
/// [`EXIT_LANE_END`]; the route demands it by [`EXIT_STATION`].
pub fn exit() -> (Road, RouteDemand) {
    let mut lanes = vec![
        Lane::constant(2.0, 4.0),
        Lane::constant(6.0, 4.0),
        Lane::constant(10.0, 4.0),
    ];
    lanes[0].end = EXIT_LANE_END;
    let road = Road::new(
        ReferenceLine::straight([0.0, 0.0], 0.0, LENGTH).expect("a positive length"),
        lanes,
    )
    .expect("valid built-in lanes");
    let route = RouteDemand {
        lane: 0,
        by_station: EXIT_STATION,
    };
    (road, route)
}
