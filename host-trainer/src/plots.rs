//! The figures as PNG and SVG (plotters). Text is laid out with the embedded DejaVu Sans
//! (ab_glyph), so rendering needs no system font library.
//!
//! A leaf: imports nothing of this crate, so [`crate::evaluate`], [`crate::figures`] and the
//! `sixdma` binary all draw with it.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// DejaVu Sans (its licence: assets/fonts/LICENSE-DejaVu.txt).
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

/// Registers the embedded font once; every later call returns the first outcome.
pub fn register_fonts() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, DEJAVU_SANS).map_err(|_| "the embedded DejaVu Sans font is invalid".to_string())
    })
    .clone()
}

fn de<E: std::fmt::Debug>(e: E) -> String {
    format!("plotting failed: {e:?}")
}

/// One value with its spread (`lo ≤ y ≤ hi`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pt {
    pub x: f64,
    pub y: f64,
    pub lo: f64,
    pub hi: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spread {
    /// A shaded band (convergence over seeds).
    Band,
    /// Vertical error bars (sweep points over evaluation episodes).
    ErrorBars,
}

#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub color: RGBColor,
    pub points: Vec<Pt>,
    pub spread: Spread,
    /// Drawn dashed: a reference (baseline), not a learned scheme.
    pub dashed: bool,
}

/// A 2D plot of series over x.
#[derive(Clone, Debug)]
pub struct XyPlot {
    pub title: String,
    /// A smaller second title line (what the spread means, the configuration).
    pub subtitle: String,
    pub legend: SeriesLabelPosition,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// A horizontal reference line and its legend name (Γ_min).
    pub hline: Option<(f64, String)>,
    /// Log-scale y (values ≤ 0 are drawn at the floor).
    pub log_y: bool,
    /// Names of the x positions 0, 1, … (a categorical axis).
    pub x_categories: Option<Vec<String>>,
}

/// Colours by name, so a scheme has one colour in every figure.
pub fn color_of(name: &str) -> RGBColor {
    match name {
        "proposed" => RGBColor(214, 39, 40),
        "td3" => RGBColor(31, 119, 180),
        "rotation-only" => RGBColor(44, 160, 44),
        "circular-only" => RGBColor(148, 103, 189),
        "fpa" => RGBColor(140, 86, 75),
        "heuristic" => RGBColor(127, 127, 127),
        "optimizer" => RGBColor(23, 23, 23),
        "isotropic" | "iso" => RGBColor(31, 119, 180),
        "3gpp" => RGBColor(255, 127, 14),
        "one-controller" => RGBColor(255, 127, 14),
        _ => RGBColor(188, 189, 34),
    }
}

/// Figure size in pixels (PNG and SVG alike).
const SIZE: (u32, u32) = (1000, 650);

/// Draws with `$draw(&root)` on an SVG and a PNG backend: `dir/name.svg`, `dir/name.png`.
macro_rules! save_both {
    ($dir:expr, $name:expr, $draw:expr) => {{
        register_fonts()?;
        let svg = $dir.join(format!("{}.svg", $name));
        let png = $dir.join(format!("{}.png", $name));
        {
            let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
            $draw(&root)?;
            root.present().map_err(de)?;
        }
        {
            let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
            $draw(&root)?;
            root.present().map_err(de)?;
        }
        Ok(vec![png, svg])
    }};
}

/// The legend box of every figure, at `position`.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .position(position)
        .draw()
        .map_err(de)
}

/// A short number for tick labels.
pub fn fmt_num(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}").trim_end_matches('0').trim_end_matches('.').to_string()
    } else if a >= 1e-3 {
        let digits = (-a.log10()).ceil() as usize + 1;
        format!("{v:.digits$}")
    } else {
        format!("{v:.1e}")
    }
}

fn span(lo: f64, hi: f64, pad: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let d = if lo.abs() > 1e-9 { lo.abs() * 0.1 } else { 1.0 };
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * pad;
    (lo - d, hi + d)
}

