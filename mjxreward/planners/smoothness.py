"""How smoothly a joint-space path can be executed: its time at the arm's top joint speed
and its dimensionless squared jerk.

Planners hand back paths of very different densities: OMPL and mplib a few simplified
waypoints joined by straight segments, the policy one state per control step. A spline
through the raw points would score the sparse paths as smooth only because their corners
are skipped. So every path is first resampled along its own polyline at one common
spacing (:data:`SPACING`, radians of joint-space arc length), which keeps the executed path
within a fraction of that spacing of the certified one, and a cubic spline ``g(s)`` in the
arc length ``s`` is fitted through the resampled states (the path's geometry). It is then
executed from rest to rest by the minimum-jerk time scaling ``s(t) = L (10 u^3 - 15 u^4 +
6 u^5)``, ``u = t / T``: every planner alike, whatever speed the policy had when its hand
entered the goal ball. ``T`` is the shortest duration at which no joint exceeds the arm's
top joint speed (:data:`TOP_JOINT_SPEED`, about pi rad/s for the UR5e, the speed the arm's
actuators settle at in ``scenes/arm.xml``).

The jerk figure is ``J = T^5 / L^2 * integral of |d3q/dt3|^2 dt`` with ``L`` the arc
length: the usual dimensionless squared jerk, unchanged by a uniform rescaling of time, so
it does not depend on the speed limit. A straight path gives the time scaling's own 720;
corners and curvature raise it. The spacing is the scale over which a corner is rounded,
so figures compare only at the same spacing.
"""

from __future__ import annotations

import math

import numpy as np

#: The arm's top joint speed, rad/s (scenes/arm.xml: the UR5e's).
TOP_JOINT_SPEED = math.pi
#: The common resampling step along every path, rad of joint-space arc length.
SPACING = 0.05


def resample(joint_path, spacing: float = SPACING) -> np.ndarray:
    """The states of a polyline at equal arc-length steps of at most ``spacing``.

    Args:
      joint_path: (N, D) states, rad; consecutive repeats are dropped.
      spacing: the largest step, rad (> 0).

    Returns:
      (M, D): the first and last states and evenly spaced states between them, M >= 2
      (a single state, or a path of zero length, comes back as one state).

    >>> resample([[0.0, 0.0], [1.0, 0.0]], 0.3)[:, 0].round(3).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0 rad, got {spacing!r}")
    q = np.asarray(joint_path, np.float64)
    if q.ndim != 2 or len(q) == 0:
        raise ValueError(f"joint_path must be (N, D) with N >= 1, got shape {q.shape}")
    step = np.linalg.norm(np.diff(q, axis=0), axis=-1)
    q = np.concatenate([q[:1], q[1:][step > 0]])
    if len(q) < 2:
        return q
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=-1))])
    n = max(1, math.ceil(s[-1] / spacing - 1e-9))
    grid = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(grid, s, q[:, j]) for j in range(q.shape[1])], axis=-1)


def smoothness(joint_path, spacing: float = SPACING, speed: float = TOP_JOINT_SPEED,
               samples: int = 64) -> tuple[float, float]:
    """``(duration, s; dimensionless squared jerk)`` of executing a path from rest to rest.

    Args:
      joint_path: (N, D) the path's states, rad (``None``: not solved).
      spacing: the common resampling step, rad (:func:`resample`).
      speed: the top joint speed, rad/s: ``T`` is the shortest duration at which no joint
        exceeds it.
      samples: quadrature points per resampled interval.

    Returns:
      ``(T, J)`` as the module docstring defines them; ``(0.0, 0.0)`` for a path of zero
      length and ``(nan, nan)`` for ``None``.

    A straight path of length L along one joint: the minimum-jerk profile's speed peaks at
    1.875 L / T, so T = 1.875 L / speed, and J = 720:

    >>> T, J = smoothness([[0.0, 0.0], [2.0, 0.0]])
    >>> round(T / (1.875 * 2.0 / math.pi), 6), round(J, 1)
    (1.0, 720.0)
    """
    if joint_path is None:
        return math.nan, math.nan
    if not speed > 0:
        raise ValueError(f"speed must be > 0 rad/s, got {speed!r}")
    from scipy.interpolate import CubicSpline

    q = resample(joint_path, spacing)
    if len(q) < 2:
        return 0.0, 0.0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=-1))])
    # A path that turns back on itself may put two samples a rounding error either side of
    # the turn: the step does not advance the arc length, and the spline needs it to.
    ahead = np.concatenate([[True], np.diff(s) > 0])
    q, s = q[ahead], s[ahead]
    length = float(s[-1])
    g = CubicSpline(s, q, bc_type="not-a-knot" if len(q) > 3 else "natural", axis=0)
    # In the unit time u = t / T: J is the same for every T, so the integral is taken at
    # T = 1 and T only converts the peak speed per unit u into seconds.
    u = np.linspace(0.0, 1.0, samples * (len(q) - 1) + 1)
    su = length * (10 * u**3 - 15 * u**4 + 6 * u**5)
    s1 = length * (30 * u**2 - 60 * u**3 + 30 * u**4)
    s2 = length * (60 * u - 180 * u**2 + 120 * u**3)
    s3 = length * (60 - 360 * u + 360 * u**2)
    g1, g2, g3 = (g(su, k) for k in (1, 2, 3))
    # The chain rule for q(u) = g(s(u)).
    q3 = g3 * s1[:, None] ** 3 + 3 * g2 * (s1 * s2)[:, None] + g1 * s3[:, None]
    jerk = float(np.trapezoid(np.sum(q3**2, axis=-1), u)) / length**2
    duration = float(np.max(np.abs(g1 * s1[:, None]))) / speed
    return duration, jerk


__all__ = ["SPACING", "TOP_JOINT_SPEED", "resample", "smoothness"]
