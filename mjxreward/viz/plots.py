"""Host-side plots (matplotlib, Agg backend): learning curves, reward fields, episodes.

Nothing here is traced: inputs are NumPy arrays or lists of dicts, outputs are PNG files.
"""

from __future__ import annotations

import os
from collections import defaultdict
from typing import Iterable, Mapping, Sequence

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _save(fig, path, dpi: int = 100) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return str(path)


def steps_in_millions(ax) -> None:
    """Labels ``ax``'s x axis in millions of environment steps (``0.5``, ``1``, ``1.5``),
    not matplotlib's ``1e6`` offset, which a reader misses.

    >>> fig, ax = plt.subplots()
    >>> _ = ax.plot([0, 2_000_000], [0, 1])
    >>> steps_in_millions(ax)
    >>> ax.get_xlabel(), ax.xaxis.get_major_formatter()(1_500_000)
    ('environment steps (millions)', '1.5')
    >>> plt.close(fig)
    """
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1e6:g}"))
    ax.set_xlabel("environment steps (millions)")


def curves_by_seed(rows: Iterable[Mapping], metric: str):
    """Groups evaluation rows into one (steps, values) curve per seed.

    Args:
      rows: dicts with at least ``seed``, ``env_steps`` and ``metric``.
      metric: the key to collect.

    Returns:
      ``{seed: (steps (T,), values (T,))}`` sorted by steps.
    """
    grouped: dict = defaultdict(list)
    for r in rows:
        if metric in r and r[metric] is not None:
            grouped[r["seed"]].append((float(r["env_steps"]), float(r[metric])))
    out = {}
    for seed, pts in grouped.items():
        pts.sort()
        out[seed] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return out


def mean_band(curves: Mapping, num: int = 100):
    """Mean and standard deviation over seeds on a common step grid.

    Each curve is interpolated (piecewise linear, held constant past its ends) onto
    ``num`` points spanning the union of the steps.

    Returns:
      ``(grid (num,), mean (num,), std (num,))``.
    """
    if not curves:
        raise ValueError("no curves to average: the rows held no values for this metric")
    lo = min(s[0] for s, _ in curves.values())
    hi = max(s[-1] for s, _ in curves.values())
    grid = np.linspace(lo, hi, num) if hi > lo else np.array([lo])
    vals = np.stack([np.interp(grid, s, v) for s, v in curves.values()])
    return grid, vals.mean(axis=0), vals.std(axis=0)


def km_curve(ax, survival, label: str, color: str) -> None:
    """Draws a Kaplan-Meier step curve of "not yet converged" (a
    :class:`mjxreward.stats.Survival`) on ``ax``, extended flat to the budget, with
    censored seeds marked ``+``."""
    t = np.r_[survival.timeline, survival.follow_up]
    s = np.r_[survival.not_converged, survival.not_converged[-1]]
    ax.step(t, s, where="post", color=color, label=label)
    cens = survival.durations[~survival.observed]
    if cens.size:
        at = np.interp(cens, survival.timeline, survival.not_converged)
        ax.plot(cens, at, "+", color=color, markersize=8)


def learning_curve_png(
    rows: Sequence[Mapping],
    path: str | os.PathLike,
    metrics: Sequence[str] = ("success_rate", "return"),
    title: str | None = None,
) -> str:
    """Writes learning curves (mean line and ±1 std band over seeds) to a PNG.

    Args:
      rows: evaluation rows (``metrics.jsonl`` lines) with ``seed`` and ``env_steps``.
      path: the PNG to write.
      metrics: one panel per metric present in the rows.
      title: figure title.

    Returns:
      The path written.
    """
    present = [m for m in metrics if any(m in r for r in rows)]
    if not present:
        raise ValueError(f"rows contain none of the metrics {list(metrics)}")
    fig, axes = plt.subplots(1, len(present), figsize=(5 * len(present), 3.6), squeeze=False)
    for ax, metric in zip(axes[0], present):
        curves = curves_by_seed(rows, metric)
        for steps, vals in curves.values():
            ax.plot(steps, vals, color="0.75", lw=0.8)
        grid, mean, std = mean_band(curves)
        ax.plot(grid, mean, color="C0", lw=2, label=f"mean of {len(curves)} seeds")
        lo, hi = mean - std, mean + std
        if metric.endswith("_rate"):  # a rate's band stays in [0, 1]
            lo, hi = np.clip(lo, 0, 1), np.clip(hi, 0, 1)
        ax.fill_between(grid, lo, hi, color="C0", alpha=0.25, label="±1 std")
        steps_in_millions(ax)
        ax.set_ylabel(metric.replace("_", " "))
        if metric.endswith("_rate"):
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi=110)


