"""OMPL's RRT-Connect on an arm scene: the sampling-based baseline for a learned planner.

A query is one layout. The start is the scene's home pose; the goal region is every
configuration whose end effector lies within ``goal_tolerance`` of the target (the env's
success radius). OMPL is given it in one of two ways (:class:`PlannerConfig`'s ``goal``):
``"states"``, a few collision-free inverse-kinematics solutions aimed at the target itself
(``ompl.base.GoalStates``; the published figures' way), or ``"region"``, goals drawn from
the whole success region by :class:`~mjxreward.planners.goals.GoalRegion` and added while
the planner runs, between slices of its time limit. States are checked by the env's
collision rule with a small ``margin`` (segments between states are checked at a finite
resolution); the simplified path is then certified at margin 0
(:mod:`mjxreward.planners.certify`, inside the query's seconds), so "success" means the
same as in the env.

OMPL is optional (``pip install -e ".[planners]"``, the ``ompl`` 2.0 wheel; its nanobind API
differs from the 1.x tutorials: states come from ``StateSpace.allocState()`` and are set by
index). :func:`available` says whether it is installed.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjxreward.envs.scene import ArmScene, Layout
from mjxreward.planners.certify import certify_path
from mjxreward.planners.goals import GoalRegion
from mjxreward.planners.kinematics import ArmKinematics

#: Fraction of the joint space's extent between checked states of a segment: the 12.6 rad
#: range of each of 6 joints gives an extent of 30.8 rad, so 0.001 checks every 0.03 rad.
CHECK_RESOLUTION = 0.001
#: Clearance kept while planning by the baseline configuration, m (the final path is
#: checked at the env's 0).
MARGIN = 0.01
#: OMPL planners by their configuration name.
PLANNERS = {"rrtconnect": "RRTConnect", "rrtstar": "RRTstar", "bitstar": "BITstar"}
#: The simplified path is interpolated to this many states per radian of its joint-space
#: length before the dense collision check and the end-effector path length.
DENSITY = 50


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """One named way of running OMPL on a query (:data:`CONFIGS`).

    Attributes:
      name: the configuration's name.
      planner: ``"rrtconnect"`` (stops at the first path), ``"rrtstar"`` or ``"bitstar"``
        (asymptotically optimal: refine the path for the whole time limit).
      margin: clearance kept while planning, m (the final path is checked at 0).
      ik_tries: IK starts: the home pose, ``ik_near_start`` of them near it, the rest random.
      ik_near_start: IK starts drawn within ``near_start_spread`` rad of the home pose, so
        that goals close to the start in joint space are among those found.
      near_start_spread: half-width of those starts, rad.
      goals: at most this many IK solutions become goal states.
      nearest_goal_first: order the goal states by joint-space distance from the start
        (RRT-Connect grows a goal tree from the first one first).
      simplify_seconds: time given to shortcutting and smoothing; ``None``: OMPL's default
        single pass.
      checker: the collision checker (``"auto"``: MuJoCo's distances where they apply;
        :class:`~mjxreward.planners.kinematics.ArmKinematics`).
      goal: ``"states"`` (the IK settings above, aimed at the target, at ``margin``) or
        ``"region"`` (the env's whole success region, at the env's margin: see the module
        doc; ``ik_*``, ``near_start_spread``, ``goals`` and ``nearest_goal_first`` unused).
      region_slice: with ``goal="region"``, seconds of planning between two rounds of goal
        draws.
      region_draws: with ``goal="region"``, IK draws per round (the first round repeats
        until a goal is found or the time limit is spent).
      range: the longest step, rad, by which RRT-Connect or RRT* extends a tree (``None``:
        OMPL's default, a fraction of the joint space's extent: about 5.8 rad here).
      anytime: after the first path, shorten it (OMPL's shortcutting and smoothing, whose
        objective is the joint-space path length) for whatever is left of the time limit,
        instead of ``simplify_seconds``: RRT-Connect made an anytime, optimising planner.
      canonical_goals: with ``goal="region"``, goals in canonical form
        (:func:`~mjxreward.planners.goals.canonical_goal`; docs/protocol.md, "Canonical goals").
    """

    name: str
    planner: str = "rrtconnect"
    margin: float = 0.01
    ik_tries: int = 32
    ik_near_start: int = 0
    near_start_spread: float = 0.3
    goals: int = 4
    nearest_goal_first: bool = False
    simplify_seconds: float | None = None
    checker: str = "auto"
    goal: str = "states"
    region_slice: float = 0.05
    region_draws: int = 4
    range: float | None = None
    anytime: bool = False
    canonical_goals: bool = False


#: The configurations: ``baseline`` is the adapter as its published figures were measured
#: (results/workspace/heldout/planner.txt; its collision decisions are the same with either
#: checker, only its time differs: ``checker="numpy"`` reproduces that too); ``tuned`` is
#: RRT-Connect as a careful user runs it; ``rrtstar`` is the tuned setup with an
#: asymptotically optimal planner for path length; ``region`` is the tuned setup given the
#: env's whole success region as its goal (the policy's goal); ``region-anytime`` is
#: ``region`` shortening its path for the rest of its time limit (an optimising baseline:
#: joint-space path length is the objective); ``region-bitstar`` is BIT* (an asymptotically
#: optimal planner, the same objective) on that region, for the whole time limit.
CONFIGS = {c.name: c for c in (
    PlannerConfig("baseline", margin=MARGIN, checker="numpy"),
    PlannerConfig("tuned", margin=0.005, ik_near_start=8, goals=8, nearest_goal_first=True,
                  simplify_seconds=1.0),
    PlannerConfig("rrtstar", planner="rrtstar", margin=0.005, ik_near_start=8, goals=8,
                  nearest_goal_first=True, simplify_seconds=1.0),
    # The range: docs/protocol.md's rule on the planner-tuning layouts (results/planner/range_tuning).
    PlannerConfig("region", margin=0.005, simplify_seconds=1.0, goal="region", range=0.5),
    PlannerConfig("region-anytime", margin=0.005, goal="region", anytime=True, range=0.5),
    PlannerConfig("region-bitstar", planner="bitstar", margin=0.005, goal="region",
                  simplify_seconds=0.1),
)}


# The seed this process gave OMPL (None: none yet). OMPL derives every sampler's seed
# from one generator, seeded once per process before its first sampler exists.
_SEEDED: dict = {"seed": None}


def seed_ompl(seed: int) -> int:
    """Seeds OMPL's random numbers for the rest of this process.

    Every OMPL sampler draws its seed from one process-wide generator, seeded once, before
    the first sampler exists. Seeded, a process that makes the same queries in the same
    order gets the same paths, where the work does not depend on the clock: RRT-Connect with
    OMPL's single simplification pass (the ``baseline`` configuration). A time-bounded
    simplification or an asymptotically optimal planner still does what fits in its time.
    :func:`plan` calls this with its own ``seed`` when nothing has seeded OMPL yet, so a
    benchmark's first query seeds it; call it first to choose the seed.

    Args:
      seed: an integer >= 0 (OMPL is given ``seed + 1``: it ignores a seed of 0).

    Returns:
      The seed in force (the same ``seed``).

    Raises:
      ValueError: ``seed`` is not an integer >= 0, or this process seeded OMPL with another
        seed already (OMPL cannot be re-seeded).

    >>> seed_ompl(-1)
    Traceback (most recent call last):
    ValueError: seed must be an integer >= 0, got -1
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if _SEEDED["seed"] is not None:
        if _SEEDED["seed"] != int(seed):
            raise ValueError(f"OMPL was seeded with {_SEEDED['seed']} in this process already; "
                             f"it cannot be re-seeded with {seed}")
        return _SEEDED["seed"]
    import ompl.util as ou

    ou.RNG.setSeed(int(seed) + 1)
    _SEEDED["seed"] = int(seed)
    return _SEEDED["seed"]


