"""The experiment runner and report, driven by a synthetic trainer with known curves."""

import json
import math
import os
import pathlib
import re
import signal
from fractions import Fraction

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
        (run_dir / "config.json").write_text(json.dumps({"iterations": 10, "steps_per_iteration": 100}))

    return train_cell


def parallel_trainer(cell, scale, run_dir):
    """Module level, so spawned workers can unpickle it; n = 9 cells fail on purpose."""
    import os

    print(f"training {cell} in process {os.getpid()}")
    os.write(2, b"written to fd 2, as XLA's C++ logging does\n")
    if cell.get("sequence_length") == 9 and cell["reward"] == "sa":
        raise FloatingPointError("synthetic failure")
    conv = 800 if cell["reward"] == "sparse" else 400
    rows = [{"seed": 0, "env_steps": t, "success_rate": float(t >= conv), "return": 1.0, "pid": os.getpid()}
            for t in range(0, 1001, 100)]
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


@pytest.fixture
def clean_tree(monkeypatch):
    """The git state a run records, set to a clean tree: publishing refuses a run from a
    tree that is not clean, and the tests must not depend on this checkout's state."""
    from mjxreward.experiments import run as run_mod

    state = {"revision": "0123456789abcdef0123456789abcdef01234567", "dirty": False,
             "untracked": False}
    monkeypatch.setattr(run_mod, "git_revision", lambda: dict(state))
    return state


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


def test_restricted_spec_trains_its_slice_and_a_full_run_reuses_it(spec, tmp_path):
    part = spec.restrict(sequence_length=9)
    assert part.cells() == [c for c in spec.cells() if c["sequence_length"] == 9]
    assert spec.restrict(reward=["sa", "sparse"]).cells() == spec.cells()  # grid order kept
    with pytest.raises(ValueError, match=r"synthetic has no reward='dense'; its grid lists "
                                         r"reward = \['sparse', 'sa'\]"):
        spec.restrict(reward="dense")
    with pytest.raises(ValueError, match=r"cannot restrict synthetic by 'seeds'"):
        spec.restrict(seeds=3)
    calls, out = [], tmp_path / "out"
    text = ex.run_experiment(part, "smoke", out, train_cell=fake_trainer(calls),
                             log=lambda s: None).read_text()
    assert calls == part.cells() and "| A | sa | ppo | 9 |" in text and "| 3 |" not in text
    # The slice's provenance names its grid, so a rebuild from the spec's file (a published
    # slice, rebuilt later) reports the slice's cells and no empty others.
    import shutil

    assert json.loads((out / "provenance.json").read_text())["grid"]["sequence_length"] == [9]
    copy = tmp_path / "published"
    copy.mkdir()
    for name in ("curves.csv", "provenance.json"):
        shutil.copy(out / name, copy / name)
    assert ex.rebuild(spec, copy, command="rebuild").read_text() == text
    calls.clear()
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer(calls), log=lambda s: None)
    assert calls == [c for c in spec.cells() if c["sequence_length"] == 3]


def test_a_signalled_cell_is_not_marked_done(spec, tmp_path, monkeypatch):
    """SIGINT/SIGTERM make train() checkpoint and return interrupted: that cell must stay
    undone (a rerun resumes it), and the serial runner stops there."""
    from mjxreward.experiments import run as run_mod

    class Interrupted:
        interrupted, env_steps = True, 300

    monkeypatch.setattr(run_mod, "train", lambda *a, **k: Interrupted())
    monkeypatch.setattr(run_mod, "cell_config", lambda cell, settings: None)
    out = tmp_path / "out"
    with pytest.raises(ex.CellInterrupted, match=r"stopped by a signal at 300 env steps"):
        ex.run_experiment(spec, "smoke", out, log=lambda s: None)
    assert not list(out.glob("cells/*/DONE"))
    part = json.loads((out / "provenance.json").read_text())["parts"][-1]
    assert part["status"] == "stopped" and part["wall_seconds"] is not None  # not "killed"


def test_cell_stats_known_answers():
    rows = [{"seed": s, "env_steps": t, "success_rate": float(t >= 300), "return": float(t)}
            for s in (0, 1) for t in (0, 100, 200, 300, 400)]
    c = ex.cell_stats({"reward": "x"}, rows)
    assert c.converged == 2 and c.convergence_steps == [300.0, 300.0]
    assert c.convergence_mean == 300.0 and c.success_mean == 1.0 and c.success_std == 0.0
    # returns after the converging evaluation (300, left out): 400 alone.
    assert c.return_mean == 400.0 and c.return_std == 0.0


def test_cell_stats_final_task_figures():
    # Seed 0 ends at collision 0, 0.2 m; seed 1 at collision 1, 0.4 m (rows out of order).
    rows = [{"seed": s, "env_steps": t, "success_rate": 0.0, "return": 0.0,
             "collision_rate": float(s) if t == 200 else 0.5, "final_distance": 0.2 * (s + 1) if t == 200 else 9.0}
            for s in (0, 1) for t in (200, 0, 100)]
    c = ex.cell_stats({"reward": "x"}, rows)
    assert c.converged == 0 and c.success_auc == 0.0
    assert c.final_collision == pytest.approx(0.5) and c.final_distance == pytest.approx(0.3)
    bare = ex.cell_stats({"reward": "x"}, [{"seed": 0, "env_steps": 0, "success_rate": 1.0}])
    assert math.isnan(bare.final_distance) and math.isnan(bare.final_collision)  # not logged: unknown, not 0


def test_run_report_and_resume(spec, tmp_path):
    calls = []
    out = tmp_path / "out"
    report = ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer(calls), log=lambda s: None)
    assert len(calls) == 4
    text = report.read_text()
    for cell in spec.cells():
        # 2/2 with its exact interval: [0.025^(1/2), 1].
        assert "| " + " | ".join(str(v) for v in cell.values()) + " | 1,000 | 2/2 [0.158, 1] |" in text
    # sparse converges at 800 steps, sa at 400 on every seed: exactly 2x, for both n. With
    # 2 seeds a side no order statistic bounds a median at 1.25% (each is missed 1/4 of
    # the time), so the exact interval is [0, inf].
    assert text.count("| 2× [0×, ∞] |") == 2
    # One verdict per n (a grid key beyond scene, reward and algorithm).
    lines = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| SA converges")}
    for n in (3, 9):
        # Exactly 2x, but 2 seeds a side bound no median at 1.25% (each order statistic is
        # missed 1/4 of the time): [0x, inf] decides neither claim (with 7 seeds a side the
        # bound decides: test_never_converged_baseline_beaten_gives_a_bound_judged_by_the_rule).
        at50 = lines[f"| SA converges at least 50% faster (sequence_length = {n})"]
        assert at50.endswith("| **inconclusive** |")
        assert "2× [0×, ∞] (+100%); 2/2 seeds by 1 k; sparse 2/2 by 1 k" in at50
        assert lines[f"| SA converges at least 500% faster (sequence_length = {n})"].endswith(
            "| **inconclusive** |")
    assert ex.VERDICT_RULE in text
    assert (out / "n_sweep.png").exists() and (out / "curves.csv").exists()
    assert len((out / "curves.csv").read_text().splitlines()) == 1 + 4 * 2 * 11
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["experiment"] == "synthetic" and prov["scale"] == "smoke"
    (part,) = prov["parts"]
    assert len(part["cells_trained"]) == 4 and part["machine"]["cores"] >= 1
    assert {"started", "finished", "wall_seconds", "git", "versions", "command"} <= set(part)
    # A rerun skips every finished cell; a cell without DONE is trained again.
    (out / "cells" / ex.cell_name(spec.cells()[1]) / ex.DONE).unlink()
    calls.clear()
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer(calls), log=lambda s: None)
    assert calls == [spec.cells()[1]]
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["in_parts"] and [len(p["cells_trained"]) for p in prov["parts"]] == [4, 1]


def test_a_killed_part_stays_in_the_provenance(spec, tmp_path):
    """A part that dies mid-cell (here: KeyboardInterrupt after the first cell wrote its
    files) is recorded as killed, with an estimated end; the resumed part finishes, and
    each cell's training seconds come from its own clock (the metrics' wall_time)."""
    out = tmp_path / "out"

    def train_cell(cell, scale, run_dir):
        rows = [{"seed": 0, "env_steps": t, "success_rate": 1.0, "return": 1.0, "wall_time": 2.5 * t}
                for t in (0, 10)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        (run_dir / "config.json").write_text(json.dumps(
            {"config": {"seeds": 1, "num_envs": 4}, "iterations": 1, "steps_per_iteration": 10}))
        if cell == spec.cells()[1] and not (run_dir / "second").exists():
            (run_dir / "second").write_text("")
            raise KeyboardInterrupt  # as a kill: the part never reaches its end

    with pytest.raises(KeyboardInterrupt):
        ex.run_experiment(spec, "smoke", out, train_cell=train_cell, log=lambda s: None)
    prov = json.loads((out / "provenance.json").read_text())
    assert [p["status"] for p in prov["parts"]] == ["running"]
    ex.run_experiment(spec, "smoke", out, train_cell=train_cell, log=lambda s: None)
    prov = json.loads((out / "provenance.json").read_text())
    killed, done = prov["parts"]
    assert killed["status"] == "killed" and killed["wall_seconds_estimated"]
    assert killed["cells_trained"] == sorted(ex.cell_name(c) for c in spec.cells()[:2])
    assert 0 <= killed["wall_seconds"] and killed["finished"] >= killed["started"]
    assert done["status"] == "finished" and len(done["cells_trained"]) == len(spec.cells()) - 1
    assert prov["in_parts"] and prov["wall_seconds_total"] == pytest.approx(
        killed["wall_seconds"] + done["wall_seconds"], abs=0.11)
    assert {c["train_seconds"] for c in prov["cells"].values()} == {25.0}


def test_not_converged_baseline_is_reported(spec, tmp_path):
    def never(cell, scale, run_dir):
        rows = [{"seed": 0, "env_steps": t, "success_rate": 0.1, "return": 1.0} for t in (0, 10)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))

    text = ex.run_experiment(spec, "smoke", tmp_path / "o", train_cell=never, log=lambda s: None).read_text()
    assert "not converged" in text
    assert "no median reached on either side: no interval or bound" in text
    assert text.count("| **inconclusive** |") == 4  # 2 claims x 2 values of n