def reward_field_png(
    path: str | os.PathLike,
    target: Sequence[float],
    obstacles: Sequence[Sequence[float]],
    radii: Sequence[float],
    params=None,
    z: float | None = None,
    extent: float = 0.6,
    resolution: int = 121,
) -> str:
    """Paints a horizontal slice of the workspace with the position, orientation and
    azimuth rewards, the danger/warning circles drawn (like the paper's Fig. 3).

    Orientation is evaluated for a small step straight toward the target (the motion a
    naive planner would take), so the slice shows where that motion is penalised.

    Args:
      path: the PNG to write.
      target: (3,) target position, m.
      obstacles: (K, 3) sphere obstacle centres, m.
      radii: (K,) sphere radii, m.
      params: ``RewardParams`` (defaults if None).
      z: height of the slice (default: the target's height), m.
      extent: half-width of the square slice around the target, m.
      resolution: grid points per side.

    Returns:
      The path written.
    """
    import jax.numpy as jnp

    from mjxreward import rewards as R

    params = R.RewardParams() if params is None else params
    t = np.asarray(target, np.float32)
    obs = np.asarray(obstacles, np.float32).reshape(-1, 3)
    rad = np.asarray(radii, np.float32).reshape(-1)
    z = float(t[2] if z is None else z)
    xs = np.linspace(t[0] - extent, t[0] + extent, resolution, dtype=np.float32)
    ys = np.linspace(t[1] - extent, t[1] + extent, resolution, dtype=np.float32)
    gx, gy = np.meshgrid(xs, ys)
    e = np.stack([gx, gy, np.full_like(gx, z)], -1)
    d_eo = np.maximum(np.linalg.norm(e[..., None, :] - obs, axis=-1) - rad, 0.0)
    to_t = t - e
    motion = 0.01 * to_t / np.maximum(np.linalg.norm(to_t, axis=-1, keepdims=True), 1e-9)
    o = np.broadcast_to(obs, e.shape[:-1] + obs.shape)
    tt = np.broadcast_to(t, e.shape)
    d_et = np.linalg.norm(to_t, axis=-1)
    fields = {
        "position (eqs. 1-3)": R.position_reward(jnp.asarray(d_eo), jnp.asarray(d_et), params),
        "orientation (eqs. 4-7)": R.orientation_reward(e, tt, o, d_eo, motion, params),
        "azimuth (eq. 9)": R.azimuth_reward(e, tt, o, d_eo, motion, params),
    }
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    theta = np.linspace(0, 2 * np.pi, 200)
    for ax, (name, val) in zip(axes, fields.items()):
        im = ax.pcolormesh(xs, ys, np.asarray(val), shading="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, shrink=0.85)
        for c, r in zip(obs, rad):
            for extra, style in ((0.0, "-"), (float(params.danger_radius), "--"),
                                 (float(params.warning_radius), ":")):
                rr = r + extra
                ax.plot(c[0] + rr * np.cos(theta), c[1] + rr * np.sin(theta), "w" + style, lw=1)
        ax.plot(t[0], t[1], "r*", ms=12)
        ax.set_title(name)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(f"reward slice at z = {z:.2f} m (solid: obstacle, dashed: danger, dotted: warning)")
    return _save(fig, path, dpi=100)


def reward_terms_png(terms: Mapping[str, Sequence[float]], path: str | os.PathLike,
                     dt: float | None = None) -> str:
    """Plots each reward term over one episode (one panel per term).

    Args:
      terms: ``{name: (T,) values}``.
      path: the PNG to write.
      dt: control timestep, s (x axis in seconds when given, else in steps).
    """
    names = list(terms)
    if not names:
        raise ValueError("no reward terms to plot")
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.6 * len(names)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        v = np.asarray(terms[name], float)
        x = np.arange(len(v)) * (dt or 1.0)
        ax.plot(x, v, lw=1.2)
        ax.set_ylabel(name, rotation=0, ha="right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)" if dt else "control step")
    return _save(fig, path, dpi=100)


def discipline_bits_png(bits_over_time: np.ndarray, path: str | os.PathLike,
                        active: Sequence[int] | None = None) -> str:
    """Shows the discipline-sequence ring buffer over an episode.

    Args:
      bits_over_time: (T, n) the buffer's bits after each step.
      path: the PNG to write.
      active: (T,) the active subtask per step, drawn as a strip above (optional).
    """
    b = np.asarray(bits_over_time)
    if b.ndim != 2:
        raise ValueError(f"bits_over_time must have shape (T, n), got {b.shape}")
    rows = 2 if active is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.2 + 0.6 * rows), squeeze=False,
                             gridspec_kw={"height_ratios": [1, 4][-rows:]})
    if active is not None:
        axes[0, 0].imshow(np.asarray(active)[None, :], aspect="auto", cmap="coolwarm",
                          vmin=0, vmax=1)
        axes[0, 0].set_yticks([])
        axes[0, 0].set_title("active subtask (blue: approach, red: avoid)", fontsize=9)
    ax = axes[-1, 0]
    ax.imshow(b.T, aspect="auto", cmap="Greys", vmin=0, vmax=1, interpolation="nearest")
    ax.set_xlabel("control step")
    ax.set_ylabel("ring slot")
    return _save(fig, path, dpi=100)


