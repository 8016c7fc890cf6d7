"""Per-query records of a planner benchmark, in OMPL's benchmark log format.

One record is one (planner, layout) query: solved or not, its wall time, the end
effector's and the joints' path lengths, the path's smallest clearance and, for a failure,
the reason. The planner benchmark writes every planner's records into one log
(:func:`write_log`) in the format that OMPL's ``ompl_benchmark_statistics.py`` reads into
an SQLite database (the one Planner Arena shows); :func:`read_log` reads it back, and
every table of the benchmark is derived from the records (:func:`summarize`,
:func:`paired`).

The log's layout, as that parser reads it: a version line, the experiment's name and
properties, host, date, the setup and CPU as ``<<<| ... |>>>`` blocks, the seed, the time
and memory limits, the run count, the total time, the enum types (here: ``reason``, the
failure reasons), then per planner its name, its settings, the property names with their
SQL types, and one line of values per run (``v; v; ...; ``), ending with ``.``.
"""

from __future__ import annotations

import bisect
import datetime
import math
import platform
from typing import Mapping, NamedTuple, Sequence

import numpy as np


class QueryRecord(NamedTuple):
    """One planner's outcome on one held-out layout.

    Attributes:
      planner: the planner's name (``ompl-tuned``, ``policy``, ``hybrid``, ...).
      layout: the layout's index in the held-out set.
      obstacles: the layout's obstacle count.
      solved: a path certified collision-free that ends in the goal region.
      time: the query's wall time, s (everything the planner is charged).
      ee_path_length: the end effector's path length, m (NaN unsolved).
      joint_path_length: the joint-space path length, rad (NaN unsolved).
      clearance: the smallest clearance along the path's checked states, m (NaN unsolved).
      reason: why it failed ("" when solved).
      duration: the path executed from rest to rest at the arm's top joint speed, s (NaN
        unsolved; :func:`mjxreward.planners.smoothness.smoothness`).
      jerk: that execution's dimensionless squared jerk (NaN unsolved; same function).
    """

    planner: str
    layout: int
    obstacles: int
    solved: bool
    time: float
    ee_path_length: float = math.nan
    joint_path_length: float = math.nan
    clearance: float = math.nan
    reason: str = ""
    duration: float = math.nan
    jerk: float = math.nan


# Property names and SQL types in the log, in record order after ``planner``.
_PROPS = (("layout", "INTEGER"), ("obstacles", "INTEGER"), ("solved", "BOOLEAN"), ("time", "REAL"),
          ("ee path length", "REAL"), ("joint path length", "REAL"), ("clearance", "REAL"),
          ("reason", "ENUM"), ("execution time", "REAL"), ("squared jerk", "REAL"))


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return repr(float(v)) if isinstance(v, float) else str(v)


