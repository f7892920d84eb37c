"""How each final deterministic maze path moves past the block (docs/stein-sidp.md).

Usage: python3 maze_moves.py DIR   (DIR from `cargo xtask reproduce sidp-maze --out DIR`)

For every cell, method and particle: its route (`*` = reached the goal), where
the path ended, and its smallest and largest x-move per step (the move is 0.3 a,
so 0.3 is a saturated x-action) over the steps after it got past the block's
left edge (x > 7) and before the arena's right wall (x = 10). Then, per route and outcome, the mean of the smallest x-move.
"""
import glob
import json
import sys
from statistics import mean

METHODS = ["independent", "svpg_rbf", "svpg_js"]
groups = {}
for path in sorted(glob.glob(f"{sys.argv[1]}/sidp-maze/cells/*.json")):
    cell = json.load(open(path))
    value = cell["value"]
    for method, paths, routes in zip(METHODS, value["paths"], value["particle_routes"]):
        for points, route in zip(paths, routes):
            # Past the block's left edge and off the arena's right wall (where
            # the x-move is blocked).
            past = [p for p in points if 7.0 < p[0] < 9.95]
            dx = [b[0] - a[0] for a, b in zip(past, past[1:]) if abs(b[0] - a[0]) > 1e-9 or abs(b[1] - a[1]) > 1e-9]
            if not dx:
                continue
            end = points[-1]
            print(f"seed {cell['seed']} {method:11} {route:7} end ({end[0]:5.2f}, {end[1]:5.2f}) "
                  f"x-move min {min(dx):.2f} max {max(dx):.2f}")
            groups.setdefault((route.rstrip("*"), route.endswith("*")), []).append(min(dx))
for (route, goal), v in sorted(groups.items()):
    print(f"{route:5} {'goal' if goal else 'missed'}: {len(v)} paths, smallest x-move {mean(v):.2f} on average")
