//! Werling et al. (ICRA 2010, "Optimal trajectory generation for dynamic street scenarios in
//! a Frenét frame"): sampled jerk-optimal polynomials in the Frenet frame, combined, ranked
//! by cost, and checked in order of increasing cost; the first valid one wins.
//!
//! ```text
//! lateral   d(t): quintic (d₀, ḋ₀, d̈₀) → (d₁, 0, 0) over T,  d₁ = lane centre + Δdᵢ
//!           C_d = k_j·J_t(d) + k_t·T + k_d·(d₁ − d_lane)²
//! velocity  s(t): quartic (s₀, ṡ₀, s̈₀) → (ṡ₁, 0) over T, s₁ free,  ṡ₁ = ṡ_des + Δṡᵢ
//! keeping   C_s = k_j·J_t(s) + k_t·T + k_ṡ·(ṡ₁ − ṡ_des)²
//! following s(t): quintic to (s_target + Δsᵢ, ṡ_lv(T), 0),
//!           s_target(T) = s_lv(T) − (D₀ + τ·ṡ_lv(T))          (constant time gap law)
//!           C_s = k_j·J_t(s) + k_t·T + k_s·(s₁ − s_target)²
//! combined  C = k_lat·C_d + k_lon·C_s, every lateral with every longitudinal candidate
//! ```
//!
//! `J_t` is the integral of the squared jerk over the polynomial's duration. The deviation
//! term `k_d·d₁²` of the paper measures the offset from its reference line, which there is
//! the lane's centre; ours is the road's, so the term measures the offset from the target
//! lane's centre. `s` is the CG's arc length, `s_lv` the leader's rear bumper, and the time
//! gap is kept to the ego's front bumper. After `T` a trajectory holds its end offset and
//! speed to the end of the plan's horizon. Velocity keeping and following candidates (the
//! latter when the target lane has a leader) form one pool, as in the paper's combination of
//! the active longitudinal modes.
//!
//! Validity (the paper: speed, acceleration and curvature limits, then collisions with the
//! predicted obstacles): at every check time after the start, `0 ≤ v ≤ v_max`,
//! `a_min ≤ a ≤ a_max` (tangential), `|κ| ≤ κ_max = tan(δ_max)/L`, the ego's rectangle
//! enlarged by a safety margin clear of every obstacle's predicted rectangle (linearly
//! interpolated between prediction steps), and the ego's rectangle inside the road.

use super::frenet::{to_cartesian, CartesianPoint, FrenetState, ReferenceLine};
use super::polynomial::Poly;
use crate::planner::{check_fields, invalid, Allowed, PlanError};

/// The sampling, weights and checks of the trajectory generator.
///
/// The paper publishes the structure of the costs and sampling but (as far as we could
/// check) no numbers for a highway at 30 m/s; the weights below are the values commonly used
/// with it (all kinematic weights 0.1, deviation weights 1, `k_lat = k_lon = 1`), the
/// sampling grids and the following law's `D₀`, `τ` are our choices. Each field says which.
#[derive(Debug, Clone, PartialEq)]
pub struct WerlingSettings {
    /// Jerk weight k_j. Default 0.1.
    pub k_j: f64,
    /// Duration weight k_t \[1/s\]. Default 0.1.
    pub k_t: f64,
    /// Lateral end-offset weight k_d \[1/m²\]. Default 1.
    pub k_d: f64,
    /// Velocity-keeping end-speed weight k_ṡ \[s²/m²\]. Default 1.
    pub k_s_dot: f64,
    /// Following end-position weight k_s \[1/m²\]. Default 1.
    pub k_s: f64,
    /// Weight of the lateral cost k_lat. Default 1.
    pub k_lat: f64,
    /// Weight of the longitudinal cost k_lon. Default 1.
    pub k_lon: f64,
    /// Shortest sampled duration T_min \[s\]. Default 2 (our choice).
    pub t_min: f64,
    /// Longest sampled duration T_max \[s\]. Default 8 (our choice; at most the horizon).
    pub t_max: f64,
    /// Step between sampled durations \[s\]. Default 1 (our choice).
    pub t_step: f64,
    /// Lateral end offsets Δd around the target lane's centre \[m\]. Default
    /// −0.5, −0.25, 0, 0.25, 0.5 (our choice).
    pub d_offsets: Vec<f64>,
    /// End-speed offsets Δṡ around the target speed \[m/s\]. Default −3 … 3 in steps of 1
    /// (our choice).
    pub v_offsets: Vec<f64>,
    /// End-position offsets Δs around the following target \[m\]. Default −5, −2.5, 0, 2.5,
    /// 5 (our choice).
    pub s_offsets: Vec<f64>,
    /// Standstill distance of the following law D₀ \[m\]. Default 2 (our choice: the
    /// traffic's IDM jam distance).
    pub d0: f64,
    /// Time gap of the following law τ \[s\]. Default 1.5 (our choice: the traffic's IDM time
    /// gap, and the IA planner's hard headway).
    pub tau: f64,
    /// Safety margin added to each end of the ego's rectangle for the collision check \[m\].
    /// Default 1 (our choice).
    pub margin_long: f64,
    /// Safety margin added to each side of the ego's rectangle \[m\]. Default 0.3 (our
    /// choice; a car centred in the next lane is 2.1 m away).
    pub margin_lat: f64,
    /// Check points per plan step (the plan's 0.5 s steps are split in this many). Default 2.
    pub check_substeps: usize,
}

