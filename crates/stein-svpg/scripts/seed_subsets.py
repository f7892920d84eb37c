"""How often a three-seed sweep of svpg-stated would show Table 1's ordering.

`python3 seed_subsets.py DIR/svpg-stated/metrics.csv [REINFORCE_SWINGUP_INDEX]`
reads the per-seed `best_test` of a run over many seeds (for instance
`cargo xtask reproduce svpg-stated --seeds 100..112 --out DIR`) and counts the
three-seed subsets whose means show SVPG >= Independent >= Joint on swing-up,
per estimator and for both at once. Config indices are the experiment's grid
order: A2C swing-up Joint, Independent, SVPG at 0, 1, 2; REINFORCE swing-up at
6, 7, 8 (pass 3 when the double-pendulum configs are left out).
"""
import csv
import itertools
import sys


def main():
    rows = list(csv.DictReader(open(sys.argv[1])))
    reinforce = int(sys.argv[2]) if len(sys.argv) > 2 else 6
    best = {}
    for r in rows:
        best.setdefault(int(float(r["config"])), {})[int(float(r["seed"]))] = float(r["best_test"])
    seeds = sorted(best[0])
    subsets = list(itertools.combinations(seeds, 3))

    def ordered(base, subset):
        joint, independent, svpg = best[base], best[base + 1], best[base + 2]
        return (sum(svpg[k] - independent[k] for k in subset) >= 0
                and sum(independent[k] - joint[k] for k in subset) >= 0)

    a2c = sum(ordered(0, t) for t in subsets)
    rf = sum(ordered(reinforce, t) for t in subsets)
    both = sum(ordered(0, t) and ordered(reinforce, t) for t in subsets)
    print("seeds %s: of %d three-seed subsets, A2C ordered in %d, REINFORCE in %d, all four in %d (%.0f%%)"
          % (seeds, len(subsets), a2c, rf, both, 100.0 * both / len(subsets)))


if __name__ == "__main__":
    main()
