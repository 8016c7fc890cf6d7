"""One deterministic episode of a policy on each of many given layouts of an arm scene
(the held-out and fresh layout sets), and the figures drawn from them.

This layer knows the arm: it resets the env to a layout (``reset_to``), reads the arm's
joint angles and the ``success``, ``collision``, ``path_length`` and ``distance`` metrics.
The runner below it trains and evaluates any Brax env.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from mjxreward.runner.config import TrainConfig
from mjxreward.runner.inference import ProgramCache, as_policy, shapes_key
from mjxreward.runner.policy import evaluation_env, resolve_policy
from mjxreward.runner.program import env_key
from mjxreward.runner.rollout import EPISODE_BATCH, in_batches, masked_episodes, streamed_episodes


#: Layouts rolled out at once by :func:`evaluate_layouts`.
LAYOUT_BATCH = EPISODE_BATCH


def evaluate_layouts(
    run_dir_or_policy: str | os.PathLike | Callable,
    layouts,
    config: TrainConfig | None = None,
    *,
    seed_index: int = 0,
    seed: int = 12345,
    joint_paths: bool = False,
    batch: int | None = None,
) -> dict:
    """One deterministic episode of a policy on each of ``layouts``, in batches of at most
    :data:`LAYOUT_BATCH` (one compiled program; MJX on CPU deadlocked on larger batches).

    Args:
      run_dir_or_policy: a run directory or a callable ``obs -> action``.
      layouts: a ``Layout`` with target (N, 3) and obstacles (N, K, 3), m (e.g.
        :func:`mjxreward.envs.heldout.heldout_layouts`), or for a workspace-level run a
        ``WorkspaceLayout`` (:func:`mjxreward.envs.heldout.heldout_workspace_layouts`).
      config: the env (default: the run's); its scene must be an arm scene.
      seed_index: which seed's policy, for a run directory.
      seed: the PRNG seed of the episodes (start-pose noise, when the env has any).
      joint_paths: also return ``qpos``, (N, T + 1, 6) the arm's joint angles from the
        reset through every control step, rad (held once the episode has ended).
      batch: layouts per compiled rollout (default and at most :data:`LAYOUT_BATCH`); 1
        times each query alone (the policy's latency). A batch stops stepping once all
        its episodes have ended (success or collision), so one query costs the control
        steps of its own episode. A given ``batch`` in ``(1, N)`` without ``joint_paths``
        streams the layouts through that many parallel episodes: a slot whose episode
        ends starts the next layout (one program for all ``N``; ``batch_seconds`` is then
        its one time). On this CPU that is the fastest way through many queries
        (docs/environments.md); the figures equal the batched ones but for float rounding
        of ``path_length`` and the distances.

    Returns:
      Per-layout NumPy arrays ``success``, ``collision`` (0/1), ``path_length`` (m, the
      end effector's, to the end of the episode), ``time_to_target`` (s; NaN when not
      reached), ``start_distance`` and ``final_distance`` (m, the hand's distance to the
      target at the reset and at the episode's end), ``seconds``: wall time of the
      batched rollouts after compiling, and ``batch_seconds``: each batch's.
    """
    policy, config = resolve_policy(run_dir_or_policy, config, seed_index, "evaluate_layouts")
    env, steps = evaluation_env(config)
    if not hasattr(env, "reset_to"):
        raise ValueError(f"scene {config.scene!r} takes no layouts (it is not an arm scene)")
    n = int(np.shape(layouts.target)[0])
    if batch is not None and not (isinstance(batch, int) and 1 <= batch <= LAYOUT_BATCH):
        raise ValueError(f"batch must be an integer in [1, {LAYOUT_BATCH}], got {batch!r}")
    size = min(n, LAYOUT_BATCH if batch is None else batch)
    pad = -n % size  # the last batch repeats layout N-1, trimmed below
    padded = jax.tree.map(lambda a: np.concatenate([np.asarray(a), np.repeat(np.asarray(a)[-1:], pad, 0)]),
                          layouts)

    policy = as_policy(policy)
    keys = jax.random.split(jax.random.PRNGKey(seed), n + pad)
    if batch is not None and 1 < size < n and not joint_paths:
        return _streamed(config, env, policy, layouts, keys[:n], n, size, steps)
    chunk = lambda tree, i: jax.tree.map(lambda a: jnp.asarray(a[i:i + size]), tree)  # noqa: E731
    run = _compiled(("batched", env_key(config), steps, joint_paths), _batched(env, steps, joint_paths),
                    policy, chunk(keys, 0), chunk(padded, 0))
    seconds: list[float] = []

    def one_batch(i):
        k, lay = jax.block_until_ready((chunk(keys, i * size), chunk(padded, i * size)))
        t0 = time.perf_counter()
        out = jax.device_get(jax.block_until_ready(run(policy, k, lay)))
        seconds.append(time.perf_counter() - t0)
        return out

    out = in_batches(n, size, one_batch)
    return {**out, "seconds": float(sum(seconds)), "batch_seconds": np.asarray(seconds)}


_PROGRAMS = ProgramCache()


def _compiled(key: tuple, fn, *args):
    """``jax.jit(fn)`` lowered and compiled for ``args`` (not timed), kept by ``key`` and
    the arguments' structure and shapes (the last few in a process): the policy is an
    argument, so another seed, checkpoint or run of the configuration reuses the program."""
    return _PROGRAMS.get((*key, shapes_key(args)), lambda: jax.jit(fn).lower(*args).compile())


def _batched(env, steps: int, joint_paths: bool):
    """``(policy, keys (B, 2), layouts (B, ...)) -> per-layout figures`` of one batch: each
    episode masked once done, the batch stepping until its last episode ends."""

    def one(policy, key, layout):
        zero = jnp.zeros(())
        start = env.reset_to(key, layout)

        def fold(acc, nxt, on, t):
            succ, coll, path, t_hit, dist, qs = acc
            m = nxt.metrics
            t_hit = jnp.where(on & (m["success"] > 0), (t + 1) * env.dt, t_hit)
            if joint_paths:  # the whole tail, so an episode's end holds to the last row
                tail = (jnp.arange(steps + 1) > t)[:, None] & on
                qs = jnp.where(tail, nxt.pipeline_state.qpos[:6], qs)
            return (jnp.where(on, m["success"], succ), jnp.where(on, m["collision"], coll),
                    jnp.where(on, m["path_length"], path), t_hit,
                    jnp.where(on, m["distance"], dist), qs)

        qs = (jnp.zeros((steps + 1, 6)).at[0].set(start.pipeline_state.qpos[:6])
              if joint_paths else zero)
        d0 = start.metrics["distance"]
        _, (succ, coll, path, t_hit, dist, qs) = masked_episodes(
            env.step, start, lambda obs, _: policy(obs), fold,
            (zero, zero, zero, jnp.full((), jnp.nan), d0, qs), jnp.arange(steps), hold=True,
            tie=key, until_done=True)
        out = {"success": succ, "collision": coll, "path_length": path, "time_to_target": t_hit,
               "final_distance": dist, "start_distance": d0}
        return {**out, "qpos": qs} if joint_paths else out

    return jax.vmap(one, in_axes=(None, 0, 0))


def _streamed(config, env, policy, layouts, keys, n: int, slots: int, steps: int) -> dict:
    """:func:`evaluate_layouts`'s figures with its layouts streamed through ``slots``
    parallel episodes (:func:`~mjxreward.runner.rollout.streamed_episodes`): a slot whose
    episode ends starts the next layout, so the batch never steps a finished episode."""
    lay = jax.tree.map(jnp.asarray, layouts)
    keys = jnp.asarray(keys)

    def run(policy, keys, lay):
        starts = jax.vmap(env.reset_to)(keys, lay)  # each layout's reset once, then gathered

        def start(idx):
            return jax.tree.map(lambda a: a[idx], starts)

        def record(out, idx, ended, ns, t):
            m = ns.metrics
            hit = jnp.where(m["success"] > 0, t * env.dt, jnp.nan)
            return {"success": out["success"].at[idx].set(m["success"]),
                    "collision": out["collision"].at[idx].set(m["collision"]),
                    "path_length": out["path_length"].at[idx].set(m["path_length"]),
                    "time_to_target": out["time_to_target"].at[idx].set(hit),
                    "final_distance": out["final_distance"].at[idx].set(m["distance"])}

        zeros = jnp.zeros(n + 1, jnp.float32)
        out = {"success": zeros, "collision": zeros, "path_length": zeros,
               "time_to_target": jnp.full(n + 1, jnp.nan, jnp.float32), "final_distance": zeros}
        out = streamed_episodes(jax.vmap(env.step), start, jax.vmap(policy), record, out, n, slots, steps)
        return {**{k: v[:n] for k, v in out.items()}, "start_distance": starts.metrics["distance"]}

    compiled = _compiled(("streamed", env_key(config), steps, slots), run, policy, keys, lay)
    keys, lay = jax.block_until_ready((keys, lay))
    t0 = time.perf_counter()
    out = jax.device_get(jax.block_until_ready(compiled(policy, keys, lay)))
    seconds = time.perf_counter() - t0
    return {**{k: np.asarray(v) for k, v in out.items()}, "seconds": seconds,
            "batch_seconds": np.asarray([seconds])}


def summarize_layouts(result: dict, layouts) -> dict:
    """Held-out figures from :func:`evaluate_layouts`'s per-layout arrays: overall and, when
    ``layouts`` has an ``active`` mask (workspace layouts), per obstacle count.

    Returns:
      ``{"layouts", "success_rate", "collision_rate", "path_length_median" (m, over
      reached layouts; None if none), "time_to_target_median" (s), "rollout_seconds"}``,
      plus ``"by_obstacles": {count: the same figures}`` for workspace layouts.

    >>> r = {"success": np.array([1., 0., 1.]), "collision": np.array([0., 1., 0.]),
    ...      "path_length": np.array([0.4, 0.9, 0.6]), "time_to_target": np.array([1., np.nan, 2.]),
    ...      "seconds": 0.3}
    >>> summarize_layouts(r, None)["path_length_median"]
    0.5
    """
    def figures(mask):
        ok = (result["success"] > 0) & mask
        return {
            "layouts": int(mask.sum()),
            "success_rate": float(np.mean(result["success"][mask])),
            "collision_rate": float(np.mean(result["collision"][mask])),
            "path_length_median": float(np.median(result["path_length"][ok])) if ok.any() else None,
            "time_to_target_median": float(np.nanmedian(result["time_to_target"][ok])) if ok.any() else None,
        }

    every = np.ones(len(result["success"]), bool)
    out = {**figures(every), "rollout_seconds": float(result["seconds"])}
    active = getattr(layouts, "active", None)
    if active is not None:
        counts = np.asarray(active).sum(-1)
        out["by_obstacles"] = {int(c): figures(counts == c) for c in np.unique(counts)}
    return out