impl Default for WerlingSettings {
    fn default() -> Self {
        Self {
            k_j: 0.1,
            k_t: 0.1,
            k_d: 1.0,
            k_s_dot: 1.0,
            k_s: 1.0,
            k_lat: 1.0,
            k_lon: 1.0,
            t_min: 2.0,
            t_max: 8.0,
            t_step: 1.0,
            d_offsets: vec![-0.5, -0.25, 0.0, 0.25, 0.5],
            v_offsets: vec![-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0],
            s_offsets: vec![-5.0, -2.5, 0.0, 2.5, 5.0],
            d0: 2.0,
            tau: 1.5,
            margin_long: 1.0,
            margin_lat: 0.3,
            check_substeps: 2,
        }
    }
}

impl WerlingSettings {
    /// The sampled durations `T_min, T_min + ΔT, …, ≤ T_max`.
    pub fn durations(&self) -> Vec<f64> {
        let mut out = Vec::new();
        let mut k = 0usize;
        loop {
            let t = self.t_min + k as f64 * self.t_step;
            if t > self.t_max + 1e-9 {
                break;
            }
            out.push(t);
            k += 1;
        }
        out
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self, horizon: f64) -> Result<(), PlanError> {
        let bad = |f: &str, v: f64, r: &str| Err(invalid(&format!("werling.{f}"), v, r));
        check_fields(
            "werling.",
            Allowed::NonNegative,
            &[
                ("k_j", self.k_j),
                ("k_t", self.k_t),
                ("k_d", self.k_d),
                ("k_s_dot", self.k_s_dot),
                ("k_s", self.k_s),
                ("k_lat", self.k_lat),
                ("k_lon", self.k_lon),
                ("d0", self.d0),
                ("tau", self.tau),
                ("margin_long", self.margin_long),
                ("margin_lat", self.margin_lat),
            ],
        )?;
        if !(self.t_min > 0.0 && self.t_step > 0.0 && self.t_max.is_finite()) {
            return bad("t_min", self.t_min, "t_min and t_step must be positive");
        }
        if !(self.t_max >= self.t_min && self.t_max <= horizon + 1e-9) {
            return bad(
                "t_max",
                self.t_max,
                "must lie between t_min and the plan's horizon",
            );
        }
        for (f, v) in [
            ("d_offsets", &self.d_offsets),
            ("v_offsets", &self.v_offsets),
            ("s_offsets", &self.s_offsets),
        ] {
            if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
                return bad(f, f64::NAN, "must be a non-empty list of finite values");
            }
        }
        if self.check_substeps == 0 {
            return bad("check_substeps", 0.0, "must be at least 1");
        }
        Ok(())
    }
}

/// The leader of the target lane as the following mode sees it: its rear bumper's arc length
/// and speed at the plan's steps `k·Δt`.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderTrack {
    /// Identifier of the obstacle.
    pub id: u64,
    /// Rear-bumper arc length at `k·Δt`, `k = 0..=n` \[m\].
    pub s_rear: Vec<f64>,
    /// Step of the samples \[s\].
    pub dt: f64,
}

impl LeaderTrack {
    /// Rear-bumper arc length and speed at `t` (linear between samples; the speed is that of
    /// the interval ending at `t`; constant speed beyond the last sample).
    pub fn at(&self, t: f64) -> (f64, f64) {
        let n = self.s_rear.len() - 1;
        if n == 0 {
            return (self.s_rear[0], 0.0);
        }
        let u = (t / self.dt).max(0.0);
        let k = ((u.ceil() as usize).max(1)).min(n);
        let v = (self.s_rear[k] - self.s_rear[k - 1]) / self.dt;
        let s = self.s_rear[k - 1] + v * (u - (k - 1) as f64) * self.dt;
        (s, v)
    }
}

/// Which longitudinal mode a candidate comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LonMode {
    /// Velocity keeping (quartic, free end position).
    VelocityKeeping,
    /// Following the leader at the time gap (quintic).
    Following,
}

/// One sampled lateral or longitudinal movement and its cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Movement {
    /// The polynomial.
    pub poly: Poly,
    /// Its partial cost (C_d or C_s).
    pub cost: f64,
    /// The longitudinal mode (velocity keeping for lateral movements).
    pub mode: LonMode,
}

