//! CommonRoad import (SPEC §15): the two shared 2018b scenarios, a 2020a scenario, the join
//! into §14 roads, and named errors for what the importer cannot use.
//!
//! The figures (join accuracy) print with
//! `cargo test --release -p iaplan --test commonroad -- --nocapture`.

use std::path::PathBuf;

use iaplan::commonroad::{
    self, CommonRoadError, ObstacleRole, Position, Scenario, Shape, Value, Version,
};
use iaplan::road::Frenet;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/commonroad")
        .join(name)
}

fn text(name: &str) -> String {
    std::fs::read_to_string(data(name)).unwrap()
}

/// Counts by plain text search, independent of the XML reader.
fn count(xml: &str, needle: &str) -> usize {
    xml.matches(needle).count()
}

#[test]
fn us101_imports() {
    let xml = text("USA_US101-3_3_T-1.xml");
    let sc = Scenario::load(&data("USA_US101-3_3_T-1.xml")).unwrap();
    assert_eq!(sc.version, Version::V2018b);
    assert_eq!(sc.benchmark_id, "USA_US101-3_3_T-1");
    assert_eq!(sc.time_step, 0.1);
    assert_eq!(sc.lanelets.len(), count(&xml, "<lanelet id="));
    assert_eq!(sc.lanelets.len(), 12);
    assert_eq!(sc.obstacles.len(), count(&xml, "<obstacle id="));
    assert_eq!(sc.obstacles.len(), 12);
    let states: usize = sc.obstacles.iter().map(|o| o.trajectory.len()).sum();
    assert_eq!(states, count(&xml, "<state>"));
    assert_eq!(
        count(&xml, "<leftBound>") + count(&xml, "<rightBound>"),
        2 * sc.lanelets.len()
    );
    // Lanelet 31 (grep: leftBound starts at (-44.8542, 41.9582); successor 29; adjacentRight 33).
    let l31 = sc.lanelet(31).unwrap();
    assert_eq!(l31.left[0], [-44.8542, 41.9582]);
    assert_eq!(l31.successors, vec![29]);
    assert_eq!(l31.adjacent_right.unwrap().id, 33);
    assert!(l31.adjacent_right.unwrap().same_direction);
    assert_eq!(l31.adjacent_left, None);
    assert_eq!(sc.lanelet(29).unwrap().predecessors, vec![31]);
    // Obstacle 363: a 4.1148 × 2.4079 car at (20.3796, -18.5216), -0.7727 rad, 10.6621 m/s.
    let o = &sc.obstacles[0];
    assert_eq!(
        (o.id, o.role, o.kind.as_str()),
        (363, ObstacleRole::Dynamic, "car")
    );
    assert_eq!((o.length, o.width), (4.1148, 2.4079));
    assert_eq!(o.initial.position, Position::Point([20.3796, -18.5216]));
    assert_eq!(o.initial.orientation, Some(Value::Exact(-0.7727)));
    assert_eq!(o.initial.velocity, Some(Value::Exact(10.6621)));
    assert_eq!(o.initial.time, Value::Exact(0.0));
    assert_eq!(
        o.trajectory[0].position,
        Position::Point([21.1431, -19.2659])
    );
    for o in &sc.obstacles {
        let times: Vec<f64> = o.trajectory.iter().map(|s| s.time.nominal()).collect();
        assert_eq!(
            times,
            (1..=31).map(f64::from).collect::<Vec<_>>(),
            "obstacle {}",
            o.id
        );
    }
    // Planning problem 396: from (0, 0) at -0.72 rad and 9.65 m/s; goal: lanelet 31 in time
    // steps 30..31 at 0..8.6007 m/s.
    assert_eq!(sc.planning_problems.len(), 1);
    let p = sc.planning_problem(396).unwrap();
    assert_eq!(p.initial.position, Position::Point([-0.0, 0.0]));
    assert_eq!(p.initial.orientation, Some(Value::Exact(-0.72)));
    assert_eq!(p.initial.velocity, Some(Value::Exact(9.65)));
    assert_eq!(p.initial.yaw_rate, Some(Value::Exact(-0.0)));
    assert_eq!(p.initial.slip_angle, Some(Value::Exact(0.0)));
    assert_eq!(p.goals.len(), 1);
    let g = &p.goals[0];
    assert_eq!(g.time, (30, 31));
    assert_eq!(g.position, Some(Position::Lanelets(vec![31])));
    assert_eq!(g.velocity, Some((0.0, 8.6007)));
    assert_eq!(g.orientation, None);
    assert!(sc.notes.is_empty(), "{:?}", sc.notes);
}

