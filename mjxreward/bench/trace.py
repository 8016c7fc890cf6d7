"""Tracing benchmark: ``python -m mjxreward.bench trace [options]``.

Before XLA compiles anything, JAX traces each program (Python runs once with abstract
values, and ``vmap`` re-batches the traced MJX step at every batch level) and lowers it to
StableHLO. On CPU, for small runs, this costs as much as the XLA compile itself and the
persistent compilation cache does not store it. Prints, for one configuration's
``train_seeds`` and ``eval_seeds`` (every seed's iteration and evaluation), and for
``vmap(env.step)``:

* the CPU seconds of tracing and lowering (no XLA compile);
* the batching passes: how many times ``vmap`` batched a loop body (``scan``/``while``).
  Loops whose carry starts seed-independent are batched more than once (JAX's fixpoint
  over the carry's batch axes), which is what ``runner.rollout.tied_to_key`` avoids;
* ``vmap(env.step)`` traced again, at the same batch and at twice it. JAX batches a jaxpr
  anew for every batch size it has not seen in the process (its batching cache is keyed
  by the axis size); MJX's physics is exempt since it runs as one module exported for a
  symbolic batch size (:mod:`mjxreward.envs.physics`), so only the rest of the step (the
  reward, the observation) pays again. The first line pays for that module's export
  unless the store (:mod:`mjxreward._exported`) already holds it.

    python -m mjxreward.bench trace --scene A --algorithm ppo

Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time

import jax
import jax.numpy as jnp

from mjxreward.runner.config import TrainConfig
from mjxreward.runner.program import make_program


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m mjxreward.bench trace", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="A")
    p.add_argument("--reward", default="sa")
    p.add_argument("--algorithm", default="ppo")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--json", action="store_true", help="one JSON line per program")
    return p.parse_args(argv)


@contextlib.contextmanager
def counting_batching_passes():
    """Counts ``batching.batch_jaxpr`` calls (one per loop body batched) in a list."""
    from jax._src.interpreters import batching

    calls, real = [], batching.batch_jaxpr

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    batching.batch_jaxpr = counted
    try:
        yield calls
    finally:
        batching.batch_jaxpr = real


def trace_cost(fn, *abstract_args) -> tuple[float, int]:
    """CPU seconds to trace and lower ``jax.jit(fn)`` at ``abstract_args``, and the number
    of loop bodies ``vmap`` batched on the way.

    >>> seconds, passes = trace_cost(jax.vmap(lambda x: x * 2.0), jax.ShapeDtypeStruct((4,), jnp.float32))
    >>> passes
    0
    """
    with counting_batching_passes() as calls:
        t0 = time.process_time()
        jax.jit(fn).lower(*abstract_args)
        return time.process_time() - t0, len(calls)


def main(argv: list[str] | None = None) -> None:
    a = _parse(argv)
    config = TrainConfig(scene=a.scene, reward=a.reward, algorithm=a.algorithm, seeds=a.seeds,
                         num_envs=a.num_envs)
    program = make_program(config)
    env = program.raw_env
    one = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    batch = lambda t, n: jax.tree.map(lambda x: jax.ShapeDtypeStruct((n, *x.shape), x.dtype), t)  # noqa: E731
    step_args = lambda n: (batch(one, n), jax.ShapeDtypeStruct((n, env.action_size), jnp.float32))  # noqa: E731
    jobs = {
        "vmap(env.step)": (jax.vmap(env.step), *step_args(a.num_envs)),
        "same batch": (jax.vmap(env.step), *step_args(a.num_envs)),
        "twice the batch": (jax.vmap(env.step), *step_args(2 * a.num_envs)),
        "train_seeds": (program.train_seeds, program.abstract_state),
        "eval_seeds": (program.eval_seeds, program.abstract_state),
    }
    for name, (fn, *args) in jobs.items():
        seconds, passes = trace_cost(fn, *args)
        row = {"program": name, "scene": a.scene, "algorithm": a.algorithm, "seeds": a.seeds,
               "num_envs": a.num_envs, "trace_lower_cpu_s": round(seconds, 2),
               "batching_passes": passes, "jax": jax.__version__}
        print(json.dumps(row) if a.json else
              f"{name:>16}: trace + lower {seconds:6.1f} s CPU, {passes:3d} batching passes")
