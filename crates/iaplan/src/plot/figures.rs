//! Drawing the three figures on any plotters backend. The input has been validated: every value
//! is finite, the ego has at least one pose and the series have matching lengths.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::style::{
    car_colour, chart, dash, draw_markers, draw_road, legend, min_max, padded, seconds, text_style,
    Chart, DrawResult, Marker, Swatch, EGO, LEGEND_SIZE, LEGEND_WIDTH, LIMIT, MARKERS, NOTE_SIZE,
    TITLE_SIZE, ZERO,
};
use super::{PlanFigure, VehicleTrack, FONT_FAMILY};

/// Most rectangles drawn per vehicle in the top view.
const MAX_RECTS: usize = 30;

fn label_of(track: &VehicleTrack) -> String {
    if track.label.is_empty() {
        format!("id {}", track.id)
    } else {
        track.label.clone()
    }
}

/// Corners of the rectangle centred at `pose` (closed: the first corner is repeated).
fn corners(pose: &[f64; 3], length: f64, width: f64) -> Vec<(f64, f64)> {
    let (s, c) = pose[2].sin_cos();
    let (hl, hw) = (0.5 * length, 0.5 * width);
    let corner = |a: f64, b: f64| (pose[0] + a * c - b * s, pose[1] + a * s + b * c);
    vec![
        corner(hl, hw),
        corner(-hl, hw),
        corner(-hl, -hw),
        corner(hl, -hw),
        corner(hl, hw),
    ]
}

/// The pose indices drawn in the top view: every k, or every m-th k for long horizons, and
/// always the last.
fn drawn_steps(n_poses: usize) -> Vec<usize> {
    let stride = n_poses.div_ceil(MAX_RECTS).max(1);
    let mut steps: Vec<usize> = (0..n_poses).step_by(stride).collect();
    if steps.last() != Some(&(n_poses - 1)) {
        steps.push(n_poses - 1);
    }
    steps
}

