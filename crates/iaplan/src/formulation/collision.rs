//! Collision geometry: circle coverings, the chance-constraint back-off, reach filtering.
//!
//! Every vehicle is covered by `m` equal circles on its long axis. For a rectangle `L × W`
//! the circles sit at `(j + ½)·L/m − L/2` from its centre with radius `√((L/2m)² + (W/2)²)`,
//! the smallest radius for which the circles cover the whole rectangle (each circle covers
//! an `L/m × W` slice corner to corner). This replaces the paper's two circles of R = 1.3 m at
//! the axles, which leave the middle of the car uncovered (SPEC §3); collisions in our
//! simulator are judged with rectangles, so the covering must contain them.
//!
//! The collision row between an ego circle `c_e` and an obstacle circle `c_o` (paper Eq. 12,
//! corrected to a distance, plus uncertainty) keeps `Δ = c_e − c_o` outside an ellipse around
//! the obstacle circle: along each principal axis of the obstacle's position covariance `Σ`
//! (standard deviations `σ₁`, `σ₂`) its semi-axis is `aᵢ = D + κ·σᵢ`, with
//! `D = r_e + r_o + margin` and `κ = Φ⁻¹(p)`:
//!
//! ```text
//! g = D·√(Δᵀ M Δ) ≥ D,        M = R·diag(1/a₁², 1/a₂²)·Rᵀ   (Σ = R·diag(σ₁², σ₂²)·Rᵀ)
//! ```
//!
//! Without uncertainty `g = |Δ|`, the plain distance, so the rectangle covering is always kept;
//! the κσ part is the chance-constraint back-off (the ellipse approximates the Minkowski sum
//! of the disk `D` and the κσ confidence ellipse, exactly along the axes). Backing off along
//! the centre-to-centre direction instead (`|Δ| − κ·√(nᵀΣn)`) was tried first and rejected:
//! with the large longitudinal σ of a prediction several seconds out it forbids driving
//! beside a car in the adjacent lane, whose lateral σ is small. `g` is in metres near the
//! boundary, so the L1 weight reads "cost per metre of intrusion".

/// Offsets (from the rectangle centre, along the heading) and common radius of an
/// `m`-circle covering of an `length × width` rectangle.
pub fn circle_covering(length: f64, width: f64, m: usize) -> (Vec<f64>, f64) {
    let (offsets, count, radius) = covering_of(length, width, m);
    (offsets[..count].to_vec(), radius)
}

/// The most circles [`covering_of`] places (the formulation allows 1 to 8).
pub(crate) const MAX_CIRCLES: usize = 8;

/// [`circle_covering`] without allocating: the offsets in the first `count` entries, the
/// count (`m` within `1..=MAX_CIRCLES`) and the radius.
pub(crate) fn covering_of(length: f64, width: f64, m: usize) -> ([f64; MAX_CIRCLES], usize, f64) {
    let m = m.clamp(1, MAX_CIRCLES);
    let seg = length / m as f64;
    let mut offsets = [0.0; MAX_CIRCLES];
    for (j, o) in offsets[..m].iter_mut().enumerate() {
        *o = (j as f64 + 0.5) * seg - 0.5 * length;
    }
    let radius = ((0.5 * seg).powi(2) + (0.5 * width).powi(2)).sqrt();
    (offsets, m, radius)
}

/// The covering of an obstacle: the fewest circles, at least `m` (and at most
/// [`MAX_CIRCLES`]), whose common radius is at most `r_max` (as [`covering_of`] returns it).
/// A long obstacle (a truck, a bus) then gets more circles, so that its covering does not reach
/// across the lane beside it; where even [`MAX_CIRCLES`] circles are wider than `r_max` (an
/// obstacle wider than `2·r_max`), it gets [`MAX_CIRCLES`].
pub(crate) fn obstacle_covering_of(
    length: f64,
    width: f64,
    m: usize,
    r_max: f64,
) -> ([f64; MAX_CIRCLES], usize, f64) {
    let mut c = covering_of(length, width, m);
    while c.2 > r_max && c.1 < MAX_CIRCLES {
        c = covering_of(length, width, c.1 + 1);
    }
    c
}

