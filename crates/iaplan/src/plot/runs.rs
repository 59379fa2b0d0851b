//! Closed-loop runs of several planners, after the paper's Fig. 13 (lateral position along the
//! road, with each run's behaviour as a band of states) and Fig. 14 (speed over time).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::road::{MarkingKind, RoadShape};
use super::style::{
    chart, draw_road, legend, min_max, padded, seconds, series_colour, text_style, DrawResult,
    Marker, Swatch, AXIS_DESC_SIZE, LEGEND_SIZE, LEGEND_WIDTH, MARKERS, NOTE_SIZE, STATES,
    TITLE_SIZE,
};
use super::style::{MARKING, ROAD};
use super::FONT_FAMILY;
use super::{
    finite, invalid, prepare, validate_road, validate_series, write_svg_png, Drawing, PlotError,
};

/// One closed-loop run of one planner, sampled every 0.1 s.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSeries {
    /// Planner name drawn in the legends, e.g. `"IA planner"` or `"Werling + MPDM"`.
    pub label: String,
    /// Sample times \[s\], non-decreasing.
    pub t: Vec<f64>,
    /// Position along the road \[m\] at each sample.
    pub x: Vec<f64>,
    /// Lateral position \[m\] at each sample.
    pub y: Vec<f64>,
    /// Speed \[m/s\] at each sample.
    pub speed: Vec<f64>,
    /// Behaviour per sample, e.g. the target lane index the planner was steering to (or a policy
    /// name); drawn as state bands.
    pub behaviour: Vec<String>,
}

/// Everything Fig. 13 and Fig. 14 show: the road and the runs on it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFigure {
    /// Scenario title drawn on both figures.
    pub title: String,
    /// Lateral positions of the lane centres \[m\].
    pub lane_centres: Vec<f64>,
    /// Lateral positions of the two road edges \[m\].
    pub road_y: (f64, f64),
    /// The runs, one line each.
    pub runs: Vec<RunSeries>,
    /// A road along a reference line (SPEC §14): then `lane_centres` and `road_y` are
    /// offsets from that line, the runs' `x` and `y` their station and offset, Fig. 13 draws
    /// the road's markings in road coordinates, and [`write_run_figures`] also writes
    /// `road_world`, the road and the runs in the world. `None`: the straight road along +x.
    pub shape: Option<RoadShape>,
}

/// Pixel width of Fig. 13 and the size of Fig. 14.
const LANES_WIDTH: u32 = 1600;
const SPEED_SIZE: (u32, u32) = (1200, 700);
/// Heights in Fig. 13: title, the x–y chart, and each run's behaviour strip (the last one also
/// carries the x tick labels).
const TITLE_HEIGHT: u32 = 50;
const LANES_HEIGHT: u32 = 430;
const STRIP_HEIGHT: u32 = 76;
const STRIP_AXIS: u32 = 56;
/// Width of the y tick-label area in both charts of Fig. 13 (equal, so their x axes line up).
const Y_AREA: u32 = 72;
/// Size of the top view of a road along a reference line, and the height of its whole-road
/// panel.
const WORLD_SIZE: (u32, u32) = (1600, 1060);
const WORLD_FULL_HEIGHT: u32 = 430;
/// Grey for decision marks.
const DECISION: RGBColor = RGBColor(40, 40, 40);

/// Pixel size of Fig. 13 for `runs` runs: 1600 × (556 + 76 · runs).
fn lanes_size(runs: usize) -> (u32, u32) {
    (
        LANES_WIDTH,
        TITLE_HEIGHT + LANES_HEIGHT + STRIP_HEIGHT * runs as u32 + STRIP_AXIS + 20,
    )
}

