//! Drawing pieces every figure shares: colours, font sizes, the axis styling, markers and the
//! legend column.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::FONT_FAMILY;

pub(super) type DrawResult<DB> =
    Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

pub(super) const EGO: RGBColor = RGBColor(31, 119, 180);
/// Obstacle colours (a categorical palette without the ego's blue).
pub(super) const CARS: [RGBColor; 9] = [
    RGBColor(230, 110, 0),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
pub(super) const LIMIT: RGBColor = RGBColor(200, 30, 30);
pub(super) const ROAD: RGBColor = RGBColor(236, 236, 236);
pub(super) const MARKING: RGBColor = RGBColor(110, 110, 110);
pub(super) const ZERO: RGBColor = RGBColor(150, 150, 150);
/// Opacity of a shaded band around a line.
pub(super) const BAND_ALPHA: f64 = 0.18;
/// Colours of behaviour states and other categories drawn as areas (light, to carry text).
pub(super) const STATES: [RGBColor; 8] = [
    RGBColor(141, 160, 203),
    RGBColor(252, 141, 98),
    RGBColor(102, 194, 165),
    RGBColor(231, 138, 195),
    RGBColor(166, 216, 84),
    RGBColor(255, 217, 47),
    RGBColor(229, 196, 148),
    RGBColor(179, 179, 179),
];

pub(super) const TITLE_SIZE: u32 = 30;
pub(super) const AXIS_DESC_SIZE: u32 = 21;
pub(super) const TICK_SIZE: u32 = 17;
pub(super) const LEGEND_SIZE: u32 = 18;
pub(super) const NOTE_SIZE: u32 = 16;
pub(super) const LEGEND_WIDTH: i32 = 270;

/// Most markers drawn on one line of Fig. 10 or 11.
pub(super) const MAX_MARKERS: usize = 25;

/// Colour of the i-th of several lines of equal rank (runs, solvers, planners): the ego's blue,
/// then the obstacle palette.
pub(super) fn series_colour(i: usize) -> RGBColor {
    if i == 0 {
        EGO
    } else {
        car_colour(i - 1)
    }
}

pub(super) fn car_colour(i: usize) -> RGBColor {
    CARS[i % CARS.len()]
}

pub(super) fn text_style(size: u32, pos: Pos) -> TextStyle<'static> {
    TextStyle::from((FONT_FAMILY, size).into_font())
        .color(&BLACK)
        .pos(pos)
}

/// `[lo, hi]` widened by `frac` of its span on each side, and to at least `min_span`.
pub(super) fn padded(lo: f64, hi: f64, frac: f64, min_span: f64) -> (f64, f64) {
    let span = (hi - lo).max(min_span);
    let mid = 0.5 * (lo + hi);
    (
        mid - 0.5 * span - frac * span,
        mid + 0.5 * span + frac * span,
    )
}

