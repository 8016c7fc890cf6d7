"""Held-out layouts, planner kinematics, the OMPL adapter and batched layout evaluation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxreward.envs import load_scene
from mjxreward.envs.heldout import HELDOUT_SEED, heldout_layouts
from mjxreward.envs.scene import Layout
from mjxreward.planners import ompl_adapter
from mjxreward.planners.kinematics import ArmKinematics


@pytest.mark.parametrize("name", ["A", "B"])
def test_heldout_layouts_are_fixed_valid_and_a_prefix_stream(name):
    s = load_scene(name)
    a, b = heldout_layouts(name, 300), heldout_layouts(s, 300)
    assert np.array_equal(a.target, b.target) and np.array_equal(a.obstacles, b.obstacles)
    small = heldout_layouts(name, 17)
    assert np.array_equal(small.target, a.target[:17]) and np.array_equal(small.obstacles, a.obstacles[:17])
    bad = s.layout_violations(a)
    assert not any(np.any(v) for v in bad.values())
    other = heldout_layouts(name, 300, seed=HELDOUT_SEED + 1)
    assert not np.array_equal(other.target, a.target)
    assert len({tuple(t) for t in a.target.tolist()}) == 300  # no repeats


def test_heldout_layouts_are_disjoint_from_training_draws():
    """The env's own sampler, under the keys a run's episodes use, never lands on one."""
    s = load_scene("A")
    keys = jax.random.split(jax.random.PRNGKey(0), 4096)
    train = jax.vmap(lambda k: s.sample_layout(k))(keys)
    held = heldout_layouts(s, 1000)
    d = np.linalg.norm(np.asarray(train.target)[:, None] - held.target[None], axis=-1)
    assert d.min() > 1e-5


def test_heldout_bad_size_is_refused():
    with pytest.raises(ValueError, match="n must be an integer >= 1, got 0"):
        heldout_layouts("A", 0)


def test_kinematics_collision_rule_and_inverse_kinematics():
    s = load_scene("A")
    free = ArmKinematics(s, s.default_layout)
    assert not free.in_collision(s.home_qpos[:6])
    # An obstacle centred on the elbow capsule: a collision in the start pose.
    free._forward(s.home_qpos[:6])
    on_arm = Layout(s.default_layout.target, free.data.geom_xpos[s.arm_geoms[2]][None].astype(np.float32))
    assert ArmKinematics(s, on_arm).in_collision(s.home_qpos[:6])
    # A pose with the hand on the floor collides; the IK solution reaches the target.
    low = free.solve_ik([0.5, 0.2, -0.05], s.home_qpos[:6], tolerance=0.02)
    assert low is None or free.in_collision(low)
    q = free.solve_ik(s.default_layout.target, s.home_qpos[:6], tolerance=0.01)
    assert q is not None and np.linalg.norm(free.ee(q) - s.default_layout.target) < 0.01
    # A straight joint-space segment: the end-effector path is at least the chord.
    path = np.linspace(s.home_qpos[:6], q, 50)
    chord = np.linalg.norm(free.ee(q) - free.ee(s.home_qpos[:6]))
    assert free.ee_path_length(path) >= chord - 1e-9


def _checker_cases():
    from mjxreward.envs import workspace as W

    ws = load_scene("A", W.WORKSPACE_XML)
    cases = [(load_scene(n), load_scene(n).default_layout) for n in "AB"]
    return cases + [(ws, jax.tree.map(np.asarray, W.sample_workspace_layout(ws, jax.random.PRNGKey(i), count=c)))
                    for i, c in ((0, 1), (1, 3))]


def test_the_mujoco_checker_gives_the_env_rule_everywhere_and_at_the_boundary():
    """MuJoCo's geom distances decide as the NumPy form of the env's rule does: on random
    configurations, and just either side of the boundary found by bisection with the
    NumPy checker (so agreement is not an accident of far-from-boundary samples)."""
    rng = np.random.default_rng(0)
    for scene, lay in _checker_cases():
        fast, ref = ArmKinematics(scene, lay, 0.01), ArmKinematics(scene, lay, 0.01, checker="numpy")
        assert (fast.checker, ref.checker) == ("mujoco", "numpy")
        qs = rng.uniform(ref.lower, ref.upper, (400, 6))
        hit = [ref.in_collision(q) for q in qs]
        assert [fast.in_collision(q) for q in qs] == hit and 0 < sum(hit) < len(qs)
        free, bad = np.asarray(scene.home_qpos[:6], np.float64), qs[np.argmax(hit)]
        lo, hi = 0.0, 1.0  # along the straight segment from the home pose into a collision
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if ref.in_collision(free + mid * (bad - free)) else (mid, hi)
        assert not fast.in_collision(free + (lo - 1e-6) * (bad - free))
        assert fast.in_collision(free + (hi + 1e-6) * (bad - free))
    with pytest.raises(ValueError, match="checker must be 'auto', 'mujoco' or 'numpy', got 'gpu'"):
        ArmKinematics(scene, lay, checker="gpu")


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
@pytest.mark.parametrize("config", sorted(ompl_adapter.CONFIGS))
def test_every_planner_config_solves_the_default_layout(config):
    s = load_scene("A")
    r = ompl_adapter.plan(s, s.default_layout, time_limit=1.0, config=config)
    assert r.success, r.reason
    exact = ArmKinematics(s, s.default_layout)
    assert not any(exact.in_collision(q) for q in r.joint_path)
    assert np.linalg.norm(exact.ee(r.joint_path[-1]) - s.default_layout.target) < 0.05
    with pytest.raises(ValueError, match="unknown planner config 'fast'"):
        ompl_adapter.plan(s, s.default_layout, config="fast")


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_a_set_range_is_used_and_a_bad_one_refused():
    import dataclasses

    s = load_scene("A")
    cfg = dataclasses.replace(ompl_adapter.CONFIGS["region"], range=0.5)
    r = ompl_adapter.plan(s, s.default_layout, time_limit=1.0, config=cfg)
    assert r.success, r.reason
    for bad in (dataclasses.replace(cfg, range=0.0), dataclasses.replace(cfg, planner="bitstar")):
        with pytest.raises(ValueError, match=r"range must be None or a number > 0 rad for RRT-Connect or RRT\*"):
            ompl_adapter.plan(s, s.default_layout, config=bad)


def test_the_planner_tuning_stream_is_not_the_held_out_set(capsys):
    from mjxreward.bench import planner

    a = planner.queries(None, "A", True, 6, "planner-tuning")[3]
    b = planner.queries(None, "A", True, 6, "heldout")[3]
    assert a.active.sum(-1).tolist() == b.active.sum(-1).tolist() == [1, 2, 3, 1, 2, 3]
    assert not np.any(np.all(np.isclose(a.target[:, None], b.target[None]), -1))
    with pytest.raises(SystemExit) as e:
        planner.main(["--range", "0"])
    assert e.value.code == 2 and "argument --range: '0' is not a number > 0" in capsys.readouterr().err


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_ompl_adapter_solves_an_easy_layout():
    s = load_scene("A")
    r = ompl_adapter.plan(s, s.default_layout, time_limit=10.0)
    assert r.success, r.reason
    exact = ArmKinematics(s, s.default_layout)
    assert not any(exact.in_collision(q) for q in r.joint_path)
    assert np.allclose(r.joint_path[0], s.home_qpos[:6])
    assert np.linalg.norm(exact.ee(r.joint_path[-1]) - s.default_layout.target) < 0.05
    chord = np.linalg.norm(s.default_layout.target - s.home_ee) - 0.05
    assert chord <= r.path_length < 5.0 and r.seconds > 0
    # A target the arm cannot reach without collision: refused, with the reason.
    boxed = Layout(s.default_layout.obstacles[0], s.default_layout.obstacles)
    bad = ompl_adapter.plan(s, boxed, time_limit=1.0)
    assert not bad.success and bad.reason and np.isnan(bad.path_length)


_SEEDED_QUERIES = """
import hashlib, sys
import numpy as np
from mjxreward.envs import load_scene
from mjxreward.envs.heldout import heldout_layouts
from mjxreward.planners import ompl_adapter
ompl_adapter.seed_ompl(3)
s = load_scene("B")
lays = heldout_layouts("B", 2)
h = hashlib.sha256()
for i in range(2):
    # A generous limit: each query solves in under a second on an idle core, and a query
    # cut short by a loaded machine would change the digest for a reason that is not seeding.
    r = ompl_adapter.plan(s, type(lays)(*[np.asarray(f)[i] for f in lays]), time_limit=60.0, seed=i)
    assert r.success, f"query {i}: {r.reason}"
    h.update(np.asarray(r.joint_path).tobytes())