/// Writes `fig13_lanes` (lateral position along the road with a behaviour strip per run) and
/// `fig14_speed` (speed over time), each as `.svg` and `.png`, into `dir` (created if missing).
/// Returns the four paths in that order (SVG before PNG).
///
/// Fig. 13 is 1600 × (556 + 76 · runs) pixels, Fig. 14 1200 × 700. With a
/// [`shape`](RunFigure::shape), also `road_world` (1600 × 1060: the whole road and a detail,
/// in the world, each at one scale for x and y), six paths.
pub fn write_run_figures(dir: &Path, fig: &RunFigure) -> Result<Vec<PathBuf>, PlotError> {
    validate(fig)?;
    prepare(dir)?;
    let mut written = Vec::with_capacity(6);
    write_svg_png(
        dir,
        "fig13_lanes",
        lanes_size(fig.runs.len()),
        &Lanes(fig),
        &mut written,
    )?;
    write_svg_png(dir, "fig14_speed", SPEED_SIZE, &Speed(fig), &mut written)?;
    if let Some(shape) = &fig.shape {
        write_svg_png(
            dir,
            "road_world",
            WORLD_SIZE,
            &World(fig, shape),
            &mut written,
        )?;
    }
    Ok(written)
}

/// The shape's markings and paths: finite, at least two points each, a path per run with a
/// point per sample, and an ordered detail window.
fn validate_shape(fig: &RunFigure, shape: &RoadShape) -> Result<(), PlotError> {
    for (frame, marks) in [("frenet", &shape.frenet), ("world", &shape.world)] {
        for (i, m) in marks.iter().enumerate() {
            if m.points.len() < 2 {
                return Err(invalid(
                    format!("shape.{frame}[{i}].points"),
                    format!("{} points", m.points.len()),
                    "needs at least two points",
                ));
            }
            for (k, p) in m.points.iter().enumerate() {
                for (j, &v) in p.iter().enumerate() {
                    finite(|| format!("shape.{frame}[{i}].points[{k}][{j}]"), v)?;
                }
            }
        }
    }
    if shape.paths.len() != fig.runs.len() {
        return Err(invalid(
            "shape.paths",
            format!("{} paths", shape.paths.len()),
            &format!("needs one per run ({})", fig.runs.len()),
        ));
    }
    for (i, (path, run)) in shape.paths.iter().zip(&fig.runs).enumerate() {
        if path.len() != run.t.len() {
            return Err(invalid(
                format!("shape.paths[{i}]"),
                format!("{} points", path.len()),
                &format!("needs one per sample of runs[{i}] ({})", run.t.len()),
            ));
        }
        for (k, p) in path.iter().enumerate() {
            for (j, &v) in p.iter().enumerate() {
                finite(|| format!("shape.paths[{i}][{k}][{j}]"), v)?;
            }
        }
    }
    let [x0, x1, y0, y1] = shape.detail;
    for (j, v) in shape.detail.iter().enumerate() {
        finite(|| format!("shape.detail[{j}]"), *v)?;
    }
    if !(x0 < x1 && y0 < y1) {
        return Err(invalid(
            "shape.detail",
            format!("{:?}", shape.detail),
            "needs x_lo < x_hi and y_lo < y_hi",
        ));
    }
    Ok(())
}

/// Checks every field the figures use; the first problem found is returned.
fn validate(fig: &RunFigure) -> Result<(), PlotError> {
    validate_road(&fig.lane_centres, fig.road_y)?;
    if fig.runs.is_empty() {
        return Err(invalid("runs", "[] (0 runs)", "needs at least one run"));
    }
    for (i, run) in fig.runs.iter().enumerate() {
        let name = format!("runs[{i}]");
        let n = run.t.len();
        if n == 0 {
            return Err(invalid(
                format!("{name}.t"),
                "[] (0 samples)",
                "needs at least one sample",
            ));
        }
        validate_series(&format!("{name}.t"), &run.t, n, "one per sample")?;
        for k in 1..n {
            if run.t[k] < run.t[k - 1] {
                return Err(invalid(
                    format!("{name}.t[{k}]"),
                    run.t[k],
                    &format!("must not be below {name}.t[{}] = {}", k - 1, run.t[k - 1]),
                ));
            }
        }
        let what = format!("one per sample of {name}.t");
        for (field, values) in [("x", &run.x), ("y", &run.y), ("speed", &run.speed)] {
            validate_series(&format!("{name}.{field}"), values, n, &what)?;
        }
        if run.behaviour.len() != n {
            return Err(invalid(
                format!("{name}.behaviour"),
                format!("{} values", run.behaviour.len()),
                &format!("needs {n} ({what})"),
            ));
        }
    }
    if let Some(shape) = &fig.shape {
        validate_shape(fig, shape)?;
    }
    Ok(())
}

