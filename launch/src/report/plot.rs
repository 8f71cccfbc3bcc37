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

/// Series `k`'s look: its colour from the palette, and which round of the palette it is in
/// (0: solid line, circles; 1: dashed, triangles; 2 on: dashed more widely, crosses), so no two
/// series of a plot look alike however many it has.
fn look(k: usize) -> (RGBAColor, usize) {
    (PALETTE[k % PALETTE.len()].to_rgba(), k / PALETTE.len())
}

/// A dashed line's dash and gap, in pixels, for round `round` of the palette.
fn dashes(round: usize) -> (u32, u32) {
    (8, 2 + 3 * round as u32)
}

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

/// What drawing on a plotters area returns (its backend's error), for every picture we draw.
pub(crate) type DrawResult<T, DB> =
    Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A chart's x axis: linear from 0, or (`log_x`) counting doublings from the smallest x, so
/// that 6, 12, 24, … fall on the ticks.
struct XAxis {
    log: bool,
    base: f64,
    range: (f64, f64),
    labels: usize,
}

impl XAxis {
    fn of(c: &Chart) -> XAxis {
        let all = || c.series.iter().flat_map(|s| s.x.iter().copied());
        let base = all().filter(|x| *x > 0.0).fold(f64::INFINITY, f64::min);
        let mut axis = XAxis {
            log: c.log_x,
            base: if base.is_finite() { base } else { 1.0 },
            range: (0.0, 0.0),
            labels: 10,
        };
        let xs = || all().map(|x| axis.at(x));
        let range = if c.log_x {
            let lo = xs().fold(f64::INFINITY, f64::min);
            let hi = xs().fold(f64::NEG_INFINITY, f64::max);
            (lo - 0.25, hi + 0.25)
        } else {
            (0.0, xs().fold(1.0, f64::max))
        };
        // mission counts are whole numbers: never more labels than there are whole numbers
        let integral = !c.log_x && xs().all(|x| x.fract() == 0.0);
        let span = range.1 - range.0;
        axis.labels = if c.log_x {
            (span.ceil() as usize + 1).max(2)
        } else if integral {
            (span as usize + 1).clamp(2, 10)
        } else {
            10
        };
        axis.range = range;
        axis
    }

    /// Where `x` falls on the axis.
    fn at(&self, x: f64) -> f64 {
        if self.log {
            (x.max(1e-9) / self.base).log2()
        } else {
            x
        }
    }

