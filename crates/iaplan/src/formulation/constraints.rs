//! General constraint rows (paper Eq. 1b–1d, 10–12, corrected), one list per stage.
//!
//! | row | value `g` | bounds | paper |
//! |---|---|---|---|
//! | front slip | `α_f = δ − (vy + l1·r)/vx` | `±α_f,max` | Eq. 11 |
//! | rear slip | `α_r = (l2·r − vy)/vx` | `±α_r,max` | Eq. 11 |
//! | rollover | `a_y = (F_yf·cosδ + F_yr)/m` | `±W·g/(2h_g)·η` | Eq. 10, both directions |
//! | road, per ego circle | `y + o·sinθ` | `[y_min + r_e, y_max − r_e]` | Sec. III |
//! | jerk | `a − a_prev` | `±jerk_max·Δt` | ours |
//! | collision, per circle pair | see [`super::collision`] | `≥ r_e + r_o + margin` | Eq. 12 |
//!
//! All rows are soft (exact L1 penalty). Stage 0 has only the jerk row: the others depend on
//! the fixed initial state alone.

use super::collision::{
    ellipse_metric, normal_quantile, obstacle_covering_of, separation, MAX_CIRCLES,
};
use super::{CollisionMode, IaProblem, PlanRequest, A_PREV, NU, NX};
use crate::vehicle::{self, ACCEL, THETA, X, Y};

/// What a row constrains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RowKind {
    /// Front slip angle.
    SlipFront,
    /// Rear slip angle.
    SlipRear,
    /// Lateral acceleration (rollover).
    Rollover,
    /// Lateral position of the ego circle at `offset` from the CG.
    Road {
        /// Offset along the heading \[m\].
        offset: f64,
    },
    /// Acceleration change from the previous step.
    Jerk,
    /// Separation of the ego circle at `offset` from an obstacle circle centred at `(ox, oy)`.
    Collision {
        /// Ego circle offset from the CG along the heading \[m\].
        offset: f64,
        /// Obstacle circle centre x \[m\].
        ox: f64,
        /// Obstacle circle centre y \[m\].
        oy: f64,
        /// Required separation `D = r_e + r_o + margin` \[m\].
        d: f64,
        /// Ellipse metric `M` (`[m_xx, m_xy, m_yy]`) with the chance-constraint back-off.
        metric: [f64; 3],
        /// Index of the obstacle in the request.
        obstacle: usize,
        /// Prediction step of the obstacle's pose (`= k` in instantaneous mode).
        step: usize,
    },
}

/// One row with its bounds and L1 weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowSpec {
    /// What it is.
    pub kind: RowKind,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// L1 weight per unit of violation.
    pub soft: f64,
}

/// Distance travelled in `t` from `v0` at constant `a` until the speed reaches `vlim`.
fn travel(v0: f64, a: f64, vlim: f64, t: f64) -> f64 {
    let t1 = if a == 0.0 {
        t
    } else {
        ((vlim - v0) / a).clamp(0.0, t)
    };
    v0 * t1 + 0.5 * a * t1 * t1 + (v0 + a * t1) * (t - t1)
}

/// Allowance \[m\] added to the ego's longitudinal reach for what [`travel`] leaves out: the
/// CG moves at `ẋ = vx·cosθ − vy·sinθ`, not `vx`, and `v̇x = a + r·vy − F_yf·sinδ/m`, not `a`.
const REACH_SLACK: f64 = 2.0;

/// Whether the collision row between the ego circle at `eo` and the obstacle circle centred
/// at `ocx` (separation `d`, longitudinal σ `sigma_x`) can bind anywhere in the ego's reach
/// at step k, `[x_lo, x_hi]` for the CG (instantaneous mode's screening by reach).
///
/// Why a row this returns `false` for is never violated by a trajectory within the reach:
/// the row is violated only when `Δ = c_e − c_o` lies inside the ellipse with semi-axes
/// `aᵢ = D + κσᵢ` ([`super::collision`]). The ellipse's extent along x is
/// `|(a₁·cos φ, a₂·sin φ)|` for its rotation `φ`, and since
/// `(a₁ cos φ, a₂ sin φ) = D·(cos φ, sin φ) + κ·(σ₁ cos φ, σ₂ sin φ)` the triangle
/// inequality bounds it by `D + κ·√(σ₁² cos² φ + σ₂² sin² φ) = D + κ·σ_x`. The ego circle's
/// centre `x + eo·cosθ` lies within `|eo|` of the CG whatever the heading, and the CG within
/// `[x_lo, x_hi]` widened by [`REACH_SLACK`]: `x_lo`/`x_hi` integrate the speed braking at
/// `a_min` down to `vx_min` / accelerating at `a_max` up to `vx_max`, the input box (hard) and
/// the speed box. So if the obstacle circle is farther than `D + κσ_x` from that interval
/// along x, `|Δx|` exceeds the ellipse's x-extent for every reachable state and `g > D`: the
/// row is inactive over the whole reach, the feasible set and the optimum do not depend on it.
/// (The assumption is the slack: the tests sample trajectories of the model within the input
/// and speed boxes and check every dropped row holds on them.) Lateral screening was measured
/// and left out: in `iaplan bench` at 20 cars every obstacle circle with a row was within 4 m
/// of the ego laterally, and no such row lies beyond the ego's lateral reach at any step.
#[inline]
fn row_in_reach(x_lo: f64, x_hi: f64, eo: f64, ocx: f64, d: f64, kappa: f64, sigma_x: f64) -> bool {
    let bind = d + kappa * sigma_x + eo.abs() + REACH_SLACK;
    ocx + bind >= x_lo && ocx - bind <= x_hi
}

