//! Outputs: summary.json, metrics.csv and report.md of each experiment, the joint
//! report.md and report.html of a run, and the plot helpers (PNG through
//! plotters' bitmap backend).
//!
//! Nothing here depends on the run itself (no wall times, no dates): the reports
//! are a function of the cells, the commit and the canonical command, so a
//! resumed, sharded or merged sweep writes the same bytes as an uninterrupted one.

use crate::error::{Result, SweepError};
use crate::experiment::{Finished, Metric};
use crate::store::{self, write_atomic};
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
        "experiment": f.name,
        "description": f.description,
        "reproduces": f.paper,
        "profile": f.profile.name(),
        "seeds": f.seeds.as_slice(),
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

/// The seeds column of the joint tables: the count for seeds `0..N`, else the
/// seeds in `--seeds` syntax (`10..20`, `3,7,11`).
fn seeds_column(f: &Finished) -> String {
    if f.seeds.is_count() {
        f.seeds.len().to_string()
    } else {
        f.seeds.spec()
    }
}

/// The body of an experiment's report; `link_prefix` goes before file names.
fn experiment_body(f: &Finished, link_prefix: &str) -> String {
    let mut s = String::new();
    let e = f;
    let _ = writeln!(s, "{}\n", e.description);
    let _ = writeln!(s, "Reproduces: {}\n", e.paper);
    let _ = writeln!(
        s,
        "Profile `{}`, {}.\n",
        f.profile.name(),
        f.seeds.describe()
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
    if !f.numeric_paths.is_empty() {
        let _ = writeln!(s, "\n{}", crate::numeric::describe(&f.numeric_paths));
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
    format!("# {}\n\n{}", f.name, experiment_body(f, ""))
}

/// Where a report comes from: the commit and the command that reproduces it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Provenance {
    /// `git rev-parse HEAD` when the sweep ran, or "unknown".
    pub commit: String,
    /// The canonical command (built from the parsed settings, not argv).
    pub command: String,
}

/// The table of every metric of every experiment.
fn all_metrics_markdown(done: &[Finished]) -> String {
    let mut s = String::from(
        "| experiment | metric | measured | paper | threshold | pass |\n|---|---|---|---|---|---|\n",
    );
    for f in done {
        for m in &f.outcome.metrics {
            let _ = write!(s, "| {} {}", f.name, metric_row(m));
        }
    }
    s
}

/// The joint report.md of a run.
pub fn joint_markdown(done: &[Finished], prov: &Provenance) -> String {
    let mut s = String::from("# steinrl: reproduced results\n\n");
    let _ = writeln!(s, "Commit `{}`.\n", prov.commit);
    let _ = writeln!(s, "Command: `{}`\n", prov.command);
    s.push_str("| experiment | profile | seeds | thresholds passed |\n|---|---|---|---|\n");
    for f in done {
        let (p, t) = pass_count(f);
        let _ = writeln!(
            s,
            "| [{0}](#{0}) | {1} | {2} | {3}/{4} |",
            f.name,
            f.profile.name(),
            seeds_column(f),
            p,
            t,
        );
    }
    s.push_str("\n## Every metric\n\n");
    s.push_str(&all_metrics_markdown(done));
    for f in done {
        let prefix = format!("{}/", f.name);
        let _ = write!(s, "\n## {}\n\n{}", f.name, experiment_body(f, &prefix));
    }
    s
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Text for HTML: `&`, `<`, `>` and `"` escaped, `code` spans kept.
fn html_text(t: &str) -> String {
    let esc = t
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;");
    let mut out = String::new();
    for (i, part) in esc.split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{part}</code>");
        } else {
            out.push_str(part);
        }
    }
    out
}