    /// The label of the axis position `x`.
    fn label(&self, x: f64) -> String {
        if self.log {
            format!("{:.0}", self.base * 2f64.powf(x))
        } else {
            format!("{x:.0}")
        }
    }
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String> {
    draw_chart(root, c).map_err(|e| e.to_string())
}

fn draw_chart<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> DrawResult<(), DB> {
    root.fill(&WHITE)?;
    let axis = XAxis::of(c);
    // the legend sits beside the plot, never on it: a curve may run anywhere in the plot
    // (falling to the floor after a switch, flat along the top)
    let title_font = (
        "sans-serif",
        if c.title.chars().count() > 70 { 16 } else { 22 },
    );
    let root = root.titled(&c.title, title_font)?;
    let legend_font = ("sans-serif", 15).into_font().color(&BLACK);
    let widest = c
        .series
        .iter()
        .map(|s| {
            root.estimate_text_size(&s.name, &legend_font)
                .map_or(0, |(w, _)| w)
        })
        .max()
        .unwrap_or(0);
    let legend_w = (widest + 48).min(root.dim_in_pixel().0 / 3);
    let (plot, side) = root.split_horizontally(root.dim_in_pixel().0 - legend_w);
    let mut chart = ChartBuilder::on(&plot)
        .margin(18)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(axis.range.0..axis.range.1, c.y_range.0..c.y_range.1)?;
    chart
        .configure_mesh()
        .x_desc(c.x_label.as_str())
        .y_desc(c.y_label.as_str())
        .label_style(("sans-serif", 15))
        .x_labels(axis.labels)
        .x_label_formatter(&|x| axis.label(*x))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (k, s) in c.series.iter().enumerate() {
        let (color, round) = look(k);
        let x: Vec<f64> = s.x.iter().map(|x| axis.at(*x)).collect();
        let mut band: Vec<(f64, f64)> = x.iter().copied().zip(s.hi.iter().copied()).collect();
        band.extend(x.iter().rev().copied().zip(s.lo.iter().rev().copied()));
        chart.draw_series(std::iter::once(Polygon::new(
            band,
            color.mix(0.18).filled(),
        )))?;
        let points = x.iter().copied().zip(s.mean.iter().copied());
        if round == 0 {
            chart.draw_series(LineSeries::new(points, color.stroke_width(2)))?;
        } else {
            let (dash, gap) = dashes(round);
            chart.draw_series(DashedLineSeries::new(
                points,
                dash,
                gap,
                color.stroke_width(2),
            ))?;
        }
        let at = x.iter().zip(&s.mean).map(|(x, y)| (*x, *y));
        match round {
            0 => chart.draw_series(at.map(|p| Circle::new(p, 3, color.filled())))?,
            1 => chart.draw_series(at.map(|p| TriangleMarker::new(p, 4, color.filled())))?,
            _ => chart.draw_series(at.map(|p| Cross::new(p, 4, color.stroke_width(2))))?,
        };
    }
    draw_legend(&side, c, legend_w, &legend_font)?;
    root.present()
}

/// The legend beside the plot: one line per curve, top-aligned with the plot area; a name
/// wider than the legend's `width` is cut, with an ellipsis.
fn draw_legend<DB: DrawingBackend>(
    side: &DrawingArea<DB, Shift>,
    c: &Chart,
    width: u32,
    font: &TextStyle,
) -> DrawResult<(), DB> {
    let room = width.saturating_sub(40);
    let width_of = |t: &str| side.estimate_text_size(t, font).map_or(0, |(w, _)| w);
    for (k, s) in c.series.iter().enumerate() {
        let (color, round) = look(k);
        let y = 24 + 22 * k as i32;
        if round == 0 {
            side.draw(&PathElement::new(
                vec![(4, y), (26, y)],
                color.stroke_width(3),
            ))?;
        } else {
            let (dash, gap) = dashes(round);
            side.draw(&plotters::element::DashedPathElement::new(
                vec![(4, y), (26, y)],
                dash / 2,
                gap,
                color.stroke_width(3),
            ))?;
        }
        let chars: Vec<char> = s.name.chars().collect();
        let mut name = s.name.clone();
        let mut keep = chars.len();
        while width_of(&name) > room && keep > 1 {
            keep -= 1;
            let head: String = chars[..keep].iter().collect();
            name = format!("{}…", head.trim_end());
        }
        side.draw_text(
            &name,
            &font.pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            )),
            (32, y),
        )?;
    }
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
    crate::files::write_atomic(&p, svg.as_bytes()).map_err(|e| format!("{}: {e}", p.display()))?;
    write_png(&dir.join(format!("{stem}.png")), size, |root| draw(root, c))
}

#[cfg(test)]
mod tests {
    /// However many series a plot has (Fig. 7's and the opponents' have up to 15), no two
    /// share a colour and a line.
    #[test]
    fn no_two_series_of_a_plot_look_alike() {
        let n = 3 * super::PALETTE.len();
        for a in 0..n {
            for b in a + 1..n {
                assert_ne!(super::look(a), super::look(b), "series {a} and {b}");
            }
        }
    }

    use super::*;

    fn attr(tag: &str, name: &str) -> Option<f64> {
        let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        tag[at..].split('"').next()?.parse().ok()
    }

