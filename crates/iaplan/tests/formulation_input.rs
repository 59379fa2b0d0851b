//! Bad input to the formulation is an error that names the field and the value.

use iaplan::formulation::{FormulationError, FormulationSettings, IaProblem, PlanRequest};
use iaplan::predict::ObstaclePrediction;
use iaplan::scene::RoadEdges;
use iaplan::vehicle::{self, VehicleParams};

fn ego(vx: f64) -> vehicle::State {
    let mut x = [0.0; vehicle::NX];
    x[vehicle::Y] = 2.0;
    x[vehicle::VX] = vx;
    x
}

fn obstacle(n: usize) -> ObstaclePrediction {
    ObstaclePrediction {
        id: 7,
        length: 4.8,
        width: 1.9,
        poses: (0..=n)
            .map(|k| [40.0 + 20.0 * k as f64 * 0.5, 2.0, 0.0])
            .collect(),
        cov: vec![[0.1, 0.0, 0.01]; n + 1],
    }
}

fn build(
    x0: vehicle::State,
    v_pre: &[f64],
    obs: &[ObstaclePrediction],
) -> Result<IaProblem, FormulationError> {
    let req = PlanRequest {
        x0,
        a_prev: 0.0,
        v_pre,
        y_target: 2.0,
        road: RoadEdges {
            y_min: 0.0,
            y_max: 8.0,
        },
        obstacles: obs,
    };
    IaProblem::new(
        &VehicleParams::default(),
        &FormulationSettings::default(),
        &req,
    )
}

fn message(r: Result<IaProblem, FormulationError>) -> String {
    r.expect_err("bad input must be rejected").to_string()
}

#[test]
fn a_valid_request_builds() {
    let n = FormulationSettings::default().n;
    assert!(build(ego(25.0), &vec![30.0; n + 1], &[obstacle(n)]).is_ok());
}

#[test]
fn non_finite_and_non_positive_speeds_name_the_field() {
    let n = FormulationSettings::default().n;
    let v = vec![30.0; n + 1];
    let m = message(build(ego(f64::NAN), &v, &[]));
    assert!(m.contains("ego.vx") && m.contains("NaN"), "{m}");
    let m = message(build(ego(-3.0), &v, &[]));
    assert!(m.contains("ego.vx = -3"), "{m}");
    let m = message(build(ego(0.0), &v, &[]));
    assert!(m.contains("ego.vx = 0"), "{m}");
    let mut x = ego(25.0);
    x[vehicle::Y] = f64::INFINITY;
    let m = message(build(x, &v, &[]));
    assert!(m.contains("ego.y"), "{m}");
    let mut bad = v.clone();
    bad[3] = -1.0;
    let m = message(build(ego(25.0), &bad, &[]));
    assert!(m.contains("v_pre[3] = -1"), "{m}");
}

#[test]
fn mismatched_horizons_and_bad_obstacles_name_the_field() {
    let n = FormulationSettings::default().n;
    let v = vec![30.0; n + 1];
    let m = message(build(ego(25.0), &v[..n], &[]));
    assert!(
        m.contains("v_pre") && m.contains(&format!("{n} entries")),
        "{m}"
    );
    let m = message(build(ego(25.0), &v, &[obstacle(n - 3)]));
    assert!(
        m.contains("obstacle 7.poses") && m.contains("expected 21"),
        "{m}"
    );
    let mut o = obstacle(n);
    o.length = -4.8;
    let m = message(build(ego(25.0), &v, &[o]));
    assert!(m.contains("obstacle 7.length = -4.8"), "{m}");
    let mut o = obstacle(n);
    o.poses[5][1] = f64::NAN;
    let m = message(build(ego(25.0), &v, &[o]));
    assert!(m.contains("obstacle 7.poses[5]"), "{m}");
    let mut o = obstacle(n);
    o.cov[2] = [-1.0, 0.0, 1.0];
    let m = message(build(ego(25.0), &v, &[o]));
    assert!(m.contains("obstacle 7.cov[2]"), "{m}");
}

#[test]
fn absurd_settings_and_road_are_rejected() {
    let n = FormulationSettings::default().n;
    let v = vec![30.0; n + 1];
    let req = PlanRequest {
        x0: ego(25.0),
        a_prev: 0.0,
        v_pre: &v,
        y_target: 2.0,
        road: RoadEdges {
            y_min: 8.0,
            y_max: 0.0,
        },
        obstacles: &[],
    };
    let m = IaProblem::new(
        &VehicleParams::default(),
        &FormulationSettings::default(),
        &req,
    )
    .unwrap_err()
    .to_string();
    assert!(m.contains("road.y_max = 0"), "{m}");
    let settings = FormulationSettings {
        probability: 1.0,
        ..FormulationSettings::default()
    };
    let req = PlanRequest {
        road: RoadEdges {
            y_min: 0.0,
            y_max: 8.0,
        },
        ..req
    };
    let m = IaProblem::new(&VehicleParams::default(), &settings, &req)
        .unwrap_err()
        .to_string();
    assert!(m.contains("probability = 1"), "{m}");
    let params = VehicleParams {
        mass: -3.0,
        ..VehicleParams::default()
    };
    let m = IaProblem::new(&params, &FormulationSettings::default(), &req)
        .unwrap_err()
        .to_string();
    assert!(m.contains("mass = -3"), "{m}");
}