pub(super) fn min_max(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// Tick label: no decimals for whole numbers, otherwise at most three.
pub(super) fn tick(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{:.0}", v.round() + 0.0)
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

pub(super) fn seconds(t: f64) -> String {
    if (t - t.round()).abs() < 1e-9 {
        format!("{t:.0} s")
    } else {
        format!("{t:.1} s")
    }
}

/// A swatch in a legend.
#[derive(Clone, Copy)]
pub(super) enum Swatch {
    /// Outlined, lightly filled rectangle with a line through it (a vehicle track).
    Vehicle(RGBColor),
    Line(RGBColor),
    Dashed(RGBColor),
    /// Line (solid, or dashed with the given dash and gap lengths in pixels) with a marker.
    LineMarker(RGBColor, Marker, Option<(i32, i32)>),
    /// Filled, outlined box (a state band or a box plot).
    Box(RGBColor),
    /// Faint filled box with a line through it (a line with its band).
    Band(RGBColor),
    /// Faint filled circle (a secondary marker).
    Faint(RGBColor),
}

/// Marker shapes that tell overlapping lines apart.
#[derive(Clone, Copy)]
pub(super) enum Marker {
    Circle,
    Triangle,
    Square,
    Cross,
}

/// Dash pattern of car i's distance lines: the first solid, the others dashed with different
/// lengths, so that cars at the same distance (e.g. in one lane) still show every colour.
pub(super) fn dash(i: usize) -> Option<(i32, i32)> {
    const DASHES: [(i32, i32); 3] = [(14, 7), (7, 7), (22, 6)];
    (i > 0).then(|| DASHES[(i - 1) % DASHES.len()])
}

pub(super) const MARKERS: [Marker; 4] = [
    Marker::Circle,
    Marker::Triangle,
    Marker::Square,
    Marker::Cross,
];

/// Draws the legend in its own area to the right of a chart: a column of swatches with labels,
/// then optional notes in smaller grey text.
pub(super) fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    top: i32,
    entries: &[(Swatch, String)],
    notes: &[String],
) -> DrawResult<DB> {
    let x0 = 10;
    let x1 = 46;
    // Rows shrink (down to the text height) when many entries would overflow the area.
    let (_, h) = area.dim_in_pixel();
    let room = h as i32 - top - 10 - 22 * notes.len() as i32;
    let row = (room / entries.len().max(1) as i32).clamp(LEGEND_SIZE as i32, 30);
    let mut y = top;
    for (swatch, label) in entries {
        match *swatch {
            Swatch::Vehicle(c) => {
                area.draw(&Rectangle::new(
                    [(x0 + 8, y - 8), (x1 - 8, y + 8)],
                    c.mix(0.3).filled(),
                ))?;
                area.draw(&Rectangle::new(
                    [(x0 + 8, y - 8), (x1 - 8, y + 8)],
                    c.stroke_width(2),
                ))?;
                area.draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(2)))?;
            }
            Swatch::Line(c) => {
                area.draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(3)))?;
            }
            Swatch::Dashed(c) => {
                for x in [x0, x0 + 14, x0 + 28] {
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + 8, y)],
                        c.stroke_width(2),
                    ))?;
                }
            }
            Swatch::Box(c) => {
                area.draw(&Rectangle::new(
                    [(x0 + 4, y - 9), (x1 - 4, y + 9)],
                    c.filled(),
                ))?;
                area.draw(&Rectangle::new(
                    [(x0 + 4, y - 9), (x1 - 4, y + 9)],
                    RGBColor(90, 90, 90).stroke_width(1),
                ))?;
            }
            Swatch::Band(c) => {
                area.draw(&Rectangle::new(
                    [(x0, y - 9), (x1, y + 9)],
                    c.mix(BAND_ALPHA).filled(),
                ))?;
                area.draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(3)))?;
            }
            Swatch::Faint(c) => {
                area.draw(&Circle::new(((x0 + x1) / 2, y), 5, c.mix(0.4).filled()))?;
            }
            Swatch::LineMarker(c, m, dashes) => {
                match dashes {
                    None => {
                        area.draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(3)))?;
                    }
                    Some((size, gap)) => {
                        let mut x = x0;
                        while x < x1 {
                            let end = (x + size).min(x1);
                            area.draw(&PathElement::new(
                                vec![(x, y), (end, y)],
                                c.stroke_width(3),
                            ))?;
                            x = end + gap;
                        }
                    }
                }
                draw_marker_px(area, (x0 + x1) / 2, y, c, m)?;
            }
        }
        area.draw(&Text::new(
            label.clone(),
            (x1 + 10, y),
            text_style(LEGEND_SIZE, Pos::new(HPos::Left, VPos::Center)),
        ))?;
        y += row;
    }
    y += 6;
    for note in notes {
        area.draw(&Text::new(
            note.clone(),
            (x0, y),
            text_style(NOTE_SIZE, Pos::new(HPos::Left, VPos::Center)).color(&RGBColor(90, 90, 90)),
        ))?;
        y += 22;
    }
    Ok(())
}

pub(super) fn draw_marker_px<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x: i32,
    y: i32,
    c: RGBColor,
    m: Marker,
) -> DrawResult<DB> {
    match m {
        Marker::Circle => area.draw(&Circle::new((x, y), 5, c.filled())),
        Marker::Triangle => area.draw(&TriangleMarker::new((x, y), 7, c.filled())),
        Marker::Square => area.draw(&Rectangle::new(
            [(x - 5, y - 5), (x + 5, y + 5)],
            c.filled(),
        )),
        Marker::Cross => area.draw(&Cross::new((x, y), 6, c.stroke_width(3))),
    }
}

pub(super) type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

pub(super) fn draw_markers<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[(f64, f64)],
    c: RGBColor,
    m: Marker,
) -> DrawResult<DB> {
    // At most about MAX_MARKERS markers per line, so long horizons stay legible.
    let stride = points.len().div_ceil(MAX_MARKERS).max(1);
    let points: Vec<(f64, f64)> = points.iter().copied().step_by(stride).collect();
    let points = points.as_slice();
    let at = |p: &(f64, f64)| EmptyElement::at(*p);
    match m {
        Marker::Circle => {
            chart.draw_series(
                points
                    .iter()
                    .map(|p| at(p) + Circle::new((0, 0), 4, c.filled())),
            )?;
        }
        Marker::Triangle => {
            chart.draw_series(
                points
                    .iter()
                    .map(|p| at(p) + TriangleMarker::new((0, 0), 6, c.filled())),
            )?;
        }
        Marker::Square => {
            chart.draw_series(
                points
                    .iter()
                    .map(|p| at(p) + Rectangle::new([(-4, -4), (4, 4)], c.filled())),
            )?;
        }
        Marker::Cross => {
            chart.draw_series(
                points
                    .iter()
                    .map(|p| at(p) + Cross::new((0, 0), 5, c.stroke_width(2))),
            )?;
        }
    }
    Ok(())
}

