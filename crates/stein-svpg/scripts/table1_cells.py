"""The rows of docs/stein-svpg.md's tables of svpg-table1 and svpg-stated cells, read from the cells.

`python3 table1_cells.py CELLS [OTHER_CELLS] [--task swingup]` reads the cells
of an experiment's folder in a sweep (for instance `docs/results/paper/svpg-table1`:
its `cells.json` names each cell's key in the sweep's `cells/`), or every
`c0-*-s*.json` cell of a folder in the layout before cells were keyed by
content (the probes under `docs/results/probes/*/cells`), and prints, per configuration and seed, the best of the agents' deterministic
test returns after training (the report's `*_best`), the best agent's training
return at iterations 100, 200, ..., then per configuration the mean over seeds,
the seed-mean curve peak (the report's `*_curve_peak`) and each seed's highest
best-agent training return; then per configuration and seed the four per-cell
statistics the report orders methods by: the best and the mean agent's test
return (`*_best`, `*_mean_agent_test`) and the best and the mean agent's
training return over the last 10 iterations (`*_final_return`,
`*_mean_agent_final_return`), with their means over seeds; and, when OTHER_CELLS is given, the same
cell's best test return there (for instance the reduced-model cells under
`docs/results/probes/table1-swingup-reduced-model/cells`). Then the mean over
the seeds found, per configuration, in both folders.
"""
import json
import pathlib
import re
import sys

ORDER = [f"{e}_{t}_{m}" for e in ("a2c", "reinforce", "reinforce_returns") for t in ("swingup", "dpend")
         for m in ("joint", "independent", "svpg")]


def load(folder):
    folder = pathlib.Path(folder)
    index = folder / "cells.json"
    if index.is_file():
        store = folder.parent / "cells"
        cells = {}
        for entry in json.loads(index.read_text()):
            files = sorted(store.glob(entry["key"] + "-*.json"))
            if files:
                cells[(entry["label"], entry["seed"])] = json.loads(files[0].read_text())["value"]
        return cells
    cells = {}
    for p in sorted(folder.glob("c0-*-s*.json")):
        m = re.fullmatch(r"c0-(.+)-s(\d+)\.json", p.name)
        if not m:
            continue
        value = json.loads(p.read_text())["value"]
        cells[(m.group(1), int(m.group(2)))] = value
    return cells


def every_100(best):
    step = 100 if len(best) >= 1000 else max(1, len(best) // 10)
    points = [best[i - 1] for i in range(step, len(best) + 1, step)]
    return ", ".join("-" if v is None else f"{v:.0f}" for v in points)


def curve_peak(runs):
    """The authors' reading: the best agent's training return averaged over the
    seeds at each iteration, its maximum and the first iteration (1-based)
    within 5% of it, as the report's `*_curve_peak` and `*_curve_peak_iteration`."""
    n = min(len(r) for r in runs)
    mean = []
    for i in range(n):
        vals = [r[i] for r in runs if r[i] is not None]
        mean.append(sum(vals) / len(vals) if len(vals) == len(runs) else None)
    finite = [v for v in mean if v is not None]
    if not finite:
        return float("nan"), float("nan")
    top = max(finite)
    first = next(i for i, v in enumerate(mean) if v is not None and v >= top - 0.05 * abs(top))
    return top, first + 1


def curve_end(curve, window=10):
    """The report's curve end: the mean of the last `window` iterations that
    have a finished episode."""
    tail = [v for v in curve[-window:] if v is not None]
    return sum(tail) / len(tail) if tail else float("nan")


STATISTICS = [
    ("best test", lambda v: max(v["test"])),
    ("mean agent's test", lambda v: sum(v["test"]) / len(v["test"])),
    ("best agent's curve end", lambda v: curve_end(v["best"])),
    ("mean agent's curve end", lambda v: curve_end(v["mean"])),
]


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    task = sys.argv[sys.argv.index("--task") + 1] if "--task" in sys.argv else None
    if task:
        args = [a for a in args if a != task]
    if not args:
        sys.exit(__doc__)
    cells = load(args[0])
    other = load(args[1]) if len(args) > 1 else {}
    configs = [c for c in ORDER if (task is None or f"_{task}_" in c)
               and any(k[0] == c for k in cells)]
    header = "| cell | best test | best agent's training return every 100 iterations |"
    print(header + (" in OTHER_CELLS, best test |" if other else ""))
    print("|---|---|---|" + ("---|" if other else ""))
    for c in configs:
        for seed in sorted(s for (k, s) in cells if k == c):
            v = cells[(c, seed)]
            row = f"| {c}, seed {seed} | {max(v['test']):.1f} | {every_100(v['best'])} |"
            if other:
                o = other.get((c, seed))
                row += f" {max(o['test']):.1f} |" if o else " - |"
            print(row)
    print()
    for c in configs:
        seeds = sorted(s for (k, s) in cells if k == c)
        mean = sum(max(cells[(c, s)]["test"]) for s in seeds) / len(seeds)
        peak, at = curve_peak([cells[(c, s)]["best"] for s in seeds])
        highest = ", ".join(f"{max(x for x in cells[(c, s)]['best'] if x is not None):.0f}" for s in seeds)
        line = (f"{c}: mean best test {mean:.1f} over seeds {seeds}; seed-mean curve peak {peak:.1f} "
                f"(iteration {at}); each seed's highest best-agent training return {highest}")
        both = [s for s in seeds if (c, s) in other]
        if both:
            m2 = sum(max(other[(c, s)]["test"]) for s in both) / len(both)
            line += f"; OTHER_CELLS, seeds {both}: {m2:.1f}"
        print(line)
    print()
    print("| cell | " + " | ".join(name for name, _ in STATISTICS) + " |")
    print("|---|" + "---|" * len(STATISTICS))
    for c in configs:
        seeds = sorted(s for (k, s) in cells if k == c)
        per_stat = [[f(cells[(c, s)]) for s in seeds] for _, f in STATISTICS]
        row = " | ".join(
            ", ".join(f"{x:.1f}" for x in xs) + f" (mean {sum(xs) / len(xs):.1f})" for xs in per_stat
        )
        print(f"| {c}, seeds {seeds} | {row} |")


if __name__ == "__main__":
    main()
