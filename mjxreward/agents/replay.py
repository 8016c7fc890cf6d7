"""The replay-buffer program DDPG and SAC share, in the same run loop as PPO/A2C.

The paper's third row is **DDPG**. ``TrainConfig(algorithm="ddpg")`` and
``TrainConfig(algorithm="sac")`` are trained by :func:`mjxreward.train` exactly
like the on-policy rows -- same run directory (``config.json``, ``metrics.jsonl``,
TensorBoard, ``checkpoints/``, ``learning_curve.png``), same deterministic evaluation,
same resume / SIGTERM / non-finite handling, same CLI (``mjxreward train --algorithm
ddpg``) -- because :class:`ReplayProgram` is a :class:`~mjxreward.runner.program.CompiledProgram` like
:class:`mjxreward.agents.ppo.PPOProgram`; each algorithm is a subclass in a module of its
own (:mod:`mjxreward.agents.ddpg`, :mod:`mjxreward.agents.sac`) that supplies its
networks, its parameters and its gradient step, and registers itself.

Both algorithms are assembled from Brax's training parts in one pure per-seed
``train_iteration(state) -> (state, metrics)``, ``jax.vmap``-ed over the seeds and compiled
once (as the on-policy program):

* acting: ``brax.training.acting.actor_step`` on the Brax-wrapped env batch
  (``num_envs`` envs, auto-reset, ``EpisodeWrapper`` time limit);
* replay: one ``brax.training.replay_buffers.UniformSamplingQueue`` **per seed** -- its
  state is a pytree, so it simply carries the seed axis and is vmapped with the rest;
* observation normaliser: ``brax.training.acme.running_statistics`` (updated from every
  actor step, applied inside the networks, as Brax's SAC does);
* networks: Brax MLPs -- ``networks.make_policy_network`` / ``networks.make_q_network``
  (``policy_hidden`` for the actor, ``value_hidden`` for the critic);
* ``"ddpg"``: deterministic actor ``tanh(MLP(obs))``, one Q critic, target actor and target
  critic updated by Polyak averaging (``tau``), Gaussian exploration noise
  (``exploration_noise`` std) on the action, clipped to [-1, 1]; critic loss
  ``0.5 (Q(s,a) - r - gamma d Q'(s', mu'(s')))^2``, actor loss ``-Q(s, mu(s))``
  (both written here, with optax Adam);
* ``"sac"``: Brax's SAC -- ``sac.networks.SACNetworks`` (tanh-normal policy, twin Q),
  ``sac.losses.make_losses`` (alpha, critic, actor losses with its automatic entropy
  temperature) and the Polyak target critic -- driven by the same loop instead of Brax's
  ``sac.train`` (which owns its loop, pmaps over devices instead of vmapping seeds, and can
  only restore policy parameters), so multiple seeds, the full-state checkpoint and
  bit-identical resume work as for the other algorithms. The temperature's Adam step is
  3e-4, as in Brax's ``sac.train``.

One **iteration** is ``unroll_length`` training steps; one training step is one actor step
of the ``num_envs`` envs (``num_envs`` transitions inserted into the seed's buffer)
followed by ``grad_updates_per_step`` gradient steps on minibatches of ``batch_size``
transitions sampled uniformly (with replacement) from the buffer. So
``TrainConfig.steps_per_iteration`` / ``iterations`` mean what they mean on-policy, and the
update-to-data ratio is ``grad_updates_per_step * batch_size / num_envs``. Until the buffer
holds ``min_replay_size`` transitions the actions are uniform random in [-1, 1] and no
gradient step is applied (Brax prefills similarly, with its initial policy).

Truncated transitions (time limit, ``info["truncation"]``) are masked out of the critic
loss, as in Brax (their auto-reset ``next_observation`` is not the true successor);
terminal ones (``done`` from the env, e.g. success) bootstrap with discount 0.

**n-step returns** (``n_step`` = n > 1): each env keeps its last n - 1 transitions (in
the state, so checkpoints keep them), and what enters the buffer is the n-step transition
of the oldest one (:func:`n_step_transition`): its reward is the discounted sum of up to n
rewards of the same episode, its ``next_observation`` the state it then bootstraps from,
and its ``discount`` already holds ``gamma^(m-1)`` for the m rewards it sums, so the
agents' one-step target ``r + discount * gamma * Q'(s')`` becomes the n-step one
unchanged. A sum stops at the episode's end: at a terminal step it bootstraps with 0, and
before a truncated step it bootstraps from that step's observation (a real state), so only
a transition that is itself truncated is masked, as with n = 1. The first n - 1 actor
steps of a run insert nothing. With n = 1 (SAC's preset) the buffer receives the env's
transitions exactly as before.

**Checkpoints keep the replay buffer**: the full state -- parameters, target networks,
optimiser states, normaliser, env batch, RNG keys and each seed's buffer (its storage,
positions and sampling key) -- is saved, so ``resume=True`` continues bit-identically (the
tests check this). The price is size: a buffer holds ``max_replay_size x
(2 obs + action + 3)`` float32 per seed (scene A, 2**18 transitions: ~70 MB per seed).

Costs to know: Brax's ``UniformSamplingQueue`` shifts its whole storage (``jnp.roll``) on
each insert once it is full (and, vmapped, the shift is computed before that too), i.e. an
``O(max_replay_size)`` copy per actor step -- cheap on a GPU, noticeable on a CPU with large
buffers.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
from brax import envs as brax_envs
from brax.training import acting, replay_buffers, types
from brax.training.acme import running_statistics
from flax import struct

from mjxreward.agents import parts
from mjxreward.runner.config import AgentSettings, check_int, check_number, need
from mjxreward.runner.program import CompiledProgram

__all__ = ["NStepWindow", "OffPolicyOptState", "OffPolicyParams", "OffPolicyState",
           "ReplayProgram", "ReplaySettings", "n_step_transition"]


@dataclasses.dataclass(frozen=True)
class ReplaySettings(AgentSettings):
    """The settings every replay agent has (each agent's own class extends them; these
    defaults are SAC's).

    Attributes:
      learning_rate: the actor's Adam step size.
      critic_learning_rate: the critic's Adam step size.
      batch_size: transitions per gradient step (<= max_replay_size).
      max_replay_size: replay buffer capacity per seed (transitions; kept in the
        checkpoints).
      min_replay_size: transitions stored (collected with uniform random actions) before
        the first gradient step.
      tau: Polyak rate of the target networks, in (0, 1].
      grad_updates_per_step: gradient steps per actor step of num_envs.
      n_step: rewards the critic's target sums before it bootstraps (the discounted sum of
        up to n_step rewards of one episode, then gamma^n times the target critic); 1 is
        the one-step target.

    >>> ReplaySettings().batch_size
    256
    """

    learning_rate: float = 3e-4
    critic_learning_rate: float = 3e-4
    batch_size: int = 256
    max_replay_size: int = 2**18
    min_replay_size: int = 8192
    tau: float = 0.005
    grad_updates_per_step: int = 32
    n_step: int = 1

    def validate(self, config) -> None:
        """The replay settings' checks (``ValueError`` naming the bad value)."""
        check_number(self, "learning_rate")
        check_int(self, "batch_size", 1)
        check_int(self, "max_replay_size", 1)
        check_int(self, "min_replay_size", 0)
        check_int(self, "grad_updates_per_step", 1)
        check_int(self, "n_step", 1)
        if self.min_replay_size >= config.timesteps:
            import warnings

            warnings.warn(
                f"min_replay_size ({self.min_replay_size}) >= timesteps ({config.timesteps}):"
                f" this {config.algorithm} run only fills its replay buffer and never learns",
                stacklevel=6,
            )
        need(self.batch_size <= self.max_replay_size,
             f"batch_size ({self.batch_size}) must be <= max_replay_size "
             f"({self.max_replay_size})")
        need(config.num_envs <= self.max_replay_size,
             f"num_envs ({config.num_envs}) must be <= max_replay_size "
             f"({self.max_replay_size}): one actor step inserts num_envs transitions")
        need(self.min_replay_size <= self.max_replay_size,
             f"min_replay_size ({self.min_replay_size}) must be <= max_replay_size "
             f"({self.max_replay_size})")
        check_number(self, "critic_learning_rate")
        check_number(self, "tau", upper=1.0)