#[test]
fn a9_imports() {
    let xml = text("DEU_A9-3_1_T-1.xml");
    let sc = Scenario::load(&data("DEU_A9-3_1_T-1.xml")).unwrap();
    assert_eq!(sc.version, Version::V2018b);
    assert_eq!(sc.benchmark_id, "DEU_A9-3_1_T-1");
    assert_eq!(sc.time_step, 0.2);
    assert_eq!(sc.lanelets.len(), count(&xml, "<lanelet id="));
    assert_eq!(sc.lanelets.len(), 32);
    assert_eq!(sc.obstacles.len(), 9);
    let states: usize = sc.obstacles.iter().map(|o| o.trajectory.len()).sum();
    assert_eq!(states, count(&xml, "<state>"));
    assert!(sc.lanelets.iter().all(|l| l.speed_limit == Some(27.78)));
    assert_eq!(sc.lanelet(436).unwrap().successors, vec![444, 446]);
    // Obstacle 3536: uncertain position (a rectangle around (351.664..., -5866.331...)),
    // orientation and speed as intervals.
    let o = sc.obstacles.iter().find(|o| o.id == 3536).unwrap();
    assert_eq!((o.length, o.width), (3.0024, 1.7945));
    let Position::Shapes(shapes) = &o.initial.position else {
        panic!("a shape")
    };
    assert_eq!(
        shapes[0],
        Shape::Rectangle {
            length: 0.58188,
            width: 0.35945,
            orientation: -1.96,
            center: [351.6643758281, -5866.331045464546],
        }
    );
    assert_eq!(
        o.initial.position.center(),
        Some([351.6643758281, -5866.331045464546])
    );
    assert_eq!(o.initial.orientation, Some(Value::Interval(0.0011, 0.0347)));
    assert_eq!(o.initial.velocity, Some(Value::Interval(27.0104, 27.4908)));
    assert!((o.initial.velocity.unwrap().nominal() - 27.2506).abs() < 1e-12);
    let lens: Vec<(u64, usize)> = sc
        .obstacles
        .iter()
        .map(|o| (o.id, o.trajectory.len()))
        .collect();
    assert!(lens.contains(&(3583, 18)) && lens.contains(&(3605, 1)) && lens.contains(&(3536, 30)));
    let p = sc.planning_problem(1).unwrap();
    assert_eq!(p.initial.position, Position::Point([331.22634, -5863.5773]));
    assert_eq!(p.initial.orientation, Some(Value::Exact(0.0173)));
    assert_eq!(p.initial.velocity, Some(Value::Exact(28.2656)));
    assert_eq!(p.initial.acceleration, Some(Value::Exact(0.0)));
    assert_eq!(p.initial.yaw_rate, Some(Value::Exact(0.001309)));
    assert_eq!(p.initial.slip_angle, Some(Value::Exact(-0.02)));
    assert_eq!(p.goals[0].time, (0, 30));
    assert_eq!(p.goals[0].position, None);
}

/// Largest distance of the lanelets' bound points, and of their segments' midpoints, from
/// the edges of the lanes they were joined into.
fn edge_errors(sc: &Scenario, net: &commonroad::RoadNetwork) -> (f64, f64) {
    let mut at_points: f64 = 0.0;
    let mut at_mids: f64 = 0.0;
    for l in &sc.lanelets {
        let (r, k) = net.lane_of(l.id).unwrap();
        let road = &net.roads[r].road;
        let lane = &road.lanes()[k];
        for (bound, left) in [(&l.left, true), (&l.right, false)] {
            let check = |p: [f64; 2], worst: &mut f64| {
                let f = road.to_frenet(p);
                let (er, el) = lane.edges_at(f.s);
                let edge = if left { el } else { er };
                let w = road.to_world(Frenet { s: f.s, d: edge });
                *worst = worst.max((w[0] - p[0]).hypot(w[1] - p[1]));
            };
            for p in bound.iter() {
                check(*p, &mut at_points);
            }
            for w in bound.windows(2) {
                check(
                    [0.5 * (w[0][0] + w[1][0]), 0.5 * (w[0][1] + w[1][1])],
                    &mut at_mids,
                );
            }
        }
    }
    (at_points, at_mids)
}