/// An obstacle's circle covering as [`covering_of`] returns it.
type Covering = ([f64; MAX_CIRCLES], usize, f64);

thread_local! {
    /// [`build_rows`]' per-obstacle coverings and reach flags, kept between calls.
    static SCRATCH: std::cell::Cell<(Vec<Covering>, Vec<bool>)> =
        const { std::cell::Cell::new((Vec::new(), Vec::new())) };
}

pub(super) fn build_rows(p: &mut IaProblem, req: &PlanRequest<'_>) {
    let s = p.settings.clone();
    let prm = p.params;
    let n = s.n;
    let sw = s.soft;
    let kappa = normal_quantile(s.probability).max(0.0);
    let ay_max = prm.rollover_limit();
    let r_e = p.ego_radius;
    let max_off = p.ego_offsets.iter().fold(0.0f64, |m, o| m.max(o.abs()));
    let (x0, vx0) = (req.x0[vehicle::X], req.x0[vehicle::VX]);
    // Per-obstacle scratch kept per thread: building the rows allocates nothing in steady
    // state.
    let (mut coverings, mut in_reach) = SCRATCH.take();
    coverings.clear();
    coverings.extend(req.obstacles.iter().map(|o| {
        obstacle_covering_of(
            o.length,
            o.width,
            s.obstacle_circles,
            s.obstacle_circle_radius_max,
        )
    }));
    in_reach.clear();
    in_reach.resize(req.obstacles.len(), false);
    p.rows.clear();
    p.row_off.clear();
    p.row_off.reserve(n + 2);
    let soft_row = |kind, lo, hi, soft| RowSpec { kind, lo, hi, soft };
    for k in 0..=n {
        p.row_off.push(p.rows.len());
        if k < n {
            let j = s.jerk_max * s.dt;
            p.rows.push(soft_row(RowKind::Jerk, -j, j, sw.jerk));
        }
        if k == 0 {
            continue;
        }
        p.rows.push(soft_row(
            RowKind::SlipFront,
            -prm.alpha_f_max,
            prm.alpha_f_max,
            sw.slip,
        ));
        p.rows.push(soft_row(
            RowKind::SlipRear,
            -prm.alpha_r_max,
            prm.alpha_r_max,
            sw.slip,
        ));
        p.rows
            .push(soft_row(RowKind::Rollover, -ay_max, ay_max, sw.rollover));
        for &o in &p.ego_offsets {
            p.rows.push(soft_row(
                RowKind::Road { offset: o },
                p.road.y_min + r_e,
                p.road.y_max - r_e,
                sw.road,
            ));
        }
        // Where the ego's circles can be at t_k.
        let t = k as f64 * s.dt;
        let cg_lo = x0 + travel(vx0, prm.a_min, prm.vx_min, t);
        let cg_hi = x0 + travel(vx0, prm.a_max, prm.vx_max, t);
        let x_lo = cg_lo - max_off;
        let x_hi = cg_hi + max_off;
        let (steps, per_row) = match s.collision_mode {
            CollisionMode::Instantaneous => (k..=k, s.filter_unreachable),
            // The swept ablation keeps its rows as they were: every step of an obstacle in
            // reach, screened per obstacle only.
            CollisionMode::Swept => (0..=n, false),
        };
        for (oi, o) in req.obstacles.iter().enumerate() {
            let (ref offs, count, r_o) = coverings[oi];
            let offs = &offs[..count];
            let d = r_e + r_o + s.margin;
            for m in steps.clone() {
                let [px, py, th] = o.poses[m];
                let cov = o.cov[m];
                if s.filter_unreachable {
                    let reach = d + kappa * cov[0].sqrt() + 0.5 * o.length + 2.0;
                    if px + reach < x_lo || px - reach > x_hi {
                        continue;
                    }
                }
                let (sin_o, cos_o) = th.sin_cos();
                let sigma_x = cov[0].sqrt();
                for &eo in &p.ego_offsets {
                    for &oo in offs {
                        if per_row
                            && !row_in_reach(cg_lo, cg_hi, eo, px + oo * cos_o, d, kappa, sigma_x)
                        {
                            continue;
                        }
                        in_reach[oi] = true;
                        p.rows.push(soft_row(
                            RowKind::Collision {
                                offset: eo,
                                ox: px + oo * cos_o,
                                oy: py + oo * sin_o,
                                d,
                                metric: ellipse_metric(d, kappa, cov),
                                obstacle: oi,
                                step: m,
                            },
                            d,
                            f64::INFINITY,
                            sw.collision,
                        ));
                        p.stats.collision_rows += 1;
                    }
                }
            }
        }
    }
    p.row_off.push(p.rows.len());
    p.stats.obstacles = req.obstacles.len();
    p.stats.obstacles_in_reach = in_reach.iter().filter(|&&b| b).count();
    p.stats.rows = p.rows.len();
    SCRATCH.set((coverings, in_reach));
}

