//! `cargo xtask`: the sweep engine's command line (stein-sweep) over the
//! library's experiments, which live beside their algorithms (each crate's
//! `experiments` feature), plus the benchmarks.

mod bench;
mod selftest;

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use stein_sweep::{cli, Registry};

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
    #[command(flatten)]
    Engine(cli::Command),
    /// Performance benchmarks (default: all), one JSON line per case on stdout.
    Bench {
        /// Benchmark name (e.g. `svgd`).
        name: Option<String>,
        /// Only these agent counts in `svpg` (e.g. `--agents 16`; default: 16
        /// then 2, 4, 8, 32, 64).
        #[arg(long, value_delimiter = ',')]
        agents: Option<Vec<usize>>,
    },
}

/// Every experiment of the library, in the order `list` and `reproduce` use;
/// the sweep machinery's own test experiments only with `STEINRL_SELFTEST=1`.
fn registry() -> Registry {
    let mut all = stein_ops::experiments::experiments();
    all.extend(stein_pg::experiments::experiments());
    all.extend(stein_svpg::experiments::experiments());
    all.extend(stein_sql::experiments::experiments());
    all.extend(stein_sidp::experiments::experiments());
    let mut registry = Registry::new("cargo xtask", all);
    if selftest::enabled() {
        for e in selftest::experiments() {
            registry.requires_env.push((e.name, "STEINRL_SELFTEST=1"));
            registry.experiments.push(e);
        }
    }
    registry
}

/// mimalloc keeps freed pages for reuse. glibc's malloc returns each large
/// buffer (an n x n Gram matrix) to the OS and page-faults it back in on the next
/// call; at n = 1000 that was most of an SVGD direction's time.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

extern "C" {
    /// mimalloc's run-time option setter (part of the C library every build of
    /// `libmimalloc-sys` links; its Rust binding needs the `extended` feature).
    fn mi_option_set(option: std::ffi::c_int, value: std::ffi::c_long);
}

/// `mi_option_purge_delay` in mimalloc v3's `mimalloc.h` (the version that
/// `libmimalloc-sys` builds by default).
const MI_OPTION_PURGE_DELAY: std::ffi::c_int = 15;

/// By default mimalloc still hands memory it has kept back to the OS after a
/// delay (1 s, 10 s for arenas), and the next allocation page-faults it in again,
/// zeroing every page. An SVPG iteration at the paper's scale (16 agents x 10,000
/// samples) frees and reallocates tensors of tens of MiB many times a second:
/// perf showed 44% of its time in the kernel's `clear_page`, and 11.7 s per
/// iteration fell to 4.8 s with purging off (`cargo xtask bench svpg`, both on
/// cores shared with other work). Memory
/// stays at the run's peak instead. `MIMALLOC_PURGE_DELAY` set in the
/// environment wins, so the default can still be restored.
fn configure_allocator() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: a plain setter of an integer option, valid at any time.
        unsafe { mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    }
}

fn main() -> ExitCode {
    configure_allocator();
    if let Err(e) = cli::configure_threads() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let registry = registry();
    match Cli::parse().command {
        Command::Engine(cli::Command::List) => {
            registry.list();
            for b in bench::registry() {
                println!("bench {:<14} {}", b.name, b.description);
            }
            ExitCode::SUCCESS
        }
        Command::Engine(command) => cli::exit(cli::execute(&registry, &command)),
        Command::Bench { name, agents } => cli::exit(bench::run(name.as_deref(), agents)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_selectable() {
        let registry = registry();
        let mut names: Vec<&str> = registry.experiments.iter().map(|e| e.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), registry.experiments.len());
        let picked = registry
            .select(&["svgd-gmm1d".into(), "svgd-gmm1d".into()])
            .ok()
            .unwrap();
        assert_eq!(picked.len(), 1);
        assert!(registry.select(&["nope".into()]).is_err());
        assert_eq!(
            registry.select(&[]).ok().map(|v| v.len()),
            Some(registry.experiments.len())
        );
    }
}
