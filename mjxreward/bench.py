"""Benchmarks: ``python -m mjxreward.bench {rewards,env,train,all} [options]``.

Prints figures (never asserts them): speed targets live here, not in timed unit tests.
Each suite is a module ``mjxreward._bench_<name>`` exposing ``main(argv) -> None``.
"""

from __future__ import annotations

import importlib
import sys

SUITES = ("rewards", "env", "train")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        print(f"suites: {', '.join(SUITES)}, all")
        return
    name, rest = argv[0], argv[1:]
    if name != "all" and name not in SUITES:
        raise SystemExit(f"unknown benchmark {name!r}; choose one of {sorted(SUITES + ('all',))}")
    for suite in SUITES if name == "all" else (name,):
        module = importlib.import_module(f"mjxreward._bench_{suite}")
        print(f"== {suite}")
        module.main(rest)


if __name__ == "__main__":
    main()
