"""Benchmarks: ``python -m mjxreward.bench {rewards,env,train,trace,evaluation,converge,planner,planner_time,tables,all} [options]``.

Prints figures (never asserts them): speed targets live here, not in timed unit tests.
Each suite is a module ``mjxreward.bench.<name>`` exposing ``main(argv) -> None``.
``all`` runs rewards, env, train and trace; ``evaluation`` (what the one-episode
evaluation of a fixed layout saves per cell, minutes at the default scale), ``converge`` (time to 90% success of whole training
runs, ~30 min), ``planner`` (a trained policy against OMPL on held-out layouts; the hybrid)
``planner_time`` (success against planning time; latency and throughput) and ``tables``
(the planner comparison's tables rebuilt from ``planner --records`` logs) only run when
named.
"""

from __future__ import annotations

import importlib
import sys

SUITES = ("rewards", "env", "train", "trace")
LONG = ("evaluation", "converge", "planner", "planner_time", "tables")


def main(argv: list[str] | None = None) -> None:
    """Runs the suite named by ``argv[0]`` (or every short one for ``all``) on the rest.

    Raises:
      ValueError: an unknown suite name (the CLI prints it as one line, exit status 2).

    >>> main(["speed"])
    Traceback (most recent call last):
    ValueError: unknown benchmark 'speed'; choose one of ['all', 'converge', 'env', 'evaluation', 'planner', 'planner_time', 'rewards', 'tables', 'trace', 'train']
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        print(f"suites: {', '.join(SUITES + LONG)}, all")
        return
    name, rest = argv[0], argv[1:]
    if name != "all" and name not in SUITES + LONG:
        raise ValueError(f"unknown benchmark {name!r}; choose one of {sorted(SUITES + LONG + ('all',))}")
    for suite in SUITES if name == "all" else (name,):
        module = importlib.import_module(f"mjxreward.bench.{suite}")
        print(f"== {suite}")
        module.main(rest)

