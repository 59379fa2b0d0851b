//! Planning time per cycle against the number of obstacles in range, after the paper's Fig. 15.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::style::{
    chart_with, legend, min_max, padded, series_colour, text_style, tick, Axes, DrawResult, Marker,
    Swatch, BAND_ALPHA, LEGEND_WIDTH, MARKERS, NOTE_SIZE, TITLE_SIZE,
};
use super::{invalid, prepare, validate_series, write_svg_png, Drawing, PlotError, FONT_FAMILY};

/// Planning-time percentiles of one solver per number of obstacles in range.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSeries {
    /// Solver name drawn in the legend, e.g. `"IA planner"` or `"IPOPT"`.
    pub solver: String,
    /// Obstacles in range, one per point.
    pub obstacles: Vec<f64>,
    /// Median planning time per cycle \[ms\], one per point.
    pub p50_ms: Vec<f64>,
    /// 95th percentile \[ms\], at least `p50_ms`.
    pub p95_ms: Vec<f64>,
    /// 99th percentile \[ms\], at least `p95_ms`.
    pub p99_ms: Vec<f64>,
    /// Largest time \[ms\], at least `p99_ms`.
    pub max_ms: Vec<f64>,
}

const SIZE: (u32, u32) = (1200, 800);
/// The y axis turns logarithmic when the largest time exceeds the smallest positive one by
/// more than this factor (two decades).
const LOG_SPAN: f64 = 100.0;
const REFERENCE: RGBColor = RGBColor(60, 60, 60);
const KEY: RGBColor = RGBColor(110, 110, 110);

/// Writes `fig15_timing.svg` and `fig15_timing.png` into `dir` (created if missing): per solver
/// the median time per cycle as a line with markers, shaded up to the 99th percentile, the 95th
/// dashed and the largest as faint circles; a dashed reference line at 1 ms. The y axis is
/// logarithmic when the times span more than two decades, linear otherwise. 1200 × 800 pixels.
pub fn write_bench_figure(
    dir: &Path,
    title: &str,
    series: &[BenchSeries],
) -> Result<Vec<PathBuf>, PlotError> {
    validate(series)?;
    prepare(dir)?;
    let mut written = Vec::with_capacity(2);
    write_svg_png(
        dir,
        "fig15_timing",
        SIZE,
        &Timing { title, series },
        &mut written,
    )?;
    Ok(written)
}

fn validate(series: &[BenchSeries]) -> Result<(), PlotError> {
    if series.is_empty() {
        return Err(invalid(
            "series",
            "[] (0 solvers)",
            "needs at least one solver",
        ));
    }
    for (i, s) in series.iter().enumerate() {
        let name = format!("series[{i}]");
        let n = s.obstacles.len();
        if n == 0 {
            return Err(invalid(
                format!("{name}.obstacles"),
                "[] (0 points)",
                "needs at least one point",
            ));
        }
        validate_series(
            &format!("{name}.obstacles"),
            &s.obstacles,
            n,
            "one per point",
        )?;
        let what = format!("one per value of {name}.obstacles");
        let columns = [
            ("p50_ms", &s.p50_ms),
            ("p95_ms", &s.p95_ms),
            ("p99_ms", &s.p99_ms),
            ("max_ms", &s.max_ms),
        ];
        for (field, values) in columns {
            validate_series(&format!("{name}.{field}"), values, n, &what)?;
            if let Some(k) = values.iter().position(|&v| v < 0.0) {
                return Err(invalid(
                    format!("{name}.{field}[{k}]"),
                    values[k],
                    "must be >= 0",
                ));
            }
        }
        for pair in columns.windows(2) {
            let ((lower, lo), (upper, hi)) = (pair[0], pair[1]);
            if let Some(k) = (0..n).find(|&k| hi[k] < lo[k]) {
                return Err(invalid(
                    format!("{name}.{upper}[{k}]"),
                    hi[k],
                    &format!("must be >= {name}.{lower}[{k}] = {}", lo[k]),
                ));
            }
        }
    }
    Ok(())
}

/// The y scale of the figure.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scale {
    Linear,
    /// log10 of the time, over whole decades `[lo, hi]`.
    Log(i32, i32),
}

