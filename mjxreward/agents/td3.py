"""TD3 (Fujimoto et al. 2018), its own agent beside DDPG, on the shared replay program.

DDPG's deterministic actor ``tanh(MLP(obs))`` and Gaussian exploration noise, with the
three changes TD3 makes against a critic that overestimates (which the DDPG diagnosis in
docs/results.md measured):

* **twin critics**: two Q networks (one Brax ``make_q_network`` with ``n_critics=2``),
  both regressed on one target that takes the *smaller* of the two target critics;
* **target smoothing**: the target action is the target actor's plus
  ``clip(N(0, target_noise^2), -target_noise_clip, target_noise_clip)``, clipped to
  [-1, 1];
* **a delayed actor**: the actor and both target networks change on every
  ``policy_delay``-th critic step only (counted by the critic's Adam step count, which
  the checkpoint keeps); the actor ascends the first critic, ``-Q_1(s, mu(s))``.

Everything else (replay, n-step returns, normaliser, truncation masks, checkpoints) is the
replay program's, so ``mjxreward train --algorithm td3`` runs, resumes and evaluates as
DDPG does.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import optax

from mjxreward.agents import ddpg, replay
from mjxreward.runner.config import check_int, check_number
from mjxreward.runner.registry import Agent, register_agent

__all__ = ["TD3Program", "TD3Settings", "make_networks"]

#: DDPG's networks with two critics.
make_networks = functools.partial(ddpg.make_networks, n_critics=2)


def _critic_steps(q_opt_state) -> jax.Array:
    """How many critic updates have been applied (Adam's step count in the chain)."""
    return optax.tree_utils.tree_get(q_opt_state, "count")


class TD3Program(ddpg.DDPGProgram):
    """TD3: DDPG's program with twin critics, target smoothing and a delayed actor."""

    make_networks = staticmethod(make_networks)

    def target_value(self, normalizer, target_policy, target_q, next_obs, key) -> jax.Array:
        """The smaller target critic at the smoothed target action, ``(B,)``."""
        c, pi, qn = self.config, self.network.policy_network, self.network.q_network
        next_a = jnp.tanh(pi.apply(normalizer, target_policy, next_obs))
        eps = jnp.clip(c.agent.target_noise * jax.random.normal(key, next_a.shape, next_a.dtype),
                       -c.agent.target_noise_clip, c.agent.target_noise_clip)
        next_a = jnp.clip(next_a + eps, -1.0, 1.0)
        return jnp.min(qn.apply(normalizer, target_q, next_obs, next_a), axis=-1)

    def actor_step_now(self, opt) -> jax.Array:
        """On every ``policy_delay``-th critic step (counted before this one)."""
        return _critic_steps(opt.q) % self.config.agent.policy_delay == 0


@dataclasses.dataclass(frozen=True)
class TD3Settings(ddpg.DDPGSettings):
    """TD3's settings: DDPG's (noise 0.3, 3-step returns) and the three of its own, at the
    TD3 paper's values.

    Attributes:
      policy_delay: critic steps per actor (and target) step.
      target_noise: std of the Gaussian added to the target action.
      target_noise_clip: the bound of that noise.

    >>> TD3Settings().policy_delay
    2
    """

    policy_delay: int = 2
    target_noise: float = 0.2
    target_noise_clip: float = 0.5

    def validate(self, config) -> None:
        super().validate(config)
        check_int(self, "policy_delay", 1)
        check_number(self, "target_noise", allow_zero=True)
        check_number(self, "target_noise_clip")


# Not a paper row: DDPG's answer to its own overestimation (docs/protocol.md, "A DDPG that
# learns", lever 3, whose condition did not hold: not chosen there).
register_agent(Agent(
    name="td3", program=TD3Program, make_networks=make_networks,
    make_inference_fn=ddpg.make_inference_fn, settings=TD3Settings, replay=True,
    summary="TD3 (not a paper row): DDPG with twin critics"))