def test_never_converged_baseline_beaten_gives_a_bound_judged_by_the_rule(spec, tmp_path):
    def only_sa(seeds):
        def train(cell, scale, run_dir):
            ok = cell["reward"] == "sa"
            rows = [{"seed": k, "env_steps": t, "success_rate": float(ok and t >= 10), "return": 1.0}
                    for k in range(seeds) for t in (0, 10, 20)]
            (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        return train

    text = ex.run_experiment(spec, "smoke", tmp_path / "o", train_cell=only_sa(7),
                             log=lambda s: None).read_text()
    # sa: 7/7 seeds at step 10; sparse 0/7 by 20: P(0 of 7 | median <= 20) = 1/128, within
    # the baseline's 1.25% share of the lower end's 2.5%, so its median lies beyond 20; sa
    # gets 2.5% - 1/128 = 1.7%, enough for X_(7) (1/128): the speed-up is at least
    # 20 / 10 = 2x: above the claimed 1.5x (reproduced in size), below the claimed 6x
    # (direction only).
    assert "| ≥ 2× |" in text
    assert "≥ 2×, a bound (reaches the claimed 1.5×); 7/7 seeds by 20; sparse 0/7 by 20" in text
    assert "≥ 2×, a bound (is below the claimed 6×)" in text
    assert text.count("| **reproduced in size** |") == 2 and text.count("| **direction only** |") == 2
    # One seed a side: 0 of 1 converged says nothing about sparse's median (P = 0.5).
    text = ex.run_experiment(spec, "smoke", tmp_path / "one", train_cell=only_sa(1),
                             log=lambda s: None).read_text()
    assert "| ≥ 0× |" in text and "(0/1 seeds converged: P = 0.5 > 0.0125)" in text
    assert text.count("| **inconclusive** |") == 4


def test_a_lower_bound_of_at_most_one_is_said_to_exclude_nothing(spec, tmp_path):
    """2 seeds, one converged at step 10 and one never by 20: the cell's median interval
    is unbounded above, so the bound is sparse's follow-up over infinity, 0x."""
    def half_sa(cell, scale, run_dir):
        rows = [{"seed": k, "env_steps": t, "return": 1.0,
                 "success_rate": float(cell["reward"] == "sa" and k == 0 and t >= 10)}
                for k in (0, 1) for t in (0, 10, 20)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))

    text = ex.run_experiment(spec, "smoke", tmp_path / "o", train_cell=half_sa, log=lambda s: None).read_text()
    assert ("a bound that does not exclude no speed-up (1×): the baseline's median is not "
            "shown to lie beyond its budget (0/2 seeds converged: P = 0.25 > 0.0125); 1/2 seeds "
            "by 20; sparse 0/2 by 20") in text
    assert "is below the claimed" not in text and "reaches the claimed" not in text


def test_per_algorithm_scale_overrides(tmp_path):
    spec_text = SPEC.replace('algorithm = ["ppo"]', 'algorithm = ["ppo", "ddpg"]')
    spec_text = spec_text.replace("timesteps = 1000\n", "timesteps = 1000\n[scales.smoke.ddpg]\ntimesteps = 300\nseeds = 1\n")
    (tmp_path / "mixed.toml").write_text(spec_text)
    spec = ex.load_spec("mixed", spec_dir=tmp_path)
    assert spec.scale("smoke") == {"seeds": 2, "timesteps": 1000}
    assert spec.scale("smoke", "ddpg") == {"seeds": 1, "timesteps": 300}
    assert spec.scale("smoke", "ppo") == {"seeds": 2, "timesteps": 1000}
    seen = {}

    def record(cell, settings, run_dir):
        seen[ex.cell_name(cell)] = dict(settings)
        fake_trainer([])(cell, settings, run_dir)

    ex.run_experiment(spec, "smoke", tmp_path / "o", train_cell=record, log=lambda s: None)
    assert len(seen) == 8
    for name, settings in seen.items():
        want = 300 if "algorithm-ddpg" in name else 1000
        assert settings["timesteps"] == want, name
    bad = spec_text.replace("[scales.smoke.ddpg]", "[scales.smoke.sac]")
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ValueError, match=r"\[scales.smoke.sac\] overrides an algorithm or reward the grid does not have"):
        ex.load_spec("bad", spec_dir=tmp_path)
    # A reward's sub-table applies over the algorithm's: the baseline's longer budget.
    (tmp_path / "long.toml").write_text(spec_text + "[scales.smoke.sparse]\ntimesteps = 5000\n")
    long = ex.load_spec("long", spec_dir=tmp_path)
    cell = {"scene": "A", "reward": "sparse", "algorithm": "ddpg", "sequence_length": 3}
    assert long.cell_settings("smoke", cell) == {"seeds": 1, "timesteps": 5000}
    assert long.cell_settings("smoke", dict(cell, reward="sa"))["timesteps"] == 300
    # An override entry sets fields on any slice of the grid, after the sub-tables.
    (tmp_path / "slice.toml").write_text(spec_text + "[scales.smoke.sparse]\ntimesteps = 5000\n"
        "[[scales.smoke.override]]\nwhere = {reward = \"sparse\", sequence_length = [9]}\n"
        "seeds = 7\ntimesteps = 6000\n")
    sliced = ex.load_spec("slice", spec_dir=tmp_path)
    assert sliced.scale("smoke") == {"seeds": 2, "timesteps": 1000}
    assert sliced.cell_settings("smoke", dict(cell, sequence_length=9)) == {"seeds": 7, "timesteps": 6000}
    assert sliced.cell_settings("smoke", cell) == {"seeds": 1, "timesteps": 5000}
    (tmp_path / "badslice.toml").write_text(spec_text + "[[scales.smoke.override]]\n"
                                            "where = {sequence_length = 5}\nseeds = 7\n")
    with pytest.raises(ValueError, match=r"where sequence_length = 5 names \[5\]"):
        ex.load_spec("badslice", spec_dir=tmp_path)


def test_parallel_workers_train_every_cell_and_report_failures(spec, tmp_path):
    out = tmp_path / "par"
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        ex.run_experiment(spec, "smoke", out, train_cell=parallel_trainer, workers=0)
    logs = []
    with pytest.raises(RuntimeError, match=r"1 cell\(s\) failed.*reward-sa_algorithm-ppo_sequence_length-9"
                                           r".*FloatingPointError: synthetic failure"):
        ex.run_experiment(spec, "smoke", out, train_cell=parallel_trainer, log=logs.append, workers=2)
    cells = {ex.cell_name(c): out / "cells" / ex.cell_name(c) for c in spec.cells()}
    failed = "scene-A_reward-sa_algorithm-ppo_sequence_length-9"
    pids = set()
    for name, d in cells.items():
        log_text = (d / "train.log").read_text()
        assert "training {" in log_text and "written to fd 2" in log_text, name  # its own output
        assert (d / ex.DONE).exists() == (name != failed), name
        if name != failed:
            pids |= {json.loads(line)["pid"] for line in (d / "metrics.jsonl").read_text().splitlines()}
    import os

    assert os.getpid() not in pids  # trained in worker processes, not here
    text = (out / "report.md").read_text()  # written despite the failure
    cells_section = text.split("## Against")[0]
    assert cells_section.count(" | 1/1 [0.025, 1] |") == 3 and "not run" in cells_section
    # A rerun retries only the failed cell (which fails again).
    logs.clear()
    with pytest.raises(RuntimeError, match="1 cell"):
        ex.run_experiment(spec, "smoke", out, train_cell=parallel_trainer, log=logs.append, workers=2)
    assert sum("done earlier, skipped" in line for line in logs) == 3


@pytest.mark.parametrize("name", ex.list_specs())
def test_shipped_specs_build_valid_configs(name):
    """Every cell of every scale of train/experiments/*.toml is a valid TrainConfig, and no
    off-policy cell is sized so that it only fills its replay buffer."""
    import warnings

    spec = ex.load_spec(name)
    assert set(spec.scales) == set(ex.SCALES)
    for scale in ex.SCALES:
        for cell in spec.cells():
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # "... never learns" is a spec bug
                cfg = ex.cell_config(cell, spec.cell_settings(scale, cell))
            assert cfg.scene == cell["scene"] and cfg.algorithm == cell["algorithm"]
            if "sequence_length" in cell:
                assert cfg.reward_overrides["sequence_length"] == cell["sequence_length"]
            if scale == "paper":
                assert cfg.seeds == 30


SWEEP_SPEC = """
name = "sweep"
title = "n sweep"
[grid]
scene = ["A", "B"]
reward = ["subtask"]
algorithm = ["ppo"]
sequence_length = [3, 5, 7, 9]
[scales.smoke]
seeds = 6
timesteps = 1000
[[claims]]
text = "n = 9 best in A"
scene = "A"
metric = "best_n"
value = 9
[[claims]]
text = "n = 7 best in B"
scene = "B"
metric = "best_n"
value = 7
"""