/// How [`chart_with`] draws the axes.
pub(super) struct Axes<'f> {
    pub x_desc: &'f str,
    pub y_desc: &'f str,
    /// Height of the x tick-label area (0: no x labels) and width of the y one, in pixels.
    pub x_label_area: u32,
    pub y_label_area: u32,
    /// Grid lines at all (`false` leaves only the axes).
    pub grid: bool,
    /// The fine vertical and horizontal grid lines between the labelled ones.
    pub x_light_lines: bool,
    pub y_light_lines: bool,
    /// The vertical grid lines.
    pub x_mesh: bool,
    /// Most tick labels on each axis.
    pub x_labels: usize,
    pub y_labels: usize,
    pub x_fmt: &'f dyn Fn(&f64) -> String,
    pub y_fmt: &'f dyn Fn(&f64) -> String,
}

impl<'f> Axes<'f> {
    /// The styling of the plan figures: grid on, 12 and 8 labels, [`tick`] labels.
    pub(super) fn new(x_desc: &'f str, y_desc: &'f str, y_label_area: u32, grid: bool) -> Self {
        Axes {
            x_desc,
            y_desc,
            x_label_area: 56,
            y_label_area,
            grid,
            x_light_lines: true,
            y_light_lines: true,
            x_mesh: true,
            x_labels: 12,
            y_labels: 8,
            x_fmt: &tick,
            y_fmt: &tick,
        }
    }
}

/// A chart with the common axis styling; `x_desc`/`y_desc` carry the units.
pub(super) fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
    x_desc: &str,
    y_desc: &str,
    y_label_area: u32,
    grid: bool,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    chart_with(area, x, y, &Axes::new(x_desc, y_desc, y_label_area, grid))
}

/// The road of a top view over `x`: surface and solid edges at `road_y`, dashed lines midway
/// between the lane centres. Returns the centres sorted from the right.
pub(super) fn draw_road<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x: (f64, f64),
    road_y: (f64, f64),
    lane_centres: &[f64],
) -> Result<Vec<f64>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (road_lo, road_hi) = road_y;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(x.0, road_lo), (x.1, road_hi)],
        ROAD.filled(),
    )))?;
    for edge in [road_lo, road_hi] {
        chart.draw_series(LineSeries::new(
            [(x.0, edge), (x.1, edge)],
            BLACK.stroke_width(2),
        ))?;
    }
    let mut centres = lane_centres.to_vec();
    centres.sort_by(f64::total_cmp);
    for pair in centres.windows(2) {
        let line = 0.5 * (pair[0] + pair[1]);
        chart.draw_series(DashedLineSeries::new(
            [(x.0, line), (x.1, line)],
            14,
            10,
            MARKING.stroke_width(2),
        ))?;
    }
    Ok(centres)
}

/// A chart on `x` × `y` with the common margins, fonts and grid colours.
pub(super) fn chart_with<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
    axes: &Axes<'_>,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(12)
        .margin_right(16)
        .margin_left(8)
        .margin_bottom(6)
        .x_label_area_size(axes.x_label_area)
        .y_label_area_size(axes.y_label_area)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(axes.x_desc)
        .y_desc(axes.y_desc)
        .axis_desc_style((FONT_FAMILY, AXIS_DESC_SIZE))
        .label_style((FONT_FAMILY, TICK_SIZE))
        .x_labels(axes.x_labels)
        .y_labels(axes.y_labels)
        .x_label_formatter(axes.x_fmt)
        .y_label_formatter(axes.y_fmt)
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240));
    if !axes.x_light_lines {
        mesh.x_max_light_lines(1);
    }
    if !axes.y_light_lines {
        // One light line per label: at the labels, under the bold lines.
        mesh.y_max_light_lines(1);
    }
    if !axes.x_mesh {
        mesh.disable_x_mesh();
    }
    if !axes.grid {
        mesh.disable_mesh();
    }
    mesh.draw()?;
    Ok(chart)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_drop_needless_decimals() {
        assert_eq!(tick(&2.0), "2");
        assert_eq!(tick(&-0.0), "0");
        assert_eq!(tick(&0.5), "0.5");
        assert_eq!(tick(&-1.25), "-1.25");
        assert_eq!(tick(&0.0001), "0");
    }
}
