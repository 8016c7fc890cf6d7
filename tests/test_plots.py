"""Host-side plots: the averaging is right and every plot writes a real PNG."""

import numpy as np
import pytest

from mjxreward.viz import plots
from mjxreward.rewards import RewardParams

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC


def _rows():
    # seed 0: success 0 -> 1 linearly over 0..100 steps; seed 1: constant 0.5.
    rows = [{"seed": 0, "env_steps": s, "success_rate": s / 100, "return": float(s)}
            for s in (0, 50, 100)]
    rows += [{"seed": 1, "env_steps": s, "success_rate": 0.5, "return": 10.0} for s in (0, 100)]
    return rows


def test_mean_band_known_values():
    curves = plots.curves_by_seed(_rows(), "success_rate")
    grid, mean, std = plots.mean_band(curves, num=3)
    np.testing.assert_allclose(grid, [0, 50, 100])
    # seed 0 at (0, 50, 100): 0, 0.5, 1; seed 1: 0.5 throughout.
    np.testing.assert_allclose(mean, [0.25, 0.5, 0.75])
    np.testing.assert_allclose(std, [0.25, 0.0, 0.25])


def test_curves_sorted_and_missing_metric_error():
    rows = list(reversed(_rows()))
    steps, vals = plots.curves_by_seed(rows, "success_rate")[0]
    assert list(steps) == [0, 50, 100] and list(vals) == [0, 0.5, 1]
    with pytest.raises(ValueError, match="none of the metrics"):
        plots.learning_curve_png(rows, "/dev/null", metrics=("nope",))


def test_plots_write_png(tmp_path):
    p = plots.learning_curve_png(_rows(), tmp_path / "curve.png", title="t")
    assert _is_png(p)
    target, obstacles, radii = [0.4, 0.0, 0.4], [[0.3, 0.1, 0.4]], [0.05]
    p = plots.reward_field_png(tmp_path / "field.png", target, obstacles, radii,
                               RewardParams(), extent=0.3, resolution=31)
    assert _is_png(p)
    t = np.linspace(0, 1, 20)
    ee = np.stack([0.1 + 0.3 * t, 0.2 * np.sin(3 * t), 0.4 + 0 * t], -1)
    assert _is_png(plots.path_png(ee, tmp_path / "path.png", target, obstacles, radii))
    assert _is_png(plots.reward_terms_png({"a": t, "b": -t}, tmp_path / "terms.png", dt=0.05))
    bits = (np.random.default_rng(0).random((20, 9)) > 0.5).astype(int)
    assert _is_png(plots.discipline_bits_png(bits, tmp_path / "bits.png", active=t > 0.5))
    with pytest.raises(ValueError, match="shape"):
        plots.discipline_bits_png(bits[0], tmp_path / "bad.png")


def test_the_diagnosis_draws_each_seed_on_its_own_layout_labelled_by_its_episode(tmp_path, monkeypatch):
    """Small multiples: a panel per seed with that seed's target, titled by its training
    outcome and by what its episode did; a flat episode is not called converged."""
    figs = []
    monkeypatch.setattr(plots, "_save", lambda fig, path, dpi=100: figs.append(fig) or str(path))
    T = 5
    path = np.linspace([0.0, 0.0, 0.3], [0.4, 0.1, 0.3], T)
    traces = [
        {"distance": np.linspace(0.4, 0.03, T), "ee": path, "success": np.r_[np.zeros(T - 1), 1],
         "collision": np.zeros(T), "target": np.array([0.4, 0.1, 0.3]),
         "obstacles": np.array([[0.2, 0.2, 0.3]])},
        {"distance": np.full(T, 0.48), "ee": np.repeat(path[:1], T, axis=0), "success": np.zeros(T),
         "collision": np.zeros(T), "target": np.array([-0.3, 0.4, 0.2]),
         "obstacles": np.array([[-0.1, 0.3, 0.2]])},
        {"distance": np.linspace(0.4, 0.2, T), "ee": path, "success": np.zeros(T),
         "collision": np.r_[np.zeros(T - 1), 1], "target": np.array([0.1, -0.5, 0.3]),
         "obstacles": np.array([[0.1, -0.2, 0.3]])},
    ]
    plots.diagnosis_png(traces, ["converged", "converged", "collided"], tmp_path / "d.png",
                        obstacle_radii=[0.05])
    (fig,) = figs
    panels, ax_d = fig.axes[1:], fig.axes[0]
    assert [ax.get_title() for ax in panels] == [
        "seed 0: converged\nreached the target",
        "seed 1: converged\nended 0.48 m from the target",
        "seed 2: collided\ncollided"]
    for ax, tr in zip(panels, traces):  # each panel's star is its own seed's target
        (star,) = [ln for ln in ax.lines if ln.get_marker() == "*"]
        np.testing.assert_allclose(star.get_xydata()[0], tr["target"][:2])
        assert len(ax.patches) == 1  # its obstacle, drawn to scale
    assert [ln.get_label() for ln in ax_d.lines] == [
        "seed 0: reached the target", "seed 1: ended 0.48 m from the target", "seed 2: collided"]
    import matplotlib.pyplot as plt

    plt.close(fig)
    monkeypatch.undo()  # and a real PNG
    assert _is_png(plots.diagnosis_png(traces, ["converged"] * 3, tmp_path / "real.png"))
