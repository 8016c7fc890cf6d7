"""Named presets (mjxreward.runner.presets): Python, the command line, and the round trip
of a configuration through its command-line options. Nothing here trains."""

import pytest

from mjxreward import cli
from mjxreward.runner import presets
from mjxreward.runner.config import TrainConfig


@pytest.fixture
def parsed(monkeypatch):
    """The TrainConfig the ``train`` command would run, captured instead of training."""
    from mjxreward import runner

    got = []

    def fake_train(cfg, run_dir=None, verbose=True, **_):
        got.append(TrainConfig.from_dict(cfg.to_dict()))  # the CLI subclass as the plain class
        raise SystemExit(0)

    monkeypatch.setattr(runner, "train", fake_train)

    def parse(*args):
        with pytest.raises(SystemExit):
            cli.main(["train", *args, "--out", "/nonexistent/never-written"])
        return got[-1]

    return parse


def test_the_cli_preset_is_the_python_preset_and_later_options_win(parsed):
    assert parsed("--preset", "dependable-B") == presets.preset("dependable-B")
    got = parsed("--seeds", "3", "--preset", "dependable-B", "--timesteps", "1000")
    assert got == presets.preset("dependable-B", seeds=3, timesteps=1000)
    assert parsed("--preset=dependable-B", "--reward", "sa").reward == "sa"


@pytest.mark.parametrize("config", [
    TrainConfig(scene="B", reward="subtask_pbrs", timesteps=3_000_000, discounting=0.99,
                policy_hidden=(32, 16), normalize_observations=False, max_grad_norm=None,
                reward_overrides={"sequence_length": 5}, env_overrides={"init_noise": 0.01},
                population={"entropy_cost": [0.001, 0.01]}, seed=1000),
    TrainConfig(algorithm="sac", batch_size=128, tau=0.01, normalize_observations=True),
    TrainConfig(scene="A", env_overrides={"randomize": "workspace", "curriculum": {"threshold": 0.7}}),
])
def test_a_config_survives_the_round_trip_through_its_options(parsed, config):
    assert parsed(*presets.cli_args(config)) == config


def test_repeated_param_options_add_up(parsed):
    got = parsed("--env-param", "init_noise=0.01", "--seeds", "2", "--env-param", "randomize=local")
    assert got.env_overrides == {"init_noise": 0.01, "randomize": "local"}


def test_an_unknown_preset_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["train", "--preset", "fastest"])
    assert e.value.code == 2
    assert capsys.readouterr().err == ("mjxreward: error: unknown preset 'fastest'; choose one "
                                       "of ['dependable-B', 'dependable-workspace']\n")
    with pytest.raises(ValueError, match=r"unknown TrainConfig field\(s\) \['speed'\]"):
        presets.preset("dependable-B", speed=2)


def test_a_refused_combination_of_options_is_one_line_and_exit_2(capsys):
    """TrainConfig's refusal while tyro parses is the CLI's one-line error, not tyro's box;
    so is another agent's option (tyro would only say it is unrecognised)."""
    with pytest.raises(SystemExit) as e:
        cli.main(["train", "--num-minibatches", "3"])
    assert e.value.code == 2
    assert capsys.readouterr().err == ("mjxreward: error: num_envs (512) must be divisible by "
                                       "num_minibatches (3)\n")
    with pytest.raises(SystemExit) as e:
        cli.main(["train", "--batch-size", "128"])
    assert e.value.code == 2
    assert capsys.readouterr().err == (
        "mjxreward: error: --batch-size is not an option of --algorithm ppo (it is a setting of "
        "ddpg, sac, td3); its options: mjxreward train --algorithm ppo --help\n")
    with pytest.raises(SystemExit) as e:
        cli.main(["train", "--algorithm=sac", "--no-normalize-advantage"])
    assert e.value.code == 2
    assert "--no-normalize-advantage is not an option of --algorithm sac" in capsys.readouterr().err


def test_repeated_only_slices_an_experiment_by_every_pair(tmp_path, capsys):
    """`experiment --only scene=A --only reward=sa`: both pairs hold (not the last alone)."""
    (tmp_path / "t5" / "cells").mkdir(parents=True)  # an experiment folder, nothing started
    cli.main(["experiment", "table5", "--scale", "default", "--out", str(tmp_path / "t5"),
              "--status", "--only", "scene=A", "--only", "reward=sa"])
    cells = [line.split("|")[1].strip() for line in capsys.readouterr().out.splitlines()
             if line.startswith("| scene-")]
    assert cells == ["scene-A_reward-sa_algorithm-ppo"]


def _default_config(name):
    """The TrainConfig of the one cell of spec ``name`` at its ``default`` scale."""
    from mjxreward import experiments as ex

    spec = ex.load_spec(name)
    (cell,) = spec.cells()
    return ex.cell_config(cell, spec.cell_settings("default", cell))


def test_the_fresh_seed_cell_is_the_preset_on_seeds_no_tuning_run_used():
    """train/experiments/dependable_b.toml trains exactly `dependable-B` on seeds
    1000-1009; every tuning spec of docs/protocol.md stays on seeds below 1000."""
    from mjxreward import experiments as ex

    assert _default_config("dependable_b") == presets.preset("dependable-B", seeds=10, seed=1000)
    for name in ("tuning_b", "tuning_b_population", "tuning_b_a2c", "tuning_ddpg_noise",
                 "tuning_ddpg_nstep", "tuning_ppo_levers", "tuning_workspace",
                 "tuning_workspace_curriculum", "tuning_workspace_30m",
                 "tuning_workspace_curriculum_30m", "tuning_workspace_ramp",
                 "tuning_workspace_ramp_60m"):
        tuning = ex.load_spec(name)
        for c in tuning.cells():
            t = ex.cell_config(c, tuning.cell_settings("default", c))
            assert t.seed + t.seeds <= 1000, (name, c)


