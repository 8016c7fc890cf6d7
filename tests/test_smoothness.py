"""The execution figures of a joint path: duration at the top joint speed, squared jerk."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjxreward.planners.smoothness import TOP_JOINT_SPEED, resample, smoothness


def test_a_straight_path_by_hand():
    """The minimum-jerk profile s = L (10u^3 - 15u^4 + 6u^5): its jerk L (60 - 360u + 360u^2)
    squared and integrated over u is 720 L^2, so J = 720; its speed peaks at u = 1/2 at
    1.875 L / T, and the fastest joint of direction e moves |e_j| of that."""
    e = np.array([0.6, -0.8, 0, 0, 0, 0])
    L = 1.7
    T, J = smoothness(np.stack([np.zeros(6), L * e]))
    assert J == pytest.approx(720.0, rel=1e-4)
    assert T == pytest.approx(1.875 * L * 0.8 / TOP_JOINT_SPEED, rel=1e-6)


def test_the_input_density_does_not_count():
    """The same straight segment given as 2 states or as 57 collinear ones scores alike:
    every path is resampled at the common spacing first."""
    a = smoothness([[0.0, 0.0], [2.0, 1.0]])
    b = smoothness(np.linspace([0.0, 0.0], [2.0, 1.0], 57))
    assert a == pytest.approx(b, rel=1e-6)


def test_a_quarter_circle_against_finite_differences():
    """The independent route: the arc q(t) = r (cos th, sin th), th = (pi/2) s(u) / L, its
    third derivative by finite differences of the closed form, integrated numerically."""
    r = 0.8
    th = np.linspace(0, np.pi / 2, 2000)
    T, J = smoothness(r * np.stack([np.cos(th), np.sin(th)], -1), spacing=0.01)
    u = np.linspace(0, 1, 4001)  # h^3 well above rounding
    h = u[1] - u[0]
    ang = (np.pi / 2) * (10 * u**3 - 15 * u**4 + 6 * u**5)
    q = r * np.stack([np.cos(ang), np.sin(ang)], -1)
    d3 = (q[3:] - 3 * q[2:-1] + 3 * q[1:-2] - q[:-3]) / h**3
    L = r * np.pi / 2
    want = np.sum(np.sum(d3**2, -1)) * h / L**2
    assert J == pytest.approx(want, rel=2e-3)
    speed = np.abs(np.diff(q, axis=0) / h).max()
    assert T == pytest.approx(speed / TOP_JOINT_SPEED, rel=1e-3)


def test_a_corner_costs_more_than_the_straight_path():
    straight = smoothness([[0.0, 0.0], [2.0, 0.0]])[1]
    corner = smoothness([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])[1]
    assert corner > 100 * straight


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-3, 3)] * 3), min_size=2, max_size=6), st.floats(0.5, 5.0))
def test_jerk_does_not_depend_on_the_speed_limit(points, speed):
    """J is dimensionless (a uniform change of time leaves it), T scales as 1 / speed."""
    path = np.array(points)
    T0, J0 = smoothness(path)
    T1, J1 = smoothness(path, speed=speed)
    if T0 == 0:
        assert T1 == 0 and J1 == 0
        return
    assert J1 == pytest.approx(J0, rel=1e-9)
    assert T1 == pytest.approx(T0 * TOP_JOINT_SPEED / speed, rel=1e-9)


def test_a_path_that_turns_back_on_itself():
    """Out and back along one line: two samples fall a rounding error either side of the
    turn (hypothesis found this path); the timing keeps one of them, and the jerk of
    stopping and reversing is counted, not the length of the zero step."""
    out_and_back = [(0.0, 0.796875, 2.0), (0.0, 0.0, 0.0), (0.0, 0.796875, 2.0)]
    T, J = smoothness(out_and_back)
    assert T > 2 * smoothness(out_and_back[:2])[0] * 0.99 and np.isfinite(J) and J > 0


def test_degenerate_and_bad_paths():
    assert smoothness(None)[0] != smoothness(None)[0]  # NaN: not solved
    assert smoothness([[1.0, 2.0], [1.0, 2.0]]) == (0.0, 0.0)
    assert resample([[0.0], [1.0]], 0.5).ravel().tolist() == [0.0, 0.5, 1.0]
    with pytest.raises(ValueError, match="spacing must be > 0 rad, got 0"):
        smoothness([[0.0], [1.0]], spacing=0)
    with pytest.raises(ValueError, match="speed must be > 0 rad/s, got -1"):
        smoothness([[0.0], [1.0]], speed=-1)
    with pytest.raises(ValueError, match=r"joint_path must be \(N, D\)"):
        smoothness([1.0, 2.0])
    assert math.isnan(smoothness(None)[1])