impl Scale {
    /// Logarithmic when the positive times (and 1 ms) span more than two decades.
    fn of(series: &[BenchSeries]) -> Scale {
        let values = series
            .iter()
            .flat_map(|s| s.p50_ms.iter().chain(&s.max_ms).copied())
            .filter(|&v| v > 0.0)
            .chain([1.0]);
        let (lo, hi) = min_max(values);
        if hi / lo > LOG_SPAN {
            Scale::Log(lo.log10().floor() as i32, hi.log10().ceil() as i32)
        } else {
            Scale::Linear
        }
    }

    /// Where a time \[ms\] is drawn on the y axis (zero at the bottom of a log axis).
    fn y(self, ms: f64) -> f64 {
        match self {
            Scale::Linear => ms,
            Scale::Log(lo, _) => {
                if ms > 0.0 {
                    ms.log10().max(lo as f64)
                } else {
                    lo as f64
                }
            }
        }
    }
}

/// A time in ms for a tick: `0.01`, `0.5`, `20`, `3000`.
fn ms_label(ms: f64) -> String {
    if ms >= 1.0 {
        format!("{ms:.0}")
    } else {
        let s = format!("{ms:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Labels of a log axis: the decade `10^v` for whole `v`, nothing between.
fn decade_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        ms_label(10f64.powi(v.round() as i32))
    } else {
        String::new()
    }
}

struct Timing<'a> {
    title: &'a str,
    series: &'a [BenchSeries],
}

impl Drawing for Timing<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        timing(root, self.title, self.series)
    }
}

