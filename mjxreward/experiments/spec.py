"""Declarative reproductions of the paper's tables: grids of training runs and a report.

An experiment spec is a TOML file in ``train/experiments/`` (``table2.toml`` ...)::

    name = "table5"
    title = "SA reward vs sparse, subtask and azimuth"
    [grid]                      # the cells: the Cartesian product of these lists
    scene = ["A", "B"]
    reward = ["sparse", "subtask", "azimuth", "sa"]
    algorithm = ["ppo"]
    [scales.smoke]              # TrainConfig fields for each scale
    seeds = 2
    timesteps = 20000
    [scales.smoke.ddpg]         # optional: overrides for the cells of one algorithm
    timesteps = 10000
    [scales.paper]
    seeds = 30
    [[claims]]                  # the paper's figures, printed beside ours
    text = "SA: convergence over +200% faster than sparse (DPPO)"
    reward = "sa"
    algorithm = "ppo"
    metric = "convergence"
    value = 200.0
    [[claims]]                  # an n sweep's best sequence length (Table 3)
    text = "n = 9 is best in scene A"
    scene = "A"
    metric = "best_n"
    value = 9

A top-level ``population = ["entropy_cost", ...]`` names grid keys (TrainConfig fields)
whose cells train side by side as one PPO/A2C population program
(:mod:`mjxreward.experiments.populations`); each cell is then reported as any other.

Claims with ``metric`` "convergence", "mean" or "std" compare % changes against the
baseline reward (``sparse``); "best_n" compares the first of :func:`sweep_ranking`;
"converges" (with ``value`` 0) is a claim that the named cells converge at all, judged
within each cell's own budget.
Grid keys other than ``scene``/``reward``/``algorithm`` that name a ``RewardParams``
field (e.g. ``sequence_length``) become reward overrides. ``run_experiment`` trains each
cell (seeds vmapped in one program) into ``OUT/cells/<cell>/``, skips cells already marked
done (so a killed experiment resumes without redoing them, and a half-done cell resumes
from its checkpoint), then writes ``OUT/report.md``, ``OUT/curves.csv`` and figures. ``workers=N`` trains N cells
at a time, each in its own process (its output in the cell's ``train.log``).

A sub-table of a scale named after an algorithm (``[scales.default.ddpg]``) overrides that
scale's fields for that algorithm's cells only: off-policy training costs many more CPU
seconds per environment step, so its cells get their own budget (the report states each
cell's budget). ``env_overrides`` and ``reward_overrides`` are TrainConfig fields, not
sub-tables (``env_overrides = {randomize = "workspace"}`` sets the env of every cell).
A sub-table named after a reward (``[scales.default.sparse]``) applies over the
algorithm's. Any other slice of the grid gets its own fields from an ``[[scales.NAME.override]]``
entry, applied last, in file order: ``where`` names grid keys and a value or a list of
values, and the entry's other keys are TrainConfig fields::

    [[scales.default.override]]     # the cells that decide a claim get more seeds
    where = {scene = "B", reward = "subtask", algorithm = "a2c"}
    seeds = 24

A scale's ``heldout_layouts = N`` (not a TrainConfig field) scores every seed of each
finished cell on the first ``N`` layouts of the held-out set that judges it, into
``OUT/heldout/<cell>/`` (:mod:`mjxreward.experiments.heldout_scores`); the report gains a
section on them. ``heldout_sets = ["heldout", "fresh"]`` beside it scores each seed on the
fresh held-out set as well (``OUT/heldout_fresh/<cell>/``; :data:`mjxreward.envs.heldout.FRESH_SEED`),
and the report shows the two side by side; the default is ``["heldout"]``.

A top-level ``tuning = true`` marks a spec whose results decide a choice (the
``tuning_*`` stages of ``docs/protocol.md``). Such a spec may not name the fresh set: it is
refused when the spec is read, before anything is traced or trained, so the fresh set stays
unseen by every choice. A spec that ``extends`` a tuning spec is one too, unless it says
``tuning = false``.
"""

from __future__ import annotations

import dataclasses
import itertools
import pathlib
import tomllib
from typing import Any, Mapping, Sequence

from mjxreward.experiments.cellrun import DONE, CellRun, read_cell_run  # noqa: F401
from mjxreward.rewards import RewardParams
from mjxreward.runner.config import ALGORITHMS, SHARED_FIELDS, TrainConfig
from mjxreward.runner.registry import setting_owners


