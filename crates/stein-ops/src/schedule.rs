//! Schedules of a scalar over iterations: step sizes, temperatures, annealing of
//! the driving term (annealed SVGD, D'Angelo & Fortuin 2021, uses the cyclic one).

use crate::error::{OpsError, Result};

/// A scalar as a function of the iteration `t` (0-based).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// Always `value`.
    Constant(f64),
    /// From `start` to `end` linearly over `steps` iterations, then `end`.
    Linear { start: f64, end: f64, steps: usize },
    /// Linear in the logarithm: `start * (end / start)^(t / steps)`, then `end`.
    LogLinear { start: f64, end: f64, steps: usize },
    /// `max * ((t mod period) / period)^power`: rises from 0 to `max` every
    /// `period` iterations (cyclic annealing).
    Cyclic { max: f64, period: usize, power: f64 },
}

impl Schedule {
    /// The value at iteration `t`.
    pub fn at(&self, t: usize) -> f64 {
        match *self {
            Schedule::Constant(v) => v,
            Schedule::Linear { start, end, steps } => {
                let f = (t as f64 / steps.max(1) as f64).min(1.0);
                start + (end - start) * f
            }
            Schedule::LogLinear { start, end, steps } => {
                let f = (t as f64 / steps.max(1) as f64).min(1.0);
                start * (end / start).powf(f)
            }
            Schedule::Cyclic { max, period, power } => {
                let p = period.max(1);
                max * (((t % p) as f64 + 1.0) / p as f64).powf(power)
            }
        }
    }

    /// Checks the parameters; `positive` asks that every value be > 0.
    pub fn validate(&self, name: &'static str, positive: bool) -> Result<()> {
        let bad = |reason: String| Err(OpsError::InvalidParam { name, reason });
        let finite = |v: f64| v.is_finite() && (!positive || v > 0.0);
        match *self {
            Schedule::Constant(v) if !finite(v) => bad(format!("value {v}")),
            Schedule::Linear { start, end, .. } if !(finite(start) && finite(end)) => {
                bad(format!("linear from {start} to {end}"))
            }
            Schedule::LogLinear { start, end, .. }
                if !(start.is_finite() && end.is_finite() && start > 0.0 && end > 0.0) =>
            {
                bad(format!(
                    "log-linear needs positive ends, got {start} to {end}"
                ))
            }
            Schedule::Cyclic { max, period, power }
                if !(finite(max) && period > 0 && power.is_finite() && power > 0.0) =>
            {
                bad(format!("cyclic max {max}, period {period}, power {power}"))
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_hit_their_ends() {
        let lin = Schedule::Linear {
            start: 1.0,
            end: 3.0,
            steps: 4,
        };
        assert_eq!(lin.at(0), 1.0);
        assert_eq!(lin.at(2), 2.0);
        assert_eq!(lin.at(9), 3.0);
        let log = Schedule::LogLinear {
            start: 1.0,
            end: 100.0,
            steps: 2,
        };
        assert!((log.at(1) - 10.0).abs() < 1e-12);
        let cyc = Schedule::Cyclic {
            max: 1.0,
            period: 4,
            power: 1.0,
        };
        assert_eq!([cyc.at(0), cyc.at(3), cyc.at(4)], [0.25, 1.0, 0.25]);
        assert!(Schedule::Constant(f64::NAN).validate("x", false).is_err());
        assert!(Schedule::Constant(0.0).validate("x", true).is_err());
        assert!(Schedule::LogLinear {
            start: 0.0,
            end: 1.0,
            steps: 3
        }
        .validate("x", false)
        .is_err());
    }
}
