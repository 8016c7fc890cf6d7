"""The training loop: :func:`train` over named collaborators, and what it returns.

``train`` builds (or restores) the state of every seed, then repeats: one compiled
iteration of every seed; a stop with :class:`NonFiniteError` when a loss or parameter
went non-finite; a deterministic evaluation every ``eval_interval`` iterations (and at
the end); a checkpoint every ``checkpoint_interval`` (and at the end, and on SIGINT or
SIGTERM, after which it returns). Its collaborators each do one job: the program
(:mod:`~mjxreward.runner.program`), the :class:`~mjxreward.runner.checkpoint.Checkpointer`,
the :class:`~mjxreward.runner.rundir.RunDir`, the
:class:`~mjxreward.runner.progress.Progress` output and the
:class:`~mjxreward.runner.signals.SignalGuard`.

Nothing is lost: ``resume=True`` continues bit-identically from the latest checkpoint, and
checkpoints of another configuration, or corrupted ones, are refused.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxreward.runner import checkpoint as ckpt_lib
from mjxreward.runner.config import TrainConfig
from mjxreward.runner.distributed import to_host
from mjxreward.runner.program import make_network, make_program, policy_fn
from mjxreward.runner.progress import Progress
from mjxreward.runner.rundir import RunDir, eval_rows
from mjxreward.runner.signals import SignalGuard


class NonFiniteError(FloatingPointError):
    """Training produced a non-finite loss or parameter (message names the iteration)."""


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
      config: the resolved config.
      run_dir: the run directory (``None`` without one).
      iterations: completed iterations; ``env_steps`` the env steps per seed.
      metrics: the last evaluation of each seed (list, one dict per seed).
      history: every evaluation row (as in ``metrics.jsonl``).
      params: host copy of the stacked (leading seed axis) network parameters
        (``PPONetworkParams``, or ``mjxreward.agents.replay.OffPolicyParams``).
      normalizer: host copy of the stacked normaliser state.
      interrupted: stopped by SIGINT/SIGTERM (a checkpoint was saved).
      compile_seconds, wall_seconds: timings of this call.
      cpu_seconds: CPU seconds this call used, every thread of the process (time it spent
        stopped or waiting does not count).

    >>> from mjxreward.envs import make_toy, register_scene
    >>> register_scene("toy", make_toy)
    >>> cfg = TrainConfig(scene="toy", reward="position", num_envs=16, unroll_length=4,
    ...                   num_minibatches=2, timesteps=128, eval_episodes=4)
    >>> result = train(cfg, verbose=False)
    >>> result.iterations, result.env_steps, len(result.metrics), result.interrupted
    (2, 128, 1, False)
    >>> sorted(result.metrics[0])[:3]  # the last evaluation's figures of seed 0
    ['collision_rate', 'cpu_time', 'distance']
    """

    config: TrainConfig
    run_dir: str | None
    iterations: int
    env_steps: int
    metrics: list[dict]
    history: list[dict]
    params: Any
    normalizer: Any
    interrupted: bool
    compile_seconds: float
    wall_seconds: float
    obs_size: int
    action_size: int
    cpu_seconds: float = 0.0

    def policy_for(self, seed_index: int = 0) -> Callable[[jax.Array], jax.Array]:
        """Jitted deterministic ``obs -> action`` of seed ``seed_index`` (normaliser applied)."""
        network = make_network(self.config, self.obs_size, self.action_size)
        pick = lambda x: jnp.asarray(x[seed_index])  # noqa: E731
        return policy_fn(self.config, network, jax.tree.map(pick, self.normalizer),
                         jax.tree.map(pick, self.params.policy))

    @property
    def policy(self) -> Callable[[jax.Array], jax.Array]:
        """The policy of the first seed (use :meth:`policy_for` for another)."""
        return self.policy_for(0)


def _non_finite_error(cfg: TrainConfig, m: dict, iteration: int, checkpointer) -> NonFiniteError | None:
    """The error to raise when any seed's loss or parameters went non-finite, else None."""
    bad = ~(m["finite/loss"] & m["finite/params"])
    if not bad.any():
        return None
    seeds_bad = [cfg.seed + int(i) % cfg.seeds for i in np.flatnonzero(bad)]
    what = "loss" if not m["finite/loss"].all() else "parameters"
    last = checkpointer.latest_step() if checkpointer else None
    where = (f"the last good checkpoint (iteration {last}) is kept in "
             f"{checkpointer.directory}" if last is not None else "no checkpoint was written")
    return NonFiniteError(
        f"training stopped: non-finite {what} at iteration {iteration} "
        f"(env step {iteration * cfg.steps_per_iteration}) for seed(s) {seeds_bad}; "
        f"{where}. Lower the learning rate or check the environment for NaNs."
    )


