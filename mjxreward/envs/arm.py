"""The arm-reaching environments of Xie et al. (2019) on MJX, with Brax's ``Env`` interface.

``make(scene, reward, **overrides)`` returns an :class:`ArmEnv`, a ``brax.envs.base.Env``
(``reset(rng)``, ``step(state, action)``, ``observation_size``, ``action_size``,
``backend``) that runs under ``brax.training.agents.ppo.train.train`` and
``brax.envs.training.wrap``. Everything below is per environment; ``jax.vmap`` adds batch
dims in front.

Observation (float32, size ``21 + 4 K``; K = 1 in scene A (25), 2 in scene B (29)):

====================  ======  =====================================================
slice                 size    content
====================  ======  =====================================================
``[0:6]``             6       joint positions q, rad (shoulder_pan ... wrist_3)
``[6:12]``            6       joint velocities, rad/s
``[12:15]``           3       end-effector position E (site ``ee``), m, world frame
``[15:18]``           3       E->T vector T - E, m
``[18]``              1       D_ET = |T - E|, m
``[19 + 4k : 22+4k]`` 3       E->O_k vector O_k - E (obstacle centre), m, k < K
``[22 + 4k]``         1       D_EO_k surface distance |O_k - E| - radius_k, clipped >= 0
``[19+4K : 21+4K]``   2       the active subtask L one-hot (approach, avoid)
====================  ======  =====================================================

Workspace level (K = 3 slots, size 36): slot k is ``[19+5k : 24+5k]`` = O_k - E, D_EO_k,
radius_k; a parked slot reads (0, 0, 0), 1.0, 0 (docs/environments.md).

Action: ``action_size`` = 6 joint torques, clipped to [-1, 1] and scaled by the motors'
torque limits (150, 150, 150, 28, 28, 28 N m). Gravity is compensated on top by MuJoCo
(``gravcomp`` bodies with ``actuatorgravcomp`` joints, see ``scenes/arm.xml``); the sum is
clamped at the motor limits.

Timesteps: one control step (``control_dt``, default 0.04 s) runs
``k = control_dt / physics_dt`` MJX substeps (``physics_dt``, default 0.01 s, implicit-fast
integrator) in ``lax.scan``; ``control_dt`` must be a whole multiple of ``physics_dt``.
``episode_length`` (default 150 control steps = 6 s) is metadata: time limits come from
Brax's ``EpisodeWrapper`` (pass ``env.episode_length`` to ``ppo.train`` / ``wrap``).

Termination (``done`` = 1): success, D_ET < ``goal_tolerance`` (RewardParams, 0.05 m),
or collision: any arm capsule touching an obstacle or the floor, either in an MJX contact
(dist < 0) at one of the substeps or in the exact capsule/sphere/plane distances of the
state the step ends in (workspace level: exact distances at every substep instead).

Reward: ``mjxreward.rewards.get_reward(reward)(RewardInput, RewardParams)`` on the state
after the step (``motion`` = ee displacement over the step). The :class:`RewardCarry`
lives in ``state.info['reward_carry']``. Brax's ``AutoResetWrapper`` restores only
``pipeline_state`` and ``obs`` at a reset, so the env recognises the first step of an
episode by ``pipeline_state.time == 0`` and re-initialises the carry (and the path
length) there from the restored state. The layout (target and obstacle centres) lives in
``pipeline_state.mocap_pos`` (workspace radii: ``userdata``), restored with the physics.
With ``randomize`` "local"/"workspace" each episode draws a new layout at ``reset`` and,
under the ``AutoResetWrapper``, by replacing ``info['first_pipeline_state']`` /
``info['first_obs']`` with a new draw at the first step of every episode.

Metrics (same keys at reset and step, per step; Brax's eval sums them over an episode):
``success`` (reached, no collision), ``collision``, ``distance`` (D_ET), ``obstacle_distance``
(nearest D_EO), ``path_length`` (ee path so far this episode, m), ``subtask`` (active L),
and ``reward_<term>`` for every term of ``mjxreward.rewards.reward_terms(reward)``.

Defaults: scene-specific ``sequence_length`` (paper: 9 in scene A, 7 in scene B), every
other reward parameter from :class:`~mjxreward.rewards.RewardParams`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from mjxreward.rewards import (
    RewardInput,
    RewardParams,
    get_reward,
    reward_carry_init,
    reward_terms,
)
from mjxreward.envs.scene import SCENES, ArmScene, Layout, commit_eager, load_scene, point_segment_distance
from mjxreward.envs import physics
from mjxreward.envs.curriculum import Curriculum, parse_curriculum
from mjxreward.envs.layouts import make_layout_mode
from mjxreward.envs.settings import ENV_DEFAULTS, RANDOMIZE_LEVELS, SCENE_SEQUENCE_LENGTH, check_settings
from mjxreward.envs.workspace import WORKSPACE_XML

# MJX's step and kinematics, batched once per model structure (mjxreward.envs.physics): every
# program of a scene, whatever its batch, calls one exported module of each, traced once in a
# process and kept on disk where a store is set, instead of batching and lowering MJX's
# physics again for each program (docs/cpu.md has the figures).
#
# A traced module is reused only for equal input types, and a type includes its sharding: in
# the runner's training program the zero-size fields of ``Data`` (``act``, ``userdata``, the
# tendon arrays of a model without tendons) carry the ('seed', 'env') mesh, in its evaluation
# program none. An empty array holds nothing: the physics gets fresh ones and its result the
# caller's back, bit for bit the same run.


def _plain_empties(fn):
    def call(model, d):
        out = fn(model, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype) if x.size == 0 else x, d))
        return jax.tree.map(lambda o, x: x if x.size == 0 else o, out, d)
    return call


_mjx_step = _plain_empties(physics.batched(mjx.step, "step"))
_mjx_kinematics = _plain_empties(physics.batched(mjx.kinematics, "kinematics"))


def _norm(v, axis=-1):
    return jnp.sqrt(jnp.sum(v * v, axis=axis))


class ArmEnv(Env):
    """The reaching task on one scene with one reward variant (see the module doc).

    Build it with :func:`make`. The MJX model is a compile-time constant of ``reset`` and
    ``step`` (closed over, not a jit argument: faster on CPU). ``identical_episodes``:
    fixed layout, no start noise (a deterministic policy plays one episode only).

    >>> import jax
    >>> state = jax.jit(make("A", "sa").reset)(jax.random.PRNGKey(0))
    >>> state.obs.shape, round(float(state.metrics["distance"]), 3)  # start distance to T, m
    ((25,), 0.359)
    """

    def __init__(
        self,
        scene: ArmScene,
        reward: str,
        params: RewardParams,
        *,
        control_dt: float,
        physics_dt: float,
        episode_length: int,
        randomize: str,
        init_noise: float,
        layout: Layout,
        curriculum: Curriculum | None = None,
    ):
        self.scene = scene
        self.reward_name = str(reward).lower()
        self.reward_fn = get_reward(reward)
        self.reward_terms = reward_terms(reward)
        self.params = params
        self.control_dt = float(control_dt)
        self.physics_dt = float(physics_dt)
        self.n_substeps = int(round(control_dt / physics_dt))
        self.episode_length = int(episode_length)
        # The layout's draws, radii and observation (built from the scene's data alone).
        self.layout_mode = make_layout_mode(randomize, scene, layout)
        self.randomize_level = randomize
        self.init_noise = float(init_noise)
        self.identical_episodes = not self.layout_mode.draws and self.init_noise == 0.0
        self.layout = self.layout_mode.layout
        self.curriculum = curriculum  # training draws widen with success (envs.curriculum)
        self.between_iterations = curriculum and curriculum.pace_state  # the runner's hooks
        self.iteration_metrics = curriculum and curriculum.level_of  # (None: no curriculum)

        model = scene.model
        model.opt.timestep = self.physics_dt
        self.mj_model = model
        self.mjx_model = mjx.put_model(model)
        data = mujoco.MjData(model)
        data.qpos[:] = scene.home_qpos
        self._data0 = mjx.put_data(model, data)

        self.num_obstacles = scene.num_obstacles
        self._ee = int(scene.ee_site)
        self._target_mocap = int(scene.target_mocap)
        self._obstacle_mocap = np.asarray(scene.obstacle_mocap)
        self._ctrl_limit = np.asarray(scene.ctrl_limit, np.float32)
        self._home_qpos = np.asarray(scene.home_qpos, np.float32)
        self._arm_geoms = np.asarray(scene.arm_geoms)
        self._arm_half, self._arm_radius = scene.arm_half, scene.arm_radius
        self._has_floor = scene.floor_z is not None
        self._floor_z = scene.floor_z if self._has_floor else 0.0
        self._obs_size = 21 + self.layout_mode.per_obstacle_obs * self.num_obstacles

    # ------------------------------------------------------------ Brax interface

    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return int(self.mj_model.nu)

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        """The control timestep, s."""
        return self.control_dt

    @property
    def sys(self):
        """The MJX model (as Brax pipeline envs expose it)."""
        return self.mjx_model

    # ------------------------------------------------------------ geometry

    def _radii(self, d):
        """(K,) obstacle radii of the episode, m (the layout mode's)."""
        return self.layout_mode.radii(d)

    def _geometry(self, d):
        ee = d.site_xpos[self._ee]
        target = d.mocap_pos[self._target_mocap]
        obstacles = d.mocap_pos[self._obstacle_mocap]
        to_target = target - ee
        d_et = _norm(to_target)
        to_obstacles = obstacles - ee
        d_eo = jnp.maximum(_norm(to_obstacles) - self._radii(d), 0.0)
        return ee, target, obstacles, to_target, d_et, to_obstacles, d_eo

    def _penetration(self, d):
        """True when an arm capsule overlaps an obstacle or the floor (exact geometry)."""
        centre = d.geom_xpos[self._arm_geoms]
        axis = d.geom_xmat[self._arm_geoms][:, :, 2]
        a = centre - self._arm_half[:, None] * axis
        b = centre + self._arm_half[:, None] * axis
        obstacles = d.mocap_pos[self._obstacle_mocap]
        dist = point_segment_distance(obstacles[:, None, :], a[None], b[None])  # (K, n)
        hit = jnp.any(dist < self._arm_radius[None] + self._radii(d)[:, None])
        if self._has_floor:
            low = jnp.minimum(a[:, 2], b[:, 2]) - self._arm_radius
            hit = hit | jnp.any(low < self._floor_z)
        return hit

    def _obs(self, d, active):
        _, _, _, to_target, d_et, to_obstacles, d_eo = self._geometry(d)
        per_obstacle = self.layout_mode.obstacle_obs(to_obstacles, d_eo, self._radii(d))
        return jnp.concatenate(
            [
                d.qpos,
                d.qvel,
                d.site_xpos[self._ee],
                to_target,
                d_et[None],
                per_obstacle,
                jax.nn.one_hot(active, 2, dtype=jnp.float32),
            ]
        ).astype(jnp.float32)

    def _carry_init(self, d):
        _, _, _, _, d_et, _, d_eo = self._geometry(d)
        return reward_carry_init(d_et, jnp.min(d_eo), self.params)

    # ------------------------------------------------------------ reset / step

    def _fresh_data(self, rng, layout=None, level=None):
        k_layout, k_q = jax.random.split(rng)
        mode = self.layout_mode
        layout, radii = mode.draw(k_layout, level) if layout is None else mode.given(layout)
        qpos = jnp.asarray(self._home_qpos)
        if self.init_noise > 0:
            qpos = qpos + self.init_noise * jax.random.uniform(k_q, qpos.shape, minval=-1.0, maxval=1.0)
        mocap = self._data0.mocap_pos.at[self._target_mocap].set(layout.target)
        mocap = mocap.at[self._obstacle_mocap].set(layout.obstacles)
        d = self._data0.replace(qpos=qpos, mocap_pos=mocap)
        if radii is not None:
            d = d.replace(userdata=d.userdata.at[: self.num_obstacles].set(radii))
        return _mjx_kinematics(self.mjx_model, d)

    def reset(self, rng: jax.Array) -> State:
        """A new episode: home pose (+ optional noise), default or sampled layout."""
        return self.reset_to(rng, None)

    def reset_to(self, rng: jax.Array, layout: Layout | None) -> State:
        """A new episode on a given layout (``None``: as :meth:`reset`), e.g. one of
        :func:`mjxreward.envs.heldout.heldout_layouts`; jit- and vmap-safe.

        Args:
          rng: a PRNG key (the start-pose noise, when ``init_noise > 0``).
          layout: target (3,) and obstacle centres (K, 3), m; at the workspace level a
            :class:`~mjxreward.envs.workspace.WorkspaceLayout` (radii and active slots too).
        """
        rng, key = jax.random.split(rng)
        d = self._fresh_data(key, layout)
        carry = self._carry_init(d)
        obs = self._obs(d, carry.active)
        _, _, _, _, d_et, _, d_eo = self._geometry(d)
        zero = jnp.zeros((), jnp.float32)
        metrics = {
            "success": zero,
            "collision": zero,
            "distance": d_et,
            "obstacle_distance": jnp.min(d_eo),
            "path_length": zero,
            "subtask": carry.active.astype(jnp.float32),
        }
        metrics.update({f"reward_{t}": zero for t in self.reward_terms})
        info = {"reward_carry": carry, "path_length": zero, "rng": rng}
        if self.curriculum is not None:
            info.update(self.curriculum.init_info())
        return commit_eager(State(d, obs, zero, zero, metrics, info))

    def _substeps(self, d):
        """k MJX steps in ``lax.scan``; also: did any substep see a penetrating contact?"""

        def body(d, _):
            d = _mjx_step(self.mjx_model, d)
            hit = jnp.any(d._impl.contact.dist < 0)
            if self.layout_mode.exact_contacts:
                # The obstacles take no part in MJX contacts here (per-episode radii): the
                # exact distances at each substep's positions stand in for them.
                hit = hit | self._penetration(d)
            return d, hit

        # Flags as scan output, not carry: a constant-start carry is batched twice by vmap.
        d, hits = jax.lax.scan(body, d, None, length=self.n_substeps)
        return d, jnp.any(hits)

    def step(self, state: State, action: jax.Array) -> State:
        """One control step: torques, k substeps, observation, reward, termination.

        Equals ``self.settle(state, *self.physics(state.pipeline_state, action))``: the
        physics, which every reward of a scene shares, then what the reward makes of it.
        """
        return self.settle(state, *self.physics(state.pipeline_state, action))

    def recorded(self, state: State) -> dict:
        """What a recorded episode keeps of each state (videos and failure diagnoses draw
        it; :func:`mjxreward.evaluation.record_episode`): ``qpos`` (nq,) rad, ``mocap_pos``
        (nmocap, 3) m (the target and obstacle bodies), ``userdata`` (nuserdata,) (the
        workspace level's obstacle radii, m) and ``ee`` (3,) m, the hand's position.

        >>> import jax
        >>> env = make("A", "sa")
        >>> kept = jax.eval_shape(env.recorded, jax.eval_shape(env.reset, jax.random.PRNGKey(0)))
        >>> {k: v.shape for k, v in kept.items()}
        {'ee': (3,), 'mocap_pos': (2, 3), 'qpos': (6,), 'userdata': (0,)}
        """
        d = state.pipeline_state
        return {"qpos": d.qpos, "mocap_pos": d.mocap_pos, "userdata": d.userdata,
                "ee": d.site_xpos[..., self._ee, :]}

    def physics(self, data, action: jax.Array):
        """The physics of one control step: ``action`` in [-1, 1] scaled to torques, k MJX
        substeps from ``data`` (an MJX ``Data``), then the kinematics of where they end.

        It reads only the scene (model, torque limits, substeps, how contacts are found),
        not the reward: envs of one scene and layout mode with different rewards step
        alike, so a test of many rewards can compile the physics once.

        Returns:
          ``(data, contact_hit)``: the MJX ``Data`` the step ends in, and whether any
          substep saw a penetrating contact (a bool scalar per env).

        Traced here, not compiled (an MJX step takes seconds to compile on a CPU):

        >>> import jax, jax.numpy as jnp
        >>> env = make("A", "sa")
        >>> s = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
        >>> d, hit = jax.eval_shape(env.physics, s.pipeline_state, jnp.zeros(env.action_size))
        >>> d.qpos.shape, hit.shape, hit.dtype
        ((6,), (), dtype('bool'))
        """
        ctrl = jnp.clip(action, -1.0, 1.0) * self._ctrl_limit
        d, contact_hit = self._substeps(data.replace(ctrl=ctrl))
        return _mjx_kinematics(self.mjx_model, d), contact_hit  # positions of where it ends

    def settle(self, state: State, d, contact_hit) -> State:
        """The rest of :meth:`step` after :meth:`physics`: from the state a step started
        in, the MJX ``Data`` it ended in and its contact flag, the next state's
        observation, reward and its terms, termination, metrics and (under Brax's
        auto-reset) the next episode's start."""
        d0 = state.pipeline_state
        fresh = d0.time == 0  # first step of an episode (also after an auto-reset)
        carry0 = jax.tree.map(
            lambda a, b: jnp.where(fresh, a, b), self._carry_init(d0), state.info["reward_carry"]
        )
        path0 = jnp.where(fresh, 0.0, state.info["path_length"])
        ee0 = d0.site_xpos[self._ee]

        ee, target, obstacles, _, d_et, _, d_eo = self._geometry(d)
        collided = contact_hit | self._penetration(d)
        reached = d_et < self.params.goal_tolerance
        motion = ee - ee0
        inputs = RewardInput(ee, target, obstacles, d_eo, motion, reached, collided, carry0)
        reward, carry, terms = self.reward_fn(inputs, self.params)
        path = path0 + _norm(motion)
        done = (reached | collided).astype(jnp.float32)
        obs = self._obs(d, carry.active)

        metrics = dict(state.metrics)  # keeps keys wrappers add (EpisodeWrapper: 'reward')
        metrics.update({
            "success": (reached & ~collided).astype(jnp.float32),
            "collision": collided.astype(jnp.float32),
            "distance": d_et,
            "obstacle_distance": jnp.min(d_eo),
            "path_length": path,
            "subtask": carry.active.astype(jnp.float32),
        })
        metrics.update({f"reward_{t}": jnp.asarray(terms[t], jnp.float32) for t in self.reward_terms})
        info = dict(state.info)
        info.update(reward_carry=carry, path_length=path)
        if self.layout_mode.draws and "first_pipeline_state" in info:
            # Under Brax's AutoResetWrapper: the next episode starts from a new layout.
            rng, key = jax.random.split(info["rng"])
            level = None
            if self.curriculum is not None:  # metrics still hold the ended episode's last step
                info = self.curriculum.count(info, fresh, state.metrics["success"])
                level = info["curriculum_level"]
            new = self._fresh_data(key, level=level)
            new_obs = self._obs(new, self._carry_init(new).active)
            # Refreshed at the first step of each episode (``fresh``): Brax's EpisodeWrapper
            # sets ``done`` for time limits only after this step returns.
            pick = lambda a, b: jnp.where(fresh, a, b)  # noqa: E731
            info["first_pipeline_state"] = jax.tree.map(pick, new, info["first_pipeline_state"])
            info["first_obs"] = pick(new_obs, info["first_obs"])
            info["rng"] = rng
        return state.replace(
            pipeline_state=d,
            obs=obs,
            reward=jnp.asarray(reward, jnp.float32),
            done=done,
            metrics=metrics,
            info=info,
        )


# ------------------------------------------------------------------ construction


def make(scene="A", reward="sa", **overrides) -> ArmEnv:
    """Builds the environment for ``scene`` ('A'/'B') and ``reward`` (a name of REWARDS).

    Args:
      scene: 'A' (one obstacle) or 'B' (two), case-insensitive.
      reward: a key of :data:`mjxreward.rewards.REWARDS`, case-insensitive.
      **overrides: env settings (``control_dt``, ``physics_dt``, ``episode_length``,
        ``randomize`` (:data:`RANDOMIZE_LEVELS`: "none" = False, "local" = True,
        "workspace"), ``curriculum`` (workspace level: True or a mapping of
        :class:`~mjxreward.envs.curriculum.Curriculum` fields; training layouts widen
        with success), ``init_noise`` (uniform start-pose noise, rad), ``target`` (3,),
        ``obstacles`` (K, 3), ``xml_path`` (a user MJCF replacing the scene's file)), a
        ``params`` RewardParams, and/or fields of RewardParams (e.g.
        ``sequence_length=7``).

    Returns:
      An :class:`ArmEnv`.

    Raises:
      ValueError: for an unknown scene, reward or override, or a bad value (before any
        tracing; :func:`mjxreward.envs.settings.check_settings`).

    >>> env = make("B", "subtask", episode_length=100)
    >>> env.observation_size, env.action_size
    (29, 6)
    """
    s = check_settings(scene, reward, overrides)
    arm_scene = load_scene(s.scene, s.xml_path)
    params = s.params
    if s.scene_scaled:  # the named scene's length, also at the workspace level
        params = params.replace(length_scale=arm_scene.length_scale)
    if s.randomize == "workspace":
        arm_scene = load_scene(s.scene, WORKSPACE_XML)
    layout = arm_scene.check_layout(s.target, s.obstacles)
    curriculum = parse_curriculum(s.curriculum, s.randomize)
    return ArmEnv(
        arm_scene,
        s.reward,
        params,
        control_dt=s.control_dt,
        physics_dt=s.physics_dt,
        episode_length=s.episode_length,
        randomize=s.randomize,
        init_noise=s.init_noise,
        layout=layout,
        curriculum=curriculum,
    )


__all__ = ["ArmEnv", "ENV_DEFAULTS", "RANDOMIZE_LEVELS", "SCENES", "SCENE_SEQUENCE_LENGTH", "make"]
