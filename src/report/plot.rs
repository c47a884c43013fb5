//! Histogram images (PNG) drawn with plotters.
//!
//! Text is rendered with ab_glyph from the DejaVu Sans font vendored in `assets/fonts` (its
//! licence beside it), so images look the same on machines without system fonts.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::histogram::{Bins, Histogram, Scale};
use crate::{Error, Result};

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: OnceLock<std::result::Result<(), String>> = OnceLock::new();

/// Registers the compiled-in font once; its failure (the file is not a font) is every
/// figure's error.
fn register_font() -> std::result::Result<(), String> {
    REGISTER
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
                .map_err(|_| "the compiled-in font DejaVuSans.ttf does not load".to_string())
        })
        .clone()
}

/// A vertical line on a histogram, e.g. a sampling threshold.
#[derive(Debug, Clone)]
pub struct Marker {
    pub label: String,
    pub x: f64,
    /// 0 = interactive (red), 1 = non-interactive (blue), other = grey.
    pub style: usize,
    /// 0 = darkest; lighter shades for later fractions.
    pub shade: usize,
}

/// One histogram image.
#[derive(Debug, Clone)]
pub struct HistogramPlot<'a> {
    pub title: String,
    /// Axis label with unit, e.g. `js [nats]`.
    pub x_label: String,
    pub bins: &'a Bins,
    pub hist: &'a Histogram,
    pub markers: Vec<Marker>,
    /// Logarithmic count axis.
    pub log_count: bool,
}

const W: u32 = 1200;
const H: u32 = 720;

/// Draws `plot` into a PNG at `path` (written under a temporary name, then renamed).
pub fn write_histogram_png(path: &Path, plot: &HistogramPlot) -> Result<()> {
    register_font().map_err(|e| Error::output(path, e))?;
    // plotters writes the file itself: point it at a temporary name. The encoder picks the
    // format from the extension, so the temporary name keeps `.png`.
    let tmp = path.with_file_name(format!(
        ".{}.partial-{}.png",
        path.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default(),
        std::process::id()
    ));
    let res = draw(&tmp, plot);
    let res = res.and_then(|_| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

fn draw(tmp: &Path, p: &HistogramPlot) -> Result<()> {
    let bins = p.bins;
    let (lo, hi) = (bins.edges[0], bins.edges[bins.len()]);
    let ymax = p.hist.counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let err = |e: String| Error::output(tmp, e);
    let root = BitMapBackend::new(tmp, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let r = match (bins.scale, p.log_count) {
        (Scale::Linear, false) => chart(&root, p, lo..hi, 0.0..ymax * 1.08, 0.0),
        (Scale::Linear, true) => chart(&root, p, lo..hi, (0.5..ymax * 2.0).log_scale(), 0.5),
        (Scale::Log, false) => chart(&root, p, (lo..hi).log_scale(), 0.0..ymax * 1.08, 0.0),
        (Scale::Log, true) => chart(
            &root,
            p,
            (lo..hi).log_scale(),
            (0.5..ymax * 2.0).log_scale(),
            0.5,
        ),
    };
    r.map_err(err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

fn chart<DB, X, Y>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    p: &HistogramPlot,
    x: X,
    y: Y,
    base: f64,
) -> std::result::Result<(), String>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut c = ChartBuilder::on(root)
        .caption(&p.title, ("sans-serif", 26))
        .margin(18)
        .x_label_area_size(56)
        .y_label_area_size(90)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    c.configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(if p.log_count {
            "frames per bin (log scale)"
        } else {
            "frames per bin"
        })
        .axis_desc_style(("sans-serif", 20))
        .label_style(("sans-serif", 16))
        .x_labels(12)
        .y_labels(10)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)?;
    let bins = p.bins;
    let bar = RGBColor(70, 110, 160).mix(0.85).filled();
    c.draw_series(
        p.hist
            .counts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(i, &n)| {
                Rectangle::new([(bins.edges[i], base), (bins.edges[i + 1], n as f64)], bar)
            }),
    )
    .map_err(e)?;
    let top = p.hist.counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let top = if p.log_count { top * 2.0 } else { top * 1.08 };
    for m in &p.markers {
        let l = (m.shade.min(3) * 45) as u8;
        let color = match m.style {
            0 => RGBColor(170 + l / 2, 20 + l, 20 + l),
            1 => RGBColor(20 + l, 60 + l, 170 + l / 2),
            _ => RGBColor(90 + l, 90 + l, 90 + l),
        };
        c.draw_series(LineSeries::new(
            [(m.x, base), (m.x, top)],
            color.stroke_width(2),
        ))
        .map_err(e)?
        .label(&m.label)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], color.stroke_width(2)));
    }
    if !p.markers.is_empty() {
        c.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 16))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}