fn metric_cells_html(m: &Metric) -> String {
    let measured = match m.spread {
        Some(s) => format!("{} ± {}", fmt_num(m.value), fmt_num(s)),
        None => fmt_num(m.value),
    };
    let paper = m.paper.map_or(String::new(), fmt_num);
    let (threshold, pass) = match (&m.threshold, m.pass()) {
        (Some(t), Some(p)) => (
            html_text(&format!(
                "{} {} ({})",
                t.op.symbol(),
                fmt_num(t.value),
                t.source
            )),
            if p {
                "<td class=\"pass\">yes</td>"
            } else {
                "<td class=\"fail\">no</td>"
            },
        ),
        _ => (String::new(), "<td></td>"),
    };
    format!(
        "<td><code>{}</code></td><td>{measured}</td><td>{paper}</td><td>{threshold}</td>{pass}",
        html_text(&m.key)
    )
}

/// The joint report.html: self-contained, the plots embedded as data URIs read
/// from the experiments' folders under `out`.
pub fn joint_html(out: &Path, done: &[Finished], prov: &Provenance) -> Result<String> {
    let mut s = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>steinrl: reproduced results</title>\n<style>\n\
         body{font-family:sans-serif;max-width:72em;margin:2em auto;padding:0 1em;line-height:1.4}\n\
         table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:.25em .6em;text-align:left}\n\
         th{background:#eee}.pass{color:#060}.fail{color:#b00;font-weight:bold}img{max-width:100%}\n\
         </style></head><body>\n<h1>steinrl: reproduced results</h1>\n",
    );
    let _ = writeln!(
        s,
        "<p>Commit <code>{}</code>.</p>\n<p>Command: <code>{}</code></p>",
        html_text(&prov.commit),
        html_text(&prov.command)
    );
    s.push_str("<table><tr><th>experiment</th><th>profile</th><th>seeds</th><th>thresholds passed</th></tr>\n");
    for f in done {
        let (p, t) = pass_count(f);
        let _ = writeln!(
            s,
            "<tr><td><a href=\"#{0}\">{0}</a></td><td>{1}</td><td>{2}</td><td>{3}/{4}</td></tr>",
            f.name,
            f.profile.name(),
            html_text(&seeds_column(f)),
            p,
            t
        );
    }
    s.push_str("</table>\n<h2>Every metric</h2>\n<table><tr><th>experiment</th><th>metric</th><th>measured</th><th>paper</th><th>threshold</th><th>pass</th></tr>\n");
    for f in done {
        for m in &f.outcome.metrics {
            let _ = writeln!(s, "<tr><td>{}</td>{}</tr>", f.name, metric_cells_html(m));
        }
    }
    s.push_str("</table>\n");
    for f in done {
        let e = f;
        let _ = writeln!(s, "<h2 id=\"{0}\">{0}</h2>", e.name);
        let _ = writeln!(
            s,
            "<p>{}</p>\n<p>Reproduces: {}</p>\n<p>Profile <code>{}</code>, {}.</p>",
            html_text(e.description),
            html_text(e.paper),
            f.profile.name(),
            f.seeds.describe()
        );
        s.push_str("<table><tr><th>metric</th><th>measured</th><th>paper</th><th>threshold</th><th>pass</th></tr>\n");
        for m in &f.outcome.metrics {
            let _ = writeln!(s, "<tr>{}</tr>", metric_cells_html(m));
        }
        s.push_str("</table>\n<ul>\n");
        for m in &f.outcome.metrics {
            let _ = writeln!(
                s,
                "<li><code>{}</code>: {}</li>",
                html_text(&m.key),
                html_text(&m.about)
            );
        }
        for n in &f.outcome.notes {
            let _ = writeln!(s, "<li>{}</li>", html_text(n));
        }
        s.push_str("</ul>\n");
        for file in &f.outcome.files {
            if let Some(mime) = file
                .ends_with(".png")
                .then_some("image/png")
                .or(file.ends_with(".svg").then_some("image/svg+xml"))
            {
                let path = out.join(e.name).join(file);
                let bytes = std::fs::read(&path).map_err(SweepError::io(&path))?;
                let _ = writeln!(
                    s,
                    "<p><img alt=\"{}\" src=\"data:{mime};base64,{}\"></p>",
                    html_text(file),
                    base64(&bytes)
                );
            }
        }
    }
    s.push_str("</body></html>\n");
    Ok(s)
}

