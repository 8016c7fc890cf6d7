"""Why a DDPG run learns little: its critic against Monte Carlo returns, its exploration,
its action saturation and its replay, measured from the run's checkpoints.

Four measurements (issue 44, item 1), each a pure function of a restored training state
or of a configuration, so that ``mjxreward eval RUN --diagnose`` prints them for every
kept checkpoint of a DDPG run (a trend over training) and "n/a" for any other agent:

* **Critic bias** (:func:`critic_vs_returns`): ``Q(s, mu(s))`` at the states of the
  seed's deterministic evaluation episodes against the discounted return those episodes
  then obtained (:func:`discounted_returns`), in the units the critic is trained in
  (``reward * reward_scaling``, discount ``discounting``; terminal steps -- success,
  collision -- end the sum). An episode cut by the time limit gets a stationary tail, its
  last reward for ever (the arm has stopped by then: parked, or stuck). Only the first
  half of each episode's steps is scored, where that tail weighs ``gamma^(T/2)`` or less.
* **Exploration** (:func:`behaviour_episodes`): DDPG's own behaviour policy, ``clip(mu(s)
  + N(0, exploration_noise^2), -1, 1)``: how many of its episodes reach the goal (the
  env's ``success``), collide, and how close they come. The untrained policy and the
  uniform prefill are in :mod:`mjxreward.evidence.exploration` (``"ddpg-init"``,
  ``"uniform"``).
* **Saturation** (:func:`saturation_fraction`): the share of action components with
  ``|a| >= 0.99`` -- in evaluation (deterministic), in behaviour, and in a minibatch drawn
  from the replay buffer as training draws it.
* **Replay** (:func:`replay_figures`): the update-to-data ratio, the buffer's capacity
  against the run's steps, and the mean age of a sampled transition (Brax's
  ``UniformSamplingQueue`` samples uniformly over what it holds, so the age is uniform
  over the buffer's actor steps; ``tests/test_ddpg_diagnosis.py`` checks this on the
  queue itself); observation normalisation on or off, with the normaliser's std range.
"""

from __future__ import annotations

import functools
import json
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["behaviour_episodes", "critic_vs_returns", "diagnose_checkpoints", "summarize",
           "diagnose_text", "discounted_returns", "format_diagnosis", "replay_figures",
           "saturation_fraction"]

#: The agents these figures apply to: DDPG and TD3 (its first critic: the one its actor
#: ascends), whose behaviour is the deterministic actor plus Gaussian noise.
AGENTS = ("ddpg", "td3")

#: ``|a|`` at or above this counts as saturated (tanh of about 2.65).
SATURATED = 0.99


def discounted_returns(rewards, on, gamma: float, bootstrap=0.0):
    """Discounted returns ``G_t = r_t + gamma G_{t+1}`` of masked episodes (traceable).

    Args:
      rewards: (T, ...) the reward of each step.
      on: (T, ...) whether the episode was still running at that step (``False`` after
        it ended; those steps return 0).
      gamma: the discount.
      bootstrap: (...) the value after step ``T - 1`` of an episode still running then
        (0 for one that ended; a stationary tail ``r_{T-1} / (1 - gamma)`` for a cut one).

    Returns:
      (T, ...) the returns, 0 where ``on`` is ``False``.

    >>> g = discounted_returns(jnp.array([1.0, 0.0, 2.0, 5.0]),
    ...                        jnp.array([True, True, True, False]), 0.5)
    >>> g.tolist()   # 1 + 0.5 * (0 + 0.5 * 2); the step after the end pays nothing
    [1.5, 1.0, 2.0, 0.0]
    >>> discounted_returns(jnp.array([1.0, 1.0]), jnp.array([True, True]), 0.5, 4.0).tolist()
    [2.5, 3.0]
    """
    rewards = jnp.asarray(rewards, jnp.float32)
    on = jnp.asarray(on).astype(jnp.float32)

    def back(g_next, x):
        r, o = x
        g = o * (r + gamma * g_next)
        return g, g

    _, g = jax.lax.scan(back, jnp.broadcast_to(jnp.asarray(bootstrap, jnp.float32),
                                               rewards.shape[1:]), (rewards, on), reverse=True)
    return g


