"""The held-out layouts: a fixed, seeded set of layouts no training run draws.

Training draws its layouts (``randomize=True``) from JAX's PRNG inside the env, keyed by
the run's seed. The held-out set comes from NumPy's PCG64 generator under a seed of its
own (:data:`HELDOUT_SEED`), so it is the same on every machine and for every version of
JAX, and a training draw equals a held-out layout with probability zero (the coordinates
are continuous); ``tests/test_heldout.py`` checks both against real training draws.

The ranges and the rejection rules are the scene's (:mod:`mjxreward.envs.scene`): target
within ``TARGET_HALF_RANGE`` and obstacle centres within ``OBSTACLE_HALF_RANGE`` of the
default layout; a layout is kept only when no rule of ``ArmScene.layout_violations`` fails.
"""

from __future__ import annotations

import numpy as np

from mjxreward.envs.scene import (OBSTACLE_HALF_RANGE, TARGET_HALF_RANGE, ArmScene, Layout,
                                  load_scene)

#: The seed of the held-out set (not a training seed: training seeds key JAX's PRNG).
HELDOUT_SEED = 20_191_114

#: Layouts per scene in the held-out set.
HELDOUT_SIZE = 1000


def heldout_layouts(scene: str | ArmScene = "A", n: int = HELDOUT_SIZE,
                    seed: int = HELDOUT_SEED) -> Layout:
    """The first ``n`` valid layouts of the seeded held-out stream of ``scene``.

    The stream is fixed by ``seed``: the first ``m`` layouts of a larger ``n`` are the
    ``m`` layouts of a smaller one.

    Args:
      scene: a scene name or a loaded :class:`ArmScene`.
      n: how many layouts (>= 1).
      seed: the generator's seed.

    Returns:
      A :class:`Layout` of float32 arrays: target (n, 3), obstacles (n, K, 3), m.

    >>> lay = heldout_layouts("A", n=3)
    >>> lay.target.shape, lay.obstacles.shape
    ((3, 3), (3, 1, 3))
    >>> bool(np.all(heldout_layouts("A", n=2).target == lay.target[:2]))
    True
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    s = load_scene(scene) if isinstance(scene, str) else scene
    rng = np.random.Generator(np.random.PCG64(seed))
    base = s.default_layout
    half_t = np.asarray(TARGET_HALF_RANGE, np.float32)
    half_o = np.asarray(OBSTACLE_HALF_RANGE, np.float32)
    targets, obstacles = [], []
    while sum(len(t) for t in targets) < n:
        # Fixed batches of 256 candidates, drawn in order: a layout's index never depends on n.
        t = (base.target + rng.uniform(-1.0, 1.0, (256, 3)) * half_t).astype(np.float32)
        o = (base.obstacles + rng.uniform(-1.0, 1.0, (256, s.num_obstacles, 3)) * half_o).astype(np.float32)
        bad = s.layout_violations(Layout(t, o))
        ok = ~(bad["target_in_obstacle"] | bad["target_out_of_reach"] | bad["obstacle_on_arm"])
        targets.append(t[ok])
        obstacles.append(o[ok])
    return Layout(np.concatenate(targets)[:n], np.concatenate(obstacles)[:n])
