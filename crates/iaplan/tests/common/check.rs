//! An independent checker of plans: the requirements typed out from SPEC §2–3 and the
//! paper's Table 1, and the rectangle geometry, written without the library's code.
#![allow(dead_code)]

use iaplan::vehicle::{VehicleParams, DELTA, R, VX, VY};

// The requirements, typed out (SPEC §2–3, the paper's Table 1).
pub const SLIP_MAX: f64 = 0.052;
pub const A_MIN: f64 = -2.0;
pub const A_MAX: f64 = 2.0;
pub const GAMMA_MAX: f64 = std::f64::consts::FRAC_PI_2;
pub const DELTA_MAX: f64 = 0.5;
pub const VX_MIN: f64 = 5.0;
pub const JERK_STEP: f64 = 4.0 * 0.5;
pub const ROAD_Y_MIN: f64 = 0.0;
pub const ROAD_Y_MAX: f64 = 8.0;
pub const MARGIN: f64 = 0.2;
pub const EGO_LENGTH: f64 = 4.8;
pub const EGO_WIDTH: f64 = 1.875;
/// Ego rectangle centre relative to the CG along the heading: midway between the axles,
/// (l1 − l2)/2 = (1.18 − 1.77)/2.
pub const EGO_RECT_OFFSET: f64 = -0.295;
/// Collision rows hold with probability 0.95: κ = Φ⁻¹(0.95) standard deviations of back-off.
pub const PROBABILITY: f64 = 0.95;
pub const KAPPA: f64 = 1.644_853_626_951_472_2;

pub fn rollover_limit() -> f64 {
    // W·g/(2·h_g)·η
    1.875 * 9.81 / (2.0 * 0.72) * 0.5
}

/// Slip angles of the bicycle model: α_f = δ − (vy + l1·r)/vx, α_r = (l2·r − vy)/vx.
pub fn slip(p: &VehicleParams, x: &[f64]) -> (f64, f64) {
    let af = x[DELTA] - (x[VY] + p.l1 * x[R]) / x[VX];
    let ar = (p.l2 * x[R] - x[VY]) / x[VX];
    (af, ar)
}

/// Lateral acceleration a_y = (F_yf·cosδ + F_yr)/m with F_y = 2·Cα·α (two tyres per axle).
pub fn lateral_accel(p: &VehicleParams, x: &[f64]) -> f64 {
    let (af, ar) = slip(p, x);
    (2.0 * p.c_af * af * x[DELTA].cos() + 2.0 * p.c_ar * ar) / p.mass
}

/// An oriented rectangle: centre, heading, half length, half width.
#[derive(Debug, Clone, Copy)]
pub struct Rect {
    pub cx: f64,
    pub cy: f64,
    pub th: f64,
    pub hl: f64,
    pub hw: f64,
}

/// Separating-axis test: the largest gap along the four face normals (positive = separated
/// along that axis, so the rectangles are disjoint; negative = they overlap by that much).
pub fn rect_gap(a: &Rect, b: &Rect) -> f64 {
    let axes = |r: &Rect| {
        let (s, c) = r.th.sin_cos();
        [(c, s), (-s, c)]
    };
    let (aa, ba) = (axes(a), axes(b));
    let (dx, dy) = (b.cx - a.cx, b.cy - a.cy);
    let radius = |r: &Rect, ax: [(f64, f64); 2], n: (f64, f64)| {
        r.hl * (ax[0].0 * n.0 + ax[0].1 * n.1).abs() + r.hw * (ax[1].0 * n.0 + ax[1].1 * n.1).abs()
    };
    aa.iter()
        .chain(ba.iter())
        .map(|&n| (dx * n.0 + dy * n.1).abs() - radius(a, aa, n) - radius(b, ba, n))
        .fold(f64::NEG_INFINITY, f64::max)
}