def sweep_trainer(cell, scale, run_dir):
    """Scene A: n = 9 converges on every seed at 400, n = 5 on every seed at 300 but n = 7 on
    seed 0 only at 200; n = 3 never. Scene B: nothing converges, success rises with n up to 5.
    """
    n, rows = cell["sequence_length"], []
    for seed in range(scale["seeds"]):
        if cell["scene"] == "A":
            conv = {9: 400, 5: 300, 7: 200 if seed == 0 else None, 3: None}[n]
            curve = [float(conv is not None and t >= conv) for t in range(0, 1001, 100)]
        else:
            curve = [min(n, 5) / 10.0] * 11
        rows += [{"seed": seed, "env_steps": t, "success_rate": v, "return": v}
                 for t, v in zip(range(0, 1001, 100), curve)]
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_sweep_ranking_and_best_n_claims(tmp_path):
    (tmp_path / "sweep.toml").write_text(SWEEP_SPEC)
    spec = ex.load_spec("sweep", spec_dir=tmp_path)
    out = tmp_path / "o"
    text = ex.run_experiment(spec, "smoke", out, train_cell=sweep_trainer, log=lambda s: None).read_text()
    table = [ex.cell_stats(c, ex.read_rows(out / "cells" / ex.cell_name(c))) for c in spec.cells()]
    ranking = ex.sweep_ranking(table)
    order = {dict(g)["scene"]: [c.cell["sequence_length"] for c in cs] for g, cs in ranking.items()}
    # A: per-seed success AUC (11 evaluations) n=5: 8/11 on all six, n=9: 7/11, n=7: 9/11
    # and five 0s (IQM of the middle four: 0), n=3: 0. n = 7 and 3 tie on IQM and on
    # median steps (both beyond the budget): one shared rank, in grid order.
    assert order["A"] == [5, 9, 3, 7]
    ranked_a = ranking[(("scene", "A"), ("reward", "subtask"), ("algorithm", "ppo"))]
    assert ex.sweep_ranks(ranked_a) == [1, 2, 3, 3]
    # B: no n converges; AUC 0.3, 0.5, 0.5, 0.5: a three-way tie for first, in n order.
    assert order["B"] == [5, 7, 9, 3]
    assert ex.sweep_ranks(ranking[(("scene", "B"), ("reward", "subtask"), ("algorithm", "ppo"))]) == [1, 1, 1, 4]
    a5 = next(c for c in table if c.cell == {"scene": "A", "reward": "subtask", "algorithm": "ppo",
                                             "sequence_length": 5})
    assert a5.success_auc == pytest.approx(8 / 11)  # successes at 300..1000 of 0..1000
    assert a5.auc_iqm[0] == pytest.approx(8 / 11)
    a7 = next(c for c in ranking[(("scene", "A"), ("reward", "subtask"), ("algorithm", "ppo"))]
              if c.cell["sequence_length"] == 7)
    assert a7.auc_iqm[0] == 0.0 and a7.auc_iqm_exact == 0
    claims = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| n = ")}
    # A: n = 9 against 5, 7, 3. Against 5 and 3 the six seeds are separated: exact p =
    # 2/924 each, Holm x3 -> 0.0065; against 7 (one seed of 7 above all of 9's, five
    # below) the exact p is 0.015 (14/924), Holm x1 keeps it under 0.05. Beaten by 5:
    # contradicted, whatever it beats.
    a = claims["| n = 9 best in A"]
    assert "best n = 5 (IQM success AUC 0.727); n = 9 ranks 2 of 4 (0.636)" in a
    assert "beats 3, 7, beaten by 5; smallest adjusted p = 0.0065 (n = 5, raw 0.0022 (exact))" in a
    assert a.endswith("| **contradicted** |")
    # B: n = 5, 7 and 9 tie for first; 7 beats only 3: inconclusive.
    b = claims["| n = 7 best in B"]
    assert "best n = 5, 7, 9 (tied)" in b and "n = 7 ranks 1 of 4" in b and "beats 3, beaten by none" in b
    assert b.endswith("| **inconclusive** |")
    assert "## Sequence length n" in text
    assert "| scene=A, reward=subtask, algorithm=ppo | 1 | 5 | 6/6 | 300 | 0.727" in text
    assert "| scene=B, reward=subtask, algorithm=ppo | 1 | 9 | 0/6 |" in text
    assert (out / "n_sweep.png").exists()


def test_best_n_claim_validation(tmp_path):
    (tmp_path / "a.toml").write_text(SWEEP_SPEC.replace('metric = "best_n"\nvalue = 9', 'metric = "speed"\nvalue = 9'))
    with pytest.raises(ValueError, match=r"unknown metric 'speed'; choose one of \['convergence', 'mean', 'std', 'best_n', 'converges'\]"):
        ex.load_spec("a", spec_dir=tmp_path)
    (tmp_path / "b.toml").write_text(SWEEP_SPEC.replace("sequence_length = [3, 5, 7, 9]\n", ""))
    with pytest.raises(ValueError, match="does not vary 'sequence_length'"):
        ex.load_spec("b", spec_dir=tmp_path)


def _rows(curves):
    """Evaluation rows from one success curve per seed (evaluations every 100 steps)."""
    return [{"seed": s, "env_steps": 100 * t, "success_rate": v, "return": v}
            for s, curve in enumerate(curves) for t, v in enumerate(curve)]


def _stats(reward, curves, **cell):
    return ex.cell_stats({"scene": "A", "reward": reward, "algorithm": "ppo", **cell}, _rows(curves))


def test_mean_and_std_claims_on_success_after_convergence():
    # sparse: 6 seeds converge at 100 (0.9, left out), then 1.0, 0.9, 1.0 (mean 29/30);
    # sa: converge at 100 and stay at 1.0 (mean 1.0, std 0).
    base = _stats("sparse", [[0.0, 0.9, 1.0, 0.9, 1.0]] * 6)
    cell = _stats("sa", [[0.0, 1.0, 1.0, 1.0, 1.0]] * 6)
    comp = ex.compare(cell, base)
    assert base.seed_success_mean == [pytest.approx(29 / 30)] * 6
    assert comp.mean[0] == pytest.approx(100 * (30 / 29 - 1))  # +3.45%
    assert comp.std[0] == pytest.approx(100.0)  # std 0 against 0.047: a 100% reduction
    mk = lambda metric, value: ex.Claim(text=f"{metric} {value}", metric=metric, value=value, reward="sa")  # noqa: E731
    got = {r.claim.text: r.verdict for r in ex.judge_claims(
        [mk("mean", 3.0), mk("mean", 13.0), mk("std", 29.2)], [base, cell], [comp])}
    assert got == {"mean 3.0": "reproduced in size", "mean 13.0": "contradicted",
                   "std 29.2": "reproduced in size"}
    # A baseline that never converged has no after-convergence window: no interval.
    never = _stats("sparse", [[0.0, 0.1, 0.2, 0.1, 0.0]] * 6)
    comp = ex.compare(cell, never)
    assert comp.mean is None and comp.std is None
    (r,) = ex.judge_claims([mk("std", 29.2)], [never, cell], [comp])
    assert r.verdict == "inconclusive" and "sparse has no converged seed" in r.ours[0]


def test_best_n_claim_reproduced_when_the_paper_n_beats_every_other_n():
    def table(seeds):
        return [_stats("subtask", [[0.0, 1.0, 1.0, 1.0]] * seeds, sequence_length=9),
                _stats("subtask", [[0.0, 0.0, 1.0, 1.0]] * seeds, sequence_length=5),
                _stats("subtask", [[0.0, 0.0, 0.0, 0.0]] * seeds, sequence_length=3)]

    claim = ex.Claim(text="n = 9 best", metric="best_n", value=9, scene="A")
    # 6 seeds: separated from both, exact p = 2/924 each, Holm x2 -> 0.0043 < 0.05.
    (r,) = ex.judge_claims([claim], table(6), [])
    assert r.verdict == "reproduced in size"
    assert "n = 9 ranks 1 of 3" in r.ours[0] and "beats 5, 3, beaten by none" in r.ours[0]
    # 4 seeds: 2/70 = 0.029 each, Holm x2 -> 0.057: ranked first, but not shown best.
    (r,) = ex.judge_claims([claim], table(4), [])
    assert r.verdict == "inconclusive" and "smallest adjusted p = 0.057" in r.ours[0]


def test_exact_iqm_tie_is_decided_by_the_stated_tie_break():
    # 20 evaluations. n = 3's middle seeds have AUC 2/20 and 4/20 (converging late, at
    # 1800 and 1600); n = 4's have 3/20 twice (converging at 100, then falling back). Both
    # IQMs are 3/20 exactly; in floating point n = 3's is 0.15000000000000002 > 0.15. The
    # tie-break, the fewer median steps (1600 against 100), puts n = 4 first.
    late = lambda k: [0.0] * (20 - k) + [1.0] * k  # noqa: E731
    early = [0.0, 1.0, 1.0, 1.0] + [0.0] * 16
    n3 = _stats("subtask", [[0.0] * 20, late(2), late(4), [1.0] * 20], sequence_length=3)
    n4 = _stats("subtask", [[0.0] * 20, early, early, [1.0] * 20], sequence_length=4)
    assert n3.auc_iqm[0] > n4.auc_iqm[0] and n3.auc_iqm_exact == n4.auc_iqm_exact == Fraction(3, 20)
    assert (n3.survival.median, n4.survival.median) == (1600.0, 100.0)
    (ranked,) = ex.sweep_ranking([n3, n4]).values()
    assert [c.cell["sequence_length"] for c in ranked] == [4, 3] and ex.sweep_ranks(ranked) == [1, 2]