def write_log(path, records: Sequence[QueryRecord], experiment: str, time_limit: float,
              seed: int, setup: str, properties: dict | None = None,
              settings: dict | None = None, total_seconds: float = 0.0) -> None:
    """Writes ``records`` (any planners, any order) as one OMPL benchmark log.

    Args:
      path: the file to write.
      records: the queries.
      experiment: the experiment's name (one word: no spaces).
      time_limit: the planners' time limit per query, s.
      seed: the benchmark's seed.
      setup: a free-text description of the problem (the command, the layout set).
      properties: experiment properties, ``{name: value}`` (written as REAL, INTEGER or
        VARCHAR by the value's type).
      settings: per planner, ``{planner: {setting: value}}`` (its common properties).
      total_seconds: wall time spent collecting the data, s.

    >>> import tempfile, os
    >>> f = os.path.join(tempfile.mkdtemp(), "b.log")
    >>> write_log(f, [QueryRecord("p", 0, 1, True, 0.5, 1.0, 2.0, 0.01),
    ...               QueryRecord("p", 1, 2, False, 1.0, reason="timeout")], "demo", 1.0, 0, "two")
    >>> [(r.layout, r.solved, r.reason) for r in read_log(f)]
    [(0, True, ''), (1, False, 'timeout')]
    """
    if not experiment or any(c.isspace() for c in experiment):
        raise ValueError(f"experiment must be one word, got {experiment!r}")
    bad = [k for k in (properties or {}) if not k.isidentifier()]
    bad += [p for p in {r.planner for r in records} if not p or "\n" in p]
    if bad:
        raise ValueError(f"property and planner names must be identifiers / one line, got {bad!r}")
    reasons = [""] + sorted({r.reason for r in records if r.reason})
    planners = list(dict.fromkeys(r.planner for r in records))
    runs = {p: [r for r in records if r.planner == p] for p in planners}
    lines = ["mjxreward version 1", f"Experiment {experiment}"]
    props = properties or {}
    lines.append(f"{len(props)} experiment properties")
    for k, v in props.items():
        kind = "REAL" if isinstance(v, float) else "INTEGER" if isinstance(v, int) else "VARCHAR(512)"
        lines.append(f"{k} {kind} = {v}")
    lines += [f"Running on {platform.node() or 'unknown'}",
              f"Starting at {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M:%S}",
              "<<<|", setup.rstrip("\n"), "|>>>",
              "<<<|", f"{platform.machine()} {platform.processor() or ''}".strip(), "|>>>",
              f"{int(seed)} is the random seed", f"{float(time_limit)} seconds per run",
              "0 MB per run", f"{max((len(v) for v in runs.values()), default=0)} runs per planner",
              f"{float(total_seconds)} seconds spent to collect the data",
              "1 enum types", "|".join(["reason", "solved", *[r.replace("|", "/") for r in reasons[1:]]]),
              f"{len(planners)} planners"]
    for p in planners:
        common = (settings or {}).get(p, {})
        lines += [p, f"{len(common)} common properties"]
        lines += [f"{k} = {v}" for k, v in common.items()]
        lines.append(f"{len(_PROPS)} properties for each run")
        lines += [f"{name} {kind}" for name, kind in _PROPS]
        lines.append(f"{len(runs[p])} runs")
        for r in runs[p]:
            vals = [r.layout, r.obstacles, bool(r.solved), float(r.time), float(r.ee_path_length),
                    float(r.joint_path_length), float(r.clearance), reasons.index(r.reason),
                    float(r.duration), float(r.jerk)]
            lines.append("".join(_fmt(v) + "; " for v in vals))
        lines.append(".")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def read_log(path) -> list[QueryRecord]:
    """The records of a log that :func:`write_log` wrote, in its order. Properties are read
    by the names the log declares, so a log written before a property existed reads back
    with that field at its default (NaN)."""
    with open(path) as f:
        lines = f.read().splitlines()
    i = lines.index("1 enum types") + 1
    reasons = [""] + lines[i].split("|")[2:]
    n_planners = int(lines[i + 1].split()[0])
    i += 2
    field = dict(zip((name for name, _ in _PROPS), QueryRecord._fields[1:]))
    cast = {"layout": int, "obstacles": int, "solved": lambda v: v == "1",
            "reason": lambda v: reasons[int(v)]}
    out = []
    for _ in range(n_planners):
        name = lines[i]
        i += 2 + int(lines[i + 1].split()[0])
        n_props = int(lines[i].split()[0])
        names = [" ".join(line.split()[:-1]) for line in lines[i + 1:i + 1 + n_props]]
        i += 1 + n_props
        n = int(lines[i].split()[0])
        for line in lines[i + 1:i + 1 + n]:
            values = dict(zip(names, line.split("; ")[:-1]))
            kw = {field[k]: cast.get(field[k], float)(v) for k, v in values.items() if k in field}
            out.append(QueryRecord(name, **kw))
        i += n + 2  # the runs, then "."
    return out


