"""DDPG, the paper's third row, on the shared replay program (:mod:`mjxreward.agents.replay`).

Deterministic actor ``tanh(MLP(obs))``, one Q critic, target actor and target critic
updated by Polyak averaging (``tau``), Gaussian exploration noise (``exploration_noise``
std) on the action, clipped to [-1, 1]; critic loss ``0.5 (Q(s,a) - r - gamma d Q'(s',
mu'(s')))^2``, actor loss ``-Q(s, mu(s))`` (both written here, with optax Adam).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.training import gradients, networks
from brax.training.acme import running_statistics

from mjxreward.agents import replay
from mjxreward.agents.replay import OffPolicyOptState, OffPolicyParams, ReplayProgram
from mjxreward.runner.config import check_number
from mjxreward.runner.registry import Agent, register_agent

__all__ = ["DDPGNetworks", "DDPGProgram", "DDPGSettings", "make_inference_fn", "make_networks"]


@dataclasses.dataclass(frozen=True)
class DDPGNetworks:
    """Deterministic actor (``apply`` gives pre-tanh actions) and a single Q critic."""

    policy_network: networks.FeedForwardNetwork
    q_network: networks.FeedForwardNetwork


def make_networks(config, obs_size: int, action_size: int, n_critics: int = 1):
    """DDPG's networks: a deterministic actor and one Q critic (``n_critics`` for TD3's
    twins: one network whose output has a column per critic)."""
    normalize = (
        running_statistics.normalize if config.normalize_observations else (lambda x, y: x)
    )
    # Brax's policy MLP with ``param_size = action_size``: with the (default)
    # tanh_normal type it is a plain MLP; the tanh is applied by the callers.
    policy = networks.make_policy_network(
        action_size, obs_size, preprocess_observations_fn=normalize,
        hidden_layer_sizes=config.policy_hidden,
    )
    q = networks.make_q_network(
        obs_size, action_size, preprocess_observations_fn=normalize,
        hidden_layer_sizes=config.value_hidden, n_critics=n_critics,
    )
    return DDPGNetworks(policy_network=policy, q_network=q)


def make_inference_fn(nets: DDPGNetworks):
    """``make_policy((normalizer, policy_params), deterministic=False, noise=0.0)``:
    ``tanh(actor(obs))``, plus ``N(0, noise^2)`` clipped to [-1, 1] unless deterministic
    (a Brax-style ``policy(obs, key) -> (action, {})``)."""

    def make_policy(params, deterministic: bool = False, noise: float = 0.0):
        def policy(obs, key):
            action = jnp.tanh(nets.policy_network.apply(*params, obs))
            if not deterministic:
                action = jnp.clip(
                    action + noise * jax.random.normal(key, action.shape, action.dtype),
                    -1.0, 1.0,
                )
            return action, {}

        return policy

    return make_policy


class DDPGProgram(ReplayProgram):
    """DDPG: the replay program with a deterministic actor and target actor."""

    make_networks = staticmethod(make_networks)
    make_inference_fn = staticmethod(make_inference_fn)

    def behaviour_policy(self, normalizer, policy_params):
        """The actor plus ``N(0, exploration_noise^2)``, clipped to [-1, 1]."""
        return self.make_policy((normalizer, policy_params), noise=self.config.agent.exploration_noise)

    def init_params(self, policy, q):
        params = OffPolicyParams(policy=policy, q=q, target_q=q, target_policy=policy)
        opt = OffPolicyOptState(policy=self.policy_optimizer.init(policy),
                                q=self.q_optimizer.init(q))
        return params, opt

    def target_value(self, normalizer, target_policy, target_q, next_obs, key) -> jax.Array:
        """What the critic's target bootstraps from, ``(B,)``: ``Q'(s', mu'(s'))``."""
        del key
        pi, qn = self.network.policy_network, self.network.q_network
        next_a = jnp.tanh(pi.apply(normalizer, target_policy, next_obs))
        return qn.apply(normalizer, target_q, next_obs, next_a)[..., 0]

    def actor_step_now(self, opt) -> bool | jax.Array:
        """Whether this gradient step also moves the actor and the targets: always."""
        return True

    def update(self, params, opt, normalizer, tr, key):
        c, pi, qn = self.config, self.network.policy_network, self.network.q_network
        keep = 1.0 - tr.extras["state_extras"]["truncation"]

        def critic_loss(q_params, target_policy, target_q):
            q = qn.apply(normalizer, q_params, tr.observation, tr.action)  # (B, critics)
            next_v = self.target_value(normalizer, target_policy, target_q,
                                       tr.next_observation, key)
            target = jax.lax.stop_gradient(
                tr.reward * c.reward_scaling + tr.discount * c.discounting * next_v)
            err = (q - target[:, None]) * keep[:, None]
            return 0.5 * jnp.sum(jnp.mean(jnp.square(err), axis=0))  # summed over critics

        def actor_loss(policy_params, q_params):  # the first critic's
            a = jnp.tanh(pi.apply(normalizer, policy_params, tr.observation))
            return -jnp.mean(qn.apply(normalizer, q_params, tr.observation, a)[..., 0])

        now = self.actor_step_now(opt)
        q_loss, q_params, q_opt = gradients.gradient_update_fn(
            critic_loss, self.q_optimizer, pmap_axis_name=None
        )(params.q, params.target_policy, params.target_q, optimizer_state=opt.q)
        pi_loss, pol_params, pi_opt = gradients.gradient_update_fn(
            actor_loss, self.policy_optimizer, pmap_axis_name=None
        )(params.policy, q_params, optimizer_state=opt.policy)
        polyak = lambda t, x: t * (1.0 - c.agent.tau) + x * c.agent.tau  # noqa: E731

        def when_now(new, old):
            if now is True:
                return new
            return jax.tree.map(lambda a, b: jnp.where(now, a, b), new, old)

        new = params.replace(
            q=q_params,
            policy=when_now(pol_params, params.policy),
            target_q=when_now(jax.tree.map(polyak, params.target_q, q_params), params.target_q),
            target_policy=when_now(jax.tree.map(polyak, params.target_policy, pol_params),
                                   params.target_policy),
        )
        new_opt = opt.replace(policy=when_now(pi_opt, opt.policy), q=q_opt)
        return new, new_opt, {"critic_loss": q_loss, "actor_loss": pi_loss}


@dataclasses.dataclass(frozen=True)
class DDPGSettings(replay.ReplaySettings):
    """DDPG's settings (the paper's third row): the replay settings and its exploration
    noise. Noise 0.3 and 3-step returns were chosen on tuning seeds (docs/protocol.md, "A
    DDPG that learns"); the paper-era preset had 0.1 and one-step targets (pass them to
    train it).

    Attributes:
      exploration_noise: std of the Gaussian added to the action (then clipped to [-1, 1]).

    >>> DDPGSettings().exploration_noise, DDPGSettings().n_step
    (0.3, 3)
    """

    learning_rate: float = 1e-4
    critic_learning_rate: float = 1e-3
    n_step: int = 3
    exploration_noise: float = 0.3

    def validate(self, config) -> None:
        super().validate(config)
        check_number(self, "exploration_noise", allow_zero=True)


# Paper row "DDPG": replay buffer, Polyak targets, Gaussian noise. learning_rate is the
# actor's Adam step, critic_learning_rate the critic's.
register_agent(Agent(
    name="ddpg", program=DDPGProgram, make_networks=make_networks,
    make_inference_fn=make_inference_fn, settings=DDPGSettings, replay=True,
    summary="DDPG, the paper's third row"))
