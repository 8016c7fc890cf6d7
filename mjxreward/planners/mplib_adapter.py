"""mplib's RRT-Connect on an arm scene: a compiled planner, the second anchor beside OMPL.

mplib (0.2.1) plans with OMPL's RRT-Connect in C++ and checks states and segments with FCL,
so no Python runs per collision check (OMPL's Python bindings here call
:class:`~mjxreward.planners.kinematics.ArmKinematics` for each one). It needs NumPy < 2,
which JAX cannot share, so it runs in its own virtual environment (``make venv-mplib``
builds ``.venv-mplib``; ``MJXREWARD_MPLIB_PYTHON`` names another interpreter) as
:mod:`~mjxreward.planners.mplib_worker`, one process for many queries.

The problem is the one OMPL's ``region`` configuration gets:

- the arm: :func:`~mjxreward.planners.urdf.arm_urdf` (each capsule a cylinder and two
  spheres; no self-collision, as in the env), the obstacles as FCL spheres of the layout's
  radii and the floor as a box, all at margin 0 (FCL answers contact or not);
- the goal: IK solutions drawn from the env's whole success region by
  :class:`~mjxreward.planners.goals.GoalRegion`, more drawn between slices of the time
  limit (:data:`SLICE` s each). mplib restarts its trees at each slice, where OMPL's
  ``region`` keeps them;
- the range: 0.5 rad, OMPL's tuned range (docs/protocol.md);
- the check: mplib checks segments at OMPL's default resolution (1% of the joint space's
  extent, 0.29 rad here; its Python API does not set it), so each path it returns must
  pass the same certified check at margin 0 (:func:`~mjxreward.planners.certify.certify_path`)
  as every planner's; a path that fails it is dropped and mplib plans again, while the
  time limit lasts;
- the shortening: mplib's one simplification pass (``shorten`` > 0 adds further passes, its
  ``simplify_path``, for that many seconds after the path is found; 0 was chosen on the
  planner-tuning layouts, docs/protocol.md);
- the charge: goal draws, the IPC, planning, simplification and the certified checks.
"""

from __future__ import annotations

import functools
import json
import os
import pathlib
import subprocess
import tempfile
import time

import numpy as np

from mjxreward.envs.scene import ArmScene, Layout
from mjxreward.planners.certify import certify_path
from mjxreward.planners.goals import GoalRegion
from mjxreward.planners.kinematics import ArmKinematics
from mjxreward.planners.hybrid import dense_path
from mjxreward.planners.ompl_adapter import PlanResult
from mjxreward.planners.urdf import arm_srdf, arm_urdf

#: The interpreter of mplib's environment, when not ``.venv-mplib`` at the repository root.
PYTHON_VAR = "MJXREWARD_MPLIB_PYTHON"
#: RRT-Connect's range, rad (OMPL's, chosen by the written rule: results/planner/range_tuning).
RANGE = 0.5
#: Seconds of planning between two rounds of goal draws (OMPL's ``region`` slice).
SLICE = 0.05
#: IK draws per round (OMPL's ``region`` configuration's).
DRAWS = 4
#: Seconds of further simplification after a path is found: 0, mplib's one pass, chosen on
#: the planner-tuning layouts over 1 s of further passes (docs/protocol.md, "mplib's
#: shortening": both solved 299 of 300, paths within 3 %, one pass 25 ms against 32 ms).
SHORTEN = 0.0
_WORKER = pathlib.Path(__file__).with_name("mplib_worker.py")


def python() -> str | None:
    """The interpreter that runs mplib: ``$MJXREWARD_MPLIB_PYTHON``, else the repository's
    ``.venv-mplib/bin/python``; ``None`` if neither exists."""
    named = os.environ.get(PYTHON_VAR)
    if named:
        return named
    local = pathlib.Path(__file__).resolve().parents[2] / ".venv-mplib" / "bin" / "python"
    return str(local) if local.exists() else None


@functools.lru_cache(maxsize=None)
def _imports(exe: str) -> bool:
    try:
        return subprocess.run([exe, "-c", "import mplib"], capture_output=True, timeout=120).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def available() -> bool:
    """Whether an interpreter with mplib is found (:func:`python`)."""
    exe = python()
    return exe is not None and _imports(exe)


