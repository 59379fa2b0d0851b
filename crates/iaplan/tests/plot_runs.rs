//! The closed-loop figures (paper Fig. 13 and 14), the timing figure (Fig. 15) and the per-seed
//! distributions, drawn from synthetic data: every file is written, the SVGs carry the title and
//! the labels, the PNGs decode at the documented size and show a drawing, and bad input is an
//! error naming the field.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use iaplan::plot::{
    write_bench_figure, write_distributions, write_run_figures, BenchSeries, Distribution,
    PlotError, RunFigure, RunSeries,
};

const TITLE: &str = "E2 seed 7: dense two-lane traffic";

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("iaplan-runs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn done(dir: &Path) {
    if std::env::var_os("IAPLAN_KEEP_PLOTS").is_none() {
        std::fs::remove_dir_all(dir).unwrap();
    } else {
        eprintln!("figures kept in {}", dir.display());
    }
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

fn names(written: &[PathBuf]) -> Vec<String> {
    written
        .iter()
        .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
        .collect()
}

/// Checks an SVG/PNG pair: the SVG is whole and holds every `text`, the PNG has `size` and more
/// than 50 colours.
fn check_pair(svg: &Path, png: &Path, size: (u32, u32), texts: &[&str]) {
    let text = std::fs::read_to_string(svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", svg.display());
    assert!(text.trim_end().ends_with("</svg>"), "{}", svg.display());
    for t in texts {
        // The SVG backend escapes text.
        let escaped = t
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        assert!(text.contains(&escaped), "{}: no {t:?}", svg.display());
    }
    let (w, h, colours) = decode(png);
    assert_eq!((w, h), size, "{}", png.display());
    assert!(colours > 50, "{}: only {colours} colours", png.display());
}

/// Lateral position of a smooth lane change from `from` to `to` over [t0, t0 + 4 s].
fn lane_change(t: f64, t0: f64, from: f64, to: f64) -> f64 {
    let s = ((t - t0) / 4.0).clamp(0.0, 1.0);
    from + (to - from) * s * s * (3.0 - 2.0 * s)
}

/// A run sampled every 0.1 s for `duration`: lateral position and target lane from `lane_at`,
/// speed from `speed_at`, x integrated.
fn run(
    label: &str,
    duration: f64,
    lane_at: impl Fn(f64) -> (f64, usize),
    speed_at: impl Fn(f64) -> f64,
) -> RunSeries {
    let n = (duration / 0.1).round() as usize;
    let mut r = RunSeries {
        label: label.into(),
        t: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        speed: Vec::new(),
        behaviour: Vec::new(),
    };
    let mut x = 0.0;
    for k in 0..=n {
        let t = k as f64 * 0.1;
        let (y, lane) = lane_at(t);
        let v = speed_at(t);
        r.t.push(t);
        r.x.push(x);
        r.y.push(y);
        r.speed.push(v);
        r.behaviour.push(lane.to_string());
        x += v * 0.1;
    }
    r
}

/// Two runs on a two-lane road (right lane y = 2, left lane y = 6): one changes right at 8 s and
/// back left at 25 s; the other hesitates (target 0, 1, 0) before changing right at 12 s.
fn runs() -> RunFigure {
    let ia = run(
        "IA planner",
        40.0,
        |t| {
            let y = lane_change(t, 25.0, lane_change(t, 8.0, 6.0, 2.0), 6.0);
            (y, if (8.0..25.0).contains(&t) { 0 } else { 1 })
        },
        |t| 25.0 + 5.0 * (1.0 - (-t / 6.0).exp()) - 2.0 * (-(t - 10.0).powi(2) / 4.0).exp(),
    );
    let werling = run(
        "Werling + MPDM",
        37.3,
        |t| {
            let lane = if (10.0..10.8).contains(&t) || t >= 12.0 {
                0
            } else {
                1
            };
            (lane_change(t, 12.0, 6.0, 2.0), lane)
        },
        |t| 25.0 + 3.5 * (1.0 - (-t / 9.0).exp()) - 3.0 * (-(t - 12.0).powi(2) / 6.0).exp(),
    );
    RunFigure {
        title: TITLE.into(),
        lane_centres: vec![2.0, 6.0],
        road_y: (0.0, 8.0),
        runs: vec![ia, werling],
        shape: None,
    }
}

#[test]
fn writes_fig13_and_fig14() {
    let dir = temp_dir("runs");
    let fig = runs();
    let written = write_run_figures(&dir, &fig).unwrap();
    assert_eq!(
        names(&written),
        [
            "fig13_lanes.svg",
            "fig13_lanes.png",
            "fig14_speed.svg",
            "fig14_speed.png"
        ]
    );
    check_pair(
        &written[0],
        &written[1],
        (1600, 556 + 76 * 2),
        &[
            TITLE,
            "IA planner",
            "Werling + MPDM",
            "right lane",
            "left lane",
            "x [m]",
            "y [m]",
            "0 (right lane)",
            "1 (left lane)",
        ],
    );
    check_pair(
        &written[2],
        &written[3],
        (1200, 700),
        &[
            TITLE,
            "IA planner",
            "Werling + MPDM",
            "t [s]",
            "speed [m/s]",
            "end 37.3 s",
        ],
    );
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 4);
    done(&dir);
}

#[test]
fn many_lanes_and_named_policies_still_draw() {
    let mut fig = runs();
    fig.lane_centres = vec![1.75, 5.25, 8.75];
    fig.road_y = (0.0, 10.5);
    for (i, r) in fig.runs.iter_mut().enumerate() {
        for (k, b) in r.behaviour.iter_mut().enumerate() {
            *b = ["keep lane", "change left", "change right", "follow"][(k / 60 + i) % 4].into();
        }
    }
    fig.runs.push(RunSeries {
        label: String::new(),
        ..fig.runs[0].clone()
    });
    let dir = temp_dir("lanes3");
    let written = write_run_figures(&dir, &fig).unwrap();
    check_pair(
        &written[0],
        &written[1],
        (1600, 556 + 76 * 3),
        &["lane 0", "lane 2", "keep lane", "follow", "run 2"],
    );
    done(&dir);
}

/// A solver whose median grows linearly from `p50_0` ms at no obstacles, with heavier tails.
fn solver(name: &str, p50_0: f64, per_obstacle: f64) -> BenchSeries {
    let obstacles: Vec<f64> = (0..=12).step_by(2).map(f64::from).collect();
    let p50: Vec<f64> = obstacles.iter().map(|n| p50_0 + per_obstacle * n).collect();
    BenchSeries {
        solver: name.into(),
        p95_ms: p50.iter().map(|v| 1.6 * v).collect(),
        p99_ms: p50.iter().map(|v| 2.2 * v).collect(),
        max_ms: p50.iter().map(|v| 3.0 * v).collect(),
        obstacles,
        p50_ms: p50,
    }
}

#[test]
fn writes_fig15_on_a_log_axis_across_decades() {
    let dir = temp_dir("bench");
    // 0.5 ms … 3000 ms: a log axis.
    let series = [
        solver("IA planner", 0.5, 0.12),
        solver("IPOPT", 250.0, 65.0),
    ];
    assert!(series[1].max_ms.iter().any(|&v| v > 2900.0));
    let written = write_bench_figure(&dir, TITLE, &series).unwrap();
    assert_eq!(names(&written), ["fig15_timing.svg", "fig15_timing.png"]);
    check_pair(
        &written[0],
        &written[1],
        (1200, 800),
        &[
            TITLE,
            "IA planner",
            "IPOPT",
            "1 ms",
            "obstacles in range",
            "[ms] (log scale)",
            "1000",
            "p95",
        ],
    );
    done(&dir);

    // Within two decades: linear.
    let dir = temp_dir("bench-linear");
    let written = write_bench_figure(&dir, TITLE, &[solver("IA planner", 0.5, 0.12)]).unwrap();
    let svg = std::fs::read_to_string(&written[0]).unwrap();
    assert!(svg.contains("per cycle [ms]") && !svg.contains("log scale"));
    check_pair(&written[0], &written[1], (1200, 800), &["1 ms"]);
    done(&dir);
}

/// Deterministic values in [0, 1).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn distributions() -> Vec<Distribution> {
    let metric = |name: &str, seed: u64, centres: [f64; 2], spread: f64, whole: bool| {
        let mut u = uniform(seed);
        Distribution {
            metric: name.into(),
            planners: ["IA planner", "Werling + MPDM"]
                .iter()
                .zip(centres)
                .map(|(p, c)| {
                    let values = (0..20)
                        .map(|_| {
                            let v = c + spread * (u() + u() + u() - 1.5);
                            if whole {
                                v.round().max(0.0)
                            } else {
                                v
                            }
                        })
                        .collect();
                    (p.to_string(), values)
                })
                .collect(),
        }
    };
    vec![
        metric("travel time [s]", 1, [41.0, 44.5], 4.0, false),
        metric("mean speed [m/s]", 2, [27.2, 25.1], 2.0, false),
        metric("lane changes", 3, [2.0, 3.5], 3.0, true),
        metric("RMS jerk [m/s³]", 4, [0.6, 1.1], 0.5, false),
    ]
}