def _spec_dir() -> pathlib.Path:
    """``train/experiments`` of the repository, installed as ``mjxreward.experiment_specs``."""
    import importlib.resources

    return pathlib.Path(str(importlib.resources.files("mjxreward.experiment_specs")))


SPEC_DIR = _spec_dir()
SCALES = ("smoke", "default", "paper")
_BASE_KEYS = ("scene", "reward", "algorithm")
# % changes against the baseline reward, and the best sequence length of an n sweep.
CLAIM_METRICS = ("convergence", "mean", "std", "best_n", "converges")


@dataclasses.dataclass(frozen=True)
class Claim:
    """One figure the paper states, compared against the matching cells."""

    text: str
    metric: str  # one of CLAIM_METRICS
    value: float  # the paper's % change (positive = better), or its best n for "best_n"
    reward: str | None = None
    algorithm: str | None = None
    scene: str | None = None


@dataclasses.dataclass(frozen=True)
class ExperimentSpec:
    """A parsed experiment spec (see the module docstring)."""

    name: str
    title: str
    grid: Mapping[str, Sequence[Any]]
    scales: Mapping[str, Mapping[str, Any]]
    claims: tuple[Claim, ...] = ()
    baseline_reward: str = "sparse"
    threshold: float = 0.9
    exclude: tuple[Mapping[str, Any], ...] = ()
    population: tuple[str, ...] = ()
    tuning: bool = False
    # The spec's file, then the files it extends (provenance hashes them); () when built
    # in memory.
    files: tuple[pathlib.Path, ...] = dataclasses.field(default=(), compare=False)

    def cells(self) -> list[dict]:
        """Every cell of the grid, as a dict of grid key -> value, in a stable order, less
        those matching an ``[[exclude]]`` entry (all of its keys equal)."""
        keys = list(self.grid)
        cells = [dict(zip(keys, vals)) for vals in itertools.product(*(self.grid[k] for k in keys))]
        return [c for c in cells
                if not any(all(c.get(k) == v for k, v in ex.items()) for ex in self.exclude)]

    def restrict(self, **keep: Any) -> "ExperimentSpec":
        """The same spec over a slice of its grid: each named key keeps only the given
        value(s), in the grid's own order. Cells already trained in an experiment
        directory are reused by a later, fuller run.

        Raises:
          ValueError: a key the grid does not vary, or a value it does not list.

        >>> spec = load_spec("table5").restrict(scene="A", reward=["sa", "sparse"])
        >>> [(c["scene"], c["reward"]) for c in spec.cells()]
        [('A', 'sparse'), ('A', 'sa')]
        """
        grid = dict(self.grid)
        for key, values in keep.items():
            if key not in grid:
                raise ValueError(f"cannot restrict {self.name} by {key!r}: its grid varies "
                                 f"{list(grid)}")
            wanted = list(values) if isinstance(values, (list, tuple)) else [values]
            for v in wanted:
                if v not in grid[key]:
                    raise ValueError(f"{self.name} has no {key}={v!r}; its grid lists "
                                     f"{key} = {list(grid[key])}")
            grid[key] = [v for v in grid[key] if v in wanted]
        return dataclasses.replace(self, grid=grid)

    def scale(self, name: str, algorithm: str | None = None) -> dict:
        """The ``TrainConfig`` fields of scale ``name``; with ``algorithm``, its sub-table
        (``[scales.NAME.ALGORITHM]``) merged over the shared fields."""
        if name not in self.scales:
            raise ValueError(f"unknown scale {name!r} for {self.name}; choose one of {sorted(self.scales)}")
        raw = self.scales[name]
        out = {k: v for k, v in raw.items()
               if not _is_sub_table(k, v) and k not in (HELDOUT_KEY, HELDOUT_SETS_KEY)}
        if algorithm is not None:
            out.update(raw.get(algorithm, {}))
        return out

    def heldout_layouts(self, name: str) -> int | None:
        """The held-out layouts each seed of scale ``name`` is scored on after training
        (its ``heldout_layouts``; :mod:`mjxreward.experiments.heldout_scores`), or None.

        >>> load_spec("table5").heldout_layouts("default") is None  # its cells: curves alone
        True
        """
        self.scale(name)  # an unknown scale is refused as there
        return self.scales[name].get(HELDOUT_KEY)

    def heldout_sets(self, name: str) -> tuple[str, ...]:
        """The held-out sets each seed of scale ``name`` is scored on (its ``heldout_sets``,
        default ``("heldout",)``; () without ``heldout_layouts``).

        Raises:
          ValueError: an unknown set, or the fresh set in a tuning spec.

        >>> load_spec("dependable_workspace").heldout_sets("default")
        ('heldout',)
        >>> load_spec("table5").heldout_sets("default")
        ()
        """
        if self.heldout_layouts(name) is None:
            return ()
        sets = self.scales[name].get(HELDOUT_SETS_KEY, DEFAULT_HELDOUT_SETS)
        _check_heldout_sets(f"{self.name}: [scales.{name}]", sets, self.tuning)
        return tuple(sets)

    def cell_settings(self, name: str, cell: Mapping[str, Any]) -> dict:
        """The scale's fields for one cell: its algorithm's sub-table, then its reward's
        (``[scales.NAME.sparse]``, e.g. a longer budget for the baseline, which sharpens
        the bound on a speed-up when the baseline never converges) applied over them."""
        out = self.scale(name, cell["algorithm"])
        out.update(self.scales[name].get(cell["reward"], {}))
        for entry in self.scales[name].get(OVERRIDE, ()):
            if _matches(entry["where"], cell):
                out.update({k: v for k, v in entry.items() if k != "where"})
        return out


