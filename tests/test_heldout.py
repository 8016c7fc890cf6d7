"""The two held-out sets: the tuning stages' set (HELDOUT_SEED) and the fresh one
(FRESH_SEED), drawn alike, each reproducible, and sharing no layout."""

import numpy as np
import pytest

from mjxreward.envs import load_scene
from mjxreward.envs import workspace as W
from mjxreward.envs.heldout import (FRESH_SEED, HELDOUT_SEED, LAYOUT_SETS, heldout_for,
                                    heldout_layouts, heldout_workspace_layouts, layout_set_seed)

WORKSPACE = {"randomize": "workspace"}


def test_the_two_sets_have_their_own_documented_seeds():
    assert LAYOUT_SETS == {"heldout": 20_191_114, "fresh": 20_261_218}
    assert (HELDOUT_SEED, FRESH_SEED) == (20_191_114, 20_261_218)
    with pytest.raises(ValueError, match=r"^unknown held-out layout set 'tuning'; choose one of "
                                         r"\['heldout', 'fresh'\]$"):
        heldout_for("A", {}, 3, layouts="tuning")
    with pytest.raises(ValueError, match="unknown held-out layout set None"):
        layout_set_seed(None)


@pytest.mark.parametrize("name", ["A", "B"])
def test_a_scenes_fresh_set_is_reproducible_valid_and_shares_no_layout_with_the_heldout_set(name):
    fresh = heldout_for(name, {}, 300, layouts="fresh")
    again = heldout_layouts(name, 300, seed=FRESH_SEED)
    np.testing.assert_array_equal(fresh.target, again.target)
    np.testing.assert_array_equal(fresh.obstacles, again.obstacles)
    small = heldout_for(name, {}, 17, layouts="fresh")  # a prefix stream, as the held-out one
    np.testing.assert_array_equal(small.target, fresh.target[:17])
    held = heldout_for(name, {}, 300)
    np.testing.assert_array_equal(held.target, heldout_layouts(name, 300).target)
    assert fresh.obstacles.shape == held.obstacles.shape  # the scene's obstacle count, in both
    gap = np.linalg.norm(fresh.target[:, None] - held.target[None], axis=-1).min()
    assert gap > 1e-5  # continuous draws: no shared target
    bad = load_scene(name).layout_violations(fresh)
    assert not (bad["target_in_obstacle"] | bad["target_out_of_reach"] | bad["obstacle_on_arm"]).any()
    # Pinned (NumPy's PCG64 is the same everywhere): a change of the stream or of the
    # layout rules would move the fresh benchmark.
    np.testing.assert_allclose(fresh.target[0], [0.6568045, 0.28817087, 0.16565593], atol=1e-6)


def test_the_workspace_fresh_set_has_the_same_counts_is_valid_and_shares_no_layout():
    fresh = heldout_for("A", WORKSPACE, 300, layouts="fresh")
    again = heldout_workspace_layouts(30, seed=FRESH_SEED)
    for a, b in zip(fresh, again):
        np.testing.assert_array_equal(a[:30], b)
    held = heldout_for("A", WORKSPACE, 300)
    # 1 + i % 3 obstacles in both: 100 layouts of each count here, 1,000 at the default 3,000.
    assert fresh.active.sum(-1).tolist() == held.active.sum(-1).tolist() == [1, 2, 3] * 100
    assert fresh.found.all()
    assert not any(np.any(v) for v in W.workspace_violations(load_scene("A", W.WORKSPACE_XML),
                                                               fresh).values())
    assert np.linalg.norm(fresh.target[:, None] - held.target[None], axis=-1).min() > 1e-5
    # Pinned (threefry gives the same bits on every platform).
    np.testing.assert_allclose(fresh.target[0], [0.17426325, 0.57381171, 0.20246249], atol=1e-6)