#[test]
fn writes_the_distributions() {
    let dir = temp_dir("dist");
    let dists = distributions();
    let written = write_distributions(&dir, TITLE, &dists).unwrap();
    assert_eq!(names(&written), ["distributions.svg", "distributions.png"]);
    check_pair(
        &written[0],
        &written[1],
        (1390, 856),
        &[
            TITLE,
            "travel time [s]",
            "mean speed [m/s]",
            "lane changes",
            "RMS jerk [m/s³]",
            "IA planner",
            "Werling + MPDM",
            "n = 20",
        ],
    );
    // The same input draws the same picture.
    let first = std::fs::read(&written[1]).unwrap();
    write_distributions(&dir, TITLE, &dists).unwrap();
    assert_eq!(std::fs::read(&written[1]).unwrap(), first);
    done(&dir);
}

fn field_of(err: PlotError, dir: &Path) -> String {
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
fn bad_runs_are_named() {
    let dir = temp_dir("bad-runs");
    let bad = |fig: &RunFigure| field_of(write_run_figures(&dir, fig).unwrap_err(), &dir);

    let mut fig = runs();
    fig.runs.clear();
    assert_eq!(bad(&fig), "runs");

    let mut fig = runs();
    fig.runs[1].x.pop();
    assert_eq!(bad(&fig), "runs[1].x");

    let mut fig = runs();
    fig.runs[0].speed[5] = f64::NAN;
    assert_eq!(bad(&fig), "runs[0].speed[5]");

    let mut fig = runs();
    fig.runs[0].behaviour.push("1".into());
    assert_eq!(bad(&fig), "runs[0].behaviour");

    let mut fig = runs();
    fig.runs[1].t[3] = -1.0;
    assert_eq!(bad(&fig), "runs[1].t[3]");

    let mut fig = runs();
    let r = &mut fig.runs[0];
    for v in [&mut r.t, &mut r.x, &mut r.y, &mut r.speed] {
        v.clear();
    }
    r.behaviour.clear();
    assert_eq!(bad(&fig), "runs[0].t");

    let mut fig = runs();
    fig.road_y = (8.0, 8.0);
    assert_eq!(bad(&fig), "road_y");
}

#[test]
fn bad_benchmarks_are_named() {
    let dir = temp_dir("bad-bench");
    let bad = |s: &[BenchSeries]| field_of(write_bench_figure(&dir, TITLE, s).unwrap_err(), &dir);
    assert_eq!(bad(&[]), "series");

    let mut s = vec![solver("a", 0.5, 0.1), solver("b", 200.0, 50.0)];
    s[1].p95_ms.pop();
    assert_eq!(bad(&s), "series[1].p95_ms");

    let mut s = vec![solver("a", 0.5, 0.1)];
    s[0].p50_ms[2] = f64::NAN;
    assert_eq!(bad(&s), "series[0].p50_ms[2]");

    let mut s = vec![solver("a", 0.5, 0.1)];
    s[0].max_ms[4] = 0.1;
    assert_eq!(bad(&s), "series[0].max_ms[4]");

    let mut s = vec![solver("a", 0.5, 0.1)];
    s[0].obstacles[1] = f64::INFINITY;
    assert_eq!(bad(&s), "series[0].obstacles[1]");
}

#[test]
fn bad_distributions_are_named() {
    let dir = temp_dir("bad-dist");
    let bad = |d: &[Distribution]| field_of(write_distributions(&dir, TITLE, d).unwrap_err(), &dir);
    assert_eq!(bad(&[]), "dists");

    let mut d = distributions();
    d[1].planners[0].1[3] = f64::NAN;
    assert_eq!(bad(&d), "dists[1].planners[0].1[3]");

    let mut d = distributions();
    d[2].planners.clear();
    assert_eq!(bad(&d), "dists[2].planners");

    let mut d = distributions();
    d[0].planners[1].1.clear();
    assert_eq!(bad(&d), "dists[0].planners[1].1");
}

#[test]
fn single_samples_and_equal_values_still_draw() {
    let mut fig = runs();
    for r in &mut fig.runs {
        r.t.truncate(1);
        r.x.truncate(1);
        r.y.truncate(1);
        r.speed.truncate(1);
        r.behaviour.truncate(1);
    }
    let dir = temp_dir("single");
    assert_eq!(write_run_figures(&dir, &fig).unwrap().len(), 4);
    let flat = BenchSeries {
        solver: "flat".into(),
        obstacles: vec![3.0],
        p50_ms: vec![0.0],
        p95_ms: vec![0.0],
        p99_ms: vec![0.0],
        max_ms: vec![0.0],
    };
    assert_eq!(write_bench_figure(&dir, TITLE, &[flat]).unwrap().len(), 2);
    let d = Distribution {
        metric: "lane changes".into(),
        planners: vec![("only".into(), vec![2.0; 5])],
    };
    assert_eq!(write_distributions(&dir, TITLE, &[d]).unwrap().len(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
}
