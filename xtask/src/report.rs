//! Outputs: summary.json, metrics.csv and report.md of each experiment, the joint
//! report.md of a run, and the plot helpers (PNG through plotters' bitmap backend).

use crate::error::{Result, XtaskError};
use crate::experiments::Metric;
use crate::sweep::{commit, temp_path, write_atomic, Finished};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::{json, Map, Value};
use std::fmt::Write as _;
use std::path::Path;

/// A number for tables: four significant figures, scientific when tiny or huge.
pub fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.3e}")
    }
}

fn num(v: f64) -> Value {
    // serde_json writes non-finite floats as null.
    json!(v)
}

/// The summary.json object of a finished experiment.
pub fn summary_json(f: &Finished) -> Value {
    let o = &f.outcome;
    let mut metrics = Map::new();
    let mut spread = Map::new();
    let mut paper = Map::new();
    let mut thresholds = Map::new();
    for m in &o.metrics {
        metrics.insert(m.key.clone(), num(m.value));
        if let Some(s) = m.spread {
            spread.insert(m.key.clone(), num(s));
        }
        if let Some(p) = m.paper {
            paper.insert(m.key.clone(), num(p));
        }
        if let Some(t) = &m.threshold {
            thresholds.insert(
                m.key.clone(),
                json!({"op": t.op.symbol(), "value": t.value, "pass": m.pass(), "source": t.source}),
            );
        }
    }
    json!({
        "experiment": f.experiment.name,
        "description": f.experiment.description,
        "reproduces": f.experiment.paper,
        "profile": f.profile.name(),
        "seeds": f.seeds,
        "wall_s": f.wall_s,
        "metrics": metrics,
        "spread": spread,
        "paper": paper,
        "thresholds": thresholds,
        "config": Value::Object(o.config.clone()),
        "notes": o.notes,
        "files": o.files,
    })
}

