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

use super::collision::{covering_of, ellipse_metric, normal_quantile, separation, MAX_CIRCLES};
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
    coverings.extend(
        req.obstacles
            .iter()
            .map(|o| covering_of(o.length, o.width, s.obstacle_circles)),
    );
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
        let x_lo = x0 + travel(vx0, prm.a_min, prm.vx_min, t) - max_off;
        let x_hi = x0 + travel(vx0, prm.a_max, prm.vx_max, t) + max_off;
        let steps = match s.collision_mode {
            CollisionMode::Instantaneous => k..=k,
            CollisionMode::Swept => 0..=n,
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
                in_reach[oi] = true;
                for &eo in &p.ego_offsets {
                    for &oo in offs {
                        p.rows.push(soft_row(
                            RowKind::Collision {
                                offset: eo,
                                ox: px + oo * th.cos(),
                                oy: py + oo * th.sin(),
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
