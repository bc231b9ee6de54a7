"""Time laws: the minimum-jerk polynomial of eq. (2), its derivatives, clamping and the registry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.polynomial import Polynomial

from qpreach import timelaw
from qpreach.exceptions import InvalidParameterError, UnknownNameError
from qpreach.timelaw import (
    TIME_LAWS,
    constant_speed,
    get_time_law,
    minimum_jerk,
    minimum_jerk_acceleration,
    minimum_jerk_jerk,
    minimum_jerk_velocity,
)

#: 10τ³ − 15τ⁴ + 6τ⁵ as numpy coefficients: an independent source for the derivatives
POLY = Polynomial([0, 0, 0, 10, -15, 6])
TAU = np.linspace(0.0, 1.0, 401)


def test_minimum_jerk_end_points_and_midpoint():
    assert minimum_jerk(0.0) == 0.0
    assert minimum_jerk(1.0) == 1.0
    assert minimum_jerk(0.5) == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize(
    "order, function",
    [(0, minimum_jerk), (1, minimum_jerk_velocity), (2, minimum_jerk_acceleration), (3, minimum_jerk_jerk)],
)
def test_derivatives_match_the_differentiated_polynomial(order, function):
    np.testing.assert_allclose(function(TAU), POLY.deriv(order)(TAU), atol=1e-12)
    assert get_time_law("minimum_jerk").derivative(TAU, order) == pytest.approx(POLY.deriv(order)(TAU))


def test_derivatives_match_finite_differences():
    h = 1e-5
    tau = np.linspace(0.01, 0.99, 97)
    for lower, upper, tol in (
        (minimum_jerk, minimum_jerk_velocity, 1e-8),
        (minimum_jerk_velocity, minimum_jerk_acceleration, 1e-7),
        (minimum_jerk_acceleration, minimum_jerk_jerk, 1e-6),
    ):
        fd = (lower(tau + h) - lower(tau - h)) / (2 * h)
        np.testing.assert_allclose(upper(tau), fd, atol=tol)


def test_peak_speed_and_acceleration_extrema():
    dense = np.linspace(0.0, 1.0, 200001)
    speed = minimum_jerk_velocity(dense)
    assert speed.max() == pytest.approx(15 / 8, abs=1e-9)
    assert dense[speed.argmax()] == pytest.approx(0.5, abs=1e-5)
    assert get_time_law("minimum_jerk").peak_ratio == pytest.approx(speed.max(), abs=1e-9)
    acc = minimum_jerk_acceleration(dense)
    assert acc.max() == pytest.approx(10 / np.sqrt(3), abs=1e-8)
    assert dense[acc.argmax()] == pytest.approx((3 - np.sqrt(3)) / 6, abs=1e-5)
    assert acc.min() == pytest.approx(-10 / np.sqrt(3), abs=1e-8)
    assert dense[acc.argmin()] == pytest.approx((3 + np.sqrt(3)) / 6, abs=1e-5)


@given(st.floats(min_value=0.0, max_value=1.0))
def test_minimum_jerk_is_point_symmetric(tau):
    assert minimum_jerk(tau) + minimum_jerk(1.0 - tau) == pytest.approx(1.0, abs=1e-12)
    assert minimum_jerk_velocity(tau) == pytest.approx(minimum_jerk_velocity(1.0 - tau), abs=1e-12)


@pytest.mark.parametrize("law", sorted(TIME_LAWS))
def test_clamped_outside_the_unit_interval(law):
    tl = get_time_law(law)
    outside_low, outside_high = np.array([-3.0, -1e-9]), np.array([1.0 + 1e-9, 7.0])
    assert np.all(tl.position(outside_low) == 0.0)
    assert np.all(tl.position(outside_high) == 1.0)
    for order in (1, 2, 3):
        assert np.all(tl.derivative(outside_low, order) == 0.0)
        assert np.all(tl.derivative(outside_high, order) == 0.0)


def test_vectorised_shapes_and_scalars():
    grid = np.linspace(-0.5, 1.5, 12).reshape(3, 4)
    assert minimum_jerk(grid).shape == (3, 4)
    assert isinstance(minimum_jerk(0.3), float)
    assert isinstance(minimum_jerk_jerk(0.3), float)
    np.testing.assert_allclose(minimum_jerk(grid), POLY(np.clip(grid, 0.0, 1.0)), atol=1e-12)


def test_constant_speed_is_the_identity_on_the_interval():
    np.testing.assert_array_equal(constant_speed(TAU), TAU)
    tl = get_time_law("constant_speed")
    np.testing.assert_array_equal(tl.velocity(TAU), np.ones_like(TAU))
    assert tl.peak_ratio == 1.0


def test_of_time_scales_derivatives_by_the_duration():
    tl, duration = get_time_law("minimum_jerk"), 0.8
    t = np.linspace(0.05, 0.75, 15)
    h = 1e-6
    fd = (tl.of_time(t + h, duration) - tl.of_time(t - h, duration)) / (2 * h)
    np.testing.assert_allclose(tl.of_time(t, duration, order=1), fd, rtol=1e-7)
    expected = POLY.deriv(2)(t / duration) / duration**2
    np.testing.assert_allclose(tl.of_time(t, duration, order=2), expected, atol=1e-12)


def test_unknown_law_lists_the_valid_names():
    with pytest.raises(UnknownNameError) as info:
        get_time_law("slerp")
    assert "constant_speed" in str(info.value) and "minimum_jerk" in str(info.value)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf"), "soon"])
def test_invalid_durations(duration):
    with pytest.raises(InvalidParameterError):
        get_time_law("minimum_jerk").of_time(0.1, duration)


def test_nan_time_is_rejected():
    with pytest.raises(InvalidParameterError):
        minimum_jerk(np.array([0.1, np.nan]))


def test_derivative_order_out_of_range():
    with pytest.raises(InvalidParameterError):
        get_time_law("minimum_jerk").derivative(0.5, 4)


# --- minimum-jerk segments from a moving state ------------------------------------------------------------------


def test_segment_meets_its_six_boundary_conditions():
    x0, v0, a0, x1 = np.array([0.1, -0.2]), np.array([0.5, 0.3]), np.array([-2.0, 4.0]), np.array([0.4, 0.2])
    seg = timelaw.minimum_jerk_segment(x0, v0, a0, x1, 0.7)
    for value, expected in ((seg.at(0.0), x0), (seg.at(0.0, 1), v0), (seg.at(0.0, 2), a0)):
        np.testing.assert_allclose(value, expected, atol=1e-12)
    for order, expected in ((0, x1), (1, 0 * x1), (2, 0 * x1)):
        np.testing.assert_allclose(seg.at(0.7 - 1e-12, order), expected, atol=1e-9)
        np.testing.assert_allclose(seg.at(0.9, order), expected, atol=0)  # at rest after T
    # derivatives agree with central differences of the position
    h, t = 1e-6, 0.31
    for order in (1, 2, 3):
        numeric = (seg.at(t + h, order - 1) - seg.at(t - h, order - 1)) / (2 * h)
        np.testing.assert_allclose(seg.at(t, order), numeric, rtol=1e-6, atol=1e-6)


def test_segment_from_rest_is_the_minimum_jerk_law():
    seg = timelaw.minimum_jerk_segment([0.2], [0.0], [0.0], [0.9], 1.3)
    for t in np.linspace(0.0, 1.3, 14):
        assert seg.at(t)[0] == pytest.approx(0.2 + 0.7 * timelaw.minimum_jerk(t / 1.3), abs=1e-12)


def test_segment_has_the_least_jerk_of_its_boundary_conditions():
    """Adding c·t³(T − t)³ keeps all six boundary values; the jerk integral grows for any c ≠ 0 (exact
    polynomial integrals with numpy)."""
    T = 0.8
    seg = timelaw.minimum_jerk_segment(0.0, 0.6, -3.0, 0.25, T)
    coef = [0.0, 0.6, -1.5, *np.asarray(seg.coefficients, dtype=float).ravel()]
    base = Polynomial(coef)
    bump = Polynomial([0, 0, 0, 1]) * Polynomial([T, -1]) ** 3

    def cost(c: float) -> float:
        jerk = (base + c * bump).deriv(3)
        return float((jerk**2).integ()(T))

    assert all(cost(c) > cost(0.0) for c in (-10.0, -0.1, 0.1, 10.0))
    assert (cost(1e-4) - cost(-1e-4)) / 2e-4 == pytest.approx(0.0, abs=1e-6 * cost(0.0))


def test_bad_segments():
    with pytest.raises(InvalidParameterError, match="one shape"):
        timelaw.minimum_jerk_segment([0.0, 0.0], [0.0], [0.0], [1.0], 1.0)
    with pytest.raises(InvalidParameterError, match="duration"):
        timelaw.minimum_jerk_segment(0.0, 0.0, 0.0, 1.0, 0.0)
    with pytest.raises(InvalidParameterError, match="finite"):
        timelaw.minimum_jerk_segment(0.0, np.nan, 0.0, 1.0, 1.0)
    with pytest.raises(InvalidParameterError, match="order"):
        timelaw.minimum_jerk_segment(0.0, 0.0, 0.0, 1.0, 1.0).at(0.5, 4)
