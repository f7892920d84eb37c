//! The seeds a sweep runs: `--seeds` as a count (`5`: seeds 0 to 4), a range
//! (`10..20`: seeds 10 to 19) or a list (`3,7,11`; items of a list may be ranges,
//! `0..3,7`).
//!
//! A [`SeedSet`] is kept sorted and without repeats, so `3,7,11` and `11,7,3` are
//! the same sweep. It is written into `sweep.json` and `summary.json` as the list
//! of seeds, and into the canonical command in its shortest form ([`SeedSet::spec`]).

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

/// The most seeds one sweep may run.
pub const MAX_SEEDS: usize = 1000;

/// Seeds are below this bound, which keeps the seeds experiments derive from a
/// cell's seed (evaluation episodes from `stein_envs::evaluation_seed`, for
/// instance) apart from the seeds of training and far from overflow.
pub const SEED_BOUND: u64 = stein_envs::EVALUATION_SEEDS;

/// Distinct seeds in ascending order; never empty.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct SeedSet(Vec<u64>);

impl SeedSet {
    /// Seeds `0..n`. `n` must be in `1..=MAX_SEEDS`.
    pub fn count(n: usize) -> Result<Self, String> {
        if !(1..=MAX_SEEDS).contains(&n) {
            return Err(format!(
                "the number of seeds must be in 1..={MAX_SEEDS}, got {n}"
            ));
        }
        Ok(SeedSet((0..n as u64).collect()))
    }

    /// Seeds `0..n` for a count known to be valid (`n` is taken as at least 1).
    pub fn first(n: usize) -> Self {
        SeedSet((0..n.max(1) as u64).collect())
    }

    /// The given seeds, sorted; repeats, an empty list, more than
    /// [`MAX_SEEDS`] seeds or a seed of [`SEED_BOUND`] or more are errors.
    pub fn new(mut seeds: Vec<u64>) -> Result<Self, String> {
        seeds.sort_unstable();
        if seeds.is_empty() {
            return Err("no seeds".into());
        }
        if let Some(w) = seeds.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!("seed {} is given twice", w[0]));
        }
        if seeds.len() > MAX_SEEDS {
            return Err(format!("at most {MAX_SEEDS} seeds, got {}", seeds.len()));
        }
        if let Some(s) = seeds.iter().find(|&&s| s >= SEED_BOUND) {
            return Err(format!("seeds must be below {SEED_BOUND}, got {s}"));
        }
        Ok(SeedSet(seeds))
    }

    pub fn as_slice(&self) -> &[u64] {
        &self.0
    }

    pub fn iter(&self) -> impl Iterator<Item = u64> + '_ {
        self.0.iter().copied()
    }

    /// The number of seeds (at least 1).
    #[allow(clippy::len_without_is_empty)]
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether the set is `0..len`.
    pub fn is_count(&self) -> bool {
        self.0.iter().enumerate().all(|(i, &s)| s == i as u64)
    }

    /// The set extended, if it holds fewer than `n` seeds, by the seeds that
    /// follow its largest one: `0..3` at least 5 is `0..5`, `3,7,11` is
    /// `3,7,11,12,13`. For an experiment whose figures need `n` seeds whatever
    /// `--seeds` says. Seeds stay below [`SEED_BOUND`] and the set at most
    /// [`MAX_SEEDS`] long: past the bound, the missing seeds are the smallest
    /// ones not in the set.
    pub fn at_least(&self, n: usize) -> SeedSet {
        let n = n.min(MAX_SEEDS);
        let mut v = self.0.clone();
        let mut next = v.last().map_or(0, |s| s + 1);
        while v.len() < n && next < SEED_BOUND {
            v.push(next);
            next += 1;
        }
        let mut low = 0;
        while v.len() < n {
            if !v.contains(&low) {
                v.push(low);
            }
            low += 1;
        }
        v.sort_unstable();
        SeedSet(v)
    }

    /// The shortest `--seeds` value that gives this set: `3` for `0..3`,
    /// `10..20` for a run of consecutive seeds, else the list `3,7,11` (runs of
    /// three or more consecutive seeds inside it written as ranges).
    pub fn spec(&self) -> String {
        if self.is_count() {
            return self.0.len().to_string();
        }
        let runs = self.runs();
        if runs.len() == 1 {
            let (a, b) = runs[0];
            return format!("{a}..{}", b + 1);
        }
        runs.iter()
            .map(|&(a, b)| match b - a {
                0 => a.to_string(),
                1 => format!("{a},{b}"),
                _ => format!("{a}..{}", b + 1),
            })
            .collect::<Vec<_>>()
            .join(",")
    }

    /// "3 seeds (0 to 2)", "1 seed (5)", "3 seeds (3, 7, 11)": for reports.
    pub fn describe(&self) -> String {
        let n = self.0.len();
        let which = self
            .runs()
            .iter()
            .map(|&(a, b)| match b - a {
                0 => a.to_string(),
                1 => format!("{a}, {b}"),
                _ => format!("{a} to {b}"),
            })
            .collect::<Vec<_>>()
            .join(", ");
        if n == 1 {
            format!("1 seed ({which})")
        } else {
            format!("{n} seeds ({which})")
        }
    }

    /// Maximal runs of consecutive seeds, as inclusive `(first, last)`.
    fn runs(&self) -> Vec<(u64, u64)> {
        let mut runs: Vec<(u64, u64)> = Vec::new();
        for &s in &self.0 {
            match runs.last_mut() {
                Some((_, last)) if *last + 1 == s => *last = s,
                _ => runs.push((s, s)),
            }
        }
        runs
    }
}

