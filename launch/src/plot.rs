//! Line charts with 95 % bands, as SVG and PNG (plotters). Text is drawn with a TrueType
//! font found on the machine (DejaVu Sans or Liberation Sans, or the file named by
//! `MEMAS_FONT`); without one the PNG cannot carry text and an error says what to install.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

/// One curve: mean and its band, at each x.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

/// A chart: title, axis labels, y range and curves.
#[derive(Debug, Clone)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub y_range: (f64, f64),
    pub series: Vec<Series>,
    /// Draw x on a base-2 logarithmic axis (agent counts 6, 12, 24, …).
    pub log_x: bool,
}

/// Curve colours, distinct in colour and in lightness.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(200, 40, 40),
    RGBColor(30, 110, 190),
    RGBColor(40, 150, 70),
    RGBColor(230, 130, 0),
    RGBColor(120, 60, 160),
    RGBColor(90, 90, 90),
    RGBColor(0, 160, 160),
    RGBColor(140, 90, 40),
    RGBColor(220, 90, 170),
    RGBColor(150, 150, 0),
];

const FONT_CANDIDATES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Register the font once per process; the error says what is missing.
pub(crate) fn ensure_font() -> Result<(), String> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let mut paths: Vec<PathBuf> = Vec::new();
        if let Ok(p) = std::env::var("MEMAS_FONT") {
            paths.push(p.into());
        }
        paths.extend(FONT_CANDIDATES.iter().map(PathBuf::from));
        for p in &paths {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err("no TrueType font found for plot text: install fonts-dejavu-core or set MEMAS_FONT=/path/to/font.ttf".into())
    })
    .clone()
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    // a log axis counts doublings from the smallest x, so 6, 12, 24, … fall on the ticks
    let base = c
        .series
        .iter()
        .flat_map(|s| s.x.iter().copied())
        .filter(|x| *x > 0.0)
        .fold(f64::INFINITY, f64::min);
    let base = if base.is_finite() { base } else { 1.0 };
    let fx = |x: f64| {
        if c.log_x {
            (x.max(1e-9) / base).log2()
        } else {
            x
        }
    };
    let xs = || c.series.iter().flat_map(|s| s.x.iter().copied()).map(fx);
    let (xmin, xmax) = if c.log_x {
        let lo = xs().fold(f64::INFINITY, f64::min);
        let hi = xs().fold(f64::NEG_INFINITY, f64::max);
        (lo - 0.25, hi + 0.25)
    } else {
        (0.0, xs().fold(1.0, f64::max))
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            &c.title,
            (
                "sans-serif",
                if c.title.chars().count() > 70 { 16 } else { 22 },
            ),
        )
        .margin(18)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(xmin..xmax, c.y_range.0..c.y_range.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(c.x_label.as_str())
        .y_desc(c.y_label.as_str())
        .label_style(("sans-serif", 15))
        .x_labels(if c.log_x {
            ((xmax - xmin).ceil() as usize + 1).max(2)
        } else {
            10
        })
        .x_label_formatter(&|x| {
            if c.log_x {
                format!("{:.0}", base * 2f64.powf(*x))
            } else {
                format!("{x:.0}")
            }
        })
        .y_label_formatter(&|y| format!("{y:.0}"))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for (k, s) in c.series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()].to_rgba();
        let x: Vec<f64> = s.x.iter().copied().map(fx).collect();
        let mut band: Vec<(f64, f64)> = x.iter().copied().zip(s.hi.iter().copied()).collect();
        band.extend(x.iter().rev().copied().zip(s.lo.iter().rev().copied()));
        chart
            .draw_series(std::iter::once(Polygon::new(
                band,
                color.mix(0.18).filled(),
            )))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                x.iter().copied().zip(s.mean.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(e)?
            .label(s.name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3))
            });
        chart
            .draw_series(
                x.iter()
                    .zip(&s.mean)
                    .map(|(x, y)| Circle::new((*x, *y), 3, color.filled())),
            )
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// A picture drawn by `f` on an SVG canvas of `size`, as SVG text.
pub(crate) fn svg_string(
    size: (u32, u32),
    f: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<String, String> {
    let mut svg = String::new();
    f(SVGBackend::with_string(&mut svg, size).into_drawing_area())?;
    Ok(svg)
}

/// A picture drawn by `f` on a bitmap of `size`, written to `path` as PNG atomically (a temp
/// file beside it, then a rename).
pub(crate) fn write_png(
    path: &Path,
    size: (u32, u32),
    f: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<(), String> {
    let name = path
        .file_name()
        .map_or("plot".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp.png", std::process::id()));
    // the plain I/O error first (a missing folder, no permission), not the image backend's
    std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", path.display()))?;
    let drawn = f(BitMapBackend::new(&tmp, size).into_drawing_area())
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    if let Err(e) = drawn {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", path.display()));
    }
    Ok(())
}

/// Write `<stem>.svg` and `<stem>.png` in `dir`, each atomically.
pub fn write_chart(dir: &Path, stem: &str, c: &Chart) -> Result<(), String> {
    ensure_font()?;
    let size = (900u32, 560u32);
    let svg = svg_string(size, |root| draw(root, c))?;
    let p = dir.join(format!("{stem}.svg"));
    crate::output::write_atomic(&p, svg.as_bytes()).map_err(|e| format!("{}: {e}", p.display()))?;
    write_png(&dir.join(format!("{stem}.png")), size, |root| draw(root, c))
}