#[test]
fn us101_joins_into_one_six_lane_road() {
    let sc = Scenario::load(&data("USA_US101-3_3_T-1.xml")).unwrap();
    let net = commonroad::join(&sc).unwrap();
    assert_eq!(net.roads.len(), 1);
    let jr = &net.roads[0];
    let chains: Vec<Vec<u64>> = jr
        .lanes
        .iter()
        .map(|l| l.iter().map(|s| s.id).collect())
        .collect();
    // From the right (adjacentRight chains 31 → 33 → 35 → 37 → 39 → 23), successors continue.
    assert_eq!(
        chains,
        vec![
            vec![23, 22],
            vec![39, 24],
            vec![37, 25],
            vec![35, 26],
            vec![33, 27],
            vec![31, 29]
        ]
    );
    let (pts, mids) = edge_errors(&sc, &net);
    let line = jr.road.reference();
    let mut k_max: f64 = 0.0;
    let mut s = 0.0;
    while s <= line.length() {
        k_max = k_max.max(line.point(s).curvature.abs());
        s += 0.5;
    }
    println!(
        "US101: reference along lanelets {:?}, {:.1} m, strays {:.3} m from their centre line, smallest radius {:.0} m; bound points off their lane edges by at most {pts:.2e} m, segment midpoints {mids:.3} m",
        jr.reference_lanelets,
        line.length(),
        jr.reference_deviation,
        1.0 / k_max
    );
    // Bound points are lane-edge samples, up to the merging of the two bounds' stations
    // closer than 1 mm.
    assert!(pts < 1e-4, "{pts}");
    assert!(mids < 0.05, "{mids}");
    assert!(jr.reference_deviation < 0.5);
    // Every recorded obstacle position and the ego's start are in a lane.
    let p = sc.planning_problem(396).unwrap();
    let ego = p.initial.position.center().unwrap();
    let f = jr.road.to_frenet(ego);
    assert!(jr.road.lane_at(f.s, f.d).is_some(), "{f:?}");
    let mut outside = 0;
    let mut total = 0;
    for o in &sc.obstacles {
        for st in std::iter::once(&o.initial).chain(&o.trajectory) {
            let f = jr.road.to_frenet(st.position.center().unwrap());
            total += 1;
            if jr.road.lane_at(f.s, f.d).is_none() {
                outside += 1;
            }
        }
    }
    println!("US101: {outside} of {total} recorded obstacle positions outside every lane");
    assert_eq!(outside, 0);
    // The goal lanelet 31 is the leftmost lane.
    assert_eq!(net.lane_of(31), Some((0, 5)));
}

#[test]
fn a9_joins_forks_exits_and_the_on_ramp() {
    let sc = Scenario::load(&data("DEU_A9-3_1_T-1.xml")).unwrap();
    let net = commonroad::join(&sc).unwrap();
    // The on-ramp 3990 arrives at right angles to the motorway (its first points run
    // backwards along it): a road of its own, linked to the lane it merges into.
    assert_eq!(net.roads.len(), 2);
    assert_eq!(net.links, vec![(3990, 4221)]);
    assert_eq!(net.lane_of(3990), Some((1, 0)));
    assert_eq!(net.roads[1].lanes.len(), 1);
    let jr = &net.roads[0];
    let chains: Vec<Vec<u64>> = jr
        .lanes
        .iter()
        .map(|l| l.iter().map(|s| s.id).collect())
        .collect();
    println!("A9 lanes from the right: {chains:?}");
    // Every lanelet is in exactly one lane.
    let mut all: Vec<u64> = net
        .roads
        .iter()
        .flat_map(|r| r.lanes.iter().flatten().map(|s| s.id))
        .collect();
    all.sort();
    let mut want: Vec<u64> = sc.lanelets.iter().map(|l| l.id).collect();
    want.sort();
    assert_eq!(all, want);
    // 4221, where the on-ramp merges, is the rightmost lane after the merge.
    let merge = jr.lane_of(4221).unwrap();
    assert!(merge < jr.lane_of(4226).unwrap());
    assert!(chains.contains(&vec![4221]), "{chains:?}");
    // The main lanes run through: 438 → 448 → 458 → 470 → 482 → 4231, and so on.
    for chain in [
        [438u64, 448, 458, 470, 482, 4231],
        [440, 450, 460, 472, 484, 4236],
        [442, 452, 462, 474, 486, 4241],
    ] {
        assert!(chains.contains(&chain.to_vec()), "{chain:?} in {chains:?}");
    }
    // The rightmost main lane goes straight on at both forks; the exit lanes fork off it.
    assert!(
        chains.contains(&vec![436, 446, 456, 468, 480, 4226]),
        "{chains:?}"
    );
    assert!(chains.contains(&vec![444, 454, 464, 476]), "{chains:?}");
    assert!(chains.contains(&vec![466, 478]), "{chains:?}");
    // The exit's lanes are right of the main road where they exist side by side.
    let exit = jr.lane_of(476).unwrap();
    let main = jr.lane_of(436).unwrap();
    assert!(exit < main);
    let (pts, mids) = edge_errors(&sc, &net);
    println!(
        "A9: reference along lanelets {:?}, {:.1} m, strays {:.3} m from their centre line; bound points off their lane edges by at most {pts:.2e} m, segment midpoints {mids:.3} m",
        jr.reference_lanelets,
        jr.road.reference().length(),
        jr.reference_deviation
    );
    assert!(pts < 1e-4, "{pts}");
    assert!(mids < 0.2, "{mids}");
    let p = sc.planning_problem(1).unwrap();
    let f = jr.road.to_frenet(p.initial.position.center().unwrap());
    assert!(jr.road.lane_at(f.s, f.d).is_some(), "{f:?}");
}

