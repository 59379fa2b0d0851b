//! `LaneChoiceSettings::prune_losing_lanes`: a neighbouring lane's X–T search stops once the
//! lane cannot be the best. In closed loop (the paper's E2, the interactive traffic, three
//! lanes) every plan is the same bit for bit as with every lane searched to the end, lanes
//! are pruned in most cycles, a pruned lane's score (a lower bound) lies above the chosen
//! lane's and not above its score searched to the end, and the response says `"pruned": true`
//! for it alone.

use iaplan::planner::{Plan, PlannerSettings};
use iaplan::service::Response;
use iaplan::sim::run::{run, RunOptions};
use iaplan::sim::scenario::Scenario;
use iaplan::sim::traffic_model::TrafficModel;
use iaplan::vehicle::VehicleParams;

fn plans(s: &Scenario, prune: bool) -> Vec<Plan> {
    let mut planner = PlannerSettings::default();
    planner.lanes.prune_losing_lanes = prune;
    let opts = RunOptions {
        planner,
        trace: false,
        keep_plans: true,
        ..RunOptions::default()
    };
    run(s, &opts, &mut |_| {}).unwrap().plans
}

#[test]
fn pruning_losing_lanes_changes_no_plan() {
    let cases = [
        TrafficModel::Paper.builtin("e2", 3),
        TrafficModel::Interactive.builtin("e2", 7),
        TrafficModel::Paper.builtin("e2-3lane", 1),
    ];
    for mut s in cases {
        s.duration_s = 40.0;
        let (on, off) = (plans(&s, true), plans(&s, false));
        assert_eq!(on.len(), off.len(), "{}", s.name);
        assert!(on.len() >= 300, "{}: {} plans", s.name, on.len());
        let mut pruned_cycles = 0;
        for (a, b) in on.iter().zip(&off) {
            assert_eq!(a.target_lane, b.target_lane, "{} t = {}", s.name, a.t);
            assert_eq!(a.status, b.status, "{} t = {}", s.name, a.t);
            let bits = |p: &Plan| -> Vec<u64> {
                p.states
                    .iter()
                    .flatten()
                    .chain(p.inputs.iter().flatten())
                    .chain(&p.v_pre)
                    .map(|x| x.to_bits())
                    .collect()
            };
            assert_eq!(bits(a), bits(b), "{} t = {}", s.name, a.t);
            assert!(b.lanes.iter().all(|o| !o.profile.pruned));
            if a.lanes.is_empty() {
                continue;
            }
            let best = a
                .lanes
                .iter()
                .map(|o| o.score)
                .fold(f64::INFINITY, f64::min);
            let chosen = a.lanes.iter().find(|o| o.lane == a.target_lane);
            for o in a.lanes.iter().filter(|o| o.profile.pruned) {
                assert!(o.score > best && !o.safe, "{} t = {}", s.name, a.t);
                assert!(chosen.is_none_or(|c| c.score < o.score && !c.profile.pruned));
                // The same lane searched to the end scores at least as much.
                let full = b.lanes.iter().find(|f| f.lane == o.lane).unwrap();
                assert!(full.score >= o.score - 1e-9 * o.score.abs().max(1.0));
            }
            // On the wire (SPEC §10's response): `"pruned": true` only on the pruned lanes.
            let wire = serde_json::to_value(Response::from_plan(
                a,
                &VehicleParams::default(),
                Vec::new(),
            ))
            .unwrap();
            for (o, l) in a.lanes.iter().zip(wire["lanes"].as_array().unwrap()) {
                assert_eq!(l.get("pruned").is_some(), o.profile.pruned, "{l}");
                assert_eq!(l["score"].as_f64(), Some(o.score));
            }
            pruned_cycles += usize::from(a.lanes.iter().any(|o| o.profile.pruned));
        }
        assert!(
            pruned_cycles * 2 > on.len(),
            "{}: {pruned_cycles} of {} cycles pruned",
            s.name,
            on.len()
        );
    }
}