LSCALE_SPEC = """
name = "lscale"
title = "Length scale"
[grid]
scene = ["A"]
reward = ["sparse", "position"]
algorithm = ["ppo"]
length_scale = [1.0, "scene"]
[[exclude]]
reward = "sparse"
length_scale = "scene"
[scales.smoke]
seeds = 2
timesteps = 1000
[[claims]]
text = "position converges faster"
reward = "position"
metric = "convergence"
value = 16.6
"""


def test_excluded_cells_compare_with_the_single_baseline_and_report_rebuilds(tmp_path):
    (tmp_path / "lscale.toml").write_text(LSCALE_SPEC)
    spec = ex.load_spec("lscale", spec_dir=tmp_path)
    assert [c["length_scale"] for c in spec.cells()] == [1.0, 1.0, "scene"]
    out = tmp_path / "o"
    report = ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer([]), log=lambda s: None)
    text = report.read_text()
    # Both length scales of "position" compare with the one sparse cell (l = 1); 2 seeds
    # a side bound neither median exactly at 1.25%.
    assert text.count("| 2× [0×, ∞] |") == 2
    assert "| position converges faster (length_scale = 1.0) |" in text
    assert "| position converges faster (length_scale = scene) |" in text
    assert "## As printed against scene-scaled" in text
    assert "| scene=A, reward=position, algorithm=ppo | 2/2, 0.745, – | 2/2, 0.745, – |" in text
    # The report is a function of curves.csv alone.
    import shutil

    shutil.rmtree(out / "cells")
    report.unlink()
    assert ex.rebuild_report(ex.Experiment(spec, "smoke", out)).read_text() == text
    (tmp_path / "bad.toml").write_text(LSCALE_SPEC.replace('length_scale = "scene"\n[scales',
                                                           'length_scale = 2.0\n[scales'))
    with pytest.raises(ValueError, match=r"\[\[exclude\]\] entry .* names \{'length_scale': 2.0\}"):
        ex.load_spec("bad", spec_dir=tmp_path)


def test_probability_of_improvement_uses_the_common_horizon():
    # The baseline ran twice as long and converged late (at 600 of 700 steps); over its
    # own budget its AUC (2/8) beats the cell's (0/4 until 300), but over the common
    # horizon of 300 steps it has 0 like the cell: no improvement either way.
    cell = _stats("sa", [[0.0, 0.0, 0.0, 0.0]] * 3)
    base = _stats("sparse", [[0.0] * 6 + [1.0, 1.0]] * 3)
    assert base.seed_auc[0] == 0.25 and base.auc_until(300) == [0.0] * 3
    assert ex.compare(cell, base).poi[0] == 0.5