#: The list of per-slice entries of a scale (``[[scales.NAME.override]]``).
OVERRIDE = "override"

#: A scale's held-out layout count (scores after training), not a TrainConfig field.
HELDOUT_KEY = "heldout_layouts"

#: A scale's list of held-out sets to score on (names of mjxreward.envs.heldout.LAYOUT_SETS).
HELDOUT_SETS_KEY = "heldout_sets"
DEFAULT_HELDOUT_SETS = ("heldout",)

#: The held-out sets a tuning spec may score on: never the fresh one.
TUNING_HELDOUT_SETS = ("heldout",)


def _check_heldout_sets(where: str, sets, tuning: bool) -> None:
    """Refuses a ``heldout_sets`` that is not a list of distinct set names, or one naming a
    set a tuning spec may not see."""
    from mjxreward.envs.heldout import LAYOUT_SETS

    if (not isinstance(sets, (list, tuple)) or not sets or len(set(map(str, sets))) != len(sets)
            or any(s not in LAYOUT_SETS for s in sets)):
        raise ValueError(f"{where} {HELDOUT_SETS_KEY} must be a list of distinct held-out sets "
                         f"from {list(LAYOUT_SETS)}, got {sets!r}")
    bad = [s for s in sets if s not in TUNING_HELDOUT_SETS]
    if tuning and bad:
        raise ValueError(f"{where} {HELDOUT_SETS_KEY} names {bad[0]!r}, which a tuning spec "
                         f"(tuning = true) may not score on; allowed: {list(TUNING_HELDOUT_SETS)}")


def _matches(where: Mapping[str, Any], cell: Mapping[str, Any]) -> bool:
    """Whether ``cell`` lies in the slice ``where`` (grid key -> value or list of values)."""
    return all(cell.get(k) in (v if isinstance(v, list) else [v]) for k, v in where.items())


#: TrainConfig fields that are tables themselves (``env_overrides = {randomize = "workspace"}``
#: in a scale), not per-algorithm or per-reward sub-tables.
CONFIG_TABLES = ("env_overrides", "reward_overrides", "population")


def _is_sub_table(key: str, value) -> bool:
    return (isinstance(value, Mapping) and key not in CONFIG_TABLES) or key == OVERRIDE


def list_specs(spec_dir: pathlib.Path = SPEC_DIR) -> list[str]:
    return sorted(p.stem for p in pathlib.Path(spec_dir).glob("*.toml"))


#: The key by which a spec names the spec it is written over (``extends = "table5"``).
EXTENDS = "extends"


def _read_toml(path: pathlib.Path, chain: tuple[str, ...] = ()) -> dict:
    """A spec file's table with its ``extends`` chain resolved (:func:`load_spec`)."""
    raw = tomllib.loads(path.read_text())
    base_name = raw.pop(EXTENDS, None)
    if base_name is None:
        return raw
    chain = (*chain, path.stem)
    if not isinstance(base_name, str):
        raise ValueError(f"{path.name}: {EXTENDS} must name a spec of {path.parent}, got {base_name!r}")
    base_path = path.parent / f"{base_name}.toml"
    if base_name in chain:
        raise ValueError(f"{path.name}: {EXTENDS} makes a cycle: {' -> '.join((*chain, base_name))}")
    if not base_path.exists():
        raise ValueError(f"{path.name}: {EXTENDS} = {base_name!r} names no spec; choose one of "
                         f"{list_specs(path.parent)}")
    base = _read_toml(base_path, chain)
    merged = {k: v for k, v in base.items() if k not in ("name", "title")}
    for k, v in raw.items():
        if k in ("grid", "scales") and isinstance(v, Mapping):
            table = dict(merged.get(k, {}))
            for key, value in v.items():
                if k == "scales" and isinstance(value, Mapping):
                    value = {**table.get(key, {}), **value}  # field by field, each whole
                table[key] = value
            merged[k] = table
        else:
            merged[k] = v
    return merged


