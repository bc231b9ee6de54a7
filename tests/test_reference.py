"""Geodesic references: minimum-jerk invariants on sampled references, SO(3) geodesics, half turns, sequences.

Expectations come from the minimum-jerk closed forms of Flash & Hogan (1985), from finite
differences of the sampled reference and from scipy's rotation code (independent of Pinocchio).
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import trapezoid
from scipy.linalg import logm
from scipy.spatial.transform import Rotation

from qpreach.exceptions import InvalidParameterError, InvalidTargetError, UnknownNameError
from qpreach.metrics import max_geodesic_distance, rotation_distance, speed_peak_ratio
from qpreach.reference import PoseReference, pose_distance, reach_duration, via_point_references

T = 1.3
START = pin.SE3(Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix(), np.array([0.10, -0.20, 0.90]))
GOAL = pin.SE3(Rotation.from_rotvec([-0.5, 1.1, 0.7]).as_matrix(), np.array([0.42, 0.05, 1.08]))


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle of aᵀb, by scipy."""
    return float(Rotation.from_matrix(a.T @ b).magnitude())


@pytest.fixture(scope="module")
def sampled():
    ref = PoseReference(START, GOAL, T)
    t = np.linspace(0.0, T, 26001)
    positions, rotations = ref.sample(t)
    return ref, t, positions, rotations


def test_minimum_jerk_invariants_on_the_sampled_position(sampled):
    _, t, positions, _ = sampled
    D = np.linalg.norm(GOAL.translation - START.translation)
    dt = t[1] - t[0]
    velocity = np.gradient(positions, dt, axis=0)
    acceleration = np.gradient(velocity, dt, axis=0)
    jerk = np.gradient(acceleration, dt, axis=0)
    speed = np.linalg.norm(velocity, axis=1)
    direction = (GOAL.translation - START.translation) / D
    along_acc = acceleration @ direction

    assert speed.max() == pytest.approx(1.875 * D / T, rel=1e-6)
    assert t[speed.argmax()] == pytest.approx(T / 2, abs=2 * dt)
    np.testing.assert_allclose(speed, speed[::-1], atol=1e-6 * D / T)  # symmetric about T/2
    assert speed[0] < 1e-6 * D / T and speed[-1] < 1e-6 * D / T
    # acceleration grows linearly from 0 at both ends (a ≈ 60 D t / T³): extrapolate the samples to the ends
    assert abs(2 * along_acc[1] - along_acc[2]) < 1e-5 * D / T**2
    assert abs(2 * along_acc[-2] - along_acc[-3]) < 1e-5 * D / T**2
    assert along_acc.max() == pytest.approx(10 / np.sqrt(3) * D / T**2, rel=1e-5)
    assert t[along_acc.argmax()] == pytest.approx((3 - np.sqrt(3)) / 6 * T, abs=2 * dt)
    assert along_acc.min() == pytest.approx(-10 / np.sqrt(3) * D / T**2, rel=1e-5)
    assert t[along_acc.argmin()] == pytest.approx((3 + np.sqrt(3)) / 6 * T, abs=2 * dt)
    integral = trapezoid(np.sum(jerk**2, axis=1), t)
    assert integral == pytest.approx(720 * D**2 / T**5, rel=2e-3)
    # the path is the straight segment
    offsets = np.cross(positions - START.translation, direction)
    assert np.abs(offsets).max() < 1e-12


def test_rotation_angle_follows_minimum_jerk(sampled):
    ref, t, _, rotations = sampled
    theta = angle_between(START.rotation, GOAL.rotation)
    assert ref.angle == pytest.approx(theta, abs=1e-12)
    angles = np.array([angle_between(START.rotation, r) for r in rotations[::50]])
    tau = t[::50] / T
    np.testing.assert_allclose(angles, theta * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), atol=1e-9)
    rate = np.gradient(angles, t[::50])
    assert rate.max() == pytest.approx(1.875 * theta / T, rel=1e-3)


def test_reference_stays_on_the_geodesic(sampled):
    _, _, _, rotations = sampled
    assert max_geodesic_distance(rotations[::20]) < 1e-10
    # and the distances along it add up: d(R0, R(s)) + d(R(s), Rf) = d(R0, Rf)
    total = rotation_distance(START.rotation, GOAL.rotation)
    for r in rotations[::2000]:
        parts = rotation_distance(START.rotation, r) + rotation_distance(r, GOAL.rotation)
        assert parts == pytest.approx(total, abs=1e-9)


