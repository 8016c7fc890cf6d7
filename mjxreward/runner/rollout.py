"""Deterministic evaluation episodes: one rollout per episode, metrics aggregated per episode.

Used by every program's periodic evaluation and by :func:`mjxreward.evaluate`.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

#: Env metrics evaluated as "did it ever happen in the episode" (rate over episodes).
FLAG_METRICS = ("success", "collision")


def _is_final_metric(name: str) -> bool:
    """Metrics whose value at the end of the episode is reported (not the sum)."""
    return "distance" in name or "path_length" in name or name.startswith("d_")


def _aggregate_names(metric_names: Sequence[str]) -> dict[str, str]:
    return {
        n: ("flag" if n in FLAG_METRICS else "final" if _is_final_metric(n) else "sum")
        for n in metric_names
    }


def _target_distance_key(metric_names: Sequence[str]) -> str | None:
    for cand in ("distance_to_target", "target_distance", "distance", "d_et", "dist_target"):
        if cand in metric_names:
            return cand
    cands = [n for n in metric_names if "distance" in n and "target" in n]
    return cands[0] if cands else None


def episodes_to_play(env, episodes: int) -> int:
    """How many deterministic evaluation episodes give the figures of ``episodes``.

    An env that declares ``identical_episodes`` (the arm scenes on a fixed layout with no
    start noise: every reset is the same state, and the physics and the deterministic
    policy are functions of the state) plays the same episode ``episodes`` times; one of
    them gives every mean. Any other env plays all of them.

    >>> class Fixed: identical_episodes = True
    >>> episodes_to_play(Fixed(), 64), episodes_to_play(object(), 64)
    (1, 64)
    """
    return 1 if getattr(env, "identical_episodes", False) else int(episodes)


def tied_to_key(key: jax.Array, tree):
    """``tree`` unchanged in value, but computed from ``key`` (a select XLA folds away).

    Under ``jax.vmap`` over seeds, a fixed start pose and zero accumulators do not depend
    on the seed, so ``lax.scan``'s batching rule first batches the episode body with an
    unbatched carry, finds the carry batched after one step, and batches the whole body
    (an MJX step under the env vmap) again. A carry tied to the per-seed key is batched
    from the start. ``python -m mjxreward.bench trace`` (scene A, PPO, 2 seeds x 8 envs,
    2026-12-14, jax 0.9.2, 2-core CPU) at commit 10c0c65, when the evaluation program was
    a seed vmap of this rollout: 14.8 s of CPU and 19 batching passes, against 20.6 s and
    34 untied. The programs now step every seed's episodes as one batch
    (:meth:`~mjxreward.runner.program.CompiledProgram.eval_seeds`), where there is no seed
    vmap to tie against; :func:`~mjxreward.evaluation.evaluate_layouts` (a vmap over
    layouts) and callers that vmap this rollout still gain.

    Args:
      key: a PRNG key (raw ``uint32`` or typed), batched wherever the carry should be.
      tree: any pytree of arrays.

    Returns:
      ``tree``, leaf for leaf equal, each leaf data-dependent on ``key``.

    >>> import jax.numpy as jnp
    >>> out = tied_to_key(jax.random.PRNGKey(0), {"n": jnp.zeros(3)})
    >>> out["n"].tolist()
    [0.0, 0.0, 0.0]
    """
    bits = jax.random.key_data(key) if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    first = jnp.ravel(bits)[0]
    return jax.tree.map(lambda x: jnp.where(first == first, x, x), tree)


def eval_rollout(eval_env, policy_fn, key, episodes: int, episode_length: int, starts=None,
                 record=None):
    """Runs ``episodes`` deterministic episodes; returns per-episode arrays (traceable).

    ``eval_env`` is the raw env wrapped with Brax's ``VmapWrapper`` and ``EpisodeWrapper``
    (no auto-reset: each env plays exactly one episode; steps after ``done`` are masked).
    Keys of the result: ``return``, ``episode_length`` and every env metric, aggregated
    as: flags (``success``, ``collision``) -- 1 if it occurred; distances and path
    lengths -- the value on the episode's last step; everything else (reward terms) --
    the sum over the episode; each ``(episodes,)``.

    Args:
      eval_env: the wrapped env (above).
      policy_fn: ``(episodes, obs) -> (episodes, action)``.
      key: a PRNG key; the episodes' reset keys are ``split(key, episodes)``.
      episodes, episode_length: the batch and the steps per episode.
      starts: ``(episodes, 2)`` reset keys to use instead (``key`` then only ties the
        carry, see :func:`tied_to_key`).
      record: ``state -> pytree`` of one episode's state (e.g. the arm's
        :meth:`~mjxreward.envs.arm.ArmEnv.recorded`), or ``None``.

    Returns:
      The per-episode arrays; with ``record``, ``(per-episode arrays, trace)``: ``trace``
      holds ``record`` of every state (the reset's, then each step's), the env's own
      ``done`` (the time limit's left out) and ``metrics``, each leaf ``(T + 1,
      episodes, ...)``, and ``on`` ``(T, episodes)``: the episode was not done before step
      ``t`` (:func:`held` turns the trace into what a held state would have shown).
    """
    state = eval_env.reset(jax.random.split(key, episodes) if starts is None else starts)
    kinds = _aggregate_names(sorted(state.metrics))
    acc = {
        "return": jnp.zeros(episodes),
        "episode_length": jnp.zeros(episodes),
        **{n: (state.metrics[n] if k == "final" else jnp.zeros(episodes)) for n, k in kinds.items()},
    }

    def fold(acc, ns, on, _):
        new = dict(acc)
        new["return"] = acc["return"] + jnp.where(on, ns.reward, 0.0)
        new["episode_length"] = acc["episode_length"] + on
        for n, k in kinds.items():
            v = ns.metrics[n].astype(jnp.float32)
            if k == "flag":
                new[n] = jnp.where(on, jnp.maximum(acc[n], (v > 0).astype(jnp.float32)), acc[n])
            elif k == "final":
                new[n] = jnp.where(on, v, acc[n])
            else:
                new[n] = acc[n] + jnp.where(on, v, 0.0)
        return new

    if record is None:
        _, acc = masked_episodes(eval_env.step, state, lambda obs, _: policy_fn(obs), fold, acc,
                                 jnp.arange(episode_length), tie=key)
        return acc

    def kept(s):
        vmapped = jax.vmap(record)(s)
        # EpisodeWrapper marks the time limit as done; the env's own done is without it.
        return {**vmapped, "done": s.done - s.info["truncation"], "metrics": s.metrics}

    _, acc, (steps, on) = masked_episodes(
        eval_env.step, state, lambda obs, _: policy_fn(obs), fold, acc, jnp.arange(episode_length),
        tie=key, emit=lambda ns, on: (kept(ns), on))
    trace = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), kept(state), steps)
    return acc, {**trace, "on": on}


def held(trace: Mapping[str, Any]) -> dict:
    """A trace of :func:`eval_rollout` (host arrays) as each episode's states would read if
    each had stopped where its episode ended: every row after an episode's last step
    repeats that step's row. Drops ``on``.

    >>> import numpy as np
    >>> t = {"x": np.arange(5.0)[:, None], "on": np.array([[True], [True], [False], [False]])}
    >>> held(t)["x"][:, 0].tolist()  # two steps taken, then the second's row held
    [0.0, 1.0, 2.0, 2.0, 2.0]
    """
    on = np.asarray(trace["on"])
    last = on.sum(0)  # (episodes,): the row of each episode's last step
    rows = np.minimum(np.arange(on.shape[0] + 1)[:, None], last[None])  # (T + 1, episodes)
    cols = np.arange(on.shape[1])[None]
    return jax.tree.map(lambda a: np.asarray(a)[rows, cols],
                        {k: v for k, v in trace.items() if k != "on"})


#: Episodes (or layouts) stepped at once by the batched rollouts: MJX on CPU deadlocked
#: intermittently on larger batches.
EPISODE_BATCH = 1024


def in_batches(n: int, size: int, run_batch) -> Any:
    """``run_batch(i)`` for batches ``i = 0 .. ceil(n / size) - 1`` of one compiled size,
    each output a pytree of host arrays with ``size`` rows; their rows joined in order and
    cut to the first ``n``.

    >>> import numpy as np
    >>> in_batches(5, 2, lambda i: {"x": np.arange(2) + 2 * i})["x"].tolist()
    [0, 1, 2, 3, 4]
    """
    outs = [run_batch(i) for i in range(-(-n // size))]
    return jax.tree.map(lambda *xs: np.concatenate(xs)[:n], *outs)


def masked_episodes(step, state, act, fold, acc, xs, hold: bool = False, tie=None,
                    until_done: bool = False, emit=None):
    """The masked-episode loop every rollout of the package shares (traceable): the
    training evaluation, the held-out layout evaluation and the exploration probe.

    Steps ``state`` once per element of ``xs``: ``ns = step(state, act(state.obs, x))``,
    then ``acc = fold(acc, ns, on, x)``, where ``on`` marks the episodes not yet done
    before this step (an episode's first ``done`` turns it off for good; its later steps
    only run, masked, because a batch steps together).

    Args:
      step: ``(state, action) -> state`` (a batched env's, or one env's).
      state: the start state; ``state.done`` has the episodes' shape.
      act: ``(obs, x) -> action``.
      fold: ``(acc, next_state, on, x) -> acc``.
      acc: the accumulators' start values.
      xs: the per-step inputs (``jnp.arange(T)`` for the step index, or per-step keys).
      hold: keep a finished episode's state as it ended (one episode: ``on`` a scalar).
      tie: a PRNG key the carry is tied to (:func:`tied_to_key`), or ``None``.
      until_done: stop stepping once every episode is done (a ``lax.while_loop``; under
        ``vmap`` it runs until the batch's last episode ends). The result is the scan's
        when ``fold`` leaves ``acc`` unchanged where ``on`` is False (every fold of the
        package does) and ``hold`` is set: one query's rollout then costs its episode's
        steps, not the time limit's.
      emit: ``(next_state, on) -> pytree``, kept at every step (not with ``until_done``).

    Returns:
      ``(final state, acc)``, and with ``emit`` ``(final state, acc, emitted)``: each
      leaf of the emitted pytree gains a leading step axis.
    """
    if emit is not None and until_done:
        raise ValueError("emit keeps every step's values: it cannot stop early (until_done)")

    def body(carry, x):
        s, alive, acc = carry
        ns = step(s, act(s.obs, x))
        acc = fold(acc, ns, alive, x)
        nxt_alive = alive & (ns.done == 0)
        out = None if emit is None else emit(ns, alive)
        if hold:
            ns = jax.tree.map(lambda a, b: jnp.where(alive, b, a), s, ns)
        return (ns, nxt_alive, acc), out

    init = (state, jnp.ones(jnp.shape(state.done), bool), acc)
    if tie is not None:
        init = tied_to_key(tie, init)
    if not until_done:
        (state, _, acc), emitted = jax.lax.scan(body, init, xs)
        return (state, acc) if emit is None else (state, acc, emitted)
    n = jax.tree.leaves(xs)[0].shape[0]

    def more(carry):
        i, (_, alive, _) = carry
        return (i < n) & jnp.any(alive)

    def advance(carry):
        i, inner = carry
        inner, _ = body(inner, jax.tree.map(lambda a: a[i], xs))
        return i + 1, inner

    _, (state, _, acc) = jax.lax.while_loop(more, advance, (jnp.zeros((), jnp.int32), init))
    return state, acc


def streamed_episodes(step, start, act, record, out, n: int, slots: int, steps: int):
    """``n`` episodes through ``slots`` parallel slots (traceable): when a slot's episode
    ends (``done``, or ``steps`` control steps), its figures are written and the slot
    starts the next episode not yet played. A batch of queries then costs the steps its
    episodes take, not ``ceil(n / slots)`` times its slowest episode.

    Args:
      step: ``(state, action) -> state`` of a batched env (``slots`` episodes).
      start: ``indices (slots,) -> state``: the start states of those episodes.
      act: ``obs -> action`` (batched).
      record: ``(out, index (slots,), ended (slots,), next_state, t (slots,)) -> out``:
        write each ended slot's figures at its episode's index (``t``: its steps so far,
        1 on its first step); an index of ``n`` is a sink row for the others.
      out: the figures' start values, leading axis ``n + 1`` (the last is the sink).
      n: episodes to play; ``slots`` <= ``n``: parallel slots; ``steps``: per episode.

    Returns:
      ``out`` after every episode has ended.

    >>> import jax.numpy as jnp
    >>> from typing import NamedTuple
    >>> class S(NamedTuple):
    ...     obs: jax.Array
    ...     left: jax.Array
    ...     done: jax.Array
    >>> long = jnp.array([3, 1, 2, 1, 5])               # episode i lasts long[i] steps
    >>> step = lambda s, a: S(s.obs + a, s.left - 1, (s.left <= 1).astype(jnp.float32))
    >>> start = lambda i: S(jnp.zeros(i.shape), long[jnp.minimum(i, 4)], jnp.zeros(i.shape))
    >>> rec = lambda o, i, e, ns, t: o.at[jnp.where(e, i, 5)].set(ns.obs)
    >>> streamed_episodes(step, start, lambda obs: jnp.ones_like(obs), rec, jnp.zeros(6), 5, 2, 4)[:5].tolist()
    [3.0, 1.0, 2.0, 1.0, 4.0]
    """
    first = jnp.minimum(jnp.arange(slots), n)

    def more(carry):
        return jnp.any(carry[1] < n)

    def advance(carry):
        state, idx, t, nxt, out = carry
        ns = step(state, act(state.obs))
        t = t + 1
        ended = (idx < n) & ((ns.done > 0) | (t >= steps))
        out = record(out, jnp.where(ended, idx, n), ended, ns, t)
        new = nxt + jnp.cumsum(ended) - 1  # the ended slots take the next indices in order
        idx = jnp.where(ended, jnp.minimum(new, n), idx)
        fresh = start(jnp.minimum(idx, n - 1))
        pick = lambda a, b: jnp.where(ended.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)  # noqa: E731
        state = jax.tree.map(pick, fresh, ns)
        return state, idx, jnp.where(ended, 0, t), nxt + jnp.sum(ended), out

    init = (start(first), first, jnp.zeros(slots, jnp.int32), jnp.asarray(slots, jnp.int32), out)
    return jax.lax.while_loop(more, advance, init)[-1]


def summarize_eval(per_episode: Mapping[str, Any], axis: int = -1) -> dict[str, Any]:
    """Means over episodes with the canonical names ``success_rate``, ``collision_rate``,
    ``final_distance``, ``path_length``, ``return`` (others keep their env names)."""
    out = {k: jnp.mean(v, axis=axis) for k, v in per_episode.items()}
    names = list(per_episode)
    if "success" in out:
        out["success_rate"] = out.pop("success")
    if "collision" in out:
        out["collision_rate"] = out.pop("collision")
    dk = _target_distance_key(names)
    if dk is not None:
        out["final_distance"] = out[dk]
    return out
