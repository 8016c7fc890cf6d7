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

import functools

import jax
import jax.numpy as jnp
import optax

from mjxreward.agents import ddpg, replay
from mjxreward.runner.config import check_int, check_number
from mjxreward.runner.registry import Agent, register_agent

__all__ = ["TD3Program", "make_networks"]

#: TD3's settings of its own (TrainConfig fields).
OWN_FIELDS = ("policy_delay", "target_noise", "target_noise_clip")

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
        eps = jnp.clip(c.target_noise * jax.random.normal(key, next_a.shape, next_a.dtype),
                       -c.target_noise_clip, c.target_noise_clip)
        next_a = jnp.clip(next_a + eps, -1.0, 1.0)
        return jnp.min(qn.apply(normalizer, target_q, next_obs, next_a), axis=-1)

    def actor_step_now(self, opt) -> jax.Array:
        """On every ``policy_delay``-th critic step (counted before this one)."""
        return _critic_steps(opt.q) % self.config.policy_delay == 0


def validate(config) -> None:
    ddpg.validate(config)
    check_int(config, "policy_delay", 1)
    check_number(config, "target_noise", allow_zero=True)
    check_number(config, "target_noise_clip")


# Not a paper row: DDPG's answer to its own overestimation (docs/protocol.md, "A DDPG that
# learns", lever 3, whose condition did not hold: not chosen there). The preset is DDPG's
# (noise 0.3, 3-step returns) with the TD3 paper's own settings (delay 2, target noise 0.2
# clipped at 0.5).
register_agent(Agent(
    name="td3", program=TD3Program, make_networks=make_networks,
    make_inference_fn=ddpg.make_inference_fn,
    fields=replay.FIELDS + ("exploration_noise",) + OWN_FIELDS,
    validate=validate, replay=True, summary="TD3 (not a paper row): DDPG with twin critics",
    preset=dict(learning_rate=1e-4, critic_learning_rate=1e-3, batch_size=256,
                max_replay_size=2**18, min_replay_size=8192, tau=0.005, exploration_noise=0.3,
                grad_updates_per_step=32, n_step=3, policy_delay=2, target_noise=0.2,
                target_noise_clip=0.5)))
