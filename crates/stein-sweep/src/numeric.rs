//! The CPU code paths that shape a result's bits.
//!
//! A cell's value is the same, bit for bit, for the same build on CPUs with the
//! same features, at any thread count. Across CPUs it is not: three pieces of
//! the stack choose their code by the CPU at run time, and their variants round
//! differently (a fused multiply-add rounds once, a multiply and an add twice).
//! Each cell records the three choices, so that a resume or a merge can say when
//! cells of one sweep were computed on different paths and the report can say
//! which paths made it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The run-time choices of code that a stored value depends on.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct NumericPath {
    /// `stein_nn::tanh_path`: the activations' `tanh` loop.
    pub tanh: String,
    /// `stein_nn::gemm_kernel_family`: the matrix products' microkernels.
    pub gemm: String,
    /// `stein_kernels::tiled_kernel_variant`: SVGD's and KSD's tiled kernel sums.
    pub tiled: String,
}

impl NumericPath {
    /// The paths this process runs.
    pub fn here() -> NumericPath {
        NumericPath {
            tanh: stein_nn::tanh_path().to_string(),
            gemm: stein_nn::gemm_kernel_family().to_string(),
            tiled: stein_kernels::tiled_kernel_variant().to_string(),
        }
    }
}

impl std::fmt::Display for NumericPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tanh {}, gemm {}, tiled kernel {}",
            self.tanh, self.gemm, self.tiled
        )
    }
}

/// How many cells each path made (`None`: cells stored before cells recorded
/// their path).
pub type PathCounts = BTreeMap<Option<NumericPath>, usize>;

/// The report's sentence on the paths that made an experiment's cells.
pub fn describe(counts: &PathCounts) -> String {
    let parts: Vec<String> = counts
        .iter()
        .map(|(path, n)| {
            let cells = if *n == 1 { "cell" } else { "cells" };
            match path {
                Some(p) => format!("{p} ({n} {cells})"),
                None => format!("not recorded ({n} {cells}, stored before cells recorded it)"),
            }
        })
        .collect();
    let mixed = counts.keys().filter(|p| p.is_some()).count() > 1;
    format!(
        "Numeric paths of the cells: {}.{}",
        parts.join("; "),
        if mixed {
            " The cells were computed on different paths, so a cell computed again here may differ in its last bits."
        } else {
            ""
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(tanh: &str) -> NumericPath {
        NumericPath {
            tanh: tanh.into(),
            gemm: "fma".into(),
            tiled: "avx2+fma".into(),
        }
    }

    #[test]
    fn the_description_names_every_path_and_says_when_they_mix() {
        let one: PathCounts = [(Some(path("avx2+fma")), 3), (None, 2)].into();
        let text = describe(&one);
        assert!(text.contains("tanh avx2+fma, gemm fma, tiled kernel avx2+fma (3 cells)"));
        assert!(text.contains("not recorded (2 cells"));
        assert!(!text.contains("different paths"));
        let two: PathCounts = [(Some(path("avx2+fma")), 1), (Some(path("portable")), 1)].into();
        assert!(describe(&two).contains("different paths"));
    }

    #[test]
    fn a_path_reads_back_from_its_json() {
        let p = NumericPath::here();
        let back: NumericPath = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
    }
}
