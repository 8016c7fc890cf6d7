"""PPO (the paper's DPPO row) and its A2C preset (the paper's A3C row) as one program.

Brax's own parts (``ppo_networks.make_ppo_networks``/``make_inference_fn``,
``ppo_losses.compute_ppo_loss`` with its GAE, ``acting.generate_unroll``,
``running_statistics`` and optax) are composed into a pure per-seed
``train_iteration(state) -> (state, metrics)`` and its all-seed form ``train_seeds`` (one
env batch for every seed's unroll), which :class:`CompiledProgram` shards and compiles.
The two algorithms differ only in their presets, registered at the end of this module:

* ``"ppo"`` serves the paper's **DPPO** row (distributed PPO): many parallel envs feed one
  learner, clipped surrogate objective, several epochs of minibatch SGD per batch.
  DPPO's "distributed" part is exactly what the env batch (and devices) give here.
* ``"a2c"`` serves the paper's **A3C** row. A3C's asynchronous workers are replaced by the
  synchronous advantage actor-critic (A2C), which the A3C literature found to match it: one
  gradient step per batch (1 epoch, 1 minibatch), no clipping (epsilon 1e9, so the ratio
  is never clipped; with one on-policy step the surrogate's gradient is the policy
  gradient), n-step returns bootstrapped by the critic (GAE lambda = 1), no advantage
  normalisation, and a larger learning rate.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from brax import envs as brax_envs
from brax.training import acting
from brax.training.acme import running_statistics
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from flax import struct

from mjxreward.agents import parts
from mjxreward.runner.config import (AgentSettings, TrainConfig, check_bool, check_int,
                                     check_number, need)
from mjxreward.runner.program import CompiledProgram, flat_layout, seed_batched_policy, seed_keys
from mjxreward.runner.registry import Agent, register_agent

#: The env info fields every unroll keeps (truncation for GAE; episode ends and metrics).
_UNROLL_FIELDS = ("truncation", "episode_metrics", "episode_done")


@struct.dataclass
class TrainState:
    """The complete training state of one seed (leading seed axis when vmapped)."""

    params: ppo_losses.PPONetworkParams
    opt_state: Any
    normalizer: running_statistics.RunningStatisticsState
    env_state: brax_envs.State
    key: jax.Array
    eval_key: jax.Array
    iteration: jax.Array  # completed iterations (int32)
    # A population member's settings, {field: scalar}; None without a population (so the
    # state, and checkpoints, are as before populations existed).
    hparams: Any = None


#: The settings a population may vary (traced per run; the others stay static).
POPULATION_FIELDS = ("learning_rate", "entropy_cost", "clipping_epsilon", "discounting",
                     "gae_lambda")


def make_networks(config: TrainConfig, obs_size: int, action_size: int):
    """Brax's ``PPONetworks`` for ``config`` (observation normaliser inside)."""
    normalize = (
        running_statistics.normalize if config.normalize_observations else (lambda x, y: x)
    )
    return ppo_networks.make_ppo_networks(
        obs_size,
        action_size,
        preprocess_observations_fn=normalize,
        policy_hidden_layer_sizes=config.policy_hidden,
        value_hidden_layer_sizes=config.value_hidden,
    )


