"""What the dense terms pay, and where: the evidence behind the results' discussion.

The position term (eqs. 1-3) is evaluated with the library's own
:func:`~mjxreward.rewards.azimuth.position_reward` at probe points of a scene: the start,
the target, points on the straight line towards the target and on the line straight away
from the nearest obstacle. The Coulomb field of eqs. 4-5
(:func:`~mjxreward.rewards.azimuth.desired_direction`) is compared with the direction of
the target at the start. Probes move the end effector in Cartesian space alone: they say
what the reward pays at a place, not whether the arm can get there.

Run ``python -m mjxreward.evidence.landscape`` for the tables of ``docs/results.md``.
"""

from __future__ import annotations

import sys
from typing import NamedTuple, Sequence

import numpy as np

from mjxreward.envs.scene import load_scene
from mjxreward.rewards import RewardParams
from mjxreward.rewards.azimuth import desired_direction, position_reward

#: Distances along each probe line, m. The start is 0.359 m from the target in both scenes.
STEPS = (0.1, 0.2, 0.3, 0.5)


class Probe(NamedTuple):
    """One probe point.

    Attributes:
      label: where it is ("start", "target", "towards the target, 0.2 m", ...).
      target_distance: D_ET, m.
      obstacle_distance: the nearest obstacle's surface distance D_EO, m.
      position: R_location there, per step (eqs. 1-3).
    """

    label: str
    target_distance: float
    obstacle_distance: float
    position: float


def _scene_geometry(scene: str):
    s = load_scene(scene)
    lay = s.default_layout
    return (s, np.asarray(s.home_ee, np.float64), np.asarray(lay.target, np.float64),
            np.asarray(lay.obstacles, np.float64), np.asarray(s.obstacle_radii, np.float64))


def _length(scene_obj, length_scale) -> float:
    if length_scale == "scene":
        return float(scene_obj.length_scale)
    if not isinstance(length_scale, (int, float)) or length_scale <= 0:
        raise ValueError(f"length_scale must be a number > 0 (m) or 'scene', got {length_scale!r}")
    return float(length_scale)


def position_probes(scene: str = "A", length_scale: float | str = 1.0,
                    steps: Sequence[float] = STEPS) -> list[Probe]:
    """R_location at the start, at the target, and ``steps`` metres along the line towards
    the target (up to the target) and straight away from the nearest obstacle.

    Args:
      scene: a scene name ("A", "B").
      length_scale: l in m, or "scene" for the scene's own (docs/rewards.md).
      steps: distances along each line, m.

    Returns:
      The probes, in that order.

    >>> [p.label for p in position_probes("A", steps=(0.1,))]
    ['start', 'target', 'towards the target, 0.1 m', 'away from the obstacle, 0.1 m']
    """
    s, start, target, centres, radii = _scene_geometry(scene)
    params = RewardParams(length_scale=_length(s, length_scale))

    def probe(label, e):
        d_eo = np.linalg.norm(centres - e, axis=-1) - radii
        d_et = float(np.linalg.norm(target - e))
        value = float(position_reward(np.asarray(d_eo, np.float32), np.float32(d_et), params))
        return Probe(label, d_et, float(max(d_eo.min(), 0.0)), value)

    reach = np.linalg.norm(target - start)
    to_target = (target - start) / reach
    nearest = centres[np.argmin(np.linalg.norm(centres - start, axis=-1) - radii)]
    away = (start - nearest) / np.linalg.norm(start - nearest)
    out = [probe("start", start), probe("target", target)]
    out += [probe(f"towards the target, {x:g} m", start + x * to_target) for x in steps if x < reach]
    out += [probe(f"away from the obstacle, {x:g} m", start + x * away) for x in steps]
    return out


def coulomb_cosine(scene: str = "A") -> float:
    """cos of the angle between the Coulomb field b (eqs. 4-5) at the start and the
    direction of the target: +1 points at it, -1 straight away.

    >>> -1.0 <= coulomb_cosine("A") <= 1.0
    True
    """
    s, start, target, centres, radii = _scene_geometry(scene)
    d_eo = np.linalg.norm(centres - start, axis=-1) - radii
    b = np.asarray(desired_direction(start.astype(np.float32), target.astype(np.float32),
                                     centres.astype(np.float32), d_eo.astype(np.float32),
                                     RewardParams()), np.float64)
    t = target - start
    return float(b @ t / (np.linalg.norm(b) * np.linalg.norm(t)))


def landscape_report(scenes: Sequence[str] = ("A", "B")) -> str:
    """Markdown tables: R_location at the probes, as printed (l = 1 m) and scene-scaled,
    per scene, and the Coulomb cosine at the start."""
    lines = []
    for name in scenes:
        scaled = load_scene(name).length_scale
        printed, own = position_probes(name, 1.0), position_probes(name, "scene")
        lines += [f"Scene {name} (scene-scaled l = {scaled:.3f} m); cos(b, T - E) at the start "
                  f"= {coulomb_cosine(name):+.2f}", "",
                  "| probe | D_ET (m) | D_EO (m) | R_location, l = 1 m | R_location, scene-scaled |",
                  "|---|---|---|---|---|"]
        lines += [f"| {a.label} | {a.target_distance:.3f} | {a.obstacle_distance:.3f} | "
                  f"{a.position:+.3f} | {b.position:+.3f} |" for a, b in zip(printed, own)]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Prints :func:`landscape_report` for the scenes named (default A and B) and the
    provenance of the figures."""
    import json

    from mjxreward.runner.rundir import stamp

    args = list(sys.argv[1:] if argv is None else argv) or ["A", "B"]
    print(landscape_report(args))
    print(json.dumps(stamp("python -m mjxreward.evidence.landscape " + " ".join(args))))


if __name__ == "__main__":
    main()