/// A small 2020a scenario: two adjacent lanelets and a successor, a traffic sign, a dynamic
/// and a static obstacle, a planning problem with a rectangle goal.
const V2020A: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<commonRoad commonRoadVersion="2020a" benchmarkID="ZAM_Test-1_1_T-1" date="2020-01-01"
            author="iaplan" affiliation="iaplan" source="hand-written" timeStepSize="0.1">
  <location>
    <geoNameId>-999</geoNameId>
    <gpsLatitude>999</gpsLatitude>
    <gpsLongitude>999</gpsLongitude>
  </location>
  <scenarioTags><highway/><multi_lane/></scenarioTags>
  <lanelet id="1">
    <leftBound>
      <point><x>0</x><y>4</y></point>
      <point><x>100</x><y>4</y></point>
      <lineMarking>dashed</lineMarking>
    </leftBound>
    <rightBound>
      <point><x>0</x><y>0</y></point>
      <point><x>100</x><y>0</y></point>
      <lineMarking>solid</lineMarking>
    </rightBound>
    <successor ref="3"/>
    <adjacentLeft ref="2" drivingDir="same"/>
    <laneletType>highway</laneletType>
    <trafficSignRef ref="10"/>
  </lanelet>
  <lanelet id="2">
    <leftBound>
      <point><x>0</x><y>8</y></point>
      <point><x>100</x><y>8</y></point>
    </leftBound>
    <rightBound>
      <point><x>0</x><y>4</y></point>
      <point><x>100</x><y>4</y></point>
    </rightBound>
    <adjacentRight ref="1" drivingDir="same"/>
    <laneletType>highway</laneletType>
  </lanelet>
  <lanelet id="3">
    <leftBound>
      <point><x>100</x><y>4</y></point>
      <point><x>150</x><y>4.5</y></point>
      <point><x>200</x><y>6</y></point>
    </leftBound>
    <rightBound>
      <point><x>100</x><y>0</y></point>
      <point><x>150</x><y>0.5</y></point>
      <point><x>200</x><y>2</y></point>
    </rightBound>
    <predecessor ref="1"/>
    <laneletType>highway</laneletType>
  </lanelet>
  <trafficSign id="10">
    <trafficSignElement><trafficSignID>274</trafficSignID><additionalValue>33.33</additionalValue></trafficSignElement>
  </trafficSign>
  <staticObstacle id="20">
    <type>parkedVehicle</type>
    <shape><rectangle><length>4.5</length><width>1.8</width></rectangle></shape>
    <initialState>
      <position><point><x>90</x><y>6</y></point></position>
      <orientation><exact>0</exact></orientation>
      <time><exact>0</exact></time>
    </initialState>
  </staticObstacle>
  <dynamicObstacle id="21">
    <type>car</type>
    <shape><rectangle><length>4.8</length><width>1.9</width></rectangle></shape>
    <initialState>
      <position><point><x>10</x><y>2</y></point></position>
      <orientation><exact>0</exact></orientation>
      <time><exact>0</exact></time>
      <velocity><exact>20</exact></velocity>
      <acceleration><exact>0</exact></acceleration>
    </initialState>
    <trajectory>
      <state>
        <position><point><x>12</x><y>2</y></point></position>
        <orientation><exact>0</exact></orientation>
        <time><exact>1</exact></time>
        <velocity><exact>20</exact></velocity>
      </state>
      <state>
        <position><point><x>14</x><y>2</y></point></position>
        <orientation><intervalStart>-0.01</intervalStart><intervalEnd>0.01</intervalEnd></orientation>
        <time><exact>2</exact></time>
        <velocity><exact>20</exact></velocity>
      </state>
    </trajectory>
  </dynamicObstacle>
  <planningProblem id="100">
    <initialState>
      <position><point><x>0</x><y>6</y></point></position>
      <velocity><exact>25</exact></velocity>
      <orientation><exact>0</exact></orientation>
      <yawRate><exact>0</exact></yawRate>
      <slipAngle><exact>0</exact></slipAngle>
      <time><exact>0</exact></time>
    </initialState>
    <goalState>
      <position>
        <rectangle>
          <length>20</length><width>4</width><orientation>0.03</orientation>
          <center><x>180</x><y>3</y></center>
        </rectangle>
      </position>
      <time><intervalStart>40</intervalStart><intervalEnd>80</intervalEnd></time>
      <velocity><intervalStart>20</intervalStart><intervalEnd>30</intervalEnd></velocity>
    </goalState>
  </planningProblem>
