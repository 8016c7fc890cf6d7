"""Brax's SAC on the shared replay program (:mod:`mjxreward.agents.replay`); not a paper row.

``sac.networks.SACNetworks`` (tanh-normal policy, twin Q), ``sac.losses.make_losses``
(alpha, critic, actor losses with its automatic entropy temperature) and the Polyak target
critic, driven by the shared loop instead of Brax's ``sac.train`` (which owns its loop,
pmaps over devices instead of vmapping seeds, and can only restore policy parameters), so
multiple seeds, the full-state checkpoint and bit-identical resume work as for the other
algorithms. The temperature's Adam step is 3e-4, as in Brax's ``sac.train``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax
from brax.training import distribution, gradients, networks
from brax.training.acme import running_statistics
from brax.training.agents.sac import losses as sac_losses
from brax.training.agents.sac import networks as sac_networks

from mjxreward.agents import replay
from mjxreward.agents.replay import OffPolicyOptState, OffPolicyParams, ReplayProgram
from mjxreward.runner.registry import Agent, register_agent

__all__ = ["ALPHA_LEARNING_RATE", "SACProgram", "SACSettings", "make_inference_fn", "make_networks"]

#: Adam step of SAC's entropy temperature (Brax's ``sac.train`` value).
ALPHA_LEARNING_RATE = 3e-4


def make_networks(config, obs_size: int, action_size: int):
    """Brax's ``SACNetworks``: a tanh-normal policy and twin Q critics."""
    normalize = (
        running_statistics.normalize if config.normalize_observations else (lambda x, y: x)
    )
    dist = distribution.NormalTanhDistribution(event_size=action_size)
    policy = networks.make_policy_network(
        dist.param_size, obs_size, preprocess_observations_fn=normalize,
        hidden_layer_sizes=config.policy_hidden,
    )
    q = networks.make_q_network(
        obs_size, action_size, preprocess_observations_fn=normalize,
        hidden_layer_sizes=config.value_hidden, n_critics=2,
    )
    return sac_networks.SACNetworks(policy_network=policy, q_network=q,
                                    parametric_action_distribution=dist)


def make_inference_fn(nets):
    """``make_policy((normalizer, policy_params), deterministic=False)``: Brax's
    ``sac.networks.make_inference_fn`` (the mode when deterministic, else a sample)."""
    return sac_networks.make_inference_fn(nets)


class SACProgram(ReplayProgram):
    """SAC: the replay program with Brax's losses and a learned temperature."""

    make_networks = staticmethod(make_networks)
    make_inference_fn = staticmethod(make_inference_fn)

    def build(self) -> None:
        super().build()
        c = self.config
        self.alpha_optimizer = optax.adam(ALPHA_LEARNING_RATE)
        self._sac_losses = sac_losses.make_losses(
            sac_network=self.network, reward_scaling=c.reward_scaling,
            discounting=c.discounting, action_size=self.action_size,
        )

    def init_params(self, policy, q):
        log_alpha = jnp.zeros((), jnp.float32)
        params = OffPolicyParams(policy=policy, q=q, target_q=q, log_alpha=log_alpha)
        opt = OffPolicyOptState(policy=self.policy_optimizer.init(policy),
                                q=self.q_optimizer.init(q),
                                alpha=self.alpha_optimizer.init(log_alpha))
        return params, opt

    def update(self, params, opt, normalizer, tr, key):
        c = self.config
        alpha_loss_fn, critic_loss_fn, actor_loss_fn = self._sac_losses
        k_alpha, k_critic, k_actor = jax.random.split(key, 3)
        a_loss, log_alpha, a_opt = gradients.gradient_update_fn(
            alpha_loss_fn, self.alpha_optimizer, pmap_axis_name=None
        )(params.log_alpha, params.policy, normalizer, tr, k_alpha, optimizer_state=opt.alpha)
        alpha = jnp.exp(params.log_alpha)
        q_loss, q_params, q_opt = gradients.gradient_update_fn(
            critic_loss_fn, self.q_optimizer, pmap_axis_name=None
        )(params.q, params.policy, normalizer, params.target_q, alpha, tr, k_critic,
          optimizer_state=opt.q)
        pi_loss, pol_params, pi_opt = gradients.gradient_update_fn(
            actor_loss_fn, self.policy_optimizer, pmap_axis_name=None
        )(params.policy, normalizer, q_params, alpha, tr, k_actor, optimizer_state=opt.policy)
        new = params.replace(
            policy=pol_params, q=q_params, log_alpha=log_alpha,
            target_q=jax.tree.map(lambda t, x: t * (1.0 - c.agent.tau) + x * c.agent.tau,
                                  params.target_q, q_params),
        )
        return new, opt.replace(policy=pi_opt, q=q_opt, alpha=a_opt), {
            "critic_loss": q_loss, "actor_loss": pi_loss, "alpha_loss": a_loss,
            "alpha": jnp.exp(log_alpha)}


@dataclasses.dataclass(frozen=True)
class SACSettings(replay.ReplaySettings):
    """SAC's settings: the replay settings with their defaults (Brax's SAC's; it tunes its
    own entropy temperature, so it has no entropy setting).

    >>> SACSettings().critic_learning_rate
    0.0003
    """


# Brax's SAC: not a paper row, the stochastic modern variant.
register_agent(Agent(
    name="sac", program=SACProgram, make_networks=make_networks,
    make_inference_fn=make_inference_fn, settings=SACSettings, replay=True,
    summary="Brax's SAC (not a paper row)"))
