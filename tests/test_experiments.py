"""The experiment runner and report, driven by a synthetic trainer with known curves."""

import json

import pytest

from mjxreward import experiments as ex

SPEC = """
name = "synthetic"
title = "Synthetic check"
[grid]
scene = ["A"]
reward = ["sparse", "sa"]
algorithm = ["ppo"]
sequence_length = [3, 9]
[scales.smoke]
seeds = 2
timesteps = 1000
[[claims]]
text = "SA converges at least 50% faster"
reward = "sa"
metric = "convergence"
value = 50.0
[[claims]]
text = "SA converges at least 500% faster"
reward = "sa"
metric = "convergence"
value = 500.0
"""


def fake_trainer(calls):
    """Writes metrics.jsonl: sparse converges at step 800, sa at step 400 (both seeds)."""

    def train_cell(cell, scale, run_dir):
        calls.append(dict(cell))
        conv = 800 if cell["reward"] == "sparse" else 400
        rows = []
        for seed in range(scale["seeds"]):
            for step in range(0, 1001, 100):
                success = 1.0 if step >= conv else step / (conv + 100)
                rows.append({"seed": seed, "env_steps": step, "success_rate": success,
                             "return": 10.0 * success + seed})
        with open(run_dir / "metrics.jsonl", "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)

    return train_cell


@pytest.fixture
def spec(tmp_path):
    (tmp_path / "synthetic.toml").write_text(SPEC)
    return ex.load_spec("synthetic", spec_dir=tmp_path)


def test_spec_cells_and_errors(spec, tmp_path):
    assert len(spec.cells()) == 4
    assert spec.cells()[0] == {"scene": "A", "reward": "sparse", "algorithm": "ppo", "sequence_length": 3}
    with pytest.raises(ValueError, match="unknown scale 'huge'"):
        spec.scale("huge")
    with pytest.raises(ValueError, match="unknown experiment 'nope'"):
        ex.load_spec("nope", spec_dir=tmp_path)
    (tmp_path / "bad.toml").write_text("[grid]\nscene = ['A']\n")
    with pytest.raises(ValueError, match="must list 'reward'"):
        ex.load_spec("bad", spec_dir=tmp_path)


def test_cell_stats_known_answers():
    rows = [{"seed": s, "env_steps": t, "success_rate": float(t >= 300), "return": float(t)}
            for s in (0, 1) for t in (0, 100, 200, 300, 400)]
    c = ex.cell_stats({"reward": "x"}, rows)
    assert c.converged == 2 and c.convergence_steps == [300.0, 300.0]
    assert c.convergence_mean == 300.0 and c.success_mean == 1.0 and c.success_std == 0.0
    # returns after convergence: 300, 400 -> mean 350, std 50.
    assert c.return_mean == 350.0 and c.return_std == 50.0


def test_run_report_and_resume(spec, tmp_path):
    calls = []
    out = tmp_path / "out"
    report = ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer(calls), log=lambda s: None)
    assert len(calls) == 4
    text = report.read_text()
    for cell in spec.cells():
        assert "| " + " | ".join(str(v) for v in cell.values()) + " | 2/2 |" in text
    # sparse converges at 800 steps, sa at 400: convergence +100% for both n.
    assert text.count("+100.0%") >= 2
    assert "SA converges at least 50% faster (paper: +50.0%) — ours: +100.0%, +100.0%: reproduces" in text
    assert "(paper: +500.0%) — ours: +100.0%, +100.0%: does **not** reproduce" in text
    assert (out / "n_sweep.png").exists() and (out / "curves.csv").exists()
    assert len((out / "curves.csv").read_text().splitlines()) == 1 + 4 * 2 * 11
    # A rerun skips every finished cell; a cell without DONE is trained again.
    (out / "cells" / ex.cell_name(spec.cells()[1]) / ex.DONE).unlink()
    calls.clear()
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer(calls), log=lambda s: None)
    assert calls == [spec.cells()[1]]


def test_not_converged_baseline_is_reported(spec, tmp_path):
    def never(cell, scale, run_dir):
        rows = [{"seed": 0, "env_steps": t, "success_rate": 0.1, "return": 1.0} for t in (0, 10)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))

    text = ex.run_experiment(spec, "smoke", tmp_path / "o", train_cell=never, log=lambda s: None).read_text()
    assert "not converged" in text and "not measurable here" in text


def test_never_converged_baseline_beaten_is_infinitely_faster(spec, tmp_path):
    def only_sa(cell, scale, run_dir):
        ok = cell["reward"] == "sa"
        rows = [{"seed": 0, "env_steps": t, "success_rate": float(ok and t >= 10), "return": 1.0}
                for t in (0, 10, 20)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))

    text = ex.run_experiment(spec, "smoke", tmp_path / "o", train_cell=only_sa, log=lambda s: None).read_text()
    assert "+∞ (sparse never converged)" in text
    assert "ours: +∞ (baseline never converged), +∞ (baseline never converged): reproduces" in text
