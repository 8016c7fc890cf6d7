"""One experiment as one value: a spec trained at one of its scales into one folder, and
the record of one invocation (a part) that trains it.

The report, the populations and the provenance take an :class:`Experiment` instead of
the ``(spec, scale, out)`` triple in varying orders; ``scale`` is always the scale's name
and :attr:`Experiment.settings` its mapping.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, Mapping, NamedTuple, Sequence

from mjxreward.experiments.spec import ExperimentSpec, cell_dir, load_spec


@dataclasses.dataclass(frozen=True)
class Experiment:
    """``spec`` at scale ``scale``, its cells' folders under ``out / "cells"``.

    Attributes:
      spec: the experiment's spec.
      scale: the name of one of the spec's scales (``smoke``, ``default``, ``paper`` ...).
      out: the experiment's folder.

    >>> exp = Experiment.of("table5", "smoke", "runs/t5")
    >>> exp.settings["seeds"], exp.cell_dir(exp.spec.cells()[0]).parent
    (2, PosixPath('runs/t5/cells'))
    >>> Experiment.of("table5", "huge", "runs/t5")
    Traceback (most recent call last):
    ValueError: unknown scale 'huge' for table5; choose one of ['default', 'paper', 'smoke']
    """

    spec: ExperimentSpec
    scale: str
    out: pathlib.Path

    @classmethod
    def of(cls, spec: ExperimentSpec | str, scale: str, out: str | pathlib.Path) -> "Experiment":
        """The experiment of ``spec`` (or a spec's name in ``train/experiments``) at
        ``scale`` into ``out``, refused at once for a scale the spec does not define."""
        spec = load_spec(spec) if isinstance(spec, str) else spec
        spec.scale(scale)
        return cls(spec, scale, pathlib.Path(out))

    @property
    def settings(self) -> dict[str, Any]:
        """The scale's settings (seeds, timesteps, ...)."""
        return self.spec.scale(self.scale)

    def cell_settings(self, cell: Mapping[str, Any]) -> dict[str, Any]:
        """The settings ``cell`` trains with at this scale (per-algorithm overrides applied)."""
        return self.spec.cell_settings(self.scale, cell)

    def cell_dir(self, cell: Mapping[str, Any]) -> pathlib.Path:
        """The run directory of ``cell``."""
        return cell_dir(self.out, cell)


class Part(NamedTuple):
    """One invocation that trains an experiment, as ``provenance.json`` records it.

    Attributes:
      started: its start, s since the epoch (also its id).
      trained: the cells it was to train.
      workers: cells trained at a time.
      command: its command line (``None``: this process's own).
      git: the git revision it started with (``None``: read when it is recorded).
      executor: where its cells train (``Executor.describe()``; ``None``: this machine).
      spec_record: the spec's file and sha256 at its start (``None``: hashed when recorded).

    >>> Part(started=0.0, trained=[], workers=2).workers
    2
    """

    started: float
    trained: Sequence[Mapping[str, Any]]
    workers: int
    command: str | None = None
    git: Mapping[str, Any] | None = None
    executor: Mapping[str, Any] | None = None
    spec_record: Mapping[str, Any] | None = None
