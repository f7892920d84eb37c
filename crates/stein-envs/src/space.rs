//! Observation and action spaces (Gymnasium's `Box` and `Discrete`).

use std::fmt;

/// A space of observations or actions.
#[derive(Debug, Clone, PartialEq)]
pub enum Space {
    /// A box of f32 vectors with element-wise bounds (infinite bounds allowed).
    Box { low: Vec<f32>, high: Vec<f32> },
    /// The integers `0..n`.
    Discrete(usize),
}

impl Space {
    /// A box space with the given bounds.
    pub fn boxed(low: Vec<f32>, high: Vec<f32>) -> Self {
        debug_assert_eq!(low.len(), high.len());
        Space::Box { low, high }
    }

    /// A box space with the same bounds in every one of `dim` entries.
    pub fn uniform_box(dim: usize, low: f32, high: f32) -> Self {
        Space::Box {
            low: vec![low; dim],
            high: vec![high; dim],
        }
    }

    /// Number of f32 entries an element of this space occupies in a flat buffer
    /// (1 for a discrete space: the index).
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box { low, .. } => low.len(),
            Space::Discrete(_) => 1,
        }
    }

    /// Whether a flat f32 vector lies inside this box (a discrete space holds
    /// whole numbers in `0..n`).
    pub fn contains(&self, x: &[f32]) -> bool {
        match self {
            Space::Box { low, high } => {
                x.len() == low.len()
                    && x.iter()
                        .zip(low.iter().zip(high))
                        .all(|(v, (lo, hi))| v >= lo && v <= hi)
            }
            Space::Discrete(n) => {
                x.len() == 1 && x[0] >= 0.0 && x[0].fract() == 0.0 && (x[0] as usize) < *n
            }
        }
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Box { low, high } => write!(f, "Box(low={low:?}, high={high:?})"),
            Space::Discrete(n) => write!(f, "Discrete({n})"),
        }
    }
}