def path_measures(kin, joint_path) -> tuple[float, float]:
    """``(joint-space length, rad; smallest clearance over its states, m)`` of a joint path
    (N, 6), the clearance by ``kin`` (an :class:`~mjxreward.planners.kinematics.ArmKinematics`
    at margin 0); ``(nan, nan)`` for ``None``.

    >>> from mjxreward.envs import load_scene
    >>> from mjxreward.planners.kinematics import ArmKinematics
    >>> s = load_scene("A")
    >>> q = s.home_qpos[:6].astype(float)
    >>> length, clear = path_measures(ArmKinematics(s, s.default_layout), np.stack([q, q + [0.3, 0.4, 0, 0, 0, 0]]))
    >>> round(length, 6), clear > 0
    (0.5, True)
    """
    if joint_path is None:
        return math.nan, math.nan
    q = np.asarray(joint_path, np.float64)
    length = float(np.linalg.norm(np.diff(q, axis=0), axis=-1).sum())
    return length, float(min(kin.clearance(x) for x in q))


def dash(value, spec: str) -> str:
    """``value`` formatted by ``spec``, or a dash for a figure that does not exist (None).

    >>> dash(0.12345, ".3f"), dash(None, ".3f")
    ('0.123', '–')
    """
    return "–" if value is None else format(value, spec)


def summarize(records: Sequence[QueryRecord]) -> dict:
    """Per planner: queries, success fraction, the median end-effector path over its solved
    queries, the median and 95th percentile of the per-query wall time, and the medians
    over its solved queries of the rest-to-rest execution time and the squared jerk (None
    where no solved query has them: logs written before they were measured).

    >>> rs = [QueryRecord("a", 0, 1, True, 0.1, 1.0, duration=1.5, jerk=720.0),
    ...       QueryRecord("a", 1, 1, False, 0.3)]
    >>> summarize(rs)["a"]  # doctest: +NORMALIZE_WHITESPACE
    {'queries': 2, 'success': 0.5, 'ee_path_median': 1.0, 'time_median': 0.2, 'time_p95': 0.29,
     'duration_median': 1.5, 'jerk_median': 720.0}
    """
    out = {}
    for p in dict.fromkeys(r.planner for r in records):
        rs = [r for r in records if r.planner == p]
        t = np.array([r.time for r in rs], float)
        solved = [r.ee_path_length for r in rs if r.solved]
        out[p] = {"queries": len(rs), "success": float(np.mean([r.solved for r in rs])),
                  "ee_path_median": float(np.median(solved)) if solved else None,
                  "time_median": float(np.median(t)), "time_p95": round(float(np.percentile(t, 95)), 12)}
        for key, name in (("duration_median", "duration"), ("jerk_median", "jerk")):
            v = [getattr(r, name) for r in rs if r.solved and not math.isnan(getattr(r, name))]
            out[p][key] = float(np.median(v)) if v else None
    return out


def paired(records: Sequence[QueryRecord], a: str, b: str) -> dict:
    """On the layouts both planners were given: how many each alone solved, both solved,
    and neither; the exact two-sided McNemar p-value of the discordant pairs.

    >>> rs = [QueryRecord("a", i, 1, s, 0.1) for i, s in enumerate([1, 1, 0, 1])]
    >>> rs += [QueryRecord("b", i, 1, s, 0.1) for i, s in enumerate([1, 0, 0, 0])]
    >>> paired(rs, "a", "b")
    {'layouts': 4, 'both': 1, 'only_a': 2, 'only_b': 0, 'neither': 1, 'mcnemar_p': 0.5}
    """
    from scipy.stats import binomtest

    sa = {r.layout: bool(r.solved) for r in records if r.planner == a}
    sb = {r.layout: bool(r.solved) for r in records if r.planner == b}
    common = sorted(set(sa) & set(sb))
    both = sum(sa[k] and sb[k] for k in common)
    only_a = sum(sa[k] and not sb[k] for k in common)
    only_b = sum(sb[k] and not sa[k] for k in common)
    p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    return {"layouts": len(common), "both": both, "only_a": only_a, "only_b": only_b,
            "neither": len(common) - both - only_a - only_b, "mcnemar_p": float(p)}