/// [`obstacle_covering_of`] as offsets and radius (what the formulation uses for an obstacle of
/// `length × width` with [`super::FormulationSettings::obstacle_circles`] `m` and
/// [`super::FormulationSettings::obstacle_circle_radius_max`] `r_max`).
pub fn obstacle_circle_covering(length: f64, width: f64, m: usize, r_max: f64) -> (Vec<f64>, f64) {
    let (offsets, count, radius) = obstacle_covering_of(length, width, m, r_max);
    (offsets[..count].to_vec(), radius)
}

/// `Φ⁻¹(p)`, the standard normal quantile, for `p ∈ (0, 1)` (P. J. Acklam's rational
/// approximation, relative error below 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let plow = 0.02425;
    if p < plow {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - plow {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// The matrix `M` of the collision ellipse (`[m_xx, m_xy, m_yy]`) for separation `d`,
/// back-off `kappa` and covariance `[σxx, σxy, σyy]`.
pub fn ellipse_metric(d: f64, kappa: f64, cov: [f64; 3]) -> [f64; 3] {
    let (sxx, sxy, syy) = (cov[0], cov[1], cov[2]);
    // eigen-decomposition of the symmetric 2×2 covariance
    let tr = 0.5 * (sxx + syy);
    let disc = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (l1, l2) = ((tr + disc).max(0.0), (tr - disc).max(0.0));
    let ang = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (s, c) = ang.sin_cos();
    let a1 = d + kappa * l1.sqrt();
    let a2 = d + kappa * l2.sqrt();
    let (i1, i2) = (1.0 / (a1 * a1), 1.0 / (a2 * a2));
    [
        c * c * i1 + s * s * i2,
        c * s * (i1 - i2),
        s * s * i1 + c * c * i2,
    ]
}

/// Value and gradient (w.r.t. `Δ`) of `d·√(ΔᵀMΔ)`.
#[inline]
pub fn separation(dx: f64, dy: f64, d: f64, m: [f64; 3]) -> (f64, [f64; 2]) {
    let mdx = m[0] * dx + m[1] * dy;
    let mdy = m[1] * dx + m[2] * dy;
    let q = (dx * mdx + dy * mdy).max(1e-12);
    let sq = q.sqrt();
    (d * sq, [d * mdx / sq, d * mdy / sq])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covering_contains_the_rectangle() {
        for m in 1..5 {
            let (off, r) = circle_covering(4.8, 1.9, m);
            // every point of a fine grid over the rectangle lies in some circle
            for i in 0..=48 {
                for j in 0..=19 {
                    let (px, py) = (-2.4 + 0.1 * i as f64, -0.95 + 0.1 * j as f64);
                    let inside = off
                        .iter()
                        .any(|o| ((px - o).powi(2) + py * py).sqrt() <= r + 1e-9);
                    assert!(inside, "m = {m}: ({px}, {py}) not covered");
                }
            }
        }
        let (off, r) = circle_covering(4.8, 1.875, 2);
        assert!(
            (off[0] + 1.2).abs() < 1e-12 && (off[1] - 1.2).abs() < 1e-12,
            "{off:?}"
        );
        assert!((r - (1.2f64.powi(2) + 0.9375f64.powi(2)).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn long_obstacles_get_circles_until_the_radius_fits() {
        let r_max = crate::formulation::FormulationSettings::default().obstacle_circle_radius_max;
        // a car keeps the two circles (radius 1.53 m) ...
        let (off, r) = obstacle_circle_covering(4.8, 1.9, 2, r_max);
        assert_eq!((off.len(), r), (2, circle_covering(4.8, 1.9, 2).1));
        // ... a 12 m × 2.5 m truck needs five: four leave a radius of 1.95 m
        let (off, r) = obstacle_circle_covering(12.0, 2.5, 2, r_max);
        assert_eq!(off.len(), 5, "{off:?}");
        assert!(r <= r_max && circle_covering(12.0, 2.5, 4).1 > r_max, "{r}");
        // the covering still contains the rectangle
        for i in 0..=120 {
            for j in 0..=25 {
                let (px, py) = (-6.0 + 0.1 * i as f64, -1.25 + 0.1 * j as f64);
                assert!(
                    off.iter()
                        .any(|o| ((px - o).powi(2) + py * py).sqrt() <= r + 1e-9),
                    "({px}, {py}) not covered"
                );
            }
        }
        // never fewer than asked, never more than MAX_CIRCLES
        assert_eq!(obstacle_circle_covering(4.8, 1.9, 3, r_max).0.len(), 3);
        assert_eq!(
            obstacle_circle_covering(4.8, 5.0, 1, r_max).0.len(),
            MAX_CIRCLES
        );
        // an infinite bound is the plain covering
        assert_eq!(
            obstacle_circle_covering(12.0, 2.5, 2, f64::INFINITY)
                .0
                .len(),
            2
        );
        // a bound that is not positive is an error naming the field
        for bad in [0.0, -1.0, f64::NAN] {
            let s = crate::formulation::FormulationSettings {
                obstacle_circle_radius_max: bad,
                ..Default::default()
            };
            let e = s.validate().expect_err("invalid bound").to_string();
            assert!(e.contains("obstacle_circle_radius_max"), "{e}");
        }
    }

    #[test]
    fn normal_quantile_known_values() {
        for (p, z) in [
            (0.5, 0.0),
            (0.95, 1.6448536269514722),
            (0.99, 2.3263478740408408),
            (0.025, -1.959963984540054),
        ] {
            assert!(
                (normal_quantile(p) - z).abs() < 1e-8,
                "{p}: {} vs {z}",
                normal_quantile(p)
            );
        }
    }

    #[test]
    fn separation_gradient_matches_finite_differences() {
        let m = ellipse_metric(3.0, 1.7, [0.8, 0.3, 0.2]);
        let f = |x: f64, y: f64| separation(x, y, 3.0, m).0;
        for &(dx, dy) in &[(3.0, 1.0), (-2.0, 4.0), (0.5, -0.2)] {
            let (_, g) = separation(dx, dy, 3.0, m);
            let h = 1e-6;
            let fx = (f(dx + h, dy) - f(dx - h, dy)) / (2.0 * h);
            let fy = (f(dx, dy + h) - f(dx, dy - h)) / (2.0 * h);
            assert!(
                (g[0] - fx).abs() < 1e-6 && (g[1] - fy).abs() < 1e-6,
                "{g:?} vs {fx}, {fy}"
            );
        }
    }

    #[test]
    fn ellipse_has_the_backed_off_semi_axes() {
        // Σ with σ = 2 along 30° and σ = 0.5 across: the boundary g = d lies at d + κσ on each axis.
        let (th, s1, s2, d, k) = (0.5f64, 2.0, 0.5, 3.0, 1.645);
        let (s, c) = th.sin_cos();
        let cov = [
            c * c * s1 * s1 + s * s * s2 * s2,
            c * s * (s1 * s1 - s2 * s2),
            s * s * s1 * s1 + c * c * s2 * s2,
        ];
        let m = ellipse_metric(d, k, cov);
        let a1 = d + k * s1;
        let a2 = d + k * s2;
        assert!((separation(a1 * c, a1 * s, d, m).0 - d).abs() < 1e-9);
        assert!((separation(-a2 * s, a2 * c, d, m).0 - d).abs() < 1e-9);
        // Without uncertainty it is the plain distance.
        let m0 = ellipse_metric(d, k, [0.0; 3]);
        assert!((separation(3.0, 4.0, d, m0).0 - 5.0).abs() < 1e-12);
    }

    #[test]
    fn beside_a_car_in_the_next_lane_stays_feasible_with_large_longitudinal_uncertainty() {
        // 4 m lateral, 2.4 m longitudinal offset, σ_long = 3 m, σ_lat = 0.25 m, κ = 1.645.
        let d = 3.25;
        let m = ellipse_metric(d, 1.645, [9.0, 0.0, 0.0625]);
        assert!(separation(2.4, 4.0, d, m).0 >= d);
    }
}
