"""Grid cells that differ only in PPO settings, trained as one population program.

A spec that names grid keys under ``population`` (``population = ["entropy_cost",
"learning_rate"]``, each also a ``[grid]`` key) trains the cells that differ only in those
keys together: one ``TrainConfig(population={key: values})`` in one compiled program, in
a folder of its own (``OUT/populations/<cell without those keys>``, resumable like any
cell). Once it is done, each member's rows are written into its own cell's folder, with
the config that cell would have had if trained alone, so reports, sharing and seed
extension treat it as any other cell. A group is formed only when its cells make up the
whole product of the values and none of them has started on its own, and only for agents
that read ``population`` (PPO, A2C); other cells train one by one as usual.
"""

from __future__ import annotations

import itertools
import json
from typing import Callable, Sequence

from mjxreward.experiments.experiment import Experiment
from mjxreward.experiments.spec import DONE, cell_config, cell_name, read_rows

#: Marks a population folder whose members were written into their cells.
SPLIT = "SPLIT"
#: The columns a population run adds to its rows (left out of each member cell's rows).
_POPULATION_COLUMNS = ("member",)


def group_populations(exp: Experiment, todo: Sequence[tuple],
                      log: Callable[[str], None] = print) -> list[tuple]:
    """``todo`` with each complete group of population cells replaced by one item that
    trains the group (``(tag, base cell, settings with population, group folder)``)."""
    spec, out = exp.spec, exp.out
    keys = tuple(spec.population)
    if not keys:
        return list(todo)
    from mjxreward.runner.registry import get_agent

    groups: dict[str, list] = {}
    rest = []
    for item in todo:
        tag, cell, settings, run_dir = item
        fresh = run_dir == exp.cell_dir(cell) and not (run_dir / "config.json").exists()
        if not fresh or "population" not in get_agent(cell["algorithm"]).fields:
            rest.append(item)
            continue
        base = {k: v for k, v in cell.items() if k not in keys}
        groups.setdefault(json.dumps([base, settings], sort_keys=True, default=str), []).append(item)
    out_todo = list(rest)
    for items in groups.values():
        cells = [it[1] for it in items]
        values = {k: [v for v in spec.grid[k] if any(c[k] == v for c in cells)] for k in keys}
        members = [dict(zip(keys, vals)) for vals in itertools.product(*values.values())]
        base = {k: v for k, v in cells[0].items() if k not in keys}
        by_member = {json.dumps(m, sort_keys=True): it for m in members for it in items
                     if all(it[1][k] == m[k] for k in keys)}
        if len(items) < 2 or len(by_member) != len(members) or len(items) != len(members):
            out_todo += items
            continue
        group_dir = out / "populations" / cell_name(base)
        group_dir.mkdir(parents=True, exist_ok=True)
        (group_dir / "members.json").write_text(json.dumps(
            [by_member[json.dumps(m, sort_keys=True)][1] for m in members], indent=2) + "\n")
        settings = dict(items[0][2], population=values)
        log(f"{cell_name(base)}: {len(members)} cells train as one population ({', '.join(keys)})")
        out_todo.append((f"[population] {cell_name(base)}", base, settings, group_dir))
    return out_todo


def split_populations(exp: Experiment) -> list[str]:
    """Writes each finished population's member rows into their cells' folders (once).

    Returns:
      The names of the cells written.
    """
    written = []
    for group_dir in sorted((exp.out / "populations").glob("*")):
        if not (group_dir / DONE).exists() or (group_dir / SPLIT).exists():
            continue
        cells = json.loads((group_dir / "members.json").read_text())
        conf = json.loads((group_dir / "config.json").read_text())
        rows = read_rows(group_dir)
        seeds = int(conf["config"]["seeds"])
        for m, cell in enumerate(cells):
            run_dir = exp.cell_dir(cell)
            run_dir.mkdir(parents=True, exist_ok=True)
            mine = [{k: v for k, v in r.items() if k not in _POPULATION_COLUMNS
                     and not k.startswith("hp/")} | {"seed_index": int(r["seed_index"]) % seeds}
                    for r in rows if r.get("member") == m]
            (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in mine))
            own = cell_config(cell, exp.cell_settings(cell)).to_dict()
            (run_dir / "config.json").write_text(json.dumps(
                {**conf, "config": own, "population_of": str(group_dir), "member": m},
                indent=2) + "\n")
            (run_dir / DONE).write_text("ok\n")
            written.append(cell_name(cell))
        (group_dir / SPLIT).write_text("ok\n")
    return written
