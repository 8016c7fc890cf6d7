"""The planner comparison's tables, rebuilt from per-query logs alone.

``mjxreward bench tables LOG [LOG ...]`` (or ``python -m mjxreward.bench tables ...``)
reads the logs that ``mjxreward bench planner --records`` wrote
(:mod:`mjxreward.bench.records`) and prints, as Markdown: every planner's success with its
exact (Clopper-Pearson) 95% interval, overall and per obstacle count; its per-query wall
time (median and 95th percentile, everything it was charged); its median hand path, and the
execution figures of its solved paths (rest-to-rest duration at the top joint speed, squared
jerk; :mod:`mjxreward.planners.smoothness`); then every pair of planners compared on the
same layouts (exact McNemar test of the layouts one solved and the other did not) and on
the layouts both solved (median ratio of joint-space path lengths, Wilcoxon signed-rank).
A planner name that occurs in several logs is suffixed with its log's file stem.
"""

from __future__ import annotations

import argparse
import pathlib
from typing import Sequence

import numpy as np

from mjxreward.bench.records import QueryRecord, dash, paired, paired_lengths, read_log, summarize


def tables(records: Sequence[QueryRecord], level: float = 0.95) -> str:
    """The Markdown tables of one set of records (one layout set).

    Args:
      records: per-query records, any planners.
      level: the intervals' coverage.

    Returns:
      Two tables (per planner; per pair of planners), separated by a blank line.

    >>> rs = [QueryRecord("a", i, 1, ok, 0.1, 0.5, 1.0) for i, ok in enumerate([1, 1, 0, 1])]
    >>> rs += [QueryRecord("b", i, 1, ok, 0.2, 0.4, 2.0) for i, ok in enumerate([1, 0, 0, 0])]
    >>> print(tables(rs).splitlines()[2])
    | a | 3/4 0.750 [0.194, 0.994] | 0.750 | 0.500 | 0.100 / 0.100 | – | – |
    >>> print(tables(rs).splitlines()[-1])
    | a vs b | 4 | 2 / 0 / 1 | 0.5 | 1 | 0.500 | 1 |
    """
    from mjxreward.stats import clopper_pearson

    names = list(dict.fromkeys(r.planner for r in records))
    counts = sorted({r.obstacles for r in records})
    head = ("| planner | success [95%] | " + " / ".join(str(k) for k in counts)
            + " obstacles | median hand path (m) | time per query, median / p95 (s) "
              "| execution, median (s) | squared jerk, median |")
    lines = [head, "|---" * 7 + "|"]
    for p, f in summarize(records).items():
        rs = [r for r in records if r.planner == p]
        k = sum(bool(r.solved) for r in rs)
        lo, hi = clopper_pearson(k, len(rs), level)
        by = " / ".join(f"{np.mean([r.solved for r in rs if r.obstacles == c]):.3f}"
                        if any(r.obstacles == c for r in rs) else "–" for c in counts)
        lines.append(f"| {p} | {k}/{len(rs)} {k / len(rs):.3f} [{lo:.3f}, {hi:.3f}] | {by} | "
                     f"{dash(f['ee_path_median'], '.3f')} | {f['time_median']:.3f} / {f['time_p95']:.3f} | "
                     f"{dash(f['duration_median'], '.2f')} | {dash(f['jerk_median'], '.3g')} |")
    lines += ["", "| pair (a vs b) | layouts | only a / only b / neither | exact McNemar p "
              "| both solved | joint path a / b, median ratio | Wilcoxon p |", "|---" * 7 + "|"]
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            c = paired(records, a, b)
            L = paired_lengths(records, a, b)
            ratio = dash(L["ratio_median"], ".3f")
            wp = dash(L["wilcoxon_p"], ".3g")
            lines.append(f"| {a} vs {b} | {c['layouts']} | {c['only_a']} / {c['only_b']} / {c['neither']} "
                         f"| {c['mcnemar_p']:.3g} | {L['layouts']} | {ratio} | {wp} |")
    return "\n".join(lines)


def records_of(logs: Sequence[str | pathlib.Path]) -> list[QueryRecord]:
    """Every record of ``logs``; a planner named in more than one log is suffixed with its
    log's file stem (``ompl-region (heldout_seed1)``), so each run keeps its own rows."""
    per = [(pathlib.Path(f), read_log(f)) for f in logs]
    seen: dict[str, int] = {}
    for _, recs in per:
        for p in {r.planner for r in recs}:
            seen[p] = seen.get(p, 0) + 1
    out = []
    for f, recs in per:
        out += [r._replace(planner=f"{r.planner} ({f.stem})") if seen[r.planner] > 1 else r for r in recs]
    return out


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="mjxreward bench tables",
                                description="The planner comparison's tables from per-query logs.")
    p.add_argument("logs", nargs="+", type=pathlib.Path, help="logs written by bench planner --records")
    a = p.parse_args(list(argv or []))
    missing = [str(f) for f in a.logs if not f.is_file()]
    if missing:
        p.error(f"no such log: {', '.join(missing)}")
    print(tables(records_of(a.logs)))


__all__ = ["main", "records_of", "tables"]