def load_spec(name_or_path: str | pathlib.Path, spec_dir: pathlib.Path = SPEC_DIR) -> ExperimentSpec:
    """Reads ``train/<name>.toml`` (or a path) into an :class:`ExperimentSpec`.

    A spec may be written over another one of its folder: ``extends = "NAME"`` takes that
    spec's grid, scales, claims and other keys (not its ``name`` or ``title``). The new
    file's top-level keys replace the base's, except ``[grid]``, whose keys replace the
    base's one by one, and ``[scales]``, where each scale's fields replace the base's one
    by one (a field replaces whole: an ``env_overrides`` table is not merged), and a
    scale the base lacks is added. A base may extend another; a cycle is refused.

    >>> spec = load_spec("tuning_workspace_ramp_60m")  # extends tuning_workspace_ramp
    >>> spec.scale("default")["timesteps"], spec.scale("default")["num_envs"]
    (60000000, 512)
    """
    path = pathlib.Path(name_or_path)
    if path.suffix != ".toml":
        path = pathlib.Path(spec_dir) / f"{name_or_path}.toml"
    if not path.exists():
        raise ValueError(f"unknown experiment {str(name_or_path)!r}; choose one of {list_specs(spec_dir)}")
    raw = _read_toml(path)
    tuning = raw.get("tuning", False)
    if not isinstance(tuning, bool):
        raise ValueError(f"{path.name}: tuning must be true or false, got {tuning!r}")
    try:
        grid = {k: list(v) if isinstance(v, list) else [v] for k, v in raw["grid"].items()}
        for k in _BASE_KEYS:
            if k not in grid:
                raise ValueError(f"{path.name}: [grid] must list {k!r}")
        claims = tuple(Claim(**c) for c in raw.get("claims", []))
        for cl in claims:
            if cl.metric not in CLAIM_METRICS:
                raise ValueError(f"{path.name}: claim {cl.text!r} has unknown metric "
                                 f"{cl.metric!r}; choose one of {list(CLAIM_METRICS)}")
            if cl.metric == "best_n" and "sequence_length" not in grid:
                raise ValueError(f"{path.name}: claim {cl.text!r} is about the best n, but "
                                 f"[grid] does not vary 'sequence_length'")
        for scale_name, fields in raw.get("scales", {}).items():
            _check_overrides(path.name, scale_name, grid, fields.get(OVERRIDE, []))
            n = fields.get(HELDOUT_KEY)
            if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
                raise ValueError(f"{path.name}: [scales.{scale_name}] {HELDOUT_KEY} must be "
                                 f"a layout count >= 1, got {n!r}")
            if HELDOUT_SETS_KEY in fields:
                if n is None:
                    raise ValueError(f"{path.name}: [scales.{scale_name}] {HELDOUT_SETS_KEY} "
                                     f"needs {HELDOUT_KEY} (the layouts per seed) beside it")
                _check_heldout_sets(f"{path.name}: [scales.{scale_name}]",
                                    fields[HELDOUT_SETS_KEY], tuning)
            for k, v in fields.items():
                if k == OVERRIDE:
                    continue
                if _is_sub_table(k, v) and k not in grid["algorithm"] + grid["reward"]:
                    raise ValueError(
                        f"{path.name}: [scales.{scale_name}.{k}] overrides an algorithm or "
                        f"reward the grid does not have; choose one of "
                        f"{sorted(grid['algorithm'] + grid['reward'])}")
        return ExperimentSpec(
            name=raw.get("name", path.stem),
            title=raw.get("title", path.stem),
            grid=grid,
            scales=raw.get("scales", {}),
            claims=claims,
            baseline_reward=raw.get("baseline_reward", "sparse"),
            threshold=float(raw.get("threshold", 0.9)),
            exclude=tuple(_check_exclude(path.name, grid, raw.get("exclude", []))),
            population=tuple(_check_population(path.name, grid, raw.get("population", []))),
            tuning=tuning,
            files=_spec_files(path),
        )
    except (KeyError, TypeError) as e:
        raise ValueError(f"malformed experiment spec {path}: {e}") from e