/// Legend label of run i.
fn run_label(fig: &RunFigure, i: usize) -> String {
    let label = &fig.runs[i].label;
    if label.is_empty() {
        format!("run {i}")
    } else {
        label.clone()
    }
}

/// The lane names, lowest y first: "right lane" and "left lane" for two lanes, else "lane i".
fn lane_names(n: usize) -> Vec<String> {
    if n == 2 {
        vec!["right lane".into(), "left lane".into()]
    } else {
        (0..n).map(|i| format!("lane {i}")).collect()
    }
}

/// The distinct behaviour states over all runs: numerically sorted when every state is a
/// number (lane indices), otherwise in order of first appearance.
fn states(fig: &RunFigure) -> Vec<String> {
    let mut states: Vec<String> = Vec::new();
    for s in fig.runs.iter().flat_map(|r| &r.behaviour) {
        if !states.contains(s) {
            states.push(s.clone());
        }
    }
    let numbers: Option<Vec<f64>> = states.iter().map(|s| s.trim().parse().ok()).collect();
    if let Some(numbers) = numbers {
        let mut pairs: Vec<(f64, String)> = numbers.into_iter().zip(states).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        states = pairs.into_iter().map(|p| p.1).collect();
    }
    states
}

/// Legend label of a state: a lane index also names its lane.
fn state_label(state: &str, lanes: &[String]) -> String {
    match state.trim().parse::<usize>() {
        Ok(i) if i < lanes.len() => format!("{state} ({})", lanes[i]),
        _ => state.to_string(),
    }
}

fn state_colour(i: usize) -> RGBColor {
    STATES[i % STATES.len()]
}

/// Each stretch of equal behaviour as (first sample, one past the last sample).
fn stretches(behaviour: &[String]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..=behaviour.len() {
        if k == behaviour.len() || behaviour[k] != behaviour[start] {
            out.push((start, k));
            start = k;
        }
    }
    out
}

/// The x range of Fig. 13: from 0 (or below, if a run starts there) to the largest x.
fn x_range(fig: &RunFigure) -> (f64, f64) {
    let (lo, hi) = min_max(fig.runs.iter().flat_map(|r| r.x.iter().copied()));
    let lo = lo.min(0.0);
    (lo, hi.max(lo + 1.0))
}

struct Lanes<'a>(&'a RunFigure);

impl Drawing for Lanes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        lanes(root, self.0)
    }
}