def path_png(ee_path: np.ndarray, path: str | os.PathLike, target: Sequence[float],
             obstacles: Sequence[Sequence[float]], radii: Sequence[float], params=None) -> str:
    """End-effector path in 3-D and in top view, obstacles and their zones drawn.

    Args:
      ee_path: (T, 3) end-effector positions, m.
      path: the PNG to write.
      target: (3,) target, m. obstacles: (K, 3) centres. radii: (K,) sphere radii, m.
      params: ``RewardParams`` for the danger/warning radii (defaults if None).
    """
    from mjxreward.rewards import RewardParams

    params = RewardParams() if params is None else params
    p = np.asarray(ee_path, float)
    t = np.asarray(target, float)
    obs = np.asarray(obstacles, float).reshape(-1, 3)
    rad = np.asarray(radii, float).reshape(-1)
    fig = plt.figure(figsize=(11, 4.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], "C0-", lw=1.5, label="end effector")
    ax3.scatter(*p[0], color="C2", s=30, label="start")
    ax3.scatter(*t, color="r", marker="*", s=120, label="target")
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    for c, r in zip(obs, rad):
        ax3.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                           c[2] + r * np.cos(v), color="0.4", lw=0.4)
    ax3.set_xlabel("x")
    ax3.set_ylabel("y")
    ax3.set_zlabel("z")
    ax3.legend(fontsize=7)
    ax = fig.add_subplot(1, 2, 2)
    theta = np.linspace(0, 2 * np.pi, 200)
    for c, r in zip(obs, rad):
        for extra, style, lab in ((0.0, "k-", "obstacle"),
                                  (float(params.danger_radius), "r--", "danger"),
                                  (float(params.warning_radius), "y:", "warning")):
            ax.plot(c[0] + (r + extra) * np.cos(theta), c[1] + (r + extra) * np.sin(theta),
                    style, lw=1, label=lab)
    ax.plot(p[:, 0], p[:, 1], "C0-", lw=1.5)
    ax.plot(p[0, 0], p[0, 1], "o", color="C2")
    ax.plot(t[0], t[1], "r*", ms=12)
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    ax.legend(uniq.values(), uniq.keys(), fontsize=7)
    ax.set_aspect("equal")
    ax.set_title("top view")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return _save(fig, path, dpi=100)


