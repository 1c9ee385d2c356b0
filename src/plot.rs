//! Pictures with plotters, as SVG or PNG (the output path's extension picks the backend).
//!
//! A fresh machine has no system fonts and no fontconfig, so text is drawn with ab_glyph from
//! DejaVu Sans embedded in the binary (the `dejavu` crate); nothing here needs a system library.
//!
//! Every public drawing function takes plain data (slices, not files) and an output path, and
//! returns `Result<(), PlotError>`: the `plot` subcommand and the `report` module both use them.

mod adversary_fig;
mod chaos_figs;
mod cli;
mod keepout_lines;
mod mission_figs;
mod paths;
mod time_series;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::chart::{MeshStyle, SeriesAnno};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

pub use adversary_fig::adversary;
pub use chaos_figs::{attractor, bifurcation, coverage_curves, lyapunov_sweep, sensitivity};
pub use cli::{run, write_plots, ImageFormat, PlotArgs, PlotKind};
pub use mission_figs::{contour_frames, fleet_paths, FrameStyle};
pub use paths::{
    paths, planned_vs_flown, planned_vs_flown_view, three_views, Path3, SeriesKind, VehiclePaths,
    View,
};
pub use time_series::magnitude_over_time;

/// What can go wrong when drawing a picture.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The output path does not end in `.svg` or `.png`.
    #[error("cannot tell the image format of {0}: use a .svg or .png file name")]
    UnsupportedFormat(PathBuf),
    /// The embedded font could not be loaded (a build problem, not a user error).
    #[error("font: {0}")]
    Font(String),
    /// plotters failed while drawing or writing the file.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The output file.
        path: PathBuf,
        /// plotters' message (e.g. an I/O error writing the file).
        message: String,
    },
    /// The data cannot be drawn (e.g. mismatched lengths).
    #[error("invalid plot data: {0}")]
    InvalidData(String),
}

/// Internal drawing error, before the output path is attached.
#[derive(Debug)]
pub(crate) struct DrawError(String);

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for DrawError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        DrawError(e.to_string())
    }
}

pub(crate) type DrawResult = Result<(), DrawError>;

/// A picture that can be drawn on any plotters backend.
pub(crate) trait Figure {
    /// Pixel size of the picture.
    fn size(&self) -> (u32, u32) {
        (1000, 750)
    }
    /// Draws onto a white root area.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

/// The family name the embedded font is registered under.
pub(crate) const FONT: &str = "sans-serif";

/// Registers DejaVu Sans (regular and bold) with plotters once per process.
fn ensure_fonts() -> Result<(), PlotError> {
    static FONTS: OnceLock<Result<(), String>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "embedded DejaVu Sans is not a valid font".to_string())?;
            register_font(FONT, FontStyle::Bold, dejavu::sans::bold())
                .map_err(|_| "embedded DejaVu Sans Bold is not a valid font".to_string())?;
            Ok(())
        })
        .clone()
        .map_err(PlotError::Font)
}

enum Format {
    Svg,
    Png,
}

fn format_of(path: &Path) -> Result<Format, PlotError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("svg") => Ok(Format::Svg),
        Some("png") => Ok(Format::Png),
        _ => Err(PlotError::UnsupportedFormat(path.to_path_buf())),
    }
}

/// Draws `fig` into `path` with the backend its extension names.
pub(crate) fn render(fig: &impl Figure, path: &Path) -> Result<(), PlotError> {
    let format = format_of(path)?;
    ensure_fonts()?;
    let size = fig.size();
    let wrap = |e: DrawError| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.0,
    };
    match format {
        Format::Svg => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw_and_present(fig, &root).map_err(wrap)
        }
        Format::Png => {
            // Drawn into memory and encoded with `png` (plotters' own encoder would bring the
            // whole `image` crate, JPEG decoder included, into every build).
            let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                draw_and_present(fig, &root).map_err(wrap)?;
            }
            write_png(path, size, &rgb).map_err(|e| PlotError::Draw {
                path: path.to_path_buf(),
                message: e.to_string(),
            })
        }
    }
}

/// Writes 8-bit RGB pixels (rows top to bottom) as a PNG file.
fn write_png(
    path: &Path,
    (width, height): (u32, u32),
    rgb: &[u8],
) -> Result<(), png::EncodingError> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut encoder = png::Encoder::new(file, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()
}

fn draw_and_present<DB: DrawingBackend>(
    fig: &impl Figure,
    root: &DrawingArea<DB, Shift>,
) -> DrawResult {
    root.fill(&WHITE)?;
    fig.draw(root)?;
    root.present()?;
    Ok(())
}

/// Series colours (Tableau 10): distinct, readable on white, and known to the tests.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x17, 0xbe, 0xcf),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x7f, 0x7f, 0x7f),
];

/// The colour of series `i`.
pub(crate) fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A padded axis range holding every finite value; a unit range around a single value, and
/// `0..1` for none, so that degenerate data still gets a sensible chart.
pub(crate) fn axis_range(values: impl IntoIterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return 0.0..1.0;
    }
    let span = hi - lo;
    if span <= 1e-12 * (1.0 + lo.abs()) {
        return (lo - 0.5)..(hi + 0.5);
    }
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// Text style for captions.
pub(crate) fn caption_style() -> TextStyle<'static> {
    (FONT, 26).into_font().style(FontStyle::Bold).into()
}