/// Fig. 13: y over x per run, and under it each run's behaviour as coloured stretches over x.
fn lanes<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &RunFigure) -> DrawResult<DB> {
    let body = root.titled(
        &format!(
            "{} — lateral position and behaviour along the road",
            fig.title
        ),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let (w, _) = body.dim_in_pixel();
    let (left, right) = body.split_horizontally(w as i32 - LEGEND_WIDTH);
    let (top, strips) = left.split_vertically(LANES_HEIGHT);
    let (top_legend, strip_legend) = right.split_vertically(LANES_HEIGHT);

    let x = x_range(fig);
    let (y_lo, y_hi) = min_max(
        fig.runs
            .iter()
            .flat_map(|r| r.y.iter().copied())
            .chain([fig.road_y.0, fig.road_y.1]),
    );
    let y = (y_lo - 0.8, y_hi + 0.8);
    let (x_desc, y_desc, coord) = match fig.shape {
        None => ("x [m]", "y [m]", "y"),
        Some(_) => ("station s [m]", "offset d [m]", "d"),
    };
    let mut c = chart(&top, x, y, x_desc, y_desc, Y_AREA, false)?;

    // Road, edges, dashed lines between lanes, faint dotted centres and the lane names.
    let centres = match &fig.shape {
        None => draw_road(&mut c, x, fig.road_y, &fig.lane_centres)?,
        Some(shape) => {
            draw_markings(&mut c, &shape.frenet, 1.0)?;
            let mut v = fig.lane_centres.clone();
            v.sort_by(f64::total_cmp);
            v
        }
    };
    let names = lane_names(centres.len());
    let name_style =
        text_style(NOTE_SIZE, Pos::new(HPos::Right, VPos::Bottom)).color(&RGBColor(90, 90, 90));
    for (centre, name) in centres.iter().zip(&names) {
        if fig.shape.is_none() {
            c.draw_series(DashedLineSeries::new(
                [(x.0, *centre), (x.1, *centre)],
                2,
                6,
                RGBColor(180, 180, 180).stroke_width(1),
            ))?;
        }
        c.draw_series(std::iter::once(
            EmptyElement::at((x.1, *centre))
                + Text::new(
                    format!("{name} ({coord} = {centre} m)"),
                    (-8, -4),
                    name_style.clone(),
                ),
        ))?;
    }

    // One line per run, with a hollow circle where its behaviour changes.
    for (i, run) in fig.runs.iter().enumerate() {
        let colour = series_colour(i);
        c.draw_series(LineSeries::new(
            run.x.iter().copied().zip(run.y.iter().copied()),
            colour.stroke_width(3),
        ))?;
        for &(start, _) in stretches(&run.behaviour).iter().skip(1) {
            c.draw_series(std::iter::once(Circle::new(
                (run.x[start], run.y[start]),
                7,
                colour.stroke_width(3),
            )))?;
        }
    }
    let entries: Vec<(Swatch, String)> = (0..fig.runs.len())
        .map(|i| (Swatch::Line(series_colour(i)), run_label(fig, i)))
        .collect();
    legend(
        &top_legend,
        40,
        &entries,
        &["○ behaviour changes".to_string()],
    )?;

    // The behaviour strips, one per run, sharing the x axis of the chart above.
    let states = states(fig);
    let n_runs = fig.runs.len();
    for (i, run) in fig.runs.iter().enumerate() {
        let last = i + 1 == n_runs;
        let y0 = (i as u32 * STRIP_HEIGHT) as i32;
        let height = STRIP_HEIGHT + if last { STRIP_AXIS } else { 0 };
        let (_, rest) = strips.split_vertically(y0);
        let (strip, _) = rest.split_vertically(height);
        let mut s = ChartBuilder::on(&strip)
            .margin_top(30)
            .margin_right(16)
            .margin_left(8)
            .margin_bottom(6)
            .x_label_area_size(if last { STRIP_AXIS } else { 0 })
            .y_label_area_size(Y_AREA)
            .build_cartesian_2d(x.0..x.1, 0.0..1.0)?;
        if last {
            s.configure_mesh()
                .disable_mesh()
                .disable_y_axis()
                .x_desc(x_desc)
                .axis_desc_style((FONT_FAMILY, AXIS_DESC_SIZE))
                .label_style((FONT_FAMILY, super::style::TICK_SIZE))
                .x_labels(12)
                .x_label_formatter(&super::style::tick)
                .draw()?;
        }
        for (start, end) in stretches(&run.behaviour) {
            let state = states.iter().position(|s| *s == run.behaviour[start]);
            let colour = state_colour(state.unwrap_or(0));
            let x_end = run.x[end.min(run.x.len() - 1)];
            s.draw_series(std::iter::once(Rectangle::new(
                [(run.x[start], 0.0), (x_end, 1.0)],
                colour.filled(),
            )))?;
            if start > 0 {
                s.draw_series(LineSeries::new(
                    [(run.x[start], 0.0), (run.x[start], 1.0)],
                    DECISION.stroke_width(2),
                ))?;
            }
        }
        s.draw_series(std::iter::once(Rectangle::new(
            [(x.0, 0.0), (x.1, 1.0)],
            RGBColor(120, 120, 120).stroke_width(1),
        )))?;
        // The run's label, just above its strip.
        let (px, py) = s.backend_coord(&(x.0, 1.0));
        let (bx, by) = strip.get_base_pixel();
        strip.draw(&Text::new(
            format!("{} — behaviour", run_label(fig, i)),
            (px - bx + 4, py - by - 4),
            text_style(LEGEND_SIZE, Pos::new(HPos::Left, VPos::Bottom)).color(&series_colour(i)),
        ))?;
    }
    strip_legend.draw(&Text::new(
        "behaviour state",
        (10, 24),
        text_style(AXIS_DESC_SIZE, Pos::new(HPos::Left, VPos::Center)),
    ))?;
    let entries: Vec<(Swatch, String)> = states
        .iter()
        .enumerate()
        .map(|(i, s)| (Swatch::Box(state_colour(i)), state_label(s, &names)))
        .collect();
    legend(
        &strip_legend,
        56,
        &entries,
        &["black ticks: decisions".to_string()],
    )
}

/// Draws a road's markings on `chart`: surfaces filled, edges solid, lines between lanes
/// dashed, lane centres faint and dotted; `scale` widens the dashes (pixels per dash).
fn draw_markings<DB: DrawingBackend>(
    c: &mut super::style::Chart<'_, DB>,
    marks: &[super::road::Marking],
    scale: f64,
) -> DrawResult<DB> {
    let (xr, yr) = (c.x_range(), c.y_range());
    let window = [xr.start, xr.end, yr.start, yr.end];
    for m in marks.iter().filter(|m| m.kind == MarkingKind::Surface) {
        // The polygon is the right edge forward and the left edge back: drawn as the
        // quadrilaterals between consecutive stations that lie in the window.
        let p = &m.points;
        let n = p.len() / 2;
        for i in 0..n.saturating_sub(1) {
            let quad = [p[i], p[i + 1], p[2 * n - 2 - i], p[2 * n - 1 - i]];
            if quad.iter().all(|q| inside(*q, window)) {
                c.draw_series(std::iter::once(Polygon::new(
                    quad.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>(),
                    ROAD.filled(),
                )))?;
            }
        }
    }
    let dash = (14.0 * scale).round() as u32;
    let gap = (10.0 * scale).round() as u32;
    for m in marks {
        for seg in clip(&m.points, window) {
            match m.kind {
                MarkingKind::Surface => {}
                MarkingKind::Edge => {
                    c.draw_series(LineSeries::new(seg, BLACK.stroke_width(2)))?;
                }
                MarkingKind::Divider => {
                    c.draw_series(DashedLineSeries::new(
                        seg,
                        dash,
                        gap,
                        MARKING.stroke_width(2),
                    ))?;
                }
                MarkingKind::Centre => {
                    c.draw_series(DashedLineSeries::new(
                        seg,
                        2,
                        6,
                        RGBColor(180, 180, 180).stroke_width(1),
                    ))?;
                }
            }
        }
    }
    Ok(())
}

/// Whether `p` lies in `[x_lo, x_hi] × [y_lo, y_hi]`.
fn inside(p: [f64; 2], [x0, x1, y0, y1]: [f64; 4]) -> bool {
    (x0..=x1).contains(&p[0]) && (y0..=y1).contains(&p[1])
}

/// The stretches of a polyline whose points lie in `window` (plotters draws points outside
/// a chart's ranges on its border).
fn clip(points: &[[f64; 2]], window: [f64; 4]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut open = false;
    for &p in points {
        if inside(p, window) {
            if !open {
                out.push(Vec::new());
                open = true;
            }
            if let Some(seg) = out.last_mut() {
                seg.push((p[0], p[1]));
            }
        } else {
            open = false;
        }
    }
    out.retain(|s| s.len() >= 2);
    out
}

/// `[lo, hi]` ranges around `window` (`[x_lo, x_hi, y_lo, y_hi]`) widened so that a metre is
/// as long along x as along y on a `w` × `h` pixel plot.
fn equal_scale(window: [f64; 4], w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let [x0, x1, y0, y1] = window;
    let (dx, dy) = ((x1 - x0).max(1.0), (y1 - y0).max(1.0));
    let per_px = (dx / w).max(dy / h);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    (
        (cx - 0.5 * per_px * w, cx + 0.5 * per_px * w),
        (cy - 0.5 * per_px * h, cy + 0.5 * per_px * h),
    )
}

struct World<'a>(&'a RunFigure, &'a RoadShape);

impl Drawing for World<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        world(root, self.0, self.1)
    }
}