@struct.dataclass
class OffPolicyParams:
    """Parameters of one seed. ``target_policy`` is DDPG's only, ``log_alpha`` SAC's only
    (``None`` otherwise)."""

    policy: Any
    q: Any
    target_q: Any
    target_policy: Any = None
    log_alpha: Any = None


@struct.dataclass
class OffPolicyOptState:
    policy: Any
    q: Any
    alpha: Any = None


@struct.dataclass
class NStepWindow:
    """Each env's last ``n_step - 1`` transitions (``transitions``: leading axis n - 1,
    then ``num_envs``, oldest first) and how many actor steps have filled it (int32)."""

    transitions: types.Transition
    filled: jax.Array


@struct.dataclass
class OffPolicyState:
    """The complete training state of one seed (leading seed axis when vmapped).
    ``window`` is ``None`` for one-step targets (so its checkpoints hold what they held
    before n-step returns existed)."""

    params: OffPolicyParams
    opt_state: OffPolicyOptState
    normalizer: running_statistics.RunningStatisticsState
    env_state: brax_envs.State
    buffer: replay_buffers.ReplayBufferState
    key: jax.Array
    eval_key: jax.Array
    iteration: jax.Array  # completed iterations (int32)
    window: NStepWindow | None = None


def n_step_transition(window: types.Transition, tr: types.Transition,
                      discounting: float) -> types.Transition:
    """The n-step transition of the oldest of ``window`` + ``tr`` (see the module docstring).

    Args:
      window: the n - 1 transitions before ``tr``, leading axis n - 1 (oldest first), then
        any batch axes; ``extras["state_extras"]["truncation"]`` as Brax's acting gives.
      tr: the newest transition (the batch axes only).
      discounting: gamma.

    Returns:
      One transition per batch element: the oldest's observation, action and truncation;
      ``reward`` = sum of ``gamma^k r_k`` over its episode's steps up to the n-th (or the
      first terminal one, or the one before a truncated one); ``next_observation`` the
      state after the last summed step; ``discount`` = that step's discount times
      ``gamma^(m-1)``.

    >>> import jax.numpy as jnp
    >>> from brax.training import types
    >>> def tr(r, d, s):  # reward, discount, next state (observations are 1-vectors)
    ...     x = jnp.array([[s - 1.0]])
    ...     return types.Transition(observation=x, action=x, reward=jnp.array([r]),
    ...         discount=jnp.array([d]), next_observation=jnp.array([[s]]),
    ...         extras={"state_extras": {"truncation": jnp.zeros(1)}, "policy_extras": {}})
    >>> import jax
    >>> w = jax.tree.map(lambda a, b: jnp.stack([a, b]), tr(1.0, 1.0, 1.0), tr(2.0, 1.0, 2.0))
    >>> out = n_step_transition(w, tr(4.0, 1.0, 3.0), 0.5)  # 1 + 0.5*2 + 0.25*4
    >>> float(out.reward[0]), float(out.discount[0]), float(out.next_observation[0, 0])
    (3.0, 0.25, 3.0)
    >>> out = n_step_transition(w, tr(4.0, 0.0, 3.0), 0.5)  # terminal at the third step
    >>> float(out.reward[0]), float(out.discount[0])
    (3.0, 0.0)
    """
    return _n_step_of(_stack(window, tr), discounting)