def saturation_fraction(actions, mask=None, threshold: float = SATURATED) -> float:
    """The share of action components with ``|a| >= threshold``.

    Args:
      actions: (..., A) actions in [-1, 1].
      mask: (...) which rows count (default all).
      threshold: the saturation level.

    >>> saturation_fraction(np.array([[1.0, 0.2], [-0.995, 0.0]]))
    0.5
    >>> saturation_fraction(np.array([[1.0, 0.2], [-0.995, 0.0]]), mask=np.array([0, 1]))
    0.5
    >>> saturation_fraction(np.array([[1.0, 1.0], [0.0, 0.0]]), mask=np.array([0, 1]))
    0.0
    """
    sat = np.abs(np.asarray(actions, np.float64)) >= threshold
    if mask is None:
        return float(np.mean(sat))
    m = np.broadcast_to(np.asarray(mask, bool)[..., None], sat.shape)
    return float(np.sum(sat & m) / max(np.sum(m), 1))


def replay_figures(config, total_steps: int | None = None) -> dict[str, Any]:
    """The replay figures of a configuration (no training needed).

    Args:
      config: a :class:`~mjxreward.runner.TrainConfig` of a replay agent.
      total_steps: env steps per seed the run takes (default ``config.timesteps``).

    Returns:
      ``utd``: gradient samples per env step, ``grad_updates_per_step * batch_size /
      num_envs``; ``capacity_steps``: the buffer's span in actor steps; ``buffer_over_total``:
      capacity over the run's transitions; ``mean_age_actor_steps`` /
      ``mean_age_env_steps`` / ``mean_age_updates``: the mean age of a uniformly sampled
      transition of a full buffer, in actor steps, env steps (of the seed) and gradient
      updates applied since it was collected; ``normalize_observations``.

    >>> from mjxreward.runner import TrainConfig
    >>> f = replay_figures(TrainConfig(algorithm="ddpg", timesteps=1_024_000))
    >>> f["utd"], f["capacity_steps"], f["mean_age_updates"], round(f["buffer_over_total"], 3)
    (16.0, 512.0, 8176.0, 0.256)
    """
    c = config
    total = int(c.timesteps if total_steps is None else total_steps)
    span = min(c.max_replay_size, total) / c.num_envs  # actor steps a full buffer holds
    age = (span - 1) / 2  # uniform over ages 0 .. span - 1 (sampled after the insert)
    return {"utd": c.grad_updates_per_step * c.batch_size / c.num_envs,
            "capacity_steps": c.max_replay_size / c.num_envs,
            "buffer_over_total": c.max_replay_size / total,
            "mean_age_actor_steps": age, "mean_age_env_steps": age * c.num_envs,
            "mean_age_updates": age * c.grad_updates_per_step,
            "normalize_observations": bool(c.normalize_observations)}


# ----------------------------------------------------------------------------- one seed


def _seed_parts(program, state, i: int):
    take = lambda x: x[i]  # noqa: E731
    return (jax.tree.map(take, state.normalizer), jax.tree.map(take, state.params.policy),
            jax.tree.map(take, state.params.q), jax.tree.map(take, state.buffer))


def _actor(program, normalizer, policy):
    """One seed's noise-free action ``tanh(mu(obs))``, from the agent's own policy factory."""
    act = program.make_policy((normalizer, policy), deterministic=True)
    key = jax.random.PRNGKey(0)  # unused by a deterministic policy
    return lambda obs: act(obs, key)[0]