/// Writes `out/report.md` and `out/report.html`.
pub fn write_joint(out: &Path, done: &[Finished], prov: &Provenance) -> Result<()> {
    write_atomic(
        &out.join("report.md"),
        joint_markdown(done, prov).as_bytes(),
    )?;
    write_atomic(
        &out.join("report.html"),
        joint_html(out, done, prov)?.as_bytes(),
    )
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
        "{}: thresholds {p}/{t} passed: {}",
        f.name,
        figures.join(" ")
    )
}

/// The guide's results page: `from/report.md` written to `to` with a line on
/// how it was made, every plot it shows copied to `<to's folder>/results/` and
/// its links pointed there. With `paper`, the report of a paper-profile sweep
/// follows as a section of its own ([`paper_section`]).
pub fn results_page(from: &Path, paper: Option<&Path>, to: &Path) -> Result<()> {
    let report = read_report(from)?;
    let docs = to.parent().unwrap_or(Path::new("."));
    let mut page = String::from(
        "<!-- Generated by `cargo xtask results-page` from a sweep's report.md; do not edit. -->\n\n",
    );
    page.push_str(&page_body(&report, from, docs, &docs.join("results"), "")?);
    if let Some(dir) = paper {
        page.push_str(&paper_section(dir, docs)?);
        page.push_str(&profile_comparison(from, dir)?);
    }
    write_atomic(to, page.as_bytes())
}

/// A JSON file's contents, or a usage error naming the file.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(SweepError::io(path))?;
    serde_json::from_slice(&bytes)
        .map_err(|e| SweepError::Usage(format!("{}: {e}", path.display())))
}

/// Reads `dir/NAME/summary.json` of every experiment the sweep in `dir` ran
/// (its manifest, `sweep.json`), skipping experiments without a summary yet.
fn summaries(dir: &Path) -> Result<Vec<(String, Value)>> {
    let mut out = Vec::new();
    for name in crate::manifest::read_manifest(dir)?.experiments {
        let path = dir.join(&name).join("summary.json");
        if path.is_file() {
            let summary = read_json(&path)?;
            out.push((name, summary));
        }
    }
    Ok(out)
}

/// How far the quick profile's figures sit from the paper profile's: for every
/// experiment both sweeps ran, each metric they share, side by side with the
/// difference and the paper's published figure where there is one, under the
/// settings that differ between the two profiles.
fn profile_comparison(quick: &Path, paper: &Path) -> Result<String> {
    let paper_runs = summaries(paper)?;
    let mut s = String::from(
        "\n# Quick profile against the paper profile\n\nFor every experiment in both sweeps above: each metric of the \
         quick profile beside the same metric of the paper profile, their difference, and the published figure where \
         the paper gives one. The settings that differ between the two profiles head each table.\n",
    );
    let mut any = false;
    for (name, q) in summaries(quick)? {
        let Some((_, p)) = paper_runs.iter().find(|(n, _)| *n == name) else {
            continue;
        };
        any = true;
        let _ = write!(s, "\n## {name} (quick against paper profile)\n\n");
        let seeds = |v: &Value| v["seeds"].as_array().map_or(0, Vec::len);
        let _ = writeln!(
            s,
            "Seeds: quick {}, paper profile {}.\n",
            seeds(&q),
            seeds(p)
        );
        let (qc, pc) = (&q["config"], &p["config"]);
        let mut differing = Vec::new();
        if let Some(keys) = qc.as_object() {
            for (k, v) in keys {
                if pc.get(k).is_some_and(|w| w != v) {
                    differing.push(format!("`{k}` {v} against {}", pc[k]));
                }
            }
        }
        if !differing.is_empty() {
            let _ = writeln!(
                s,
                "Settings (quick against paper profile): {}.\n",
                differing.join(", ")
            );
        }
        s.push_str("| metric | quick | paper profile | quick - paper profile | published |\n|---|---|---|---|---|\n");
        let (qm, pm) = (&q["metrics"], &p["metrics"]);
        for (key, qv) in qm.as_object().into_iter().flatten() {
            let (Some(qv), Some(pv)) = (qv.as_f64(), pm.get(key).and_then(Value::as_f64)) else {
                continue;
            };
            let published = p["paper"]
                .get(key)
                .and_then(Value::as_f64)
                .map_or(String::new(), fmt_num);
            let _ = writeln!(
                s,
                "| {key} | {} | {} | {} | {published} |",
                fmt_num(qv),
                fmt_num(pv),
                fmt_num(qv - pv)
            );
        }
    }
    Ok(if any { s } else { String::new() })
}

