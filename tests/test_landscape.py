"""The reward-landscape probes against the equations written out in numpy (an independent
route from the library's jax reward functions)."""

import math

import numpy as np
import pytest

from mjxreward.envs.scene import load_scene
from mjxreward.evidence import landscape
from mjxreward.rewards import RewardParams


def _numpy_position(e, scene, ell):
    p = RewardParams()
    lay = scene.default_layout
    d = np.maximum(np.linalg.norm(np.asarray(lay.obstacles) - e, axis=-1) - scene.obstacle_radii, 0) / ell
    t = np.linalg.norm(np.asarray(lay.target) - e) / ell
    gauss = -np.sum(np.exp(-d ** 2 / (2 * p.obstacle_sigma ** 2))) / math.sqrt(2 * math.pi)
    return gauss + max(0.0, d.min() ** 2 - t ** 2 - p.triplet_margin)


@pytest.mark.parametrize("name", ["A", "B"])
@pytest.mark.parametrize("ell", [1.0, "scene"])
def test_probes_equal_the_equations(name, ell):
    scene = load_scene(name)
    length = scene.length_scale if ell == "scene" else ell
    probes = landscape.position_probes(name, ell, steps=(0.1, 0.5))
    start, target = np.asarray(scene.home_ee, float), np.asarray(scene.default_layout.target, float)
    assert probes[0].position == pytest.approx(_numpy_position(start, scene, length), abs=1e-5)
    assert probes[1].position == pytest.approx(_numpy_position(target, scene, length), abs=1e-5)
    assert probes[0].target_distance == pytest.approx(0.359, abs=1e-3) and probes[1].target_distance == 0
    u = (target - start) / np.linalg.norm(target - start)
    assert probes[2].position == pytest.approx(_numpy_position(start + 0.1 * u, scene, length), abs=1e-5)
    # 0.5 m towards the target would pass it: no such probe; both away-probes are there.
    assert [p.label for p in probes[2:]] == ["towards the target, 0.1 m", "away from the obstacle, 0.1 m",
                                             "away from the obstacle, 0.5 m"]
    assert probes[-1].obstacle_distance > probes[0].obstacle_distance + 0.45


@pytest.mark.parametrize("name", ["A", "B"])
def test_coulomb_cosine_equals_the_field_by_hand(name):
    p, scene = RewardParams(), load_scene(name)
    e = np.asarray(scene.home_ee, float)
    lay = scene.default_layout
    t = np.asarray(lay.target, float) - e
    b = p.charge_ee * p.charge_target / np.linalg.norm(t) ** 2 * t / np.linalg.norm(t)
    for o, r in zip(np.asarray(lay.obstacles, float), scene.obstacle_radii):
        away = e - o
        b = b + p.charge_ee * p.charge_obstacle / (np.linalg.norm(away) - r) ** 2 * away / np.linalg.norm(away)
    want = b @ t / (np.linalg.norm(b) * np.linalg.norm(t))
    assert landscape.coulomb_cosine(name) == pytest.approx(want, abs=1e-5)


def test_report_and_bad_length_scale():
    text = landscape.landscape_report(["A"])
    assert text.startswith("Scene A (scene-scaled l = 0.359 m); cos(b, T - E) at the start = ")
    assert text.count("| away from the obstacle,") == len(landscape.STEPS)
    with pytest.raises(ValueError, match="length_scale must be a number > 0 .m. or 'scene', got 'auto'"):
        landscape.position_probes("A", "auto")
