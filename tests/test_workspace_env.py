"""The workspace randomisation level: the env on the 3-slot model, its held-out set, and
the OMPL adapter on workspace layouts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_wrappers

from mjxreward.envs import load_scene, make
from mjxreward.envs import workspace as W
from mjxreward.envs.heldout import HELDOUT_SEED, heldout_for, heldout_workspace_layouts, is_workspace
from mjxreward.planners import ompl_adapter
from mjxreward.planners.kinematics import ArmKinematics
from mjxreward.runner.rundir import checkpoint_steps

# Observation slots of obstacle k at the workspace level: vector [19+5k : 22+5k], D_EO at
# 22+5k, radius at 23+5k (the module doc of mjxreward.envs.arm).
VEC, DEO, RAD = (lambda k: slice(19 + 5 * k, 22 + 5 * k)), (lambda k: 22 + 5 * k), (lambda k: 23 + 5 * k)


@pytest.fixture(scope="module")
def env():
    return make("A", "sa", randomize="workspace")


def _layout(env, pos0, radius0, active0, target=(0.6, 0.3, 0.2)):
    park = np.asarray(W.PARK, np.float32)
    return W.WorkspaceLayout(jnp.asarray(target, jnp.float32),
                             jnp.asarray(np.stack([np.asarray(pos0, np.float32), park, park])),
                             jnp.asarray([radius0, 0.05, 0.05], jnp.float32),
                             jnp.asarray([active0, False, False]), jnp.asarray(True))


@pytest.mark.parametrize("value, message", [
    ("global", "randomize must be one of ['none', 'local', 'workspace'] (or True = 'local', False = 'none'), got 'global'"),
    (1, "got 1"),
])
def test_bad_randomize_level_is_refused(value, message):
    with pytest.raises(ValueError) as e:
        make("A", "sa", randomize=value)
    assert message in str(e.value)


def test_workspace_level_refuses_a_fixed_layout_or_model():
    with pytest.raises(ValueError, match=r"drop \['target'\]"):
        make("A", "sa", randomize="workspace", target=[0.6, 0.3, 0.2])
    with pytest.raises(ValueError, match=r"drop \['xml_path'\]"):
        make("A", "sa", randomize="workspace", xml_path="scenes/scene_a.xml")


def test_levels_and_their_models(env):
    assert make("A", "sa", randomize=True).randomize_level == "local"
    assert make("A", "sa").randomize_level == "none" and make("A", "sa").observation_size == 25
    assert env.num_obstacles == W.MAX_OBSTACLES and env.observation_size == 21 + 5 * 3
    # The named scene keeps choosing the reward defaults (scene B: n = 7).
    assert make("B", "sa", randomize="workspace").params.sequence_length == 7
    assert is_workspace({"randomize": "Workspace"}) and not is_workspace({})


def test_per_episode_radius_sets_distance_observation_and_collision(env):
    """The same centre, 0.15 m above the hand: radius 0.05 leaves 0.10 m of clearance, 0.2
    swallows the hand (a collision on the first step), and an inactive slot is absent."""
    above = env.scene.home_ee + np.array([0.0, 0.0, 0.15], np.float32)
    lays = [_layout(env, above, 0.05, True), _layout(env, above, 0.2, True), _layout(env, above, 0.2, False)]
    batch = jax.tree.map(lambda *a: jnp.stack(a), *lays)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    s0 = jax.jit(jax.vmap(env.reset_to))(keys, batch)
    s1 = jax.jit(jax.vmap(env.step))(s0, jnp.zeros((3, 6)))
    obs = np.asarray(s0.obs)
    np.testing.assert_allclose(obs[0, DEO(0)], 0.10, atol=1e-5)
    np.testing.assert_allclose(obs[:, RAD(0)], [0.05, 0.2, 0.0], atol=1e-7)
    np.testing.assert_allclose(obs[0, VEC(0)], [0.0, 0.0, 0.15], atol=1e-5)
    assert obs[1, DEO(0)] == 0.0  # clipped: the hand is inside the sphere
    # The inactive slot reads as absent: zero vector, distance 1, radius 0; so do slots 1-2.
    np.testing.assert_array_equal(obs[2, VEC(0)], 0.0)
    assert obs[2, DEO(0)] == 1.0 and np.all(obs[:, DEO(1)] == 1.0) and np.all(obs[:, RAD(2)] == 0.0)
    np.testing.assert_allclose(np.asarray(s0.pipeline_state.userdata), [[0.05, 0, 0], [0.2, 0, 0], [0, 0, 0]])
    assert np.asarray(s1.metrics["collision"]).tolist() == [0.0, 1.0, 0.0]
    assert np.asarray(s1.done).tolist() == [0.0, 1.0, 0.0]


def test_random_resets_draw_valid_workspace_layouts(env):
    s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(3), 256))
    radii = np.asarray(s.pipeline_state.userdata)
    centres = np.asarray(s.pipeline_state.mocap_pos)[:, env.scene.obstacle_mocap]
    on = radii > 0
    assert set(on.sum(-1).tolist()) == {1, 2, 3} and on[:, 0].all()
    assert ((radii[on] >= W.RADIUS[0]) & (radii[on] <= W.RADIUS[1])).all()
    assert np.allclose(centres[~on], W.PARK)
    target = np.asarray(s.pipeline_state.mocap_pos)[:, env.scene.target_mocap]
    lay = W.WorkspaceLayout(target, centres, radii, on, np.ones(len(on), bool))
    assert not any(np.any(v) for v in W.workspace_violations(env.scene, lay).values())


def test_auto_reset_starts_the_next_episode_on_a_new_workspace_layout(env):
    """Under Brax's training wrappers the state an episode restarts from is replaced by a
    fresh draw at the first step: the radii (in userdata) change with the centres."""
    wrapped = brax_wrappers.wrap(env, episode_length=5)
    s0 = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(1), 4))
    s1 = jax.jit(wrapped.step)(s0, jnp.zeros((4, 6)))
    first0 = np.asarray(s0.info["first_pipeline_state"].userdata)
    first1 = np.asarray(s1.info["first_pipeline_state"].userdata)
    assert not np.allclose(first0, first1)
    np.testing.assert_array_equal(np.asarray(s1.pipeline_state.userdata), first0)  # this episode's


def test_workspace_heldout_set_is_fixed_valid_interleaved_and_a_prefix_stream():
    a = heldout_workspace_layouts(300)
    b = heldout_workspace_layouts(30)
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa[:30], fb)
    assert a.active.sum(-1).tolist() == [1, 2, 3] * 100 and a.found.all()
    s = load_scene("A", W.WORKSPACE_XML)
    assert not any(np.any(v) for v in W.workspace_violations(s, a).values())
    assert len({tuple(t) for t in a.target.tolist()}) == 300
    other = heldout_workspace_layouts(30, seed=HELDOUT_SEED + 1)
    assert not np.allclose(other.target, b.target)
    # Pinned: a JAX release that changed threefry's stream, or a change of the layout
    # rules, would move the benchmark (the capsule start-clearance rule moved it once).
    # Not bit for bit: the draw's float32 trigonometry is XLA's, whose last bit differs
    # between CPUs and levels (1 ulp, 3e-8, between -O0 and the default here); 1e-6 is ~30
    # ulps, and a different draw or rule moves a coordinate by centimetres or more.
    np.testing.assert_allclose(a.target[0], [0.2078655, 0.41840833, 0.36041439], atol=1e-6)
    assert heldout_for("A", {"randomize": "workspace"}, 6).target.shape == (6, 3)
    assert heldout_for("A", {}, 6).obstacles.shape == (6, 1, 3)


def test_workspace_heldout_set_is_disjoint_from_training_draws(env):
    keys = jax.random.split(jax.random.PRNGKey(0), 2048)
    s = jax.jit(jax.vmap(env.reset))(keys)
    train = np.asarray(s.pipeline_state.mocap_pos)[:, env.scene.target_mocap]
    held = heldout_workspace_layouts(900).target
    assert np.linalg.norm(train[:, None] - held[None], axis=-1).min() > 1e-5


def test_kinematics_use_a_workspace_layouts_radii():
    s = load_scene("A", W.WORKSPACE_XML)
    near = s.home_ee + np.array([0.0, 0.0, 0.15], np.float32)
    lay = lambda r, on: W.WorkspaceLayout(np.array([0.6, 0.3, 0.2], np.float32),  # noqa: E731
                                          np.stack([near, W.PARK, W.PARK]).astype(np.float32),
                                          np.array([r, 0.05, 0.05], np.float32),
                                          np.array([on, False, False]), np.array(True))
    q = s.home_qpos[:6]
    assert not ArmKinematics(s, lay(0.05, True)).in_collision(q)
    assert ArmKinematics(s, lay(0.2, True)).in_collision(q)
    assert not ArmKinematics(s, lay(0.2, False)).in_collision(q)


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_ompl_adapter_solves_an_easy_workspace_layout():
    s = load_scene("A", W.WORKSPACE_XML)
    # Target of scene A's default layout; one small obstacle well off the straight path.
    lay = W.WorkspaceLayout(np.array([0.618, 0.333, 0.135], np.float32),
                            np.stack([[0.3, -0.3, 0.4], W.PARK, W.PARK]).astype(np.float32),
                            np.array([0.03, 0.05, 0.05], np.float32),
                            np.array([True, False, False]), np.array(True))
    r = ompl_adapter.plan(s, lay, time_limit=10.0)
    assert r.success, r.reason
    exact = ArmKinematics(s, lay)
    assert not any(exact.in_collision(q) for q in r.joint_path)
    assert np.linalg.norm(exact.ee(r.joint_path[-1]) - lay.target) < 0.05


class _Crash(BaseException):
    """Stands for a kill: nothing in the runner catches it."""


@pytest.mark.slow
def test_workspace_curriculum_trains_from_the_cli_resumes_after_a_crash_and_is_judged_per_count(
        tmp_path, capsys, monkeypatch):
    """`mjxreward train --env-param randomize=workspace --env-param curriculum=...` (tiny),
    crashed right after writing checkpoint 4 and resumed from disk with `--resume`; then
    `mjxreward eval RUN --layouts heldout` on the workspace set: figures overall and per
    obstacle count.

    The crash and the resume are in this process, so the resume reuses the traced program
    and the level can only come back through the checkpoint. A SIGKILL and a resume in a
    fresh process are tests/test_cli.py's (scene A); that the workspace curriculum state
    gets the same checkpoint structure in two processes is tests/test_checkpoint.py's.

    The curriculum's rule with threshold 0 raises the level at every decision. Every env's
    episode is truncated at 10 steps (2 iterations of 5), so each of iterations 3, 5, 7 and
    9 counts 8 ended episodes: a decision each (min_episodes 8). The floor (ramp_steps 800,
    40 env steps per iteration) lifts the level to 0.05 i at iteration i: 0.1 at 2, so the
    rises give 0.35, 0.6, 0.85 and 1.0 (capped). The floor needs the runner's env steps;
    a resume that lost the checkpointed level would restart it after iteration 4 and give
    0.25 (floor 0.25 at iteration 5, one rise from 0), not 0.6."""
    import json

    from mjxreward import cli
    from mjxreward.runner import checkpoint

    out = tmp_path / "ws"
    curriculum = {"threshold": 0.0, "step": 0.25, "min_episodes": 8, "ramp_steps": 800}
    args = ["train", "--scene", "A", "--reward", "sa", "--seeds", "1", "--num-envs", "8",
            "--num-minibatches", "2", "--unroll-length", "5", "--timesteps", "400",
            "--policy-hidden", "8", "--value-hidden", "8", "--eval-interval", "2",
            "--eval-episodes", "2", "--episode-length", "10", "--checkpoint-interval", "2",
            "--quiet", "--env-param", "randomize=workspace",
            "--env-param", f"curriculum={curriculum!r}", "--out", str(out)]
    save = checkpoint.Checkpointer.save

    def save_then_crash(self, step, *a, **k):
        save(self, step, *a, **k)
        if step == 4:
            raise _Crash

    with monkeypatch.context() as m:
        m.setattr(checkpoint.Checkpointer, "save", save_then_crash)
        with pytest.raises(_Crash):
            cli.main(args)
    assert checkpoint_steps(out) == [2, 4]
    cli.main(["train", "--resume", str(out), "--quiet"])
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["config"]["env_overrides"] == {"randomize": "workspace", "curriculum": curriculum}
    assert cfg["obs_size"] == 36
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [0, 2, 4, 6, 8, 10]
    np.testing.assert_allclose([r["curriculum_level"] for r in rows], [0.0, 0.1, 0.35, 0.6, 0.85, 1.0],
                               atol=1e-6)
    capsys.readouterr()
    cli.main(["eval", str(out), "--layouts", "heldout", "--heldout-n", "6"])
    held = json.loads(capsys.readouterr().out)
    assert held["set"] == "workspace" and held["layouts"] == 6
    assert {int(k): v["layouts"] for k, v in held["by_obstacles"].items()} == {1: 2, 2: 2, 3: 2}
    for figures in (held, *held["by_obstacles"].values()):  # every failed layout, classified once
        failed = round(figures["layouts"] * (1 - figures["success_rate"]))
        assert sum(figures["failures"].values()) == failed, figures
    assert 0.0 <= held["success_rate"] <= 1.0 and (out / "heldout.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_bench_planner_on_the_workspace_set_writes_figures_per_count_with_provenance(tmp_path, capsys):
    import json

    from mjxreward.bench import planner

    out = tmp_path / "planner.json"
    planner.main(["--workspace", "--layouts", "3", "--time-limit", "2", "--json", str(out)])
    printed = capsys.readouterr().out
    assert "workspace: 3 held-out layouts" in printed and "3 obstacle(s) (1)" in printed
    doc = json.loads(out.read_text())
    assert doc["set"] == "workspace" and doc["layouts"] == 3
    assert sorted(doc["by_obstacles"]) == ["1", "2", "3"]
    assert all(doc["by_obstacles"][k]["layouts"] == 1 for k in "123")
    assert {"command", "date", "git", "versions", "machine"} <= set(doc["provenance"])
    assert 0.0 <= doc["ompl"]["success"] <= 1.0 and doc["ompl"]["seconds_per_query"] > 0