fn read_report(dir: &Path) -> Result<String> {
    let src = dir.join("report.md");
    std::fs::read_to_string(&src).map_err(|e| {
        SweepError::Usage(format!(
            "{}: {e} (run `cargo xtask reproduce` first, or pass the sweep's folder)",
            src.display()
        ))
    })
}

/// A report's lines for the page. Plot lines (`![file](NAME/file.png)`) point
/// at the plot inside `docs` where it already lies there, and at a copy in
/// `plots` otherwise. A non-empty `suffix` is added to every section heading
/// (`## NAME` becomes `## NAME (suffix)`) and to the in-page links to them, so
/// two reports on one page keep distinct anchors.
fn page_body(report: &str, from: &Path, docs: &Path, plots: &Path, suffix: &str) -> Result<String> {
    let mut body = String::new();
    let anchor_suffix = anchor(suffix);
    let docs_canonical = std::fs::canonicalize(docs).ok();
    for line in report.lines() {
        let link = line
            .strip_prefix("![")
            .and_then(|rest| rest.split_once("]("))
            .and_then(|(_, target)| target.strip_suffix(')'));
        match link {
            Some(target) if !target.contains("..") && !target.starts_with('/') => {
                let origin = from.join(target);
                let inside = std::fs::canonicalize(&origin)
                    .ok()
                    .zip(docs_canonical.as_deref())
                    .and_then(|(o, d)| o.strip_prefix(d).ok().map(Path::to_path_buf));
                let shown = match inside {
                    Some(rel) => rel,
                    None => {
                        let dest = plots.join(target);
                        if let Some(dir) = dest.parent() {
                            std::fs::create_dir_all(dir).map_err(SweepError::io(dir))?;
                        }
                        std::fs::copy(&origin, &dest).map_err(SweepError::io(&origin))?;
                        dest.strip_prefix(docs).unwrap_or(&dest).to_path_buf()
                    }
                };
                let _ = writeln!(body, "![{target}]({})", shown.display());
            }
            _ if !suffix.is_empty() && line.starts_with("## ") => {
                let _ = writeln!(body, "{line} ({suffix})");
            }
            _ if !suffix.is_empty() => {
                body.push_str(&suffix_links(line, &anchor_suffix));
                body.push('\n');
            }
            _ => {
                body.push_str(line);
                body.push('\n');
            }
        }
    }
    Ok(body)
}