/// Evaluates the rows of stage `k` and, when asked, their Jacobian (`ng × (NX+NU)`).
pub(super) fn evaluate(
    p: &IaProblem,
    k: usize,
    x: &[f64],
    u: &[f64],
    g: &mut [f64],
    mut jac: Option<&mut [f64]>,
) {
    let nz = NX + NU;
    let mut xv = [0.0; vehicle::NX];
    xv.copy_from_slice(&x[..vehicle::NX]);
    let (sin_t, cos_t) = x[THETA].sin_cos();
    if let Some(j) = jac.as_deref_mut() {
        j.fill(0.0);
    }
    let mut slip: Option<([f64; 2], [[f64; vehicle::NX]; 2])> = None;
    for (i, row) in p.rows(k).iter().enumerate() {
        let jrow = jac.as_deref_mut().map(|j| &mut j[i * nz..(i + 1) * nz]);
        match row.kind {
            RowKind::SlipFront | RowKind::SlipRear => {
                let (a, da) =
                    *slip.get_or_insert_with(|| vehicle::slip_angles_jacobian(&p.params, &xv));
                let w = usize::from(row.kind == RowKind::SlipRear);
                g[i] = a[w];
                if let Some(jr) = jrow {
                    jr[..vehicle::NX].copy_from_slice(&da[w]);
                }
            }
            RowKind::Rollover => {
                let (ay, day) = vehicle::lateral_accel_gradient(&p.params, &xv);
                g[i] = ay;
                if let Some(jr) = jrow {
                    jr[..vehicle::NX].copy_from_slice(&day);
                }
            }
            RowKind::Road { offset } => {
                g[i] = x[Y] + offset * sin_t;
                if let Some(jr) = jrow {
                    jr[Y] = 1.0;
                    jr[THETA] = offset * cos_t;
                }
            }
            RowKind::Jerk => {
                g[i] = u[ACCEL] - x[A_PREV];
                if let Some(jr) = jrow {
                    jr[NX + ACCEL] = 1.0;
                    jr[A_PREV] = -1.0;
                }
            }
            RowKind::Collision {
                offset,
                ox,
                oy,
                d,
                metric,
                ..
            } => {
                let dx = x[X] + offset * cos_t - ox;
                let dy = x[Y] + offset * sin_t - oy;
                let (v, gr) = separation(dx, dy, d, metric);
                g[i] = v;
                if let Some(jr) = jrow {
                    jr[X] = gr[0];
                    jr[Y] = gr[1];
                    jr[THETA] = gr[0] * (-offset * sin_t) + gr[1] * (offset * cos_t);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formulation::collision::covering_of;
    use crate::formulation::FormulationSettings;
    use crate::predict::ObstaclePrediction;
    use crate::scene::RoadEdges;
    use crate::vehicle::{Discretisation, VehicleParams, DELTA, VX};

    /// Deterministic uniform numbers in [0, 1) (a 64-bit LCG, high bits).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn a_row_screened_out_by_reach_holds_on_every_sampled_trajectory_in_reach() {
        let prm = VehicleParams::default();
        let s = FormulationSettings::default();
        let n = s.n;
        let v0 = 25.0;
        let x0 = [0.0, 0.0, 0.0, 0.0, v0, 0.0, 0.0];
        // Obstacles at many offsets and speeds in three lanes, with growing uncertainty, so
        // that rows sit on both edges of the ego's reach at every step.
        let mut obstacles = Vec::new();
        for (i, off) in (-12..=12).map(|j| 9.0 * j as f64).enumerate() {
            let vo = 15.0 + (i % 5) as f64 * 5.0;
            let y = [-3.5, 0.0, 3.5][i % 3];
            obstacles.push(ObstaclePrediction {
                id: i as u64,
                length: 4.8,
                width: 1.9,
                poses: (0..=n)
                    .map(|k| {
                        [
                            off + vo * k as f64 * s.dt,
                            y,
                            0.02 * (i as f64 - 12.0) / 12.0,
                        ]
                    })
                    .collect(),
                cov: (0..=n)
                    .map(|k| {
                        let t = k as f64 * s.dt;
                        [0.05 * t * t, 0.01 * t, 0.02 * t]
                    })
                    .collect(),
            });
        }
        let v_pre = vec![v0; n + 1];
        let req = PlanRequest {
            x0,
            a_prev: 0.0,
            v_pre: &v_pre,
            y_target: 0.0,
            road: RoadEdges {
                y_min: -5.25,
                y_max: 5.25,
            },
            obstacles: &obstacles,
        };
        let p = IaProblem::new(&prm, &s, &req).unwrap();
        let kappa = normal_quantile(s.probability);
        let (offs, count, r_o) = covering_of(4.8, 1.9, s.obstacle_circles);
        let d = p.ego_radius + r_o + s.margin;
        // Every (obstacle, ego circle, obstacle circle) pair without a row, per step.
        let mut dropped = vec![Vec::new(); n + 1];
        for (k, list) in dropped.iter_mut().enumerate().skip(1) {
            for (oi, o) in obstacles.iter().enumerate() {
                let [px, py, th] = o.poses[k];
                for &eo in &p.ego_offsets {
                    for &oo in &offs[..count] {
                        let (ox, oy) = (px + oo * th.cos(), py + oo * th.sin());
                        let kept = p.rows(k).iter().any(|r| {
                            matches!(r.kind, RowKind::Collision { obstacle, offset, ox: rx, .. }
                                if obstacle == oi && offset == eo && rx == ox)
                        });
                        if !kept {
                            list.push((eo, ox, oy, ellipse_metric(d, kappa, o.cov[k])));
                        }
                    }
                }
            }
        }
        let total: usize = dropped.iter().map(Vec::len).sum();
        assert!(total > 100, "the scene must screen rows out: {total}");
        // Sampled trajectories within the input boxes: bang-bang and random accelerations,
        // gentle random steering (δ within its box), slip and rollover within their limits.
        let mut rng = 7u64;
        let mut closest = f64::INFINITY;
        let mut sampled = 0;
        for traj in 0..400 {
            let mut x = x0;
            let mut states = vec![x];
            let mut feasible = true;
            for _ in 0..n {
                let a = match traj % 4 {
                    0 => prm.a_max,
                    1 => prm.a_min,
                    _ => prm.a_min + (prm.a_max - prm.a_min) * lcg(&mut rng),
                };
                let gamma = (lcg(&mut rng) - 0.5) * 0.04 - 0.5 * x[DELTA];
                let disc = Discretisation::for_speed(&prm, (x[VX] - 2.0).max(prm.vx_min), s.dt);
                x = vehicle::step(&prm, &disc, &x, &[gamma, a]);
                x[DELTA] = x[DELTA].clamp(-prm.delta_max, prm.delta_max);
                let [af, ar] = vehicle::slip_angles(&prm, &x);
                feasible &= x[VX] >= prm.vx_min
                    && x[VX] <= prm.vx_max
                    && af.abs() <= prm.alpha_f_max
                    && ar.abs() <= prm.alpha_r_max
                    && vehicle::lateral_accel(&prm, &x).abs() <= prm.rollover_limit();
                states.push(x);
            }
            if !feasible {
                continue;
            }
            sampled += 1;
            for (k, list) in dropped.iter().enumerate().skip(1) {
                let xs = &states[k];
                let (st, ct) = xs[THETA].sin_cos();
                for &(eo, ox, oy, m) in list {
                    let (g, _) = separation(xs[X] + eo * ct - ox, xs[Y] + eo * st - oy, d, m);
                    assert!(
                        g > d,
                        "trajectory {traj}, step {k}: a dropped row is violated (g = {g}, D = {d})"
                    );
                    closest = closest.min(g - d);
                }
            }
        }
        assert!(sampled > 200, "too few feasible samples: {sampled}");
        // Some dropped rows lie close to the reach: the screen is not trivially loose.
        assert!(
            closest < 5.0,
            "closest dropped row {closest} m from binding"
        );
    }
}