def heldout_failures_png(targets: np.ndarray, obstacles: np.ndarray, success: np.ndarray,
                         collision: np.ndarray, path: str | os.PathLike, title: str = "",
                         active: np.ndarray | None = None) -> str:
    """Top view (x, y) of held-out targets: reached, collided and timed-out ones, with the
    obstacle centres of the failures. Arrays: targets (N, 3), obstacles (N, K, 3), m;
    success and collision (N,) in {0, 1}; active (N, K) bool, the obstacles present
    (workspace layouts; default all)."""
    ok, hit = np.asarray(success) > 0, np.asarray(collision) > 0
    late = ~ok & ~hit
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    ax.scatter(targets[ok, 0], targets[ok, 1], s=6, c="#9bbf85", label=f"reached ({ok.sum()})")
    ax.scatter(targets[hit, 0], targets[hit, 1], s=16, c="#c0392b", marker="x", label=f"collided ({hit.sum()})")
    ax.scatter(targets[late, 0], targets[late, 1], s=16, c="#e67e22", marker="+", label=f"not reached ({late.sum()})")
    bad = ~ok
    if bad.any():
        on = np.ones(np.shape(obstacles)[:2], bool) if active is None else np.asarray(active, bool)
        o = np.asarray(obstacles)[bad][on[bad]].reshape(-1, 3)
        ax.scatter(o[:, 0], o[:, 1], s=4, c="#555555", alpha=0.4, label="obstacles of failures")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "held-out layouts, top view", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def episode_label(trace: Mapping) -> str:
    """What one recorded episode did: ``reached the target``, ``collided``, or ``ended
    0.21 m from the target`` (its last distance).

    >>> episode_label({"distance": [0.4, 0.2], "success": [0, 1], "collision": [0, 0]})
    'reached the target'
    >>> episode_label({"distance": [0.4, 0.213], "success": [0, 0], "collision": [0, 0]})
    'ended 0.21 m from the target'
    """
    if np.any(np.asarray(trace.get("success", [0])) > 0):
        return "reached the target"
    if np.any(np.asarray(trace.get("collision", [0])) > 0):
        return "collided"
    return f"ended {float(np.asarray(trace['distance'])[-1]):.2f} m from the target"


def diagnosis_png(traces: Sequence[Mapping], outcomes: Sequence[str], path: str | os.PathLike,
                  title: str = "", obstacle_radii: Sequence[float] | None = None) -> str:
    """One panel per seed (small multiples): a top view of the hand's path in that seed's
    own episode and layout (its target, its obstacles), titled by what the training run
    did (the seed's outcome) and labelled by what this episode did; below them, every
    seed's distance to its target over its episode.

    Args:
      traces: one dict per seed: ``distance`` (T,), m; ``ee`` (T, 3), m; ``target`` (3,);
        ``obstacles`` (K, 3) centres; optionally ``success`` and ``collision`` (T,) flags.
      outcomes: the seeds' training outcomes (``mjxreward.evidence.anatomy.OUTCOMES``).
      path: the PNG to write.
      title: the figure's title.
      obstacle_radii: (K,) radii in m, drawn to scale (default: markers).
    """
    from matplotlib.patches import Circle

    colors = {"converged": "C2", "parked": "C1", "collided": "C3", "stalled": "C7"}
    n = max(len(traces), 1)
    cols = min(n, 5)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(2.6 * cols, 2.6 * rows + 2.8))
    grid = fig.add_gridspec(rows + 1, cols, height_ratios=[2.6] * rows + [2.6])
    ax_d = fig.add_subplot(grid[rows, :])
    for i, (tr, outcome) in enumerate(zip(traces, outcomes)):
        c = colors.get(outcome, "C0")
        what = episode_label(tr)
        ax = fig.add_subplot(grid[i // cols, i % cols])
        ee = np.asarray(tr["ee"])
        ax.plot(ee[:, 0], ee[:, 1], color=c, lw=1.0)
        ax.plot(ee[0, 0], ee[0, 1], "^", color="0.4", ms=5)
        ax.plot(ee[-1, 0], ee[-1, 1], "o", color=c, ms=6)
        t = np.asarray(tr["target"])
        ax.plot(t[0], t[1], "*", color="k", ms=12)
        for k, o in enumerate(np.asarray(tr["obstacles"]).reshape(-1, 3)):
            if obstacle_radii is not None:
                ax.add_patch(Circle((o[0], o[1]), float(obstacle_radii[k]), color="0.45", alpha=0.6))
            else:
                ax.plot(o[0], o[1], "s", color="0.3", ms=9)
        ax.set_title(f"seed {i}: {outcome}\n{what}", fontsize=8, color=c)
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=6)
        ax_d.plot(np.asarray(tr["distance"]), color=c, lw=1.2, label=f"seed {i}: {what}")
    ax_d.set(xlabel="control step", ylabel="distance to target (m)",
             title="each seed's episode: distance to its own target")
    ax_d.legend(fontsize=6, ncol=2)
    fig.suptitle((title + "\n" if title else "") + "one episode per seed on its own layout, "
                 "top view:\nstart ^, end o, target *, obstacles grey", fontsize=9)
    return _save(fig, path)
