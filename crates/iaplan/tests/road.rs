//! The road model (SPEC §14): reference lines, projection round trips, curvature continuity,
//! lanes, route demands, the written form and named errors for bad input.
//!
//! The figures quoted in the README and ARCHITECTURE print with
//! `cargo test --release -p iaplan --test road -- --nocapture`.

use iaplan::road::spec::RoadGeometrySpec;
use iaplan::road::{builtin, Frenet, Lane, ReferenceLine, Road, RoadError, RouteDemand};

/// Points every `step` metres of a straight from `a` heading `th`, then an arc of radius `r`
/// turning by `turn` (left if positive) sampled every `arc_step` radians, then a straight.
fn straight_arc_straight(
    lead: f64,
    r: f64,
    turn: f64,
    arc_step: f64,
    tail: f64,
    step: f64,
) -> Vec<[f64; 2]> {
    let mut pts = Vec::new();
    let n_lead = (lead / step).round() as usize;
    for i in 0..n_lead {
        pts.push([i as f64 * step, 0.0]);
    }
    let sign = turn.signum();
    let n_arc = (turn.abs() / arc_step).round() as usize;
    // Centre at (lead, sign·r).
    for i in 0..=n_arc {
        let a = turn.abs() * i as f64 / n_arc as f64;
        pts.push([lead + r * a.sin(), sign * r * (1.0 - a.cos())]);
    }
    let end = pts[pts.len() - 1];
    let th = turn;
    let n_tail = (tail / step).round() as usize;
    for i in 1..=n_tail {
        let t = i as f64 * step;
        pts.push([end[0] + t * th.cos(), end[1] + t * th.sin()]);
    }
    pts
}

fn bend_400() -> ReferenceLine {
    ReferenceLine::through(&straight_arc_straight(
        200.0,
        400.0,
        std::f64::consts::FRAC_PI_2,
        10.0 / 400.0,
        200.0,
        10.0,
    ))
    .unwrap()
}

fn hairpin_30() -> ReferenceLine {
    ReferenceLine::through(&straight_arc_straight(
        100.0,
        30.0,
        std::f64::consts::PI,
        5f64.to_radians(),
        100.0,
        5.0,
    ))
    .unwrap()
}

/// Largest world → (s, d) → world and (s, d) → world → (s, d) errors over a grid of stations
/// from 20 m before the start to 20 m past the end and offsets in `[-d_max, d_max]`.
fn round_trip(line: &ReferenceLine, d_max: f64) -> (f64, f64, usize) {
    let len = line.length();
    let mut worst_world: f64 = 0.0;
    let mut worst_frenet: f64 = 0.0;
    let mut n = 0;
    let ns = 1500;
    for i in 0..=ns {
        // An irrational-ish step so the grid does not sit on the knots.
        let s = -20.0 + (len + 40.0) * (i as f64 / ns as f64) + 0.123_456 * ((i * 7) % 5) as f64;
        for j in 0..=16 {
            let d = -d_max + 2.0 * d_max * j as f64 / 16.0;
            let w = line.to_world(Frenet { s, d });
            let f = line.to_frenet(w);
            let w2 = line.to_world(f);
            worst_frenet = worst_frenet.max((f.s - s).hypot(f.d - d));
            worst_world = worst_world.max((w2[0] - w[0]).hypot(w2[1] - w[1]));
            n += 1;
        }
    }
    (worst_world, worst_frenet, n)
}

#[test]
fn todays_straight_road_maps_s_to_x_and_d_to_y_exactly() {
    let road = Road::two_lane();
    assert!(road.reference().is_straight());
    let old = iaplan::scene::Road::two_lane();
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..20_000 {
        let x = -500.0 + 4000.0 * next();
        let y = -3.0 + 14.0 * next();
        let f = road.to_frenet([x, y]);
        assert_eq!((f.s.to_bits(), f.d.to_bits()), (x.to_bits(), y.to_bits()));
        let w = road.to_world(Frenet { s: x, d: y });
        assert_eq!((w[0].to_bits(), w[1].to_bits()), (x.to_bits(), y.to_bits()));
        let p = road.reference().point(x);
        assert_eq!((p.x, p.y, p.heading, p.curvature), (x, 0.0, 0.0, 0.0));
        assert_eq!(
            road.nearest_lane(x, y),
            Some(old.nearest_lane(y)),
            "y = {y}"
        );
        let edges = old.edges();
        assert_eq!(road.edges_at(x), Some((edges.y_min, edges.y_max)));
    }
    for (k, l) in road.lanes().iter().enumerate() {
        assert_eq!(l.center_at(1234.5), old.lanes[k].center);
        assert_eq!(l.width_at(1234.5), old.lanes[k].width);
    }
    assert_eq!(road.lane_at(10.0, 1.0), Some(0));
    assert_eq!(road.lane_at(10.0, 4.0), Some(0)); // the shared edge: the right lane
    assert_eq!(road.lane_at(10.0, 7.9), Some(1));
    assert_eq!(road.lane_at(10.0, 8.1), None);
}