print(h.hexdigest())
"""


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_a_seeded_process_repeats_its_ompl_paths_and_refuses_a_second_seed():
    """Two fresh processes seeded alike plan two scene-B held-out queries to the same
    joint paths (unseeded, OMPL seeds itself from the clock); in this process, a second
    seed is refused, the one in force is accepted again."""
    import subprocess
    import sys

    digests = {subprocess.run([sys.executable, "-c", _SEEDED_QUERIES], capture_output=True,
                              text=True, check=True, timeout=300).stdout.split()[-1]
               for _ in range(2)}
    assert len(digests) == 1
    now = ompl_adapter._SEEDED["seed"]
    now = ompl_adapter.seed_ompl(0) if now is None else now
    assert ompl_adapter.seed_ompl(now) == now
    with pytest.raises(ValueError, match=rf"^OMPL was seeded with {now} in this process already; "
                                         rf"it cannot be re-seeded with {now + 1}$"):
        ompl_adapter.seed_ompl(now + 1)
    with pytest.raises(ValueError, match=r"^seed must be an integer >= 0, got -1$"):
        ompl_adapter.seed_ompl(-1)


def test_evaluate_layouts_batches_one_episode_per_layout(monkeypatch):
    from mjxreward.runner import TrainConfig
    from mjxreward.evaluation import evaluate_layouts, layout_episodes, summarize_layouts
    from mjxreward.runner.inference import Policy, ProgramCache

    monkeypatch.setattr(layout_episodes, "LAYOUT_BATCH", 2)  # 3 layouts: two batches, one padded
    monkeypatch.setattr(layout_episodes, "_PROGRAMS", ProgramCache())  # this test's programs alone

    s = load_scene("A")
    cfg = TrainConfig(scene="A", reward="sparse")
    # Zero torque: the gravity-compensated arm holds its home pose. A target at the hand
    # is reached on the first step; the others are never reached.
    held = heldout_layouts(s, 2)
    lay = Layout(np.concatenate([s.home_ee[None], held.target]),
                 np.concatenate([held.obstacles[:1], held.obstacles]))
    # A policy as a value whose weights are program arguments (load_policy's kind).
    still = Policy(params=jnp.zeros(6), apply=lambda w, obs: jnp.broadcast_to(w, obs.shape[:-1] + (6,)))
    r = evaluate_layouts(still, lay, config=cfg, joint_paths=True)
    assert len(layout_episodes._PROGRAMS) == 1
    assert r["success"].tolist() == [1.0, 0.0, 0.0] and r["collision"].tolist() == [0.0, 0.0, 0.0]
    # The joint paths (for the hybrid planner): from the reset, held, at the home pose.
    assert r["qpos"].shape == (3, 151, 6)
    np.testing.assert_allclose(r["qpos"], np.broadcast_to(s.home_qpos[:6], (3, 151, 6)), atol=2e-3)
    assert r["time_to_target"][0] == pytest.approx(0.04) and np.isnan(r["time_to_target"][1:]).all()
    assert np.all(r["path_length"] < 0.01) and r["seconds"] > 0
    assert summarize_layouts(r, lay)["success_rate"] == pytest.approx(1 / 3)
    # The hand stays at home: each episode ends where it started, as far from its target.
    want = np.linalg.norm(np.asarray(lay.target) - s.home_ee, axis=-1)
    np.testing.assert_allclose(r["start_distance"], want, atol=1e-4)
    np.testing.assert_allclose(r["final_distance"], r["start_distance"], atol=2e-3)
    # Streamed through 2 parallel episodes: the first ends at once and its slot plays the
    # third layout; the same figures as the batches (here from a plain callable).
    st = evaluate_layouts(lambda obs: jnp.zeros(6), lay, config=cfg, batch=2)
    for k in ("success", "collision", "time_to_target"):
        np.testing.assert_array_equal(st[k], r[k])
    for k in ("path_length", "start_distance", "final_distance"):  # float rounding apart
        np.testing.assert_allclose(st[k], r[k], atol=1e-6)
    assert st["batch_seconds"].shape == (1,) and st["seconds"] > 0
    # Other weights (a steady torque on the base joint) play in the program compiled for
    # the first ones (the streamed run above compiled one of its own), and the arm turns.
    turned = evaluate_layouts(still.replace(params=jnp.asarray([0.5, 0, 0, 0, 0, 0.0])), lay,
                              config=cfg, joint_paths=True)
    assert len(layout_episodes._PROGRAMS) == 2  # the batches' program and the streamed one
    assert np.abs(turned["qpos"][1:, -1, 0] - s.home_qpos[0]).min() > 0.1


def test_summarize_layouts_per_obstacle_count_by_hand():
    from mjxreward.envs.workspace import WorkspaceLayout
    from mjxreward.evaluation import summarize_layouts

    r = {"success": np.array([1.0, 0.0, 1.0, 1.0]), "collision": np.array([0.0, 1.0, 0.0, 0.0]),
         "path_length": np.array([0.4, 0.9, 0.6, 0.5]),
         "time_to_target": np.array([1.0, np.nan, 2.0, 4.0]), "seconds": 0.2}
    active = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 0], [1, 1, 1]], bool)
    lay = WorkspaceLayout(None, None, None, active, None)
    out = summarize_layouts(r, lay)
    assert out["success_rate"] == 0.75 and out["collision_rate"] == 0.25
    assert out["path_length_median"] == 0.5 and out["time_to_target_median"] == 2.0
    two = out["by_obstacles"][2]
    assert two == {"layouts": 2, "success_rate": 0.5, "collision_rate": 0.5,
                   "path_length_median": 0.6, "time_to_target_median": 2.0}
    assert out["by_obstacles"][1]["path_length_median"] == 0.4 and out["rollout_seconds"] == 0.2


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_the_hybrid_keeps_a_verified_proposal_and_falls_back_where_the_policy_fails():
    from mjxreward.planners import hybrid as H

    s = load_scene("A")
    base = s.default_layout
    kin = ArmKinematics(s, base)
    goal = kin.solve_ik(base.target, s.home_qpos[:6], tolerance=0.01)
    home = np.asarray(s.home_qpos[:6], np.float64)
    line = np.linspace(home, goal, 20)
    # An obstacle on the hand's path halfway along the straight joint-space line.
    blocked = Layout(base.target, kin.ee(line[10])[None].astype(np.float32) + np.float32([0, 0, 0.02]))
    ok = ompl_adapter.plan(s, base, time_limit=1.0, config="tuned")
    assert ok.success
    T = len(ok.joint_path) + 10  # control steps of the stand-in episodes

    def episode(path):  # an env episode's qpos: the path, then held
        return np.concatenate([path, np.repeat(path[-1:], T + 1 - len(path), 0)])

    lays = [base, blocked, base]
    # OMPL's verified path stands in for a successful policy episode.
    policy = {"qpos": np.stack([episode(ok.joint_path), episode(line), episode(line)]),
              "success": np.array([1.0, 1.0, 0.0])}
    got = H.hybrid(s, lays, policy, time_limit=1.0)
    assert [r.source for r in got[:1]] == ["policy"] and got[0].reason == ""
    assert got[0].path_length == pytest.approx(
        ArmKinematics(s, base).ee_path_length(H.dense_path(H.proposal(policy["qpos"][0], 1.0))))
    # The colliding proposal and the failed episode go to OMPL, which solves both.
    assert got[1].reason.startswith("the proposal collides") and got[1].source == "ompl"
    assert got[2].reason.startswith("the policy did not reach") and got[2].source == "ompl"
    # A policy that fails everywhere: the hybrid is OMPL alone, query for query.
    none = {"qpos": policy["qpos"], "success": np.zeros(3)}
    alone = [ompl_adapter.plan(s, lay, 1.0, seed=i, config="tuned").success for i, lay in enumerate(lays)]
    assert [r.success for r in H.hybrid(s, lays, none, time_limit=1.0)] == alone == [True] * 3


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra: pip install -e ".[planners]"')
def test_the_planning_time_bench_writes_its_sweep_throughput_and_figure(tmp_path, capsys):
    """OMPL at two time limits on two easy layouts: per-limit success, latency, throughput
    in one process and in two spawned ones, the figure and the JSON with provenance."""
    import json

    from mjxreward.bench import planner_time

    planner_time.main(["--scene", "A", "--layouts", "2", "--limits", "0.2,1", "--processes", "2",
                       "--figure", str(tmp_path / "t.png"), "--json", str(tmp_path / "t.json")])
    doc = json.loads((tmp_path / "t.json").read_text())
    assert [r["time_limit"] for r in doc["ompl"]] == [0.2, 1.0] and doc["policy"] is None
    for r in doc["ompl"]:
        assert 0 <= r["success"] <= 1 and r["latency"]["median"] > 0
        assert r["throughput_one_process"] > 0 and r["throughput_2_processes"] > 0
    assert {"command", "date", "git", "versions"} <= set(doc["provenance"])
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    assert "OMPL tuned at 0.2 s: success" in capsys.readouterr().out


def test_bench_planner_hybrid_charges_each_query_its_own_rollout(monkeypatch, tmp_path, capsys):
    """`bench planner --run RUN --hybrid` with the policy's rollout and OMPL stood in (their
    own tests are above): query 0's target is at the hand, so the held home pose verifies;
    query 1 the policy failed, so OMPL answers it. Each query's latency adds its own
    batch-1 rollout time, and the JSON and the printout carry the figures."""
    import json

    from mjxreward.bench import planner
    from mjxreward.planners import hybrid as H
    from mjxreward.planners.ompl_adapter import PlanResult
    import mjxreward.evaluation as evaluation

    s = load_scene("A")
    base = s.default_layout
    lay = Layout(np.stack([s.home_ee, base.target]).astype(np.float32),
                 np.stack([base.obstacles, base.obstacles]).astype(np.float32))
    monkeypatch.setattr(planner, "queries", lambda run, scene, ws, n, stream: ("A", False, s, lay))
    home = np.asarray(s.home_qpos[:6], np.float64)

    def fake_plan(scene, layout, limit, *a, **k):
        return PlanResult(True, 0.7, 0.25, np.stack([home, home]))

    def fake_rollout(run, layouts, seed_index=0, joint_paths=False, batch=None):
        out = {"success": np.array([1.0, 0.0]), "collision": np.zeros(2),
               "path_length": np.array([0.0, 0.5]), "time_to_target": np.array([0.04, np.nan]),
               "seconds": 0.02}
        if joint_paths:
            out["qpos"] = np.broadcast_to(home, (2, 5, 6)).copy()
        out["batch_seconds"] = np.array([0.1, 0.3]) if batch == 1 else np.array([0.02])
        return out

    seeds = []
    monkeypatch.setattr("mjxreward.planners.ompl_adapter.plan", fake_plan)
    monkeypatch.setattr("mjxreward.planners.ompl_adapter.seed_ompl", seeds.append)
    monkeypatch.setattr(H, "plan", fake_plan)
    monkeypatch.setattr(evaluation, "evaluate_layouts", fake_rollout)
    planner.main(["--run", str(tmp_path), "--layouts", "2", "--config", "tuned", "--hybrid",
                  "--ompl-seed", "7", "--json", str(tmp_path / "hy.json"),
                  "--records", str(tmp_path / "hy.log"), "--also", "region-bitstar"])
    doc = json.loads((tmp_path / "hy.json").read_text())
    # Seeded before the queries, and again before the extra configuration's (as if alone).
    assert seeds == [7, 7] and doc["ompl_seed"] == 7
    assert doc["also"]["region-bitstar"]["success"] == 1.0
    h = doc["hybrid"]
    assert (h["success"], h["from_policy"], h["from_ompl"]) == (1.0, 1, 1)
    assert h["reasons"] == {"the policy did not reach the target": 1}
    assert doc["policy_latency"]["median"] == pytest.approx(0.2)
    # Query 0: its 0.1 s rollout and the check; query 1: its 0.3 s rollout and OMPL's call.
    assert 0.2 <= h["seconds_median"] < 0.3 and 0.29 <= h["seconds_p95"] < 0.4
    out = capsys.readouterr().out
    assert "policy alone, one query at a time: latency median 0.2000 s" in out
    assert "hybrid (tuned OMPL fallback): success 1.000 (1 from the policy, 1 from OMPL)" in out
    # The per-query records: every planner charged its whole query, a failure its reason.
    from mjxreward.bench.records import read_log

    recs = {(r.planner, r.layout): r for r in read_log(tmp_path / "hy.log")}
    assert sorted(recs) == [("hybrid", 0), ("hybrid", 1), ("ompl-region-bitstar", 0),
                            ("ompl-region-bitstar", 1), ("ompl-tuned", 0), ("ompl-tuned", 1),
                            ("policy", 0), ("policy", 1)]
    assert [recs["ompl-tuned", i].time for i in (0, 1)] == [0.25, 0.25]
    assert recs["policy", 0].solved and 0.1 <= recs["policy", 0].time < 0.2
    assert recs["policy", 0].joint_path_length == 0.0 and recs["policy", 0].clearance > 0
    # A path of zero length executes in no time; an unsolved query has no execution figures.
    assert (recs["policy", 0].duration, recs["policy", 0].jerk) == (0.0, 0.0)
    assert np.isnan(recs["policy", 1].duration) and np.isnan(recs["policy", 1].jerk)
    assert not recs["policy", 1].solved and recs["policy", 1].reason == "did not reach the target"
    assert 0.3 <= recs["policy", 1].time < 0.4
    assert recs["hybrid", 1].solved and recs["hybrid", 1].ee_path_length == 0.7
    assert recs["hybrid", 1].time >= 0.3 and recs["hybrid", 1].obstacles == 1
    assert "policy vs hybrid: both 1, only policy 0, only hybrid 1, neither 0" in out
    assert f"records: {tmp_path / 'hy.log'}" in out


@pytest.mark.parametrize("flag, value, message", [
    ("--batch", "0,32", "argument --batch: must be comma-separated integers in [1, 1024], got '0,32'"),
    ("--limits", "1,x", "argument --limits: must be comma-separated numbers > 0, got '1,x'"),
])
def test_planner_time_refuses_bad_lists_with_one_line(flag, value, message, capsys):
    from mjxreward.bench import planner_time

    with pytest.raises(SystemExit) as e:
        planner_time.main([flag, value])
    assert e.value.code == 2 and capsys.readouterr().err.strip().endswith(message)