def _spec_files(path: pathlib.Path) -> tuple[pathlib.Path, ...]:
    """``path`` and the files its ``extends`` chain reads, in that order (cycles and missing
    bases were refused by :func:`_read_toml` already)."""
    files = [path.resolve()]
    while True:
        base = tomllib.loads(files[-1].read_text()).get(EXTENDS)
        if not isinstance(base, str):
            return tuple(files)
        files.append((files[-1].parent / f"{base}.toml").resolve())


def _check_overrides(where: str, scale: str, grid: Mapping, entries) -> None:
    for e in entries:
        if not isinstance(e, Mapping) or not isinstance(e.get("where"), Mapping) or len(e) < 2:
            raise ValueError(f"{where}: each [[scales.{scale}.override]] needs a 'where' table "
                             f"and at least one field to set, got {e!r}")
        for k, v in e["where"].items():
            bad = [x for x in (v if isinstance(v, list) else [v]) if k not in grid or x not in grid[k]]
            if bad:
                raise ValueError(f"{where}: [[scales.{scale}.override]] where {k} = {v!r} names "
                                 f"{bad}, which the grid does not have; grid: {dict(grid)}")


def _check_population(where: str, grid: Mapping, keys) -> list[str]:
    fields = set(SHARED_FIELDS) | set(setting_owners())
    for k in keys:
        if k not in grid or k not in fields:
            raise ValueError(f"{where}: population key {k!r} must be a [grid] key that names a "
                             f"TrainConfig field (e.g. entropy_cost); grid: {list(grid)}")
    return list(keys)


def _check_exclude(where: str, grid: Mapping, entries) -> list[dict]:
    for e in entries:
        bad = {k: v for k, v in e.items() if k not in grid or v not in grid[k]}
        if bad:
            raise ValueError(f"{where}: [[exclude]] entry {dict(e)} names {bad}, which the "
                             f"grid does not have; grid: {dict(grid)}")
    return [dict(e) for e in entries]


def cell_name(cell: Mapping[str, Any]) -> str:
    """The folder name of a cell under ``OUT/cells/``.

    >>> cell_name({"scene": "A", "reward": "sa", "algorithm": "ppo"})
    'scene-A_reward-sa_algorithm-ppo'
    """
    return "_".join(f"{k}-{v}" for k, v in cell.items())


CELLS = "cells"  # the folder of an experiment's cells, under its output folder


def cells_dir(out: str | pathlib.Path) -> pathlib.Path:
    """The folder that holds every cell's run directory of the experiment in ``out``.

    >>> cells_dir("runs/table5-smoke").as_posix()
    'runs/table5-smoke/cells'
    """
    return pathlib.Path(out) / CELLS


def cell_dir(out: str | pathlib.Path, cell: Mapping[str, Any] | str) -> pathlib.Path:
    """The run directory of ``cell`` (a grid cell, or its :func:`cell_name`) in ``out``.

    >>> cell_dir("runs/t", {"scene": "A", "reward": "sa"}).as_posix()
    'runs/t/cells/scene-A_reward-sa'
    >>> cell_dir("runs/t", "scene-A_reward-sa") == cell_dir("runs/t", {"scene": "A", "reward": "sa"})
    True
    """
    return cells_dir(out) / (cell if isinstance(cell, str) else cell_name(cell))


def read_rows(run_dir: pathlib.Path) -> list[dict]:
    """The ``metrics.jsonl`` rows of a cell's run directory (``[]`` before it has any).

    The run's own reader (:func:`mjxreward.runner.rundir.read_jsonl`): a line still being
    written (or cut by a kill) is skipped, so ``--status`` is safe beside a running cell.
    """
    from mjxreward.runner.rundir import read_jsonl

    return read_jsonl(run_dir / "metrics.jsonl")


def cell_config(cell: Mapping, settings: Mapping):
    """The :class:`mjxreward.TrainConfig` of one cell: the grid values (reward
    parameters among them become ``reward_overrides``) over the scale's settings. Built, and
    so validated, before anything trains."""
    reward_fields = {f.name for f in dataclasses.fields(RewardParams)}
    overrides = {k: v for k, v in cell.items() if k in reward_fields}
    other = {k: v for k, v in cell.items() if k not in reward_fields}
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    reward_overrides = dict(settings.pop("reward_overrides", {}), **overrides)
    return TrainConfig(**other, **settings, reward_overrides=reward_overrides)


def available_algorithms() -> set[str]:
    """The algorithms this installation can train (cells of others are reported as not run)."""
    return set(ALGORITHMS)