def seeded_trainer(calls, git=False):
    """A trainer whose curve of seed s depends on s alone (as a real run's seed i uses
    PRNGKey(seed + i)), writing the config.json a real run writes (with ``git``, a
    revision named after the run's folder)."""

    def train_cell(cell, settings, run_dir):
        cfg = ex.cell_config(cell, settings)
        calls.append((ex.cell_name(cell), run_dir.name, cfg.seeds, cfg.seed))
        rows = []
        for s in range(cfg.seed, cfg.seed + cfg.seeds):
            conv = (300 if cell["reward"] == "sa" else 700) + 100 * (s % 3)
            rows += [{"seed": s, "env_steps": t, "success_rate": float(t >= conv),
                      "return": float(t >= conv)} for t in range(0, 1001, 100)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        (run_dir / "config.json").write_text(json.dumps(
            {"config": cfg.to_dict(), "iterations": cfg.iterations,
             "steps_per_iteration": cfg.steps_per_iteration,
             **({"git": {"revision": f"rev-{run_dir.name}"}} if git else {})}))

    return train_cell


def _spec_with(tmp_path, name, text):
    (tmp_path / f"{name}.toml").write_text(text.replace('name = "synthetic"', f'name = "{name}"'))
    return ex.load_spec(name, spec_dir=tmp_path)


def test_extending_a_cell_trains_only_the_new_seeds_and_equals_the_union(tmp_path):
    two = _spec_with(tmp_path, "synthetic", SPEC)
    four = _spec_with(tmp_path, "synthetic", SPEC.replace("seeds = 2", "seeds = 4"))
    out, calls = tmp_path / "out", []
    ex.run_experiment(two, "smoke", out, train_cell=seeded_trainer(calls, git=True), log=lambda s: None)
    assert {c[2] for c in calls} == {2} and len(calls) == 4
    calls.clear()
    report = ex.run_experiment(four, "smoke", out, train_cell=seeded_trainer(calls, git=True),
                               log=lambda s: None)
    # The provenance names both revisions of an extended cell: its first part's and the
    # extension's.
    prov = json.loads((out / "provenance.json").read_text())["cells"]
    for cell in four.cells():
        rec = prov[ex.cell_name(cell)]
        assert rec["git"] == {"revision": f"rev-{ex.cell_name(cell)}"}
        assert rec["extensions"] == {"extend-seeds-2-4": {"revision": "rev-extend-seeds-2-4"}}
    # Only seeds 2 and 3 of each cell were trained, in a folder of their own, then merged.
    assert sorted(c[1:] for c in calls) == [("extend-seeds-2-4", 2, 2)] * 4
    for cell in four.cells():
        run = ex.read_cell_run(out / "cells" / ex.cell_name(cell))
        assert run.seeds == 4 and sorted({r["seed"] for r in ex.read_rows(out / "cells" / ex.cell_name(cell))}) == [0, 1, 2, 3]
    # The report is the one of a 4-seed run from scratch, and of the union of the curves.
    fresh = ex.run_experiment(four, "smoke", tmp_path / "fresh", train_cell=seeded_trainer([]),
                              log=lambda s: None)
    assert report.read_text() == fresh.read_text()
    assert (out / "curves.csv").read_text() == (tmp_path / "fresh" / "curves.csv").read_text()
    calls.clear()  # a rerun trains nothing and merges nothing twice
    again = ex.run_experiment(four, "smoke", out, train_cell=seeded_trainer(calls), log=lambda s: None)
    assert calls == [] and again.read_text() == fresh.read_text()


def test_importing_a_published_table_trains_only_the_cells_the_spec_changed(tmp_path, clean_tree):
    spec = _spec_with(tmp_path, "synthetic", SPEC)
    first = tmp_path / "first"
    ex.run_experiment(spec, "smoke", first, train_cell=seeded_trainer([]), log=lambda s: None)
    pub = tmp_path / "pub"
    ex.publish(first, pub)
    # Same spec: every cell is imported, nothing trains, the report is the published one.
    calls, logged = [], []
    assert len(ex.import_published(ex.Experiment(spec, "smoke", tmp_path / "same"), pub, log=logged.append)) == 4
    text = ex.run_experiment(spec, "smoke", tmp_path / "same", train_cell=seeded_trainer(calls),
                             log=lambda s: None).read_text()
    assert calls == [] and text == (pub / "report.md").read_text()
    prov = json.loads((tmp_path / "same" / "provenance.json").read_text())
    assert prov["parts"][0]["imported_from"] == str(pub) and len(prov["parts"]) == 2
    # A longer sparse budget: the sparse cells no longer match and are trained again.
    longer = _spec_with(tmp_path, "synthetic", SPEC.replace(
        "timesteps = 1000\n", "timesteps = 1000\n[scales.smoke.sparse]\ntimesteps = 100000\n", 1))
    got = ex.import_published(ex.Experiment(longer, "smoke", tmp_path / "longer"), pub, log=logged.append)
    assert sorted(got) == sorted(ex.cell_name(c) for c in longer.cells() if c["reward"] == "sa")
    assert any("not imported: published 2 seeds" in line for line in logged)
    ex.run_experiment(longer, "smoke", tmp_path / "longer", train_cell=seeded_trainer(calls),
                      log=lambda s: None)
    assert sorted(c[0] for c in calls) == sorted(ex.cell_name(c) for c in longer.cells()
                                                 if c["reward"] == "sparse")
    # More seeds than published: imported, and only the new seeds are trained.
    more = _spec_with(tmp_path, "synthetic", SPEC.replace("seeds = 2", "seeds = 3"))
    assert len(ex.import_published(ex.Experiment(more, "smoke", tmp_path / "more"), pub, log=logged.append)) == 4
    calls.clear()
    ex.run_experiment(more, "smoke", tmp_path / "more", train_cell=seeded_trainer(calls),
                      log=lambda s: None)
    assert sorted(c[1:] for c in calls) == [("extend-seeds-2-3", 1, 2)] * 4
    with pytest.raises(FileNotFoundError, match="holds no curves.csv"):
        ex.import_published(ex.Experiment(spec, "smoke", tmp_path / "x"), tmp_path / "nothing")


def test_a_converges_claim_is_judged_within_the_cells_budget():
    claim = ex.Claim(text="sparse converges", metric="converges", value=0, reward="sparse")
    # 10 seeds, none converged: P = 0.5^10 <= 0.025 -> not reproduced within 1,000 steps,
    # which is not a decisive verdict (the paper states no budget).
    (r,) = ex.judge_claims([claim], [_stats("sparse", [[0.0] * 11] * 10)], [])
    assert r.verdict == "not reproduced within its budget" and r.verdict not in ex.stats.DECISIVE
    assert "0/10 [0, 0.308] seeds converged by 1 k" in r.ours[0]
    assert "not reproduced within 1 k steps" in r.ours[0]
    # 4 seeds, none: P = 1/16 > 0.025, too few to say.
    (r,) = ex.judge_claims([claim], [_stats("sparse", [[0.0] * 11] * 4)], [])
    assert r.verdict == "inconclusive" and "too few seeds" in r.ours[0]
    # Every seed of 8 converged at 300: the median and its exact interval (X_(8) is missed
    # 1/256 <= 1.25%) lie within the budget.
    (r,) = ex.judge_claims([claim], [_stats("sparse", [[0.0] * 3 + [1.0] * 8] * 8)], [])
    assert r.verdict == "reproduced in size" and "median 300" in r.ours[0]


def test_a_longer_budget_resumes_a_trained_cell_and_not_an_imported_one(tmp_path):
    def with_checkpoint(calls):
        inner = seeded_trainer(calls)

        def train_cell(cell, settings, run_dir):
            inner(cell, settings, run_dir)
            (run_dir / "checkpoints").mkdir(exist_ok=True)
            (run_dir / "checkpoints" / "1").write_text("")
        return train_cell

    spec = _spec_with(tmp_path, "synthetic", SPEC)
    longer = _spec_with(tmp_path, "synthetic", SPEC.replace("timesteps = 1000", "timesteps = 100000"))
    out, calls, logged = tmp_path / "out", [], []
    ex.run_experiment(spec, "smoke", out, train_cell=with_checkpoint(calls), log=lambda s: None)
    calls.clear()
    ex.run_experiment(longer, "smoke", out, train_cell=with_checkpoint(calls), log=logged.append)
    # Every cell goes back to its own folder (not an extension) with the longer budget.
    assert sorted(c[1] for c in calls) == sorted(ex.cell_name(c) for c in spec.cells())
    assert sum("resumes to a longer budget" in line for line in logged) == 4
    assert all((out / "cells" / ex.cell_name(c) / "DONE").exists() for c in spec.cells())
    # Without a checkpoint (an imported cell) there is nothing to resume: left alone.
    cell = spec.cells()[0]
    assert not ex.plan_longer_budget(cell, longer.cell_settings("smoke", cell),
                                     tmp_path / "nowhere")


def test_a_cell_two_tables_name_is_trained_once_and_shared_by_its_config(tmp_path):
    # "other" trains sparse and sa at 4 seeds; "this" asks the same sa cells at 2 seeds
    # and 6 seeds of sparse, and sa with another eval interval at n = 9.
    other = _spec_with(tmp_path, "other", SPEC.replace("seeds = 2", "seeds = 4"))
    this = _spec_with(tmp_path, "this", SPEC.replace(
        "timesteps = 1000\n", "timesteps = 1000\n[scales.smoke.sparse]\nseeds = 6\n"
        "[[scales.smoke.override]]\nwhere = {reward = \"sa\", sequence_length = 9}\n"
        "eval_interval = 3\n", 1))
    calls = []
    ex.run_experiment(other, "smoke", tmp_path / "other", train_cell=seeded_trainer(calls),
                      log=lambda s: None)
    calls.clear()
    got = ex.share_cells(ex.Experiment(this, "smoke", tmp_path / "this"), [tmp_path / "other"], log=lambda s: None)
    assert sorted(got) == sorted(ex.cell_name(c) for c in this.cells()
                                 if not (c["reward"] == "sa" and c["sequence_length"] == 9))
    report = ex.run_experiment(this, "smoke", tmp_path / "this", train_cell=seeded_trainer(calls),
                               log=lambda s: None)
    # Trained: the sa cell whose config differs, and the 2 seeds sparse lacked.
    sa9 = ex.cell_name({"scene": "A", "reward": "sa", "algorithm": "ppo", "sequence_length": 9})
    assert sorted(c[1:] for c in calls) == sorted([(sa9, 2, 0)] + [("extend-seeds-4-6", 2, 4)] * 2)
    prov = json.loads((tmp_path / "this" / "provenance.json").read_text())["cells"]
    sa3 = ex.cell_name({"scene": "A", "reward": "sa", "algorithm": "ppo", "sequence_length": 3})
    assert prov[sa3]["source"]["seeds"] == 4 and prov[sa3]["seeds"] == 2
    assert prov[sa3]["source"]["dir"].endswith(sa3) and "source" not in prov[sa9]
    # The report equals one trained from scratch: the shared seeds are those a run trains.
    fresh = ex.run_experiment(this, "smoke", tmp_path / "fresh", train_cell=seeded_trainer([]),
                              log=lambda s: None)
    assert report.read_text() == fresh.read_text()
    with pytest.raises(FileNotFoundError, match="not an experiment folder"):
        ex.share_cells(ex.Experiment(this, "smoke", tmp_path / "x"), [tmp_path / "nowhere"])


def test_failure_anatomy_classifies_each_seed_by_its_stated_rule():
    from mjxreward.evidence import anatomy

    def rows(seed, success, collision, distance):
        return [{"seed": seed, "env_steps": 100 * i, "success_rate": s, "collision_rate": c,
                 "final_distance": d} for i, (s, c, d) in enumerate(zip(success, collision, distance))]

    cell = (rows(0, [0.0, 0.95, 0.5], [0, 0, 0], [0.5, 0.02, 0.2])       # converged at 100
            + rows(1, [0.0, 0.1], [0.0, 0.5], [0.5, 0.1])                # half the episodes hit
            + rows(2, [0.0, 0.0], [0.0, 0.49], [0.5, 0.2])               # 0.2 <= 0.4 / 2
            + rows(3, [0.0, 0.0], [0.0, 0.0], [0.5, 0.21]))              # 0.21 > 0.4 / 2
    got = anatomy.classify_seeds(cell, start_distance=0.4)
    assert [o.outcome for o in got] == ["converged", "collided", "parked", "stalled"]
    assert got[0].converged_at == 100 and got[0].final_success == 0.5
    assert anatomy.tally(got) == {"converged": 1, "parked": 1, "collided": 1, "stalled": 1}
    assert "parked: 1" in anatomy.format_outcomes(got)
    # The threshold is the report's: 0.95 does not converge at 0.96 (and ends 0.2 m away).
    assert anatomy.classify(cell[:3], 0.4, threshold=0.96).outcome == "parked"
    with pytest.raises(ValueError, match="at least one evaluation row"):
        anatomy.classify([], 0.4)


def test_the_anatomy_of_a_slice_of_a_grid_lists_only_the_slice_s_cells():
    """results/table4_ddpg holds Table 4's four DDPG cells (run with --only): the anatomy
    lists those four, not the spec's eight others with no seeds; its A/subtask cell is the
    report's 4 of 6."""
    import pathlib

    from mjxreward.evidence import anatomy

    root = pathlib.Path(__file__).resolve().parents[1]
    got = anatomy.diagnose_published(root / "results" / "table4_ddpg")
    assert sorted(got) == sorted(f"scene-{s}_reward-{r}_algorithm-ddpg"
                                 for s in "AB" for r in ("sparse", "subtask"))
    assert anatomy.tally(got["scene-A_reward-subtask_algorithm-ddpg"]) == {
        "converged": 4, "parked": 0, "collided": 0, "stalled": 2}


POP_SPEC = SPEC.replace("sequence_length = [3, 9]", "entropy_cost = [0.001, 0.01]")


def population_trainer(calls):
    """Writes what a real run writes: per member (population runs) and per seed, a curve
    that depends on the reward, the entropy cost and the seed alone."""

    def train_cell(cell, settings, run_dir):
        cfg = ex.cell_config(cell, settings)
        calls.append((ex.cell_name(cell), run_dir.parent.name, cfg.population))
        rows = []
        for m, member in enumerate(cfg.members()):
            ent = member.get("entropy_cost", cfg.entropy_cost)
            for i in range(cfg.seeds):
                r = m * cfg.seeds + i
                conv = (300 if cell["reward"] == "sa" else 700) + (100 if ent > 0.005 else 0) + 100 * i
                extra = {"member": m, "hp/entropy_cost": ent} if cfg.population else {}
                rows += [{"seed": cfg.seed + i, "seed_index": r, "env_steps": t, **extra,
                          "success_rate": float(t >= conv), "return": float(t >= conv)}
                         for t in range(0, 1001, 100)]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        (run_dir / "config.json").write_text(json.dumps(
            {"config": cfg.to_dict(), "iterations": cfg.iterations,
             "steps_per_iteration": cfg.steps_per_iteration}))

    return train_cell


def test_cells_named_as_a_population_train_as_one_program_and_report_as_cells(tmp_path):
    pop = _spec_with(tmp_path, "pop", 'population = ["entropy_cost"]\n' + POP_SPEC)
    alone = _spec_with(tmp_path, "pop", POP_SPEC)
    assert pop.population == ("entropy_cost",) and alone.population == ()
    calls = []
    report = ex.run_experiment(pop, "smoke", tmp_path / "p", train_cell=population_trainer(calls),
                               log=lambda s: None)
    # One training per reward, over both entropy costs; none per cell.
    assert sorted((c[0], c[1], c[2]["entropy_cost"]) for c in calls) == [
        ("scene-A_reward-sa_algorithm-ppo", "populations", [0.001, 0.01]),
        ("scene-A_reward-sparse_algorithm-ppo", "populations", [0.001, 0.01])]
    fresh = ex.run_experiment(alone, "smoke", tmp_path / "a", train_cell=population_trainer([]),
                              log=lambda s: None)
    assert report.read_text() == fresh.read_text()
    assert (tmp_path / "p" / "curves.csv").read_text() == (tmp_path / "a" / "curves.csv").read_text()
    cell = {"scene": "A", "reward": "sa", "algorithm": "ppo", "entropy_cost": 0.01}
    conf = json.loads((tmp_path / "p" / "cells" / ex.cell_name(cell) / "config.json").read_text())
    assert conf["config"]["entropy_cost"] == 0.01 and conf["config"]["population"] is None
    assert conf["member"] == 1 and conf["population_of"].endswith("scene-A_reward-sa_algorithm-ppo")
    calls.clear()  # a rerun trains nothing
    ex.run_experiment(pop, "smoke", tmp_path / "p", train_cell=population_trainer(calls), log=lambda s: None)
    assert calls == []
    (tmp_path / "bad.toml").write_text('population = ["sequence_length"]\n' + SPEC)
    with pytest.raises(ValueError, match="population key 'sequence_length' must be a \\[grid\\] key "
                                         "that names a TrainConfig field"):
        ex.load_spec("bad", spec_dir=tmp_path)


def _heldout_spec(tmp_path):
    """SPEC's two cells (sparse, sa) at the smoke scale with ``heldout_layouts = 7``."""
    (tmp_path / "ho.toml").write_text(SPEC.split("[[claims]]")[0].replace(
        "sequence_length = [3, 9]\n", "").replace("timesteps = 1000", "timesteps = 1000\nheldout_layouts = 7"))
    return ex.load_spec("ho", spec_dir=tmp_path)


def _heldout_trainer(cell, scale, run_dir):
    """The fake trainer, plus the config.json a held-out scorer reads (1,000 steps)."""
    fake_trainer([])(cell, scale, run_dir)
    (run_dir / "config.json").write_text(json.dumps({
        "config": {"seeds": scale["seeds"], "num_envs": 1}, "iterations": 10,
        "steps_per_iteration": 100, "obs_size": 3, "action_size": 1}))


def test_a_scale_with_heldout_layouts_scores_each_seed_once_reports_and_publishes_them(
        tmp_path, monkeypatch, capsys, clean_tree):
    """`heldout_layouts = 7`: after training, every seed of each trained cell is scored once
    (a rerun at the same budget scores nothing; a longer budget scores again); the report's
    section counts seeds at the threshold and takes the median seed, worked out by hand;
    publishing copies the scores, and a rebuild from the published folder keeps them;
    `experiment --status` says how many seeds are scored at the present budget."""
    import shutil

    from mjxreward import cli
    from mjxreward.experiments import heldout_scores

    spec = _heldout_spec(tmp_path)
    assert spec.heldout_layouts("smoke") == 7 and "heldout_layouts" not in spec.cell_settings(
        "smoke", spec.cells()[0])
    rates = {("sparse", 0): 0.5, ("sparse", 1): 0.95, ("sa", 0): 0.9, ("sa", 1): 0.8999}
    scored = []

    def fake_score(run_dir, seed_index, n, figure, layouts):
        assert layouts == "heldout"  # the default set, alone
        scored.append((run_dir.name, seed_index, n))
        figure.write_bytes(b"\x89PNG")
        reward = "sparse" if "sparse" in run_dir.name else "sa"
        return {"set": "workspace", "layouts": n, "success_rate": rates[reward, seed_index],
                "collision_rate": 0.01, "figure": str(figure),
                "failures": {"collided": 1, "parked": 2, "stalled": 0},
                "by_obstacles": {"1": {"success_rate": 1.0},
                                 "3": {"success_rate": 0.25,
                                       "failures": {"collided": 1, "parked": 2, "stalled": 0}}}}

    monkeypatch.setattr(heldout_scores, "score_seed", fake_score)
    trainer = _heldout_trainer
    out = tmp_path / "out"
    report = ex.run_experiment(spec, "smoke", out, train_cell=trainer, log=lambda s: None)
    names = [ex.cell_name(c) for c in spec.cells()]
    assert sorted(scored) == sorted((n, i, 7) for n in names for i in (0, 1))
    doc = json.loads((out / "heldout" / names[0] / "seed1.json").read_text())
    assert doc["seed_index"] == doc["seed"] == 1 and doc["env_steps"] == 1000
    assert doc["figure"] == "failures_seed1.png"
    text = report.read_text()
    # sparse: 0.5 and 0.95 -> 1 of 2 at 0.9, median 0.725; sa: 0.9 counts, 0.8999 does not.
    # 1 of 2 seeds with its exact interval: [1 - sqrt(0.975), sqrt(0.975)].
    assert f"| {names[0]} | 7 | 1/2 [0.0126, 0.987] | 0.725 | 0.500 | 0.500, 0.950 | 0.010, 0.010 |" in text
    assert f"| {names[1]} | 7 | 1/2 [0.0126, 0.987] | 0.900 | 0.900 | 0.900, 0.900 |" in text
    assert f"| {names[1]} | 0 | 1.000 | 0.250 |" in text  # by count: 1 and 3 obstacles
    assert f"| {names[1]} | 0 | 1 / 2 / 0 | – | 1 / 2 / 0 |" in text  # how they failed
    scored.clear()
    ex.run_experiment(spec, "smoke", out, train_cell=trainer, log=lambda s: None)
    assert scored == []
    for name in names:  # as a longer budget would leave it: seed 0 trained further
        with open(out / "cells" / name / "metrics.jsonl", "a") as f:
            f.write(json.dumps({"seed": 0, "env_steps": 1100, "success_rate": 1.0, "return": 1.0}) + "\n")
    cli.main(["experiment", str(tmp_path / "ho.toml"), "--out", str(out), "--status"])
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"held-out scores (7 layouts): {names[0]}: 1 of 2 seeds scored; {names[1]}: 1 of 2 "
        "seeds scored")
    ex.run_experiment(spec, "smoke", out, train_cell=trainer, log=lambda s: None)
    assert sorted(scored) == sorted((n, 0, 7) for n in names)
    dest = tmp_path / "published"
    ex.publish(out, dest)
    assert (dest / "heldout" / names[1] / "failures_seed0.png").exists()
    # A cell that holds curves from elsewhere (no policy) is said and not scored.
    conf = out / "cells" / names[0] / "config.json"
    conf.write_text(json.dumps({**json.loads(conf.read_text()), "imported_from": "results/x"}))
    shutil.rmtree(out / "heldout" / names[0])
    scored.clear()
    logs = []
    ex.run_experiment(spec, "smoke", out, train_cell=trainer, log=logs.append)
    assert scored == [] and f"{names[0]}: no held-out score (curves from results/x, no " \
        "trained policy here)" in logs
    ex.rebuild(spec, dest, command="test")
    assert f"| {names[0]} | 7 | 1/2 [0.0126, 0.987] | 0.725 |" in (dest / "report.md").read_text()

