//! PNG plots with `plotters` on its bitmap backend. The font is compiled in
//! (`assets/fonts/plot-sans.ttf`, DejaVu Sans), so drawing needs no system fonts.

use crate::error::{Error, Result};
use plotters::backend::RGBPixel;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

static FONT: &[u8] = include_bytes!("../../assets/fonts/plot-sans.ttf");

/// Register the bundled font as plotters' "sans-serif" (once per process).
pub fn ensure_font() -> Result<()> {
    static DONE: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "the bundled font assets/fonts/plot-sans.ttf is not a valid font".into())
    })
    .clone()
    .map_err(|reason| Error::Plot {
        path: "assets/fonts/plot-sans.ttf".into(),
        reason,
    })
}

/// Colour-blind-safe palette (Okabe and Ito); algorithm `i` gets `PALETTE[i % 7]`.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(213, 94, 0),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

/// The colour of the `i`-th algorithm.
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Image size in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub width: u32,
    pub height: u32,
}

impl Default for Size {
    fn default() -> Self {
        Size {
            width: 1200,
            height: 750,
        }
    }
}

/// Where the legend goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LegendAt {
    UpperLeft,
    UpperRight,
    LowerRight,
}

/// One line with a band: `(x, mean, lo, hi)` per point.
#[derive(Clone, Debug, PartialEq)]
pub struct BandSeries {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// A line plot with shaded bands.
#[derive(Clone, Debug, PartialEq)]
pub struct LinePlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// A line under the chart (what the band is, smoothing).
    pub note: String,
    /// Fixed y range (e.g. 0..100 for rates); bands are clipped to it.
    pub y_range: Option<(f64, f64)>,
    pub legend: LegendAt,
    pub series: Vec<BandSeries>,
}

