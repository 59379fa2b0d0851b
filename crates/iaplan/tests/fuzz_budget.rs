//! The fuzzing entry point (`iaplan::fuzz`) on CI's budget: 2000 seeded cases per target,
//! no panic, no case over the work bound, every answer a finite plan or an error naming a
//! field. Time per case is measured by the runner but not asserted (`timeouts` here counts
//! only the work bound: the time limit is set out of reach).

use iaplan::fuzz::{case_input, run_fuzz, FuzzSettings, Target};

fn budget(target: Target, cases: u64) {
    let settings = FuzzSettings {
        target,
        cases,
        seed: 1,
        timeout_ms: f64::INFINITY,
        ..FuzzSettings::default()
    };
    let r = run_fuzz(&settings, &|_| {});
    eprintln!(
        "{}: {} cases, {} plans, {} errors, {} panics, {} over the work bound, {} violations, slowest case {} ({:.1} ms)",
        target.name(),
        r.cases,
        r.plans,
        r.errors,
        r.panics,
        r.timeouts,
        r.violations,
        r.slowest_case,
        r.slowest_ms
    );
    let shown: Vec<String> = r
        .failures
        .iter()
        .take(20)
        .map(|(i, what)| {
            let input = case_input(&settings, *i);
            let cut: String = input.chars().take(300).collect();
            format!("case {i}: {what}\n  input: {cut}")
        })
        .collect();
    assert_eq!(r.cases, cases);
    assert!(
        r.panics == 0 && r.timeouts == 0 && r.violations == 0,
        "{} panics, {} over the work bound, {} violations:\n{}",
        r.panics,
        r.timeouts,
        r.violations,
        shown.join("\n")
    );
    // The cases reach both outcomes.
    assert!(r.plans > cases / 20, "{} plans", r.plans);
    assert!(r.errors > cases / 20, "{} errors", r.errors);
}

#[test]
fn two_thousand_service_cases() {
    budget(Target::Serve, 2_000);
}

#[test]
fn two_thousand_scenario_cases() {
    budget(Target::Scenario, 2_000);
}

/// The three scenario cases of seed 0 that panicked in cases 20 000..50 000 (`planned at
/// step 0`: a duration below half a step made the run plan nothing): each is now a run.
#[test]
fn the_scenario_cases_that_panicked_now_run() {
    let settings = FuzzSettings {
        target: Target::Scenario,
        seed: 0,
        ..FuzzSettings::default()
    };
    for index in [26_597, 33_638, 47_660] {
        let v = iaplan::fuzz::run_case(&settings, index);
        assert_eq!(
            v,
            iaplan::fuzz::Verdict::Ok {
                plans: 1,
                errors: 0
            },
            "case {index}"
        );
    }
}

/// Service case 976 319 of seed 0 (found by 10⁶ cases): a measured steering angle of 1 rad,
/// beyond the car's limit but within the request's bounds, with a car on top of the ego;
/// the emergency stop integrated it at 21 m/s and its states overflowed to NaN. Now both
/// lines are answered with finite numbers.
#[test]
fn the_service_case_with_a_nan_stop_is_finite() {
    let settings = FuzzSettings {
        target: Target::Serve,
        seed: 0,
        ..FuzzSettings::default()
    };
    let v = iaplan::fuzz::run_case(&settings, 976_319);
    assert_eq!(
        v,
        iaplan::fuzz::Verdict::Ok {
            plans: 2,
            errors: 1
        }
    );
}

#[test]
fn five_hundred_fault_injection_cases() {
    budget(Target::Faults, 500);
}

/// Replays one case and prints its input and answers: `IAPLAN_FUZZ_CASE=serve:SEED:INDEX`
/// (or `scenario:SEED:INDEX`) `cargo test --release -p iaplan --test fuzz_budget -- --ignored
/// --nocapture replay`.
#[test]
#[ignore = "replays the case named by IAPLAN_FUZZ_CASE"]
fn replay_one_case() {
    let Ok(spec) = std::env::var("IAPLAN_FUZZ_CASE") else {
        panic!("set IAPLAN_FUZZ_CASE=serve:SEED:INDEX or scenario:SEED:INDEX");
    };
    let parts: Vec<&str> = spec.split(':').collect();
    assert_eq!(parts.len(), 3, "{spec}");
    let target = Target::parse(parts[0]).unwrap();
    let (seed, index) = (parts[1].parse().unwrap(), parts[2].parse().unwrap());
    let settings = FuzzSettings {
        target,
        seed,
        ..FuzzSettings::default()
    };
    match target {
        Target::Serve => {
            let mut service = iaplan::service::Service::new(
                iaplan::vehicle::VehicleParams::default(),
                iaplan::planner::PlannerSettings::default(),
            )
            .unwrap();
            for line in iaplan::fuzz::serve_case(seed, index) {
                println!("> {line}");
                println!("< {}", service.handle_line(&line));
            }
        }
        Target::Scenario | Target::Faults => println!("{}", case_input(&settings, index)),
    }
    println!("{:?}", iaplan::fuzz::run_case(&settings, index));
}

/// The run at scale through the library entry point (the same as `iaplan fuzz`):
/// `IAPLAN_FUZZ=serve:CASES cargo test --release -p iaplan --test fuzz_budget -- --ignored
/// --nocapture at_scale`; prints the totals every 10 000 cases and at the end.
#[test]
#[ignore = "long; set IAPLAN_FUZZ=TARGET:CASES"]
fn at_scale() {
    let spec = std::env::var("IAPLAN_FUZZ").expect("IAPLAN_FUZZ=serve:CASES or scenario:CASES");
    let (target, cases) = spec.split_once(':').expect("TARGET:CASES");
    let settings = FuzzSettings {
        target: Target::parse(target).unwrap(),
        cases: cases.parse().unwrap(),
        seed: 0,
        ..FuzzSettings::default()
    };
    let start = std::time::Instant::now();
    let line = |r: &iaplan::fuzz::FuzzReport| r.summary_line(start.elapsed().as_secs_f64());
    let r = run_fuzz(&settings, &|r| {
        if r.cases % 10_000 == 0 {
            println!("{}", line(r));
        }
    });
    println!("FINAL {}", line(&r));
    for (i, what) in &r.failures {
        println!("case {i}: {what}");
    }
    assert_eq!(r.panics + r.violations, 0);
}
