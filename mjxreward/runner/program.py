"""The compiled, vmapped, sharded program every algorithm builds.

All seeds of a configuration train in **one** XLA program: an agent supplies pure per-seed
``init_one(key)`` and ``train_iteration(state) -> (state, metrics)``, and a state with
``normalizer`` and ``params.policy`` for the deterministic policy; :class:`CompiledProgram`
``jax.vmap``-s them over a leading seed axis, evaluates every seed's policy in one batch of
episodes (:meth:`CompiledProgram.eval_seeds`) and compiles both once, ahead of time (so the
compile is timed and never repeated), from their ``jax.export`` form, which
:mod:`mjxreward.runner.traced` keeps on disk so that the next process of the same
configuration does not trace them again. The seed axis -- and,
when the seeds do not fill the devices, the env axis -- is sharded over a
``jax.sharding.Mesh`` of all devices (``('seed', 'env')``); jit's SPMD partitioner spreads
the work.

The runner never names an algorithm: each agent module registers itself
(:func:`mjxreward.runner.registry.register_agent`) and :func:`make_program` looks the
config's algorithm up.
"""

from __future__ import annotations

import abc
import json
import math
import time
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax import envs as brax_envs
from brax.envs.wrappers import training as brax_wrappers
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from mjxreward.envs.registry import make_env, scene_factory
from mjxreward.runner.checkpoint import stable_json
from mjxreward.runner import traced
from mjxreward.runner.config import TrainConfig
from mjxreward.runner.inference import Policy, shapes_key
from mjxreward.runner.registry import get_agent
from mjxreward.runner.rollout import episodes_to_play, eval_rollout, summarize_eval

# ----------------------------------------------------------------------------- devices


def seed_keys(config: TrainConfig) -> jax.Array:
    """``(runs, 2)`` PRNG keys; seed ``i`` of the run uses ``PRNGKey(config.seed + i)``, the
    same for every member of a population (run ``r`` is seed ``r % seeds``)."""
    return jnp.stack([jax.random.PRNGKey(config.seed + r % config.seeds) for r in range(config.runs)])