/// Histograms, one panel per group sharing both axes, each normalised to percent of its
/// own values, the median marked.
#[derive(Clone, Debug, PartialEq)]
pub struct HistogramPlot {
    pub title: String,
    pub x_label: String,
    pub note: String,
    pub bins: usize,
    /// (legend label, colour, values).
    pub groups: Vec<(String, RGBColor, Vec<f64>)>,
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Plot {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Encode an RGB8 buffer as PNG.
pub fn encode_png(rgb: &[u8], size: Size, path: &Path) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, size.width, size.height, image::ExtendedColorType::Rgb8)
        .map_err(|e| plot_err(path, e))?;
    Ok(out)
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if (hi - lo).abs() < 1e-12 {
        let pad = if lo.abs() > 1e-9 { 0.1 * lo.abs() } else { 1.0 };
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn legend_pos(l: LegendAt) -> SeriesLabelPosition {
    match l {
        LegendAt::UpperLeft => SeriesLabelPosition::UpperLeft,
        LegendAt::UpperRight => SeriesLabelPosition::UpperRight,
        LegendAt::LowerRight => SeriesLabelPosition::LowerRight,
    }
}

/// Tick labels without trailing noise: 1500000 -> "1.5M", 0.25 -> "0.25".
pub fn tick(v: f64) -> String {
    tick_on_axis(v, v.abs())
}

/// Tick label of `v` on an axis reaching `axis_max` (absolute): one unit suffix for the
/// whole axis, so 2000 and 10000 read "2k" and "10k", not "2000" and "10k".
pub fn tick_on_axis(v: f64, axis_max: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if v == 0.0 {
        "0".into()
    } else if axis_max >= 1e6 {
        format!("{}M", trim(format!("{:.2}", v / 1e6)))
    } else if axis_max >= 1e4 {
        format!("{}k", trim(format!("{:.1}", v / 1e3)))
    } else if axis_max >= 100.0 {
        format!("{v:.0}")
    } else {
        trim(format!("{v:.3}"))
    }
}

/// Tick label of `v` on an axis from `lo` to `hi`: [`tick_on_axis`]'s unit suffix, with
/// as many decimals as the range needs for its ticks to read apart. Plotters puts at
/// most about ten ticks on an axis, so they are at least a tenth of the range apart: one
/// decimal beyond that step's first digit tells them apart (an evaluation return from
/// -314.6 to -313.9 read "-314" on three ticks).
pub fn tick_on_range(v: f64, lo: f64, hi: f64) -> String {
    let axis_max = lo.abs().max(hi.abs());
    let (scale, suffix, base_decimals) = if axis_max >= 1e6 {
        (1e6, "M", 2)
    } else if axis_max >= 1e4 {
        (1e3, "k", 1)
    } else if axis_max >= 100.0 {
        (1.0, "", 0)
    } else {
        (1.0, "", 3)
    };
    let span = (hi - lo).abs() / scale;
    let needed = if span.is_finite() && span > 0.0 {
        ((10.0 / span).log10().ceil() + 1.0).clamp(0.0, 9.0) as usize
    } else {
        0
    };
    let decimals = needed.max(base_decimals);
    if v == 0.0 {
        return "0".into();
    }
    let mut text = format!("{:.decimals$}", v / scale);
    if text.contains('.') {
        text = text.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if text == "-0" {
        text = "0".into();
    }
    format!("{text}{suffix}")
}

struct Fonts {
    title: u32,
    label: u32,
    tick: u32,
    note: u32,
}

fn fonts(size: Size) -> Fonts {
    let h = size.height.max(200);
    Fonts {
        title: (h / 26).max(12),
        label: (h / 38).max(10),
        tick: (h / 46).max(9),
        note: (h / 48).max(9),
    }
}

/// Draw `plot` and return the PNG bytes (`path` only names the plot in errors).
pub fn render_lines(plot: &LinePlot, size: Size, path: &Path) -> Result<Vec<u8>> {
    render_png(size, path, |root| draw_lines(root, plot, size))
}

type Area<'a> = DrawingArea<BitMapBackend<'a, RGBPixel>, plotters::coord::Shift>;

/// A white `size` canvas drawn on by `draw`, as PNG bytes.
fn render_png(
    size: Size,
    path: &Path,
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<Vec<u8>> {
    ensure_font()?;
    let mut buf = vec![255u8; size.width as usize * size.height as usize * 3];
    {
        let backend =
            BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut buf, (size.width, size.height))
                .map_err(|e| plot_err(path, e))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        draw(&root).map_err(|e| plot_err(path, e))?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    encode_png(&buf, size, path)
}
type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

fn split_note<'a>(root: &Area<'a>, size: Size, f: &Fonts) -> (Area<'a>, Area<'a>) {
    let note_h = (f.note * 2).min(size.height / 4);
    root.split_vertically(size.height.saturating_sub(note_h))
}

fn draw_note(area: &Area<'_>, note: &str, f: &Fonts) -> DrawResult {
    if !note.is_empty() {
        let style = ("sans-serif", f.note)
            .into_font()
            .color(&RGBColor(60, 60, 60));
        area.draw_text(note, &style, (12, (f.note / 3) as i32))?;
    }
    Ok(())
}

fn draw_lines(root: &Area<'_>, plot: &LinePlot, size: Size) -> DrawResult {
    let f = fonts(size);
    let (chart_area, note_area) = split_note(root, size, &f);
    draw_note(&note_area, &plot.note, &f)?;

    let all = plot.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, m, lo, hi) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(lo).min(m);
        y1 = y1.max(hi).max(m);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let x0 = x0.min(0.0);
    let x1 = if x1 <= x0 { x0 + 1.0 } else { x1 };
    let (y0, y1) = plot.y_range.unwrap_or_else(|| padded(y0, y1));
    let clip = |v: f64| v.clamp(y0, y1);

    let mut chart = ChartBuilder::on(&chart_area)
        .caption(&plot.title, ("sans-serif", f.title))
        .margin(f.label)
        .x_label_area_size(f.label * 3)
        .y_label_area_size(f.label * 4)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(plot.x_label.as_str())
        .y_desc(plot.y_label.as_str())
        .axis_desc_style(("sans-serif", f.label))
        .label_style(("sans-serif", f.tick))
        .x_label_formatter(&|v| tick_on_range(*v, x0, x1))
        .y_label_formatter(&|v| tick_on_range(*v, y0, y1))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()?;

    // Bands first so every line stays visible on top of all bands.
    for s in &plot.series {
        if s.points.len() >= 2 {
            let mut poly: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, clip(p.3))).collect();
            poly.extend(s.points.iter().rev().map(|p| (p.0, clip(p.2))));
            chart.draw_series(std::iter::once(Polygon::new(
                poly,
                s.color.mix(0.18).filled(),
            )))?;
        }
    }
    for s in &plot.series {
        let c = s.color;
        let line = s.points.iter().map(|p| (p.0, clip(p.1)));
        chart
            .draw_series(LineSeries::new(line, c.stroke_width(2)))?
            .label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
        if s.points.len() <= 40 {
            // Few points: mark them, a lone point has no line at all.
            chart.draw_series(
                s.points
                    .iter()
                    .map(|p| Circle::new((p.0, clip(p.1)), 3, c.filled())),
            )?;
        }
    }
    if !plot.series.is_empty() {
        chart
            .configure_series_labels()
            .position(legend_pos(plot.legend))
            .label_font(("sans-serif", f.label))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(150, 150, 150))
            .draw()?;
    }
    Ok(())
}

