//! The report's charts: learning curves, histograms and scatter plots, drawn
//! to PNG through plotters' bitmap backend with the system's sans-serif font.

use crate::error::{Result, SweepError};
use crate::report::fmt_num;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn plot_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> SweepError + '_ {
    move |e| SweepError::Plot {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Registers the system's sans-serif font (found by font-kit, as plotters'
/// `ttf` feature finds it) as plotters' `"sans-serif"`, once; false if there is
/// none. Plotters draws it through ab_glyph: its `ttf` path rasterises each
/// glyph through font-kit, whose blit clips a glyph that starts left of its
/// origin without offsetting the source, so the glyph loses its rightmost
/// pixel column and moves one pixel right. DejaVu Sans' J, j, T and Y start
/// there at every size, and at legend sizes J's stem is that column: "Joint"
/// read ",oint".
fn sans_serif_registered() -> bool {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REGISTERED.get_or_init(|| {
        use font_kit::{family_name::FamilyName, properties::Properties, source::SystemSource};
        let font = SystemSource::new()
            .select_best_match(&[FamilyName::SansSerif], &Properties::new())
            .ok()
            .and_then(|handle| handle.load().ok());
        let Some(bytes) = font.and_then(|f| f.copy_font_data()) else {
            return false;
        };
        // Plotters keeps a registered font for the process's life.
        let bytes: &'static [u8] = Box::leak(bytes.to_vec().into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
    })
}

/// Draws into a PNG at `path` (through a temporary file). `draw` gets the whole
/// area and whether to draw text; when text fails (no usable font) the plot is
/// drawn again without it. Returns whether text was drawn.
pub fn png(
    path: &Path,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend, Shift>, bool) -> std::result::Result<(), String>,
) -> Result<bool> {
    let mut text = sans_serif_registered();
    stein_nn::write_atomic_with(path, |tmp| {
        let attempt = |text: bool| -> std::result::Result<(), String> {
            let root = BitMapBackend::new(tmp, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            draw(&root, text)?;
            root.present().map_err(|e| e.to_string())
        };
        if !text || attempt(true).is_err() {
            text = false;
            attempt(false).map_err(std::io::Error::other)?;
        }
        Ok::<(), std::io::Error>(())
    })
    .map_err(plot_err(path))?;
    Ok(text)
}

/// A chart of the report's plots: f64 on both axes, drawn to a PNG.
pub type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes of a chart, without a grid: about `ticks` ticks per axis, written
/// as a reader writes them ([`tick_label`]), and the axes' descriptions if
/// given; without `text` (no usable font), the axes are not drawn.
pub fn draw_axes(
    chart: &mut Chart,
    text: bool,
    ticks: usize,
    desc: Option<(&str, &str)>,
) -> std::result::Result<(), String> {
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh()
        .x_labels(ticks)
        .y_labels(ticks)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v));
    match (text, desc) {
        (false, _) => {
            mesh.disable_x_axis().disable_y_axis();
        }
        (true, Some((x, y))) => {
            mesh.x_desc(x).y_desc(y);
        }
        (true, None) => {}
    }
    mesh.draw().map_err(|e| e.to_string())
}

/// One histogram panel: a title and the samples.
pub struct HistPanel {
    pub title: String,
    pub samples: Vec<f64>,
}

