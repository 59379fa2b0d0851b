//! Figures after the paper: of one plan, Fig. 9 (top view of the planned path and the predicted
//! obstacles), Fig. 10 (speed and acceleration) and Fig. 11 (centre distances to each car); of
//! closed-loop runs, Fig. 13 (lateral position and behaviour along the road) and Fig. 14 (speed);
//! of benchmarks, Fig. 15 (planning time against obstacles in range); and the per-seed
//! distributions of run metrics.
//!
//! The input is plain data ([`PlanFigure`], [`RunFigure`], [`BenchSeries`], [`Distribution`]) so
//! that the planner, the demo and tests can fill it without the plotting code knowing about
//! their types. Every `write_*` function validates its input, renders each figure twice, as SVG
//! and as PNG, in memory and writes each file atomically. Text in the PNGs is drawn from a font
//! embedded in the library (DejaVu Sans, `assets/fonts/`), so no system font or fontconfig is
//! needed; the SVGs name the generic `sans-serif` family.
//!
//! ```no_run
//! use iaplan::plot::{write_plan_figures, PlanFigure};
//! # fn fig() -> PlanFigure { unimplemented!() }
//! let written = write_plan_figures(std::path::Path::new("out/figures"), &fig()).unwrap();
//! assert_eq!(written.len(), 6);
//! ```

mod bench;
mod dist;
mod figures;
mod inputs;
pub mod road;
mod runs;
mod style;

pub use bench::{write_bench_figure, BenchSeries};
pub use dist::{write_distributions, Distribution};
pub use inputs::{bench_series_from_json, run_series_from_trace};
pub use road::RoadShape;
pub use runs::{write_run_figures, RunFigure, RunSeries};

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use style::DrawResult;

/// One vehicle's rectangle over the horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleTrack {
    /// Identifier (for the caller; not drawn).
    pub id: u64,
    /// Name drawn beside the vehicle and in the legend, e.g. `"car1"`.
    pub label: String,
    /// Rectangle length along the heading \[m\].
    pub length: f64,
    /// Rectangle width \[m\].
    pub width: f64,
    /// Rectangle-centre pose `[x, y, heading]` (\[m\], \[m\], \[rad\]) at `t_k = k·dt`, k = 0..=n.
    pub poses: Vec<[f64; 3]>,
}

/// Everything the three figures show for one plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanFigure {
    /// Scenario title drawn on every figure, e.g. `"S1: merge right between car1 and car2"`.
    pub title: String,
    /// Time step \[s\].
    pub dt: f64,
    /// Lateral positions of the lane centres \[m\].
    pub lane_centres: Vec<f64>,
    /// Lateral positions of the two road edges \[m\].
    pub road_y: (f64, f64),
    /// The planned path.
    pub ego: VehicleTrack,
    /// Ego speed at each pose (n + 1 values) \[m/s\].
    pub ego_speed: Vec<f64>,
    /// Ego acceleration held over `[t_k, t_k+1]` (n values) \[m/s²\].
    pub ego_accel: Vec<f64>,
    /// Lowest and highest admissible acceleration \[m/s²\], drawn dashed.
    pub accel_limits: (f64, f64),
    /// Predicted obstacles.
    pub obstacles: Vec<VehicleTrack>,
}

/// Why the figures could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// A field of the input ([`PlanFigure`], [`RunFigure`], [`BenchSeries`], [`Distribution`]) is
    /// unusable (empty, wrong length, NaN or ±∞, out of range).
    #[error("invalid figure input: {field} = {value}: {requirement}")]
    Invalid {
        /// Field name (dotted path, with indices).
        field: String,
        /// The offending value (or length).
        value: String,
        /// What it must satisfy.
        requirement: String,
    },
    /// The embedded font could not be registered.
    #[error("could not load the embedded font: {0}")]
    Font(String),
    /// Drawing a figure failed.
    #[error("could not draw {}: {message}", file.display())]
    Render {
        /// The file being drawn.
        file: PathBuf,
        /// The drawing backend's error.
        message: String,
    },
    /// Encoding a PNG failed.
    #[error("could not encode {}: {message}", file.display())]
    Encode {
        /// The file being encoded.
        file: PathBuf,
        /// The encoder's error.
        message: String,
    },
    /// Creating the directory or writing a file failed.
    #[error("could not write {}: {source}", file.display())]
    Io {
        /// The directory or file.
        file: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// The font family every figure uses; the embedded font is registered under this name.
pub(crate) const FONT_FAMILY: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The figures, their file stems and pixel sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Figure {
    TopView,
    SpeedAccel,
    Distances,
}

impl Figure {
    const ALL: [Figure; 3] = [Figure::TopView, Figure::SpeedAccel, Figure::Distances];

    fn stem(self) -> &'static str {
        match self {
            Figure::TopView => "fig9_top_view",
            Figure::SpeedAccel => "fig10_speed_accel",
            Figure::Distances => "fig11_distances",
        }
    }

    fn size(self) -> (u32, u32) {
        match self {
            Figure::TopView => (1600, 480),
            Figure::SpeedAccel | Figure::Distances => (1200, 800),
        }
    }
}

