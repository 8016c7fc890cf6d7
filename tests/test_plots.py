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
