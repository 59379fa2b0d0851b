//! Traffic on lanes that begin and end (SPEC §14): cars that start on an on-ramp lane
//! (a lane beginning at a station after the road's start) drive on it, merge into the lane
//! that goes on before the ramp ends — into a gap, or after stopping at its end when there is
//! none — and never leave the road, vanish or overlap another car; a car in an exit lane
//! leaves at its end; and the closed loop with the IA planner on such a road runs without a
//! collision or off-road time.

use iaplan::geometry::Rect;
use iaplan::road::{Frenet, Road};
use iaplan::sim::scenario::{LaneSpec, Scenario, VehicleSpec};
use iaplan::sim::traffic::{EgoBody, Traffic, MERGE_STOP_M};

const RAMP_START: f64 = 400.0;
const RAMP_END: f64 = 1000.0;

/// `e2-curved` with an on-ramp lane on the right (offset −2 m, 4 m wide) from station 400 to
/// 1000 m, and `cars` as `(id, station, offset, speed)` instead of E2's traffic.
fn ramp_scenario(cars: &[(u64, f64, f64, f64)]) -> (Scenario, Road) {
    let mut s = Scenario::e2_curved(0);
    s.name = "on-ramp".into();
    let ramp = LaneSpec {
        center: -2.0,
        width: 4.0,
        start: Some(RAMP_START),
        end: Some(RAMP_END),
    };
    s.road.lanes.insert(0, ramp);
    let (road, _) = s.road.geometry().unwrap();
    s.vehicles = cars
        .iter()
        .map(|&(id, st, d, v)| {
            let w = road.to_world(Frenet { s: st, d });
            VehicleSpec {
                id,
                x: w[0],
                y: w[1],
                speed: v,
                desired_speed: Some(v),
                length: 4.8,
                width: 1.9,
                behaviour: Default::default(),
            }
        })
        .collect();
    (s, road)
}

fn far_ego() -> EgoBody {
    EgoBody {
        rect: Rect {
            cx: -1e4,
            cy: 6.0,
            heading: 0.0,
            length: 4.8,
            width: 1.875,
        },
        speed: 0.0,
    }
}

/// Steps the traffic for `seconds` and checks every step: no car leaves the road (its
/// rectangle, in road coordinates, between the edges at its rear and front stations) or
/// overlaps another, and every car of `keep` is still there. Returns the ramp cars' (station,
/// lane, speed) per step.
fn drive(
    s: &Scenario,
    road: &Road,
    seconds: f64,
    keep: &[u64],
) -> Vec<Vec<(u64, f64, usize, f64)>> {
    let mut t = Traffic::new(s);
    let ego = far_ego();
    let dt = 0.1;
    let mut out = Vec::new();
    let steps = (seconds / dt).round() as usize;
    for k in 0..steps {
        t.step(k as f64 * dt, dt, &ego);
        let time = (k + 1) as f64 * dt;
        for c in &t.cars {
            let r = c.rect();
            let (lo, hi) = r.y_extent();
            for st in [c.x - 0.5 * c.length, c.x + 0.5 * c.length] {
                let (er, el) = road.edges_at(st).unwrap_or_else(|| {
                    panic!("t {time:.1}: car {} at a station without lanes", c.id)
                });
                assert!(
                    lo >= er - 1e-9 && hi <= el + 1e-9,
                    "t {time:.1}: car {} spans d {lo:.2}..{hi:.2} at station {st:.1}, the road {er}..{el}",
                    c.id
                );
            }
        }
        for (i, a) in t.cars.iter().enumerate() {
            for b in &t.cars[i + 1..] {
                assert!(
                    !a.rect().overlaps(&b.rect()),
                    "t {time:.1}: cars {} and {} overlap",
                    a.id,
                    b.id
                );
            }
        }
        for id in keep {
            let c = t.cars.iter().find(|c| c.id == *id);
            assert!(c.is_some(), "t {time:.1}: car {id} vanished");
        }
        out.push(
            t.cars
                .iter()
                .map(|c| (c.id, c.x, c.lane, c.speed))
                .collect(),
        );
    }
    out
}

fn track(steps: &[Vec<(u64, f64, usize, f64)>], id: u64) -> Vec<(f64, usize, f64)> {
    steps
        .iter()
        .filter_map(|v| v.iter().find(|c| c.0 == id).map(|c| (c.1, c.2, c.3)))
        .collect()
}