class MplibPlanner:
    """One mplib process planning queries on ``scene`` (a context manager).

    Args:
      scene: the loaded scene (a ``WorkspaceLayout`` query needs the workspace model's).
      seed: seeds mplib's OMPL (given ``seed + 1``: OMPL ignores 0) for the process.
      shorten: seconds of further simplification after a path is found (:data:`SHORTEN`).

    Raises:
      RuntimeError: no interpreter with mplib (:func:`available`), or the worker did not
        start; the message says how to build the environment.
    """

    def __init__(self, scene: ArmScene, seed: int = 0, shorten: float = SHORTEN,
                 canonical_goals: bool = False):
        exe = python()
        if exe is None or not _imports(exe):
            raise RuntimeError(f"mplib is not available: run `make venv-mplib` (mplib 0.2.1 with "
                               f"numpy<2 in .venv-mplib) or set {PYTHON_VAR}")
        self.scene, self.shorten, self.canonical_goals = scene, float(shorten), bool(canonical_goals)
        self._dir = tempfile.TemporaryDirectory(prefix="mjxreward-mplib-")
        urdf, srdf = pathlib.Path(self._dir.name, "arm.urdf"), pathlib.Path(self._dir.name, "arm.srdf")
        urdf.write_text(arm_urdf(scene))
        srdf.write_text(arm_srdf(scene))
        self._proc = subprocess.Popen([exe, str(_WORKER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True, bufsize=1)
        reply = self._call({"urdf": str(urdf), "srdf": str(srdf), "seed": int(seed) + 1})
        if not reply.get("ready"):
            raise RuntimeError(f"the mplib worker did not start: {reply}")

    def _call(self, msg: dict) -> dict:
        self._proc.stdin.write(json.dumps(msg) + "\n")
        self._proc.stdin.flush()
        line = self._proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the mplib worker ended (exit status {self._proc.poll()})")
        return json.loads(line)

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.stdin.close()
            self._proc.wait(timeout=30)
        self._dir.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def plan(self, layout: Layout, time_limit: float = 1.0, goal_tolerance: float = 0.05,
             seed: int = 0) -> PlanResult:
        """Plans from the home pose into the success region of ``layout``.

        Args:
          layout: the query's target and obstacles (a ``WorkspaceLayout``: radii and
            active slots too).
          time_limit: seconds for goal draws and planning together.
          goal_tolerance: the success radius, m.
          seed: seeds the goal draws.

        Returns:
          A :class:`~mjxreward.planners.ompl_adapter.PlanResult`, its ``seconds`` the
          whole query, the certified check included.
        """
        t0 = time.perf_counter()
        exact = ArmKinematics(self.scene, layout, margin=0.0)
        start = np.asarray(self.scene.home_qpos[:6], np.float64)

        def fail(reason, path=None):
            return PlanResult(False, float("nan"), time.perf_counter() - t0, path, reason)

        if exact.in_collision(start):
            return fail("start pose in collision")
        region = GoalRegion(exact, start, goal_tolerance, np.random.default_rng(seed),
                            canonical=self.canonical_goals)
        while not region.goals and time.perf_counter() - t0 < time_limit:
            region.draw(DRAWS)
        if not region.goals:
            return fail("no collision-free inverse-kinematics solution")
        spheres = [[*map(float, c), float(r)] for c, r in zip(exact.obstacles, exact.radii) if r > 0]
        floor = None if self.scene.floor_z is None else float(self.scene.floor_z)
        why, dense = f"no path within {time_limit} s", None
        while time.perf_counter() - t0 < time_limit:
            left = time_limit - (time.perf_counter() - t0)
            r = self._call({"start": start.tolist(), "goals": [g.tolist() for g in region.goals],
                            "spheres": spheres, "floor_z": floor, "time": min(SLICE, left),
                            "range": RANGE, "shorten": self.shorten})
            if r["path"] is not None:
                # mplib checks segments at OMPL's default resolution (1% of the joint space's
                # 28.8 rad extent here, 0.29 rad), too coarse to trust: a path the certified
                # check refuses is dropped and planning starts again, within the limit.
                waypoints = np.asarray(r["path"], np.float64)
                dense = dense_path(waypoints)
                why = certify_path(exact, waypoints)
                if not why and np.linalg.norm(exact.ee(dense[-1]) - exact.target) >= goal_tolerance:
                    why = "path ends outside the goal region"
                if not why:
                    break
            if time.perf_counter() - t0 < time_limit:
                region.draw(DRAWS)
        if why:
            return fail(why, dense)
        return PlanResult(True, exact.ee_path_length(dense), time.perf_counter() - t0, dense)


def settings() -> dict:
    """What a benchmark log records of this planner's configuration."""
    return {"planner": "mplib RRTConnect (OMPL in C++, FCL checks)", "range": RANGE,
            "slice_seconds": SLICE, "draws_per_slice": DRAWS, "shorten_seconds": SHORTEN, "margin": 0.0,
            "certified_retry": True}


def plan_all(scene: ArmScene, layouts, time_limit: float = 1.0, seed: int = 0,
             shorten: float = SHORTEN, canonical_goals: bool = False) -> list[PlanResult]:
    """Every layout of a list, in order, through one mplib process seeded ``seed``; query
    ``i``'s goal draws seeded ``i`` (as :func:`~mjxreward.planners.ompl_adapter.plan`'s);
    ``canonical_goals`` as :class:`~mjxreward.planners.goals.GoalRegion`'s ``canonical``."""
    with MplibPlanner(scene, seed, shorten, canonical_goals) as p:
        return [p.plan(lay, time_limit, seed=i) for i, lay in enumerate(layouts)]