/// The road and the runs in the world: the whole road above, the detail below, each with one
/// scale for x and y.
fn world<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &RunFigure,
    shape: &RoadShape,
) -> DrawResult<DB> {
    let body = root.titled(
        &format!("{} — the road and the ego in the world", fig.title),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let (w, _) = body.dim_in_pixel();
    let (left, legend_area) = body.split_horizontally(w as i32 - LEGEND_WIDTH);
    let (full, detail) = left.split_vertically(WORLD_FULL_HEIGHT);
    let (x_lo, x_hi, y_lo, y_hi) = shape
        .world
        .iter()
        .flat_map(|m| m.points.iter())
        .chain(shape.paths.iter().flatten())
        .fold(
            (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), p| (a.min(p[0]), b.max(p[0]), c.min(p[1]), d.max(p[1])),
        );
    let pad = 0.02 * (x_hi - x_lo).max(y_hi - y_lo).max(10.0);
    let whole = [x_lo - pad, x_hi + pad, y_lo - pad, y_hi + pad];
    for (area, window, label, scale) in [
        (&full, whole, "the whole road".to_string(), 0.5),
        (&detail, shape.detail, shape.detail_label.clone(), 1.0),
    ] {
        let (pw, ph) = area.dim_in_pixel();
        // The plot inside the margins and tick-label areas of `chart`.
        let (x, y) = equal_scale(
            window,
            f64::from(pw.saturating_sub(72 + 24).max(10)),
            f64::from(ph.saturating_sub(56 + 18 + 34).max(10)),
        );
        let (head, rest) = area.split_vertically(34);
        head.draw(&Text::new(
            label,
            (80, 22),
            text_style(LEGEND_SIZE, Pos::new(HPos::Left, VPos::Center)),
        ))?;
        let mut c = chart(&rest, x, y, "x [m]", "y [m]", 72, true)?;
        draw_markings(&mut c, &shape.world, scale)?;
        let window = [x.0, x.1, y.0, y.1];
        for (i, path) in shape.paths.iter().enumerate() {
            for seg in clip(path, window) {
                c.draw_series(LineSeries::new(
                    seg,
                    series_colour(i).stroke_width(if scale < 1.0 { 2 } else { 3 }),
                ))?;
            }
        }
    }
    let mut entries: Vec<(Swatch, String)> = (0..fig.runs.len())
        .map(|i| (Swatch::Line(series_colour(i)), run_label(fig, i)))
        .collect();
    entries.push((Swatch::Line(BLACK), "road edge".to_string()));
    entries.push((Swatch::Dashed(MARKING), "line between lanes".to_string()));
    legend(
        &legend_area,
        40,
        &entries,
        &[
            "one scale for x and y".to_string(),
            "ego: rectangle centre".to_string(),
        ],
    )
}

struct Speed<'a>(&'a RunFigure);