/// Text style for axis labels and legends.
pub(crate) fn label_style() -> TextStyle<'static> {
    (FONT, 18).into()
}

/// Text style for axis descriptions.
pub(crate) fn desc_style() -> TextStyle<'static> {
    (FONT, 20).into()
}

/// A 2-D chart over `f64` axes.
pub(crate) type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A 2-D chart in the house style (caption, margins, room for tick labels), so that every
/// figure looks alike; `caption` is `None` for panels under a shared title.
pub(crate) fn chart_2d<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<&str>,
    x: Range<f64>,
    y: Range<f64>,
) -> Result<Chart2d<'a, DB>, DrawError> {
    let mut builder = ChartBuilder::on(area);
    if let Some(caption) = caption {
        builder.caption(caption, caption_style());
    }
    Ok(builder
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?)
}

/// The chart's mesh with axis descriptions in the house style; the caller may refine it (e.g.
/// a tick formatter) before `.draw()`.
pub(crate) fn mesh<'a, 'b, DB: DrawingBackend>(
    chart: &'b mut Chart2d<'a, DB>,
    x_desc: &str,
    y_desc: &str,
) -> MeshStyle<'a, 'b, RangedCoordf64, RangedCoordf64, DB> {
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(label_style())
        .axis_desc_style(desc_style())
        .light_line_style(BLACK.mix(0.05));
    mesh
}

/// Draws the legend box of the labelled series (2-D and 3-D charts alike).
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(label_style())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// Labels a line series, with a short line of its colour as the legend mark.
pub(crate) fn label_line<DB: DrawingBackend>(
    anno: &mut SeriesAnno<'_, DB>,
    label: impl Into<String>,
    c: RGBColor,
) {
    anno.label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
}

/// Labels a scatter series, with a dot of its colour as the legend mark.
pub(crate) fn label_dots<DB: DrawingBackend>(
    anno: &mut SeriesAnno<'_, DB>,
    label: impl Into<String>,
    c: RGBColor,
) {
    anno.label(label)
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
}

/// The runs of consecutive points that pass `keep`, so that a line breaks at a gap (a lost
/// fix, a diverged orbit) instead of jumping straight across it.
pub(crate) fn runs<T>(points: &[T], keep: impl Fn(&T) -> bool) -> Vec<&[T]> {
    points
        .split(|p| !keep(p))
        .filter(|r| !r.is_empty())
        .collect()
}

#[cfg(test)]
pub(crate) mod test_util {
    use std::collections::BTreeSet;
    use std::path::Path;

    /// Parses an SVG file as XML and returns the distinct palette colours used by polylines and
    /// circles (the series), ignoring the black/grey mesh.
    pub fn series_colours(path: &Path) -> BTreeSet<String> {
        let text = std::fs::read_to_string(path).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        let palette: Vec<String> = super::PALETTE
            .iter()
            .map(|c| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2))
            .collect();
        doc.descendants()
            .filter(|n| matches!(n.tag_name().name(), "polyline" | "circle" | "line" | "rect"))
            .flat_map(|n| [n.attribute("stroke"), n.attribute("fill")])
            .flatten()
            .map(|s| s.to_ascii_uppercase())
            .filter(|s| palette.contains(s))
            .collect()
    }

    /// Number of `<text>` elements whose content contains `needle`.
    pub fn texts_containing(path: &Path, needle: &str) -> usize {
        let text = std::fs::read_to_string(path).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        doc.descendants()
            .filter(|n| n.tag_name().name() == "text")
            .filter(|n| n.text().is_some_and(|t| t.contains(needle)))
            .count()
    }

    /// Asserts a PNG was written: exists, non-empty, PNG signature.
    pub fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(
            bytes.len() > 1000,
            "{} is only {} bytes",
            path.display(),
            bytes.len()
        );
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_range_pads_and_handles_degenerate_input() {
        let r = axis_range([0.0, 10.0]);
        assert!((r.start + 0.5).abs() < 1e-12 && (r.end - 10.5).abs() < 1e-12);
        assert_eq!(axis_range([3.0]), 2.5..3.5);
        assert_eq!(axis_range([]), 0.0..1.0);
        assert_eq!(axis_range([f64::NAN, f64::INFINITY]), 0.0..1.0);
    }

    #[test]
    fn runs_break_at_rejected_points() {
        let v = [1.0, f64::NAN, 2.0, 3.0, f64::NAN, f64::NAN, 4.0];
        let r = runs(&v, |x| x.is_finite());
        assert_eq!(r, vec![&[1.0][..], &[2.0, 3.0][..], &[4.0][..]]);
        assert!(runs(&[f64::NAN], |x: &f64| x.is_finite()).is_empty());
    }

    #[test]
    fn unknown_extension_is_an_error() {
        let dir = std::env::temp_dir();
        let e = attractor(&[[0.0, 0.0]], ["x", "q"], "t", &dir.join("a.jpg")).unwrap_err();
        assert!(matches!(e, PlotError::UnsupportedFormat(_)));
    }

    #[test]
    fn missing_directory_is_an_error_not_a_panic() {
        let p = std::env::temp_dir().join("hyperpatrol-no-such-dir/x/a.png");
        let e = attractor(&[[0.0, 0.0]], ["x", "q"], "t", &p).unwrap_err();
        assert!(matches!(e, PlotError::Draw { .. }), "{e:?}");
    }
}
