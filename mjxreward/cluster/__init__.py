"""The optional ``cluster`` extra (Ray, submitit): experiment cells trained on other nodes.

``executors`` holds :class:`RayExecutor` (one Ray task per cell), :class:`SlurmExecutor`
(one SLURM job per cell, through submitit) and :func:`executor_for` /
:func:`executor_from_options` (an executor by name, this machine's ``local`` included).
This package stands above :mod:`mjxreward.experiments`, which knows only this machine's
workers; Ray and submitit are imported only when an executor starts. docs/cluster.md
gives the commands and the guarantees.
"""

from mjxreward.cluster.executors import (ClusterExecutor, RayExecutor, SlurmExecutor, executor_for,
                                         executor_from_options)

__all__ = ["ClusterExecutor", "RayExecutor", "SlurmExecutor", "executor_for", "executor_from_options"]