/// Writes `dir/name.png` and `dir/name.svg` of a 2D plot.
pub fn save_xy(dir: &Path, name: &str, plot: &XyPlot) -> Result<Vec<PathBuf>, String> {
    save_both!(dir, name, |root: &DrawingArea<_, Shift>| draw_xy(root, plot))
}

fn draw_xy<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &XyPlot) -> Result<(), String> {
    root.fill(&WHITE).map_err(de)?;
    // Log scale: plot log10 of the values, label the ticks with the values themselves.
    let all: Vec<f64> =
        plot.series.iter().flat_map(|s| s.points.iter().flat_map(|p| [p.y, p.lo, p.hi])).filter(|v| v.is_finite()).collect();
    let floor = all.iter().copied().filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
    let floor = if floor.is_finite() { floor / 2.0 } else { 1e-4 };
    let log_y = plot.log_y;
    let f = move |v: f64| if log_y { v.max(floor).log10() } else { v };
    let mut y_values: Vec<f64> = all.iter().map(|v| f(*v)).collect();
    if let Some((h, _)) = &plot.hline {
        y_values.push(f(*h));
    }
    let (y0, y1) =
        span(y_values.iter().copied().fold(f64::INFINITY, f64::min), y_values.iter().copied().fold(f64::NEG_INFINITY, f64::max), 0.08);
    let (x0, x1) = match &plot.x_categories {
        Some(c) => (-0.5, c.len().max(1) as f64 - 0.5),
        None => {
            let xs = plot.series.iter().flat_map(|s| s.points.iter().map(|p| p.x));
            let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
            span(lo, hi, 0.04)
        }
    };
    let area = root.titled(&plot.title, (FONT, 24)).map_err(de)?;
    let area = area.titled(&plot.subtitle, (FONT, 15)).map_err(de)?;
    let mut chart =
        ChartBuilder::on(&area).margin(16).x_label_area_size(50).y_label_area_size(80).build_cartesian_2d(x0..x1, y0..y1).map_err(de)?;
    let y_fmt = move |v: &f64| if log_y { fmt_num(10f64.powf(*v)) } else { fmt_num(*v) };
    let categories = plot.x_categories.clone();
    let x_fmt = move |v: &f64| match &categories {
        Some(c) => {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 { c.get(i as usize).cloned().unwrap_or_default() } else { String::new() }
        }
        None => fmt_num(*v),
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(plot.x_label.as_str())
        .y_desc(plot.y_label.as_str())
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .y_label_formatter(&y_fmt)
        .x_label_formatter(&x_fmt)
        .light_line_style(BLACK.mix(0.05));
    if let Some(c) = &plot.x_categories {
        mesh.x_labels(c.len().max(1) * 2 + 1);
    }
    mesh.draw().map_err(de)?;
    let cap = (x1 - x0) * 0.006;
    for s in &plot.series {
        let color = s.color;
        match s.spread {
            Spread::Band => {
                let mut poly: Vec<(f64, f64)> = s.points.iter().map(|p| (p.x, f(p.hi))).collect();
                poly.extend(s.points.iter().rev().map(|p| (p.x, f(p.lo))));
                chart.draw_series(std::iter::once(Polygon::new(poly, color.mix(0.18).filled()))).map_err(de)?;
            }
            Spread::ErrorBars => {
                chart
                    .draw_series(s.points.iter().map(|p| {
                        PathElement::new(
                            vec![
                                (p.x - cap, f(p.lo)),
                                (p.x + cap, f(p.lo)),
                                (p.x, f(p.lo)),
                                (p.x, f(p.hi)),
                                (p.x - cap, f(p.hi)),
                                (p.x + cap, f(p.hi)),
                            ],
                            color.stroke_width(1),
                        )
                    }))
                    .map_err(de)?;
            }
        }
        let line: Vec<(f64, f64)> = s.points.iter().map(|p| (p.x, f(p.y))).collect();
        // Categories are not a continuum: no line between them (an empty one keeps the legend).
        let drawn = if plot.x_categories.is_some() { Vec::new() } else { line.clone() };
        let anno = if s.dashed {
            chart.draw_series(DashedLineSeries::new(drawn, 10, 6, color.stroke_width(2))).map_err(de)?
        } else {
            chart.draw_series(LineSeries::new(drawn, color.stroke_width(2))).map_err(de)?
        };
        // The legend shows the line's style too: a gap for a dashed (reference) series.
        let gap = if s.dashed { 6 } else { 0 };
        anno.label(s.name.as_str()).legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (9, 0)], color.stroke_width(2))
                + PathElement::new(vec![(9 + gap, 0), (24, 0)], color.stroke_width(2))
        });
        if s.spread == Spread::ErrorBars {
            chart
                .draw_series(line.iter().map(|c| Circle::new(*c, if plot.x_categories.is_some() { 6 } else { 4 }, color.filled())))
                .map_err(de)?;
        }
    }
    if let Some((h, name)) = &plot.hline {
        let y = f(*h);
        chart
            .draw_series(DashedLineSeries::new(vec![(x0, y), (x1, y)], 4, 4, BLACK.stroke_width(1)))
            .map_err(de)?
            .label(name.as_str())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(1)));
    }
    draw_legend(&mut chart, plot.legend.clone())?;
    Ok(())
}

