"""Cells beyond one training run: imported from a published table, or extended by seeds.

* **Import** (:func:`import_published`). A published folder (``results/table5``) keeps
  every evaluation of every cell (``curves.csv``) and what each cell trained
  (``provenance.json``), not the checkpoints. A cell whose recorded seeds, envs and budget
  equal what the spec's scale now asks is written into an experiment folder as a finished
  cell (its ``metrics.jsonl``, a ``config.json`` that says where it came from, ``DONE``),
  so a rerun trains only the cells the spec changed. A cell published with fewer seeds
  is imported too, and extended. Where the provenance records each cell's full
  configuration, it must equal the spec's but for the seeds; older provenance records only
  seeds, envs and budget, and the spec's other fields are trusted to be those the table
  was published with (``tests/test_results.py`` holds the two together).
* **Sharing** (:func:`share_cells`). A cell is addressed by its full training
  configuration, not by the table that names it: Table 4's sparse/PPO cell is Table 5's
  when every ``TrainConfig`` field is equal. A finished cell of another experiment folder
  with that configuration is copied in (its rows, checkpoints and ``config.json``, which
  records ``shared_from``), so it is trained once. One with more seeds gives its first
  ones (seed ``i`` is ``PRNGKey(seed + i)``, so they are what a run with fewer seeds
  trains); one with fewer is copied whole and extended.
* **Extension by seeds** (:func:`plan_extension`, :func:`merge_extensions`). A finished
  cell with N seeds whose scale now asks for M > N, all else equal, trains only seeds
  N..M-1, in a folder of its own inside the cell (``extend-seeds-N-M``, resumable like any
  cell). Seed ``i`` of a run uses ``PRNGKey(seed + i)``, and each seed's training is its
  own, so the new seeds are those an M-seed run would have: independent of the first N.
  Once they finish, their rows join the cell's ``metrics.jsonl`` and the cell records M
  seeds.
* **A longer budget** (:func:`plan_longer_budget`): a finished cell whose scale now asks
  more steps, all else equal, resumes from its last checkpoint to the new budget (an
  imported cell has no checkpoint: it does not match the spec, so it is not imported, and
  is trained afresh).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
from typing import Callable, Mapping, Sequence

from mjxreward.experiments.experiment import Experiment
from mjxreward.experiments.spec import DONE, cell_config, cell_name, cells_dir, read_rows
from mjxreward.runner.config import TrainConfig

#: Marks an extension folder whose rows were merged into its cell.
MERGED = "MERGED"


def _config_json(run_dir: pathlib.Path) -> dict | None:
    from mjxreward.runner.rundir import read_config_json

    return read_config_json(run_dir)


def _same_but(have: Mapping, want: Mapping, keys: Sequence[str]) -> bool:
    """Whether two configs (``config.json``'s ``config``) agree on all fields but ``keys``
    (an older file's fields of other agents left out: ``TrainConfig.current_layout``)."""
    def rest(d):
        return json.dumps({k: v for k, v in TrainConfig.current_layout(d).items()
                           if k not in keys}, sort_keys=True)
    return rest(have) == rest(want)


def import_published(exp: Experiment, src: str | pathlib.Path,
                     log: Callable[[str], None] = print) -> list[str]:
    """Writes the cells of the published folder ``src`` that still match ``exp``'s spec at
    its scale into ``exp.out / "cells"`` as finished cells, and ``src``'s provenance parts
    into its ``provenance.json`` (each marked ``imported_from``). Cells already in the
    folder and cells the spec now trains differently are left alone.

    Returns:
      The names of the cells imported.

    Raises:
      FileNotFoundError: ``src`` lacks ``curves.csv`` or ``provenance.json``.
    """
    from mjxreward.experiments.report import read_curves

    spec, src, out = exp.spec, pathlib.Path(src), exp.out
    for name in ("curves.csv", "provenance.json"):
        if not (src / name).is_file():
            raise FileNotFoundError(f"{str(src)!r} holds no {name} to import cells from")
    prov = json.loads((src / "provenance.json").read_text())
    rows, _ = read_curves(src / "curves.csv", spec.cells())
    done = []
    for cell in spec.cells():
        name, run_dir = cell_name(cell), exp.cell_dir(cell)
        got = prov.get("cells", {}).get(name)
        if got is None or not rows[name] or (run_dir / "config.json").exists():
            continue
        cfg = cell_config(cell, exp.cell_settings(cell))
        budget = cfg.iterations * cfg.steps_per_iteration
        # Fewer published seeds than asked, all else equal: imported, and the seed
        # extension trains only the rest.
        if ((got["num_envs"], got["env_steps_per_seed"]) != (cfg.num_envs, budget)
                or got["seeds"] > cfg.seeds):
            log(f"{name}: not imported: published {got['seeds']} seeds x "
                f"{got['env_steps_per_seed']:,} steps, the spec now asks {cfg.seeds} x {budget:,}")
            continue
        if "config" in got and not _same_but(got["config"], cfg.to_dict(), ("seeds",)):
            log(f"{name}: not imported: published with another training configuration")
            continue
        cfg = dataclasses.replace(cfg, seeds=int(got["seeds"]))
        run_dir.mkdir(parents=True, exist_ok=True)
        cell_rows = [dict(r) for r in rows[name]]
        if got.get("train_seconds") is not None:  # the cell's own clock, at its last evaluation
            last = max(range(len(cell_rows)), key=lambda i: cell_rows[i]["env_steps"])
            cell_rows[last]["wall_time"] = got["train_seconds"]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in cell_rows))
        (run_dir / "config.json").write_text(json.dumps({
            "config": cfg.to_dict(), "iterations": cfg.iterations,
            "steps_per_iteration": cfg.steps_per_iteration, "git": got.get("git"),
            "imported_from": str(src)}, indent=2) + "\n")
        (run_dir / DONE).write_text("ok\n")
        done.append(name)
        log(f"{name}: imported from {src} ({cfg.seeds} seeds, no checkpoint)")
    _merge_parts(out / "provenance.json", prov.get("parts", []), str(src))
    return done