/// GitHub's anchor of a heading's text: lower case, spaces to hyphens,
/// punctuation other than hyphens and underscores dropped.
fn anchor(text: &str) -> String {
    text.to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// `line` with every in-page link `](#a)` turned into `](#a-<anchor_suffix>)`.
fn suffix_links(line: &str, anchor_suffix: &str) -> String {
    let mut out = String::new();
    let mut rest = line;
    while let Some(i) = rest.find("](#") {
        let (head, tail) = rest.split_at(i + 3);
        out.push_str(head);
        match tail.find(')') {
            Some(j) => {
                let _ = write!(out, "{}-{anchor_suffix})", &tail[..j]);
                rest = &tail[j + 1..];
            }
            None => {
                rest = tail;
                break;
            }
        }
    }
    out.push_str(rest);
    out
}

/// The results page's paper-profile section: `dir/report.md` under a heading
/// of its own, then the recorded wall time of every experiment's cells
/// (`NAME/cell_seconds.json`; the reports themselves carry no times).
fn paper_section(dir: &Path, docs: &Path) -> Result<String> {
    let report = read_report(dir)?;
    // The report's own title line gives way to the section's.
    let report = report
        .split_once('\n')
        .filter(|(first, _)| first.starts_with("# "))
        .map_or(report.as_str(), |(_, rest)| rest);
    let mut s = format!(
        "\n# Paper profile\n\nThe sweep at the papers' scale, from the cells committed in `{}` (every cell \
         run at the profile's full scale; `--resume` continues it). Wall times are at the end of this section.\n",
        dir.display()
    );
    s.push_str(&page_body(
        report,
        dir,
        docs,
        &docs.join("results").join("paper-profile"),
        "paper profile",
    )?);
    s.push_str(&wall_time_table(dir)?);
    Ok(s)
}

/// Per experiment under `dir`: its stored cells, how many have a recorded
/// time, and those times' total, median and range.
fn wall_time_table(dir: &Path) -> Result<String> {
    let mut rows = String::new();
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(SweepError::io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(store::INDEX_FILE).is_file())
        .collect();
    entries.sort();
    let seconds = store::read_cell_seconds(&dir.join(store::CELL_SECONDS_FILE));
    let stored: std::collections::BTreeSet<String> = store::stored_cells(dir)?
        .iter()
        .filter_map(|p| store::key_of(p).map(str::to_string))
        .collect();
    for exp in entries {
        let name = exp
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let keys = store::experiment_keys(dir, &name)?;
        let cells = keys.iter().filter(|k| stored.contains(*k)).count();
        let times: std::collections::BTreeMap<&String, f64> = keys
            .iter()
            .filter_map(|k| seconds.get(k).map(|s| (k, *s)))
            .collect();
        let mut t: Vec<f64> = times.values().copied().filter(|v| v.is_finite()).collect();
        t.sort_by(f64::total_cmp);
        let minutes = |v: f64| format!("{:.1}", v / 60.0);
        let (total, median, range) = if t.is_empty() {
            ("".into(), "".into(), "".into())
        } else {
            (
                format!("{:.2}", t.iter().sum::<f64>() / 3600.0),
                minutes(t[t.len() / 2]),
                format!("{} to {}", minutes(t[0]), minutes(t[t.len() - 1])),
            )
        };
        let _ = writeln!(
            rows,
            "| {name} | {cells} | {} | {total} | {median} | {range} |",
            t.len()
        );
    }
    Ok(format!(
        "\n## Wall time (paper profile)\n\nSeconds each computed cell took, as `cell_seconds.json` recorded them \
         (runs of one core per cell, on a machine often shared with other work; cells computed before the file \
         existed have no entry).\n\n| experiment | cells | with a recorded time | recorded, hours | median cell, min | \
         range, min |\n|---|---|---|---|---|---|\n{rows}"
    ))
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

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }

    #[test]
    fn html_text_escapes_and_keeps_code() {
        assert_eq!(html_text("a < b & `x`"), "a &lt; b &amp; <code>x</code>");
    }

    /// The page holds the quick report, then the paper report under its own
    /// heading with suffixed anchors and links, plots linked where they lie
    /// inside the docs folder and copied otherwise, and the wall-time table.
    #[test]
    fn results_page_adds_the_paper_section() {
        let root = std::env::temp_dir().join(format!("steinrl-page-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (quick, docs) = (root.join("results"), root.join("docs"));
        let paper = docs.join("results").join("paper");
        for (dir, name) in [(&quick, "exp-a"), (&paper, "exp-a")] {
            std::fs::create_dir_all(dir.join(name)).unwrap();
            std::fs::write(dir.join(name).join("plot.png"), b"png").unwrap();
            let report = format!(
                "# steinrl: reproduced results\n\n| [{name}](#{name}) | quick |\n\n## {name}\n\n![plot.png]({name}/plot.png)\n"
            );
            std::fs::write(dir.join("report.md"), report).unwrap();
        }
        // Both sweeps ran exp-a: one shared metric, one setting differs.
        for (dir, value, agents, seeds) in [(&quick, 3.0, 8, "[0]"), (&paper, 5.5, 16, "[0, 1]")] {
            let manifest = format!(
                r#"{{"experiments": ["exp-a"], "profile": "quick", "seeds": {seeds}, "shard": null,
                    "commit": "abc", "command": "cargo xtask reproduce exp-a"}}"#
            );
            std::fs::write(dir.join("sweep.json"), manifest).unwrap();
            let summary = format!(
                r#"{{"seeds": {seeds}, "config": {{"agents": {agents}, "lr": 1}},
                    "metrics": {{"m": {value}, "only_{agents}": 1}}, "paper": {{"m": 7}}}}"#
            );
            std::fs::write(dir.join("exp-a").join("summary.json"), summary).unwrap();
        }
        // exp-a asked for three cells, all stored, two with a recorded time
        // (and the store holds a cell of another experiment).
        std::fs::create_dir_all(paper.join(store::CELLS_DIR)).unwrap();
        for k in ["k0", "k1", "k2", "other"] {
            let file = paper
                .join(store::CELLS_DIR)
                .join(format!("{k}-unrecorded.json"));
            std::fs::write(file, b"{}").unwrap();
        }
        std::fs::write(
            paper.join("exp-a").join(store::INDEX_FILE),
            br#"[{"label": "x", "seed": 0, "key": "k0"}, {"label": "x", "seed": 1, "key": "k1"},
                 {"label": "x", "seed": 2, "key": "k2"}]"#,
        )
        .unwrap();
        std::fs::write(
            paper.join(store::CELL_SECONDS_FILE),
            br#"{"k0": 60.0, "k1": 180.0, "other": 1000.0}"#,
        )
        .unwrap();
        let page = docs.join("results.md");
        results_page(&quick, Some(&paper), &page).unwrap();
        let text = std::fs::read_to_string(&page).unwrap();
        // Quick part: the plot copied next to the page.
        assert!(
            text.contains("![exp-a/plot.png](results/exp-a/plot.png)"),
            "{text}"
        );
        assert!(docs.join("results/exp-a/plot.png").is_file());
        // Paper part: one title, suffixed heading and link, plot linked in place.
        assert_eq!(
            text.matches("# steinrl: reproduced results").count(),
            1,
            "{text}"
        );
        assert!(text.contains("\n# Paper profile\n"), "{text}");
        assert!(text.contains("## exp-a (paper profile)"), "{text}");
        assert!(text.contains("[exp-a](#exp-a-paper-profile)"), "{text}");
        assert!(
            text.contains("![exp-a/plot.png](results/paper/exp-a/plot.png)"),
            "{text}"
        );
        assert!(!docs.join("results/paper-profile").exists());
        // Wall time: 3 cells, 2 timed, 240 s = 0.07 h, median 3.0 min, 1.0 to 3.0.
        assert!(
            text.contains("| exp-a | 3 | 2 | 0.07 | 3.0 | 1.0 to 3.0 |"),
            "{text}"
        );
        // The comparison: the shared metric only, with difference and paper.
        assert!(
            text.contains("\n# Quick profile against the paper profile\n"),
            "{text}"
        );
        assert!(text.contains("Seeds: quick 1, paper profile 2."), "{text}");
        assert!(text.contains("`agents` 8 against 16"), "{text}");
        assert!(!text.contains("`lr`"), "{text}");
        assert!(
            text.contains("| m | 3.000 | 5.500 | -2.500 | 7.000 |"),
            "{text}"
        );
        assert!(!text.contains("only_"), "{text}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn in_page_links_get_the_suffix() {
        assert_eq!(
            suffix_links("[a](#a) and [b](#b-c) and [x](http://y)", "p"),
            "[a](#a-p) and [b](#b-c-p) and [x](http://y)"
        );
        assert_eq!(anchor("Paper profile (x_1)"), "paper-profile-x_1");
    }
}
