//! Per-seed distributions of run metrics (travel time, mean speed, lane changes, jerk, …) for
//! several planners: one panel per metric, a box plot per planner with the seeds as dots.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::style::{
    chart_with, legend, min_max, padded, series_colour, text_style, Axes, DrawResult, Swatch,
    AXIS_DESC_SIZE, LEGEND_WIDTH, TITLE_SIZE,
};
use super::{invalid, prepare, validate_series, write_svg_png, Drawing, PlotError, FONT_FAMILY};

/// Per-seed values of one metric for several planners.
#[derive(Debug, Clone, PartialEq)]
pub struct Distribution {
    /// Metric name with its unit, e.g. `"travel time [s]"`; the panel's title and y axis.
    pub metric: String,
    /// Per planner: its name and one value per seed.
    pub planners: Vec<(String, Vec<f64>)>,
}

/// Pixel size of one panel.
const PANEL: (u32, u32) = (560, 400);
const TITLE_HEIGHT: u32 = 56;
/// Box width and the jitter spread of the dots, in planner slots.
const BOX_WIDTH: f64 = 0.5;
const JITTER: f64 = 0.34;

/// Columns and rows of the panel grid for `n` metrics: as square as possible, wider than tall.
fn grid(n: usize) -> (usize, usize) {
    let cols = (1..=n.max(1)).find(|c| c * c >= n).unwrap_or(1);
    (cols, n.max(1).div_ceil(cols))
}

/// Pixel size of the figure for `n` metrics: (560 · cols + 270) × (400 · rows + 56).
fn size(n: usize) -> (u32, u32) {
    let (cols, rows) = grid(n);
    (
        PANEL.0 * cols as u32 + LEGEND_WIDTH as u32,
        PANEL.1 * rows as u32 + TITLE_HEIGHT,
    )
}

/// Writes `distributions.svg` and `distributions.png` into `dir` (created if missing): a grid of
/// panels, one per metric (in order, row by row, as square as possible), each with every
/// planner's per-seed values as a box plot (median, quartiles, whiskers to the extremes) and the
/// seeds as deterministically jittered dots. A planner keeps its colour across panels. The size
/// is (560 · columns + 270) × (400 · rows + 56) pixels: 1390 × 856 for four metrics.
pub fn write_distributions(
    dir: &Path,
    title: &str,
    dists: &[Distribution],
) -> Result<Vec<PathBuf>, PlotError> {
    validate(dists)?;
    prepare(dir)?;
    let mut written = Vec::with_capacity(2);
    write_svg_png(
        dir,
        "distributions",
        size(dists.len()),
        &Distributions { title, dists },
        &mut written,
    )?;
    Ok(written)
}

fn validate(dists: &[Distribution]) -> Result<(), PlotError> {
    if dists.is_empty() {
        return Err(invalid(
            "dists",
            "[] (0 metrics)",
            "needs at least one metric",
        ));
    }
    for (i, d) in dists.iter().enumerate() {
        if d.planners.is_empty() {
            return Err(invalid(
                format!("dists[{i}].planners"),
                "[] (0 planners)",
                "needs at least one planner",
            ));
        }
        for (j, (_, values)) in d.planners.iter().enumerate() {
            let field = format!("dists[{i}].planners[{j}].1");
            if values.is_empty() {
                return Err(invalid(field, "[] (0 seeds)", "needs at least one value"));
            }
            validate_series(&field, values, values.len(), "one per seed")?;
        }
    }
    Ok(())
}

/// The `q`-quantile of sorted `values`, interpolated linearly between order statistics.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    match sorted.get(i + 1) {
        Some(&next) => sorted[i] + frac * (next - sorted[i]),
        None => sorted[i],
    }
}

/// Horizontal offset of seed k's dot in `[-JITTER/2, JITTER/2]`: the golden-ratio sequence,
/// evenly spread and the same on every run.
fn jitter(k: usize) -> f64 {
    const PHI: f64 = 0.618_033_988_749_895;
    ((k as f64 * PHI + 0.5).fract() - 0.5) * JITTER
}

/// The planner names in order of first appearance, for colours shared across the panels.
fn planner_names(dists: &[Distribution]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for (name, _) in dists.iter().flat_map(|d| &d.planners) {
        if !names.contains(name) {
            names.push(name.clone());
        }
    }
    names
}

struct Distributions<'a> {
    title: &'a str,
    dists: &'a [Distribution],
}

impl Drawing for Distributions<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        distributions(root, self.title, self.dists)
    }
}

