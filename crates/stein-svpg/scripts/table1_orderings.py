"""How robustly a set of svpg-table1 or svpg-stated cells shows Table 1's ordering on swing-up.

`python3 table1_orderings.py CELLS [--at 20,40,80]` reads every
`{estimator}_swingup_{method}` cell of CELLS, an experiment's folder in a sweep
(for instance `docs/results/paper/svpg-table1`, or `DIR/svpg-table1` or
`DIR/svpg-stated` of a quick run over many seeds) or a folder of cells in the
old layout, as `table1_cells.load` reads them, and prints, per estimator and for both statistics the
report orders by (the best test return, `*_best`, and the best agent's training
return over the last 10 iterations, `*_final_return`):

- each method's value per seed and its mean;
- how many three-seed subsets of the seeds found show SVPG >= Independent >=
  Joint in their means, per estimator and for both estimators at once.

With `--at`, it also prints, at each listed iteration (1-based), SVPG's best
agent's training return minus Independent's per seed, and how many three-seed
subsets have a non-negative mean of that difference.
"""
import itertools
import re
import statistics
import sys

import table1_cells

METHODS = ("joint", "independent", "svpg")
FINAL_WINDOW = 10  # as `FINAL_WINDOW` in crates/stein-svpg/src/experiments.rs


def load(folder):
    """{estimator: {method: {seed: cell value}}} for the swing-up cells."""
    cells = {}
    for (config, seed), value in table1_cells.load(folder).items():
        m = re.fullmatch(r"(.+)_swingup_(joint|independent|svpg)", config)
        if m:
            cells.setdefault(m.group(1), {}).setdefault(m.group(2), {})[seed] = value
    return cells


def best_test(cell):
    return max(cell["test"])


def final_return(cell):
    tail = [v for v in cell["best"][-FINAL_WINDOW:] if v is not None]
    return statistics.mean(tail) if tail else float("nan")


def ordered(by_method, stat, subset):
    joint, independent, svpg = (statistics.mean(stat(by_method[m][s]) for s in subset) for m in METHODS)
    return svpg >= independent >= joint


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    at = [int(i) for i in sys.argv[sys.argv.index("--at") + 1].split(",")] if "--at" in sys.argv else []
    if "--at" in sys.argv:
        args.remove(sys.argv[sys.argv.index("--at") + 1])
    cells = load(args[0])
    estimators = sorted(cells)
    seeds = sorted(set.intersection(*(set(cells[e][m]) for e in estimators for m in METHODS)))
    subsets = list(itertools.combinations(seeds, 3))
    print(f"seeds {seeds}, {len(subsets)} three-seed subsets")
    for name, stat in (("best test return", best_test), ("final return", final_return)):
        print(f"\n{name}:")
        for e in estimators:
            for m in METHODS:
                values = [stat(cells[e][m][s]) for s in seeds]
                print(f"  {e} {m}: " + ", ".join(f"{v:.1f}" for v in values)
                      + f" (mean {statistics.mean(values):.1f})")
        counts = {e: sum(ordered(cells[e], stat, t) for t in subsets) for e in estimators}
        both = sum(all(ordered(cells[e], stat, t) for e in estimators) for t in subsets)
        print("  ordered subsets: " + ", ".join(f"{e} {c}" for e, c in counts.items())
              + f", all at once {both} of {len(subsets)}")
    for e in estimators:
        for i in at:
            gap = [cells[e]["svpg"][s]["best"][i - 1] - cells[e]["independent"][s]["best"][i - 1] for s in seeds]
            ahead = sum(sum(gap[seeds.index(s)] for s in t) >= 0 for t in subsets)
            print(f"{e} iteration {i}: SVPG - Independent training return per seed "
                  + ", ".join(f"{g:.0f}" for g in gap) + f"; subsets with SVPG ahead {ahead} of {len(subsets)}")


if __name__ == "__main__":
    main()