def train(
    config: TrainConfig | None = None,
    run_dir: str | os.PathLike | None = None,
    resume: bool = False,
    *,
    verbose: bool = True,
    devices: Sequence[Any] | None = None,
    handle_signals: bool = True,
    callback: Callable[[int, dict], None] | None = None,
) -> TrainResult:
    """Trains ``config.seeds`` seeds of ``config`` together, in one compiled program.

    Args:
      config: the run (default ``TrainConfig()``: scene A, SA reward, PPO).
      run_dir: where config, metrics, TensorBoard events, checkpoints and the learning
        curve go (``None``: nothing written, no checkpoints).
      resume: continue from the latest checkpoint in ``run_dir`` (starts afresh when it
        has none). Without it, a ``run_dir`` that already holds checkpoints is refused.
      verbose: progress output (rich bar on a terminal, lines otherwise).
      devices: devices to lay the mesh over (default: all, across processes).
      handle_signals: turn SIGINT/SIGTERM into "checkpoint, then return" while training.
      callback: called as ``callback(iteration, metrics)`` after every iteration (and
        its evaluation/checkpoint) with the host copy of the per-seed training metrics.

    Returns:
      A :class:`TrainResult`.

    Raises:
      ValueError: bad config, or a run dir / checkpoint that does not fit (mismatched or
        corrupted checkpoints raise :class:`mjxreward.runner.checkpoint.CheckpointError`).
      NonFiniteError: a loss or parameter became non-finite (the run stops; the last
        good checkpoint is kept).

    >>> from mjxreward.envs import make_toy, register_scene
    >>> register_scene("toy", make_toy)
    >>> cfg = TrainConfig(scene="toy", reward="position", num_envs=16, unroll_length=4,
    ...                   num_minibatches=2, timesteps=128, eval_episodes=4)
    >>> train(cfg, verbose=False).env_steps
    128
    """
    cfg = TrainConfig() if config is None else config
    cfg.validate()
    t_start, c_start = time.perf_counter(), time.process_time()
    out = Path(run_dir) if run_dir is not None else None
    program = make_program(cfg, None, devices)
    checkpointer = _open_checkpointer(cfg, program, out, resume)

    # -- state: restored or fresh
    wall_offset, cpu_offset, restored_at = 0.0, 0.0, None
    if checkpointer is not None and resume and checkpointer.latest_step() is not None:
        checkpointer.read_meta()  # refuse a mismatch before compiling anything
        program.compile()
        state, meta = checkpointer.restore(program.abstract_state)
        restored_at = int(meta["step"])
        wall_offset = float(meta.get("wall_time", 0.0))
        # A checkpoint from before cpu_time existed: the CPU spent up to it is unknown, so
        # the run records no CPU clock rather than one that leaves part of it out.
        cpu_offset = None if meta.get("cpu_time") is None else float(meta["cpu_time"])
    else:
        program.compile()
        state = program.init()
    iteration = int(to_host(state.iteration)[0])

    is_main = jax.process_index() == 0
    rundir = RunDir(out, enabled=is_main)
    rundir.write_config(cfg, program)
    history = rundir.open_metrics(iteration, cfg.steps_per_iteration, resumed=restored_at is not None)
    progress = Progress(cfg.iterations * cfg.steps_per_iteration,
                        iteration * cfg.steps_per_iteration, verbose and is_main)
    if restored_at is not None:
        progress.log(f"resumed {out} from the checkpoint of iteration {restored_at}")
    progress.log(
        f"{cfg.scene}/{cfg.reward}/{cfg.algorithm}: {cfg.seeds} seed(s) x {cfg.num_envs} envs, "
        f"{cfg.iterations} iterations of {cfg.steps_per_iteration} steps; compiled in "
        f"{program.compile_seconds:.1f}s on mesh {dict(program.mesh.shape)}"
    )

    def wall() -> float:
        return wall_offset + time.perf_counter() - t_start

    # process_time counts every thread of this process and stops while it is stopped
    # (SIGSTOP) or waiting, so it is the run's cost in CPU, where wall() is its duration.
    def cpu() -> float | None:
        return None if cpu_offset is None else cpu_offset + time.process_time() - c_start

    last_eval: list[dict] = []

    def evaluate(state, iteration):
        nonlocal last_eval
        last_eval = eval_rows(cfg, to_host(program.evaluate(state)), iteration, wall(), cpu())
        history.extend(last_eval)
        rundir.append(last_eval)
        sr = np.mean([r.get("success_rate", float("nan")) for r in last_eval])
        steps = iteration * cfg.steps_per_iteration
        progress.update(steps, float(sr), f"iter {iteration}/{cfg.iterations}  steps {steps:,}"
                        f"  success {sr:.3f}  return {np.mean([r['return'] for r in last_eval]):.2f}")

    def save(state, iteration):
        if checkpointer is not None:
            checkpointer.save(
                iteration, state, {"normalizer": state.normalizer, "policy": state.params.policy},
                {"wall_time": wall(), "env_steps": iteration * cfg.steps_per_iteration,
                 **({} if cpu_offset is None else {"cpu_time": cpu()})},
            )

    # A run stopped by a signal can be checkpointed between two evaluations; resumed there,
    # it must not add an evaluation the uninterrupted run never made.
    on_grid = iteration % cfg.eval_interval == 0 or iteration == cfg.iterations
    if iteration == 0 or (on_grid and not any(r.get("iteration") == iteration for r in history)):
        evaluate(state, iteration)

    interrupted = False
    try:
        with SignalGuard(handle_signals) as guard:
            while iteration < cfg.iterations:
                state, m = program.step(state)
                iteration += 1
                m = to_host(m)
                error = _non_finite_error(cfg, m, iteration, checkpointer)
                if error is not None:
                    raise error
                progress.update(iteration * cfg.steps_per_iteration)
                if iteration % cfg.eval_interval == 0 or iteration == cfg.iterations:
                    evaluate(state, iteration)
                if guard.received is not None:
                    save(state, iteration)
                    interrupted = True
                    progress.log(f"received {guard.name}: saved the checkpoint of iteration "
                                 f"{iteration} and stopped; resume with resume=True")
                    break
                if iteration % cfg.checkpoint_interval == 0 or iteration == cfg.iterations:
                    save(state, iteration)
                if callback is not None:
                    callback(iteration, m)
    finally:
        progress.close()
        rundir.close()
        if checkpointer is not None:
            checkpointer.close()

    if not last_eval:
        last_eval = [r for r in history if r.get("iteration") == iteration][-cfg.runs:]
    rundir.write_curve(history, f"{cfg.scene}/{cfg.reward}/{cfg.algorithm}", progress.log)
    host = to_host({"params": state.params, "normalizer": state.normalizer})
    return TrainResult(
        config=cfg,
        run_dir=str(out) if out is not None else None,
        iterations=iteration,
        env_steps=iteration * cfg.steps_per_iteration,
        metrics=last_eval,
        history=history,
        params=host["params"],
        normalizer=host["normalizer"],
        interrupted=interrupted,
        compile_seconds=program.compile_seconds,
        wall_seconds=time.perf_counter() - t_start,
        obs_size=program.obs_size,
        action_size=program.action_size,
        cpu_seconds=time.process_time() - c_start,
    )


def _open_checkpointer(cfg: TrainConfig, program, out: Path | None, resume: bool):
    """The run's checkpointer (``None`` without a run dir); refuses a run dir that already
    holds checkpoints unless resuming."""
    if out is None:
        return None
    fingerprint = cfg.checkpoint_fingerprint(program.obs_size, program.action_size,
                                             program.episode_length)
    out.mkdir(parents=True, exist_ok=True)
    checkpointer = ckpt_lib.Checkpointer(out / "checkpoints", fingerprint, cfg.checkpoint_keep,
                                         read_saved=cfg.current_layout)
    if not resume and checkpointer.latest_step() is not None:
        raise ValueError(
            f"run_dir {str(out)!r} already holds checkpoints (latest iteration "
            f"{checkpointer.latest_step()}); pass resume=True to continue it or choose "
            "another run_dir"
        )
    return checkpointer