def available() -> bool:
    """Whether the ``ompl`` package is importable."""
    try:
        import ompl.geometric  # noqa: F401
    except ImportError:
        return False
    return True


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """One query's outcome.

    Attributes:
      success: a collision-free path to the goal region was found within the time limit.
      path_length: the end effector's path length along it, m (NaN without one).
      seconds: wall time of the query: inverse kinematics, planning and simplification.
      joint_path: (N, 6) the dense joint-space path, rad (``None`` without one).
      reason: why it failed ("" on success).
    """

    success: bool
    path_length: float
    seconds: float
    joint_path: np.ndarray | None = None
    reason: str = ""


def _goals(kin: ArmKinematics, target, start, tolerance: float, rng, tries: int,
           near: int = 0, spread: float = 0.3, most: int = 4, nearest_first: bool = False) -> list:
    """Collision-free IK solutions for ``target``: from the start, ``near`` starts within
    ``spread`` rad of it, then random restarts, at most ``most``; with ``nearest_first``,
    sorted by joint-space distance from ``start``.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> kin = ArmKinematics(s, s.default_layout)
    >>> qs = _goals(kin, s.default_layout.target, s.home_qpos[:6], 0.05, np.random.default_rng(0),
    ...             16, near=4, most=4, nearest_first=True)
    >>> d = [float(np.linalg.norm(q - s.home_qpos[:6])) for q in qs]
    >>> d == sorted(d) and len(qs) == 4
    True
    """
    start = np.asarray(start, np.float64)
    out = []
    near_starts = [np.clip(start + rng.uniform(-spread, spread, 6), kin.lower, kin.upper)
                   for _ in range(min(near, tries - 1))]
    seeds = [start, *near_starts] + [rng.uniform(kin.lower, kin.upper)
                                     for _ in range(tries - 1 - len(near_starts))]
    for q0 in seeds:
        q = kin.solve_ik(target, q0, tolerance=0.5 * tolerance)
        if q is not None and not kin.in_collision(q):
            out.append(q)
        if len(out) >= most:
            break
    if nearest_first:
        out.sort(key=lambda q: float(np.linalg.norm(q - start)))
    return out


