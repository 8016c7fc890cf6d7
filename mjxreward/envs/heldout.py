"""The held-out layouts: a fixed, seeded set of layouts no training run draws.

Training draws its layouts (``randomize=True``) from JAX's PRNG inside the env, keyed by
the run's seed. The held-out set comes from NumPy's PCG64 generator under a seed of its
own (:data:`HELDOUT_SEED`), so it is the same on every machine and for every version of
JAX, and a training draw equals a held-out layout with probability zero (the coordinates
are continuous); ``tests/test_planners.py`` checks both against real training draws.

The ranges and the rejection rules are the scene's (:mod:`mjxreward.envs.scene`): target
within ``TARGET_HALF_RANGE`` and obstacle centres within ``OBSTACLE_HALF_RANGE`` of the
default layout; a layout is kept only when no rule of ``ArmScene.layout_violations`` fails.

The workspace level (``randomize="workspace"``) has its own held-out set,
:func:`heldout_workspace_layouts`: layout ``i`` has ``1 + i % 3`` obstacles, drawn by the
workspace sampler (:mod:`mjxreward.envs.workspace`) from JAX's threefry PRNG under keys
derived from :data:`HELDOUT_SEED` alone (threefry gives the same bits on every platform;
``tests/test_workspace_env.py`` pins the first layout, so a JAX release that changed the stream
would fail there rather than silently move the benchmark).

There are two such sets, drawn alike under two seeds (:data:`LAYOUT_SETS`): the held-out
set (:data:`HELDOUT_SEED`), on which the tuning stages of ``docs/protocol.md`` were scored
and chosen, and the fresh set (:data:`FRESH_SEED`), added 2026-12-18 and never used for a
choice: a spec marked ``tuning = true`` may not score on it
(:mod:`mjxreward.experiments.spec`). Each has the same layouts per obstacle count.
"""

from __future__ import annotations

import functools

import numpy as np

from mjxreward.envs.workspace import MAX_OBSTACLES, WORKSPACE_XML, WorkspaceLayout, sample_workspace_layout

from mjxreward.envs.scene import (OBSTACLE_HALF_RANGE, TARGET_HALF_RANGE, ArmScene, Layout,
                                  load_scene)

#: The seed of the held-out set (not a training seed: training seeds key JAX's PRNG).
HELDOUT_SEED = 20_191_114

#: The seed of the fresh held-out set: drawn as the held-out set is, never used for a choice
#: (the date it was added, 2026-12-18; no training run uses it as a seed).
FRESH_SEED = 20_261_218

#: The held-out sets by name (``mjxreward eval RUN --layouts NAME``), each with its seed.
LAYOUT_SETS = {"heldout": HELDOUT_SEED, "fresh": FRESH_SEED}

#: Layouts per scene in the held-out set.
HELDOUT_SIZE = 1000


def layout_set_seed(name: str) -> int:
    """The seed of the held-out set ``name`` (a key of :data:`LAYOUT_SETS`).

    Raises:
      ValueError: an unknown set.

    >>> layout_set_seed("fresh") == FRESH_SEED, layout_set_seed("heldout") == HELDOUT_SEED
    (True, True)
    >>> layout_set_seed("tuning")
    Traceback (most recent call last):
    ValueError: unknown held-out layout set 'tuning'; choose one of ['heldout', 'fresh']
    """
    if not isinstance(name, str) or name not in LAYOUT_SETS:
        raise ValueError(f"unknown held-out layout set {name!r}; choose one of {list(LAYOUT_SETS)}")
    return LAYOUT_SETS[name]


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


#: Workspace draws made at once per obstacle count (fixed: a layout's index never depends on n).
_WORKSPACE_BATCH = 512


@functools.lru_cache(maxsize=1)
def _workspace_draw():
    """The batched workspace sampler, compiled once per process (count is static)."""
    import jax

    s = load_scene("A", WORKSPACE_XML)
    return jax.jit(jax.vmap(lambda k, c: sample_workspace_layout(s, k, c), in_axes=(0, None)),
                   static_argnums=1)


def heldout_workspace_layouts(n: int = MAX_OBSTACLES * HELDOUT_SIZE,
                              seed: int = HELDOUT_SEED) -> WorkspaceLayout:
    """The first ``n`` layouts of the seeded held-out stream of the workspace level.

    Layout ``i`` has ``1 + i % 3`` obstacles (the default ``n`` gives 1,000 of each count);
    a longer ``n`` extends a shorter one.

    Args:
      n: how many layouts (>= 1).
      seed: the stream's seed.

    Returns:
      A :class:`~mjxreward.envs.workspace.WorkspaceLayout` of NumPy arrays: target (n, 3),
      obstacles (n, 3, 3), radii (n, 3), m; active (n, 3); found (n,) all True.

    >>> lay = heldout_workspace_layouts(6)
    >>> lay.active.sum(-1).tolist()
    [1, 2, 3, 1, 2, 3]
    >>> heldout_workspace_layouts(2).active.sum(-1).tolist()  # a count may have none
    [1, 2]
    """
    import jax

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    draw = _workspace_draw()
    per_count = []
    for c in range(1, MAX_OBSTACLES + 1):
        need = len(range(c - 1, n, MAX_OBSTACLES))
        key, kept, batch = jax.random.fold_in(jax.random.PRNGKey(seed), c), [], 0
        # One batch at least: a count with no layout (n < 3) still gives the interleave its
        # (empty) fields.
        while not kept or sum(len(k.target) for k in kept) < need:
            keys = jax.random.split(jax.random.fold_in(key, batch), _WORKSPACE_BATCH)
            lay = jax.tree.map(np.asarray, draw(keys, c))
            kept.append(jax.tree.map(lambda a: a[lay.found], lay))
            batch += 1
        per_count.append(jax.tree.map(lambda *a: np.concatenate(a)[:need], *kept))
    def interleave(*fields):  # layout i is entry i // 3 of count 1 + i % 3
        out = np.empty((n,) + fields[0].shape[1:], fields[0].dtype)
        for c, f in enumerate(fields):
            out[c::MAX_OBSTACLES] = f
        return out

    return jax.tree.map(interleave, *per_count)


def is_workspace(env_overrides) -> bool:
    """Whether env overrides (a run config's ``env_overrides``) select the workspace level.

    >>> is_workspace({"randomize": "workspace"}), is_workspace({"randomize": True})
    (True, False)
    """
    value = dict(env_overrides or {}).get("randomize")
    return isinstance(value, str) and value.lower() == "workspace"


def heldout_for(scene: str, env_overrides=None, n: int | None = None, layouts: str = "heldout"):
    """The held-out layouts a run is judged on: the workspace set for a workspace-level run
    (default 3,000 layouts), else the scene's (default 1,000); ``layouts`` picks the held-out
    set or the fresh one (:data:`LAYOUT_SETS`).

    Raises:
      ValueError: an unknown ``layouts``.

    >>> heldout_for("A", {"randomize": "workspace"}, n=3).active.sum(-1).tolist()
    [1, 2, 3]
    >>> bool(np.all(heldout_for("A", n=2, layouts="fresh").target == heldout_for("A", n=2).target))
    False
    """
    seed = layout_set_seed(layouts)
    if is_workspace(env_overrides):
        return heldout_workspace_layouts(MAX_OBSTACLES * HELDOUT_SIZE if n is None else n, seed)
    return heldout_layouts(scene, HELDOUT_SIZE if n is None else n, seed)
