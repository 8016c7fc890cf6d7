"""The failure evidence's command-line tools, one registry for ``mjxreward analyze NAME``.

Each tool is a module exposing ``main(argv) -> None`` (:data:`MODULES`); ``python -m
MODULE ...`` calls the same function. What each prints:

- ``anatomy FOLDER...``: every cell's seeds classified (converged, parked near the target,
  collided, stalled far away) with the convergence profile by 1, 2 and 3 M steps;
- ``ddpg_diagnosis RUN...``: the DDPG measurements of each run's ``ddpg_diagnosis.json``
  (written by ``mjxreward eval RUN --diagnose``): critic bias, saturation, replay;
- ``exploration [SCENE...]``: how often an untrained policy's episodes reach the goal,
  collide or neither (the only signal the sparse reward gives), scenes A and B by default;
- ``landscape [SCENE...]``: what the dense terms pay at probe points of a scene (the start,
  the target, lines towards the target and away from the nearest obstacle), scenes A and
  B by default;
- ``sizing SPEC PUBLISHED_DIR``: the sizing rule's seeds and budgets for each convergence
  claim of a published table (docs/statistics.md, "Sizing a baseline").
"""

from __future__ import annotations

import importlib
import sys

#: The tools' modules, by the name ``mjxreward analyze`` takes: the failure evidence here,
#: the sizing rule with the experiments that it sizes.
MODULES = {"anatomy": "mjxreward.evidence.anatomy",
           "ddpg_diagnosis": "mjxreward.evidence.ddpg_diagnosis",
           "exploration": "mjxreward.evidence.exploration",
           "landscape": "mjxreward.evidence.landscape",
           "sizing": "mjxreward.experiments.sizing"}
#: The tools' names.
ANALYSES = tuple(MODULES)


def main(argv: list[str] | None = None) -> None:
    """Runs the tool named by ``argv[0]`` on the rest of ``argv``.

    Raises:
      ValueError: an unknown tool name (the CLI prints it as one line, exit status 2).

    >>> main(["anatomy"])  # no folder named: nothing to print
    >>> main(["nope"])
    Traceback (most recent call last):
    ValueError: unknown analysis 'nope'; choose one of ['anatomy', 'ddpg_diagnosis', 'exploration', 'landscape', 'sizing']
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    name, rest = argv[0], argv[1:]
    if name not in ANALYSES:
        raise ValueError(f"unknown analysis {name!r}; choose one of {list(ANALYSES)}")
    importlib.import_module(MODULES[name]).main(rest)