/// The lateral set: quintics to every end offset and duration.
pub fn lateral_set(d_start: [f64; 3], d_lane: f64, w: &WerlingSettings) -> Vec<Movement> {
    let mut out = Vec::new();
    for &t in &w.durations() {
        for &dd in &w.d_offsets {
            let poly = Poly::quintic(d_start, [d_lane + dd, 0.0, 0.0], t);
            let cost = w.k_j * poly.jerk_integral() + w.k_t * t + w.k_d * dd * dd;
            out.push(Movement {
                poly,
                cost,
                mode: LonMode::VelocityKeeping,
            });
        }
    }
    out
}

/// The longitudinal set: velocity keeping towards `v_target`, and following `leader` (when
/// given) with the ego's CG `front` metres behind its front bumper. End speeds are limited to
/// `[0, v_max]`.
pub fn longitudinal_set(
    s_start: [f64; 3],
    v_target: f64,
    v_max: f64,
    leader: Option<&LeaderTrack>,
    front: f64,
    w: &WerlingSettings,
) -> Vec<Movement> {
    let mut out = Vec::new();
    let durations = w.durations();
    let mut speeds: Vec<f64> = w
        .v_offsets
        .iter()
        .map(|dv| (v_target + dv).clamp(0.0, v_max))
        .collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    for &t in &durations {
        for &v1 in &speeds {
            let poly = Poly::quartic(s_start, [v1, 0.0], t);
            let dv = v1 - v_target;
            let cost = w.k_j * poly.jerk_integral() + w.k_t * t + w.k_s_dot * dv * dv;
            out.push(Movement {
                poly,
                cost,
                mode: LonMode::VelocityKeeping,
            });
        }
    }
    if let Some(l) = leader {
        for &t in &durations {
            let (s_lv, v_lv) = l.at(t);
            let s_target = s_lv - (w.d0 + w.tau * v_lv) - front;
            for &ds in &w.s_offsets {
                let poly = Poly::quintic(s_start, [s_target + ds, v_lv, 0.0], t);
                let cost = w.k_j * poly.jerk_integral() + w.k_t * t + w.k_s * ds * ds;
                out.push(Movement {
                    poly,
                    cost,
                    mode: LonMode::Following,
                });
            }
        }
    }
    out
}

/// Index pairs `(lateral, longitudinal)` with their combined cost `k_lat·C_d + k_lon·C_s`,
/// cheapest first (ties broken by index, so the order is deterministic).
pub fn ranked_pairs(
    lat: &[Movement],
    lon: &[Movement],
    w: &WerlingSettings,
) -> Vec<(f64, u32, u32)> {
    let mut pairs = Vec::with_capacity(lat.len() * lon.len());
    for (i, a) in lat.iter().enumerate() {
        for (j, b) in lon.iter().enumerate() {
            pairs.push((w.k_lat * a.cost + w.k_lon * b.cost, i as u32, j as u32));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    pairs
}

/// A movement sampled at the check times: `(x, ẋ, ẍ)` per time.
pub fn sample(m: &Movement, times: &[f64]) -> Vec<[f64; 3]> {
    times.iter().map(|&t| m.poly.eval(t)).collect()
}

/// The world points of a lateral and a longitudinal sample sequence.
pub fn combine(
    line: &dyn ReferenceLine,
    d: &[[f64; 3]],
    s: &[[f64; 3]],
    out: &mut Vec<CartesianPoint>,
) {
    out.clear();
    out.extend(d.iter().zip(s).map(|(d, s)| {
        let f = FrenetState { s: *s, d: *d };
        to_cartesian(&line.point(s[0]), &f)
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_leader_track_interpolates_and_extrapolates() {
        let l = LeaderTrack {
            id: 1,
            s_rear: vec![50.0, 60.0, 70.0],
            dt: 0.5,
        };
        let (s, v) = l.at(0.75);
        assert!((s - 65.0).abs() < 1e-12 && (v - 20.0).abs() < 1e-12);
        let (s, _) = l.at(2.0);
        assert!((s - 90.0).abs() < 1e-12);
    }

    #[test]
    fn following_targets_the_time_gap() {
        let w = WerlingSettings::default();
        let l = LeaderTrack {
            id: 1,
            s_rear: (0..=20).map(|k| 60.0 + 10.0 * k as f64).collect(),
            dt: 0.5,
        };
        let lon = longitudinal_set([0.0, 20.0, 0.0], 30.0, 45.0, Some(&l), 2.0, &w);
        let f = lon
            .iter()
            .find(|m| {
                m.mode == LonMode::Following
                    && m.cost == w.k_j * m.poly.jerk_integral() + w.k_t * m.poly.duration
            })
            .expect("a zero-offset following candidate");
        let t = f.poly.duration;
        let [s1, v1, a1] = f.poly.end();
        let want = 60.0 + 20.0 * t - (w.d0 + w.tau * 20.0) - 2.0;
        assert!((s1 - want).abs() < 1e-9 && (v1 - 20.0).abs() < 1e-9 && a1.abs() < 1e-9);
    }
}
