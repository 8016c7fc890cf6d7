"""Reward benchmark: ``python -m mjxreward.bench rewards [--batch 4096] [--repeats 7] ...``.

Prints microseconds per control step of every jitted ``REWARDS`` variant (K obstacles,
a batch of environments, on CPU), and of ``discipline_update`` alone at several sequence
lengths n with the ratio of the longest to the shortest (the spec asks for O(1) in n:
the target is a ratio within 10% of 1).

Each measurement is one ``jit`` of a ``lax.scan`` over ``--steps`` steps, so dispatch
overhead is paid once per call, not per step; the carry (the discipline sequences) goes
through the scan as it would in an episode. It is compiled and run once (warm-up), then
timed ``--repeats`` times with ``block_until_ready``; the median is reported, divided by
the number of steps.
"""

from __future__ import annotations

import argparse
import statistics
import time


def _parser():
    p = argparse.ArgumentParser(prog="python -m mjxreward.bench rewards", description=__doc__.split("\n\n")[0])
    p.add_argument("--batch", type=int, default=4096, help="environments per call")
    p.add_argument("--repeats", type=int, default=7, help="timed calls per measurement (median kept)")
    p.add_argument("--steps", type=int, default=20, help="control steps per timed scan")
    p.add_argument("--obstacles", type=int, default=2, help="K, obstacles per environment")
    p.add_argument("--lengths", type=int, nargs="+", default=[5, 9, 15, 50, 200], help="n for discipline_update")
    p.add_argument("--device", default="cpu", help="JAX platform (default cpu)")
    return p


def _time(fn, args, repeats):
    import jax

    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))  # compile + first run
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(fn(*args))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def _inputs(batch, k, seed=0):
    import jax

    keys = jax.random.split(jax.random.PRNGKey(seed), 5)
    ee = jax.random.uniform(keys[0], (batch, 3), minval=-0.5, maxval=0.5)
    target = jax.random.uniform(keys[1], (batch, 3), minval=-0.5, maxval=0.5)
    obstacles = jax.random.uniform(keys[2], (batch, k, 3), minval=-0.5, maxval=0.5)
    radius = 0.05
    motion = 0.01 * jax.random.normal(keys[3], (batch, 3))
    return ee, target, obstacles, radius, motion


def _variant_scan(name, steps):
    import jax
    import jax.numpy as jnp
    from jax import lax

    from mjxreward.rewards import RewardInput, get_reward, reward_carry_init

    fn = get_reward(name)

    def run(ee, target, obstacles, motion, radius, params):
        def dists(e):
            return jnp.linalg.norm(obstacles - e[:, None, :], axis=-1) - radius

        carry = reward_carry_init(jnp.linalg.norm(target - ee, axis=-1), jnp.min(dists(ee), axis=-1), params)

        def body(state, t):
            carry, e, acc = state
            # a wobbling trajectory so the discipline bits vary from step to step
            m = motion * jnp.cos(0.7 * t)
            e = e + m
            d = dists(e)
            d_et = jnp.linalg.norm(target - e, axis=-1)
            x = RewardInput(e, target, obstacles, d, m, d_et < params.goal_tolerance, jnp.min(d, axis=-1) < 0.0, carry)
            total, carry, _ = fn(x, params)
            return (carry, e, acc + total), None

        (carry, e, acc), _ = lax.scan(body, (carry, ee, jnp.zeros(ee.shape[:-1])), jnp.arange(steps, dtype=jnp.float32))
        return acc, carry

    return jax.jit(run)


def _discipline_scan(n, steps):
    import jax
    import jax.numpy as jnp
    from jax import lax

    from mjxreward.rewards import discipline_init, discipline_update

    def run(d0, phase):
        def body(seq, t):
            return discipline_update(seq, d0 + 0.1 * jnp.sin(phase + 0.9 * t)), None

        seq, _ = lax.scan(body, discipline_init(n, d0), jnp.arange(steps, dtype=jnp.float32))
        return seq

    return jax.jit(run)


def main(argv: list[str]) -> None:
    args = _parser().parse_args(argv)
    import jax

    jax.config.update("jax_platforms", args.device)
    import jax.numpy as jnp

    from mjxreward.rewards import REWARDS, RewardParams

    ee, target, obstacles, radius, motion = _inputs(args.batch, args.obstacles)
    params = RewardParams()
    dev = jax.devices()[0]
    print(f"device {dev.platform} ({dev.device_kind}), jax {jax.__version__}, batch {args.batch}, "
          f"K = {args.obstacles}, {args.steps} steps per scan, median of {args.repeats}")
    print(f"{'variant':<14}{'us/step':>12}{'ns/env-step':>14}{'compile s':>12}")
    for name in REWARDS:
        fn = _variant_scan(name, args.steps)
        compile_s, t = _time(fn, (ee, target, obstacles, motion, jnp.float32(radius), params), args.repeats)
        per_step = t / args.steps
        print(f"{name:<14}{per_step * 1e6:>12.1f}{per_step / args.batch * 1e9:>14.2f}{compile_s:>12.2f}")

    print(f"{'discipline n':<14}{'us/step':>12}{'ns/env-step':>14}{'compile s':>12}")
    d0 = jnp.linalg.norm(target - ee, axis=-1)
    phase = jax.random.uniform(jax.random.PRNGKey(1), (args.batch,), maxval=6.28)
    per = {}
    for n in args.lengths:
        fn = _discipline_scan(n, args.steps)
        compile_s, t = _time(fn, (d0, phase), args.repeats)
        per[n] = t / args.steps
        print(f"{n:<14}{per[n] * 1e6:>12.1f}{per[n] / args.batch * 1e9:>14.2f}{compile_s:>12.2f}")
    lo, hi = min(args.lengths), max(args.lengths)
    ratio = per[hi] / per[lo]
    verdict = "within 10%: O(1) in n" if abs(ratio - 1) <= 0.10 else "NOT within 10% of 1"
    print(f"ratio n={hi} / n={lo}: {ratio:.3f} ({verdict})")