    /// The x of each element `<kind …>` of an SVG (circles: `cx`; texts: `x`), with its text.
    fn elements<'a>(svg: &'a str, kind: &str, x: &str) -> Vec<(f64, &'a str)> {
        svg.split(&format!("<{kind} "))
            .skip(1)
            .filter_map(|t| {
                let text = t
                    .split('>')
                    .nth(1)
                    .map_or("", |r| r.split('<').next().unwrap_or("").trim());
                Some((attr(&format!(" {t}"), x)?, text))
            })
            .collect()
    }

    fn chart(x: Vec<f64>, names: &[&str]) -> Chart {
        let n = x.len();
        Chart {
            title: "t".into(),
            x_label: "missions".into(),
            y_label: "%".into(),
            y_range: (0.0, 100.0),
            // curves through every corner of the plot, the legend's old place included
            series: names
                .iter()
                .enumerate()
                .map(|(k, name)| {
                    let y: Vec<f64> = (0..n)
                        .map(|i| if (i + k) % 2 == 0 { 0.0 } else { 100.0 })
                        .collect();
                    Series {
                        name: name.to_string(),
                        x: x.clone(),
                        mean: y.clone(),
                        lo: y.clone(),
                        hi: y,
                    }
                })
                .collect(),
            log_x: false,
        }
    }

    #[test]
    fn the_legend_is_beside_the_plot_never_on_a_point() {
        ensure_font().unwrap();
        let names = ["Conventional MAS", "MeMAS (online + offline)", "PTL"];
        let c = chart((1..=30).map(|i| 100.0 * i as f64).collect(), &names);
        let svg = svg_string((900, 560), |root| draw(root, &c)).unwrap();
        let points = elements(&svg, "circle", "cx");
        assert_eq!(points.len(), 3 * 30);
        let right = points.iter().map(|p| p.0).fold(0.0, f64::max);
        for name in names {
            let (x, _) = elements(&svg, "text", "x")
                .into_iter()
                .find(|t| t.1 == name)
                .unwrap_or_else(|| panic!("no legend entry {name}"));
            assert!(x > right, "{name} at x {x}, a point at {right}");
        }
    }

    #[test]
    fn series_past_the_palette_are_drawn_with_other_markers_and_dashed() {
        ensure_font().unwrap();
        let names: Vec<String> = (0..14).map(|k| format!("method {k}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let c = chart((1..=5).map(|i| 100.0 * i as f64).collect(), &names);
        let svg = svg_string((900, 560), |root| draw(root, &c)).unwrap();
        // circles for the palette's first round only; the last four series have triangles
        assert_eq!(elements(&svg, "circle", "cx").len(), 10 * 5);
        let dir = std::env::temp_dir().join(format!("memas-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_chart(&dir, "fourteen", &c).unwrap();
        assert!(dir.join("fourteen.png").is_file());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_name_too_wide_for_the_legend_is_cut_not_drawn_off_the_picture() {
        ensure_font().unwrap();
        let long = "MeMAS-P with every candidate model of every vigilance and the online model too";
        let c = chart(vec![100.0, 200.0], &[long, "short"]);
        let svg = svg_string((900, 560), |root| draw(root, &c)).unwrap();
        let texts = elements(&svg, "text", "x");
        assert!(texts.iter().any(|t| t.1 == "short"));
        let cut = texts
            .iter()
            .find(|t| t.1.ends_with('…'))
            .unwrap_or_else(|| panic!("no cut name in {texts:?}"));
        assert!(long.starts_with(cut.1.trim_end_matches('…')), "{}", cut.1);
    }

    #[test]
    fn a_short_run_labels_whole_missions_once_each() {
        ensure_font().unwrap();
        let svg = svg_string((900, 560), |root| draw(root, &chart(vec![3.0], &["n"]))).unwrap();
        let labels: Vec<&str> = elements(&svg, "text", "x")
            .into_iter()
            .map(|t| t.1)
            .filter(|t| t.parse::<f64>().is_ok())
            .collect();
        // x: 0 1 2 3; y: 0 10 … 100
        let x: Vec<&str> = labels.iter().copied().filter(|t| t.len() == 1).collect();
        assert_eq!(x.iter().filter(|t| **t == "0").count(), 2, "{labels:?}");
        for t in ["1", "2", "3"] {
            assert_eq!(x.iter().filter(|l| **l == t).count(), 1, "{labels:?}");
        }
        assert!(!labels.iter().any(|t| t.contains('.')), "{labels:?}");
    }
}
