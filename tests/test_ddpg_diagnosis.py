"""The DDPG diagnosis (issue 44): Monte Carlo returns and saturation on cases worked out
by hand, the replay age against Brax's own queue, and the measurements read from the
checkpoints of a tiny DDPG run on the toy task (and "n/a" for an on-policy run)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training import replay_buffers

from mjxreward import runner
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy
from mjxreward.evidence import ddpg_diagnosis as dd

register_scene("toy", make_toy)


def test_discounted_returns_by_hand():
    r = jnp.array([1.0, 2.0, 3.0, 4.0])
    on = jnp.array([True, True, True, True])
    # gamma 0.5: G3 = 4, G2 = 3 + 2 = 5, G1 = 2 + 2.5 = 4.5, G0 = 1 + 2.25 = 3.25
    np.testing.assert_allclose(dd.discounted_returns(r, on, 0.5), [3.25, 4.5, 5.0, 4.0])
    # The episode ended at step 1 (terminal): later rewards pay nothing, no bootstrap.
    ended = jnp.array([True, True, False, False])
    np.testing.assert_allclose(dd.discounted_returns(r, ended, 0.5, 100.0), [2.0, 2.0, 0, 0])
    # Cut by the time limit: the stationary tail r_last / (1 - gamma) = 8 is discounted in.
    np.testing.assert_allclose(dd.discounted_returns(r, on, 0.5, 8.0),
                               [3.25 + 8 / 16, 4.5 + 8 / 8, 5.0 + 8 / 4, 4.0 + 8 / 2])
    # Batched over episodes (time leads), each with its own bootstrap.
    rb = jnp.stack([r, 2 * r], axis=1)
    g = dd.discounted_returns(rb, jnp.ones((4, 2), bool), 0.5, jnp.array([0.0, 8.0]))
    np.testing.assert_allclose(g[:, 0], [3.25, 4.5, 5.0, 4.0])
    np.testing.assert_allclose(g[:, 1], 2 * np.array([3.25, 4.5, 5.0, 4.0]) + 8 * 0.5 ** np.arange(4, 0, -1))


def test_saturation_fraction_on_a_constructed_batch():
    a = np.array([[[0.99, -1.0, 0.0], [0.5, -0.989, 1.0]],
                  [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]])  # (T=2, E=2, A=3)
    assert dd.saturation_fraction(a) == pytest.approx(6 / 12)
    # Masked rows (episodes that ended) do not count.
    on = np.array([[True, True], [False, True]])
    assert dd.saturation_fraction(a, on) == pytest.approx(3 / 9)
    assert dd.saturation_fraction(a, on, threshold=0.98) == pytest.approx(4 / 9)


def test_mean_age_matches_brax_uniform_queue():
    # 4 envs per actor step, room for 6 actor steps; 10 actor steps inserted (the queue is
    # full and has rolled); each transition stores the actor step that collected it.
    cfg = runner.TrainConfig(scene="toy", algorithm="ddpg", num_envs=4, max_replay_size=24,
                             min_replay_size=8, batch_size=8, grad_updates_per_step=3,
                             timesteps=10_000)
    dummy = {"t": jnp.zeros(())}
    q = replay_buffers.UniformSamplingQueue(24, dummy, sample_batch_size=200_000)
    state = q.init(jax.random.PRNGKey(0))
    for t in range(10):
        state = q.insert(state, {"t": jnp.full((4,), float(t))})
    _, batch = q.sample(state)
    age = 9 - np.asarray(batch["t"])
    assert set(np.unique(age)) == set(range(6))
    f = dd.replay_figures(cfg)
    assert f["capacity_steps"] == 6 and f["utd"] == 6.0
    assert np.mean(age) == pytest.approx(f["mean_age_actor_steps"], abs=0.02)
    assert f["mean_age_actor_steps"] == 2.5 and f["mean_age_updates"] == 7.5
    assert f["mean_age_env_steps"] == 10.0


TOY = runner.TrainConfig(
    scene="toy", reward="position", algorithm="ddpg", seeds=2, num_envs=16, unroll_length=8,
    policy_hidden=(16, 16), value_hidden=(16, 16), episode_length=20, eval_episodes=4,
    eval_interval=2, checkpoint_interval=2, checkpoint_keep=5, batch_size=64,
    max_replay_size=2048, min_replay_size=128, grad_updates_per_step=2,
    timesteps=128 * 4)


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ddpg_diag") / "run"
    runner.train(TOY, run_dir=out, verbose=False)
    return out


def test_checkpoints_give_every_measurement(toy_run):
    d = dd.diagnose_checkpoints(toy_run, behaviour=8)
    assert d["replay"]["utd"] == 2 * 64 / 16
    assert [(r["iteration"], r["seed"]) for r in d["rows"]] == [(2, 0), (2, 1), (4, 0), (4, 1)]
    for r in d["rows"]:
        assert r["env_steps"] == 128 * r["iteration"]
        assert r["bias"] == pytest.approx(r["q_mean"] - r["ret_mean"], abs=1e-4)
        for k in ("eval_saturation", "saturation", "reached", "collided",
                  "replay_stored_saturation", "replay_actor_saturation"):
            assert 0.0 <= r[k] <= 1.0, k
        assert np.isfinite([r["q0"], r["ret0"], r["replay_q_mean"], r["norm_std_min"]]).all()
    text = dd.format_diagnosis(d)
    assert text.startswith("DDPG replay: update-to-data 8 sampled transitions per env step")
    assert len(text.splitlines()) == 3 + 4


def test_a_td3_run_gets_the_same_measurements_from_its_first_critic(tmp_path):
    out = tmp_path / "td3"
    runner.train(TOY.replace(algorithm="td3"), run_dir=out, verbose=False)
    d = dd.diagnose_checkpoints(out, behaviour=8)
    assert [(r["iteration"], r["seed"]) for r in d["rows"]] == [(2, 0), (2, 1), (4, 0), (4, 1)]
    assert all(np.isfinite([r["bias"], r["q0"], r["replay_q_mean"]]).all() for r in d["rows"])


def test_critic_returns_are_the_episode_rewards_discounted(toy_run):
    # The recorded return is the discounted sum of the toy's rewards, which are
    # -distance per step (plus its bonus): negative, and bounded by the episode's length.
    from mjxreward.runner.program import make_program
    from mjxreward.runner.rundir import read_run_config

    cfg, _ = read_run_config(toy_run)
    program = make_program(cfg)
    state = jax.jit(program._init_all)(*program.init_inputs())
    norm, pol, q, _ = dd._seed_parts(program, state, 0)
    cv = dd.critic_vs_returns(program, norm, pol, q, jax.random.PRNGKey(0), episodes=3)
    assert cv["ret"].shape == cv["q"].shape == (20, 3)
    g, on = cv["ret"], cv["on"]
    # Backwards: G_t - gamma G_{t+1} is step t's (scaled) reward; its sign is the toy's.
    r = g[:-1] - cfg.discounting * g[1:] * on[1:]
    assert np.all(r[on[:-1]] <= 1.0 + 1e-5)
    assert not np.any(g[~on])


def test_on_policy_run_says_not_applicable(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps(
        {"config": runner.TrainConfig(scene="toy", algorithm="ppo").to_dict()}))
    assert dd.diagnose_text(tmp_path) == ("DDPG diagnosis (critic bias, exploration, "
                                          "saturation, replay): n/a for a ppo run")


def test_cli_diagnose_prints_the_ddpg_table(toy_run, capsys, monkeypatch):
    # The anatomy's figure needs an arm scene; the toy's part is the DDPG table.
    from mjxreward import cli
    from mjxreward.evidence import anatomy

    monkeypatch.setattr(anatomy, "diagnose_run", lambda run_dir, figure: ([], None))
    cli.eval(toy_run, diagnose=True)
    out = capsys.readouterr().out
    assert "DDPG replay: update-to-data 8" in out and "DDPG critic and actions" in out
    assert (toy_run / "ddpg_diagnosis.json").exists()