</commonRoad>
"#;

#[test]
fn a_2020a_scenario_imports_and_joins() {
    let sc = commonroad::parse(V2020A).unwrap();
    assert_eq!(sc.version, Version::V2020a);
    assert_eq!(sc.benchmark_id, "ZAM_Test-1_1_T-1");
    assert_eq!(sc.lanelets.len(), 3);
    assert_eq!(sc.obstacles.len(), 2);
    let st = &sc.obstacles[0];
    assert_eq!(
        (st.id, st.role, st.kind.as_str()),
        (20, ObstacleRole::Static, "parkedVehicle")
    );
    assert!(st.trajectory.is_empty());
    let dy = &sc.obstacles[1];
    assert_eq!(
        (dy.id, dy.role, dy.trajectory.len()),
        (21, ObstacleRole::Dynamic, 2)
    );
    assert_eq!(
        dy.trajectory[1].orientation,
        Some(Value::Interval(-0.01, 0.01))
    );
    assert_eq!(dy.initial.acceleration, Some(Value::Exact(0.0)));
    let g = &sc.planning_problems[0].goals[0];
    assert_eq!(g.time, (40, 80));
    assert_eq!(g.velocity, Some((20.0, 30.0)));
    let Some(Position::Shapes(shapes)) = &g.position else {
        panic!("a goal shape")
    };
    assert!(shapes[0].contains([185.0, 3.5]));
    assert!(!shapes[0].contains([195.0, 3.0]));
    // What was set aside is said.
    let notes = sc.notes.join("\n");
    for word in [
        "location",
        "scenarioTags",
        "lineMarking",
        "laneletType",
        "trafficSign 10",
        "trafficSignRef",
    ] {
        assert!(notes.contains(word), "{word} not in {notes}");
    }
    let net = commonroad::join(&sc).unwrap();
    assert_eq!(net.roads.len(), 1);
    let jr = &net.roads[0];
    assert_eq!(jr.reference_lanelets, vec![1, 3]);
    assert_eq!(jr.lane_of(1), Some(0));
    assert_eq!(jr.lane_of(3), Some(0));
    assert_eq!(jr.lane_of(2), Some(1));
    let road = &jr.road;
    // Lane 1 ends at x = 100; lane 0 goes on to 200 along the bend.
    assert_eq!(road.lanes_at(50.0).count(), 2);
    let f = road.to_frenet([150.0, 2.5]);
    assert_eq!(road.lanes_at(f.s).collect::<Vec<_>>(), vec![0]);
    assert_eq!(road.lane_at(f.s, f.d), Some(0));
    let f = road.to_frenet([50.0, 6.0]);
    assert_eq!(road.lane_at(f.s, f.d), Some(1));
}