def _stack(window, tr):
    """``window`` with ``tr`` appended along its leading (time) axis."""
    return jax.tree.map(lambda w, x: jnp.concatenate([w, x[None]]), window, tr)


def _n_step_of(full: types.Transition, discounting: float) -> types.Transition:
    """:func:`n_step_transition` of the stacked n transitions ``full`` (oldest first)."""
    trunc = full.extras["state_extras"]["truncation"]
    reward, discount, next_obs = full.reward[0], full.discount[0], full.next_observation[0]
    alive = full.discount[0]  # 0 once the episode has ended (terminal or truncated)
    for k in range(1, full.reward.shape[0]):
        use = alive * (1.0 - trunc[k])
        g = discounting ** k
        reward = reward + use * g * full.reward[k]
        on = use > 0
        next_obs = jnp.where(on[..., None], full.next_observation[k], next_obs)
        discount = jnp.where(on, full.discount[k] * g, discount)
        alive = use * full.discount[k]
    return types.Transition(
        observation=full.observation[0], action=full.action[0], reward=reward,
        discount=discount, next_observation=next_obs,
        extras={"state_extras": {"truncation": trunc[0]}, "policy_extras": {}},
    )


# ----------------------------------------------------------------------------- program


class ReplayProgram(CompiledProgram):
    """The compiled pieces of an off-policy run (interface of ``PPOProgram``).

    A subclass gives ``make_networks(config, obs_size, action_size)`` and
    ``make_inference_fn(networks)`` (as static methods), :meth:`init_params` and
    :meth:`update`; it may extend :meth:`build` (SAC's losses) and override
    :meth:`behaviour_policy` (DDPG's exploration noise).

    Attributes:
      init, step, evaluate: compiled ``() -> state``, ``state -> (state, metrics)``,
        ``state -> eval metrics`` of every seed (leading seed axis).
      train_iteration, init_one: the per-seed pure functions (evaluation:
        ``CompiledProgram.eval_seeds``).
      replay_buffer: the Brax ``UniformSamplingQueue`` (one state per seed).
      mesh, state_sharding, abstract_state, compile_seconds: as ``PPOProgram``.
    """

    def build(self) -> None:
        """The networks, both optimisers and the replay buffer (a subclass extends it)."""
        c = self.config
        self.network = self.make_networks(c, self.obs_size, self.action_size)
        self.make_policy = self.make_inference_fn(self.network)
        self.policy_optimizer = parts.optimizer(c.agent.learning_rate, c.max_grad_norm)
        self.q_optimizer = parts.optimizer(c.agent.critic_learning_rate, c.max_grad_norm)
        dummy_obs = jnp.zeros((self.obs_size,))
        dummy = types.Transition(
            observation=dummy_obs,
            action=jnp.zeros((self.action_size,)),
            reward=jnp.zeros(()),
            discount=jnp.zeros(()),
            next_observation=dummy_obs,
            extras={"state_extras": {"truncation": jnp.zeros(())}, "policy_extras": {}},
        )
        self.replay_buffer = replay_buffers.UniformSamplingQueue(
            max_replay_size=c.agent.max_replay_size,
            dummy_data_sample=dummy,
            sample_batch_size=c.agent.batch_size * c.agent.grad_updates_per_step,
        )
        self._dummy = dummy

    make_networks: Callable = None  # staticmethod(config, obs_size, action_size) -> networks
    make_inference_fn: Callable = None  # staticmethod(networks) -> make_policy

    def behaviour_policy(self, normalizer, policy_params) -> Callable:
        """The policy that collects the transitions, ``(obs, key) -> (action, extras)``:
        the agent's stochastic policy (SAC's samples); DDPG adds its exploration noise."""
        return self.make_policy((normalizer, policy_params), deterministic=False)

    @abc.abstractmethod
    def init_params(self, policy, q) -> tuple[OffPolicyParams, OffPolicyOptState]:
        """One seed's parameters and optimiser states from freshly initialised networks."""

    @abc.abstractmethod
    def update(self, params, opt, normalizer, tr, key):
        """One gradient step on a minibatch ``tr``: ``-> (params, opt, {loss: scalar})``."""

    # -- per-seed pure functions
    def init_one(self, key: jax.Array) -> OffPolicyState:
        c = self.config
        k_pol, k_q, k_env, k_eval, k_train, k_buf = jax.random.split(key, 6)
        policy = self.network.policy_network.init(k_pol)
        q = self.network.q_network.init(k_q)
        params, opt = self.init_params(policy, q)
        return OffPolicyState(
            params=params,
            opt_state=opt,
            normalizer=parts.init_normalizer(self.obs_size),
            env_state=self.env.reset(jax.random.split(k_env, c.num_envs)),
            buffer=self.replay_buffer.init(k_buf),
            key=k_train,
            eval_key=k_eval,
            iteration=jnp.zeros((), jnp.int32),
            window=self._empty_window(),
        )

    def _empty_window(self) -> NStepWindow | None:
        if self.config.agent.n_step == 1:
            return None
        shape = (self.config.agent.n_step - 1, self.config.num_envs)
        return NStepWindow(
            transitions=jax.tree.map(lambda x: jnp.zeros(shape + x.shape, x.dtype), self._dummy),
            filled=jnp.zeros((), jnp.int32))

    def _insert(self, buffer, window: NStepWindow | None, tr):
        """Puts the actor step ``tr`` (one per env) in the buffer: as it is for one-step
        targets, else as the oldest transition's n-step one once ``window`` is full."""
        if window is None:
            return self.replay_buffer.insert(buffer, tr), None
        n = self.config.agent.n_step
        stacked = _stack(window.transitions, tr)  # the n transitions, oldest first
        out = _n_step_of(stacked, self.config.discounting)
        buffer = jax.lax.cond(window.filled >= n - 1, self.replay_buffer.insert,
                              lambda b, _: b, buffer, out)
        return buffer, NStepWindow(transitions=jax.tree.map(lambda x: x[1:], stacked),
                                   filled=jnp.minimum(window.filled + 1, n - 1))

    # gradient steps ---------------------------------------------------------------
    def _training_step(self, carry, _):
        c = self.config
        params, opt, normalizer, env_state, buffer, window, key = carry
        key, k_act, k_rand, k_sgd = jax.random.split(key, 4)
        warm = self.replay_buffer.size(buffer) < c.agent.min_replay_size
        learned = self.behaviour_policy(normalizer, params.policy)

        def policy(obs, k):
            a, extras = learned(obs, k)
            rand = jax.random.uniform(k_rand, a.shape, a.dtype, -1.0, 1.0)
            return jnp.where(warm, rand, a), extras

        env_state, tr = acting.actor_step(
            self.env, env_state, policy, k_act,
            extra_fields=("truncation", "episode_metrics", "episode_done"),
        )
        ep_done = tr.extras["state_extras"].pop("episode_done")
        ep_metrics = tr.extras["state_extras"].pop("episode_metrics")
        if c.normalize_observations:
            normalizer = running_statistics.update(normalizer, tr.observation)
        buffer, window = self._insert(buffer, window, tr)
        ready = self.replay_buffer.size(buffer) >= c.agent.min_replay_size
        buffer, batch = self.replay_buffer.sample(buffer)
        batch = jax.tree.map(
            lambda x: jnp.reshape(x, (c.agent.grad_updates_per_step, -1) + x.shape[1:]), batch)
        update = self.update

        def sgd(carry, tr):
            params, opt, key = carry
            key, k = jax.random.split(key)
            params, opt, m = update(params, opt, normalizer, tr, k)
            return (params, opt, key), m

        (new_params, new_opt, _), m = jax.lax.scan(sgd, (params, opt, k_sgd), batch)
        # Before ``min_replay_size`` transitions are stored nothing is learned.
        pick = lambda new, old: jax.tree.map(lambda a, b: jnp.where(ready, a, b), new, old)  # noqa: E731
        params, opt = pick(new_params, params), pick(new_opt, opt)
        m = {k: jnp.mean(v) for k, v in m.items()}
        stats = {
            "ready": ready.astype(jnp.float32),
            "episodes": jnp.sum(ep_done),
            "return_sum": jnp.sum(ep_metrics["sum_reward"] * ep_done),
            "success_sum": (jnp.sum(jnp.minimum(ep_metrics["success"], 1.0) * ep_done)
                            if "success" in ep_metrics else jnp.zeros(())),
        }
        return (params, opt, normalizer, env_state, buffer, window, key), (m, stats)

    def train_iteration(self, state: OffPolicyState):
        """``unroll_length`` training steps of one seed (see the module docstring)."""
        c = self.config
        key, k_steps = jax.random.split(state.key)
        carry = (state.params, state.opt_state, state.normalizer, state.env_state,
                 state.buffer, state.window, k_steps)
        (params, opt, normalizer, env_state, buffer, window, _), (m, st) = jax.lax.scan(
            self._training_step, carry, None, length=c.unroll_length)
        ready = st["ready"]
        n_ready = jnp.maximum(jnp.sum(ready), 1.0)
        n_done = jnp.sum(st["episodes"])
        denom = jnp.maximum(n_done, 1.0)
        metrics = {
            "train/episodes": n_done,
            "train/episode_return": jnp.sum(st["return_sum"]) / denom,
            "train/success_rate": jnp.sum(st["success_sum"]) / denom,
            "train/buffer_size": self.replay_buffer.size(buffer).astype(jnp.float32),
            "train/learning": ready[-1],
        }
        losses = {k: jnp.sum(v * ready) / n_ready for k, v in m.items()}
        metrics.update({f"loss/{k}": v for k, v in losses.items()})
        loss_ok = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v) | (ready == 0))
                                     for v in m.values()]))
        metrics["finite/loss"] = loss_ok
        metrics["finite/params"] = parts.all_finite(params)
        new_state = OffPolicyState(
            params=params, opt_state=opt, normalizer=normalizer, env_state=env_state,
            buffer=buffer, key=key, eval_key=state.eval_key, iteration=state.iteration + 1,
            window=window,
        )
        return new_state, metrics

    # compile / init / step / evaluate (eval_seeds): inherited from CompiledProgram