def test_rotation_distance_is_sqrt2_times_the_angle_and_the_frobenius_log():
    total = rotation_distance(START.rotation, GOAL.rotation)
    assert total == pytest.approx(np.sqrt(2) * angle_between(START.rotation, GOAL.rotation), abs=1e-12)
    assert total == pytest.approx(np.linalg.norm(logm(START.rotation.T @ GOAL.rotation), "fro"), abs=1e-9)


def test_end_points_are_exact_and_clamped():
    ref = PoseReference(START, GOAL, T)
    for t in (0.0, -1.0):
        assert np.array_equal(ref.pose(t).homogeneous, START.homogeneous)
    for t in (T, T + 2.0):
        assert np.array_equal(ref.pose(t).homogeneous, GOAL.homogeneous)
    positions, rotations = ref.sample([-0.5, 0.0, T, 5.0])
    np.testing.assert_array_equal(positions[[0, 1]], [START.translation] * 2)
    np.testing.assert_array_equal(rotations[[2, 3]], [GOAL.rotation] * 2)
    # just before the end the geodesic is continuous with the goal
    assert np.linalg.norm(ref.pose(T * (1 - 1e-9)).rotation - GOAL.rotation) < 1e-9


def test_velocity_matches_finite_differences():
    ref = PoseReference(START, GOAL, T)
    h = 1e-6
    for t in (0.11, 0.4, 0.65, 1.02):
        linear, angular = ref.velocity(t)
        before, after = ref.pose(t - h), ref.pose(t + h)
        np.testing.assert_allclose(linear, (after.translation - before.translation) / (2 * h), atol=1e-7)
        # world-frame angular velocity: Ṙ Rᵀ = [w]×, so R(t+h) R(t−h)ᵀ ≈ exp(2h w)
        fd = Rotation.from_matrix(after.rotation @ before.rotation.T).as_rotvec() / (2 * h)
        np.testing.assert_allclose(angular, fd, atol=1e-7)
    zero_linear, zero_angular = ref.velocity(-0.1)
    assert not zero_linear.any() and not zero_angular.any()


def test_acceleration_matches_finite_differences():
    ref = PoseReference(START, GOAL, T)
    h = 1e-5
    for t in (0.2, 0.7):
        lin, ang = ref.acceleration(t)
        np.testing.assert_allclose(
            lin, (ref.velocity(t + h)[0] - ref.velocity(t - h)[0]) / (2 * h), atol=1e-6
        )
        np.testing.assert_allclose(
            ang, (ref.velocity(t + h)[1] - ref.velocity(t - h)[1]) / (2 * h), atol=1e-6
        )


@pytest.mark.parametrize("gap", [1e-3, 1e-6, 1e-9, 0.0])
@pytest.mark.parametrize("axis", [[0.0, 0.0, 1.0], [1.0, -2.0, 0.5]])
def test_rotations_near_a_half_turn(gap, axis):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    theta = np.pi - gap
    goal = pin.SE3(Rotation.from_rotvec(theta * axis).as_matrix() @ START.rotation, START.translation)
    ref = PoseReference(START, goal, 1.0)
    assert ref.angle == pytest.approx(theta, abs=1e-7)
    assert np.linalg.norm(pin.exp3(ref.rotation_vector) @ START.rotation - goal.rotation) < 1e-9
    _, rotations = ref.sample(np.linspace(0.0, 1.0, 101))
    assert max_geodesic_distance(rotations) < 1e-7
    middle = ref.pose(0.5).rotation
    assert angle_between(START.rotation, middle) == pytest.approx(theta / 2, abs=1e-7)
    assert angle_between(middle, goal.rotation) == pytest.approx(theta / 2, abs=1e-7)
    if gap > 1e-6:  # away from the half turn the geodesic is unique: it turns about +axis
        assert ref.rotation_vector @ axis > 0


def test_half_turn_direction_follows_the_hint():
    goal = pin.SE3(Rotation.from_rotvec([0, 0, np.pi]).as_matrix(), np.zeros(3))
    start = pin.SE3.Identity()
    up = PoseReference(start, goal, 1.0, axis_hint=[0, 0, 1])
    down = PoseReference(start, goal, 1.0, axis_hint=[0, 0, -1])
    assert up.rotation_vector[2] == pytest.approx(np.pi)
    assert down.rotation_vector[2] == pytest.approx(-np.pi)
    np.testing.assert_allclose(
        up.pose(0.5).rotation, Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), atol=1e-12
    )
    np.testing.assert_allclose(
        down.pose(0.5).rotation, Rotation.from_rotvec([0, 0, -np.pi / 2]).as_matrix(), atol=1e-12
    )
    for ref in (up, down):
        assert np.array_equal(ref.pose(1.0).rotation, goal.rotation)


