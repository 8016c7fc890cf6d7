"""The runner: everything between an agent's program and a finished run directory.

Modules: ``config`` (:class:`TrainConfig`), ``registry`` (the agents: each algorithm's
program and settings class), ``program`` (the compiled, vmapped, sharded program
base, the mesh),
``rollout`` (deterministic evaluation episodes), ``loop`` (:func:`train`: resume,
signals, the non-finite stop), ``rundir`` (``config.json``, ``metrics.jsonl``,
TensorBoard, the learning curve), ``progress`` (terminal output), ``signals`` (SIGINT /
SIGTERM guard), ``checkpoint`` (orbax checkpoints, refused when corrupted or
mismatched), ``traced`` (traced programs kept on disk for the next process), ``inference`` (:class:`Policy`: a policy whose weights are program
arguments), ``policy`` (:func:`load_policy`, :func:`evaluate`), ``distributed``
(multi-process runs).
"""

from mjxreward.runner.checkpoint import (CheckpointCorruptedError, CheckpointError,
                                         CheckpointMismatchError, Checkpointer)
from mjxreward.runner.config import AgentSettings, TrainConfig
from mjxreward.runner.distributed import initialize_distributed, to_host
from mjxreward.runner.loop import NonFiniteError, TrainResult, train
from mjxreward.runner.inference import Policy
from mjxreward.runner.policy import evaluate, load_policy
from mjxreward.runner.program import (CompiledProgram, make_mesh, make_network, make_program,
                                      mesh_shape, seed_keys, state_shardings)
from mjxreward.runner.registry import Agent, agents, get_agent, register_agent
from mjxreward.runner.rollout import eval_rollout, summarize_eval

__all__ = [
    "ALGORITHMS", "OFF_POLICY", "Agent", "AgentSettings", "agents", "CheckpointCorruptedError",
    "CheckpointError", "CheckpointMismatchError", "Checkpointer", "CompiledProgram",
    "NonFiniteError", "Policy", "TrainConfig", "TrainResult", "eval_rollout", "evaluate", "get_agent",
    "initialize_distributed", "load_policy", "make_mesh", "make_network", "make_program",
    "mesh_shape", "register_agent", "seed_keys", "state_shardings", "summarize_eval",
    "to_host", "train",
]


def __getattr__(name: str):
    # ALGORITHMS and OFF_POLICY come from the registry when first used.
    from mjxreward.runner import config

    return getattr(config, name)