def test_a_stop_signal_during_heldout_scoring_finishes_the_seed_then_stops(tmp_path, monkeypatch):
    """SIGTERM while seed 0 of the first cell is scored: that seed's JSON is written, no
    other seed is scored, the part is recorded "stopped" and CellInterrupted carries the
    signal; a rerun scores only the three seeds left."""
    from mjxreward.experiments import heldout_scores

    spec = _heldout_spec(tmp_path)
    names = [ex.cell_name(c) for c in spec.cells()]
    scored, kill = [], [True]

    def fake_score(run_dir, seed_index, n, figure, layouts):
        scored.append((run_dir.name, seed_index))
        if kill:  # once, mid-seed
            kill.pop()
            os.kill(os.getpid(), signal.SIGTERM)
        return {"set": "workspace", "layouts": n, "success_rate": 0.9, "collision_rate": 0.0}

    monkeypatch.setattr(heldout_scores, "score_seed", fake_score)
    out = tmp_path / "out"
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(ex.CellInterrupted, match=r"^held-out scoring stopped by SIGTERM") as e:
        ex.run_experiment(spec, "smoke", out, train_cell=_heldout_trainer, log=lambda s: None)
    assert e.value.signum == signal.SIGTERM
    assert scored == [(names[0], 0)]
    assert sorted(p.name for p in (out / "heldout").rglob("*.json")) == ["seed0.json"]
    assert json.loads((out / "provenance.json").read_text())["parts"][-1]["status"] == "stopped"
    assert signal.getsignal(signal.SIGTERM) == before  # the handlers are given back
    scored.clear()
    ex.run_experiment(spec, "smoke", out, train_cell=_heldout_trainer, log=lambda s: None)
    assert scored == [(names[0], 1), (names[1], 0), (names[1], 1)]



@pytest.mark.parametrize("value", [0, -3, 2.5, True, "3000"])
def test_a_bad_heldout_layout_count_is_refused_at_load(tmp_path, value):
    bad = SPEC.replace("timesteps = 1000", f"timesteps = 1000\nheldout_layouts = {json.dumps(value)}")
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ValueError, match=rf"^bad.toml: \[scales.smoke\] heldout_layouts must be a "
                                         rf"layout count >= 1, got {value!r}".replace("(", r"\(")):
        ex.load_spec("bad", spec_dir=tmp_path)


