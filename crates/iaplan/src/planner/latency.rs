//! Latency compensation: a plan that is applied `L` seconds after the state it was planned
//! from should start where the car will be then, not where it was measured.
//!
//! With [`super::PlannerSettings::latency_s`] set, a cycle at `t` plans from the measured
//! state moved on by what the previous plan (the one the car follows meanwhile) does over
//! `[t, t + L]`, at the time `t + L`, against the predictions seen from `t + L` (each
//! obstacle's poses resampled `L` later, the last interval extrapolated). Planning from the
//! stale state instead makes each new plan correct an error that the car has already partly
//! corrected under the old one: with plans applied 100–200 ms late the steering alternated
//! every cycle (±0.07 rad every 0.1 s on S1).

use crate::predict::ObstaclePrediction;
use crate::vehicle::{self, State, VehicleParams};

/// The state of a plan (`states` at `t0 + k·dt`) at time `t`, linearly interpolated, and up to
/// one step before its start extrapolated along its first interval (a plan made for its own
/// application time `t0` is still followed before then); `None` further outside.
pub(crate) fn plan_state_at(states: &[State], t0: f64, dt: f64, t: f64) -> Option<State> {
    let n = states.len().checked_sub(1)?;
    let s = (t - t0) / dt;
    if !(s >= -1.0 && s <= n as f64) || dt <= 0.0 || n == 0 {
        return None;
    }
    let i = (s.max(0.0).floor() as usize).min(n - 1);
    let j = (i + 1).min(n);
    let w = s - i as f64;
    let mut x = states[i];
    for (m, v) in x.iter_mut().enumerate() {
        *v += w * (states[j][m] - states[i][m]);
    }
    Some(x)
}

/// The measured state `ego` at `t` moved on to `t + latency` by the previous plan's own change
/// over that time (`previous`: its time and states on the grid `dt`), within the model's
/// speed and steering ranges; `None` when the previous plan does not cover `[t, t + latency]`.
pub(crate) fn predicted_ego(
    p: &VehicleParams,
    ego: &State,
    t: f64,
    latency: f64,
    previous: (f64, &[State]),
    dt: f64,
) -> Option<State> {
    let (tp, states) = previous;
    let a = plan_state_at(states, tp, dt, t)?;
    let b = plan_state_at(states, tp, dt, t + latency)?;
    let mut x = *ego;
    for m in 0..vehicle::NX {
        x[m] += b[m] - a[m];
    }
    x[vehicle::VX] = x[vehicle::VX].clamp(0.0, p.vx_max);
    x[vehicle::DELTA] = x[vehicle::DELTA].clamp(-p.delta_max, p.delta_max);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Moves every prediction `latency` seconds on (poses and covariances at `t + latency +
/// k·dt` instead of `t + k·dt`): poses interpolated, beyond the last one extrapolated along
/// the last interval; each covariance the one at or after the new time. In place, without
/// allocating.
pub(crate) fn shift_predictions(obstacles: &mut [ObstaclePrediction], latency: f64, dt: f64) {
    let shift = latency / dt;
    if shift.is_nan() || shift <= 0.0 || shift.is_infinite() {
        return;
    }
    for o in obstacles {
        let n = o.poses.len();
        if n < 2 {
            continue;
        }
        let last = o.poses[n - 1];
        let before = o.poses[n - 2];
        for k in 0..n {
            let src = k as f64 + shift;
            let i = src.floor() as usize;
            let pose = if i + 1 < n {
                let w = src - i as f64;
                let (a, b) = (o.poses[i], o.poses[i + 1]);
                [
                    a[0] + w * (b[0] - a[0]),
                    a[1] + w * (b[1] - a[1]),
                    a[2] + w * (b[2] - a[2]),
                ]
            } else {
                let e = src - (n - 1) as f64;
                [
                    last[0] + e * (last[0] - before[0]),
                    last[1] + e * (last[1] - before[1]),
                    last[2] + e * (last[2] - before[2]),
                ]
            };
            o.poses[k] = pose;
        }
        let m = o.cov.len();
        for k in 0..m {
            let j = ((k as f64 + shift).ceil() as usize).min(m - 1);
            o.cov[k] = o.cov[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moving(n: usize, dt: f64, v: f64) -> ObstaclePrediction {
        ObstaclePrediction {
            id: 1,
            length: 4.8,
            width: 1.9,
            poses: (0..=n).map(|k| [v * k as f64 * dt, 2.0, 0.0]).collect(),
            cov: (0..=n).map(|k| [k as f64, 0.0, 1.0]).collect(),
        }
    }

    #[test]
    fn shifted_predictions_are_the_same_motion_seen_later() {
        let (n, dt) = (20, 0.5);
        let mut o = [moving(n, dt, 20.0)];
        shift_predictions(&mut o, 0.15, dt);
        for (k, q) in o[0].poses.iter().enumerate() {
            let want = 20.0 * (k as f64 * dt + 0.15);
            assert!((q[0] - want).abs() < 1e-9, "step {k}: {} vs {want}", q[0]);
        }
        // Covariances: the one at or after the new time (never a smaller, earlier one).
        assert_eq!(o[0].cov[0][0], 1.0);
        assert_eq!(o[0].cov[n][0], n as f64);
    }

    #[test]
    fn the_ego_moves_on_by_the_previous_plans_change() {
        let p = VehicleParams::default();
        let dt = 0.5;
        let plan: Vec<State> = (0..=20)
            .map(|k| {
                let mut x = [0.0; vehicle::NX];
                x[vehicle::X] = 25.0 * k as f64 * dt;
                x[vehicle::VX] = 25.0;
                x[vehicle::Y] = 0.01 * k as f64;
                x
            })
            .collect();
        let mut ego = plan[2];
        ego[vehicle::Y] += 0.3;
        let x = predicted_ego(&p, &ego, 1.0, 0.2, (0.0, &plan), dt).unwrap();
        assert!((x[vehicle::X] - (ego[vehicle::X] + 5.0)).abs() < 1e-9);
        assert!((x[vehicle::Y] - (ego[vehicle::Y] + 0.004)).abs() < 1e-12);
        assert!(predicted_ego(&p, &ego, 9.9, 0.2, (0.0, &plan), dt).is_none());
        assert!(predicted_ego(&p, &ego, -0.6, 0.2, (0.0, &plan), dt).is_none());
        // Before the previous plan's own start (made for a later application): extrapolated.
        let early = predicted_ego(&p, &plan[0], -0.05, 0.15, (0.0, &plan), dt).unwrap();
        assert!((early[vehicle::X] - (plan[0][vehicle::X] + 25.0 * 0.15)).abs() < 1e-9);
    }
}
