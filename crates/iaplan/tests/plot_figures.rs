//! The plan figures (paper Fig. 9–11) for a synthetic merge: all six files are written, the SVGs
//! carry the title and every car's label, the PNGs decode at the expected size and show a drawing
//! rather than a blank canvas, and inconsistent input is an error naming the field.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use iaplan::plot::{write_plan_figures, PlanFigure, PlotError, VehicleTrack};

const DT: f64 = 0.5;
const N: usize = 16;
const TITLE: &str = "S1: merge right between car1 and car2";

fn constant_velocity(id: u64, label: &str, x0: f64, y: f64, v: f64) -> VehicleTrack {
    VehicleTrack {
        id,
        label: label.into(),
        length: 4.8,
        width: 1.9,
        poses: (0..=N).map(|k| [x0 + v * DT * k as f64, y, 0.0]).collect(),
    }
}

/// Ego slows from 30 to 24 m/s while moving from the left lane (y = 6) to the right (y = 2),
/// between car1 (ahead) and car2 (behind) in the right lane, with car3 ahead in the left lane.
fn merge() -> PlanFigure {
    let mut speed = Vec::with_capacity(N + 1);
    let mut accel = Vec::with_capacity(N);
    let mut poses = Vec::with_capacity(N + 1);
    let (mut x, mut v) = (0.0, 30.0);
    for k in 0..=N {
        // Smooth lane change over 1.5 s .. 5.5 s.
        let t = k as f64 * DT;
        let s = ((t - 1.5) / 4.0).clamp(0.0, 1.0);
        let blend = s * s * (3.0 - 2.0 * s);
        let y = 6.0 - 4.0 * blend;
        // dy/dt = -4 · 6s(1 - s) · ds/dt, ds/dt = 1/4.
        let dy_dt = -6.0 * s * (1.0 - s);
        let heading = (dy_dt / v).atan();
        poses.push([x, y, heading]);
        speed.push(v);
        if k < N {
            let a = if v > 24.0 + 1e-9 {
                -1.5_f64.max((24.0 - v) / DT)
            } else {
                0.0
            };
            accel.push(a);
            x += v * DT + 0.5 * a * DT * DT;
            v += a * DT;
        }
    }
    PlanFigure {
        title: TITLE.into(),
        dt: DT,
        lane_centres: vec![2.0, 6.0],
        road_y: (0.0, 8.0),
        ego: VehicleTrack {
            id: 0,
            label: "ego".into(),
            length: 4.5,
            width: 1.8,
            poses,
        },
        ego_speed: speed,
        ego_accel: accel,
        accel_limits: (-2.0, 2.0),
        obstacles: vec![
            constant_velocity(1, "car1", 25.0, 2.0, 25.0),
            constant_velocity(2, "car2", -20.0, 2.0, 24.0),
            constant_velocity(3, "car3", 45.0, 6.0, 28.0),
        ],
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("iaplan-plot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Width, height and the number of distinct colours of an 8-bit RGB or RGBA PNG.
fn decode(path: &Path) -> (u32, u32, usize) {
    let bytes = std::fs::read(path).unwrap();
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => panic!("{}: unexpected colour type {other:?}", path.display()),
    };
    let colours: HashSet<&[u8]> = buf[..info.buffer_size()].chunks_exact(channels).collect();
    (info.width, info.height, colours.len())
}

#[test]
fn writes_the_three_figures_as_svg_and_png() {
    let dir = temp_dir("merge");
    let fig = merge();
    let written = write_plan_figures(&dir, &fig).unwrap();
    let names: Vec<_> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
        .collect();
    assert_eq!(
        names,
        [
            "fig9_top_view.svg",
            "fig9_top_view.png",
            "fig10_speed_accel.svg",
            "fig10_speed_accel.png",
            "fig11_distances.svg",
            "fig11_distances.png",
        ]
    );
    let sizes = [(1600, 480), (1200, 800), (1200, 800)];
    for (pair, &(w, h)) in written.chunks(2).zip(&sizes) {
        let svg = std::fs::read_to_string(&pair[0]).unwrap();
        assert!(svg.starts_with("<svg"), "{}", pair[0].display());
        assert!(svg.trim_end().ends_with("</svg>"), "{}", pair[0].display());
        assert!(svg.contains(TITLE), "{}: no title", pair[0].display());
        // Fig. 9 and Fig. 11 name every car (as a text element of its own, not only in the title).
        if !pair[0].ends_with("fig10_speed_accel.svg") {
            for car in &fig.obstacles {
                assert!(
                    svg.contains(&format!(">\n{}", car.label))
                        || svg.contains(&format!(">{}", car.label)),
                    "{}: no label {}",
                    pair[0].display(),
                    car.label
                );
            }
        }
        assert!(svg.contains("[m"), "{}: no axis units", pair[0].display());

        let (pw, ph, colours) = decode(&pair[1]);
        assert_eq!((pw, ph), (w, h), "{}", pair[1].display());
        assert!(
            colours > 50,
            "{}: only {colours} colours",
            pair[1].display()
        );
    }
    // Nothing but the six figures is left in the directory (no temporaries).
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 6);

    // Writing again replaces the files.
    write_plan_figures(&dir, &fig).unwrap();
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 6);
    if std::env::var_os("IAPLAN_KEEP_PLOTS").is_none() {
        std::fs::remove_dir_all(&dir).unwrap();
    } else {
        eprintln!("figures kept in {}", dir.display());
    }
}

