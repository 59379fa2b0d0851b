//! Fault injection in the closed loop (`sim::faults`): the `[faults]` table and its errors,
//! each fault doing what it says, determinism, and the collision classification.

use iaplan::sim::faults::{FaultSpec, CUT_IN_ID};
use iaplan::sim::run::{run, RunOptions, RunResult};
use iaplan::sim::scenario::Scenario;

fn run_s1(faults: FaultSpec) -> RunResult {
    let mut s = Scenario::s1();
    s.faults = faults;
    run(&s, &RunOptions::default(), &mut |_| {}).expect("runs")
}

fn presets(list: &str) -> FaultSpec {
    FaultSpec::from_presets(list).unwrap()
}

#[test]
fn the_faults_table_loads_from_toml_and_json_and_errors_name_the_field() {
    let base = Scenario::s1().to_toml();
    let text = format!(
        "{base}\n[faults]\nseed = 3\nlatency = {{ min_s = 0.1, max_s = 0.2 }}\n\n[faults.cut_in]\nt_s = 2.0\n"
    );
    let s = Scenario::from_toml(&text).unwrap();
    assert_eq!(s.faults.seed, 3);
    assert_eq!(s.faults.latency.unwrap().max_s, 0.2);
    let c = s.faults.cut_in.unwrap();
    assert_eq!((c.t_s, c.ttc_s, c.closing_mps), (2.0, 1.0, 5.0), "defaults");
    // Round trip through both formats.
    assert_eq!(Scenario::from_toml(&s.to_toml()).unwrap(), s);
    let json = serde_json::to_string(&s).unwrap();
    assert_eq!(Scenario::from_json(&json).unwrap(), s);
    // Without faults the file has no [faults] table (the files of before are unchanged).
    assert!(!base.contains("faults"));

    let cases = [
        (
            "[faults.latency]\nmin_s = 0.2\nmax_s = 0.1\n",
            "faults.latency.max_s = 0.1",
        ),
        (
            "[faults.dropout]\nprobability = 1.5\n",
            "faults.dropout.probability = 1.5",
        ),
        (
            "[faults.noise]\nalong_m = -1.0\n",
            "faults.noise.along_m = -1",
        ),
        ("[faults.skip]\ncycles = 0\n", "faults.skip.cycles = 0"),
        (
            "[faults.leader_brake]\ndecel = 12.0\n",
            "faults.leader_brake.decel = 12",
        ),
        (
            "[faults.low_friction]\nmu = 0.0\n",
            "faults.low_friction.mu = 0",
        ),
        ("[faults.noise]\nsigma = 1.0\n", "sigma"),
        ("[faults]\nrain = true\n", "rain"),
    ];
    for (table, want) in cases {
        let e = Scenario::from_toml(&format!("{base}\n{table}"))
            .expect_err(want)
            .to_string();
        assert!(e.contains(want), "want {want:?} in {e:?}");
    }
    let e = Scenario::from_toml(&format!("{base}\n[faults.cut_in]\nttc_s = nan\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("faults.cut_in.ttc_s = NaN"), "{e}");
    let mut bad = Scenario::s1();
    bad.faults.phantom = Some(iaplan::sim::faults::PhantomSpec {
        gap_min_m: 50.0,
        gap_max_m: 40.0,
        ..Default::default()
    });
    let e = Scenario::from_json(&serde_json::to_string(&bad).unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("faults.phantom.gap_max_m = 40"), "{e}");
}

#[test]
fn every_fault_acts_and_a_run_with_all_of_them_is_deterministic() {
    let a = run_s1(presets("all"));
    let b = run_s1(presets("all"));
    let untimed = |m: &iaplan::sim::metrics::Metrics| iaplan::sim::metrics::Metrics {
        plan_p50_ms: 0.0,
        plan_p99_ms: 0.0,
        plan_max_ms: 0.0,
        ..m.clone()
    };
    assert_eq!(untimed(&a.metrics), untimed(&b.metrics));
    assert_eq!(
        a.trace.as_ref().unwrap().as_str(),
        b.trace.as_ref().unwrap().as_str(),
        "bit for bit"
    );
    let c = a.metrics.faults.expect("faults reported");
    assert!(c.dropouts > 0 && c.phantoms > 0, "{c:?}");
    assert!(c.late_plans > 0 && c.skipped_cycles > 0, "{c:?}");
    assert!(
        c.cut_in_t_s.is_some() && c.leader_brake_t_s.is_some(),
        "{c:?}"
    );
    let m = &a.metrics;
    assert_eq!(
        m.collisions,
        m.collisions_at_fault + m.collisions_not_at_fault
    );
    // Another faults seed draws other faults.
    let mut other = presets("all");
    other.seed = 1;
    assert_ne!(run_s1(other).metrics.faults, a.metrics.faults);
    // No faults: none reported.
    assert_eq!(run_s1(FaultSpec::default()).metrics.faults, None);
}

#[test]
fn one_fault_does_not_move_the_draws_of_another() {
    let alone = run_s1(presets("skip")).metrics.faults.unwrap();
    let with = run_s1(presets("skip,noise,phantom"))
        .metrics
        .faults
        .unwrap();
    assert_eq!(alone.skipped_cycles, with.skipped_cycles);
}

#[test]
fn skipped_cycles_plan_less_and_late_plans_are_counted() {
    let base = run_s1(FaultSpec::default()).metrics;
    let skip = run_s1(presets("skip")).metrics;
    let k = skip.faults.unwrap().skipped_cycles;
    assert!(k > 0);
    assert_eq!(skip.plans + k, base.plans, "a skipped cycle plans nothing");
    let late = run_s1(presets("latency")).metrics;
    assert_eq!(late.plans, base.plans);
    assert_eq!(
        late.faults.unwrap().late_plans,
        late.plans - 1,
        "all but the first"
    );
}

#[test]
fn the_leader_brakes_at_8_to_a_stop_and_the_ego_stops_behind_it() {
    let r = run_s1(presets("brake"));
    let c = r.metrics.faults.unwrap();
    assert_eq!(c.leader_brake_t_s, Some(4.0));
    let trace = r.trace.unwrap();
    let rows: Vec<Vec<f64>> = trace
        .as_str()
        .lines()
        .skip(1)
        .map(|l| l.split(',').take(8).map(|x| x.parse().unwrap()).collect())
        .collect();
    let at = |id: f64, t: f64| {
        rows.iter()
            .find(|f| f[1] == id && (f[0] - t).abs() < 1e-6)
            .cloned()
            .unwrap_or_else(|| panic!("car {id} at {t}"))
    };
    // Exactly one car slows by 8 m/s² × 0.5 s from 4.0 s: the nearest ahead in the ego's lane.
    let ego = at(0.0, 4.0);
    let braking: Vec<f64> = (1..=3)
        .map(f64::from)
        .filter(|&id| (at(id, 4.0)[5] - at(id, 4.5)[5] - 4.0).abs() < 1e-6)
        .collect();
    assert_eq!(braking.len(), 1, "{braking:?}");
    let id = braking[0];
    let car = at(id, 4.0);
    let ego_lane_y = if ego[3] < 4.0 { 2.0 } else { 6.0 };
    assert!(car[2] > ego[2] && car[3] == ego_lane_y, "{car:?} {ego:?}");
    let stop = 4.0 + car[5] / 8.0;
    assert_eq!(at(id, ((stop + 0.1) * 10.0).ceil() / 10.0)[5], 0.0);
    assert_eq!(at(id, 20.0)[5], 0.0, "it stays stopped");
    assert_eq!(r.metrics.collisions, 0, "the ego stops or passes in time");
}

#[test]
fn the_cut_in_car_appears_at_one_second_to_collision() {
    let r = run_s1(presets("cut-in"));
    let t = r.metrics.faults.unwrap().cut_in_t_s.expect("it cut in");
    assert!(t >= 4.0);
    // At its appearance: in the lane next to the ego, 5 m/s slower, placed so that at constant
    // speeds the time to collision is 1 s when it starts to overlap the ego laterally.
    let trace = r.trace.unwrap();
    let rows: Vec<Vec<&str>> = trace
        .as_str()
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let num = |f: &[&str]| -> Vec<f64> { f[..8].iter().map(|x| x.parse().unwrap()).collect() };
    let ego = rows
        .iter()
        .find(|f| f[1] == "0" && (f[0].parse::<f64>().unwrap() - t).abs() < 1e-6)
        .map(|f| num(f))
        .unwrap();
    // It appears during the step at t: its first row is at t + 0.1, after that step.
    let t1 = t + 0.1;
    let car = rows
        .iter()
        .find(|f| f[1] == CUT_IN_ID.to_string())
        .map(|f| num(f))
        .expect("the cut-in car is in the trace");
    assert!((car[0] - t1).abs() < 1e-6);
    let (ego_x, ego_y, ego_v) = (ego[2], ego[3], ego[5]);
    let speed = ego_v - 5.0;
    // (it cruises, or follows a leader under 50 m: within one step of its start speed)
    assert!((car[5] - speed).abs() <= 0.1 * 9.0, "{} vs {speed}", car[5]);
    // It started at the other lane's centre and moves 4 m in 2 s; its near side meets the
    // ego's after (|Δy| − (1.9 + 1.875)/2) / 2 s.
    let (y0, toward) = if ego_y < 4.0 { (6.0, -1.0) } else { (2.0, 1.0) };
    let dy = (y0 - ego_y).abs();
    let t_enter = (dy - 0.5 * (1.9 + 1.875)) / 2.0;
    let gap0 = 5.0 * (1.0 + t_enter);
    let x0 = ego_x + 2.4 + gap0 + 2.4;
    assert!(
        (car[2] - (x0 + speed * 0.1)).abs() <= 0.5 * 9.0 * 0.01 + 1e-6,
        "{car:?} {x0}"
    );
    assert!(
        ((car[3] - y0) * toward - 0.2).abs() < 1e-9,
        "moving over: {}",
        car[3]
    );
}

#[test]
fn low_friction_bounds_the_lateral_acceleration_by_mu_g() {
    let m = run_s1(presets("low-mu")).metrics;
    assert!(m.max_abs_lat_accel > 0.1);
    assert!(
        m.max_abs_lat_accel <= 0.5 * 9.81 + 1e-9,
        "{}",
        m.max_abs_lat_accel
    );
    // The same bound with latency, which makes the ego weave (with linear tyres |a_y| passes
    // μg then; Fiala's forces cannot).
    let weave = run_s1(presets("latency")).metrics;
    assert!(
        weave.max_abs_lat_accel > 0.5 * 9.81,
        "{}",
        weave.max_abs_lat_accel
    );
    let slippery = run_s1(presets("latency,low-mu")).metrics;
    assert!(slippery.max_abs_lat_accel <= 0.5 * 9.81 + 1e-9);
}
