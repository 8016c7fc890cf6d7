"""A layout curriculum for the workspace level: the training layouts widen from the local
ranges around the default layout to the whole workspace as the training success grows.

Turn it on with the env override ``curriculum`` (``make("A", "sa", randomize="workspace",
curriculum=True)``, or ``--env-param curriculum=True`` on the command line; a mapping sets
the rule's constants, e.g. ``curriculum={"threshold": 0.7}``).

The **level** ``l`` in [0, 1] is a traced scalar of each env's state
(``state.info["curriculum_level"]``, one value for all envs of a seed), so it is
checkpointed and resumed with the training state. It sets the range of the target draw
(:func:`mjxreward.envs.workspace.sample_workspace_layout`): at ``l = 0`` the target is
drawn within the local half-ranges (:data:`~mjxreward.envs.scene.TARGET_HALF_RANGE`)
around the default layout's target, with one obstacle; at ``l = 1`` it is the workspace
level's own distribution; between, each range of the shell radius, azimuth and height
widens linearly, and the largest obstacle count is ``1 + round(2 l)``.

Only the **training** episodes follow the level: the episodes drawn at an auto-reset
(Brax's ``AutoResetWrapper``). ``reset`` draws from the whole workspace, so the
deterministic evaluations and the held-out layouts measure the task itself.

**The rule** (:meth:`Curriculum.pace`, applied by the runner once per training iteration
to each seed's envs): every env counts the training episodes it finished, and their
successes, since the seed's last decision. Once the seed's envs together have finished
``min_episodes``, the success fraction of those episodes decides: at or above
``threshold`` the level rises by ``step`` (at most to 1); the counts then restart. The
level never falls.

**The floor** (optional, ``ramp_steps > 0``): the level is at least
``min(1, t / ramp_steps)`` after ``t`` env steps of the seed, so a seed whose training
success stalls below ``threshold`` still reaches the whole workspace by ``ramp_steps``
(docs/protocol.md, workspace stage 4). With ``ramp_steps = 0`` (the default) the level
follows the success rule alone, as before the floor existed.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple

import jax.numpy as jnp

#: The keys the curriculum adds to ``state.info`` (only when it is on, so states and
#: checkpoints of runs without it are unchanged).
INFO_KEYS = ("curriculum_level", "curriculum_episodes", "curriculum_successes", "curriculum_live")


class Curriculum(NamedTuple):
    """The constants of the level rule (module docstring). The defaults are a first
    choice, not tuned: docs/protocol.md says how a setting is chosen.

    Attributes:
      threshold: success fraction of a seed's finished training episodes, in [0, 1], at
        or above which the level rises.
      step: the level's rise, in (0, 1].
      min_episodes: finished episodes (over all of a seed's envs) a decision needs, >= 1.
      start: the level of the first training episodes, in [0, 1].
      ramp_steps: env steps per seed by which the floor ``min(1, t / ramp_steps)`` reaches
        the whole workspace, >= 0; 0: no floor.
    """

    threshold: float = 0.8
    step: float = 0.1
    min_episodes: int = 256
    start: float = 0.0
    ramp_steps: int = 0

    def init_info(self) -> dict:
        """The curriculum's entries of a fresh env state's ``info`` (per env)."""
        zero = jnp.zeros((), jnp.float32)
        return {"curriculum_level": jnp.asarray(self.start, jnp.float32),
                "curriculum_episodes": zero, "curriculum_successes": zero,
                "curriculum_live": zero}

    @staticmethod
    def count(info: Mapping[str, Any], fresh, last_success) -> dict:
        """``info``'s counts after one env step (per env, traceable).

        Args:
          info: the state's info before the step.
          fresh: whether the step starts an episode (the previous one has ended).
          last_success: the previous step's ``success`` metric, i.e. the outcome of the
            episode that ended, when ``fresh``.
        """
        ended = fresh & (info["curriculum_live"] > 0)  # the reset's first step ends nothing
        e = jnp.where(ended, 1.0, 0.0)
        return {**info, "curriculum_episodes": info["curriculum_episodes"] + e,
                "curriculum_successes": info["curriculum_successes"] + e * last_success,
                "curriculum_live": jnp.ones((), jnp.float32)}

    def pace(self, info: Mapping[str, Any], env_steps=0) -> dict:
        """One decision over a seed's envs (leaves of shape ``(num_envs,)``), traceable.

        ``env_steps`` is the seed's env steps so far (a scalar), for the floor.

        >>> import jax.numpy as jnp
        >>> c = Curriculum(threshold=0.5, step=0.25, min_episodes=4)
        >>> info = {"curriculum_level": jnp.zeros(2), "curriculum_episodes": jnp.array([2., 3.]),
        ...         "curriculum_successes": jnp.array([1., 2.]), "curriculum_live": jnp.ones(2)}
        >>> out = c.pace(info)   # 5 episodes >= 4, 3/5 successes >= 0.5: the level rises
        >>> out["curriculum_level"].tolist(), out["curriculum_episodes"].tolist()
        ([0.25, 0.25], [0.0, 0.0])
        >>> floor = Curriculum(min_episodes=4, ramp_steps=1000)   # 0/5 successes: no rise,
        >>> info = {**info, "curriculum_successes": jnp.zeros(2)}  # but 600 steps of 1000
        >>> c_out = floor.pace(info, env_steps=600)
        >>> [round(x, 3) for x in c_out["curriculum_level"].tolist()]
        [0.6, 0.6]
        """
        n = jnp.sum(info["curriculum_episodes"])
        s = jnp.sum(info["curriculum_successes"])
        decide = n >= self.min_episodes
        rise = decide & (s >= self.threshold * n)
        level = jnp.max(info["curriculum_level"])
        level = jnp.where(rise, jnp.minimum(level + self.step, 1.0), level)
        if self.ramp_steps:
            level = jnp.maximum(level, jnp.minimum(jnp.asarray(env_steps, jnp.float32) / self.ramp_steps, 1.0))
        keep = lambda x: jnp.where(decide, jnp.zeros_like(x), x)  # noqa: E731
        return {**info, "curriculum_level": jnp.full_like(info["curriculum_level"], level),
                "curriculum_episodes": keep(info["curriculum_episodes"]),
                "curriculum_successes": keep(info["curriculum_successes"])}


    def pace_state(self, env_state, env_steps=0):
        """:meth:`pace` on one seed's (batched) Brax env state, between training
        iterations: ``-> (env_state, {"curriculum_level": scalar})``. The env offers it to
        the runner as its ``between_iterations`` hook."""
        info = dict(env_state.info)
        info.update(self.pace({k: info[k] for k in INFO_KEYS}, env_steps))
        paced = env_state.replace(info=info)
        return paced, self.level_of(paced)

    @staticmethod
    def level_of(env_state) -> dict:
        """``{"curriculum_level": scalar}`` of one seed's (batched) env state: the level its
        training draws are at (the env's ``iteration_metrics`` hook)."""
        return {"curriculum_level": env_state.info["curriculum_level"][0]}


def parse_curriculum(value, randomize: str) -> Curriculum | None:
    """The env override ``curriculum`` as a :class:`Curriculum` (``None``: off).

    Args:
      value: False/None (off), True (the defaults) or a mapping of some of its fields.
      randomize: the env's layout mode; the curriculum needs ``"workspace"``.

    Raises:
      ValueError: a bad value, named with what is allowed.

    >>> parse_curriculum({"threshold": 0.7}, "workspace").threshold
    0.7
    """
    if value is None or value is False:
        return None
    if randomize != "workspace":
        raise ValueError(f"curriculum needs randomize='workspace' (it widens the workspace "
                         f"draws), got randomize={randomize!r}")
    if value is True:
        return Curriculum()
    if not isinstance(value, Mapping):
        raise ValueError(f"curriculum must be True, False or a mapping of {list(Curriculum._fields)}, "
                         f"got {value!r}")
    unknown = sorted(set(value) - set(Curriculum._fields))
    if unknown:
        raise ValueError(f"unknown curriculum field(s) {unknown}; allowed: {list(Curriculum._fields)}")
    c = Curriculum(**value)

    def real(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    checks = (("threshold", real(c.threshold) and 0 <= c.threshold <= 1, "a number in [0, 1]"),
              ("step", real(c.step) and 0 < c.step <= 1, "a number in (0, 1]"),
              ("min_episodes", isinstance(c.min_episodes, int) and not isinstance(c.min_episodes, bool)
               and c.min_episodes >= 1, "an integer >= 1"),
              ("start", real(c.start) and 0 <= c.start <= 1, "a number in [0, 1]"),
              ("ramp_steps", isinstance(c.ramp_steps, int) and not isinstance(c.ramp_steps, bool)
               and c.ramp_steps >= 0, "an integer >= 0 (0: no floor)"))
    for name, ok, allowed in checks:
        if not ok:
            raise ValueError(f"curriculum {name} must be {allowed}, got {getattr(c, name)!r}")
    return c


__all__ = ["Curriculum", "INFO_KEYS", "parse_curriculum"]