/// Writes `fig9_top_view`, `fig10_speed_accel` and `fig11_distances`, each as `.svg` and `.png`,
/// into `dir` (created if missing). Every file is rendered in memory and written atomically.
/// Returns the six paths in that order (SVG before PNG).
pub fn write_plan_figures(dir: &Path, fig: &PlanFigure) -> Result<Vec<PathBuf>, PlotError> {
    validate(fig)?;
    prepare(dir)?;
    let mut written = Vec::with_capacity(2 * Figure::ALL.len());
    for which in Figure::ALL {
        write_svg_png(
            dir,
            which.stem(),
            which.size(),
            &PlanDrawing(which, fig),
            &mut written,
        )?;
    }
    Ok(written)
}

/// One plan figure, ready to draw.
struct PlanDrawing<'a>(Figure, &'a PlanFigure);

impl Drawing for PlanDrawing<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let PlanDrawing(which, fig) = *self;
        match which {
            Figure::TopView => figures::top_view(root, fig),
            Figure::SpeedAccel => figures::speed_accel(root, fig),
            Figure::Distances => figures::distances(root, fig),
        }
    }
}

/// A figure that draws itself on any plotters backend, so that one drawing gives both the SVG
/// and the PNG. The canvas is filled white before and presented after [`Drawing::draw`].
pub(crate) trait Drawing {
    /// Draws the whole figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Registers the embedded font and creates `dir`: what every `write_*` does after validating.
pub(crate) fn prepare(dir: &Path) -> Result<(), PlotError> {
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
        file: dir.to_path_buf(),
        source,
    })
}

/// Renders `drawing` at `size` as `dir/stem.svg` and `dir/stem.png`, writes both atomically and
/// appends their paths (SVG first) to `written`.
pub(crate) fn write_svg_png(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    drawing: &impl Drawing,
    written: &mut Vec<PathBuf>,
) -> Result<(), PlotError> {
    let svg_path = dir.join(format!("{stem}.svg"));
    let svg = render_svg(size, drawing).map_err(|message| PlotError::Render {
        file: svg_path.clone(),
        message,
    })?;
    write(&svg_path, svg.as_bytes())?;
    written.push(svg_path);

    let png_path = dir.join(format!("{stem}.png"));
    let png = render_png(size, drawing, &png_path)?;
    write(&png_path, &png)?;
    written.push(png_path);
    Ok(())
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), PlotError> {
    crate::io::write_atomic(path, bytes).map_err(|source| PlotError::Io {
        file: path.to_path_buf(),
        source,
    })
}

fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES)
                .map_err(|_| "DejaVuSans.ttf is not a readable TrueType font".to_string())
        })
        .clone()
        .map_err(PlotError::Font)
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    drawing: &impl Drawing,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    drawing.draw(root)?;
    root.present()
}

/// The SVG text of `drawing` on a `size` canvas.
pub(crate) fn render_svg(size: (u32, u32), drawing: &impl Drawing) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw_on(&root, drawing).map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// The PNG bytes of `drawing` on a `size` canvas; `file` names the file in errors.
pub(crate) fn render_png(
    (w, h): (u32, u32),
    drawing: &impl Drawing,
    file: &Path,
) -> Result<Vec<u8>, PlotError> {
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw_on(&root, drawing).map_err(|e| PlotError::Render {
            file: file.to_path_buf(),
            message: e.to_string(),
        })?;
    }
    encode_png(&rgb, w, h).map_err(|e| PlotError::Encode {
        file: file.to_path_buf(),
        message: e.to_string(),
    })
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

fn invalid(field: impl Into<String>, value: impl ToString, requirement: &str) -> PlotError {
    PlotError::Invalid {
        field: field.into(),
        value: value.to_string(),
        requirement: requirement.to_string(),
    }
}

fn finite(field: impl FnOnce() -> String, v: f64) -> Result<(), PlotError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field(), v, "must be finite"))
    }
}

fn validate_track(name: &str, track: &VehicleTrack) -> Result<(), PlotError> {
    for (field, v) in [("length", track.length), ("width", track.width)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                format!("{name}.{field}"),
                v,
                "must be finite and > 0",
            ));
        }
    }
    if track.poses.is_empty() {
        return Err(invalid(
            format!("{name}.poses"),
            "[] (0 poses)",
            "needs at least one pose",
        ));
    }
    for (k, pose) in track.poses.iter().enumerate() {
        for (i, &v) in pose.iter().enumerate() {
            finite(|| format!("{name}.poses[{k}][{i}]"), v)?;
        }
    }
    Ok(())
}