def test_a_scale_on_both_heldout_sets_scores_each_reports_them_side_by_side_and_publishes(
        tmp_path, monkeypatch, capsys, clean_tree):
    """`heldout_sets = ["heldout", "fresh"]`: each seed is scored on both sets, into
    heldout/ and heldout_fresh/, once each; the report gives each set its rows (worked out
    by hand below) and each seed's two successes side by side; publish and rebuild keep
    both; --status says where each set stands."""
    from mjxreward import cli
    from mjxreward.experiments import heldout_scores

    _heldout_spec(tmp_path)  # writes ho.toml
    (tmp_path / "both.toml").write_text((tmp_path / "ho.toml").read_text().replace(
        "heldout_layouts = 7", 'heldout_layouts = 7\nheldout_sets = ["heldout", "fresh"]'))
    spec = ex.load_spec("both", spec_dir=tmp_path)
    assert spec.heldout_sets("smoke") == ("heldout", "fresh")
    assert "heldout_sets" not in spec.cell_settings("smoke", spec.cells()[0])
    rates = {("heldout", "sparse"): (0.5, 0.95), ("heldout", "sa"): (0.9, 0.8999),
             ("fresh", "sparse"): (0.45, 0.93), ("fresh", "sa"): (0.92, 0.88)}
    scored = []

    def fake_score(run_dir, seed_index, n, figure, layouts):
        scored.append((run_dir.name, seed_index, layouts))
        figure.write_bytes(b"\x89PNG")
        reward = "sparse" if "sparse" in run_dir.name else "sa"
        return {"set": "workspace", "layouts": n, "layout_set": layouts,
                "success_rate": rates[layouts, reward][seed_index],
                "collision_rate": 0.01 if layouts == "heldout" else 0.02, "figure": str(figure)}

    monkeypatch.setattr(heldout_scores, "score_seed", fake_score)
    out = tmp_path / "out"
    text = ex.run_experiment(spec, "smoke", out, train_cell=_heldout_trainer,
                             log=lambda s: None).read_text()
    names = [ex.cell_name(c) for c in spec.cells()]
    assert sorted(scored) == sorted((n, i, s) for n in names for i in (0, 1)
                                    for s in ("heldout", "fresh"))
    doc = json.loads((out / "heldout_fresh" / names[1] / "seed0.json").read_text())
    assert doc["layout_set"] == "fresh" and doc["success_rate"] == 0.92
    assert "| cell | set | layouts | seeds at the threshold | median seed |" in text
    # sparse, fresh: 0.45 and 0.93 -> 1 of 2 at 0.9, median 0.69; sa, fresh: 0.92 and 0.88.
    assert f"| {names[0]} | held-out | 7 | 1/2 [0.0126, 0.987] | 0.725 | 0.500 | 0.500, 0.950 | 0.010, 0.010 |" in text
    assert f"| {names[0]} | fresh held-out | 7 | 1/2 [0.0126, 0.987] | 0.690 | 0.450 | 0.450, 0.930 | 0.020, 0.020 |" in text
    assert f"| {names[1]} | fresh held-out | 7 | 1/2 [0.0126, 0.987] | 0.900 | 0.880 | 0.920, 0.880 |" in text
    # Side by side, fresh minus held-out: 0.45 - 0.5, 0.93 - 0.95, 0.92 - 0.9, 0.88 - 0.8999.
    for row in (f"| {names[0]} | 0 | 0.500 | 0.450 | -0.050 |", f"| {names[0]} | 1 | 0.950 | 0.930 | -0.020 |",
                f"| {names[1]} | 0 | 0.900 | 0.920 | +0.020 |", f"| {names[1]} | 1 | 0.900 | 0.880 | -0.020 |"):
        assert row in text, row
    assert "seed 20261218" in text and "seed 20191114" in text
    scored.clear()  # a rerun at the same budget scores neither set again
    ex.run_experiment(spec, "smoke", out, train_cell=_heldout_trainer, log=lambda s: None)
    assert scored == []
    cli.main(["experiment", str(tmp_path / "both.toml"), "--out", str(out), "--status"])
    assert capsys.readouterr().out.splitlines()[-2:] == [
        f"held-out scores (7 layouts): {names[0]}: 2 of 2 seeds scored; {names[1]}: 2 of 2 seeds scored",
        f"fresh held-out scores (7 layouts): {names[0]}: 2 of 2 seeds scored; {names[1]}: 2 of 2 "
        "seeds scored"]
    dest = tmp_path / "published"
    ex.publish(out, dest)
    assert (dest / "heldout_fresh" / names[0] / "failures_seed1.png").exists()
    assert ex.rebuild(spec, dest, command="test").read_text() == text


def test_the_fresh_set_is_refused_by_a_tuning_spec_before_anything_runs(tmp_path):
    base = SPEC.split("[[claims]]")[0].replace("sequence_length = [3, 9]\n", "")
    sets = 'heldout_layouts = 7\nheldout_sets = ["heldout", "fresh"]'
    tuning = base.replace('title = "Synthetic check"', 'title = "Synthetic check"\ntuning = true')
    (tmp_path / "tune.toml").write_text(tuning.replace("timesteps = 1000", f"timesteps = 1000\n{sets}"))
    with pytest.raises(ValueError, match=r"^tune.toml: \[scales.smoke\] heldout_sets names 'fresh', "
                                         r"which a tuning spec \(tuning = true\) may not score on; "
                                         r"allowed: \['heldout'\]$"):
        ex.load_spec("tune", spec_dir=tmp_path)
    # The held-out set alone is allowed, and a tuning spec's default is that set.
    (tmp_path / "tune.toml").write_text(tuning.replace("timesteps = 1000", "timesteps = 1000\n"
                                                       'heldout_layouts = 7\nheldout_sets = ["heldout"]'))
    assert ex.load_spec("tune", spec_dir=tmp_path).heldout_sets("smoke") == ("heldout",)
    # A spec that extends a tuning spec is one, unless it says otherwise.
    (tmp_path / "tune.toml").write_text(tuning)
    (tmp_path / "child.toml").write_text(f'extends = "tune"\nname = "child"\n[scales.smoke]\n{sets}\n')
    with pytest.raises(ValueError, match=r"^child.toml: \[scales.smoke\] heldout_sets names 'fresh'"):
        ex.load_spec("child", spec_dir=tmp_path)
    (tmp_path / "child.toml").write_text(f'extends = "tune"\nname = "child"\ntuning = false\n'
                                         f'[scales.smoke]\n{sets}\n')
    assert ex.load_spec("child", spec_dir=tmp_path).heldout_sets("smoke") == ("heldout", "fresh")
    # Built in memory around the file's check: refused by run_experiment before any cell trains.
    import dataclasses

    sneaky = dataclasses.replace(ex.load_spec("child", spec_dir=tmp_path), tuning=True)
    calls = []
    with pytest.raises(ValueError, match=r"^child: \[scales.smoke\] heldout_sets names 'fresh'"):
        ex.run_experiment(sneaky, "smoke", tmp_path / "out", train_cell=fake_trainer(calls),
                          log=lambda s: None)
    assert calls == [] and not (tmp_path / "out").exists()


@pytest.mark.parametrize("line, message", [
    ('heldout_sets = ["heldout", "tuning"]', "heldout_sets must be a list of distinct held-out sets "
                                             "from ['heldout', 'fresh'], got ['heldout', 'tuning']"),
    ('heldout_sets = ["fresh", "fresh"]', "got ['fresh', 'fresh']"),
    ('heldout_sets = []', "got []"),
    ('heldout_sets = "fresh"', "got 'fresh'"),
])
def test_a_bad_heldout_set_list_is_refused_at_load(tmp_path, line, message):
    text = SPEC.replace("timesteps = 1000", f"timesteps = 1000\nheldout_layouts = 7\n{line}")
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ValueError) as e:
        ex.load_spec("bad", spec_dir=tmp_path)
    assert str(e.value).startswith("bad.toml: [scales.smoke] ") and message in str(e.value)


def test_heldout_sets_without_a_layout_count_and_a_non_boolean_tuning_are_refused(tmp_path):
    (tmp_path / "bad.toml").write_text(SPEC.replace("timesteps = 1000", 'timesteps = 1000\nheldout_sets = ["fresh"]'))
    with pytest.raises(ValueError, match=r"^bad.toml: \[scales.smoke\] heldout_sets needs "
                                         r"heldout_layouts \(the layouts per seed\) beside it$"):
        ex.load_spec("bad", spec_dir=tmp_path)
    (tmp_path / "bad.toml").write_text('tuning = "yes"\n' + SPEC)
    with pytest.raises(ValueError, match=r"^bad.toml: tuning must be true or false, got 'yes'$"):
        ex.load_spec("bad", spec_dir=tmp_path)


def test_every_tuning_spec_is_marked_tuning_and_no_other_is():
    tuning = {n for n in ex.list_specs() if ex.load_spec(n).tuning}
    assert tuning == {"tuning_b", "tuning_b_a2c", "tuning_b_population", "tuning_ddpg_noise",
                      "tuning_ddpg_nstep", "tuning_ppo_levers", "tuning_workspace",
                      "tuning_workspace_30m", "tuning_workspace_curriculum",
                      "tuning_workspace_curriculum_30m", "tuning_workspace_ramp",
                      "tuning_workspace_ramp_60m"}
    assert tuning == {n for n in ex.list_specs() if n.startswith("tuning_")}