class PPOProgram(CompiledProgram):
    """The compiled pieces of a run: per-seed functions, their all-seed forms, sharded and jitted.

    Attributes:
      init: ``() -> TrainState`` with a leading seed axis (compiled).
      step: ``TrainState -> (TrainState, metrics)``, one iteration of every seed.
      evaluate: ``TrainState -> metrics``, deterministic evaluation of every seed.
      train_iteration, init_one: the per-seed pure functions; ``train_seeds`` and
        ``CompiledProgram.eval_seeds``: every seed at once (what ``step``/``evaluate`` run).
      mesh, state_sharding: the device layout.
      compile_seconds: time spent compiling ``step`` (and ``evaluate``).
    """

    def build(self) -> None:
        c = self.config
        self.network = make_networks(c, self.obs_size, self.action_size)
        self.make_policy = ppo_networks.make_inference_fn(self.network)
        self.population = dict(c.agent.population or {})
        # A learning rate that varies per run scales Adam's direction by the run's own
        # step size (see parts.optimizer).
        self.optimizer = parts.optimizer(
            None if "learning_rate" in self.population else c.agent.learning_rate, c.max_grad_norm)

    def init_inputs(self) -> tuple:
        """The seeds' keys and, with a population, each run's settings ``{field: (runs,)}``."""
        keys = seed_keys(self.config)
        if not self.population:
            return (keys,)
        c, members = self.config, self.config.members()
        table = {k: jnp.asarray([float(members[r // c.seeds][k]) for r in range(c.runs)],
                                jnp.float32) for k in self.population}
        return keys, table

    def _hp(self, state: TrainState, name: str):
        """The run's value of setting ``name``: its member's, else the config's."""
        if state.hparams is not None and name in state.hparams:
            return state.hparams[name]
        return getattr(self.config, name)

    # -- per-seed pure functions
    def init_one(self, key: jax.Array, hparams=None) -> TrainState:
        c = self.config
        k_pol, k_val, k_env, k_eval, k_train = jax.random.split(key, 5)
        params = ppo_losses.PPONetworkParams(
            policy=self.network.policy_network.init(k_pol),
            value=self.network.value_network.init(k_val),
        )
        normalizer = parts.init_normalizer(self.obs_size)
        env_state = self.env.reset(jax.random.split(k_env, c.num_envs))
        return TrainState(
            params=params,
            opt_state=self.optimizer.init(params),
            normalizer=normalizer,
            env_state=env_state,
            key=k_train,
            eval_key=k_eval,
            iteration=jnp.zeros((), jnp.int32),
            hparams=hparams,
        )

    def train_iteration(self, state: TrainState) -> tuple[TrainState, dict]:
        """One PPO/A2C iteration of one seed: unroll, update normaliser, epochs of SGD.

        The compiled program runs :meth:`train_seeds`, which gives every seed the same
        result; this per-seed form is its reference.
        """
        key, k_unroll, k_sgd = jax.random.split(state.key, 3)
        policy = self.make_policy((state.normalizer, state.params.policy))
        env_state, data = acting.generate_unroll(
            self.env, state.env_state, policy, k_unroll, self.config.unroll_length,
            extra_fields=_UNROLL_FIELDS,
        )
        return self._update(state, key, k_sgd, env_state, data)

    def train_seeds(self, state: TrainState) -> tuple[TrainState, dict]:
        """One iteration of every seed of a stacked state (leading seed axis ``S``).

        The unroll steps the envs of all seeds as **one** batch of ``S * num_envs`` and
        vmaps only the policies over seeds; the update is vmapped per seed. Under a seed
        vmap of the per-seed unroll, JAX would batch the traced MJX step a second time
        (``python -m mjxreward.bench trace`` prints the cost).
        """
        c = self.config
        seeds, envs = c.runs, c.num_envs
        keys = jax.vmap(lambda k: jax.random.split(k, 3))(state.key)
        lay = flat_layout(self.mesh, seeds, envs)  # each device's envs stay one block
        policy = seed_batched_policy(self.make_policy, (state.normalizer, state.params.policy),
                                     seeds, envs, lay)

        def step(carry, _):
            env_state, seed_keys = carry
            now_next = jax.vmap(jax.random.split)(seed_keys)  # as generate_unroll, per seed
            env_state, transition = acting.actor_step(
                self.env, env_state, policy, now_next[:, 0], extra_fields=_UNROLL_FIELDS)
            return (env_state, now_next[:, 1]), transition

        (env_state, _), data = jax.lax.scan(
            step, (jax.tree.map(lay.flat, state.env_state), keys[:, 1]), None, length=c.unroll_length)
        env_state = jax.tree.map(lay.per_seed, env_state)
        # [T, S * E, ...] -> [S, T, E, ...]: each seed's unroll as generate_unroll returns it.
        data = jax.tree.map(lambda x: jnp.moveaxis(jax.vmap(lay.per_seed)(x), 1, 0), data)
        return jax.vmap(self._update)(state, keys[:, 0], keys[:, 2], env_state, data)

    def _update(self, state: TrainState, key, k_sgd, env_state, data) -> tuple[TrainState, dict]:
        """One seed's update from its unroll ``data`` ([T, E, ...]): normaliser, SGD epochs."""
        c = self.config
        # [T, E, ...] -> [E, T, ...] as compute_ppo_loss expects.
        data = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), data)
        ep_done = data.extras["state_extras"].pop("episode_done")
        ep_metrics = data.extras["state_extras"].pop("episode_metrics")
        n_done = jnp.sum(ep_done)
        denom = jnp.maximum(n_done, 1.0)
        metrics = {
            "train/episodes": n_done,
            "train/episode_return": jnp.sum(ep_metrics["sum_reward"] * ep_done) / denom,
        }
        if "success" in ep_metrics:
            metrics["train/success_rate"] = (
                jnp.sum(jnp.minimum(ep_metrics["success"], 1.0) * ep_done) / denom
            )
        normalizer = state.normalizer
        if c.normalize_observations:
            normalizer = running_statistics.update(normalizer, data.observation)

        # One loss for every run: a population member's settings are traced values, the
        # others the config's floats.
        loss_fn = functools.partial(
            ppo_losses.compute_ppo_loss, ppo_network=self.network,
            entropy_cost=self._hp(state, "entropy_cost"),
            discounting=self._hp(state, "discounting"), reward_scaling=c.reward_scaling,
            gae_lambda=self._hp(state, "gae_lambda"),
            clipping_epsilon=self._hp(state, "clipping_epsilon"),
            normalize_advantage=c.agent.normalize_advantage)

        def minibatch_step(carry, mb):
            opt_state, params, key = carry
            key, k_loss = jax.random.split(key)
            (_, m), grads = jax.value_and_grad(loss_fn, has_aux=True)(
                params, normalizer, mb, k_loss
            )
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            if "learning_rate" in self.population:
                lr = state.hparams["learning_rate"]
                updates = jax.tree.map(lambda u: -lr * u, updates)
            params = optax.apply_updates(params, updates)
            m["grad_norm"] = optax.tree.norm(grads)
            return (opt_state, params, key), m

        def epoch(carry, _):
            opt_state, params, key = carry
            key, k_perm, k_grad = jax.random.split(key, 3)
            shuffled = jax.tree.map(
                lambda x: jnp.reshape(
                    jax.random.permutation(k_perm, x), (c.agent.num_minibatches, -1) + x.shape[1:]
                ),
                data,
            )
            (opt_state, params, _), m = jax.lax.scan(
                minibatch_step, (opt_state, params, k_grad), shuffled
            )
            return (opt_state, params, key), m

        (opt_state, params, _), m = jax.lax.scan(
            epoch, (state.opt_state, state.params, k_sgd), None, length=c.agent.num_epochs
        )
        loss_finite = jnp.all(jnp.isfinite(m["total_loss"]))
        params_finite = parts.all_finite(params)
        metrics.update({f"loss/{k}": jnp.mean(v) for k, v in m.items()})
        metrics["finite/loss"] = loss_finite
        metrics["finite/params"] = params_finite
        new_state = TrainState(
            params=params,
            opt_state=opt_state,
            normalizer=normalizer,
            env_state=env_state,
            key=key,
            eval_key=state.eval_key,
            iteration=state.iteration + 1,
            hparams=state.hparams,
        )
        return new_state, metrics


@dataclasses.dataclass(frozen=True)
class PPOSettings(AgentSettings):
    """PPO's settings (the paper's DPPO row); the defaults are its preset.

    Attributes:
      learning_rate: Adam step size.
      entropy_cost: weight of the entropy bonus.
      num_minibatches: minibatches per epoch; must divide num_envs.
      num_epochs: passes over each batch.
      gae_lambda: GAE lambda (1 gives n-step returns).
      clipping_epsilon: the ratio clip (1e9: no clipping).
      normalize_advantage: standardise advantages per minibatch.
      population: settings trained side by side in the same compiled program,
        ``{field: [values]}`` over ``learning_rate``, ``entropy_cost``,
        ``clipping_epsilon``, ``discounting``, ``gae_lambda``; the members are the
        Cartesian product (in the order given), each trained on the run's ``seeds``
        seeds (the same keys for every member). ``None``: one member, the fields' own
        values. ``runs`` = members x seeds is the program's leading axis.

    >>> PPOSettings().num_epochs, A2CSettings().num_epochs
    (4, 1)
    """

    # One minibatch (four epochs over the whole batch), not four: docs/protocol.md, "Why
    # PPO parks in scene B where A2C does not", stage 1 (2026-12-23): of the six settings in
    # which PPO and A2C differ, only minibatches 4 -> 1 converged on 4 of 4 scene-B tuning
    # seeds (the four-minibatch preset: 2 of 4). Runs before that date were trained with
    # four (their config.json says so).
    learning_rate: float = 3e-4
    entropy_cost: float = 1e-3
    num_minibatches: int = 1
    num_epochs: int = 4
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.2
    normalize_advantage: bool = True
    population: dict[str, Any] | None = None

    def validate(self, config: TrainConfig) -> None:
        """The on-policy settings' checks (``ValueError`` naming the bad value)."""
        check_number(self, "learning_rate")
        check_number(self, "entropy_cost", allow_zero=True)
        check_int(self, "num_minibatches", 1)
        check_int(self, "num_epochs", 1)
        need(config.num_envs % self.num_minibatches == 0,
             f"num_envs ({config.num_envs}) must be divisible by num_minibatches "
             f"({self.num_minibatches})")
        check_number(self, "gae_lambda", allow_zero=True, upper=1.0)
        check_number(self, "clipping_epsilon")
        check_bool(self, "normalize_advantage")
        if self.population is not None:
            _check_population(config)


@dataclasses.dataclass(frozen=True)
class A2CSettings(PPOSettings):
    """A2C's settings (the paper's A3C row, as synchronous A2C): PPO's fields with one
    gradient step per batch (1 epoch, 1 minibatch), no clipping, n-step returns (GAE
    lambda 1), no advantage normalisation and a larger learning rate."""

    learning_rate: float = 1e-3
    num_epochs: int = 1
    gae_lambda: float = 1.0
    clipping_epsilon: float = 1e9
    normalize_advantage: bool = False


def _check_population(config: TrainConfig) -> None:
    pop = config.agent.population
    need(isinstance(pop, dict) and len(pop) > 0,
         f"population must be a non-empty {{field: [values]}} table, got {pop!r}")
    for name, values in pop.items():
        need(name in POPULATION_FIELDS, f"population field {name!r} cannot vary per run; "
             f"choose from {list(POPULATION_FIELDS)}")
        need(isinstance(values, list) and len(values) > 0,
             f"population {name} must be a non-empty list of values, got {values!r}")
        for v in values:  # each value must pass the field's own check
            check_number(_Field(name, v), name, allow_zero=name in ("entropy_cost", "gae_lambda"),
                         upper=1.0 if name in ("discounting", "gae_lambda") else None)
    if "discounting" in pop and config.reward.endswith("_pbrs"):
        need(False, "population cannot vary discounting with a potential-based reward "
             f"({config.reward!r}): its shaping_discount must equal the learner's gamma")


class _Field:
    """One value dressed as a config, for the field checks."""

    def __init__(self, name, value):
        setattr(self, name, value)


_COMMON = dict(program=PPOProgram, make_networks=make_networks,
               make_inference_fn=ppo_networks.make_inference_fn)
# Paper row "DPPO": clipped surrogate, several epochs per batch (PPOSettings says why one
# minibatch).
register_agent(Agent(name="ppo", **_COMMON, settings=PPOSettings,
                     summary="PPO, the paper's DPPO row"))
# Paper row "A3C", as synchronous A2C: one step per batch, no clipping, n-step returns.
register_agent(Agent(name="a2c", **_COMMON, settings=A2CSettings,
                     summary="synchronous A2C, the paper's A3C row"))