/// A path in 3D (x east, y north, z altitude; metres).
#[derive(Clone, Debug)]
pub struct Path3 {
    pub name: String,
    pub color: RGBColor,
    pub points: Vec<[f64; 3]>,
    pub dashed: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerShape {
    Circle,
    Triangle,
    Cross,
    Square,
}

/// A marked point with a text label beside it.
#[derive(Clone, Debug)]
pub struct Marker3 {
    pub label: String,
    pub color: RGBColor,
    pub at: [f64; 3],
    pub shape: MarkerShape,
}

#[derive(Clone, Debug)]
pub struct TrajectoryPlot {
    pub title: String,
    pub subtitle: String,
    pub paths: Vec<Path3>,
    pub markers: Vec<Marker3>,
}

pub fn save_trajectory(dir: &Path, name: &str, plot: &TrajectoryPlot) -> Result<Vec<PathBuf>, String> {
    save_both!(dir, name, |root: &DrawingArea<_, Shift>| draw_trajectory(root, plot))
}

fn draw_trajectory<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &TrajectoryPlot) -> Result<(), String> {
    root.fill(&WHITE).map_err(de)?;
    let pts: Vec<[f64; 3]> = plot.paths.iter().flat_map(|p| p.points.iter().copied()).chain(plot.markers.iter().map(|m| m.at)).collect();
    let range = |k: usize| {
        let (lo, hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[k]), b.max(p[k])));
        let (lo, hi) = span(lo, hi, 0.05);
        lo..hi
    };
    // plotters' 3D y axis is the vertical one: (east, altitude, north).
    let (xr, yr, zr) = (range(0), range(2), range(1));
    let area = root.titled(&plot.title, (FONT, 22)).map_err(de)?;
    let area = area.titled(&plot.subtitle, (FONT, 14)).map_err(de)?;
    let mut chart = ChartBuilder::on(&area).margin(20).build_cartesian_3d(xr, yr, zr).map_err(de)?;
    chart.with_projection(|mut p| {
        p.yaw = 0.65;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT, 13))
        .light_grid_style(BLACK.mix(0.08))
        .max_light_lines(4)
        .x_formatter(&|v| format!("x {}", fmt_num(*v)))
        .y_formatter(&|v| format!("alt {}", fmt_num(*v)))
        .z_formatter(&|v| format!("y {}", fmt_num(*v)))
        .draw()
        .map_err(de)?;
    let to = |p: &[f64; 3]| (p[0], p[2], p[1]);
    for path in &plot.paths {
        let color = path.color;
        let line: Vec<(f64, f64, f64)> = path.points.iter().map(to).collect();
        let anno = if path.dashed {
            chart.draw_series(DashedLineSeries::new(line, 8, 5, color.stroke_width(2))).map_err(de)?
        } else {
            chart.draw_series(LineSeries::new(line, color.stroke_width(2))).map_err(de)?
        };
        anno.label(path.name.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2)));
    }
    for m in &plot.markers {
        let c = to(&m.at);
        let style = m.color.filled();
        let font = (FONT, 13).into_font().color(&m.color);
        // Labels sit beside the marker (pixel offsets), destinations above, ends below.
        let offset = match m.shape {
            MarkerShape::Triangle => (9, -18),
            MarkerShape::Circle if m.label.starts_with("end") => (9, 4),
            _ => (10, -7),
        };
        let label = Text::new(m.label.clone(), offset, font);
        match m.shape {
            MarkerShape::Circle => {
                chart.draw_series(std::iter::once(EmptyElement::at(c) + Circle::new((0, 0), 5, style) + label)).map_err(de)?
            }
            MarkerShape::Triangle => {
                chart.draw_series(std::iter::once(EmptyElement::at(c) + TriangleMarker::new((0, 0), 7, style) + label)).map_err(de)?
            }
            MarkerShape::Cross => chart
                .draw_series(std::iter::once(EmptyElement::at(c) + Cross::new((0, 0), 6, m.color.stroke_width(2)) + label))
                .map_err(de)?,
            MarkerShape::Square => {
                chart.draw_series(std::iter::once(EmptyElement::at(c) + Rectangle::new([(-6, -6), (6, 6)], style) + label)).map_err(de)?
            }
        };
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// A grid of values over two parameters, one labelled cell per point.
#[derive(Clone, Debug)]
pub struct HeatPlot {
    pub title: String,
    pub subtitle: String,
    pub x_label: String,
    pub y_label: String,
    /// Cell centres along x and y.
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// `values[iy * xs.len() + ix]`.
    pub values: Vec<f64>,
}

pub fn save_heat(dir: &Path, name: &str, plot: &HeatPlot) -> Result<Vec<PathBuf>, String> {
    save_both!(dir, name, |root: &DrawingArea<_, Shift>| draw_heat(root, plot))
}

fn draw_heat<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &HeatPlot) -> Result<(), String> {
    root.fill(&WHITE).map_err(de)?;
    let (nx, ny) = (plot.xs.len(), plot.ys.len());
    if nx == 0 || ny == 0 || plot.values.len() != nx * ny {
        return Err("heat map: the values do not match the grid".into());
    }
    let titled = root.titled(&plot.title, (FONT, 24)).map_err(de)?;
    let (top, body) = titled.split_vertically(28);
    top.draw(&Text::new(plot.subtitle.clone(), (10, 4), (FONT, 15))).map_err(de)?;
    // Cells at [ix, ix+1] × [iy, iy+1]; the margin below and left of them holds the headers.
    let mut chart = ChartBuilder::on(&body)
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(36)
        .build_cartesian_2d(-0.6..nx as f64, -0.3..ny as f64)
        .map_err(de)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(0)
        .x_desc(plot.x_label.clone())
        .y_desc(plot.y_label.clone())
        .label_style((FONT, 15))
        .draw()
        .map_err(de)?;
    for (ix, x) in plot.xs.iter().enumerate() {
        chart.draw_series(std::iter::once(Text::new(fmt_num(*x), (ix as f64 + 0.45, -0.12), (FONT, 16)))).map_err(de)?;
    }
    for (iy, y) in plot.ys.iter().enumerate() {
        chart.draw_series(std::iter::once(Text::new(fmt_num(*y), (-0.45, iy as f64 + 0.55), (FONT, 16)))).map_err(de)?;
    }
    let hi = plot.values.iter().cloned().filter(|v| v.is_finite()).fold(1.0f64, f64::max);
    for iy in 0..ny {
        for ix in 0..nx {
            let v = plot.values[iy * nx + ix];
            let (x0, y0) = (ix as f64, iy as f64);
            if !v.is_finite() {
                // Not a valid scenario (a mission or a target behind the surface at rest).
                chart
                    .draw_series(std::iter::once(Rectangle::new([(x0, y0), (x0 + 1.0, y0 + 1.0)], RGBColor(200, 200, 200).filled())))
                    .map_err(de)?;
                chart.draw_series(std::iter::once(Text::new("n/a", (x0 + 0.4, y0 + 0.55), (FONT, 16)))).map_err(de)?;
                continue;
            }
            // White at 1 (the 6DMA is worth nothing) to red at the map's largest value.
            let t = if hi > 1.0 { ((v - 1.0) / (hi - 1.0)).clamp(0.0, 1.0) } else { 0.0 };
            let c = RGBColor(255, (255.0 * (1.0 - 0.8 * t)) as u8, (255.0 * (1.0 - 0.85 * t)) as u8);
            chart.draw_series(std::iter::once(Rectangle::new([(x0, y0), (x0 + 1.0, y0 + 1.0)], c.filled()))).map_err(de)?;
            chart.draw_series(std::iter::once(Text::new(format!("{v:.2}"), (x0 + 0.38, y0 + 0.55), (FONT, 16)))).map_err(de)?;
        }
    }
    Ok(())
}