@functools.lru_cache(maxsize=32)
def _critic_program(program, episodes: int):
    c, env, nets = program.config, program.eval_env, program.network
    T = program.episode_length

    @jax.jit
    def run(normalizer, policy, q, key):
        act = _actor(program, normalizer, policy)
        s0 = env.reset(jax.random.split(key, episodes))

        def body(carry, _):
            s, alive = carry
            a = act(s.obs)
            ns = env.step(s, a)
            out = (s.obs, a, ns.reward, alive, ns.info["truncation"],
                   ns.metrics["success"], ns.metrics["collision"])
            return (ns, alive & (ns.done == 0)), out

        _, (obs, a, r, on, trunc, succ, coll) = jax.lax.scan(
            body, (s0, jnp.ones(episodes, bool)), None, length=T)
        qv = nets.q_network.apply(normalizer, q, obs, a)[..., 0]
        r = r * c.reward_scaling
        cut = on[-1] & (trunc[-1] > 0)  # still running at the limit: stationary tail
        tail = jnp.where(cut, r[-1] / (1.0 - c.discounting), 0.0)
        g = discounted_returns(r, on, c.discounting, tail)
        return qv, g, on, a, jnp.max(succ * on, 0), jnp.max(coll * on, 0)

    return run


def critic_vs_returns(program, normalizer, policy, q, key, episodes: int = 1) -> dict:
    """``Q(s, mu(s))`` against the discounted return at the states of deterministic
    evaluation episodes of one seed (module docstring).

    Args:
      program: the run's :class:`~mjxreward.agents.ddpg.DDPGProgram` (uncompiled is fine).
      normalizer, policy, q: one seed's normaliser, actor and critic parameters.
      key: the episodes' reset key.
      episodes: how many (1 on a fixed layout: they are all alike).

    Returns:
      Host arrays: ``q``, ``ret`` (T, E) in the critic's units; ``on`` (T, E) bool;
      ``action`` (T, E, A); ``success``, ``collision`` (E,); and the scalars ``q_mean``,
      ``ret_mean``, ``bias`` (mean ``q - ret`` over the scored states), ``q0``, ``ret0``
      (the first state's, averaged over the episodes).
    """
    T = program.episode_length
    qv, g, on, a, succ, coll = jax.device_get(
        _critic_program(program, int(episodes))(normalizer, policy, q, key))
    scored = on & (np.arange(T)[:, None] < T // 2)
    return {"q": qv, "ret": g, "on": on, "action": a, "success": succ, "collision": coll,
            "q_mean": float(np.mean(qv[scored])), "ret_mean": float(np.mean(g[scored])),
            "bias": float(np.mean((qv - g)[scored])),
            "q0": float(np.mean(qv[0])), "ret0": float(np.mean(g[0]))}


@functools.lru_cache(maxsize=32)
def _behaviour_program(program, episodes: int, sigma: float):
    env = program.eval_env

    @jax.jit
    def run(normalizer, policy, key):
        k_reset, k_act = jax.random.split(key)
        s0 = env.reset(jax.random.split(k_reset, episodes))
        mean = _actor(program, normalizer, policy)
        behave = program.make_policy((normalizer, policy), noise=sigma)  # DDPG's own noise

        def body(carry, k):
            s, alive, best, reached, collided, n_on, n_sat, n_msat = carry
            m = mean(s.obs)
            a = behave(s.obs, k)[0]
            ns = env.step(s, a)
            w = alive[:, None]
            return (ns, alive & (ns.done == 0),
                    jnp.where(alive, jnp.minimum(best, ns.metrics["distance"]), best),
                    reached | (alive & (ns.metrics["success"] > 0)),
                    collided | (alive & (ns.metrics["collision"] > 0)), n_on + jnp.sum(alive),
                    n_sat + jnp.sum(w & (jnp.abs(a) >= SATURATED)),
                    n_msat + jnp.sum(w & (jnp.abs(m) >= SATURATED))), None

        z = jnp.zeros(episodes, bool)
        zero = jnp.zeros((), jnp.int32)
        carry = (s0, jnp.ones(episodes, bool), s0.metrics["distance"], z, z, zero, zero, zero)
        carry, _ = jax.lax.scan(body, carry, jax.random.split(k_act, program.episode_length))
        return carry[2:]

    return run


def behaviour_episodes(program, normalizer, policy, key, episodes: int = 64,
                       noise: float | None = None) -> dict:
    """Episodes of one seed's behaviour policy ``clip(tanh(mu(s)) + N(0, noise^2), -1, 1)``
    (``noise`` default the run's ``exploration_noise``).

    Returns:
      ``reached``, ``collided``: the shares of episodes that reached the goal / collided;
      ``min_distance``: (E,) each episode's closest approach, m; ``saturation``: the
      share of saturated behaviour action components over the episodes' steps;
      ``actor_saturation``: the same for the noise-free ``tanh(mu(s))`` at those states.
    """
    sigma = float(getattr(program.config.agent, "exploration_noise", 0.0)) if noise is None else float(noise)
    best, reached, collided, n_on, n_sat, n_msat = jax.device_get(
        _behaviour_program(program, int(episodes), sigma)(normalizer, policy, key))
    per = max(float(n_on) * program.action_size, 1.0)
    return {"reached": float(np.mean(reached)), "collided": float(np.mean(collided)),
            "min_distance": np.asarray(best), "saturation": float(n_sat) / per,
            "actor_saturation": float(n_msat) / per}


@functools.lru_cache(maxsize=32)
def _replay_program(program):
    c, nets = program.config, program.network

    @jax.jit
    def run(normalizer, policy, q, buffer):
        _, tr = program.replay_buffer.sample(buffer)
        pi = _actor(program, normalizer, policy)
        qv = nets.q_network.apply(normalizer, q, tr.observation, tr.action)[..., 0]
        nq = nets.q_network.apply(normalizer, q, tr.next_observation,
                                  pi(tr.next_observation))[..., 0]
        keep = 1.0 - tr.extras["state_extras"]["truncation"]
        target = tr.reward * c.reward_scaling + tr.discount * c.discounting * nq
        return (jnp.mean(jnp.abs(tr.action) >= SATURATED),
                jnp.mean(jnp.abs(pi(tr.observation)) >= SATURATED),
                jnp.sum(qv * keep) / jnp.sum(keep), jnp.sum(target * keep) / jnp.sum(keep),
                jnp.mean(1.0 - tr.discount))

    return run


def replay_batch(program, normalizer, policy, q, buffer) -> dict:
    """One training draw (``batch_size * grad_updates_per_step`` transitions) from a seed's
    buffer, as training samples it: the saturation of the stored (behaviour) actions and
    of the actor's ``tanh(mu(s))`` at those states, the critic's mean ``Q(s, a)`` and its
    target's mean (n-step with ``n_step`` > 1; critic units; the online networks stand in
    for the targets),
    and the share of transitions with discount 0 (terminal or cut by the time limit)."""
    out = jax.device_get(_replay_program(program)(normalizer, policy, q, buffer))
    return dict(zip(("stored_saturation", "actor_saturation", "q_mean", "target_mean",
                     "terminal_share"), map(float, out)))


# ----------------------------------------------------------------------------- a run


def diagnose_checkpoints(run_dir, steps=None, behaviour: int = 64, seed: int = 0) -> dict:
    """Every measurement for every seed at every kept checkpoint of a DDPG run.

    Args:
      run_dir: a ``mjxreward train`` run directory of ``algorithm="ddpg"``.
      steps: the checkpoint iterations to read (default all kept).
      behaviour: behaviour episodes per seed and checkpoint.
      seed: the probe's PRNG seed (reset and noise keys).

    Returns:
      ``{"replay": replay_figures, "rows": [one dict per (checkpoint, seed)]}``; a row has
      ``iteration``, ``env_steps``, ``seed``, the critic's ``bias``, ``q_mean``,
      ``ret_mean``, ``q0``, ``ret0``, ``eval_success``, ``eval_saturation``, the
      behaviour's ``reached``, ``collided``, ``closest`` (median, m), ``saturation``,
      the replay draw's figures (prefixed ``replay_``), and ``norm_std_min/max``.

    Raises:
      ValueError: the run is not a DDPG run, or has no checkpoints.
    """
    from mjxreward.runner import checkpoint as ckpt_lib
    from mjxreward.runner.program import make_program
    from mjxreward.runner.rundir import checkpoint_steps, read_run_config

    run_dir = pathlib.Path(run_dir)
    cfg, raw = read_run_config(run_dir)
    if cfg.algorithm not in AGENTS:
        raise ValueError(f"{str(run_dir)!r} is a {cfg.algorithm} run; these figures are for "
                         f"{' and '.join(AGENTS)}")
    kept = checkpoint_steps(run_dir)
    if not kept:
        raise ValueError(f"{str(run_dir)!r} has no checkpoints to read the critic from")
    program = make_program(cfg)
    fp = cfg.checkpoint_fingerprint(program.obs_size, program.action_size, raw["episode_length"])
    rows = []
    key = jax.random.PRNGKey(seed)
    for step in (kept if steps is None else steps):
        ck = ckpt_lib.Checkpointer(run_dir / "checkpoints", fp, cfg.checkpoint_keep,
                                   read_saved=cfg.current_layout)
        try:
            state, _ = ck.restore(program.abstract_state, step)
        finally:
            ck.close()
        for i in range(cfg.runs):
            norm, pol, q, buf = _seed_parts(program, state, i)
            k_eval, k_beh = jax.random.split(jax.random.fold_in(key, i))
            cv = critic_vs_returns(program, norm, pol, q, k_eval, program.eval_episodes)
            be = behaviour_episodes(program, norm, pol, k_beh, behaviour)
            rb = replay_batch(program, norm, pol, q, buf)
            std = np.asarray(norm.std)
            rows.append({
                "iteration": int(step), "env_steps": int(step) * cfg.steps_per_iteration,
                "seed": cfg.seed + i % cfg.seeds, "bias": cv["bias"], "q_mean": cv["q_mean"],
                "ret_mean": cv["ret_mean"], "q0": cv["q0"], "ret0": cv["ret0"],
                "eval_success": float(np.mean(cv["success"])),
                "eval_saturation": saturation_fraction(cv["action"], cv["on"]),
                "reached": be["reached"], "collided": be["collided"],
                "closest": float(np.median(be["min_distance"])), "saturation": be["saturation"],
                **{f"replay_{k}": v for k, v in rb.items()},
                "norm_std_min": float(std.min()), "norm_std_max": float(std.max())})
    return {"replay": replay_figures(cfg), "rows": rows}


def format_diagnosis(d: dict) -> str:
    """The table ``mjxreward eval RUN --diagnose`` prints for a DDPG run."""
    r = d["replay"]
    lines = [f"DDPG replay: update-to-data {r['utd']:g} sampled transitions per env step; buffer "
             f"{r['capacity_steps']:g} actor steps ({100 * r['buffer_over_total']:.1f}% of the "
             f"run's transitions); a sampled transition is {r['mean_age_actor_steps']:.1f} actor "
             f"steps ({r['mean_age_updates']:.0f} gradient updates) old on average; observation "
             f"normalisation {'on' if r['normalize_observations'] else 'off'}",
             "DDPG critic and actions per checkpoint (Q, return: critic units, first half of "
             "the evaluation episode; reach/collide: behaviour episodes with the run's noise; "
             "sat: share of |a| >= 0.99)",
             "  steps  seed   Q(s,mu)   return     bias   Q(s0)  ret(s0)  eval ok  reach  "
             "collide  closest  sat eval  sat beh  sat replay  Q(replay)  target"]
    for x in d["rows"]:
        lines.append(
            f"{x['env_steps']:>7,} {x['seed']:>5} {x['q_mean']:>9.2f} {x['ret_mean']:>8.2f} "
            f"{x['bias']:>8.2f} {x['q0']:>7.2f} {x['ret0']:>8.2f} {x['eval_success']:>8.0f} "
            f"{x['reached']:>6.2f} {x['collided']:>8.2f} {x['closest']:>8.3f} "
            f"{x['eval_saturation']:>9.2f} {x['saturation']:>8.2f} "
            f"{x['replay_stored_saturation']:>11.2f} {x['replay_q_mean']:>10.2f} "
            f"{x['replay_target_mean']:>7.2f}")
    return "\n".join(lines)


def diagnose_text(run_dir, write: bool = True) -> str:
    """What ``--diagnose`` adds for a run: :func:`format_diagnosis` for a DDPG run with
    checkpoints (its rows also written to ``RUN_DIR/ddpg_diagnosis.json`` when ``write``),
    a line saying why not otherwise."""
    from mjxreward.runner.rundir import checkpoint_steps, read_run_config

    cfg, _ = read_run_config(pathlib.Path(run_dir))
    if cfg.algorithm not in AGENTS:
        return (f"DDPG diagnosis (critic bias, exploration, saturation, replay): n/a for a "
                f"{cfg.algorithm} run")
    if not checkpoint_steps(pathlib.Path(run_dir)):
        return "DDPG diagnosis: n/a, the run kept no checkpoints"
    d = diagnose_checkpoints(run_dir)
    if write:
        path = pathlib.Path(run_dir) / "ddpg_diagnosis.json"
        path.write_text(json.dumps(d, indent=1) + "\n")
    return format_diagnosis(d)


def summarize(d: dict) -> dict:
    """One run's measurements in a line: means over its seeds at the checkpoints of the
    first and the second half of training (``early`` / ``late``), and the largest
    ``Q(s0)`` seen.

    >>> rows = [{"env_steps": s, "seed": 0, "bias": b, "q0": q, "ret0": 0.0,
    ...          "eval_saturation": 0.5, "saturation": 0.25, "reached": 0.0,
    ...          "replay_stored_saturation": 0.25, "eval_success": 0.0}
    ...         for s, b, q in ((1, 10.0, 20.0), (2, 30.0, 40.0))]
    >>> s = summarize({"rows": rows})
    >>> s["early"]["bias"], s["late"]["bias"], s["q0_max"]
    (10.0, 30.0, 40.0)
    """
    rows = d["rows"]
    half = max(r["env_steps"] for r in rows) / 2
    keys = ("bias", "q0", "ret0", "eval_saturation", "saturation", "replay_stored_saturation",
            "reached", "eval_success")

    def mean(part):
        return {k: float(np.mean([r[k] for r in part])) if part else float("nan") for k in keys}

    return {"early": mean([r for r in rows if r["env_steps"] <= half]),
            "late": mean([r for r in rows if r["env_steps"] > half]),
            "q0_max": float(max(r["q0"] for r in rows)),
            "checkpoints": len({r["env_steps"] for r in rows}), "seeds": len({r["seed"] for r in rows})}


def main(argv=None) -> None:
    """``python -m mjxreward.evidence.ddpg_diagnosis RUN...``: :func:`summarize` of each
    run's ``ddpg_diagnosis.json`` (written by ``mjxreward eval RUN --diagnose``), one line
    per run and half."""
    import sys

    print("run  half  bias  Q(s0)  ret(s0)  sat eval  sat beh  sat replay  reach  eval ok")
    for run in (sys.argv[1:] if argv is None else argv):
        s = summarize(json.loads((pathlib.Path(run) / "ddpg_diagnosis.json").read_text()))
        for half in ("early", "late"):
            x = s[half]
            print(f"{run}  {half}  {x['bias']:.1f}  {x['q0']:.1f}  {x['ret0']:.1f}  "
                  f"{x['eval_saturation']:.2f}  {x['saturation']:.2f}  "
                  f"{x['replay_stored_saturation']:.2f}  {x['reached']:.2f}  {x['eval_success']:.2f}")
        print(f"{run}  max Q(s0) {s['q0_max']:.1f} over {s['checkpoints']} checkpoints x {s['seeds']} seeds")


if __name__ == "__main__":
    main()