fn element_error(xml: &str) -> (String, u32, String) {
    match commonroad::parse(xml) {
        Err(CommonRoadError::Element {
            element,
            line,
            message,
        }) => (element, line, message),
        other => panic!("expected an element error, got {other:?}"),
    }
}

fn line_of(xml: &str, needle: &str) -> u32 {
    xml.lines().position(|l| l.contains(needle)).unwrap() as u32 + 1
}

#[test]
fn malformed_xml_is_an_error() {
    let bad = V2020A.replace("</lanelet>\n  <lanelet id=\"2\">", "\n  <lanelet id=\"2\">");
    let e = commonroad::parse(&bad).unwrap_err();
    assert!(matches!(e, CommonRoadError::Xml(_)), "{e}");
    assert!(e.to_string().contains("not well-formed XML"), "{e}");
    let e = commonroad::parse("").unwrap_err();
    assert!(matches!(e, CommonRoadError::Xml(_)), "{e}");
    let e = Scenario::load(&data("no-such-file.xml")).unwrap_err();
    assert!(e.to_string().contains("no-such-file.xml"), "{e}");
}

#[test]
fn unknown_elements_are_named_with_their_id_and_line() {
    let bad = V2020A.replace(
        "<laneletType>highway</laneletType>\n    <trafficSignRef",
        "<laneWidth>4</laneWidth>\n    <trafficSignRef",
    );
    let (el, line, msg) = element_error(&bad);
    assert_eq!(el, "lanelet 1 > laneWidth");
    assert_eq!(line, line_of(&bad, "<laneWidth>"));
    assert!(msg.contains("unknown element <laneWidth>"), "{msg}");
    let bad = V2020A.replace(
        "  <trafficSign id=\"10\">",
        "  <weather>rain</weather>\n  <trafficSign id=\"10\">",
    );
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "commonRoad > weather");
    assert!(msg.contains("unknown element <weather>"), "{msg}");
    let bad = V2020A.replace("<velocity><exact>20</exact></velocity>\n      <acceleration>", "<velocity><exact>20</exact></velocity>\n      <jerk><exact>0</exact></jerk>\n      <acceleration>");
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "dynamicObstacle 21 > initialState > jerk");
    assert!(msg.contains("not supported"), "{msg}");
    // Unsupported but known: a traffic light, an occupancy set, a stop line.
    let bad = V2020A.replace(
        "  <trafficSign id=\"10\">",
        "  <trafficLight id=\"11\"><cycle/></trafficLight>\n  <trafficSign id=\"10\">",
    );
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "trafficLight 11");
    assert!(msg.contains("not supported"), "{msg}");
    let bad = V2020A.replace("<trajectory>", "<occupancySet/><trajectory>");
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "dynamicObstacle 21 > occupancySet");
    assert!(msg.contains("not supported"), "{msg}");
    let bad = V2020A.replace("commonRoadVersion=\"2020a\"", "commonRoadVersion=\"2017a\"");
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "commonRoad");
    assert!(msg.contains("2017a"), "{msg}");
}

#[test]
fn a_lanelet_with_one_bound_is_named() {
    let start = V2020A
        .find("    <rightBound>\n      <point><x>0</x><y>4</y>")
        .unwrap();
    let end = start + V2020A[start..].find("</rightBound>\n").unwrap() + "</rightBound>\n".len();
    let bad = format!("{}{}", &V2020A[..start], &V2020A[end..]);
    let (el, line, msg) = element_error(&bad);
    assert_eq!(el, "lanelet 2");
    assert_eq!(line, line_of(&bad, "<lanelet id=\"2\">"));
    assert!(msg.contains("has no <rightBound>"), "{msg}");
    // A bound of one point, and bounds that do not pair up.
    let bad = V2020A.replacen("      <point><x>100</x><y>8</y></point>\n", "", 1);
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "lanelet 2 > leftBound");
    assert!(msg.contains("at least 2 points"), "{msg}");
    let bad = V2020A.replacen("      <point><x>150</x><y>4.5</y></point>\n", "", 1);
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "lanelet 3");
    assert!(
        msg.contains("leftBound has 2 points and rightBound 3"),
        "{msg}"
    );
    // A number that is not one.
    let bad = V2020A.replacen("<x>100</x><y>8</y>", "<x>1OO</x><y>8</y>", 1);
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "lanelet 2 > leftBound > point[1] > x");
    assert!(msg.contains("\"1OO\" is not a number"), "{msg}");
    // A reference to a lanelet that does not exist.
    let bad = V2020A.replace("<successor ref=\"3\"/>", "<successor ref=\"4\"/>");
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "lanelet 1 > successor");
    assert!(msg.contains("lanelet 4, which does not exist"), "{msg}");
}