/// A histogram of values in `[lo, hi]` with `bins` equal bins (values outside are clamped to
/// the end bins), and optional vertical reference lines with their legend names.
#[derive(Clone, Debug)]
pub struct Histogram {
    pub title: String,
    pub subtitle: String,
    pub x_label: String,
    pub values: Vec<f64>,
    pub range: (f64, f64),
    pub bins: usize,
    pub marks: Vec<(f64, String)>,
}

impl Histogram {
    /// The count in each bin.
    pub fn counts(&self) -> Vec<u32> {
        let (lo, hi) = self.range;
        let mut counts = vec![0u32; self.bins.max(1)];
        let last = counts.len() - 1;
        for v in self.values.iter().filter(|v| v.is_finite()) {
            let i = ((v - lo) / (hi - lo) * counts.len() as f64).floor();
            counts[(i.max(0.0) as usize).min(last)] += 1;
        }
        counts
    }
}

pub fn save_histogram(dir: &Path, name: &str, plot: &Histogram) -> Result<Vec<PathBuf>, String> {
    save_both!(dir, name, |root: &DrawingArea<_, Shift>| draw_histogram(root, plot))
}

fn draw_histogram<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &Histogram) -> Result<(), String> {
    root.fill(&WHITE).map_err(de)?;
    let (lo, hi) = plot.range;
    if !(hi > lo) || plot.bins == 0 {
        return Err("histogram: the range must be non-empty and the bins at least 1".into());
    }
    let counts = plot.counts();
    let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64 * 1.1;
    let area = root.titled(&plot.title, (FONT, 24)).map_err(de)?;
    let area = area.titled(&plot.subtitle, (FONT, 15)).map_err(de)?;
    let mut chart =
        ChartBuilder::on(&area).margin(16).x_label_area_size(50).y_label_area_size(60).build_cartesian_2d(lo..hi, 0.0..top).map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(plot.x_label.as_str())
        .y_desc("draws")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .x_label_formatter(&|v: &f64| fmt_num(*v))
        .y_label_formatter(&|v: &f64| fmt_num(*v))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(de)?;
    let width = (hi - lo) / counts.len() as f64;
    let fill = color_of("proposed");
    chart
        .draw_series(counts.iter().enumerate().map(|(i, c)| {
            let x = lo + i as f64 * width;
            Rectangle::new([(x, 0.0), (x + width, *c as f64)], fill.mix(0.7).filled())
        }))
        .map_err(de)?;
    for (k, (x, name)) in plot.marks.iter().enumerate() {
        let color = if k == 0 { BLACK } else { RED };
        chart
            .draw_series(DashedLineSeries::new(vec![(*x, 0.0), (*x, top)], 4, 4, color.stroke_width(2)))
            .map_err(de)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2)));
    }
    if !plot.marks.is_empty() {
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}