/// metrics.csv text.
pub fn csv(f: &Finished) -> String {
    let t = &f.outcome.table;
    let mut s = t.header.join(",");
    s.push('\n');
    for r in &t.rows {
        let cells: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

fn metric_row(m: &Metric) -> String {
    let measured = match m.spread {
        Some(s) => format!("{} ± {}", fmt_num(m.value), fmt_num(s)),
        None => fmt_num(m.value),
    };
    let paper = m.paper.map_or(String::new(), fmt_num);
    let (threshold, pass) = match (&m.threshold, m.pass()) {
        (Some(t), Some(p)) => (
            format!("{} {} ({})", t.op.symbol(), fmt_num(t.value), t.source),
            if p { "yes" } else { "**no**" }.to_string(),
        ),
        _ => (String::new(), String::new()),
    };
    format!(
        "| `{}` | {measured} | {paper} | {threshold} | {pass} |\n",
        m.key
    )
}

/// The metric table of an experiment.
fn metric_table(f: &Finished) -> String {
    let mut s =
        String::from("| metric | measured | paper | threshold | pass |\n|---|---|---|---|---|\n");
    for m in &f.outcome.metrics {
        s.push_str(&metric_row(m));
    }
    s
}

/// (passed, total) thresholds.
pub fn pass_count(f: &Finished) -> (usize, usize) {
    let checks: Vec<bool> = f.outcome.metrics.iter().filter_map(|m| m.pass()).collect();
    (checks.iter().filter(|p| **p).count(), checks.len())
}

/// The body of an experiment's report; `link_prefix` goes before file names.
fn experiment_body(f: &Finished, link_prefix: &str) -> String {
    let mut s = String::new();
    let e = &f.experiment;
    let _ = writeln!(s, "{}\n", e.description);
    let _ = writeln!(s, "Reproduces: {}\n", e.paper);
    let _ = writeln!(
        s,
        "Profile `{}`, seeds 0..{}, {:.1} s.\n",
        f.profile.name(),
        f.seeds,
        f.wall_s
    );
    s.push_str(&metric_table(f));
    s.push('\n');
    for m in &f.outcome.metrics {
        let _ = writeln!(s, "- `{}`: {}", m.key, m.about);
    }
    if !f.outcome.notes.is_empty() {
        s.push('\n');
        for n in &f.outcome.notes {
            let _ = writeln!(s, "- {n}");
        }
    }
    for file in &f.outcome.files {
        if file.ends_with(".png") || file.ends_with(".svg") {
            let _ = writeln!(s, "\n![{file}]({link_prefix}{file})");
        }
    }
    s
}

/// report.md of one experiment.
pub fn experiment_markdown(f: &Finished) -> String {
    format!("# {}\n\n{}", f.experiment.name, experiment_body(f, ""))
}

/// The joint report.md of a run.
pub fn joint_markdown(done: &[Finished]) -> String {
    let mut s = String::from("# steinrl: reproduced results\n\n");
    s.push_str(
        "| experiment | profile | seeds | thresholds passed | wall (s) |\n|---|---|---|---|---|\n",
    );
    for f in done {
        let (p, t) = pass_count(f);
        let _ = writeln!(
            s,
            "| [{0}](#{0}) | {1} | {2} | {3}/{4} | {5:.1} |",
            f.experiment.name,
            f.profile.name(),
            f.seeds,
            p,
            t,
            f.wall_s
        );
    }
    for f in done {
        let prefix = format!("{}/", f.experiment.name);
        let _ = write!(
            s,
            "\n## {}\n\n{}",
            f.experiment.name,
            experiment_body(f, &prefix)
        );
    }
    s
}

/// Writes summary.json, metrics.csv and report.md into `dir`.
pub fn write_experiment(dir: &Path, f: &Finished) -> Result<()> {
    let summary = serde_json::to_string_pretty(&summary_json(f))?;
    write_atomic(&dir.join("summary.json"), summary.as_bytes())?;
    write_atomic(&dir.join("metrics.csv"), csv(f).as_bytes())?;
    write_atomic(&dir.join("report.md"), experiment_markdown(f).as_bytes())
}

/// One line for the terminal.
pub fn one_line(f: &Finished) -> String {
    let (p, t) = pass_count(f);
    let figures: Vec<String> = f
        .outcome
        .metrics
        .iter()
        .take(6)
        .map(|m| format!("{}={}", m.key, fmt_num(m.value)))
        .collect();
    format!(
        "{}: thresholds {p}/{t} passed ({:.1} s): {}",
        f.experiment.name,
        f.wall_s,
        figures.join(" ")
    )
}

fn plot_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> XtaskError + '_ {
    move |e| XtaskError::Plot {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Draws into a PNG at `path` (through a temporary file). `draw` gets the whole
/// area and whether to draw text; when text fails (no usable font) the plot is
/// drawn again without it. Returns whether text was drawn.
pub fn png(
    path: &Path,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend, Shift>, bool) -> std::result::Result<(), String>,
) -> Result<bool> {
    let tmp = temp_path(path);
    let attempt = |text: bool| -> std::result::Result<(), String> {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root, text)?;
        root.present().map_err(|e| e.to_string())
    };
    let text = match attempt(true) {
        Ok(()) => true,
        Err(_) => {
            attempt(false).map_err(plot_err(path))?;
            false
        }
    };
    commit(&tmp, path)?;
    Ok(text)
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
            let mut mesh = chart.configure_mesh();
            mesh.disable_mesh();
            if !text {
                mesh.disable_x_axis().disable_y_axis();
            }
            mesh.draw().map_err(|e| e.to_string())?;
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
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh();
        if !text {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| e.to_string())?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_four_significant_figures() {
        assert_eq!(fmt_num(0.666_666), "0.6667");
        assert_eq!(fmt_num(4.555_55), "4.556");
        assert_eq!(fmt_num(123.456), "123.5");
        assert_eq!(fmt_num(1.5e-5), "1.500e-5");
        assert_eq!(fmt_num(0.0), "0");
    }
}