def test_the_fresh_set_is_refused_for_a_cell_of_a_tuning_experiment(tmp_path):
    from mjxreward.experiments.heldout_scores import refuse_fresh_for_tuning, score_seed

    cell = tmp_path / "exp" / "cells" / "scene-A_reward-subtask_algorithm-ppo"
    cell.mkdir(parents=True)
    (cell / "config.json").write_text("{}")
    prov = tmp_path / "exp" / "provenance.json"
    prov.write_text(json.dumps({"experiment": "tuning_workspace_ramp_60m"}))  # before "tuning"
    message = (f"--layouts 'fresh' is refused for {cell}, a cell of the tuning experiment "
               "'tuning_workspace_ramp_60m' (tuning never sees the fresh set); allowed: "
               "--layouts heldout or run")
    with pytest.raises(ValueError) as e:
        score_seed(cell, n=6, layouts="fresh")
    assert str(e.value) == message
    prov.write_text(json.dumps({"experiment": "renamed", "tuning": True}))
    with pytest.raises(ValueError, match="a cell of the tuning experiment 'renamed'"):
        refuse_fresh_for_tuning(cell)
    for doc in ({"experiment": "dependable_workspace", "tuning": False},
                {"experiment": "dependable_workspace"}, {"experiment": "gone", "tuning": None}):
        prov.write_text(json.dumps(doc))
        assert refuse_fresh_for_tuning(cell) is None
    prov.write_text(json.dumps({"experiment": "tuning_b", "tuning": True}))
    assert refuse_fresh_for_tuning(tmp_path / "exp" / "elsewhere") is None  # not OUT/cells/<cell>


def test_provenance_records_the_specs_sha256_and_whether_the_tree_was_clean(tmp_path, clean_tree):
    import hashlib

    from mjxreward.runner.rundir import git_revision as real_git_revision

    path = tmp_path / "synthetic.toml"
    path.write_text(SPEC)
    spec = ex.load_spec("synthetic", spec_dir=tmp_path)
    out = tmp_path / "out"
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer([]), log=lambda s: None)
    doc = json.loads((out / "provenance.json").read_text())
    first = doc["parts"][0]
    assert first["spec_sha256"] == hashlib.sha256(SPEC.encode()).hexdigest()
    assert first["spec_file"] == str(path.resolve()) and "spec_extends_sha256" not in first
    assert first["tree_clean"] is True and first["git"] == clean_tree and doc["tuning"] is False
    # A second part from a tree with an untracked file, the spec's file edited in between.
    clean_tree["untracked"] = True
    path.write_text(SPEC + "# edited\n")
    spec = ex.load_spec("synthetic", spec_dir=tmp_path)
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer([]), log=lambda s: None)
    parts = json.loads((out / "provenance.json").read_text())["parts"]
    assert parts[0] == first  # the earlier part as it was
    assert parts[1]["tree_clean"] is False
    assert parts[1]["spec_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest() != first["spec_sha256"]
    # A spec written over another: its bases' files are hashed too, nearest first.
    (tmp_path / "child.toml").write_text('extends = "synthetic"\nname = "child"\n')
    rec = ex.run.spec_hashes(ex.load_spec("child", spec_dir=tmp_path))
    assert rec["spec_sha256"] == hashlib.sha256(b'extends = "synthetic"\nname = "child"\n').hexdigest()
    assert rec["spec_extends_sha256"] == {"synthetic.toml": hashlib.sha256(path.read_bytes()).hexdigest()}
    assert ex.run.spec_hashes(ex.ExperimentSpec("mem", "t", {"scene": ["A"]}, {})) == {}
    assert set(real_git_revision()) == {"revision", "dirty", "untracked"}


def test_publish_is_refused_for_a_run_any_part_of_which_ran_from_a_tree_not_clean(tmp_path, clean_tree):
    spec = _spec_with(tmp_path, "synthetic", SPEC)
    out, dest = tmp_path / "out", tmp_path / "pub"
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer([]), log=lambda s: None)
    clean_tree["dirty"] = True  # the second part: a tracked file changed
    ex.run_experiment(spec, "smoke", out, train_cell=fake_trainer([]), log=lambda s: None)
    started = json.loads((out / "provenance.json").read_text())["parts"][1]["started"]
    with pytest.raises(ValueError) as e:
        ex.publish(out, dest)
    assert str(e.value) == (f"cannot publish {out}: its part started {started} ran from a tree "
                            "that was not clean (git 0123456, tracked files changed); commit first "
                            "and run the experiment again into a fresh --out")
    assert not dest.exists()
    # Written before tree_clean was kept: judged by git's "dirty"; unknown git is refused;
    # a part imported from a published folder was judged when that was published.
    git = {"revision": "9397a93aee69", "dirty": False}
    old = {"started": "2026-12-18T07:08:00+00:00", "git": git}
    assert ex.check_publishable({"parts": [old]}) is None
    with pytest.raises(ValueError, match=r"\(git 9397a93, tracked files changed\)"):
        ex.check_publishable({"parts": [{**old, "git": {**git, "dirty": True}}]})
    with pytest.raises(ValueError, match=r"\(git state unknown: not a git checkout\)"):
        ex.check_publishable({"parts": [{**old, "git": {"revision": None, "dirty": None}}]})
    imported = {**old, "git": {**git, "dirty": True}, "imported_from": "results/table5"}
    assert ex.check_publishable({"parts": [imported, old]}) is None
    with pytest.raises(ValueError, match="records no part"):
        ex.check_publishable({}, "runs/x")


def test_git_revision_tells_a_clean_tree_from_changed_tracked_and_new_untracked_files(
        tmp_path, tmp_path_factory):
    import subprocess

    from mjxreward.runner.rundir import git_revision, tree_clean

    def git(*args):
        return subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c",
                               "user.email=t@example.org", *args], check=True,
                              capture_output=True, text=True).stdout.strip()

    git("init", "-q")
    assert git_revision(tmp_path) == {"revision": None, "dirty": None, "untracked": None}  # no commit
    (tmp_path / ".gitignore").write_text("runs/\n")
    (tmp_path / "stats.py").write_text("x = 1\n")
    git("add", ".")
    git("commit", "-qm", "first")
    rev = git("rev-parse", "HEAD")
    assert git_revision(tmp_path) == {"revision": rev, "dirty": False, "untracked": False}
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "metrics.jsonl").write_text("{}\n")  # a run's output: ignored
    assert tree_clean(git_revision(tmp_path)) is True
    (tmp_path / "sizing.py").write_text("y = 2\n")  # a new module, not committed
    assert git_revision(tmp_path) == {"revision": rev, "dirty": False, "untracked": True}
    assert tree_clean(git_revision(tmp_path)) is False
    (tmp_path / "sizing.py").unlink()
    (tmp_path / "stats.py").write_text("x = 2\n")  # a tracked file changed
    assert git_revision(tmp_path) == {"revision": rev, "dirty": True, "untracked": False}
    assert tree_clean(git_revision(tmp_path)) is False
    plain = tmp_path_factory.mktemp("no-git")  # under the system's temp folder: no checkout
    assert git_revision(plain) == {"revision": None, "dirty": None, "untracked": None}
    assert tree_clean(git_revision(plain)) is None


def test_a_spec_written_over_another_with_extends(tmp_path):
    """`extends`: the base's grid, scales and claims, with the new file's keys over them:
    a [grid] key and a scale's field replace the base's one by one (an env_overrides table
    whole), a new scale is added, and name and title are the new file's. A chain resolves;
    a cycle, an unknown base and a non-name are refused with the file named."""
    (tmp_path / "synthetic.toml").write_text(SPEC.replace(
        "timesteps = 1000", "timesteps = 1000\nenv_overrides = {randomize = \"workspace\", "
        "curriculum = {ramp_steps = 5}}"))
    (tmp_path / "longer.toml").write_text(
        'extends = "synthetic"\nname = "longer"\n[grid]\nreward = ["sa"]\n'
        '[scales.smoke]\ntimesteps = 3000\nenv_overrides = {randomize = "workspace"}\n'
        '[scales.default]\nseeds = 4\ntimesteps = 9000\n')
    (tmp_path / "longest.toml").write_text('extends = "longer"\n[scales.smoke]\nseeds = 3\n')
    base, spec = ex.load_spec("synthetic", spec_dir=tmp_path), ex.load_spec("longer", spec_dir=tmp_path)
    assert (spec.name, spec.title) == ("longer", "longer")  # not the base's
    assert spec.grid == {**base.grid, "reward": ["sa"]}
    assert spec.scale("smoke") == {"seeds": 2, "timesteps": 3000, "env_overrides": {"randomize": "workspace"}}
    assert spec.scale("default") == {"seeds": 4, "timesteps": 9000}
    assert spec.claims == base.claims and len(spec.claims) == 2
    chained = ex.load_spec("longest", spec_dir=tmp_path)
    assert chained.scale("smoke") == {**spec.scale("smoke"), "seeds": 3} and chained.grid == spec.grid
    for text, message in [
            ('extends = "loop_b"\n', "loop_b.toml: extends makes a cycle: loop_a -> loop_b -> loop_a"),
            ('extends = "table9"\n', "loop_a.toml: extends = 'table9' names no spec; choose one of"),
            ("extends = 5\n", "loop_a.toml: extends must name a spec of")]:
        (tmp_path / "loop_a.toml").write_text(text)
        (tmp_path / "loop_b.toml").write_text('extends = "loop_a"\n')
        with pytest.raises(ValueError, match="^" + re.escape(message)):
            ex.load_spec("loop_a", spec_dir=tmp_path)


def test_a_table_published_by_the_flat_config_layout_is_still_recognised(tmp_path):
    """results/table4_ddpg was published (2026-12-24, 7f385e9) while TrainConfig listed
    every agent's fields flat, so its cells' configs carry PPO's fields too. They still
    match the spec's cells (those keys dropped, TrainConfig.current_layout), so all four
    import; compared raw, none would."""
    exp = ex.Experiment.of("table4", "default", tmp_path / "t4")
    published = pathlib.Path(__file__).resolve().parents[1] / "results" / "table4_ddpg"
    configs = [c["config"] for c in json.loads((published / "provenance.json").read_text())["cells"].values()]
    assert all("entropy_cost" in c and c["num_minibatches"] is None for c in configs)
    assert len(ex.import_published(exp, published, log=lambda s: None)) == 4
