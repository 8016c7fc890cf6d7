"""The workspace-wide layout sampler: its distributions and every rejection rule."""

import jax
import numpy as np
import pytest

from mjxreward.envs import load_scene
from mjxreward.envs import workspace as W
from mjxreward.envs.scene import point_segment_distance


@pytest.fixture(scope="module")
def draws():
    s = load_scene("A")
    keys = jax.random.split(jax.random.PRNGKey(7), 2048)
    lay = jax.jit(jax.vmap(lambda k: W.sample_workspace_layout(s, k)))(keys)
    return s, jax.tree.map(np.asarray, lay)


def test_almost_every_draw_finds_a_valid_layout(draws):
    _, lay = draws
    assert lay.found.mean() >= 0.99


def test_valid_draws_obey_every_rule(draws):
    s, lay = draws
    ok = lay.found
    bad = jax.tree.map(np.asarray, W.workspace_violations(s, lay))
    for rule, flags in bad.items():
        assert not flags[ok].any(), rule
    # By hand: the target's surface distance to every active obstacle, and its reach.
    d = np.linalg.norm(lay.target[:, None] - lay.obstacles, axis=-1) - lay.radii
    assert (d[ok][lay.active[ok]] >= 0.05).all()
    reach = np.linalg.norm(lay.target - s.shoulder_pos, axis=-1)
    assert ((reach >= 0.2) & (reach <= 0.8) & (lay.target[:, 2] >= 0.08))[ok].all()


def test_distributions_cover_the_documented_ranges(draws):
    s, lay = draws
    ok = lay.found
    counts = lay.active[ok].sum(-1)
    assert set(np.unique(counts)) == {1, 2, 3}
    assert all(abs(np.mean(counts == c) - 1 / 3) < 0.06 for c in (1, 2, 3))
    on = lay.active & ok[:, None]
    assert (lay.radii[on] >= 0.03).all() and (lay.radii[on] <= 0.07).all()
    assert np.allclose(lay.obstacles[~lay.active], W.PARK)
    r = np.linalg.norm(lay.target - s.shoulder_pos, axis=-1)[ok]
    assert r.min() >= 0.35 - 1e-6 and r.max() <= 0.75 + 1e-6 and r.max() - r.min() > 0.3
    phi = np.arctan2(lay.target[ok, 1] - s.shoulder_pos[1], lay.target[ok, 0] - s.shoulder_pos[0])
    assert phi.min() >= W.AZIMUTH[0] - 1e-6 and phi.max() <= W.AZIMUTH[1] + 1e-6


def test_obstacle_zero_crosses_the_start_target_segment(draws):
    s, lay = draws
    ok = lay.found
    d = point_segment_distance(lay.obstacles[:, 0], s.home_ee[None], lay.target) - lay.radii[:, 0]
    assert (d[ok] <= W.BLOCK_GAP + 1e-5).all()