fn timing<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    series: &[BenchSeries],
) -> DrawResult<DB> {
    let body = root.titled(
        &format!("{title} — planning time per cycle"),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let (w, _) = body.dim_in_pixel();
    let (plot_area, legend_area) = body.split_horizontally(w as i32 - LEGEND_WIDTH);

    let (n_lo, n_hi) = min_max(series.iter().flat_map(|s| s.obstacles.iter().copied()));
    let x = padded(n_lo, n_hi, 0.04, 1.0);
    let scale = Scale::of(series);
    let (y, y_desc, y_labels) = match scale {
        Scale::Linear => {
            let (_, hi) = min_max(series.iter().flat_map(|s| s.max_ms.iter().copied()));
            ((0.0, 1.08 * hi.max(1.0)), "planning time per cycle [ms]", 8)
        }
        Scale::Log(lo, hi) => (
            (lo as f64, hi as f64),
            "planning time per cycle [ms] (log scale)",
            (hi - lo + 1) as usize,
        ),
    };
    let y_fmt: &dyn Fn(&f64) -> String = match scale {
        Scale::Linear => &tick,
        Scale::Log(..) => &decade_label,
    };
    let mut c = chart_with(
        &plot_area,
        x,
        y,
        &Axes {
            y_labels,
            y_fmt,
            x_light_lines: false,
            y_light_lines: scale == Scale::Linear,
            ..Axes::new("obstacles in range", y_desc, 80, true)
        },
    )?;

    // A log axis gets its own fine lines at 2·10^k … 9·10^k.
    if let Scale::Log(lo, hi) = scale {
        for decade in lo..hi {
            for m in 2..10 {
                let v = (m as f64 * 10f64.powi(decade)).log10();
                c.draw_series(LineSeries::new(
                    [(x.0, v), (x.1, v)],
                    RGBColor(238, 238, 238).stroke_width(1),
                ))?;
            }
        }
    }

    // The 1 ms reference.
    let one = scale.y(1.0);
    c.draw_series(DashedLineSeries::new(
        [(x.0, one), (x.1, one)],
        12,
        8,
        REFERENCE.stroke_width(2),
    ))?;
    c.draw_series(std::iter::once(
        EmptyElement::at((x.1, one))
            + Text::new(
                "1 ms",
                (-8, -6),
                text_style(NOTE_SIZE + 2, Pos::new(HPos::Right, VPos::Bottom)).color(&REFERENCE),
            ),
    ))?;

    // Bands first, so that every solver's lines stay on top of every band.
    let points = |s: &BenchSeries, v: &[f64]| -> Vec<(f64, f64)> {
        s.obstacles
            .iter()
            .zip(v)
            .map(|(&n, &ms)| (n, scale.y(ms)))
            .collect()
    };
    for (i, s) in series.iter().enumerate() {
        let colour = series_colour(i);
        let mut outline = points(s, &s.p50_ms);
        outline.extend(points(s, &s.p99_ms).into_iter().rev());
        c.draw_series(std::iter::once(Polygon::new(
            outline,
            colour.mix(BAND_ALPHA).filled(),
        )))?;
        // Whiskers from p50 to p99 with a cap at p99.
        for ((&n, &p50), &p99) in s.obstacles.iter().zip(&s.p50_ms).zip(&s.p99_ms) {
            c.draw_series(LineSeries::new(
                [(n, scale.y(p50)), (n, scale.y(p99))],
                colour.mix(0.6).stroke_width(2),
            ))?;
            c.draw_series(std::iter::once(
                EmptyElement::at((n, scale.y(p99)))
                    + PathElement::new(vec![(-6, 0), (6, 0)], colour.mix(0.8).stroke_width(2)),
            ))?;
        }
    }
    let mut entries = Vec::with_capacity(series.len() + 4);
    for (i, s) in series.iter().enumerate() {
        let colour = series_colour(i);
        let marker = MARKERS[i % MARKERS.len()];
        c.draw_series(DashedLineSeries::new(
            points(s, &s.p95_ms),
            8,
            6,
            colour.mix(0.8).stroke_width(2),
        ))?;
        let p50 = points(s, &s.p50_ms);
        c.draw_series(LineSeries::new(p50.iter().copied(), colour.stroke_width(3)))?;
        let at = |p: &(f64, f64)| EmptyElement::at(*p);
        match marker {
            Marker::Circle => c.draw_series(
                p50.iter()
                    .map(|p| at(p) + Circle::new((0, 0), 5, colour.filled())),
            )?,
            Marker::Triangle => c.draw_series(
                p50.iter()
                    .map(|p| at(p) + TriangleMarker::new((0, 0), 7, colour.filled())),
            )?,
            Marker::Square => c.draw_series(
                p50.iter()
                    .map(|p| at(p) + Rectangle::new([(-5, -5), (5, 5)], colour.filled())),
            )?,
            Marker::Cross => c.draw_series(
                p50.iter()
                    .map(|p| at(p) + Cross::new((0, 0), 6, colour.stroke_width(3))),
            )?,
        };
        c.draw_series(
            points(s, &s.max_ms)
                .into_iter()
                .map(|p| Circle::new(p, 5, colour.mix(0.4).filled())),
        )?;
        let label = if s.solver.is_empty() {
            format!("solver {i}")
        } else {
            s.solver.clone()
        };
        entries.push((Swatch::LineMarker(colour, marker, None), label));
    }
    entries.push((Swatch::Band(KEY), "p50 line, band to p99".to_string()));
    entries.push((Swatch::Dashed(KEY), "p95".to_string()));
    entries.push((Swatch::Faint(KEY), "max".to_string()));
    let notes = match scale {
        Scale::Linear => vec!["linear time axis".to_string()],
        Scale::Log(..) => vec!["log time axis (> 2 decades)".to_string()],
    };
    legend(&legend_area, 40, &entries, &notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solver(ms: f64) -> BenchSeries {
        BenchSeries {
            solver: "s".into(),
            obstacles: vec![0.0, 4.0],
            p50_ms: vec![ms, ms],
            p95_ms: vec![ms, ms],
            p99_ms: vec![ms, ms],
            max_ms: vec![ms, 2.0 * ms],
        }
    }

    #[test]
    fn the_scale_turns_logarithmic_past_two_decades() {
        assert_eq!(Scale::of(&[solver(0.5), solver(20.0)]), Scale::Linear);
        assert_eq!(Scale::of(&[solver(0.5), solver(3000.0)]), Scale::Log(-1, 4));
        // 1 ms is always on the axis.
        assert_eq!(Scale::of(&[solver(0.001)]), Scale::Log(-3, 0));
        assert_eq!(Scale::Log(-1, 4).y(0.0), -1.0);
        assert_eq!(decade_label(&-1.0), "0.1");
        assert_eq!(decade_label(&3.0), "1000");
        assert_eq!(decade_label(&0.5), "");
    }

    #[test]
    fn percentiles_must_be_ordered() {
        let mut s = solver(1.0);
        s.p99_ms[1] = 0.5;
        let err = validate(&[s]).unwrap_err();
        assert!(
            err.to_string().contains("series[0].p99_ms[1] = 0.5"),
            "{err}"
        );
    }
}
