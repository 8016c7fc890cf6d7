"""The scene registry: which names ``TrainConfig.scene`` accepts and how each builds its env.

The paper's scenes ``"A"`` and ``"B"`` are registered here; tests and new scenes add
theirs with :func:`register_scene`.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

from brax import envs as brax_envs

#: ``factory(reward, reward_overrides=dict, **env_overrides) -> brax.envs.Env``.
SceneFactory = Callable[..., brax_envs.Env]


def _make_paper_scene(scene: str) -> SceneFactory:
    def factory(reward: str, reward_overrides: Mapping[str, Any] | None = None, **env_overrides):
        from mjxreward.envs import arm  # lazy: the MJX import is slow

        # RewardParams fields go in as keyword overrides, so the scene's own defaults
        # (e.g. its sequence_length) stay for the fields not overridden.
        return arm.make(scene, reward, **dict(reward_overrides or {}), **env_overrides)

    return factory


_SCENES: dict[str, SceneFactory] = {"A": _make_paper_scene("A"), "B": _make_paper_scene("B")}


def register_scene(name: str, factory: SceneFactory) -> None:
    """Makes ``TrainConfig(scene=name)`` build its env with
    ``factory(reward, reward_overrides=dict, **env_overrides)`` (tests, new scenes).

    >>> from mjxreward.envs.toy import make_toy
    >>> register_scene("toy", make_toy)
    >>> "toy" in scenes()
    True
    """
    _SCENES[name] = factory


def scenes() -> tuple[str, ...]:
    """The scene names ``TrainConfig.scene`` accepts.

    >>> scenes()[:2]
    ('A', 'B')
    """
    return tuple(_SCENES)


def scene_factory(name: str) -> SceneFactory:
    """The factory registered as ``name``.

    Raises:
      ValueError: ``name`` is not registered (the message lists what is).
    """
    if name not in _SCENES:
        raise ValueError(f"unknown scene {name!r}; choose one of {sorted(_SCENES)}")
    return _SCENES[name]


def make_env(config: Any) -> brax_envs.Env:
    """The raw (unwrapped, unbatched) env of a ``TrainConfig`` (its ``scene``, ``reward``,
    ``reward_overrides`` and ``env_overrides``)."""
    factory = scene_factory(config.scene)
    try:
        return factory(
            config.reward, reward_overrides=dict(config.reward_overrides), **config.env_overrides
        )
    except TypeError as e:
        raise ValueError(
            f"scene {config.scene!r} rejected env_overrides {config.env_overrides!r}: {e}"
        ) from e