def paired_lengths(records: Sequence[QueryRecord], a: str, b: str,
                   measure: str = "joint_path_length") -> dict:
    """On the layouts both planners solved: each one's median path (``measure``: the
    joint-space length in rad, or ``ee_path_length`` in m), the median of the per-layout
    ratio a / b, how often a's path is shorter, longer or equal, and the two-sided Wilcoxon
    signed-rank p-value of the per-layout differences (ties dropped; None if all tie).

    >>> rs = [QueryRecord("a", i, 1, True, 0.1, joint_path_length=x) for i, x in enumerate([1, 2, 4, 3])]
    >>> rs += [QueryRecord("b", i, 1, s, 0.1, joint_path_length=x)
    ...        for i, (s, x) in enumerate([(1, 2), (1, 2), (1, 5), (0, math.nan)])]
    >>> r = paired_lengths(rs, "a", "b")
    >>> r["layouts"], r["a_median"], r["b_median"], r["ratio_median"], r["a_shorter"], r["a_longer"], r["equal"]
    (3, 2.0, 2.0, 0.8, 2, 0, 1)
    """
    from scipy.stats import wilcoxon

    la = {r.layout: getattr(r, measure) for r in records if r.planner == a and r.solved}
    lb = {r.layout: getattr(r, measure) for r in records if r.planner == b and r.solved}
    common = sorted(set(la) & set(lb))
    x, y = np.array([la[k] for k in common], float), np.array([lb[k] for k in common], float)
    d = x - y
    p = float(wilcoxon(x[d != 0], y[d != 0]).pvalue) if np.any(d != 0) else None
    return {"layouts": len(common), "measure": measure,
            "a_median": float(np.median(x)) if common else None,
            "b_median": float(np.median(y)) if common else None,
            "ratio_median": float(np.median(_ratios(x, y))) if common else None,
            "a_shorter": int(np.sum(d < 0)), "a_longer": int(np.sum(d > 0)),
            "equal": int(np.sum(d == 0)), "wilcoxon_p": p}


