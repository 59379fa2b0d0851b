//! The GP predictor coasts a confirmed track through missed detections
//! (`GpParams::coast_time`, `coast_min_points`): a car seen for a while and then missing is
//! still predicted where it is going, for up to the coast time; a car seen once (a ghost) is
//! not; the observed cars come first in their order, the coasted ones after, by id.

mod common;

use common::observed_car as car;
use iaplan::predict::{GpParams, ObstaclePrediction, Predictor};

const N: usize = 20;
const DT: f64 = 0.5;
const H: f64 = 0.1;

/// Cars 7 (y = 2, 25 m/s from x = 50) and 3 (y = 6, 20 m/s from x = 0) observed every 0.1 s
/// for 2 s; then, for `missing` cycles, only car 3 (car 7 dropped), plus a car 9 seen once
/// at the first of those cycles. Returns the predictor and the time of the last call.
fn dropped(p: GpParams, missing: usize) -> (Predictor, f64) {
    let mut pr = Predictor::new(p).unwrap();
    let mut t = 0.0;
    for i in 0..=20 {
        t = i as f64 * H;
        pr.observe(
            t,
            &[
                car(7, 50.0 + 25.0 * t, 2.0, 25.0),
                car(3, 20.0 * t, 6.0, 20.0),
            ],
        );
    }
    for j in 1..=missing {
        t = (20 + j) as f64 * H;
        let mut seen = vec![car(3, 20.0 * t, 6.0, 20.0)];
        if j == 1 {
            seen.push(car(9, 20.0 * t + 30.0, 6.0, 20.0));
        }
        pr.observe(t, &seen);
    }
    (pr, t)
}

fn ids(preds: &[ObstaclePrediction]) -> Vec<u64> {
    preds.iter().map(|p| p.id).collect()
}

#[test]
fn a_dropped_car_is_predicted_on_where_it_goes() {
    let (pr, t) = dropped(GpParams::default(), 5);
    let preds = pr.predict(N, DT);
    assert_eq!(
        ids(&preds),
        vec![3, 7],
        "observed first, then the coasted track"
    );
    let seven = &preds[1];
    for k in [0, 4, N] {
        let x = 50.0 + 25.0 * (t + k as f64 * DT);
        assert!(
            (seven.poses[k][0] - x).abs() < 0.5,
            "k = {k}: {} against {x}",
            seven.poses[k][0]
        );
        assert!((seven.poses[k][1] - 2.0).abs() < 0.1);
    }
    // Its uncertainty at k = 0 has grown over the half second without a sample.
    let seen = dropped(GpParams::default(), 0).0.predict(N, DT);
    assert!(seven.cov[0][0] > seen[0].cov[0][0], "{:?}", seven.cov[0]);
}

#[test]
fn coasting_ends_after_the_coast_time_and_can_be_turned_off() {
    // 11 cycles missing: 1.1 s since the last sample, beyond the 1 s coast (and forget) time.
    let (pr, _) = dropped(GpParams::default(), 11);
    assert_eq!(ids(&pr.predict(N, DT)), vec![3]);
    let shorter = GpParams {
        coast_time: 0.35,
        ..GpParams::default()
    };
    assert_eq!(ids(&dropped(shorter, 3).0.predict(N, DT)), vec![3, 7]);
    assert_eq!(ids(&dropped(shorter, 4).0.predict(N, DT)), vec![3]);
    let off = GpParams {
        coast_time: 0.0,
        ..GpParams::default()
    };
    assert_eq!(ids(&dropped(off, 1).0.predict(N, DT)), vec![3, 9]);
    assert_eq!(ids(&dropped(off, 2).0.predict(N, DT)), vec![3]);
}

#[test]
fn a_car_seen_once_is_not_coasted() {
    // Car 9 was seen at the first missing cycle only: listed then, gone the cycle after.
    let (pr, _) = dropped(GpParams::default(), 1);
    assert_eq!(ids(&pr.predict(N, DT)), vec![3, 9, 7]);
    let (pr, _) = dropped(GpParams::default(), 2);
    assert_eq!(ids(&pr.predict(N, DT)), vec![3, 7]);
}

#[test]
fn the_coast_time_is_validated() {
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let p = GpParams {
            coast_time: bad,
            ..GpParams::default()
        };
        let e = Predictor::new(p).unwrap_err().to_string();
        assert!(e.contains("coast_time"), "{bad}: {e}");
    }
}