fn validate_series(
    field: &str,
    values: &[f64],
    expected: usize,
    what: &str,
) -> Result<(), PlotError> {
    if values.len() != expected {
        return Err(invalid(
            field,
            format!("{} values", values.len()),
            &format!("needs {expected} ({what})"),
        ));
    }
    for (k, &v) in values.iter().enumerate() {
        finite(|| format!("{field}[{k}]"), v)?;
    }
    Ok(())
}

/// Lane centres finite, road edges finite and in order.
fn validate_road(lane_centres: &[f64], road_y: (f64, f64)) -> Result<(), PlotError> {
    for (i, &y) in lane_centres.iter().enumerate() {
        finite(|| format!("lane_centres[{i}]"), y)?;
    }
    let (lo, hi) = road_y;
    finite(|| "road_y.0".into(), lo)?;
    finite(|| "road_y.1".into(), hi)?;
    if lo >= hi {
        return Err(invalid(
            "road_y",
            format!("({lo}, {hi})"),
            "needs road_y.0 < road_y.1",
        ));
    }
    Ok(())
}

/// Checks every field the figures use; the first problem found is returned.
fn validate(fig: &PlanFigure) -> Result<(), PlotError> {
    if !(fig.dt.is_finite() && fig.dt > 0.0) {
        return Err(invalid("dt", fig.dt, "must be finite and > 0"));
    }
    validate_road(&fig.lane_centres, fig.road_y)?;
    let (a_lo, a_hi) = fig.accel_limits;
    finite(|| "accel_limits.0".into(), a_lo)?;
    finite(|| "accel_limits.1".into(), a_hi)?;
    if a_lo > a_hi {
        return Err(invalid(
            "accel_limits",
            format!("({a_lo}, {a_hi})"),
            "needs accel_limits.0 <= accel_limits.1",
        ));
    }
    validate_track("ego", &fig.ego)?;
    let n_poses = fig.ego.poses.len();
    validate_series("ego_speed", &fig.ego_speed, n_poses, "one per ego pose")?;
    validate_series(
        "ego_accel",
        &fig.ego_accel,
        n_poses - 1,
        "one per interval between ego poses",
    )?;
    for (i, obstacle) in fig.obstacles.iter().enumerate() {
        validate_track(&format!("obstacles[{i}]"), obstacle)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(label: &str, n: usize, x0: f64, y: f64, v: f64) -> VehicleTrack {
        VehicleTrack {
            id: 1,
            label: label.into(),
            length: 4.5,
            width: 1.8,
            poses: (0..=n).map(|k| [x0 + v * 0.5 * k as f64, y, 0.0]).collect(),
        }
    }

    fn figure() -> PlanFigure {
        PlanFigure {
            title: "t".into(),
            dt: 0.5,
            lane_centres: vec![2.0, 6.0],
            road_y: (0.0, 8.0),
            ego: track("ego", 4, 0.0, 6.0, 30.0),
            ego_speed: vec![30.0; 5],
            ego_accel: vec![0.0; 4],
            accel_limits: (-2.0, 2.0),
            obstacles: vec![track("car1", 4, 20.0, 2.0, 25.0)],
        }
    }

    fn field_of(err: PlotError) -> String {
        match err {
            PlotError::Invalid { field, .. } => field,
            other => panic!("expected Invalid, got {other}"),
        }
    }

    #[test]
    fn a_consistent_figure_validates() {
        validate(&figure()).unwrap();
    }

    #[test]
    fn each_problem_names_its_field() {
        let mut f = figure();
        f.ego.poses.clear();
        assert_eq!(field_of(validate(&f).unwrap_err()), "ego.poses");

        let mut f = figure();
        f.ego_speed.pop();
        let err = validate(&f).unwrap_err();
        assert!(err.to_string().contains("ego_speed = 4 values"), "{err}");

        let mut f = figure();
        f.ego_accel.push(0.0);
        assert_eq!(field_of(validate(&f).unwrap_err()), "ego_accel");

        let mut f = figure();
        f.ego.poses[2][1] = f64::NAN;
        let err = validate(&f).unwrap_err();
        assert!(err.to_string().contains("ego.poses[2][1] = NaN"), "{err}");

        let mut f = figure();
        f.obstacles[0].poses[3][0] = f64::INFINITY;
        assert_eq!(
            field_of(validate(&f).unwrap_err()),
            "obstacles[0].poses[3][0]"
        );

        let mut f = figure();
        f.ego_accel[1] = f64::NAN;
        assert_eq!(field_of(validate(&f).unwrap_err()), "ego_accel[1]");

        let mut f = figure();
        f.dt = 0.0;
        assert_eq!(field_of(validate(&f).unwrap_err()), "dt");

        let mut f = figure();
        f.road_y = (8.0, 0.0);
        assert_eq!(field_of(validate(&f).unwrap_err()), "road_y");
    }

    #[test]
    fn the_embedded_font_registers() {
        register_font().unwrap();
    }
}
