#!/usr/bin/env python3
"""Adds the sample budget that a cell's settings imply to cells stored before
the budget was part of a cell's recorded settings.

A cell of svpg-table1 records its settings as the `Debug` text of the
experiment's `CellSetup`, and `--resume` recomputes a cell whose text differs
from what the code gives now. The text now also holds the budget that the
library derives from the settings (`ValidSvpgParams::budget`), so that a change
of that rule under the same settings can never leave a cell looking current.

The rule changed only for Joint (its one agent now fills every particle's
whole-path share, not one particle's). For every other method the budget is
one particle's, as before, so this script writes it into their stored
settings; it refuses Joint cells, which must be computed again. The rule is
restated here as `ValidSvpgParams::budget` has it; `xtask reproduce --resume`
then checks the result, since a cell whose text is not exactly what the code
records now is moved aside as stale.

    python3 crates/stein-svpg/scripts/record_sample_budget.py CELLS_DIR
"""

import json
import os
import re
import sys
import tempfile

PARAMS = re.compile(
    r"params: ValidSvpgParams\(SvpgParams \{ method: (\w+), num_particles: (\d+), "
    r"num_envs: (\d+), num_steps: (\d+), sampling: (WholePaths \{ min_samples: (\d+) \}|\w+),"
)


def budget_text(settings):
    m = PARAMS.search(settings)
    if m is None:
        raise ValueError("no SvpgParams in the settings")
    method, particles, envs, steps = m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(4))
    if method == "Joint":
        raise ValueError("a Joint cell: its budget changed, compute it again")
    whole = f"Some({int(m.group(6))})" if m.group(6) else "None"
    return (
        f"budget: SampleBudget {{ agents: {particles}, envs_per_agent: {envs}, "
        f"steps: {steps}, whole_path_samples: {whole} }}, "
    )


def main(cells_dir):
    changed = 0
    for name in sorted(os.listdir(cells_dir)):
        if not name.endswith(".json"):
            continue
        path = os.path.join(cells_dir, name)
        with open(path) as f:
            text = f.read()
        settings = json.loads(text).get("settings")
        if settings is None or "budget: SampleBudget" in settings:
            continue
        at = settings.index(", scale: Scale {") + 2
        new = settings[:at] + budget_text(settings) + settings[at:]
        # Only the settings string changes: the rest of the file (the value,
        # with the sweep's own encoding of non-finite numbers) stays as the
        # sweep wrote it.
        old_json, new_json = (json.dumps(v, ensure_ascii=False) for v in (settings, new))
        if text.count(old_json) != 1:
            raise ValueError(f"{path}: the settings string is not found once")
        fd, tmp = tempfile.mkstemp(dir=cells_dir, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text.replace(old_json, new_json))
        os.replace(tmp, path)
        changed += 1
    print(f"{changed} cells given their budget in {cells_dir}")


if __name__ == "__main__":
    main(sys.argv[1])