#[test]
fn cars_start_on_an_on_ramp_and_merge_into_a_gap_before_it_ends() {
    // Two cars on the ramp (lane 0), one in lane 1 beside the first: the first merges
    // behind or ahead of it, when the gap is safe, and both ramp cars drive on in lane 1.
    let (s, road) = ramp_scenario(&[
        (100, 450.0, -2.0, 22.0),
        (101, 500.0, -2.0, 22.0),
        (102, 455.0, 2.0, 22.0),
        (103, 900.0, 6.0, 25.0),
    ]);
    let t0 = Traffic::new(&s);
    let lane_of = |id: u64| t0.cars.iter().find(|c| c.id == id).unwrap().lane;
    assert_eq!(lane_of(100), 0, "spawned on the ramp");
    assert_eq!(lane_of(101), 0);
    assert_eq!(lane_of(102), 1);
    let steps = drive(&s, &road, 60.0, &[100, 101, 102, 103]);
    for id in [100, 101] {
        let tr = track(&steps, id);
        // In lane 0 only before the ramp ends (less the margin), and in lane 1 after it.
        for &(x, lane, _) in &tr {
            if lane == 0 {
                assert!(
                    x + 2.4 <= RAMP_END - MERGE_STOP_M + 0.5,
                    "car {id} at {x:.1} still on the ramp"
                );
            }
        }
        let last = tr.last().unwrap();
        assert_eq!(last.1, 1, "car {id} merged into lane 1");
        assert!(
            last.0 > RAMP_END + 200.0,
            "car {id} drove on: {:.1}",
            last.0
        );
        println!(
            "car {id}: merged at station {:.1}, at the end {:.1} m at {:.1} m/s",
            tr.iter().find(|c| c.1 == 1).unwrap().0,
            last.0,
            last.2
        );
    }
}

#[test]
fn without_a_gap_a_ramp_car_waits_at_the_end_and_merges_after() {
    // A platoon in lane 1, 40 m apart at 20 m/s, beside and behind the ramp car: no gap is
    // safe, so it stops before the ramp's end and merges once the platoon has passed.
    let mut cars = vec![(100, 800.0, -2.0, 20.0)];
    for k in 0..12u64 {
        cars.push((200 + k, 820.0 - 40.0 * k as f64, 2.0, 20.0));
    }
    let (s, road) = ramp_scenario(&cars);
    let keep: Vec<u64> = cars.iter().map(|c| c.0).collect();
    let steps = drive(&s, &road, 90.0, &keep);
    let tr = track(&steps, 100);
    let stopped = tr.iter().filter(|c| c.1 == 0 && c.2 < 0.5).count();
    assert!(stopped > 0, "the ramp car never waited");
    for &(x, lane, _) in &tr {
        if lane == 0 {
            assert!(
                x + 2.4 <= RAMP_END - MERGE_STOP_M + 0.5,
                "at {x:.1} still on the ramp"
            );
        }
    }
    let last = tr.last().unwrap();
    assert_eq!(last.1, 1, "it merged");
    assert!(last.0 > RAMP_END + 50.0, "and drove on: {:.1}", last.0);
    // Behind the platoon: every platoon car ahead of it at the end.
    let end = steps.last().unwrap();
    for c in end.iter().filter(|c| c.0 >= 200) {
        assert!(
            c.1 > last.0,
            "platoon car {} at {:.1} behind the merged car at {:.1}",
            c.0,
            c.1,
            last.0
        );
    }
    println!(
        "waited {:.1} s at the end, then merged; at the end of the run at {:.1} m",
        stopped as f64 * 0.1,
        last.0
    );
}

#[test]
fn a_car_in_an_exit_lane_leaves_at_its_end() {
    // e2-curved with its right lane an exit lane (no start) ending at 1200 m.
    let mut s = Scenario::e2_curved(0);
    s.road.lanes[0].end = Some(1200.0);
    let (road, _) = s.road.geometry().unwrap();
    let w = road.to_world(Frenet { s: 1000.0, d: 2.0 });
    s.vehicles = vec![VehicleSpec {
        id: 7,
        x: w[0],
        y: w[1],
        speed: 20.0,
        desired_speed: Some(20.0),
        length: 4.8,
        width: 1.9,
        behaviour: Default::default(),
    }];
    let mut t = Traffic::new(&s);
    let ego = far_ego();
    let mut last_x = 0.0;
    for k in 0..200 {
        t.step(k as f64 * 0.1, 0.1, &ego);
        if let Some(c) = t.cars.first() {
            assert_eq!(c.lane, 0, "it stays in the exit lane");
            last_x = c.x;
        }
    }
    assert!(t.cars.is_empty(), "it left");
    assert!(
        last_x > 1190.0 && last_x <= 1200.0,
        "at the exit lane's end: {last_x}"
    );
}

#[test]
fn the_closed_loop_on_a_road_with_an_on_ramp_is_safe() {
    // The ego in the left lane of the bent road, ramp cars merging into the right lane.
    let (mut s, _) = ramp_scenario(&[
        (100, 450.0, -2.0, 22.0),
        (101, 520.0, -2.0, 24.0),
        (102, 470.0, 2.0, 23.0),
        (103, 600.0, 6.0, 26.0),
    ]);
    s.end_x = Some(1400.0);
    s.duration_s = 80.0;
    let opts = iaplan::sim::run::RunOptions {
        trace: true,
        ..Default::default()
    };
    let r = iaplan::sim::run::run(&s, &opts, &mut |_| {}).unwrap();
    let m = &r.metrics;
    println!(
        "on-ramp closed loop: travel {:?} s, collisions {}, off-road {} s, fallbacks {}",
        m.travel_time_s, m.collisions, m.offroad_s, m.fallbacks
    );
    assert_eq!(m.collisions, 0);
    assert_eq!(m.offroad_s, 0.0);
    assert!(m.reached_end);
}