def mesh_shape(seeds: int, num_envs: int, num_devices: int) -> tuple[int, int]:
    """``(seed, env)`` mesh extents: ``gcd(seeds, n)`` devices over seeds, then as many of
    the remaining factor as divide ``num_envs`` over envs (devices beyond stay idle).

    >>> mesh_shape(seeds=2, num_envs=512, num_devices=8)
    (2, 4)
    >>> mesh_shape(seeds=3, num_envs=512, num_devices=2)
    (1, 2)
    """
    d_seed = math.gcd(seeds, num_devices)
    return d_seed, math.gcd(num_envs, num_devices // d_seed)


def make_mesh(seeds: int, num_envs: int, devices=None) -> Mesh:
    """A ``('seed', 'env')`` mesh over ``devices`` (default all), shaped by :func:`mesh_shape`."""
    devices = list(jax.devices() if devices is None else devices)
    d_seed, d_env = mesh_shape(seeds, num_envs, len(devices))
    used = devices[: d_seed * d_env]
    return Mesh(np.array(used, dtype=object).reshape(d_seed, d_env), ("seed", "env"))


def state_shardings(mesh: Mesh, abstract: Any, num_envs: int):
    """Shardings of a stacked training state (a ``flax.struct`` dataclass with an
    ``env_state`` field): every leaf over ``'seed'``; env-batch leaves of ``env_state``
    (second axis ``num_envs``) additionally over ``'env'``."""
    seed = NamedSharding(mesh, P("seed"))
    env_spec = NamedSharding(mesh, P("seed", "env"))

    def env_leaf(x):
        return env_spec if (x.ndim >= 2 and x.shape[1] == num_envs) else seed

    everything = jax.tree.map(lambda _: seed, abstract)
    return everything.replace(env_state=jax.tree.map(env_leaf, abstract.env_state))


def resolve_episode_length(config: TrainConfig, env) -> int:
    """``config.episode_length``, else the env's own ``episode_length``, else 200."""
    if config.episode_length is not None:
        return int(config.episode_length)
    return int(getattr(env, "episode_length", 200))


class FlatLayout(NamedTuple):
    """The row order of a flat ``(seeds * n, ...)`` batch made of a ``(seeds, n, ...)`` one.

    Rows run over (seed block, env block, seed within its block, env within its block),
    the blocks being those of a ``('seed', 'env')`` mesh of ``d_seed x d_env`` devices: each
    device's share of the stacked batch is then one contiguous run of rows, in the mesh's
    device order, so flattening moves no data between devices. (Plain seed-major order
    would split a device's share whenever the env axis is sharded and a device holds more
    than one seed, and XLA would gather the batch at every step.) ``d_seed = d_env = 1``
    is plain seed-major order. Array methods only, so a NumPy array stays one (no XLA).

    >>> lay = FlatLayout(seeds=2, n=4, d_seed=1, d_env=2)
    >>> x = 10 * jnp.arange(2)[:, None] + jnp.arange(4)[None]   # x[s, e] = 10 s + e
    >>> lay.flat(x).tolist()
    [0, 1, 10, 11, 2, 3, 12, 13]
    >>> bool((lay.per_seed(lay.flat(x)) == x).all())
    True
    """

    seeds: int
    n: int
    d_seed: int = 1
    d_env: int = 1

    def flat(self, x):
        """``(seeds, n, ...) -> (seeds * n, ...)`` in this layout's row order."""
        ds, de = self.d_seed, self.d_env
        rest = x.shape[2:]
        x = x.reshape((ds, self.seeds // ds, de, self.n // de) + rest)
        x = x.transpose((0, 2, 1, 3) + tuple(range(4, x.ndim)))
        return x.reshape((self.seeds * self.n,) + rest)

    def per_seed(self, y):
        """The inverse of :meth:`flat`: ``(seeds * n, ...) -> (seeds, n, ...)``."""
        ds, de = self.d_seed, self.d_env
        rest = y.shape[1:]
        y = y.reshape((ds, de, self.seeds // ds, self.n // de) + rest)
        y = y.transpose((0, 2, 1, 3) + tuple(range(4, y.ndim)))
        return y.reshape((self.seeds, self.n) + rest)


def flat_layout(mesh: Mesh, seeds: int, n: int) -> FlatLayout:
    """The :class:`FlatLayout` of ``seeds x n`` rows on ``mesh``: its seed blocks, and its
    env blocks when they divide ``n`` (an evaluation batch need not be sharded)."""
    d_seed, d_env = mesh.shape["seed"], mesh.shape["env"]
    return FlatLayout(seeds, n, d_seed if seeds % d_seed == 0 else 1, d_env if n % d_env == 0 else 1)


def seed_batched_policy(policy_of: Callable, params: Any, seeds: int, n: int,
                        layout: FlatLayout | None = None) -> Callable:
    """A policy over one flat batch of ``seeds * n`` rows, each row handled by its own
    seed's policy ``policy_of(params_i)`` with seed ``i``'s key.

    The envs of all seeds then step as one batch; only the networks are vmapped over seeds.

    Args:
      policy_of: ``params_i -> ((n, ...) obs, key) -> pytree`` of one seed.
      params: a pytree with a leading seed axis of size ``seeds``.
      seeds, n: the seed count and the rows per seed.
      layout: the flat batch's row order (default: seed-major, rows ``[i * n, (i + 1) *
        n)`` are seed ``i``'s).

    Returns:
      ``(obs (seeds * n, ...), keys (seeds, ...)) -> pytree`` with leading ``seeds * n``.

    >>> act = seed_batched_policy(lambda w: lambda o, k: o * w, jnp.array([1.0, 10.0]), 2, 2)
    >>> act(jnp.arange(4.0), jnp.zeros((2, 2), jnp.uint32)).tolist()
    [0.0, 1.0, 20.0, 30.0]
    """
    lay = FlatLayout(seeds, n) if layout is None else layout

    def act(obs, keys):
        out = jax.vmap(lambda p, o, k: policy_of(p)(o, k))(params, lay.per_seed(obs), keys)
        return jax.tree.map(lay.flat, out)

    return act


# ----------------------------------------------------------------------------- program base


#: Fields every agent's per-seed state has: the runner evaluates ``params.policy`` with
#: ``normalizer``, counts ``iteration``, folds ``eval_key`` for the evaluation episodes and
#: shards the env batch ``env_state``.
STATE_FIELDS = ("params", "normalizer", "env_state", "key", "eval_key", "iteration")

#: Metrics every ``train_iteration`` returns: the run loop's non-finite stop reads them
#: (booleans: the losses and the parameters after the update are finite).
REQUIRED_METRICS = ("finite/loss", "finite/params")


class CompiledProgram(abc.ABC):
    """Compiles an agent's per-seed ``init_one``/``train_iteration`` (vmapped over seeds) and
    the evaluation of every seed (:meth:`eval_seeds`): sharded, jitted ahead of time, once.

    The contract of a subclass is three methods; the base does the rest in order and
    checks every part the run loop reads, naming what is missing (a ``TypeError``):

    * :meth:`build` builds the networks, optimisers and losses from ``self.config`` and the
      env's sizes (``self.obs_size``, ``self.action_size``, set before it is called) and sets
      ``make_policy`` (Brax's policy factory, ``make_policy((normalizer, policy_params),
      deterministic)``);
    * :meth:`init_one` and :meth:`train_iteration` are pure per-seed functions; the state
      is a pytree (a ``flax.struct`` dataclass) with the fields of :data:`STATE_FIELDS`
      (``params.policy`` among its parameters, the env batch in ``env_state``), and the
      metrics include :data:`REQUIRED_METRICS`.

    :meth:`train_seeds` may be overridden when an agent batches its seeds itself, and
    :meth:`init_inputs` when ``init_one`` needs per-run values besides the keys.

    Args:
      config: the run's settings.
      env: the raw (unwrapped) Brax env; the base wraps it for training and evaluation.
      devices: the devices of the mesh (default all).

    Attributes:
      config, raw_env, env, eval_env, episode_length, obs_size, action_size: the run.
      mesh, state_sharding, seed_sharding, abstract_state: the device layout.
      compile_seconds: time spent compiling ``step`` and ``evaluate``.
    """

    _step = None

    def __init__(self, config: TrainConfig, env: brax_envs.Env, devices=None):
        self._set_env(config, env)
        self.build()
        self._set_layout(devices)

    @abc.abstractmethod
    def build(self) -> None:
        """Builds what the agent trains with, from ``self.config`` and the env's sizes, and
        sets ``self.make_policy`` (called once, by ``__init__``, before the layout)."""

    def _set_env(self, config: TrainConfig, env: brax_envs.Env) -> TrainConfig:
        """Wraps ``env`` for training (Brax's episode/auto-reset wrappers) and for evaluation,
        and records its sizes; returns ``config``."""
        self.config = config
        self.raw_env = env
        self.episode_length = resolve_episode_length(config, env)
        self.env = brax_wrappers.wrap(env, episode_length=self.episode_length, action_repeat=1)
        self.eval_env = brax_wrappers.EpisodeWrapper(
            brax_wrappers.VmapWrapper(env), self.episode_length, 1
        )
        # On a fixed layout without start noise the config's episodes are all one episode.
        self.eval_episodes = episodes_to_play(env, config.eval_episodes)
        obs_size = env.observation_size
        if not isinstance(obs_size, int):
            raise ValueError(f"only flat array observations are supported, got {obs_size!r}")
        self.obs_size, self.action_size = int(obs_size), int(env.action_size)
        return config

    @abc.abstractmethod
    def init_one(self, key: jax.Array) -> Any:
        """The initial training state of one seed (pure; traced under ``vmap``)."""

    def init_inputs(self) -> tuple:
        """What :meth:`init_one` is vmapped over, one leading entry per run: the seeds'
        keys (:func:`seed_keys`); an agent may add per-run values (PPO's population)."""
        return (seed_keys(self.config),)

    @abc.abstractmethod
    def train_iteration(self, state) -> tuple[Any, dict]:
        """One training iteration of one seed: ``state -> (state, {metric: scalar})``."""

    def _set_layout(self, devices=None) -> None:
        """The mesh over ``devices`` and the shardings of the stacked state.

        Raises:
          TypeError: the subclass broke the contract (:meth:`build` set no ``make_policy``,
            or ``init_one``'s state lacks fields of :data:`STATE_FIELDS`).
        """
        name = type(self).__name__
        if not callable(getattr(self, "make_policy", None)):
            raise TypeError(f"{name}.build() must set make_policy (Brax's policy factory)")
        c = self.config
        self.mesh = make_mesh(c.runs, c.num_envs, devices)
        # One vmapped function object for the shapes and the compiled init, so JAX's trace
        # cache serves the second use (the reset's MJX kinematics are traced once).
        self._init_all = jax.vmap(self.init_one)
        abstract = jax.eval_shape(self._init_all, *self.init_inputs())
        missing = [f for f in STATE_FIELDS if not hasattr(abstract, f)]
        if missing or not hasattr(abstract.params, "policy"):
            raise TypeError(f"{name}.init_one must return a state with fields "
                            f"{list(STATE_FIELDS)} and params.policy; missing "
                            f"{missing or ['params.policy']}")
        self.state_sharding = state_shardings(self.mesh, abstract, c.num_envs)
        self.seed_sharding = NamedSharding(self.mesh, P("seed"))
        self.abstract_state = jax.tree.map(
            lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s),
            abstract, self.state_sharding,
        )
        self.compile_seconds = 0.0
        self._step = self._eval = self._init = None

    def compile(self) -> "CompiledProgram":
        if self._step is not None:
            return self
        t0 = time.perf_counter()
        inputs = self.init_inputs()
        init = jax.jit(self._init_all, out_shardings=self.state_sharding)
        self._init = lambda: init(*inputs)
        key = self._store_key()
        self._step = traced.compile_state_program(
            self._train_and_pace, self.abstract_state, self.state_sharding, self.seed_sharding,
            returns_state=True, key=key and (*key, "step"))
        missing = [k for k in REQUIRED_METRICS if k not in self._step.metric_names]
        if missing:
            self._step = None
            raise TypeError(f"{type(self).__name__}.train_iteration must return the metrics "
                            f"{list(REQUIRED_METRICS)} (the run loop's non-finite stop reads "
                            f"them); missing {missing}")
        self._eval = traced.compile_state_program(
            self.eval_seeds, self.abstract_state, self.state_sharding, self.seed_sharding,
            returns_state=False, key=key and (*key, "eval"))
        self.compile_seconds = time.perf_counter() - t0
        return self

    #: Set by :func:`make_program` when it made the env from the config's scene factory.
    env_from_config = False

    def _store_key(self) -> tuple | None:
        """What this program is made of, for :mod:`~mjxreward.runner.traced`'s store: its
        class, configuration and evaluation episodes. None (never stored) for an env given
        by the caller, which the config does not name, or an agent or scene defined outside
        this package, whose source the store's key does not cover."""
        if not self.env_from_config:
            return None
        factory = scene_factory(self.config.scene)
        own = [type(self).__module__, getattr(factory, "__module__", "") or ""]
        if not all(m == "mjxreward" or m.startswith("mjxreward.") for m in own):
            return None
        fingerprint, _ = env_key(self.config)
        return (f"{type(self).__module__}.{type(self).__qualname__}", fingerprint,
                f"{factory.__module__}.{getattr(factory, '__qualname__', factory)}",
                self.eval_episodes, self.episode_length)

    def _train_and_pace(self, state):
        """:meth:`train_seeds`, then the env's ``between_iterations`` hook when it has one
        (``(one seed's env_state, env_steps) -> (env_state, metrics)``; the arm's layout
        curriculum, :mod:`mjxreward.envs.curriculum`), per seed."""
        state, metrics = self.train_seeds(state)
        hook = getattr(self.raw_env, "between_iterations", None)
        if hook is None:
            return state, metrics
        steps = state.iteration.astype(jnp.float32) * float(self.config.steps_per_iteration)
        env_state, extra = jax.vmap(hook)(state.env_state, steps)
        return state.replace(env_state=env_state), {**metrics, **extra}

    def train_seeds(self, state):
        """One iteration of every seed of a stacked state: ``vmap(train_iteration)`` unless
        an agent batches its seeds itself (PPO/A2C step all seeds' envs as one batch)."""
        return jax.vmap(self.train_iteration)(state)

    def eval_policy(self, state) -> Callable:
        """One seed's deterministic ``(obs, key) -> action`` (its normaliser and policy)."""
        policy = self.make_policy((state.normalizer, state.params.policy), deterministic=True)
        return lambda obs, key: policy(obs, key)[0]

    def eval_seeds(self, state) -> dict:
        """Deterministic evaluation of every seed of a stacked state (traceable).

        Each seed plays ``eval_episodes`` fresh episodes, keyed by its ``eval_key`` folded
        with its iteration; one, when the env's episodes are identical
        (:func:`~mjxreward.runner.rollout.episodes_to_play`), which gives the same means. The episodes of all seeds step as **one** env batch of
        ``seeds * eval_episodes``, and only the policies are vmapped over seeds: under a
        seed vmap of a per-seed rollout, JAX would batch the traced MJX step a second
        time (``python -m mjxreward.bench trace`` prints the cost).

        Args:
          state: the stacked training state (leading seed axis ``S``).

        Returns:
          ``{metric: (S,) array}``, the names of :func:`~mjxreward.runner.rollout.summarize_eval`.
        """
        seeds, episodes = self.config.runs, self.eval_episodes
        keys = jax.vmap(jax.random.fold_in)(state.eval_key, state.iteration)
        lay = flat_layout(self.mesh, seeds, episodes)
        starts = lay.flat(jax.vmap(lambda k: jax.random.split(k, episodes))(keys))  # (S * E, 2)
        act = seed_batched_policy(self.eval_policy, state, seeds, episodes, lay)
        per_ep = eval_rollout(self.eval_env, lambda obs: act(obs, keys), keys[0],
                              seeds * episodes, self.episode_length, starts=starts)
        out = summarize_eval({k: lay.per_seed(v) for k, v in per_ep.items()})
        metrics_of = getattr(self.raw_env, "iteration_metrics", None)
        if metrics_of is not None:  # e.g. the curriculum level of the training draws
            out.update(jax.vmap(metrics_of)(state.env_state))
        return out

    def init(self) -> Any:
        """The stacked initial state of every seed (compiled)."""
        self.compile()
        return self._init()

    def step(self, state):
        """One iteration of every seed: ``state -> (state, metrics)``."""
        self.compile()
        return self._step(state)

    def evaluate(self, state):
        """Deterministic evaluation of every seed: ``state -> metrics``."""
        self.compile()
        return self._eval(state)


# ----------------------------------------------------------------------------- building


def make_network(config: TrainConfig, obs_size: int, action_size: int):
    """The networks of ``config``'s algorithm (each has a ``policy_network``)."""
    return get_agent(config.algorithm).make_networks(config, obs_size, action_size)


def env_key(config: TrainConfig) -> tuple:
    """What makes two configs' programs alike, short of their run lengths and logging: the
    config's fingerprint and its scene's factory. The factory itself, not its id(): the key
    holds a reference, so a replaced factory's id can never be reused by a new one and hit
    a stale program."""
    return (json.dumps(stable_json(config.fingerprint()), sort_keys=True),
            scene_factory(config.scene))


_FORWARD: dict[Any, Callable] = {}


def policy_fn(config: TrainConfig, network, normalizer, policy_params) -> Policy:
    """One seed's deterministic policy (normaliser applied) as a :class:`Policy`: called,
    a jitted ``obs -> action``; passed to a jitted function, its weights are arguments.

    Policies of one configuration and parameter shapes share one forward pass (the same
    object), so the programs that take them as arguments are traced and compiled once
    per process for all seeds and checkpoints.
    """
    # Uncommitted copies on the default device: a checkpoint restores its arrays committed
    # to a device, a TrainResult's are not, and jit compiles the two apart.
    params = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), (normalizer, policy_params))
    key = (env_key(config), shapes_key(params))
    if key not in _FORWARD:
        make = get_agent(config.algorithm).make_inference_fn(network)

        def forward(params, obs):
            return make(params, deterministic=True)(obs, jax.random.PRNGKey(0))[0]

        _FORWARD[key] = forward
    return Policy(params=params, apply=_FORWARD[key])


_PROGRAM_CACHE: dict[Any, CompiledProgram] = {}


def make_program(config: TrainConfig, env: brax_envs.Env | None = None, devices=None,
                 cache: bool = True) -> CompiledProgram:
    """Builds (does not yet compile) the program of ``config``.

    Programs are cached per process by everything that shapes them (the config's
    fingerprint, ``eval_episodes``, the scene factory and the devices), so repeated runs
    of one configuration in a process (a resumed run, an experiment grid) compile once.
    An explicit ``env`` bypasses the cache.
    """
    cls = get_agent(config.algorithm).program
    if env is not None:
        return cls(config, env, devices)
    if not cache:
        return _from_config(cls(config, make_env(config), devices))
    devs = tuple(jax.devices() if devices is None else devices)
    key = (env_key(config), config.eval_episodes, tuple((d.process_index, d.id) for d in devs))
    if key not in _PROGRAM_CACHE:
        _PROGRAM_CACHE[key] = _from_config(cls(config, make_env(config), list(devs)))
    return _PROGRAM_CACHE[key]


def _from_config(program: CompiledProgram) -> CompiledProgram:
    """Marks a program whose env the config's scene factory made: only such a program is
    named by its config alone, so only it may be stored (:mod:`~mjxreward.runner.traced`)."""
    program.env_from_config = True
    return program
