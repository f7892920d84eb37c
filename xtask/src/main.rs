//! `cargo xtask`: reproduce the papers' results, list the experiments, run the
//! benchmarks. This file is the command line only.

mod bench;
mod error;
mod experiments;
mod report;
mod sweep;

use clap::{Parser, Subcommand};
use error::{Result, XtaskError};
use std::path::PathBuf;
use std::process::ExitCode;
use sweep::Profile;

#[derive(Parser)]
#[command(
    name = "xtask",
    about = "steinrl tasks: reproduce the papers' results, list experiments, benchmarks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The registered experiments, each with the paper result it reproduces.
    List,
    /// Runs experiments and writes DIR/NAME/{summary.json, metrics.csv, report.md} and DIR/report.md.
    Reproduce {
        /// Experiments to run (default: all).
        names: Vec<String>,
        /// quick: minutes on a laptop; paper: the published scale.
        #[arg(long, value_enum, default_value_t = Profile::Quick)]
        profile: Profile,
        /// Number of seeds (0..N); default 3 for quick, 10 for paper.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1000))]
        seeds: Option<u64>,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Exit with code 1 when a threshold fails.
        #[arg(long)]
        strict: bool,
    },
    /// Performance benchmarks (default: all), one JSON line per case on stdout.
    Bench {
        /// Benchmark name (e.g. `svgd`).
        name: Option<String>,
    },
}

fn list() {
    for e in experiments::registry() {
        println!(
            "{:<20} {}\n{:<20} reproduces: {}",
            e.name, e.description, "", e.paper
        );
    }
    for b in bench::registry() {
        println!("bench {:<14} {}", b.name, b.description);
    }
}

fn reproduce(
    names: &[String],
    profile: Profile,
    seeds: Option<u64>,
    out: &std::path::Path,
    strict: bool,
) -> Result<()> {
    let chosen = experiments::select(names).map_err(|unknown| {
        let known: Vec<&str> = experiments::registry().iter().map(|e| e.name).collect();
        XtaskError::Usage(format!(
            "unknown experiment{} {} (known: {})",
            if unknown.len() > 1 { "s" } else { "" },
            unknown
                .iter()
                .map(|u| format!("`{u}`"))
                .collect::<Vec<_>>()
                .join(", "),
            known.join(", ")
        ))
    })?;
    let seeds = seeds.map_or(profile.default_seeds(), |s| s as usize);
    let done = sweep::run_all(&chosen, profile, seeds, out)?;
    let failed: Vec<&str> = done
        .iter()
        .filter(|f| {
            let (p, t) = report::pass_count(f);
            p < t
        })
        .map(|f| f.experiment.name)
        .collect();
    eprintln!("wrote {}", out.join("report.md").display());
    if !failed.is_empty() {
        eprintln!("thresholds failed in: {}", failed.join(", "));
        if strict {
            return Err(XtaskError::ThresholdsFailed(failed.join(", ")));
        }
    }
    Ok(())
}

/// mimalloc keeps freed pages for reuse. glibc's malloc returns each large
/// buffer (an n x n Gram matrix) to the OS and page-faults it back in on the next
/// call; at n = 1000 that was most of an SVGD direction's time.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Threads: the global rayon pool (which the kernels and environments use for
/// work big enough to split) gets `STEINRL_THREADS` threads (default: every
/// core), while candle's matmuls run on `STEINRL_CANDLE_THREADS` (default: one). candle reads
/// `RAYON_NUM_THREADS` at every matmul and hands gemm to rayon unless it is 1;
/// for the small networks here that hand-off costs more than the product
/// (REFERENCES section 8; a BNN SVGD step measured 13.2 ms with the hand-off and
/// 4.0 ms without on 2 cores). The pool is built first because rayon reads the
/// variable only once, when the global pool starts.
fn configure_threads() {
    let cores = std::env::var("STEINRL_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    // An error means the pool already exists, which is fine.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(cores)
        .build_global();
    // `STEINRL_CANDLE_THREADS` overrides candle's one thread (large matmuls, e.g.
    // SVGD on thousands of particles, can gain from more).
    let candle = std::env::var("STEINRL_CANDLE_THREADS").unwrap_or_else(|_| "1".into());
    std::env::set_var("RAYON_NUM_THREADS", candle);
}

fn main() -> ExitCode {
    configure_threads();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::List => {
            list();
            Ok(())
        }
        Command::Reproduce {
            names,
            profile,
            seeds,
            out,
            strict,
        } => reproduce(names, *profile, *seeds, out, *strict),
        Command::Bench { name } => bench::run(name.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
