"""Training benchmark: ``python -m mjxreward.bench train [options]``.

Prints, at one env batch size:

* raw env steps/s -- ``acting.generate_unroll`` of the Brax-wrapped env with a constant
  action (no network), the same unroll the trainer does;
* training steps/s -- whole PPO iterations (unroll + normaliser + epochs of SGD), 1 seed,
  and the training overhead ``1 - train/raw`` (target < 25 %);
* time to first iteration (compile of the train and eval programs);
* N vmapped seeds: compile time (one compile for all seeds) and aggregate steps/s.

``--algorithms ppo ddpg sac`` times each algorithm in turn, at the same env batch and
unroll length, so the off-policy rows (one actor step + ``grad_updates_per_step`` gradient
steps per training step, their presets unless ``--grad-updates-per-step`` /
``--batch-size`` / ``--max-replay-size`` say otherwise) print beside PPO, e.g.::

    python -m mjxreward.bench train --scene A --algorithms ppo ddpg sac --seeds 1

Time to 90 % success is not measured here (a long run); for DDPG on scene A::

    mjxreward train --scene A --reward sa --algorithm ddpg --num-envs 128 \
        --timesteps 5000000 --eval-interval 10 --out runs/ddpg-A
    # then: first env_steps with success_rate >= 0.9 in runs/ddpg-A/metrics.jsonl

Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
from brax.envs.wrappers import training as brax_wrappers
from brax.training import acting

from mjxreward.envs.registry import make_env, register_scene
from mjxreward.runner.config import OFF_POLICY, TrainConfig
from mjxreward.runner.program import make_program, resolve_episode_length


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m mjxreward.bench train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="A", help="A, B or toy (the pure-JAX smoke task)")
    p.add_argument("--reward", default="sa")
    p.add_argument("--algorithm", default="ppo")
    p.add_argument("--algorithms", nargs="+", default=None,
                   help="several algorithms to time one after the other (e.g. ppo ddpg sac); "
                        "default: --algorithm")
    p.add_argument("--grad-updates-per-step", type=int, default=None,
                   help="off-policy: gradient steps per actor step (default: preset)")
    p.add_argument("--batch-size", type=int, default=None, help="off-policy (default: preset)")
    p.add_argument("--max-replay-size", type=int, default=None,
                   help="off-policy (default: preset)")
    p.add_argument("--num-epochs", type=int, default=None, help="on-policy (default: preset)")
    p.add_argument("--num-minibatches", type=int, default=None,
                   help="on-policy (default: preset)")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--unroll-length", type=int, default=10)
    p.add_argument("--iterations", type=int, default=5, help="timed iterations")
    p.add_argument("--seeds", type=int, nargs="*", default=[1, 4],
                   help="seed counts to time (the first should be 1)")
    return p.parse_args(argv)


def _config(a, seeds, algorithm=None):
    algorithm = algorithm or a.algorithm
    extra = {}
    if algorithm in OFF_POLICY:
        extra = {k: v for k, v in (("grad_updates_per_step", a.grad_updates_per_step),
                                   ("batch_size", a.batch_size),
                                   ("max_replay_size", a.max_replay_size)) if v is not None}
        # learn from the first step, so every timed iteration does its gradient steps
        extra["min_replay_size"] = 0
    else:
        extra = {k: v for k, v in (("num_epochs", a.num_epochs),
                                   ("num_minibatches", a.num_minibatches)) if v is not None}
    return TrainConfig(scene=a.scene, reward=a.reward, algorithm=algorithm,
                                seeds=seeds, num_envs=a.num_envs, unroll_length=a.unroll_length,
                                timesteps=a.num_envs * a.unroll_length * (a.iterations + 1),
                                **extra)


def _time_raw_env(cfg, iterations):
    env = make_env(cfg)
    n = resolve_episode_length(cfg, env)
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
    program = make_program(cfg, cache=False)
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
        from mjxreward.envs.toy import make_toy

        register_scene("toy", make_toy)
    print(f"devices: {jax.devices()}  scene {a.scene}/{a.reward}  {a.num_envs} envs x "
          f"unroll {a.unroll_length}  ({a.iterations} timed iterations)")
    raw, raw_compile = _time_raw_env(_config(a, 1), a.iterations)
    print(f"raw env unroll:   {raw:12,.0f} env steps/s   (compile {raw_compile:.1f}s)")
    algorithms = a.algorithms or [a.algorithm]
    first_1seed = None
    for algo in algorithms:
        base = None
        for s in a.seeds:
            cfg = _config(a, s, algo)
            sps, first, comp, eval_s = _time_training(cfg, a.iterations)
            tag = f"{algo:>4} " if len(algorithms) > 1 else ""
            line = (f"{tag}train {s:3d} seed(s): {sps:12,.0f} env steps/s (all seeds)  "
                    f"time to first iteration {first:.1f}s (compile {comp:.1f}s, one program)  "
                    f"eval {eval_s:.2f}s")
            if s == 1:
                base = sps
                line += f"  overhead vs raw env {100 * (1 - sps / raw):.1f}%"
                if first_1seed is None:
                    first_1seed = (algo, sps)
                elif first_1seed[1]:
                    line += f"  {sps / first_1seed[1]:.2f}x {first_1seed[0]}"
            elif base:
                line += f"  {sps / base:.2f}x the 1-seed throughput"
            if algo in OFF_POLICY:
                line += (f"  [{cfg.grad_updates_per_step} grad steps x batch {cfg.batch_size}"
                         f" per actor step, buffer {cfg.max_replay_size:,}]")
            else:
                line += f"  [{cfg.num_epochs} epochs x {cfg.num_minibatches} minibatches]"
            print(line, flush=True)