#[test]
fn the_same_straight_road_written_without_a_reference() {
    let spec: RoadGeometrySpec =
        toml::from_str("lanes = [{ center = 2.0, width = 4.0 }, { center = 6.0, width = 4.0 }]")
            .unwrap();
    let (road, route) = spec.build("road", 3000.0).unwrap();
    assert_eq!(road, Road::two_lane());
    assert_eq!(route, None);
    // Collinear points make the same closed-form straight line.
    let spec: RoadGeometrySpec = toml::from_str(
        "reference = [[0.0, 0.0], [1000.0, 0.0], [3000.0, 0.0]]\n\
         lanes = [{ center = 2.0, width = 4.0 }, { center = 6.0, width = 4.0 }]",
    )
    .unwrap();
    let (road, _) = spec.build("road", 0.0).unwrap();
    assert_eq!(road, Road::two_lane());
}

#[test]
fn round_trips_under_a_millimetre() {
    let tilted = ReferenceLine::through(&[[10.0, -5.0], [400.0, 150.0]]).unwrap();
    let bend = bend_400();
    let hairpin = hairpin_30();
    let curved = builtin::e2_curved();
    for (name, line, d_max) in [
        ("straight, tilted", &tilted, 12.0),
        ("400 m bend", &bend, 12.0),
        ("30 m hairpin", &hairpin, 10.0),
        ("e2-curved", curved.reference(), 10.0),
    ] {
        let (world, frenet, n) = round_trip(line, d_max);
        println!(
            "round trip {name}: {n} points, |d| <= {d_max} m: world->(s,d)->world max {world:.2e} m, (s,d)->world->(s,d) max {frenet:.2e} m"
        );
        assert!(world < 1e-3, "{name}: {world}");
        assert!(frenet < 1e-3, "{name}: {frenet}");
    }
    // At and within rounding of the knots, where a foot point sits between two cubic pieces.
    for line in [&bend, &hairpin, curved.reference()] {
        let mut worst: f64 = 0.0;
        for &k in line.knot_stations().iter() {
            for ds in [-1e-6, -1e-9, 0.0, 1e-9, 1e-6] {
                for d in [-7.0, 0.0, 5.0] {
                    let f = line.to_frenet(line.to_world(Frenet { s: k + ds, d }));
                    worst = worst.max((f.s - k - ds).hypot(f.d - d));
                }
            }
        }
        println!("round trip at the knots: max {worst:.2e} m");
        assert!(worst < 1e-9, "{worst}");
    }
    for road in [builtin::e2_3lane(), builtin::exit().0] {
        let (world, frenet, _) = round_trip(road.reference(), 14.0);
        assert!(world < 1e-9 && frenet < 1e-9);
    }
}

#[test]
fn the_hairpin_projects_to_the_right_leg() {
    let line = hairpin_30();
    // A point 5 m left of the outbound leg is 55 m from the return leg. (Near the arc the
    // spline through the straight's points is not exactly straight: 1e-4 m, not rounding.)
    let f = line.to_frenet([50.0, 5.0]);
    assert!(
        (f.s - 50.0).abs() < 1e-4 && (f.d - 5.0).abs() < 1e-4,
        "{f:?}"
    );
    // The return leg runs along -x at y = 60: a point at y = 57 is 3 m to its left.
    let f = line.to_frenet([50.0, 57.0]);
    let s_expected = 100.0 + std::f64::consts::PI * 30.0 + 50.0;
    assert!((f.s - s_expected).abs() < 0.05, "{f:?}");
    assert!((f.d - 3.0).abs() < 1e-3, "{f:?}");
    // At the apex: the centre of the semicircle is (100, 30); (130 - 4, 30) is 4 m inside.
    let f = line.to_frenet([126.0, 30.0]);
    assert!((f.d - 4.0).abs() < 5e-3, "{f:?}");
}