/// Histograms (normalised to densities) of 1-D samples over a density curve, one
/// panel per entry on a `rows x cols` grid.
pub fn histogram_panels(
    path: &Path,
    grid: (usize, usize),
    panels: &[HistPanel],
    density: &dyn Fn(f64) -> f64,
    x_range: (f64, f64),
    y_max: f64,
    bins: usize,
) -> Result<bool> {
    let (rows, cols) = grid;
    let size = (360 * cols as u32, 280 * rows as u32);
    png(path, size, |root, text| {
        let areas = root.split_evenly((rows, cols));
        for (area, panel) in areas.iter().zip(panels) {
            let mut builder = ChartBuilder::on(area);
            builder.margin(8);
            if text {
                builder
                    .caption(&panel.title, ("sans-serif", 18))
                    .x_label_area_size(24)
                    .y_label_area_size(36);
            }
            let mut chart = builder
                .build_cartesian_2d(x_range.0..x_range.1, 0.0..y_max)
                .map_err(|e| e.to_string())?;
            draw_axes(&mut chart, text, 8, None)?;
            let width = (x_range.1 - x_range.0) / bins as f64;
            let mut counts = vec![0usize; bins];
            for &v in &panel.samples {
                let b = ((v - x_range.0) / width).floor();
                if b >= 0.0 && (b as usize) < bins {
                    counts[b as usize] += 1;
                }
            }
            let n = panel.samples.len().max(1) as f64;
            chart
                .draw_series(counts.iter().enumerate().map(|(b, &c)| {
                    let x0 = x_range.0 + b as f64 * width;
                    let h = (c as f64 / (n * width)).min(y_max);
                    Rectangle::new([(x0, 0.0), (x0 + width, h)], BLUE.mix(0.45).filled())
                }))
                .map_err(|e| e.to_string())?;
            let steps = 400;
            chart
                .draw_series(LineSeries::new(
                    (0..=steps).map(|i| {
                        let x = x_range.0 + (x_range.1 - x_range.0) * i as f64 / steps as f64;
                        (x, density(x).min(y_max))
                    }),
                    RED.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// A scatter plot of 2-D samples with marked centres, on a square range.
pub fn scatter(
    path: &Path,
    title: &str,
    points: &[(f64, f64)],
    centres: &[(f64, f64)],
    range: f64,
) -> Result<bool> {
    png(path, (560, 560), |root, text| {
        let mut builder = ChartBuilder::on(root);
        builder.margin(10);
        if text {
            builder
                .caption(title, ("sans-serif", 18))
                .x_label_area_size(28)
                .y_label_area_size(36);
        }
        let mut chart = builder
            .build_cartesian_2d(-range..range, -range..range)
            .map_err(|e| e.to_string())?;
        draw_axes(&mut chart, text, 10, None)?;
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|(x, y)| x.abs() < range && y.abs() < range)
                    .map(|&p| Circle::new(p, 2, BLUE.mix(0.5).filled())),
            )
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(
                centres
                    .iter()
                    .map(|&p| Cross::new(p, 7, RED.stroke_width(3))),
            )
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// One learning curve: the mean over seeds with a band (e.g. min to max).
pub struct Curve {
    pub label: String,
    /// `(x, mean, low, high)` per point.
    pub points: Vec<(f64, f64, f64, f64)>,
    /// The paper's figure for this curve, drawn as a dashed line in its colour.
    pub reference: Option<f64>,
}

impl Curve {
    /// The mean, min and max over seeds of per-seed series `runs[seed][i]` at
    /// `x[i]`; points where no seed has a finite value are left out.
    pub fn over_seeds(label: &str, x: &[f64], runs: &[Vec<f64>]) -> Self {
        let points = x
            .iter()
            .enumerate()
            .filter_map(|(i, &xi)| {
                let v: Vec<f64> = runs
                    .iter()
                    .filter_map(|r| r.get(i).copied())
                    .filter(|v| v.is_finite())
                    .collect();
                if v.is_empty() {
                    return None;
                }
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                Some((xi, mean, lo, hi))
            })
            .collect();
        Curve {
            label: label.to_string(),
            points,
            reference: None,
        }
    }

    /// The curve with the paper's figure `v` beside it (a dashed line); a
    /// non-finite `v` draws none.
    pub fn with_reference(mut self, v: f64) -> Self {
        self.reference = v.is_finite().then_some(v);
        self
    }
}

/// An axis tick as a reader writes it: whole numbers without a decimal point,
/// thousands as `k` (`100000` as `100k`), others to four significant figures
/// without trailing zeros.
pub fn tick_label(v: f64) -> String {
    let whole = (v - v.round()).abs() < 1e-9 * v.abs().max(1.0);
    if whole && v.abs() >= 10_000.0 && (v / 1000.0).fract() == 0.0 {
        format!("{}k", (v / 1000.0) as i64)
    } else if whole {
        format!("{}", v.round() as i64)
    } else {
        let s = fmt_num(v);
        if s.contains('.') && !s.contains('e') {
            s.trim_end_matches('0').to_string()
        } else {
            s
        }
    }
}

/// Learning curves, one panel per `(title, curves)`, side by side: each curve
/// its mean as a line over a translucent band.
pub fn curve_panels(
    path: &Path,
    panels: &[(String, Vec<Curve>)],
    x_label: &str,
    y_label: &str,
) -> Result<bool> {
    const COLOURS: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    let size = (480 * panels.len().max(1) as u32, 360);
    png(path, size, |root, text| {
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, (title, curves)) in areas.iter().zip(panels) {
            let all = curves.iter().flat_map(|c| c.points.iter());
            let (mut x0, mut x1, mut y0, mut y1) = (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            );
            for &(x, _, lo, hi) in all {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(lo);
                y1 = y1.max(hi);
            }
            for r in curves.iter().filter_map(|c| c.reference) {
                y0 = y0.min(r);
                y1 = y1.max(r);
            }
            if !(x0.is_finite() && y0.is_finite()) {
                continue;
            }
            if x1 <= x0 {
                x1 = x0 + 1.0;
            }
            let pad = ((y1 - y0) * 0.05).max(1e-6);
            let mut builder = ChartBuilder::on(area);
            builder.margin(10);
            if text {
                builder
                    .caption(title, ("sans-serif", 18))
                    .x_label_area_size(40)
                    .y_label_area_size(60);
            }
            let mut chart = builder
                .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
                .map_err(|e| e.to_string())?;
            draw_axes(&mut chart, text, 6, Some((x_label, y_label)))?;
            for (k, c) in curves.iter().enumerate() {
                let colour = COLOURS[k % COLOURS.len()];
                let mut band: Vec<(f64, f64)> = c.points.iter().map(|p| (p.0, p.3)).collect();
                band.extend(c.points.iter().rev().map(|p| (p.0, p.2)));
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        band,
                        colour.mix(0.2).filled(),
                    )))
                    .map_err(|e| e.to_string())?;
                let line = chart
                    .draw_series(LineSeries::new(
                        c.points.iter().map(|p| (p.0, p.1)),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| e.to_string())?;
                if text {
                    line.label(c.label.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                }
                if let Some(r) = c.reference {
                    chart
                        .draw_series(DashedLineSeries::new(
                            [(x0, r), (x1, r)],
                            8,
                            6,
                            colour.stroke_width(1),
                        ))
                        .map_err(|e| e.to_string())?;
                }
            }
            if text && curves.iter().any(|c| c.reference.is_some()) {
                // One legend entry for every dashed line.
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                    .map_err(|e| e.to_string())?
                    .label("dashed: the paper's figure")
                    .legend(|(x, y)| {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (6, 0)], BLACK)
                            + PathElement::new(vec![(12, 0), (18, 0)], BLACK)
                    });
            }
            if text {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::LowerRight)
                    .draw()
                    .map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_read_as_whole_numbers_where_they_are() {
        assert_eq!(tick_label(100.0), "100");
        assert_eq!(tick_label(-200.0), "-200");
        assert_eq!(tick_label(100_000.0), "100k");
        assert_eq!(tick_label(12_500.0), "12500");
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(0.0), "0");
    }
}