fn distributions<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    dists: &[Distribution],
) -> DrawResult<DB> {
    let body = root.titled(
        &format!("{title} — per-seed distributions"),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let (w, _) = body.dim_in_pixel();
    let (grid_area, legend_area) = body.split_horizontally(w as i32 - LEGEND_WIDTH);
    let (cols, rows) = grid(dists.len());
    let panels = grid_area.split_evenly((rows, cols));
    let names = planner_names(dists);
    let colour_of = |name: &str| series_colour(names.iter().position(|n| n == name).unwrap_or(0));

    for (panel, d) in panels.iter().zip(dists) {
        let area = panel.margin(4, 10, 4, 4).titled(
            &d.metric,
            text_style(AXIS_DESC_SIZE + 1, Pos::new(HPos::Left, VPos::Top)),
        )?;
        let n = d.planners.len();
        let (lo, hi) = min_max(d.planners.iter().flat_map(|p| p.1.iter().copied()));
        let min_span = if hi > lo {
            0.0
        } else {
            (0.2 * lo.abs()).max(1.0)
        };
        let y = padded(lo, hi, 0.08, min_span);
        let slot_name = |v: &f64| -> String {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                d.planners[i as usize].0.clone()
            } else {
                String::new()
            }
        };
        let mut c = chart_with(
            &area,
            (-0.6, n as f64 - 0.4),
            y,
            &Axes {
                x_labels: n + 1,
                x_fmt: &slot_name,
                x_mesh: false,
                y_light_lines: false,
                x_label_area: 40,
                ..Axes::new("", &d.metric, 84, true)
            },
        )?;
        for (i, (name, values)) in d.planners.iter().enumerate() {
            let colour = colour_of(name);
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            let (q1, median, q3) = (
                quantile(&sorted, 0.25),
                quantile(&sorted, 0.5),
                quantile(&sorted, 0.75),
            );
            let (min, max) = (sorted[0], sorted[sorted.len() - 1]);
            let xc = i as f64;
            let (bl, br) = (xc - 0.5 * BOX_WIDTH, xc + 0.5 * BOX_WIDTH);
            let (cl, cr) = (xc - 0.25 * BOX_WIDTH, xc + 0.25 * BOX_WIDTH);
            // Whiskers with caps, the quartile box, the median.
            for (from, to) in [(q3, max), (q1, min)] {
                c.draw_series(LineSeries::new(
                    [(xc, from), (xc, to)],
                    colour.stroke_width(2),
                ))?;
                c.draw_series(LineSeries::new(
                    [(cl, to), (cr, to)],
                    colour.stroke_width(2),
                ))?;
            }
            c.draw_series(std::iter::once(Rectangle::new(
                [(bl, q1), (br, q3)],
                colour.mix(0.22).filled(),
            )))?;
            c.draw_series(std::iter::once(Rectangle::new(
                [(bl, q1), (br, q3)],
                colour.stroke_width(2),
            )))?;
            c.draw_series(LineSeries::new(
                [(bl, median), (br, median)],
                BLACK.stroke_width(3),
            ))?;
            // The seeds, in their given order, jittered.
            c.draw_series(
                values
                    .iter()
                    .enumerate()
                    .map(|(k, &v)| Circle::new((xc + jitter(k), v), 4, colour.mix(0.8).filled())),
            )?;
            c.draw_series(values.iter().enumerate().map(|(k, &v)| {
                Circle::new((xc + jitter(k), v), 4, RGBColor(40, 40, 40).stroke_width(1))
            }))?;
        }
    }

    let entries: Vec<(Swatch, String)> = names
        .iter()
        .enumerate()
        .map(|(i, name)| (Swatch::Box(over_white(series_colour(i), 0.6)), name.clone()))
        .collect();
    let counts: Vec<usize> = dists
        .iter()
        .flat_map(|d| d.planners.iter().map(|p| p.1.len()))
        .collect();
    let seeds = if counts.iter().all(|&n| n == counts[0]) {
        format!("dots: seeds (n = {})", counts[0])
    } else {
        "dots: seeds".to_string()
    };
    legend(
        &legend_area,
        40,
        &entries,
        &[
            "box: quartiles".to_string(),
            "black line: median".to_string(),
            "whiskers: min to max".to_string(),
            seeds,
        ],
    )
}

/// `c` at opacity `a` over white, as an opaque colour (for legend swatches).
fn over_white(c: RGBColor, a: f64) -> RGBColor {
    let f = |v: u8| (v as f64 * a + 255.0 * (1.0 - a)).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 2.5);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert_eq!(quantile(&v, 0.25), 1.75);
        assert_eq!(quantile(&[7.0], 0.75), 7.0);
    }

    #[test]
    fn jitter_is_bounded_and_fixed() {
        for k in 0..100 {
            assert!(jitter(k).abs() <= 0.5 * JITTER, "{k}");
            assert_eq!(jitter(k), jitter(k));
        }
        assert_ne!(jitter(1), jitter(2));
    }

    #[test]
    fn grids_stay_square() {
        assert_eq!(grid(1), (1, 1));
        assert_eq!(grid(2), (2, 1));
        assert_eq!(grid(4), (2, 2));
        assert_eq!(grid(5), (3, 2));
        assert_eq!(size(4), (1390, 856));
    }

    #[test]
    fn an_empty_planner_is_named() {
        let d = Distribution {
            metric: "m".into(),
            planners: vec![("a".into(), vec![1.0]), ("b".into(), vec![])],
        };
        let err = validate(&[d]).unwrap_err();
        assert!(err.to_string().contains("dists[0].planners[1].1"), "{err}");
    }
}