def _ratios(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x / y per layout, where a zero-length path (a query that starts in its goal) gives
    1 against another zero and infinity against a longer one, never a division by zero."""
    safe = np.where(y > 0, y, 1.0)
    return np.where(y > 0, x / safe, np.where(x > 0, np.inf, 1.0))


def success_by_time(records: Sequence[QueryRecord], times: Sequence[float],
                    level: float = 0.95) -> dict:
    """Per planner, the share of its queries solved within each wall time ``t`` of
    ``times`` (s), counted from each query's own charged time (not the planner's time
    limit), with its exact (Clopper-Pearson) interval at ``level``.

    Returns:
      ``{planner: [(t, solved_within_t, queries, share, (lo, hi)), ...]}``.

    >>> rs = [QueryRecord("a", i, 1, ok, t) for i, (ok, t) in enumerate(
    ...     [(True, 0.01), (True, 0.2), (False, 1.0), (True, 0.05)])]
    >>> [row[:4] for row in success_by_time(rs, [0.05, 1.0])["a"]]
    [(0.05, 2, 4, 0.5), (1.0, 3, 4, 0.75)]
    """
    from mjxreward.stats import clopper_pearson

    out = {}
    for p in dict.fromkeys(r.planner for r in records):
        rs = [r for r in records if r.planner == p]
        rows = []
        for t in times:
            k = sum(1 for r in rs if r.solved and r.time <= t)
            rows.append((float(t), k, len(rs), k / len(rs), clopper_pearson(k, len(rs), level)))
        out[p] = rows
    return out


__all__ = ["QueryRecord", "dash", "paired", "paired_lengths", "path_measures", "read_log", "success_by_time",
           "summarize", "write_log"]


def by_difficulty(records: Sequence[QueryRecord], straight: str = "joint-line") -> dict:
    """Each layout labelled by how hard it is, and every planner's success per label.

    A layout is ``straight`` when the planner ``straight`` (the straight joint-space line
    to a goal, :func:`mjxreward.planners.baselines.joint_line`) solved it: it needs no
    search; ``search`` otherwise. Layouts that no planner of ``records`` solved are listed:
    a long-budget planner tells "unsolvable" from "not solved" on them. Records may come
    from several logs of the same layout set (a planner named twice counts once per record).

    Returns:
      ``{"layouts", "straight", "search", "unsolved_by_all": [layout, ...],
      "planners": {planner: {"straight": (solved, n), "search": (solved, n)}}}``.

    >>> rs = [QueryRecord("joint-line", i, 1, ok, 0.1) for i, ok in enumerate([True, False, False])]
    >>> rs += [QueryRecord("rrt", i, 1, ok, 0.1) for i, ok in enumerate([True, True, False])]
    >>> d = by_difficulty(rs)
    >>> d["straight"], d["search"], d["unsolved_by_all"], d["planners"]["rrt"]
    (1, 2, [2], {'straight': (1, 1), 'search': (1, 2)})
    """
    layouts = sorted({r.layout for r in records})
    easy = {r.layout for r in records if r.planner == straight and r.solved}
    if not any(r.planner == straight for r in records):
        raise ValueError(f"no records of {straight!r}: the straight-line baseline labels the layouts")
    solved_by_any = {r.layout for r in records if r.solved}
    out = {}
    for p in dict.fromkeys(r.planner for r in records):
        rs = [r for r in records if r.planner == p]
        out[p] = {kind: (sum(r.solved for r in rs if (r.layout in easy) == want),
                         sum(1 for r in rs if (r.layout in easy) == want))
                  for kind, want in (("straight", True), ("search", False))}
    return {"layouts": len(layouts), "straight": len(easy), "search": len(layouts) - len(easy),
            "unsolved_by_all": [i for i in layouts if i not in solved_by_any], "planners": out}


def best_clearance(records: Sequence[QueryRecord]) -> dict[int, float]:
    """Each layout's clearance of the best path: the largest, over every solved record of
    it, of the path's smallest clearance (m). Layouts no record solved are left out.

    >>> rs = [QueryRecord("a", 0, 1, True, 0.1, clearance=0.02),
    ...       QueryRecord("b", 0, 1, True, 0.1, clearance=0.05),
    ...       QueryRecord("a", 1, 1, False, 0.1)]
    >>> best_clearance(rs)
    {0: 0.05}
    """
    out: dict[int, float] = {}
    for r in records:
        if r.solved and not math.isnan(r.clearance):
            out[r.layout] = max(out.get(r.layout, -math.inf), r.clearance)
    return out


def by_feature(records: Sequence[QueryRecord], values: Mapping[int, float],
               edges: Sequence[float]) -> dict:
    """Every planner's success per bin of a per-layout number (the target's distance, the
    best path's clearance ...): bin ``i`` holds the layouts with ``edges[i] <= value <
    edges[i + 1]`` (the last bin also its upper edge). Layouts without a value, or outside
    the edges, are left out.

    Returns:
      ``{"bins": [(low, high, layouts), ...], "planners": {planner: [(solved, n), ...]}}``.

    >>> rs = [QueryRecord("rrt", i, 1, ok, 0.1) for i, ok in enumerate([True, False, True, True])]
    >>> d = by_feature(rs, {0: 0.1, 1: 0.2, 2: 0.5, 3: 0.9}, [0.0, 0.3, 0.9])
    >>> d["bins"], d["planners"]["rrt"]
    ([(0.0, 0.3, 2), (0.3, 0.9, 2)], [(1, 2), (2, 2)])
    """
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"edges must be at least two increasing numbers, got {list(edges)}")
    last = len(edges) - 2

    def bin_of(layout):
        v = values.get(layout)
        if v is None or math.isnan(v) or not edges[0] <= v <= edges[-1]:
            return None
        return min(bisect.bisect_right(edges, v) - 1, last)

    layouts = sorted({r.layout for r in records})
    counts = [sum(1 for i in layouts if bin_of(i) == b) for b in range(last + 1)]
    planners = {}
    for p in dict.fromkeys(r.planner for r in records):
        tally = [[0, 0] for _ in range(last + 1)]
        for r in records:
            b = bin_of(r.layout) if r.planner == p else None
            if b is not None:
                tally[b][0] += bool(r.solved)
                tally[b][1] += 1
        planners[p] = [tuple(t) for t in tally]
    return {"bins": [(float(edges[b]), float(edges[b + 1]), counts[b]) for b in range(last + 1)],
            "planners": planners}