#[test]
fn the_ends_extend_along_their_tangents() {
    let line = bend_400();
    let len = line.length();
    // Past the end: the last straight heads +y from x ≈ 600.
    let end = line.point(len);
    for (s, d) in [
        (-15.0, 3.0),
        (-1.0, -7.0),
        (len + 0.5, 2.0),
        (len + 25.0, -6.0),
    ] {
        let w = line.to_world(Frenet { s, d });
        let f = line.to_frenet(w);
        assert!(
            (f.s - s).abs() < 1e-9 && (f.d - d).abs() < 1e-9,
            "{s} {d} {f:?}"
        );
    }
    assert!((end.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(line.point(len + 10.0).curvature, 0.0);
}

#[test]
fn stations_are_arc_length() {
    // Chord sums over 1 cm steps converge to the arc length (error ~ h²κ²/24 relative).
    for line in [bend_400(), hairpin_30()] {
        let len = line.length();
        let n = (len / 0.01) as usize;
        let mut acc = 0.0;
        let mut prev = line.point(0.0);
        let mut worst_unit: f64 = 0.0;
        for i in 1..=n {
            let p = line.point(len * i as f64 / n as f64);
            let ds = len / n as f64;
            let chord = (p.x - prev.x).hypot(p.y - prev.y);
            worst_unit = worst_unit.max((chord / ds - 1.0).abs());
            acc += chord;
            prev = p;
        }
        println!(
            "arc length {len:.6} m, chord sum {acc:.6} m, worst |dr/ds| - 1 = {worst_unit:.1e}"
        );
        assert!((acc - len).abs() < 1e-5 * len.max(1.0), "{acc} vs {len}");
        assert!(worst_unit < 1e-6);
    }
    // The hairpin: 200 m of straight and half a circle of 30 m, up to the spline's own
    // deviation from the circle.
    let len = hairpin_30().length();
    let exact = 200.0 + std::f64::consts::PI * 30.0;
    println!("hairpin length {len:.6} m, of the sampled geometry {exact:.6} m");
    assert!((len - exact).abs() < 0.01);
}

/// Largest jump of curvature and heading across the knots, and the curvature's largest
/// deviation from `expected` on stations where it is known.
fn continuity(line: &ReferenceLine) -> (f64, f64, f64) {
    let eps = 1e-7;
    let mut dk: f64 = 0.0;
    let mut dth: f64 = 0.0;
    let mut dk_ds: f64 = 0.0;
    let knots = line.knot_stations();
    for &s in &knots[1..knots.len() - 1] {
        let a = line.point(s - eps);
        let b = line.point(s + eps);
        dk = dk.max((b.curvature - a.curvature).abs());
        dth = dth.max((b.heading - a.heading).abs());
        dk_ds = dk_ds.max(a.dcurvature.abs()).max(b.dcurvature.abs());
    }
    (dk, dth, dk_ds)
}

#[test]
fn curvature_is_continuous_and_right() {
    for (name, line) in [
        ("400 m bend", bend_400()),
        ("30 m hairpin", hairpin_30()),
        ("e2-curved", builtin::e2_curved().reference().clone()),
    ] {
        let (dk, dth, dk_ds) = continuity(&line);
        println!(
            "{name}: largest curvature jump across a knot {dk:.1e} 1/m, heading jump {dth:.1e} rad (|dκ/ds| up to {dk_ds:.1e})"
        );
        // Across ±1e-7 m a continuous curvature moves by at most 2e-7·|dκ/ds|.
        assert!(dk <= 2e-7 * dk_ds + 1e-9, "{name}: {dk}");
        assert!(dth < 1e-7, "{name}: {dth}");
    }
    // Known answers: mid-arc curvature of the sampled circles.
    let bend = bend_400();
    let mid = 200.0 + 400.0 * std::f64::consts::FRAC_PI_4;
    let k = bend.point(mid).curvature;
    println!("400 m bend: curvature mid-arc {k:.8} (1/400 = 0.0025)");
    assert!((k - 1.0 / 400.0).abs() < 1e-6 / 400.0 * 100.0);
    let hair = hairpin_30();
    let k = hair.point(100.0 + 15.0 * std::f64::consts::PI).curvature;
    println!("hairpin: curvature mid-arc {k:.6} (1/30 = 0.033333)");
    assert!((k - 1.0 / 30.0).abs() < 1e-3 / 30.0);
    // A right turn has negative curvature.
    let right =
        ReferenceLine::through(&straight_arc_straight(50.0, 100.0, -1.0, 0.05, 50.0, 5.0)).unwrap();
    assert!(right.point(50.0 + 50.0).curvature < -0.009);
}

#[test]
fn e2_curved_has_its_bends() {
    let road = builtin::e2_curved();
    let line = road.reference();
    let mut k_max: f64 = 0.0;
    let mut worst_rel: f64 = 0.0;
    let mut s = 0.0;
    while s <= line.length() {
        let k = line.point(s).curvature;
        k_max = k_max.max(k.abs());
        let want = builtin::e2_curved_curvature(s);
        // Away from the profile's corners (where its dκ/ds jumps) the spline follows it.
        worst_rel = worst_rel.max((k - want).abs() * 400.0);
        s += 1.0;
    }
    println!(
        "e2-curved: length {:.3} m, smallest radius {:.2} m, largest |κ - κ_profile|·400 m = {worst_rel:.2e}",
        line.length(),
        1.0 / k_max
    );
    assert!((line.length() - builtin::LENGTH).abs() < 0.01);
    assert!(1.0 / k_max > 399.6 && 1.0 / k_max < 400.4);
    assert!(worst_rel < 1e-3);
    assert_eq!(road.lanes().len(), 2);
}

#[test]
fn three_lanes_and_the_exit() {
    let r = builtin::e2_3lane();
    assert_eq!(r.lanes_at(100.0).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(r.edges_at(100.0), Some((0.0, 12.0)));
    let (road, route) = builtin::exit();
    road.check_route(&route).unwrap();
    assert_eq!(route.lane, 0);
    assert_eq!(route.by_station, 2500.0);
    assert_eq!(road.lanes_at(2600.0).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(road.lanes_at(2800.0).collect::<Vec<_>>(), vec![1, 2]);
    assert_eq!(road.edges_at(2800.0), Some((4.0, 12.0)));
    assert_eq!(road.lane_at(2800.0, 2.0), None);
    let late = RouteDemand {
        lane: 0,
        by_station: 2900.0,
    };
    let e = road.check_route(&late).unwrap_err().to_string();
    assert!(e.contains("route.by_station") && e.contains("2700"), "{e}");
}

fn field_of(e: RoadError) -> (String, String) {
    let msg = e.to_string();
    let RoadError::Invalid { field, .. } = e;
    (field, msg)
}

#[test]
fn degenerate_reference_lines_are_named() {
    let cases: Vec<(Vec<[f64; 2]>, &str, &str)> = vec![
        (vec![], "reference", "at least two points"),
        (vec![[1.0, 2.0]], "reference", "at least two points"),
        (
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [20.0, 1.0]],
            "reference[2]",
            "repeats reference[1]",
        ),
        (
            vec![[0.0, 0.0], [f64::NAN, 0.0], [20.0, 1.0]],
            "reference[1]",
            "finite",
        ),
        (
            vec![[0.0, 0.0], [10.0, f64::INFINITY]],
            "reference[1]",
            "finite",
        ),
        (
            vec![[0.0, 0.0], [10.0, 0.0], [5.0, 1.0]],
            "reference[2]",
            "turns back",
        ),
        (
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]],
            "reference[2]",
            "turns back",
        ),
    ];
    for (pts, field, words) in cases {
        let (f, msg) = field_of(ReferenceLine::through(&pts).unwrap_err());
        assert_eq!(f, field, "{msg}");
        assert!(msg.contains(words), "{msg}");
    }
    // The file's prefix is kept.
    let spec: RoadGeometrySpec = toml::from_str(
        "reference = [[0.0, 0.0], [0.0, 0.0]]\nlanes = [{ center = 0.0, width = 4.0 }]",
    )
    .unwrap();
    let (f, msg) = field_of(spec.build("road", 100.0).unwrap_err());
    assert_eq!(f, "road.reference[1]", "{msg}");
}

#[test]
fn bad_lanes_and_routes_are_named() {
    let line = || ReferenceLine::along_x(100.0);
    let cases: Vec<(Vec<Lane>, &str, &str)> = vec![
        (vec![], "lanes", "at least one lane"),
        (
            vec![Lane::constant(2.0, f64::NAN)],
            "lanes[0].samples[0].width",
            "(0, 20)",
        ),
        (
            vec![Lane::constant(f64::NAN, 3.0)],
            "lanes[0].samples[0].center",
            "finite",
        ),
        (
            vec![Lane::constant(6.0, 4.0), Lane::constant(2.0, 4.0)],
            "lanes[1].center",
            "left of lane 0",
        ),
        (
            vec![Lane {
                start: 50.0,
                end: 50.0,
                ..Lane::constant(2.0, 4.0)
            }],
            "lanes[0].end",
            "after the lane's start",
        ),
    ];
    for (lanes, field, words) in cases {
        let (f, msg) = field_of(Road::new(line(), lanes).unwrap_err());
        assert_eq!(f, field, "{msg}");
        assert!(msg.contains(words), "{msg}");
    }
    // A lane past the centre of the 30 m hairpin.
    let (f, msg) = field_of(Road::new(hairpin_30(), vec![Lane::constant(26.0, 4.0)]).unwrap_err());
    assert_eq!(f, "lanes[0]", "{msg}");
    assert!(
        msg.contains("radius is") && msg.contains("within 80 %"),
        "{msg}"
    );
    // Lanes that do not overlap in station may share an offset; those that do must not.
    Road::new(
        line(),
        vec![
            Lane {
                end: 40.0,
                ..Lane::constant(2.0, 4.0)
            },
            Lane {
                start: 40.5,
                ..Lane::constant(2.0, 4.0)
            },
        ],
    )
    .unwrap();
    // Written form: unknown keys and bad routes.
    let e =
        toml::from_str::<RoadGeometrySpec>("lanes = [{ center = 2.0, width = 4.0, offset = 1.0 }]")
            .unwrap_err()
            .to_string();
    assert!(e.contains("offset"), "{e}");
    let spec: RoadGeometrySpec =
        toml::from_str("lanes = [{ center = 2.0, width = 4.0 }, { center = 6.0, width = 30.0 }]")
            .unwrap();
    let (f, msg) = field_of(spec.build("road", 100.0).unwrap_err());
    assert_eq!(f, "road.lanes[1].width", "{msg}");
    let spec: RoadGeometrySpec = toml::from_str(
        "lanes = [{ center = 2.0, width = 4.0 }]\nroute = { lane = 1, by_station = 50.0 }",
    )
    .unwrap();
    let (f, msg) = field_of(spec.build("road", 100.0).unwrap_err());
    assert_eq!(f, "road.route.lane", "{msg}");
    let (f, msg) = field_of(spec.build("road", -5.0).unwrap_err());
    assert_eq!(f, "road.length", "{msg}");
}

#[test]
fn a_written_curved_road_with_lanes_that_end() {
    let spec: RoadGeometrySpec = toml::from_str(
        r#"
reference = [[0.0, 0.0], [200.0, 0.0], [400.0, 20.0], [600.0, 60.0]]
lanes = [
  { center = -2.0, width = 4.0, end = 450.0 },
  { center = 2.0, width = 4.0 },
  { center = 6.0, width = 4.0, start = 100.0 },
]
route = { lane = 0, by_station = 300.0 }
"#,
    )
    .unwrap();
    let (road, route) = spec.build("road", 0.0).unwrap();
    assert!(!road.reference().is_straight());
    assert_eq!(route.unwrap().lane, 0);
    assert_eq!(road.lanes_at(50.0).collect::<Vec<_>>(), vec![0, 1]);
    assert_eq!(road.lanes_at(300.0).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(road.lanes_at(500.0).collect::<Vec<_>>(), vec![1, 2]);
    // A point 2 m right of the line at its third point is in lane 0.
    let p = road.reference().point(road.reference().knot_stations()[2]);
    let f = road.to_frenet([p.x + 2.0 * p.heading.sin(), p.y - 2.0 * p.heading.cos()]);
    assert!((f.d + 2.0).abs() < 1e-9, "{f:?}");
    assert_eq!(road.lane_at(f.s, f.d), Some(0));
    // Round-trips through serde unchanged.
    let back: RoadGeometrySpec = toml::from_str(&toml::to_string(&spec).unwrap()).unwrap();
    assert_eq!(back, spec);
}

#[test]
fn the_hinted_projection_agrees_with_the_global_one() {
    for line in [
        bend_400(),
        hairpin_30(),
        builtin::e2_curved().reference().clone(),
    ] {
        let len = line.length();
        let mut worst: f64 = 0.0;
        for i in 0..=2000 {
            let s = -10.0 + (len + 20.0) * i as f64 / 2000.0;
            let d = -8.0 + 16.0 * ((i * 37) % 100) as f64 / 100.0;
            let w = line.to_world(Frenet { s, d });
            let global = line.to_frenet(w);
            // Hints off by up to ±4 m, windows of 10 m.
            let hint = s + 4.0 * (((i * 13) % 9) as f64 / 4.0 - 1.0);
            let near = line.to_frenet_near(w, hint, 10.0);
            worst = worst
                .max((near.s - global.s).abs())
                .max((near.d - global.d).abs());
        }
        println!("hinted projection: largest difference to the global one {worst:.1e} m");
        assert!(worst < 1e-9, "{worst}");
    }
}

#[test]
fn the_request_form_in_json() {
    // The §10 request's road with the optional reference and lane stations.
    let spec: RoadGeometrySpec = serde_json::from_str(
        r#"{"reference": [[0, 0], [100, 0], [200, 10]],
            "lanes": [{"center": 2, "width": 4}, {"center": 6, "width": 4, "end": 150}]}"#,
    )
    .unwrap();
    let (road, route) = spec.build("road", 0.0).unwrap();
    assert_eq!(road.lanes().len(), 2);
    assert_eq!(road.lanes()[1].end, 150.0);
    assert_eq!(route, None);
    // Without a reference: today's request, today's road.
    let spec: RoadGeometrySpec = serde_json::from_str(
        r#"{"lanes": [{"center": 2.0, "width": 4.0}, {"center": 6.0, "width": 4.0}]}"#,
    )
    .unwrap();
    assert_eq!(spec.build("road", 3000.0).unwrap().0, Road::two_lane());
    // One point is named with the request's field.
    let spec: RoadGeometrySpec =
        serde_json::from_str(r#"{"reference": [[0, 0]], "lanes": [{"center": 2, "width": 4}]}"#)
            .unwrap();
    let (f, msg) = field_of(spec.build("road", 0.0).unwrap_err());
    assert_eq!(f, "road.reference", "{msg}");
    assert!(msg.contains("at least two points"), "{msg}");
}

#[test]
fn seeded_random_lines_round_trip_or_fail_with_a_name() {
    // 200 random polylines: 3–40 points 2–25 m apart, turning up to ±35° per point, one in
    // ten points up to ±100° (which a reference line must refuse beyond 90°).
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut built, mut refused) = (0, 0);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let n = 3 + (next() * 38.0) as usize;
        let mut pts = vec![[100.0 * next(), -100.0 * next()]];
        let mut th = std::f64::consts::TAU * next();
        for _ in 1..n {
            let turn = if next() < 0.1 { 100f64 } else { 35.0 };
            th += (next() - 0.5) * turn.to_radians() * 2.0;
            let step = 2.0 + 23.0 * next();
            let p = pts[pts.len() - 1];
            pts.push([p[0] + step * th.cos(), p[1] + step * th.sin()]);
        }
        let line = match ReferenceLine::through(&pts) {
            Ok(l) => l,
            Err(e) => {
                let RoadError::Invalid { field, .. } = &e;
                assert!(field.starts_with("reference["), "{e}");
                refused += 1;
                continue;
            }
        };
        built += 1;
        let len = line.length();
        let mut k_max: f64 = 1e-9;
        for i in 0..=(len as usize) {
            k_max = k_max.max(line.point(i as f64).curvature.abs());
        }
        // Offsets well inside the smallest radius, where the foot point is unique.
        let d_max = (0.3 / k_max).min(8.0);
        for i in 0..=400 {
            let s = len * i as f64 / 400.0;
            for d in [-d_max, -0.5 * d_max, 0.0, 0.5 * d_max, d_max] {
                let w = line.to_world(Frenet { s, d });
                let f = line.to_frenet(w);
                let w2 = line.to_world(f);
                worst = worst.max((w2[0] - w[0]).hypot(w2[1] - w[1]));
            }
        }
    }
    println!("random lines: {built} built, {refused} refused with a named point; world round trip max {worst:.1e} m");
    assert!(built > 100 && refused > 0);
    assert!(worst < 1e-6, "{worst}");
}