/// Draw `plot` and return the PNG bytes.
pub fn render_histogram(plot: &HistogramPlot, size: Size, path: &Path) -> Result<Vec<u8>> {
    render_png(size, path, |root| draw_histogram(root, plot, size))
}

/// Bin edges shared by all groups: `bins` equal bins from 0 (or the minimum, if
/// negative) to the maximum.
fn bin_edges(groups: &[(String, RGBColor, Vec<f64>)], bins: usize) -> (f64, f64) {
    let vals = groups.iter().flat_map(|g| g.2.iter().copied());
    let (lo, hi) = vals.fold((0.0f64, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let hi = if hi <= lo { lo + 1.0 } else { hi };
    // One extra sliver so the maximum falls inside the last bin.
    (lo, hi + (hi - lo) * 1e-9 + f64::EPSILON * bins as f64)
}

/// Percent of `values` in each of `bins` bins over `[lo, hi)`.
pub fn histogram_percent(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<f64> {
    let bins = bins.max(1);
    let mut counts = vec![0usize; bins];
    let w = (hi - lo) / bins as f64;
    for &v in values {
        let k = (((v - lo) / w).floor().max(0.0) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let n = values.len().max(1) as f64;
    counts.iter().map(|&c| 100.0 * c as f64 / n).collect()
}

fn draw_histogram(root: &Area<'_>, plot: &HistogramPlot, size: Size) -> DrawResult {
    let f = fonts(size);
    let (chart_area, note_area) = split_note(root, size, &f);
    draw_note(&note_area, &plot.note, &f)?;
    let body = chart_area
        .margin(f.tick / 2, 0, 0, 0)
        .titled(&plot.title, ("sans-serif", f.title))?;
    let bins = plot.bins.max(1);
    let (lo, hi) = bin_edges(&plot.groups, bins);
    let w = (hi - lo) / bins as f64;
    let shares: Vec<Vec<f64>> = plot
        .groups
        .iter()
        .map(|g| histogram_percent(&g.2, lo, hi, bins))
        .collect();
    // One y scale for all panels, so bar heights compare across algorithms.
    let ymax = shares
        .iter()
        .flatten()
        .copied()
        .fold(0.0f64, f64::max)
        .max(1.0)
        * 1.15;
    let n = plot.groups.len().max(1);
    let panels = body.split_evenly((n, 1));
    for (k, (panel, ((label, c, values), share))) in panels
        .iter()
        .zip(plot.groups.iter().zip(&shares))
        .enumerate()
    {
        let c = *c;
        let last = k + 1 == n;
        let mut chart = ChartBuilder::on(panel)
            .margin_left(f.label)
            .margin_right(f.label * 2)
            .margin_top(f.label + f.label / 2)
            .x_label_area_size(if last { f.label * 3 } else { f.tick * 2 })
            .y_label_area_size(f.label * 4)
            .build_cartesian_2d(lo..hi, 0.0..ymax)?;
        let xfmt = |v: &f64| tick_on_range(*v, lo, hi);
        let yfmt = |v: &f64| tick_on_range(*v, 0.0, ymax);
        let mut mesh = chart.configure_mesh();
        mesh.y_desc("% of rollouts")
            .axis_desc_style(("sans-serif", f.label))
            .label_style(("sans-serif", f.tick))
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .y_labels(4)
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215));
        if last {
            mesh.x_desc(plot.x_label.as_str());
        }
        mesh.draw()?;
        if values.is_empty() {
            let style = ("sans-serif", f.label)
                .into_font()
                .color(&RGBColor(90, 90, 90));
            panel.draw_text(
                &format!("{label}: no successful test rollouts"),
                &style,
                ((size.width / 3) as i32, (f.label * 2) as i32),
            )?;
            continue;
        }
        // Filled bars, then their outlines on top.
        for style in [c.mix(0.55).filled(), c.stroke_width(1)] {
            chart.draw_series(share.iter().enumerate().filter(|(_, &p)| p > 0.0).map(
                |(b, &p)| {
                    let x = lo + b as f64 * w;
                    Rectangle::new([(x, 0.0), (x + w, p)], style)
                },
            ))?;
        }
        if let Some(m) = super::stats::median(values) {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(m, 0.0), (m, ymax)],
                BLACK.stroke_width(2),
            )))?;
        }
        // The panel's label sits above its plot area, clear of the bars.
        let style = ("sans-serif", f.label).into_font().color(&c);
        panel.draw_text(label, &style, ((f.label * 5) as i32, 0))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(1_500_000.0), "1.5M");
        assert_eq!(tick(25_000.0), "25k");
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(150.0), "150");
        assert_eq!(tick(0.0), "0");
    }

    #[test]
    fn tick_labels_of_a_narrow_range_are_distinct() {
        use plotters::coord::ranged1d::Ranged;
        use plotters::coord::types::RangedCoordf64;
        // The eval return of a run stuck near -314 (it read "-314" three times), a
        // success rate near 1, step counts, and ordinary ranges.
        for (lo, hi) in [
            (-314.6, -313.9),
            (-314.52, -314.47),
            (0.9991, 0.9999),
            (38_400.0, 38_410.0),
            (5_760_000.0, 5_760_300.0),
            (-340.0, -300.0),
            (0.0, 1.0),
            (0.0, 15_000.0),
        ] {
            let points = RangedCoordf64::from(lo..hi).key_points(10usize);
            assert!(points.len() >= 2, "{lo}..{hi}: {points:?}");
            let labels: Vec<String> = points.iter().map(|&v| tick_on_range(v, lo, hi)).collect();
            let mut unique = labels.clone();
            unique.dedup();
            assert_eq!(unique, labels, "{lo}..{hi}");
        }
        // Wide ranges keep their short labels.
        assert_eq!(tick_on_range(-320.0, -340.0, -300.0), "-320");
        assert_eq!(tick_on_range(0.25, 0.0, 1.0), "0.25");
        assert_eq!(tick_on_range(10_000.0, 0.0, 15_000.0), "10k");
        assert_eq!(tick_on_range(-314.5, -314.6, -313.9), "-314.5");
        assert_eq!(tick_on_range(-1e-12, -1.0, 1.0), "0");
    }

    #[test]
    fn histogram_shares_sum_to_100_and_keep_the_maximum() {
        let v = [0.0, 1.0, 2.0, 3.0, 9.99, 10.0];
        let p = histogram_percent(&v, 0.0, 10.0 + 1e-9, 5);
        assert!((p.iter().sum::<f64>() - 100.0).abs() < 1e-9);
        assert!((p[4] - 200.0 / 6.0).abs() < 1e-9, "{p:?}");
    }
}