def plan(scene: ArmScene, layout: Layout, time_limit: float = 5.0, goal_tolerance: float = 0.05,
         seed: int = 0, ik_tries: int | None = None, config: str | PlannerConfig = "baseline") -> PlanResult:
    """Plans from the home pose to the target of ``layout`` with OMPL.

    Args:
      scene: the loaded scene.
      layout: the target (3,) and obstacle centres (K, 3), m; or one ``WorkspaceLayout``
        (radii and active slots too; plan on the workspace model's scene).
      time_limit: seconds OMPL may plan (an asymptotically optimal planner uses all of it);
        with ``goal="region"``, seconds for drawing goals and planning together.
      goal_tolerance: the success radius around the target, m.
      seed: seeds the IK restarts, and OMPL itself where nothing in this process has
        (:func:`seed_ompl`).
      ik_tries: IK starts; ``None``: the configuration's.
      config: a name of :data:`CONFIGS` or a :class:`PlannerConfig`.

    Returns:
      A :class:`PlanResult`.
    """
    if isinstance(config, str):
        if config not in CONFIGS:
            raise ValueError(f"unknown planner config {config!r}; choose one of {sorted(CONFIGS)}")
        config = CONFIGS[config]
    if config.planner not in PLANNERS:
        raise ValueError(f"unknown planner {config.planner!r}; choose one of {sorted(PLANNERS)}")
    if config.goal not in ("states", "region"):
        raise ValueError(f"unknown goal {config.goal!r}; choose 'states' or 'region'")
    if config.range is not None and (config.planner == "bitstar" or not config.range > 0):
        raise ValueError(f"range must be None or a number > 0 rad for RRT-Connect or RRT*, got "
                         f"{config.range!r} for {config.planner!r}")
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    if _SEEDED["seed"] is None:
        seed_ompl(seed)
    t0 = time.perf_counter()
    kin = ArmKinematics(scene, layout, margin=config.margin, checker=config.checker)
    start_q = np.asarray(scene.home_qpos[:6], np.float64)

    def fail(reason):
        return PlanResult(False, float("nan"), time.perf_counter() - t0, None, reason)

    if kin.in_collision(start_q):
        return fail("start pose in collision")
    exact = ArmKinematics(scene, layout, margin=0.0)
    region = None
    if config.goal == "region":
        region = GoalRegion(exact, start_q, goal_tolerance, np.random.default_rng(seed),
                            canonical=config.canonical_goals)
        while not region.goals and time.perf_counter() - t0 < time_limit:
            region.draw(config.region_draws)
        goals = region.goals
    else:
        goals = _goals(kin, layout.target, start_q, goal_tolerance, np.random.default_rng(seed),
                       config.ik_tries if ik_tries is None else ik_tries, config.ik_near_start,
                       config.near_start_spread, config.goals, config.nearest_goal_first)
    if not goals:
        return fail("no collision-free inverse-kinematics solution")

    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for i in range(6):
        bounds.setLow(i, float(kin.lower[i]))
        bounds.setHigh(i, float(kin.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    if region is None:
        ss.setStateValidityChecker(lambda s: not kin.in_collision([s[i] for i in range(6)]))
    else:  # the planning margin everywhere but in the goal region, which is the env's
        def valid(s):
            q = [s[i] for i in range(6)]
            return not kin.in_collision(q) or region.contains(q)

        ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(CHECK_RESOLUTION)

    def state(q):
        st = space.allocState()
        for i in range(6):
            st[i] = float(q[i])
        return st

    ss.setStartState(state(start_q))
    goal = ob.GoalStates(si)
    for q in goals:
        goal.addState(state(q))
    ss.setGoal(goal)
    planner = getattr(og, PLANNERS[config.planner])(si)
    if config.range is not None:
        planner.setRange(float(config.range))
    ss.setPlanner(planner)
    if region is None:
        ss.solve(float(time_limit))
    else:
        # OMPL's GoalLazySamples would call Python from its own thread, which waits for the
        # GIL while the planner's thread holds it; so goals are drawn here between slices,
        # and the planner's trees carry over from one slice to the next.
        while not ss.haveExactSolutionPath():
            left = time_limit - (time.perf_counter() - t0)
            if left <= 0:
                break
            ss.solve(float(min(config.region_slice, left)))
            if not ss.haveExactSolutionPath():
                for q in region.draw(config.region_draws):
                    goal.addState(state(q))
        left = time_limit - (time.perf_counter() - t0)
        if config.planner != "rrtconnect" and ss.haveExactSolutionPath() and left > 1e-3:
            ss.solve(float(left))  # an optimising planner refines for the rest of its limit
    if not ss.haveExactSolutionPath():
        return fail(f"no path within {time_limit} s")
    if config.anytime:
        left = time_limit - (time.perf_counter() - t0)
        if left > 1e-3:  # OMPL reads a duration of 0 as "until nothing improves"
            ss.simplifySolution(float(left))
    elif config.simplify_seconds is None:
        ss.simplifySolution()
    else:
        ss.simplifySolution(float(config.simplify_seconds))
    path = ss.getSolutionPath()
    waypoints = np.array([[path.getState(k)[i] for i in range(6)] for k in range(path.getStateCount())])
    # The same final check as the hybrid's proposals, inside the query's time.
    why = certify_path(exact, waypoints)
    path.interpolate(max(2, int(np.ceil(path.length() * DENSITY))))
    dense = np.array([[path.getState(k)[i] for i in range(6)] for k in range(path.getStateCount())])
    seconds = time.perf_counter() - t0
    if why:
        return PlanResult(False, float("nan"), seconds, dense, why)
    if np.linalg.norm(exact.ee(dense[-1]) - np.asarray(layout.target)) >= goal_tolerance:
        return PlanResult(False, float("nan"), seconds, dense, "path ends outside the goal region")
    return PlanResult(True, exact.ee_path_length(dense), seconds, dense)