impl Drawing for Speed<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        speed(root, self.0)
    }
}

/// Fig. 14: speed over time per run, each run's last sample marked.
fn speed<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &RunFigure) -> DrawResult<DB> {
    let body = root.titled(&format!("{} — speed", fig.title), (FONT_FAMILY, TITLE_SIZE))?;
    let (w, _) = body.dim_in_pixel();
    let (plot_area, legend_area) = body.split_horizontally(w as i32 - LEGEND_WIDTH);
    let (t_lo, t_hi) = min_max(fig.runs.iter().flat_map(|r| r.t.iter().copied()));
    let (v_lo, v_hi) = min_max(fig.runs.iter().flat_map(|r| r.speed.iter().copied()));
    let mut c = chart(
        &plot_area,
        (t_lo, t_lo + 1.02 * (t_hi - t_lo).max(0.1)),
        padded(v_lo, v_hi, 0.08, 2.0),
        "t [s]",
        "speed [m/s]",
        72,
        true,
    )?;
    let mut entries = Vec::with_capacity(fig.runs.len());
    for (i, run) in fig.runs.iter().enumerate() {
        let colour = series_colour(i);
        let marker = MARKERS[i % MARKERS.len()];
        c.draw_series(LineSeries::new(
            run.t.iter().copied().zip(run.speed.iter().copied()),
            colour.stroke_width(3),
        ))?;
        let n = run.t.len() - 1;
        let end = (run.t[n], run.speed[n]);
        let at = EmptyElement::at(end);
        match marker {
            Marker::Circle => c.draw_series(std::iter::once(
                at + Circle::new((0, 0), 7, colour.filled()),
            ))?,
            Marker::Triangle => c.draw_series(std::iter::once(
                at + TriangleMarker::new((0, 0), 9, colour.filled()),
            ))?,
            Marker::Square => c.draw_series(std::iter::once(
                at + Rectangle::new([(-6, -6), (6, 6)], colour.filled()),
            ))?,
            Marker::Cross => c.draw_series(std::iter::once(
                at + Cross::new((0, 0), 7, colour.stroke_width(3)),
            ))?,
        };
        c.draw_series(std::iter::once(
            EmptyElement::at(end)
                + Text::new(
                    format!("end {}", seconds(run.t[n])),
                    (-4, -12),
                    text_style(NOTE_SIZE, Pos::new(HPos::Right, VPos::Bottom)).color(&colour),
                ),
        ))?;
        entries.push((Swatch::LineMarker(colour, marker, None), run_label(fig, i)));
    }
    legend(
        &legend_area,
        40,
        &entries,
        &["marker: a run's last sample".to_string()],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn states_of(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn stretches_split_at_each_change() {
        assert_eq!(
            stretches(&states_of(&["1", "1", "0", "0", "0", "1"])),
            [(0, 2), (2, 5), (5, 6)]
        );
        assert_eq!(stretches(&states_of(&["a"])), [(0, 1)]);
        assert!(stretches(&[]).is_empty());
    }

    #[test]
    fn numeric_states_sort_and_lanes_are_named() {
        let run = |b: &[&str]| RunSeries {
            label: String::new(),
            t: vec![0.0; b.len()],
            x: vec![0.0; b.len()],
            y: vec![0.0; b.len()],
            speed: vec![0.0; b.len()],
            behaviour: states_of(b),
        };
        let fig = RunFigure {
            title: String::new(),
            lane_centres: vec![2.0, 6.0],
            road_y: (0.0, 8.0),
            runs: vec![run(&["1", "0"]), run(&["10", "1"])],
            shape: None,
        };
        assert_eq!(states(&fig), ["0", "1", "10"]);
        let lanes = lane_names(2);
        assert_eq!(state_label("0", &lanes), "0 (right lane)");
        assert_eq!(state_label("10", &lanes), "10");
        assert_eq!(lane_names(3), ["lane 0", "lane 1", "lane 2"]);
    }
}
