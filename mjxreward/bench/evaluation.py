"""Evaluation benchmark: ``python -m mjxreward.bench evaluation [options]``.

On a fixed layout with no start noise a deterministic policy plays the same episode
``eval_episodes`` times, so a program evaluates one episode per seed instead
(:func:`mjxreward.runner.rollout.episodes_to_play`). This prints what that saves: for one
configuration's ``eval_seeds`` (every seed's deterministic evaluation), the compile
seconds and the median seconds per evaluation at one episode and at ``eval_episodes``,
and the saving per cell of a spec's budget (``--evaluations`` evaluations, e.g. 21 for
Table 5's default scale: 1 M steps / 51,200 + the one at step 0).

    python -m mjxreward.bench evaluation --scene A --seeds 10 --num-envs 512 --eval-episodes 64

Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m mjxreward.bench evaluation", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="A")
    p.add_argument("--reward", default="sa")
    p.add_argument("--algorithm", default="ppo")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--eval-episodes", type=int, default=64)
    p.add_argument("--evaluations", type=int, default=21, help="evaluations per cell")
    p.add_argument("--repeats", type=int, default=3)
    return p.parse_args(argv)


def _time(program, state, repeats: int) -> tuple[float, float]:
    """(compile seconds, median seconds per call) of ``program.eval_seeds``."""
    t0 = time.perf_counter()
    fn = jax.jit(program.eval_seeds).lower(state).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(state))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def main(argv=None) -> None:
    from mjxreward.runner.config import TrainConfig
    from mjxreward.runner.program import make_program, seed_keys
    from mjxreward.runner.rundir import versions

    a = _parse(argv)
    cfg = TrainConfig(scene=a.scene, reward=a.reward, algorithm=a.algorithm, seeds=a.seeds,
                      num_envs=a.num_envs, eval_episodes=a.eval_episodes)
    one = make_program(cfg, cache=False)
    full = make_program(cfg, cache=False)
    full.eval_episodes = cfg.eval_episodes
    state = jax.block_until_ready(jax.jit(one._init_all)(seed_keys(cfg)))
    v = versions()
    print(f"scene {a.scene}, {a.reward}, {a.algorithm}: {a.seeds} seeds, episode length "
          f"{one.episode_length}; jax {v['jax']}, mujoco {v['mujoco']}, {jax.devices()[0].platform}")
    rows = {}
    for name, prog in ((f"{one.eval_episodes} episode(s)", one), (f"{cfg.eval_episodes} episodes", full)):
        rows[name] = _time(prog, state, a.repeats)
        c, t = rows[name]
        print(f"  {name:>12}: compile {c:6.1f} s, {t:7.2f} s per evaluation")
    (c1, t1), (cn, tn) = rows.values()
    saved = (cn - c1) + a.evaluations * (tn - t1)
    print(f"  saved per cell of {a.evaluations} evaluations: {saved:.0f} s "
          f"({a.evaluations} x {tn - t1:.2f} s + {cn - c1:.1f} s of compile)")