/// Fig. 9: top view of the road, the planned ego rectangles and the predicted obstacles.
pub(super) fn top_view<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &PlanFigure,
) -> DrawResult<DB> {
    let body = root.titled(
        &format!("{} — top view: planned path and predicted cars", fig.title),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let (w, _) = body.dim_in_pixel();
    let (plot_area, legend_area) = body.split_horizontally(w as i32 - LEGEND_WIDTH);

    let tracks = std::iter::once(&fig.ego).chain(&fig.obstacles);
    let all_corners: Vec<(f64, f64)> = tracks
        .flat_map(|t| t.poses.iter().flat_map(|p| corners(p, t.length, t.width)))
        .collect();
    let (x_lo, x_hi) = min_max(all_corners.iter().map(|c| c.0));
    let (y_lo, y_hi) = min_max(
        all_corners
            .iter()
            .map(|c| c.1)
            .chain([fig.road_y.0, fig.road_y.1]),
    );
    let x = padded(x_lo, x_hi, 0.015, 20.0);
    let y = (y_lo - 0.8, y_hi + 0.8);
    let mut chart = chart(&plot_area, x, y, "x [m]", "y [m]", 64, false)?;

    // Road surface, edges and the dashed lines between lanes.
    draw_road(&mut chart, x, fig.road_y, &fig.lane_centres)?;

    // Later rectangles fainter; drawn last-first so the earlier, stronger ones stay on top.
    let n_poses = fig.ego.poses.len();
    let horizon = (n_poses - 1).max(1) as f64;
    // The ego is drawn stronger than the obstacles: (fill, outline) opacity at t_0 and t_n.
    let draw_track = |chart: &mut Chart<'_, DB>,
                      track: &VehicleTrack,
                      c: RGBColor,
                      (fill, line): ((f64, f64), (f64, f64))|
     -> DrawResult<DB> {
        let steps = drawn_steps(track.poses.len());
        for &k in steps.iter().rev() {
            let s = (k as f64 / horizon).min(1.0);
            let outline = corners(&track.poses[k], track.length, track.width);
            chart.draw_series(std::iter::once(Polygon::new(
                outline.clone(),
                c.mix(fill.0 + (fill.1 - fill.0) * s).filled(),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(
                outline,
                c.mix(line.0 + (line.1 - line.0) * s).stroke_width(2),
            )))?;
        }
        chart.draw_series(LineSeries::new(
            track.poses.iter().map(|p| (p[0], p[1])),
            c.stroke_width(2),
        ))?;
        Ok(())
    };
    for (i, obstacle) in fig.obstacles.iter().enumerate() {
        draw_track(
            &mut chart,
            obstacle,
            car_colour(i),
            ((0.32, 0.06), (0.9, 0.3)),
        )?;
    }
    draw_track(&mut chart, &fig.ego, EGO, ((0.5, 0.12), (1.0, 0.45)))?;

    // Names at each vehicle's first rectangle, above it.
    let name_style = text_style(LEGEND_SIZE, Pos::new(HPos::Center, VPos::Bottom));
    for (i, obstacle) in fig.obstacles.iter().enumerate() {
        let p = obstacle.poses[0];
        chart.draw_series(std::iter::once(
            EmptyElement::at((p[0], p[1] + 0.5 * obstacle.width))
                + Text::new(
                    label_of(obstacle),
                    (0, -4),
                    name_style.color(&car_colour(i)),
                ),
        ))?;
    }
    let p = fig.ego.poses[0];
    chart.draw_series(std::iter::once(
        EmptyElement::at((p[0], p[1] + 0.5 * fig.ego.width))
            + Text::new(label_of(&fig.ego), (0, -4), name_style.color(&EGO)),
    ))?;

    // Times below the ego rectangles, skipping any that would crowd the previous one.
    let time_style = text_style(NOTE_SIZE, Pos::new(HPos::Center, VPos::Top)).color(&EGO);
    let mut last_px: Option<i32> = None;
    for k in drawn_steps(n_poses) {
        let p = fig.ego.poses[k];
        let anchor = (p[0], p[1] - 0.5 * fig.ego.width);
        let px = chart.backend_coord(&anchor).0;
        if last_px.is_some_and(|last| (px - last).abs() < 56) {
            continue;
        }
        last_px = Some(px);
        chart.draw_series(std::iter::once(
            EmptyElement::at(anchor)
                + Text::new(seconds(k as f64 * fig.dt), (0, 4), time_style.clone()),
        ))?;
    }

    let mut entries = vec![(
        Swatch::Vehicle(EGO),
        format!("{} (planned)", label_of(&fig.ego)),
    )];
    for (i, obstacle) in fig.obstacles.iter().enumerate() {
        entries.push((
            Swatch::Vehicle(car_colour(i)),
            format!("{} (predicted)", label_of(obstacle)),
        ));
    }
    let stride = fig.ego.poses.len().div_ceil(MAX_RECTS).max(1);
    let notes = vec![
        format!("rectangles every {}", seconds(stride as f64 * fig.dt)),
        "fainter = later".to_string(),
        "blue labels: time t_k".to_string(),
    ];
    legend(&legend_area, 40, &entries, &notes)
}

/// Time of each ego pose.
fn times(fig: &PlanFigure) -> Vec<f64> {
    (0..fig.ego.poses.len())
        .map(|k| k as f64 * fig.dt)
        .collect()
}

fn time_range(fig: &PlanFigure) -> (f64, f64) {
    let t_end = (fig.ego.poses.len() - 1) as f64 * fig.dt;
    (0.0, t_end.max(fig.dt))
}

/// Fig. 10: ego speed and acceleration over the horizon.
pub(super) fn speed_accel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &PlanFigure,
) -> DrawResult<DB> {
    let body = root.titled(
        &format!("{} — speed and acceleration", fig.title),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let panels = body.split_evenly((2, 1));
    let t = times(fig);
    let t_range = time_range(fig);

    // Speed.
    let (w, _) = panels[0].dim_in_pixel();
    let (plot_area, legend_area) = panels[0].split_horizontally(w as i32 - LEGEND_WIDTH);
    let (v_lo, v_hi) = min_max(fig.ego_speed.iter().copied());
    let mut c = chart(
        &plot_area,
        t_range,
        padded(v_lo, v_hi, 0.12, 2.0),
        "t [s]",
        "speed [m/s]",
        72,
        true,
    )?;
    let speed: Vec<(f64, f64)> = t
        .iter()
        .copied()
        .zip(fig.ego_speed.iter().copied())
        .collect();
    c.draw_series(LineSeries::new(speed.iter().copied(), EGO.stroke_width(3)))?;
    draw_markers(&mut c, &speed, EGO, Marker::Circle)?;
    legend(
        &legend_area,
        40,
        &[(
            Swatch::LineMarker(EGO, Marker::Circle, None),
            "speed v_k".to_string(),
        )],
        &[],
    )?;

    // Acceleration, held over each interval, with the limits dashed.
    let (w, _) = panels[1].dim_in_pixel();
    let (plot_area, legend_area) = panels[1].split_horizontally(w as i32 - LEGEND_WIDTH);
    let (a_min, a_max) = fig.accel_limits;
    let (lo, hi) = min_max(fig.ego_accel.iter().copied().chain([a_min, a_max]));
    let mut c = chart(
        &plot_area,
        t_range,
        padded(lo, hi, 0.12, 1.0),
        "t [s]",
        "acceleration [m/s²]",
        72,
        true,
    )?;
    c.draw_series(LineSeries::new(
        [(t_range.0, 0.0), (t_range.1, 0.0)],
        ZERO.stroke_width(1),
    ))?;
    for limit in [a_min, a_max] {
        c.draw_series(DashedLineSeries::new(
            [(t_range.0, limit), (t_range.1, limit)],
            12,
            8,
            LIMIT.stroke_width(2),
        ))?;
    }
    c.draw_series(LineSeries::new(
        held_steps(&t, &fig.ego_accel),
        EGO.stroke_width(3),
    ))?;
    legend(
        &legend_area,
        40,
        &[
            (Swatch::Line(EGO), "acceleration a_k".to_string()),
            (Swatch::Dashed(LIMIT), "limits".to_string()),
        ],
        &[
            "a_k held over [t_k, t_k+1]".to_string(),
            format!("limits: {a_min} and {a_max} m/s²"),
        ],
    )
}

/// The corners of the step line of `values[k]` held over `[t[k], t[k+1]]`. Repeated points are
/// left out: the bitmap backend joins thick lines badly at zero-length segments.
fn held_steps(t: &[f64], values: &[f64]) -> Vec<(f64, f64)> {
    let Some((&first, rest)) = values.split_first() else {
        return Vec::new();
    };
    let mut points = vec![(t[0], first)];
    let mut prev = first;
    for (k, &v) in rest.iter().enumerate() {
        if v != prev {
            points.push((t[k + 1], prev));
            points.push((t[k + 1], v));
            prev = v;
        }
    }
    points.push((t[values.len()], prev));
    points
}

/// Fig. 11: lateral and longitudinal centre distance from the ego to each car.
pub(super) fn distances<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &PlanFigure,
) -> DrawResult<DB> {
    let body = root.titled(
        &format!("{} — centre distances to each car", fig.title),
        (FONT_FAMILY, TITLE_SIZE),
    )?;
    let panels = body.split_evenly((2, 1));
    let t = times(fig);
    let t_range = time_range(fig);

    // Per car, the distances over the poses both tracks have.
    let series = |axis: usize| -> Vec<Vec<(f64, f64)>> {
        fig.obstacles
            .iter()
            .map(|o| {
                o.poses
                    .iter()
                    .zip(&fig.ego.poses)
                    .zip(&t)
                    .map(|((po, pe), &tk)| (tk, po[axis] - pe[axis]))
                    .collect()
            })
            .collect()
    };
    let entries: Vec<(Swatch, String)> = fig
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            (
                Swatch::LineMarker(car_colour(i), MARKERS[i % MARKERS.len()], dash(i)),
                label_of(o),
            )
        })
        .collect();

    let panel_specs = [
        (1, "lateral y_obs − y_ego [m]", 0.1, 1.0),
        (0, "longitudinal x_obs − x_ego [m]", 0.08, 10.0),
    ];
    for (panel, (axis, y_desc, pad, min_span)) in panels.iter().zip(panel_specs) {
        let (w, _) = panel.dim_in_pixel();
        let (plot_area, legend_area) = panel.split_horizontally(w as i32 - LEGEND_WIDTH);
        let data = series(axis);
        let (lo, hi) = min_max(data.iter().flatten().map(|p| p.1).chain([0.0]));
        let mut c = chart(
            &plot_area,
            t_range,
            padded(lo, hi, pad, min_span),
            "t [s]",
            y_desc,
            80,
            true,
        )?;
        c.draw_series(DashedLineSeries::new(
            [(t_range.0, 0.0), (t_range.1, 0.0)],
            10,
            8,
            ZERO.stroke_width(2),
        ))?;
        for (i, points) in data.iter().enumerate() {
            let colour = car_colour(i);
            match dash(i) {
                None => {
                    c.draw_series(LineSeries::new(
                        points.iter().copied(),
                        colour.stroke_width(3),
                    ))?;
                }
                Some((size, gap)) => {
                    c.draw_series(DashedLineSeries::new(
                        points.iter().copied(),
                        size,
                        gap,
                        colour.stroke_width(3),
                    ))?;
                }
            }
            draw_markers(&mut c, points, colour, MARKERS[i % MARKERS.len()])?;
        }
        legend(&legend_area, 40, &entries, &[])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_steps_keep_only_the_corners() {
        let t = [0.0, 0.5, 1.0, 1.5, 2.0];
        assert_eq!(
            held_steps(&t, &[-1.5, -1.5, 0.0, 0.0]),
            [(0.0, -1.5), (1.0, -1.5), (1.0, 0.0), (2.0, 0.0)]
        );
        assert_eq!(held_steps(&t[..2], &[1.0]), [(0.0, 1.0), (0.5, 1.0)]);
        assert!(held_steps(&t[..1], &[]).is_empty());
    }

    #[test]
    fn rectangle_corners_follow_the_heading() {
        let c = corners(&[10.0, 2.0, std::f64::consts::FRAC_PI_2], 4.0, 2.0);
        assert_eq!(c.len(), 5);
        assert!(
            (c[0].0 - 9.0).abs() < 1e-12 && (c[0].1 - 4.0).abs() < 1e-12,
            "{c:?}"
        );
        assert_eq!(c[0], c[4]);
    }
}