def test_the_fresh_ddpg_cells_are_the_chosen_preset_on_seeds_no_run_used():
    """train/experiments/dependable_ddpg.toml trains DDPG's preset as stage 1 chose it
    (noise 0.3, 3-step returns) on seeds 1200-1209 in A and B; every other spec's default
    scale stays off those seeds."""
    from mjxreward import experiments as ex

    spec = ex.load_spec("dependable_ddpg")
    cells = spec.cells()
    assert [c["scene"] for c in cells] == ["A", "B"]
    for c in cells:
        cfg = ex.cell_config(c, spec.cell_settings("default", c))
        assert cfg == TrainConfig(scene=c["scene"], reward="subtask", algorithm="ddpg",
                                  seeds=10, seed=1200, timesteps=3_000_000, num_envs=512,
                                  eval_interval=10, checkpoint_interval=20)
        assert (cfg.exploration_noise, cfg.n_step) == (0.3, 3)
    _other_specs_stay_off("dependable_ddpg", 1200, 1210)


def _other_specs_stay_off(spec_name: str, first: int, end: int) -> None:
    """Every spec but ``spec_name`` trains its default scale on seeds outside [first, end)."""
    from mjxreward import experiments as ex

    for name in ex.list_specs():
        if name == spec_name:
            continue
        other = ex.load_spec(name)
        for c in other.cells():
            o = ex.cell_config(c, other.cell_settings("default", c))
            assert o.seed + o.seeds <= first or o.seed >= end, (name, c)


def test_the_fresh_ppo_cells_are_the_changed_preset_on_seeds_no_run_used():
    """train/experiments/dependable_ppo.toml trains PPO as stage 1 changed it (one
    minibatch) on scene-B seeds 1100-1109; every other spec's default scale stays off them."""
    from mjxreward import experiments as ex

    spec = ex.load_spec("dependable_ppo")
    (cell,) = spec.cells()
    cfg = ex.cell_config(cell, spec.cell_settings("default", cell))
    assert cfg == TrainConfig(scene="B", reward="subtask", algorithm="ppo", seeds=10, seed=1100,
                              timesteps=3_000_000, num_envs=512, num_minibatches=1,
                              eval_interval=10, checkpoint_interval=20)
    _other_specs_stay_off("dependable_ppo", 1100, 1110)


@pytest.mark.parametrize("short, long", [("tuning_workspace", "tuning_workspace_30m"),
                                         ("tuning_workspace_curriculum",
                                          "tuning_workspace_curriculum_30m")])
def test_a_stage3_cell_is_its_10m_cell_with_the_budget_tripled(short, long):
    """docs/protocol.md's stage 3 resumes each 10 M cell's checkpoint: that holds only if
    the 30 M cell's TrainConfig differs from it in the budget alone."""
    from mjxreward import experiments as ex

    ls = ex.load_spec(long)
    (cell,) = ls.cells()
    cfg = ex.cell_config(cell, ls.cell_settings("default", cell))
    ss = ex.load_spec(short)  # the 10 M spec may hold more cells (stage 1's rewards)
    ref = ex.cell_config(cell, ss.cell_settings("default", cell))
    assert cfg.timesteps == 3 * ref.timesteps == 30_000_000
    assert cfg.replace(timesteps=ref.timesteps) == ref


def test_the_stage4_cell_is_stage3s_choice_with_the_floor_of_the_protocol():
    """docs/protocol.md's stage 4 changes one thing in stage 3's curriculum cell: the
    curriculum's floor, ramp_steps = 2 x T_level = 2 x 8.7 M."""
    cfg = _default_config("tuning_workspace_ramp")
    base = _default_config("tuning_workspace_curriculum_30m")
    assert cfg.env_overrides == {"randomize": "workspace", "curriculum": {"ramp_steps": 2 * 8_700_000}}
    assert cfg.replace(env_overrides=base.env_overrides) == base


def test_the_stage5_cell_is_the_stage4_cell_with_the_budget_doubled():
    """docs/protocol.md's stage 5 resumes stage 4's checkpoint: that holds only if its
    TrainConfig differs from stage 4's in the budget alone (30 M -> 60 M by the rule)."""
    cfg, ref = _default_config("tuning_workspace_ramp_60m"), _default_config("tuning_workspace_ramp")
    assert cfg.timesteps == 2 * ref.timesteps == 60_000_000
    assert cfg.replace(timesteps=ref.timesteps) == ref


def test_the_workspace_fresh_seed_cell_is_the_preset_and_scores_every_seed_held_out():
    """train/experiments/dependable_workspace.toml trains exactly `dependable-workspace` on
    seeds 1000-1009 and scores each on the 3,000 held-out layouts; the preset is the chosen
    tuning stage's configuration (docs/protocol.md, stage 5) with one seed."""
    from mjxreward import experiments as ex

    spec = ex.load_spec("dependable_workspace")
    assert _default_config("dependable_workspace") == presets.preset(
        "dependable-workspace", seeds=10, seed=1000)
    assert spec.heldout_layouts("default") == 3000
    tuned = _default_config("tuning_workspace_ramp_60m")
    assert presets.preset("dependable-workspace") == tuned.replace(seeds=1, seed=0)
    assert spec.heldout_layouts("smoke") == 6  # the smoke scale scores a few layouts