def test_length_and_duration_helpers():
    goal = pin.SE3(Rotation.from_rotvec([0, np.pi / 2, 0]).as_matrix(), np.array([0.3, 0.4, 0.0]))
    ref = PoseReference(pin.SE3.Identity(), goal, 2.0)
    assert ref.length(0.0) == pytest.approx(0.5)
    assert ref.length(0.2) == pytest.approx(np.sqrt(0.25 + (0.2 * np.pi / 2) ** 2))
    assert reach_duration(ref.length(0.2), 0.25) == pytest.approx(ref.length(0.2) / 0.25)
    assert pose_distance(pin.SE3.Identity(), goal, 0.2) == pytest.approx(ref.length(0.2), abs=1e-15)
    timed = PoseReference.from_mean_speed(pin.SE3.Identity(), goal, 0.25, length_scale=0.2)
    assert timed.duration == pytest.approx(np.sqrt(0.25 + (0.2 * np.pi / 2) ** 2) / 0.25)
    with pytest.raises(InvalidParameterError):
        ref.length(-1.0)


def test_zero_length_move():
    ref = PoseReference(START, START, 0.5)
    assert ref.length(0.3) == pytest.approx(0.0, abs=1e-15)
    for t in (0.0, 0.2, 0.5):
        assert np.allclose(ref.pose(t).homogeneous, START.homogeneous, atol=1e-15)
        linear, angular = ref.velocity(t)
        assert np.linalg.norm(linear) == 0.0 and np.linalg.norm(angular) < 1e-15
    with pytest.raises(InvalidParameterError, match="zero length"):
        reach_duration(0.0, 0.3)
    assert reach_duration(0.0, 0.3, min_duration=0.5) == 0.5


@pytest.mark.parametrize("duration", [0.0, -0.5, float("nan"), float("inf")])
def test_invalid_duration(duration):
    with pytest.raises(InvalidParameterError):
        PoseReference(START, GOAL, duration)


def test_invalid_poses_and_law():
    with pytest.raises(InvalidTargetError):
        PoseReference(START, "goal", 1.0)
    bad = pin.SE3(np.diag([1.0, 1.0, -1.0]), np.zeros(3))  # a reflection
    with pytest.raises(InvalidTargetError, match="proper rotation"):
        PoseReference(START, bad, 1.0)
    with pytest.raises(UnknownNameError, match="minimum_jerk"):
        PoseReference(START, GOAL, 1.0, time_law="cubic")


def test_constant_speed_baseline():
    ref = PoseReference(START, GOAL, T, time_law="constant_speed")
    t = np.linspace(0.0, T, 1001)
    positions, _ = ref.sample(t)
    assert speed_peak_ratio(t, positions) == pytest.approx(1.0, abs=1e-9)
    assert speed_peak_ratio(t, PoseReference(START, GOAL, T).sample(t)[0]) == pytest.approx(1.875, rel=1e-5)


def test_via_point_sequence_chains_the_legs():
    rng = np.random.default_rng(3)
    poses = [
        pin.SE3(Rotation.from_rotvec(rng.normal(size=3)).as_matrix(), rng.normal(scale=0.3, size=3))
        for _ in range(5)
    ]
    refs = via_point_references(poses, mean_speed=0.4, length_scale=0.1)
    assert len(refs) == 4
    for before, after in itertools.pairwise(refs):
        assert np.array_equal(before.pose(before.duration).homogeneous, after.pose(0.0).homogeneous)
    for ref, a, b in zip(refs, poses, poses[1:], strict=False):
        length = np.hypot(
            np.linalg.norm(b.translation - a.translation), 0.1 * angle_between(a.rotation, b.rotation)
        )
        assert ref.duration == pytest.approx(length / 0.4, rel=1e-9)
    fixed = via_point_references(poses, [1.0, 2.0, 3.0, 4.0])
    assert [r.duration for r in fixed] == [1.0, 2.0, 3.0, 4.0]
    assert [r.duration for r in via_point_references(poses, 0.7)] == [0.7] * 4
    with pytest.raises(InvalidParameterError, match="4 legs need 4 durations"):
        via_point_references(poses, [1.0, 2.0])
    with pytest.raises(InvalidParameterError):
        via_point_references(poses[:1], 1.0)
    with pytest.raises(InvalidParameterError, match="zero length"):
        via_point_references([poses[0], poses[0]], mean_speed=0.4)
