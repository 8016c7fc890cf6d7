"""A population of PPO settings in one compiled program, on the toy task (no physics)."""

import jax
import numpy as np
import pytest

from mjxreward import runner
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy

register_scene("toy", make_toy)

BASE = dict(scene="toy", reward="position", algorithm="ppo", seeds=2, num_envs=16,
            unroll_length=8, num_minibatches=2, num_epochs=2, policy_hidden=(16,),
            value_hidden=(16,), episode_length=30, eval_interval=2, eval_episodes=8,
            timesteps=16 * 8 * 2)
POP = {"learning_rate": [3e-4, 3e-3], "entropy_cost": [0.0, 0.01]}


def test_each_member_trains_as_its_own_run_would_in_one_program():
    cfg = runner.TrainConfig(**BASE, population=POP)
    assert cfg.runs == 8 and cfg.members()[1] == {"learning_rate": 3e-4, "entropy_cost": 0.01}
    programs = len(runner.program._PROGRAM_CACHE)
    pop = runner.train(cfg, verbose=False)
    assert len(runner.program._PROGRAM_CACHE) == programs + 1  # one program, all members
    rows = [r for r in pop.history if r["iteration"] == 2]
    assert [(r["member"], r["seed"]) for r in rows] == [(m, s) for m in range(4) for s in (0, 1)]
    assert rows[3]["hp/entropy_cost"] == 0.01 and rows[3]["hp/learning_rate"] == pytest.approx(3e-4)
    leaves = jax.tree.leaves(pop.params.policy)
    # Member 3 (lr 3e-3, entropy 0.01), seed 1, against the same settings trained alone.
    alone = runner.train(runner.TrainConfig(**{**BASE, "learning_rate": 3e-3, "entropy_cost": 0.01}),
                         verbose=False)
    for a, b in zip(leaves, jax.tree.leaves(alone.params.policy)):
        np.testing.assert_allclose(a[7], b[1], rtol=2e-4, atol=2e-5)
    # Different settings, different parameters: the members really differ.
    assert not np.allclose(leaves[0][0], leaves[0][6])
    # The same seed keys for every member: their first evaluations are identical.
    first = {(r["member"], r["seed"]): r["return"] for r in pop.history if r["iteration"] == 0}
    assert first[(0, 1)] == first[(3, 1)]


@pytest.mark.parametrize("population, match", [
    ({"num_epochs": [1, 2]}, "population field 'num_epochs' cannot vary per run"),
    ({"learning_rate": []}, "population learning_rate must be a non-empty list"),
    ({"learning_rate": [1e-3, -1.0]}, "learning_rate must be a finite number > 0, got -1.0"),
    ({"discounting": [0.9, 1.5]}, "discounting must be a finite number > 0 and <= 1.0, got 1.5"),
    ({}, "population must be a non-empty"),
])
def test_a_bad_population_is_refused_before_compiling(population, match):
    with pytest.raises(ValueError, match=match):
        runner.TrainConfig(**BASE, population=population)
    with pytest.raises(ValueError, match="population is not a setting of algorithm 'ddpg'"):
        runner.TrainConfig(scene="toy", algorithm="ddpg", population={"learning_rate": [1e-3]})