fn invalid_field(fig: &PlanFigure) -> String {
    let dir = temp_dir("invalid");
    let err = write_plan_figures(&dir, fig).unwrap_err();
    assert!(!dir.exists(), "nothing is written for invalid input");
    match err {
        PlotError::Invalid { ref field, .. } => {
            assert!(err.to_string().contains(field.as_str()), "{err}");
            field.clone()
        }
        other => panic!("expected an invalid-input error, got {other}"),
    }
}

#[test]
fn inconsistent_input_is_an_error_naming_the_field() {
    let mut fig = merge();
    fig.ego_speed.pop();
    assert_eq!(invalid_field(&fig), "ego_speed");

    let mut fig = merge();
    fig.ego_accel.push(0.0);
    assert_eq!(invalid_field(&fig), "ego_accel");

    let mut fig = merge();
    fig.ego.poses.clear();
    fig.ego_speed.clear();
    fig.ego_accel.clear();
    assert_eq!(invalid_field(&fig), "ego.poses");

    let mut fig = merge();
    fig.ego_speed[3] = f64::NAN;
    assert_eq!(invalid_field(&fig), "ego_speed[3]");

    let mut fig = merge();
    fig.obstacles[1].poses[4][1] = f64::NAN;
    assert_eq!(invalid_field(&fig), "obstacles[1].poses[4][1]");
}

#[test]
fn a_single_pose_plan_still_draws() {
    let mut fig = merge();
    fig.ego.poses.truncate(1);
    fig.ego_speed.truncate(1);
    fig.ego_accel.clear();
    for o in &mut fig.obstacles {
        o.poses.truncate(1);
    }
    let dir = temp_dir("single");
    assert_eq!(write_plan_figures(&dir, &fig).unwrap().len(), 6);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Sixty steps of 0.1 s and a dozen cars: fewer rectangles per track, a tighter legend, and no
/// failure.
#[test]
fn a_long_horizon_with_many_cars_still_draws() {
    let n = 60;
    let dt = 0.1;
    let track = |id: u64, x0: f64, y: f64, v: f64| VehicleTrack {
        id,
        label: format!("car{id}"),
        length: 4.8,
        width: 1.9,
        poses: (0..=n).map(|k| [x0 + v * dt * k as f64, y, 0.0]).collect(),
    };
    let mut fig = merge();
    fig.dt = dt;
    fig.ego = track(0, 0.0, 6.0, 20.0);
    fig.ego.label = "ego".into();
    fig.ego_speed = vec![20.0; n + 1];
    fig.ego_accel = vec![0.0; n];
    fig.obstacles = (1..=12)
        .map(|i| {
            track(
                i,
                -60.0 + 12.0 * i as f64,
                if i % 2 == 0 { 2.0 } else { 6.0 },
                18.0,
            )
        })
        .collect();
    let dir = temp_dir("many");
    assert_eq!(write_plan_figures(&dir, &fig).unwrap().len(), 6);
    if std::env::var_os("IAPLAN_KEEP_PLOTS").is_none() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