#[test]
fn an_obstacle_without_a_shape_is_named() {
    let bad = V2020A.replace(
        "    <shape><rectangle><length>4.8</length><width>1.9</width></rectangle></shape>\n",
        "",
    );
    let (el, line, msg) = element_error(&bad);
    assert_eq!(el, "dynamicObstacle 21");
    assert_eq!(line, line_of(&bad, "<dynamicObstacle id=\"21\">"));
    assert!(msg.contains("has no <shape>"), "{msg}");
    let bad = V2020A.replace(
        "<rectangle><length>4.8</length><width>1.9</width></rectangle>",
        "<circle><radius>1.5</radius></circle>",
    );
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "dynamicObstacle 21 > shape");
    assert!(msg.contains("only one <rectangle>"), "{msg}");
    // Two obstacles with one id: the second is named, at its line.
    let bad = V2020A.replace("<dynamicObstacle id=\"21\">", "<dynamicObstacle id=\"20\">");
    let (el, line, msg) = element_error(&bad);
    assert_eq!(el, "obstacle 20");
    assert_eq!(line, line_of(&bad, "<dynamicObstacle id=\"20\">"));
    assert!(msg.contains("used twice"), "{msg}");
    // 2018b: an obstacle without a role, one without a trajectory.
    let us = text("USA_US101-3_3_T-1.xml");
    let bad = us.replacen("    <role>dynamic</role>\n", "", 1);
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "obstacle 363");
    assert!(msg.contains("has no <role>"), "{msg}");
    let start = us.find("<obstacle id=\"363\">").unwrap();
    let t0 = start + us[start..].find("    <trajectory>").unwrap();
    let t1 = t0 + us[t0..].find("</trajectory>\n").unwrap() + "</trajectory>\n".len();
    let bad = format!("{}{}", &us[..t0], &us[t1..]);
    let (el, _, msg) = element_error(&bad);
    assert_eq!(el, "obstacle 363");
    assert!(msg.contains("needs a <trajectory>"), "{msg}");
}

#[test]
fn a_lane_that_tapers_to_nothing_ends_where_it_has_width() {
    // Lanelet 2's right bound runs from y = 4 up to its left bound at y = 8: a merge.
    let start = V2020A.find("<lanelet id=\"2\">").unwrap();
    let r = start
        + V2020A[start..]
            .find("<point><x>100</x><y>4</y></point>")
            .unwrap();
    let xml = format!(
        "{}<point><x>100</x><y>8</y></point>{}",
        &V2020A[..r],
        &V2020A[r + "<point><x>100</x><y>4</y></point>".len()..]
    );
    let sc = commonroad::parse(&xml).unwrap();
    let net = commonroad::join(&sc).unwrap();
    let road = &net.roads[0].road;
    let lane = &road.lanes()[1];
    // It ends exactly where it is 0.1 m wide: in the world, where 4 − 0.04·x = 0.1, x = 97.5,
    // up to the reference line's bend towards lanelet 3 (centimetres).
    let end = road.to_world(iaplan::road::Frenet {
        s: lane.end,
        d: lane.center_at(lane.end),
    });
    println!(
        "tapering lane ends at station {:.4}, x = {:.4}",
        lane.end, end[0]
    );
    assert!((lane.width_at(lane.end) - 0.1).abs() < 1e-9);
    assert!((end[0] - 97.5).abs() < 0.05, "{end:?}");
    assert!(lane.samples.iter().all(|x| x.width >= 0.1 - 1e-12));
    // Crossed bounds inside a lane are still an error naming the lanelet.
    let xml = V2020A.replace(
        "<point><x>150</x><y>4.5</y></point>",
        "<point><x>150</x><y>-1</y></point>",
    );
    let e = commonroad::join(&commonroad::parse(&xml).unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("lanelet 3: its left bound is not left of its right bound"),
        "{e}"
    );
}
