"""mplib's RRT-Connect in its own process: the compiled planner beside OMPL's Python one.

mplib 0.2.1 needs NumPy < 2, which this project's JAX cannot share, so it runs in its own
virtual environment (docs/environments.md) and this file is its whole program: it imports
NumPy and mplib only, never ``mjxreward``. :mod:`mjxreward.planners.mplib_adapter` starts it
and speaks JSON lines with it over stdin and stdout:

- first line: ``{"urdf": PATH, "srdf": PATH, "seed": INT}``; the reply is ``{"ready": true}``.
- then one line per call: ``{"start": [6], "goals": [[6], ...], "spheres": [[x, y, z, r],
  ...], "floor_z": Z or null, "time": S, "range": RAD, "shorten": S}``; the reply is ``{"status": TEXT,
  "path": [[6], ...] or null, "seconds": S}``, ``seconds`` measured here around the call.

A call plans with mplib's OMPL RRT-Connect and FCL collision checks (C++ both, no Python
per check) from ``start`` to the nearest reachable of ``goals``, on the arm of the URDF
among the given spheres and, if ``floor_z`` is a number, a floor below that height; with
``shorten`` > 0, a path found is simplified again (mplib's ``simplify_path``) until a pass
gains less than 1 mrad or ``shorten`` seconds have passed since the path was found.
"""

import json
import sys
import time

#: The floor as a box: its top face at ``floor_z``, far wider than the arm's reach (m).
FLOOR_HALF = (5.0, 5.0, 0.5)


def _length(path) -> float:
    """Joint-space length of an (N, 6) path, rad."""
    import numpy as np

    return float(np.linalg.norm(np.diff(np.asarray(path), axis=0), axis=1).sum())


def main() -> None:
    import numpy as np
    import mplib
    from mplib.collision_detection import fcl

    head = json.loads(sys.stdin.readline())
    mplib.set_global_seed(int(head.get("seed", 0)))
    planner = mplib.Planner(urdf=head["urdf"], srdf=head["srdf"], move_group="ee")
    world = planner.planning_world
    print(json.dumps({"ready": True}), flush=True)
    names: list[str] = []
    for line in sys.stdin:
        q = json.loads(line)
        for n in names:
            world.remove_object(n)
        names = []
        for k, (x, y, z, r) in enumerate(q["spheres"]):
            names.append(f"sphere{k}")
            world.add_object(fcl.FCLObject(names[-1], mplib.Pose(p=[x, y, z]),
                                           [fcl.CollisionObject(fcl.Sphere(float(r)))], [mplib.Pose()]))
        if q.get("floor_z") is not None:
            names.append("floor")
            centre = [0.0, 0.0, float(q["floor_z"]) - FLOOR_HALF[2]]
            world.add_object(fcl.FCLObject("floor", mplib.Pose(p=centre),
                                           [fcl.CollisionObject(fcl.Box([2 * h for h in FLOOR_HALF]))],
                                           [mplib.Pose()]))
        t0 = time.perf_counter()
        status, path = planner.planner.plan(
            np.asarray(q["start"], np.float64), [np.asarray(g, np.float64) for g in q["goals"]],
            time=float(q["time"]), range=float(q["range"]), simplify=True)
        ok = status.startswith("Exact solution")
        if ok and q.get("shorten", 0) > 0:
            # More passes of mplib's simplification, until one gains under 1 mrad or the
            # time is spent (an option: the one pass was chosen, docs/protocol.md).
            path, length, found = np.asarray(path), _length(path), time.perf_counter()
            while time.perf_counter() - found < float(q["shorten"]):
                shorter = np.asarray(planner.planner.simplify_path(path))
                new = _length(shorter)
                if new > length - 1e-3:
                    break
                path, length = shorter, new
        seconds = time.perf_counter() - t0
        print(json.dumps({"status": status, "seconds": seconds,
                          "path": np.asarray(path).tolist() if ok else None}), flush=True)


if __name__ == "__main__":
    main()
