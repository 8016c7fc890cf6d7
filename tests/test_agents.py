"""The agent contract: a new algorithm is one module and one import.

``HILL`` below is a whole algorithm -- a (1+1) evolution strategy on PPO's policy network
-- in one file that registers itself, with settings of its own (``sigma``, the
perturbation's std, and ``keep_ties``) that no other agent has. Nothing else in the package
changes: it trains through ``TrainConfig`` and through the CLI (imported by
``MJXREWARD_AGENTS``), whose ``--help`` offers its settings and no other agent's.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from mjxreward import runner
from mjxreward.runner import registry

HILL = '''
"""A (1+1) evolution strategy: perturb the policy, keep whichever scores more reward."""
import dataclasses

import jax
import jax.numpy as jnp
from brax.training import acting
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import networks as ppo_networks
from flax import struct

from mjxreward.agents.ppo import make_networks
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy
from mjxreward.runner.config import AgentSettings, check_bool, check_number
from mjxreward.runner.program import CompiledProgram
from mjxreward.runner.registry import Agent, register_agent

register_scene("toy", make_toy)  # for the test's CLI run: no physics to compile


@dataclasses.dataclass(frozen=True)
class HillSettings(AgentSettings):
    """The strategy's settings.

    Attributes:
      sigma: std of the Gaussian perturbation of every policy parameter.
      keep_ties: whether a trial that scores exactly the old reward replaces it.
    """

    sigma: float = 0.05
    keep_ties: bool = False

    def validate(self, config):
        check_number(self, "sigma", upper=1.0)
        check_bool(self, "keep_ties")


@struct.dataclass
class Params:
    policy: object


@struct.dataclass
class State:
    params: Params
    normalizer: object
    env_state: object
    key: jax.Array
    eval_key: jax.Array
    iteration: jax.Array


class HillProgram(CompiledProgram):
    def build(self):
        self.network = make_networks(self.config, self.obs_size, self.action_size)
        self.make_policy = ppo_networks.make_inference_fn(self.network)

    def init_one(self, key):
        k_pol, k_env, k_eval, k_train = jax.random.split(key, 4)
        norm = running_statistics.init_state(specs.Array((self.obs_size,), jnp.dtype("float32")))
        return State(params=Params(self.network.policy_network.init(k_pol)), normalizer=norm,
                     env_state=self.env.reset(jax.random.split(k_env, self.config.num_envs)),
                     key=k_train, eval_key=k_eval, iteration=jnp.zeros((), jnp.int32))

    def train_iteration(self, state):
        key, k_noise, k_roll = jax.random.split(state.key, 3)
        leaves, tree = jax.tree.flatten(state.params.policy)
        noise = jax.random.split(k_noise, len(leaves))
        trial = jax.tree.unflatten(tree, [x + self.config.agent.sigma * jax.random.normal(k, x.shape)
                                          for x, k in zip(leaves, noise)])

        def score(p):  # the same start states and keys for both: a paired comparison
            pol = self.make_policy((state.normalizer, p), deterministic=True)
            env_state, tr = acting.generate_unroll(self.env, state.env_state, pol, k_roll,
                                                   self.config.unroll_length)
            return env_state, jnp.mean(jnp.sum(tr.reward, axis=0))

        (s_old, r_old), (s_new, r_new) = score(state.params.policy), score(trial)
        better = (r_new >= r_old) if self.config.agent.keep_ties else (r_new > r_old)
        pick = lambda a, b: jax.tree.map(lambda x, y: jnp.where(better, x, y), a, b)
        policy = pick(trial, state.params.policy)
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(policy)]))
        return state.replace(params=Params(policy), env_state=pick(s_new, s_old), key=key,
                             iteration=state.iteration + 1), {
            "train/episode_return": jnp.maximum(r_new, r_old), "finite/loss": jnp.isfinite(r_new),
            "finite/params": finite}


register_agent(Agent(name="hill", program=HillProgram, make_networks=make_networks,
                     make_inference_fn=ppo_networks.make_inference_fn, settings=HillSettings,
                     summary="a (1+1) evolution strategy"))
'''

TINY = dict(scene="toy", reward="position", seeds=2, num_envs=16, unroll_length=8,
            timesteps=16 * 8 * 6, episode_length=30, eval_interval=3, eval_episodes=8,
            policy_hidden=(16,), value_hidden=(16,))


@pytest.fixture
def hill(tmp_path, monkeypatch):
    (tmp_path / "hill_agent.py").write_text(HILL)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    importlib.import_module("hill_agent")
    yield tmp_path
    registry._AGENTS.pop("hill", None)
    sys.modules.pop("hill_agent", None)


def test_an_algorithm_in_one_file_trains_through_trainconfig_and_the_cli(hill, tmp_path):
    cfg = runner.TrainConfig(algorithm="hill", **TINY)
    assert type(cfg.agent).__name__ == "HillSettings" and cfg.agent.to_dict() == {
        "sigma": 0.05, "keep_ties": False}  # its defaults, and no other agent's settings
    assert cfg.sigma == 0.05 and "learning_rate" not in cfg.to_dict()
    assert runner.TrainConfig(algorithm="hill", sigma=0.1, **TINY).agent.sigma == 0.1
    with pytest.raises(ValueError, match="sigma must be a finite number > 0 and <= 1.0, got 2.0"):
        runner.TrainConfig(algorithm="hill", **{**TINY, "sigma": 2.0})
    with pytest.raises(ValueError, match=r"num_epochs is not a setting of algorithm 'hill' \(it "
                                         r"is one of a2c, ppo\)"):
        runner.TrainConfig(algorithm="hill", num_epochs=2, **TINY)
    with pytest.raises(ValueError, match="sigma is not a setting of algorithm 'ppo' .it is one of hill"):
        runner.TrainConfig(sigma=0.1)
    result = runner.train(cfg.replace(keep_ties=True), run_dir=tmp_path / "py", verbose=False)
    assert result.iterations == 6 and {r["seed"] for r in result.history} == {0, 1}
    assert [r["iteration"] for r in result.history if r["seed"] == 0] == [0, 3, 6]
    saved = json.loads((tmp_path / "py" / "config.json").read_text())["config"]
    assert (saved["sigma"], saved["keep_ties"]) == (0.05, True)
    assert runner.rundir.read_run_config(tmp_path / "py")[0].agent == cfg.agent.replace(keep_ties=True)
    # The CLI sees it too, from the environment variable alone, with its own options.
    env = dict(os.environ, MJXREWARD_AGENTS="hill_agent",
               PYTHONPATH=os.pathsep.join([str(hill), os.environ.get("PYTHONPATH", "")]))
    cli = [sys.executable, "-m", "mjxreward.cli", "train", "--scene", "toy", "--reward",
           "position", "--algorithm", "hill"]
    helptext = subprocess.run(cli + ["--help"], capture_output=True, text=True, timeout=600,
                              env=dict(env, COLUMNS="200")).stdout
    assert "--sigma FLOAT" in helptext and "--keep-ties" in helptext
    assert "--num-epochs" not in helptext and "--batch-size" not in helptext
    assert "--learning-rate" not in helptext
    out = tmp_path / "cli"
    p = subprocess.run(cli + ["--seeds", "1", "--num-envs", "16", "--unroll-length", "8",
                              "--timesteps", "256", "--episode-length", "30",
                              "--eval-episodes", "4", "--sigma", "0.02", "--out", str(out)],
                       capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    saved = json.loads((out / "config.json").read_text())["config"]
    assert (saved["algorithm"], saved["sigma"], saved["keep_ties"]) == ("hill", 0.02, False)


def test_the_registry_refuses_a_broken_agent_and_a_taken_name():
    ppo = registry.get_agent("ppo")
    with pytest.raises(ValueError, match="'ppo' is already registered"):
        registry.register_agent(registry.Agent(name="ppo", program=object,
                                               make_networks=ppo.make_networks,
                                               make_inference_fn=ppo.make_inference_fn,
                                               settings=ppo.settings))

    @dataclasses.dataclass(frozen=True)
    class Clash(runner.AgentSettings):  # a setting named like a field every agent shares
        seeds: int = 3

    with pytest.raises(ValueError, match=r"settings named like TrainConfig's shared fields: "
                                         r"\['seeds'\]"):
        registry.register_agent(registry.Agent(name="x", program=object, make_networks=None,
                                               make_inference_fn=None, settings=Clash))
    with pytest.raises(ValueError, match=r"unknown algorithm 'trpo'; choose one of \['a2c', "
                                         r"'ddpg', 'ppo', 'sac', 'td3'\]"):
        runner.TrainConfig(algorithm="trpo")

    from mjxreward.envs import make_env

    class NoPolicy(runner.CompiledProgram):  # forgets make_policy
        def build(self):
            pass

        def init_one(self, key):
            return key

        def train_iteration(self, state):
            return state, {}

    cfg = runner.TrainConfig(scene="A", seeds=1, num_envs=8)
    with pytest.raises(TypeError, match=r"^NoPolicy.build\(\) must set make_policy"):
        NoPolicy(cfg, make_env(cfg))

    class NoBuild(runner.CompiledProgram):  # the contract's three methods, less one
        def init_one(self, key):
            return key

        def train_iteration(self, state):
            return state, {}

    with pytest.raises(TypeError, match="abstract class NoBuild with abstract method build"):
        NoBuild(cfg, make_env(cfg))


def test_the_base_names_the_state_fields_and_metrics_an_agent_left_out(hill):
    """HILL less its env batch, then less a metric the run loop reads: each refused with
    the missing names, the metrics before any compile of the program."""
    from typing import Any, NamedTuple

    from mjxreward.envs import make_env
    hill_agent = sys.modules["hill_agent"]
    cfg = runner.TrainConfig(algorithm="hill", **TINY)

    class Partial(NamedTuple):  # HILL's state without its env batch
        params: Any
        normalizer: Any
        key: Any
        eval_key: Any
        iteration: Any

    class NoEnvState(hill_agent.HillProgram):
        def init_one(self, key):
            s = super().init_one(key)
            return Partial(s.params, s.normalizer, s.key, s.eval_key, s.iteration)

    with pytest.raises(TypeError, match=r"NoEnvState.init_one must return a state with "
                                        r"fields .* missing \['env_state'\]$"):
        NoEnvState(cfg, make_env(cfg))

    class NoFiniteParams(hill_agent.HillProgram):
        def train_iteration(self, state):
            state, m = super().train_iteration(state)
            return state, {k: v for k, v in m.items() if k != "finite/params"}

    program = NoFiniteParams(cfg, make_env(cfg))
    with pytest.raises(TypeError, match=r"NoFiniteParams.train_iteration must return the "
                                        r"metrics \['finite/loss', 'finite/params'\].*"
                                        r"missing \['finite/params'\]"):
        program.compile()
    assert program.compile_seconds == 0.0  # refused before XLA compiled anything