impl fmt::Display for SeedSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.spec())
    }
}

/// A seed, or the half-open range `a..b` (b > a) of a list item.
fn parse_item(item: &str, out: &mut Vec<u64>) -> Result<(), String> {
    let num = |t: &str| -> Result<u64, String> {
        t.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{}` is not a seed (a whole number >= 0)", t.trim()))
    };
    match item.split_once("..") {
        Some((a, b)) => {
            let (a, b) = (num(a)?, num(b)?);
            if b <= a {
                return Err(format!(
                    "the range {a}..{b} is empty (it runs {a} to b - 1)"
                ));
            }
            if b - a > MAX_SEEDS as u64 {
                return Err(format!("at most {MAX_SEEDS} seeds, got {a}..{b}"));
            }
            out.extend(a..b);
        }
        None => out.push(num(item)?),
    }
    Ok(())
}

impl FromStr for SeedSet {
    type Err = String;

    /// `N` (seeds `0..N`), `A..B` (seeds `A` to `B - 1`) or a comma-separated
    /// list of seeds and ranges (`3,7,11`, `0..3,7`).
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        let hint = "expected a count N (seeds 0..N), a range A..B or a list such as 3,7,11";
        let wrap = |e: String| format!("malformed seeds `{s}`: {e}; {hint}");
        if s.contains(',') {
            let mut v = Vec::new();
            for item in s.split(',') {
                if item.trim().is_empty() {
                    return Err(wrap("an empty item".into()));
                }
                parse_item(item, &mut v).map_err(wrap)?;
            }
            SeedSet::new(v).map_err(wrap)
        } else if s.contains("..") {
            let mut v = Vec::new();
            parse_item(s, &mut v).map_err(wrap)?;
            SeedSet::new(v).map_err(wrap)
        } else {
            let n: usize = s
                .parse()
                .map_err(|_| wrap(format!("`{s}` is not a count")))?;
            SeedSet::count(n).map_err(wrap)
        }
    }
}

impl Serialize for SeedSet {
    /// The list of seeds.
    fn serialize<S: Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(ser)
    }
}

impl<'de> Deserialize<'de> for SeedSet {
    /// A list of seeds, a count (`3`: seeds 0..3, as sweep.json files written
    /// before seed lists hold) or a string in the `--seeds` syntax.
    fn deserialize<D: Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Form {
            Count(u64),
            List(Vec<u64>),
            Spec(String),
        }
        let set = match Form::deserialize(de)? {
            Form::Count(n) => SeedSet::count(usize::try_from(n).unwrap_or(usize::MAX)),
            Form::List(v) => SeedSet::new(v),
            Form::Spec(s) => s.parse(),
        };
        set.map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(s: &str) -> SeedSet {
        s.parse().unwrap()
    }

    #[test]
    fn counts_ranges_and_lists_parse() {
        assert_eq!(set("3").as_slice(), &[0, 1, 2]);
        assert_eq!(set("10..13").as_slice(), &[10, 11, 12]);
        assert_eq!(set("3,7,11").as_slice(), &[3, 7, 11]);
        assert_eq!(set(" 11, 7 ,3 "), set("3,7,11"));
        assert_eq!(set("0..3,7").as_slice(), &[0, 1, 2, 7]);
        assert_eq!(set("5..6").as_slice(), &[5]);
        for bad in [
            "",
            "0",
            "-1",
            "1001",
            "a",
            "3..3",
            "4..2",
            "3,,4",
            "3,",
            ",3",
            "1,1",
            "0..2,1",
            "1.5",
            "2..",
            "..2",
            "0..1001",
            "999999..1000001",
            "1e3",
        ] {
            assert!(bad.parse::<SeedSet>().is_err(), "`{bad}` parsed");
        }
        assert!(set("1000").len() == MAX_SEEDS);
    }

    #[test]
    fn the_spec_is_the_shortest_form_and_parses_back() {
        for (given, spec) in [
            ("3", "3"),
            ("0..3", "3"),
            ("0,1,2", "3"),
            ("10..20", "10..20"),
            ("4,5,6", "4..7"),
            ("3,7,11", "3,7,11"),
            ("0..3,7", "0..3,7"),
            ("1,2,5", "1,2,5"),
            ("7..8", "7..8"),
        ] {
            let s = set(given);
            assert_eq!(s.spec(), spec, "{given}");
            assert_eq!(set(spec), s, "{given}");
        }
    }

    #[test]
    fn descriptions_name_every_seed() {
        assert_eq!(set("3").describe(), "3 seeds (0 to 2)");
        assert_eq!(set("1").describe(), "1 seed (0)");
        assert_eq!(set("7..8").describe(), "1 seed (7)");
        assert_eq!(set("3,7,11").describe(), "3 seeds (3, 7, 11)");
        assert_eq!(set("0..3,7,8").describe(), "5 seeds (0 to 2, 7, 8)");
    }

    #[test]
    fn at_least_extends_past_the_largest_seed() {
        assert_eq!(set("3").at_least(5), set("5"));
        assert_eq!(set("7").at_least(5), set("7"));
        assert_eq!(set("3,7,11").at_least(5), set("3,7,11,12,13"));
        assert_eq!(set("10..12").at_least(5), set("10..15"));
        // At the seed bound the missing seeds are the smallest free ones.
        let top = SeedSet::new(vec![SEED_BOUND - 2, SEED_BOUND - 1]).unwrap();
        let grown = top.at_least(4);
        assert_eq!(grown.as_slice(), [0, 1, SEED_BOUND - 2, SEED_BOUND - 1]);
        assert_eq!(set("3").at_least(MAX_SEEDS + 5).len(), MAX_SEEDS);
    }

    #[test]
    fn json_forms() {
        let s: SeedSet = serde_json::from_str("[11, 3, 7]").unwrap();
        assert_eq!(s, set("3,7,11"));
        assert_eq!(serde_json::to_string(&s).unwrap(), "[3,7,11]");
        let c: SeedSet = serde_json::from_str("3").unwrap();
        assert_eq!(c, set("3"));
        let r: SeedSet = serde_json::from_str("\"10..12\"").unwrap();
        assert_eq!(r, set("10,11"));
        for bad in ["0", "[]", "[1, 1]", "\"x\"", "-2", "[-1]"] {
            assert!(serde_json::from_str::<SeedSet>(bad).is_err(), "{bad}");
        }
    }
}