def _merge_parts(path: pathlib.Path, parts: Sequence[Mapping], src: str) -> None:
    """Puts ``parts`` (another folder's provenance) before ``path``'s own, once."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        doc = {"parts": []}
    have = {p.get("id") for p in doc.get("parts", [])}
    new = [{**p, "imported_from": src} for p in parts if p.get("id") not in have]
    doc["parts"] = new + list(doc.get("parts", []))
    path.write_text(json.dumps(doc, indent=2) + "\n")


def plan_extension(cell: Mapping, settings: Mapping,
                   run_dir: pathlib.Path) -> tuple[dict, pathlib.Path] | None:
    """For a finished cell that has fewer seeds than ``settings`` ask and is otherwise
    trained the same: ``(settings of the new seeds, their folder)``; else ``None``.

    >>> import tempfile
    >>> plan_extension({"scene": "A", "reward": "sa", "algorithm": "ppo"}, {"seeds": 4},
    ...                pathlib.Path(tempfile.mkdtemp())) is None   # not a finished cell
    True
    """
    conf = _config_json(run_dir)
    if conf is None or not (run_dir / DONE).exists():
        return None
    want = cell_config(cell, settings).to_dict()
    have = dict(conf.get("config", {}))
    n, m = int(have.get("seeds", 0)), int(want["seeds"])
    if m <= n or not _same_but(have, want, ("seeds", "seed")):
        return None
    ext = dict(settings, seeds=m - n, seed=int(want["seed"]) + n)
    return ext, run_dir / f"extend-seeds-{n}-{m}"


def plan_longer_budget(cell: Mapping, settings: Mapping, run_dir: pathlib.Path) -> bool:
    """Whether a finished cell is to resume to the longer budget ``settings`` now ask,
    all else equal: only a cell with a checkpoint to resume from (a trained one, not an
    imported one), since training resumes where the checkpoint left off.

    >>> import tempfile
    >>> plan_longer_budget({"scene": "A", "reward": "sa", "algorithm": "ppo"},
    ...                    {"timesteps": 10_000}, pathlib.Path(tempfile.mkdtemp()))
    False
    """
    conf = _config_json(run_dir)
    ckpt = run_dir / "checkpoints"
    if conf is None or not (run_dir / DONE).exists() or not ckpt.is_dir() or not any(ckpt.iterdir()):
        return False
    want = cell_config(cell, settings).to_dict()
    have = dict(conf.get("config", {}))
    return (int(want["timesteps"]) > int(have.get("timesteps", want["timesteps"]))
            and _same_but(have, want, ("timesteps",)))


def merge_extensions(run_dir: pathlib.Path) -> int:
    """Merges each finished, unmerged extension folder of a cell into it: its rows join
    the cell's ``metrics.jsonl`` (in seed order) and ``config.json`` records the seeds.

    Returns:
      The seeds added.
    """
    added = 0
    for ext in sorted(run_dir.glob("extend-seeds-*")):
        if not (ext / DONE).exists() or (ext / MERGED).exists():
            continue
        conf = _config_json(run_dir)
        rows = read_rows(run_dir) + read_rows(ext)
        rows.sort(key=lambda r: (r["seed"], r["env_steps"]))
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        new = int(_config_json(ext)["config"]["seeds"])
        conf["config"]["seeds"] = int(conf["config"]["seeds"]) + new
        conf.setdefault("extended_by", []).append(ext.name)
        # The extension's own revision: the cell's "git" names only its first part's.
        conf.setdefault("extension_git", {})[ext.name] = _config_json(ext).get("git")
        (run_dir / "config.json").write_text(json.dumps(conf, indent=2) + "\n")
        (ext / MERGED).write_text("ok\n")
        added += new
    return added


def share_cells(exp: Experiment, sources: Sequence[str | pathlib.Path],
                log: Callable[[str], None] = print) -> list[str]:
    """Copies into ``exp.out / "cells"`` every finished cell of the experiment folders
    ``sources`` whose training configuration equals the one ``exp``'s spec at its scale
    asks for a cell of its own, but for the number of seeds. Cells the folder already has
    are left alone.

    A source with at least the seeds asked gives their rows (checkpoints only when the
    seed counts are equal: a checkpoint holds every seed's state); one with fewer gives
    all of its own, and :func:`plan_extension` trains the rest. The copy's
    ``config.json`` records ``shared_from`` (the source folder and its seeds).

    Returns:
      The names of the cells copied.

    Raises:
      FileNotFoundError: a source is not an experiment folder (no ``cells/``).
    """
    found = []
    for src in map(pathlib.Path, sources):
        if not cells_dir(src).is_dir():
            raise FileNotFoundError(f"{str(src)!r} is not an experiment folder (no cells/ in it)")
        found += [d for d in sorted(cells_dir(src).iterdir()) if (d / DONE).exists()]
    copied = []
    for cell in exp.spec.cells():
        run_dir = exp.cell_dir(cell)
        if (run_dir / "config.json").exists():
            continue
        want = cell_config(cell, exp.cell_settings(cell))
        wanted = want.to_dict()
        for d in found:
            conf = _config_json(d)
            if conf is None or not _same_but(conf.get("config", {}), wanted, ("seeds",)):
                continue
            have = int(conf["config"]["seeds"])
            take = min(have, want.seeds)
            rows = [r for r in read_rows(d) if r["seed"] < want.seed + take]
            run_dir.mkdir(parents=True, exist_ok=True)
            if take == have and (d / "checkpoints").is_dir():
                shutil.copytree(d / "checkpoints", run_dir / "checkpoints", dirs_exist_ok=True)
            (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
            conf["config"]["seeds"] = take
            conf["shared_from"] = {"dir": str(d), "seeds": have, "git": conf.get("git")}
            (run_dir / "config.json").write_text(json.dumps(conf, indent=2) + "\n")
            (run_dir / DONE).write_text("ok\n")
            copied.append(cell_name(cell))
            log(f"{cell_name(cell)}: shared from {d} ({take} of its {have} seeds)")
            break
    return copied
