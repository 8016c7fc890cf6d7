"""Independent float64 reference of ``docs/rewards.md`` in plain NumPy and Python loops.

Written from the spec alone (no import of ``mjxreward``, no shared code): the tests compare
the JAX library against it. Every function works on ONE sample (no batch dimensions);
``batched`` loops a function over leading batch dimensions. Parameters are a plain dict
with the field names of ``RewardParams`` (see :data:`DEFAULTS`).

Conventions fixed by the spec and the project brief:
* D_EO is clipped at 0 (surface distance; negative = penetration counts as touching).
* eqs. 4-5: D_ET and D_EO are floored at ``eps_distance``; the unit vector of 0 is 0.
* eq. 6: phi = pi/2 when |c| < eps, else arccos(clip(b.c / max(|b||c|, eps), -1, 1)).
* discipline node = (distance < previous distance); m = min(updates, n); R = 0 at m = 0.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULTS = dict(
    triplet_margin=0.095,
    obstacle_sigma=1.0,
    charge_ee=1.0,
    charge_obstacle=1.0,
    charge_target=2.0,
    orientation_tau=0.785,
    danger_radius=0.05,
    warning_radius=0.15,
    switch_radius=None,
    switch_hysteresis=0.0,
    subtask_max=5.0,
    goal_tolerance=0.05,
    goal_bonus=100.0,
    collision_penalty=100.0,
    eps_distance=1e-3,
    eps=1e-6,
    sequence_length=9,
)

APPROACH, AVOID = 0, 1


def make_params(**overrides):
    p = dict(DEFAULTS)
    for key, value in overrides.items():
        if key not in p:
            raise KeyError(key)
        p[key] = value
    return p


def switch_radius(p):
    return p["warning_radius"] if p["switch_radius"] is None else p["switch_radius"]


# ---------------------------------------------------------------- small vector helpers
def _vec(x):
    return [float(v) for v in np.asarray(x, dtype=np.float64).reshape(3)]


def _sub(u, v):
    return [u[i] - v[i] for i in range(3)]


def _add(u, v):
    return [u[i] + v[i] for i in range(3)]


def _scale(s, u):
    return [s * u[i] for i in range(3)]


def _dot(u, v):
    total = 0.0
    for i in range(3):
        total += u[i] * v[i]
    return total


def _norm(u):
    return math.sqrt(_dot(u, u))


def _unit(u):
    n = _norm(u)
    if n == 0.0:
        return [0.0, 0.0, 0.0]
    return [u[i] / n for i in range(3)]


def surface(d):
    """D_EO clipped at 0."""
    return max(float(d), 0.0)


def nearest(distances):
    best = math.inf
    for d in np.asarray(distances, dtype=np.float64).reshape(-1):
        best = min(best, surface(d))
    return best


# ---------------------------------------------------------------- eqs. 1-3
def f_obstacle(distances, p):
    sigma = float(p["obstacle_sigma"])
    total = 0.0
    for d in np.asarray(distances, dtype=np.float64).reshape(-1):
        d = surface(d)
        total += -(1.0 / math.sqrt(2.0 * math.pi)) * math.exp(-(d * d) / (2.0 * sigma * sigma))
    return total


def f_triplet(distances, target_distance, p):
    d = nearest(distances)
    t = float(target_distance)
    return max(0.0, d * d - t * t - float(p["triplet_margin"]))


def position(distances, target_distance, p):
    return f_obstacle(distances, p) + f_triplet(distances, target_distance, p)


# ---------------------------------------------------------------- eqs. 4-7
def coulomb_terms(ee, target, obstacles, distances, p):
    """The attraction a and the list of repulsions r_k (eqs. 4-5)."""
    e, t = _vec(ee), _vec(target)
    qe, qo, qt = float(p["charge_ee"]), float(p["charge_obstacle"]), float(p["charge_target"])
    floor = float(p["eps_distance"])
    d_et = max(_norm(_sub(t, e)), floor)
    a = _scale(qe * qt / (d_et * d_et), _unit(_sub(t, e)))
    obstacles = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    distances = np.asarray(distances, dtype=np.float64).reshape(-1)
    rs = []
    for k in range(obstacles.shape[0]):
        o = _vec(obstacles[k])
        d = max(surface(distances[k]), floor)
        rs.append(_scale(qe * qo / (d * d), _unit(_sub(e, o))))
    return a, rs


def desired_direction(ee, target, obstacles, distances, p):
    a, rs = coulomb_terms(ee, target, obstacles, distances, p)
    b = a
    for r in rs:
        b = _add(b, r)
    return b


def motion_angle(b, c, p):
    b, c = _vec(b), _vec(c)
    eps = float(p["eps"])
    nc = _norm(c)
    if nc < eps:
        return math.pi / 2.0
    cos = _dot(b, c) / max(_norm(b) * nc, eps)
    cos = min(1.0, max(-1.0, cos))
    return math.acos(cos)


def orientation(ee, target, obstacles, distances, motion, p):
    b = desired_direction(ee, target, obstacles, distances, p)
    return float(p["orientation_tau"]) - motion_angle(b, motion, p)


# ---------------------------------------------------------------- eqs. 8-9
def azimuth_weights(nearest_distance, p):
    d = float(nearest_distance)
    dw, dm = float(p["danger_radius"]), float(p["warning_radius"])
    if d < dw:
        return 0.0, 1.0
    if d < dm:
        return (d - dw) / (dm - dw), (dm - d) / (dm - dw)
    return 1.0, 0.0


def azimuth(ee, target, obstacles, distances, motion, p):
    d_et = _norm(_sub(_vec(target), _vec(ee)))
    lam_l, lam_o = azimuth_weights(nearest(distances), p)
    r_loc = position(distances, d_et, p)
    r_ori = orientation(ee, target, obstacles, distances, motion, p)
    return lam_l * r_loc + lam_o * r_ori


# ---------------------------------------------------------------- eqs. 10-11
class Discipline:
    """Ring buffer of the last n bits with a running count (the spec's carry)."""

    def __init__(self, n, distance):
        n = int(n)
        if n < 1:
            raise ValueError("n >= 1")
        self.n = n
        self.bits = [0] * n
        self.index = 0
        self.count = 0
        self.filled = 0
        self.prev = float(distance)

    def copy(self):
        other = Discipline(self.n, self.prev)
        other.bits = list(self.bits)
        other.index, other.count, other.filled = self.index, self.count, self.filled
        return other

    def update(self, distance):
        distance = float(distance)
        bit = 1 if distance < self.prev else 0
        old = self.bits[self.index]
        self.bits[self.index] = bit
        self.count += bit - old
        self.index = (self.index + 1) % self.n
        self.filled = min(self.filled + 1, self.n)
        self.prev = distance
        return self


def approach_value(P, m, p):
    if m == 0:
        return 0.0
    Q = m - P
    return float(p["subtask_max"]) * (P - Q) / m


def avoid_value(P, m, p):
    if m == 0:
        return 0.0
    Q = m - P
    return float(p["subtask_max"]) * (m - 2 * abs(P - Q)) / m


def brute_force_bits(distances, initial):
    """All nodes of a stream: node k = (d_k < d_{k-1}), d_{-1} = initial."""
    bits, prev = [], float(initial)
    for d in distances:
        bits.append(1 if float(d) < prev else 0)
        prev = float(d)
    return bits


def brute_force_pm(bits, n):
    """(P, m) over the last min(k, n) nodes, counted directly."""
    m = min(len(bits), n)
    window = bits[len(bits) - m:] if m else []
    return sum(window), m


def subtask_update(active, nearest_distance, p):
    s = float(switch_radius(p))
    h = float(p["switch_hysteresis"])
    d = float(nearest_distance)
    if int(active) == AVOID:
        return APPROACH if d > s + h else AVOID
    return AVOID if d < s else APPROACH


# ---------------------------------------------------------------- sparse, carry, registry
def sparse(reached, collided, p):
    total = 0.0
    if bool(reached):
        total += float(p["goal_bonus"])
    if bool(collided):
        total -= float(p["collision_penalty"])
    return total


class Carry:
    def __init__(self, target_distance, nearest_distance, p):
        n = int(p["sequence_length"])
        self.active = subtask_update(APPROACH, nearest_distance, p)
        self.approach = Discipline(n, target_distance)
        self.avoid = Discipline(n, nearest_distance)

    def copy(self):
        other = object.__new__(Carry)
        other.active = self.active
        other.approach, other.avoid = self.approach.copy(), self.avoid.copy()
        return other


VARIANTS = {
    "sparse": dict(position=False, orientation=False, azimuth=False, subtask=False),
    "position": dict(position=True, orientation=False, azimuth=False, subtask=False),
    "orientation": dict(position=False, orientation=True, azimuth=False, subtask=False),
    "azimuth": dict(position=True, orientation=True, azimuth=True, subtask=False),
    "subtask": dict(position=False, orientation=False, azimuth=False, subtask=True),
    "sa": dict(position=True, orientation=True, azimuth=True, subtask=True),
}


def step(name, ee, target, obstacles, distances, motion, reached, collided, carry, p):
    """One registry step: returns (total, new_carry, terms) for variant ``name``."""
    flags = VARIANTS[name]
    carry = carry.copy()
    d_eo = nearest(distances)
    d_et = _norm(_sub(_vec(target), _vec(ee)))
    carry.active = subtask_update(carry.active, d_eo, p)
    terms = {"sparse": sparse(reached, collided, p)}
    total = terms["sparse"]
    if flags["position"]:
        terms["position"] = position(distances, d_et, p)
    if flags["orientation"]:
        terms["orientation"] = orientation(ee, target, obstacles, distances, motion, p)
    if flags["azimuth"]:
        lam_l, lam_o = azimuth_weights(d_eo, p)
        terms["lambda_location"], terms["lambda_orientation"] = lam_l, lam_o
        terms["azimuth"] = lam_l * terms["position"] + lam_o * terms["orientation"]
        total += terms["azimuth"]
    elif flags["position"]:
        total += terms["position"]
    elif flags["orientation"]:
        total += terms["orientation"]
    if flags["subtask"]:
        carry.approach.update(d_et)
        carry.avoid.update(d_eo)
        terms["approach"] = approach_value(carry.approach.count, carry.approach.filled, p)
        terms["avoid"] = avoid_value(carry.avoid.count, carry.avoid.filled, p)
        terms["subtask"] = terms["avoid"] if carry.active == AVOID else terms["approach"]
        total += terms["subtask"]
    return total, carry, terms


def batched(fn, *arrays, core_ndims):
    """Applies single-sample ``fn`` over the leading batch dims of each array.

    ``core_ndims[i]`` is the number of trailing (non-batch) dims of ``arrays[i]``.
    Returns a float64 array of the batch shape.
    """
    arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
    shape = arrays[0].shape[: arrays[0].ndim - core_ndims[0]]
    out = np.empty(shape, dtype=np.float64)
    for idx in np.ndindex(*shape):
        out[idx] = fn(*[a[idx] for a in arrays])
    return out
