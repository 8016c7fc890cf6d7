"""Training benchmark: ``python -m mjxreward.bench train [options]``.

Prints, at one env batch size:

* raw env steps/s -- ``acting.generate_unroll`` of the Brax-wrapped env with a constant
  action (no network), the same unroll the trainer does;
* training steps/s -- whole PPO iterations (unroll + normaliser + epochs of SGD), 1 seed,
  and the training overhead ``1 - train/raw`` (target < 25 %);
* time to first iteration (compile of the train and eval programs);
* N vmapped seeds: compile time (one compile for all seeds) and aggregate steps/s.

Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
from brax.envs.wrappers import training as brax_wrappers
from brax.training import acting

from mjxreward import training


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m mjxreward.bench train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="A", help="A, B or toy (the pure-JAX smoke task)")
    p.add_argument("--reward", default="sa")
    p.add_argument("--algorithm", default="ppo")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--unroll-length", type=int, default=10)
    p.add_argument("--iterations", type=int, default=5, help="timed iterations")
    p.add_argument("--seeds", type=int, nargs="*", default=[1, 4],
                   help="seed counts to time (the first should be 1)")
    return p.parse_args(argv)


def _config(a, seeds):
    return training.TrainConfig(scene=a.scene, reward=a.reward, algorithm=a.algorithm,
                                seeds=seeds, num_envs=a.num_envs, unroll_length=a.unroll_length,
                                timesteps=a.num_envs * a.unroll_length * (a.iterations + 1))


def _time_raw_env(cfg, iterations):
    env = training.make_env(cfg)
    n = training.resolve_episode_length(cfg, env)
    wrapped = brax_wrappers.wrap(env, episode_length=n, action_repeat=1)
    act = jnp.zeros((cfg.num_envs, env.action_size))

    def policy(obs, key):
        return act, {}

    @jax.jit
    def unroll(state, key):
        return acting.generate_unroll(wrapped, state, policy, key, cfg.unroll_length)[0]

    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), cfg.num_envs))
    t0 = time.perf_counter()
    state = jax.block_until_ready(unroll(state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(iterations):
        state = unroll(state, jax.random.PRNGKey(i))
    jax.block_until_ready(state)
    dt = time.perf_counter() - t0
    return cfg.num_envs * cfg.unroll_length * iterations / dt, compile_s


def _time_training(cfg, iterations):
    program = training.make_program(cfg, cache=False)
    t0 = time.perf_counter()
    program.compile()
    state = program.init()
    state, m = program.step(state)
    jax.block_until_ready(m)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(iterations):
        state, m = program.step(state)
        jax.block_until_ready(m)  # the trainer syncs each iteration (non-finite check)
    dt = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(program.evaluate(state))
    eval_s = time.perf_counter() - t0
    sps = cfg.seeds * cfg.steps_per_iteration * iterations / dt
    return sps, first, program.compile_seconds, eval_s


def main(argv=None) -> None:
    a = _parse(argv or [])
    if a.scene == "toy":
        from mjxreward.train_toy import make_toy

        training.register_scene("toy", make_toy)
    print(f"devices: {jax.devices()}  scene {a.scene}/{a.reward}  {a.num_envs} envs x "
          f"unroll {a.unroll_length}  ({a.iterations} timed iterations)")
    raw, raw_compile = _time_raw_env(_config(a, 1), a.iterations)
    print(f"raw env unroll:   {raw:12,.0f} env steps/s   (compile {raw_compile:.1f}s)")
    base = None
    for s in a.seeds:
        cfg = _config(a, s)
        sps, first, comp, eval_s = _time_training(cfg, a.iterations)
        line = (f"train {s:3d} seed(s): {sps:12,.0f} env steps/s (all seeds)  "
                f"time to first iteration {first:.1f}s (compile {comp:.1f}s, one program)  "
                f"eval {eval_s:.2f}s")
        if s == 1:
            base = sps
            line += f"  overhead vs raw env {100 * (1 - sps / raw):.1f}%"
        elif base:
            line += f"  {sps / base:.2f}x the 1-seed throughput"
        print(line, flush=True)
