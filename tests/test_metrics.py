"""Metrics against closed forms: arcs (LI, hand-path ratio), known off-geodesic rotation paths (dr_max),
minimum-jerk profiles (progress, time-profile error, peak ratio) and joint-space lengths."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numpy.polynomial import Polynomial
from scipy.linalg import logm
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

import qpreach.metrics as qm
import qpreach.timelaw
from qpreach.exceptions import InvalidParameterError


def arc(phi: float, radius: float = 0.3, n: int = 2001) -> np.ndarray:
    """Circular arc of angle phi in a tilted plane, sampled with its apex (n odd)."""
    a = np.linspace(-phi / 2, phi / 2, n)
    flat = np.c_[radius * np.sin(a), radius * np.cos(a), np.zeros(n)]
    return flat @ Rotation.from_rotvec([0.3, -0.7, 0.2]).as_matrix().T + [0.1, 0.2, 0.3]


def rz(angle: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()


def rx(angle: float) -> np.ndarray:
    return Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()


# --- linearity index and hand-path ratio ---------------------------------------------------------------------


def test_linearity_index_of_a_straight_path_is_zero():
    rng = np.random.default_rng(0)
    s = np.sort(rng.random(50))
    s[0], s[-1] = 0.0, 1.0
    points = np.array([0.1, -0.3, 0.8]) + s[:, None] * np.array([0.25, 0.1, -0.4])
    assert qm.linearity_index(points) == pytest.approx(0.0, abs=1e-12)
    assert qm.hand_path_ratio(points) == pytest.approx(100.0, abs=1e-10)


@pytest.mark.parametrize("phi", [0.2, 1.0, 2.0, 3.0, np.pi])
def test_linearity_index_of_a_circular_arc(phi):
    expected = (1 - np.cos(phi / 2)) / (2 * np.sin(phi / 2)) * 100
    assert qm.linearity_index(arc(phi)) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("phi", [0.2, 1.0, 2.0, 3.0])
def test_hand_path_ratio_of_a_circular_arc(phi):
    expected = (phi / 2) / np.sin(phi / 2) * 100
    # the polyline through n samples is shorter than the arc by a factor 1 - (phi/(n-1))²/24
    assert qm.hand_path_ratio(arc(phi, n=20001)) == pytest.approx(expected, rel=1e-8)


def test_linearity_index_measures_to_the_segment_not_the_line():
    overshoot = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.2, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert qm.linearity_index(overshoot) == pytest.approx(20.0)  # 0.2 m beyond the end of a 1 m chord


def test_planar_points_are_accepted():
    assert qm.linearity_index(arc(1.0)[:, :2] @ np.eye(2)) > 0.0
    assert qm.linearity_index(np.array([[0, 0], [1, 1], [2, 0]])) == pytest.approx(50.0)


# --- rotations -------------------------------------------------------------------------------------------------


def test_rotation_distance_matches_the_frobenius_norm_of_logm():
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, b = Rotation.random(2, random_state=rng).as_matrix()
        expected = np.linalg.norm(logm(a.T @ b), "fro")
        assert qm.rotation_distance(a, b) == pytest.approx(expected, abs=1e-8)
        assert qm.rotation_distance(a, b) == pytest.approx(
            np.sqrt(2) * Rotation.from_matrix(a.T @ b).magnitude()
        )


def warped_off_geodesic_path(phi: float, beta: float, n: int = 401) -> tuple[np.ndarray, float]:
    """R(u) = Rz(g(u) φ) Rx(β sin πu): its distance to the geodesic Rz(sφ) is √2·β sin πu, at s = g(u).

    tr(Rz(c)ᵀ Rz(a) Rx(b)) = cos(a−c)(1 + cos b) + cos b is largest at c = a, so the closest point of the
    geodesic is Rz(a) itself and the distance is that of Rx(b): √2·|b|. The warp g(u) = u² puts the closest
    point far from the sample's matched time u, so comparing at matched times gives a wrong answer.
    """
    u = np.linspace(0.0, 1.0, n)  # n odd: u = 1/2 (largest offset) is sampled
    rotations = np.array([rz(uk**2 * phi) @ rx(beta * np.sin(np.pi * uk)) for uk in u])
    return rotations, np.sqrt(2) * beta


@pytest.mark.parametrize("phi, beta", [(1.5, 0.2), (0.4, 0.05), (2.8, 0.5)])
def test_max_geodesic_distance_of_a_known_off_geodesic_path(phi, beta):
    rotations, expected = warped_off_geodesic_path(phi, beta)
    assert qm.max_geodesic_distance(rotations) == pytest.approx(expected, abs=1e-10)
    distances, s = qm.geodesic_deviation(rotations)
    u = np.linspace(0.0, 1.0, len(rotations))
    np.testing.assert_allclose(distances, np.sqrt(2) * beta * np.sin(np.pi * u), atol=1e-9)
    np.testing.assert_allclose(s, u**2, atol=1e-9)
    # the shortcut of comparing sample k with the geodesic at s = k/(N-1) overestimates here
    matched = max(qm.rotation_distance(rz(uk * phi), r) for uk, r in zip(u, rotations, strict=True))
    assert matched > expected + 0.05


def test_closest_point_matches_a_brute_force_minimisation():
    rng = np.random.default_rng(7)
    start, end = Rotation.random(2, random_state=rng).as_matrix()
    omega = pin.log3(end @ start.T)
    path = [start] + [Rotation.random(random_state=rng).as_matrix() for _ in range(12)] + [end]
    distances, s = qm.geodesic_deviation(np.array(path))
    for r, d, sk in zip(path, distances, s, strict=True):
        f = lambda x, r=r: qm.rotation_distance(pin.exp3(x * omega) @ start, r)  # noqa: E731
        grid = np.linspace(0.0, 1.0, 2001)
        k = int(np.argmin([f(x) for x in grid]))
        best = minimize_scalar(f, bounds=(grid[max(k - 1, 0)], grid[min(k + 1, 2000)]), method="bounded")
        brute = min(best.fun, f(0.0), f(1.0))
        assert d == pytest.approx(brute, abs=1e-7)
        assert f(sk) == pytest.approx(d, abs=1e-12)


def test_back_and_forth_along_the_geodesic_has_zero_deviation():
    start, end = rz(0.0) @ rx(0.3), rz(1.2) @ rx(0.3)
    omega = pin.log3(end @ start.T)
    s = np.concatenate([np.linspace(0, 0.8, 30), np.linspace(0.8, 0.2, 30), np.linspace(0.2, 1.0, 30)])
    rotations = np.array([pin.exp3(sk * omega) @ start for sk in s])
    assert qm.max_geodesic_distance(rotations) < 1e-12
    np.testing.assert_allclose(qm.progress_along_geodesic(rotations), s, atol=1e-12)


def test_beyond_the_end_points_the_closest_point_is_the_end():
    overshoot = np.array([rz(0.0), rz(0.5), rz(1.3), rz(1.0)])  # geodesic Rz(0) → Rz(1), overshoot by 0.3
    distances, s = qm.geodesic_deviation(overshoot)
    assert distances[2] == pytest.approx(np.sqrt(2) * 0.3, abs=1e-12)
    assert s[2] == 1.0
    assert qm.progress_along_geodesic(overshoot)[2] == pytest.approx(1.3, abs=1e-12)  # not clamped


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_half_turn_paths_use_the_nearer_of_the_two_geodesics(sign):
    # Both paths end at the exact half turn diag(-1, -1, 1), whose log3 has no sign: one of the two paths turns
    # against the axis log3 picks and is still on a geodesic between its end points.
    u = np.linspace(0.0, 1.0, 41)
    rotations = np.array([rz(sign * np.pi * uk) for uk in u[:-1]] + [np.diag([-1.0, -1.0, 1.0])])
    assert qm.max_geodesic_distance(rotations) < 1e-9
    distances, _ = qm.geodesic_deviation(rotations)
    np.testing.assert_allclose(distances, 0.0, atol=1e-9)


def test_single_orientation_path():
    r = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    path = np.array([r, rx(0.2) @ r, r])
    assert qm.max_geodesic_distance(path) == pytest.approx(np.sqrt(2) * 0.2, abs=1e-12)
    with pytest.raises(InvalidParameterError, match="ends where it starts"):
        qm.progress_along_geodesic(path)


# --- time profiles ---------------------------------------------------------------------------------------------


def minimum_jerk_samples(n: int = 2001, duration: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, n)
    tau = t / duration
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return t, np.array([0.2, 0.1, 0.7]) + s[:, None] * np.array([0.3, -0.2, 0.15])


def test_progress_and_time_profile_of_a_minimum_jerk_move():
    t, points = minimum_jerk_samples()
    tau = t / t[-1]
    np.testing.assert_allclose(
        qm.progress_along_chord(points), 10 * tau**3 - 15 * tau**4 + 6 * tau**5, atol=1e-12
    )
    assert qm.time_profile_error(t, qm.progress_along_chord(points)) < 1e-12
    assert qm.speed_peak_ratio(t, points) == pytest.approx(1.875, rel=1e-6)


def test_time_profile_error_of_constant_speed():
    # RMS of τ − s_mj(τ) over [0, 1], integrated exactly with numpy's polynomial algebra
    difference = Polynomial([0, 1]) - Polynomial([0, 0, 0, 10, -15, 6])
    expected = np.sqrt((difference**2).integ()(1.0))
    t = np.linspace(0.0, 2.0, 40001)
    assert qm.time_profile_error(t, t / 2.0) == pytest.approx(expected, rel=1e-7)
    # progress is rescaled to run from 0 to 1: the units of the input do not matter
    assert qm.time_profile_error(t, 5.0 + 3.0 * t) == pytest.approx(expected, rel=1e-7)


def test_time_profile_error_is_independent_of_sampling_density():
    dense = np.linspace(0.0, 1.0, 20001)
    clustered = np.sort(np.concatenate([np.linspace(0, 1, 2001), np.linspace(0.0, 0.2, 8000)[1:-1]]))
    assert qm.time_profile_error(clustered, clustered) == pytest.approx(
        qm.time_profile_error(dense, dense), rel=1e-5
    )


def test_minimum_jerk_is_the_time_law():
    assert qm.minimum_jerk is qpreach.timelaw.minimum_jerk


# --- smoothness -------------------------------------------------------------------------------------------------


def minimum_jerk_path(rate: float, duration: float, start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A minimum-jerk reach of 0.35 m sampled at about ``rate`` Hz (both ends sampled), from time ``start``."""
    t = start + np.linspace(0.0, duration, round(rate * duration) + 1)
    s = qpreach.timelaw.minimum_jerk((t - start) / duration)
    return t, np.array([0.2, 0.1, 0.7]) + np.asarray(s)[:, None] * np.array([0.3, -0.15, 0.1])


def two_submovements(rate: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Two minimum-jerk sub-movements of 0.7 s overlapping by 0.2 s (speed with two peaks)."""
    t = np.arange(round(rate * 1.2) + 1) / rate
    first = qpreach.timelaw.minimum_jerk(t / 0.7)
    second = qpreach.timelaw.minimum_jerk((t - 0.5) / 0.7)
    return t, np.c_[0.2 * first + 0.2 * second, 0.1 * first - 0.1 * second, np.zeros_like(t)]


def continuous_minimum_jerk_sparc() -> float:
    """SPARC of the continuous minimum-jerk speed 30τ²(1 − τ)² (T = 1 s): its Fourier transform by quadrature,
    the cut-off where it falls to 0.05, the arc length of the normalised spectrum (independent of qpreach)."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    def spectrum(f: float) -> float:
        parts = [
            quad(lambda x, w=w: 30 * x**2 * (1 - x) ** 2 * w(2 * np.pi * f * x), 0, 1, limit=200)[0]
            for w in (np.cos, np.sin)
        ]
        return float(np.hypot(*parts))

    grid = np.linspace(0.0, 10.0, 501)
    values = np.array([spectrum(f) for f in grid])
    last = np.flatnonzero(values >= 0.05)[-1]
    cutoff = brentq(lambda f: spectrum(f) - 0.05, grid[last], grid[last + 1])
    f = np.linspace(0.0, cutoff, 401)
    return float(-np.hypot(np.diff(f) / cutoff, np.diff([spectrum(x) for x in f])).sum())


@pytest.mark.parametrize("rate", [20.0, 85.0, 100.0, 1000.0])
@pytest.mark.parametrize("duration", [0.5, 1.3])
def test_dimensionless_jerk_of_minimum_jerk_is_sqrt_360(rate, duration):
    # ½ ∫ (L s‴)² dt · T⁵ / L² = ½ ∫₀¹ (60 − 360τ + 360τ²)² dτ = ½ · 720, at any rate, distance and duration
    t, points = minimum_jerk_path(rate, duration, start=2.0)
    assert qm.dimensionless_jerk(t, points) == pytest.approx(np.sqrt(360.0), rel=1e-6)


def test_dimensionless_jerk_of_a_sinusoid():
    # x = a sin(ωt) over n half periods: ∫ x‴² dt = a² ω⁶ T / 2, L = 2 a n, T = n π / ω
    a, omega, n = 0.05, 2 * np.pi * 2.0, 3
    duration = n * np.pi / omega
    t = np.linspace(0.0, duration, 301)
    points = np.c_[a * np.sin(omega * t), np.zeros_like(t), np.zeros_like(t)]
    expected = np.sqrt(0.5 * (a**2 * omega**6 * duration / 2) * duration**5 / (2 * a * n) ** 2)
    assert qm.dimensionless_jerk(t, points) == pytest.approx(expected, rel=1e-4)


def test_sparc_of_minimum_jerk():
    expected = continuous_minimum_jerk_sparc()  # −1.408
    assert expected == pytest.approx(-1.408, abs=1e-3)
    values = []
    for rate in (50.0, 100.0, 1000.0):
        t, points = minimum_jerk_path(rate, 1.0)
        values.append(qm.sparc(t, qm.speed_profile(t, points)))
    # the arc ends at the last spectral sample above the threshold, within one frequency step (≤ 1/(16 T) Hz)
    # of the continuous cut-off: about −1.40 at every rate
    np.testing.assert_allclose(values, expected, atol=0.01)
    assert np.ptp(values) < 0.005
    # duration and units do not matter (the spectrum is normalised, its frequency axis scales with 1/T)
    t, points = minimum_jerk_path(100.0, 2.0)
    assert qm.sparc(t, 7.0 * qm.speed_profile(t, points)) == pytest.approx(values[1], abs=0.005)


def test_sparc_parameters_are_those_of_the_paper():
    assert (qm.SPARC_CUTOFF, qm.SPARC_THRESHOLD, qm.SPARC_PADDING) == (10.0, 0.05, 4)
    t, points = minimum_jerk_path(100.0, 1.0)
    speed = qm.speed_profile(t, points)
    # a lower amplitude threshold takes in the first side lobe of the spectrum: a longer arc
    assert qm.sparc(t, speed, threshold=0.01) < qm.sparc(t, speed) - 0.05
    # uneven samples are resampled: the same value on a jittered time base
    jitter = t + np.r_[0.0, 1e-4 * np.sin(np.arange(1, len(t) - 1)), 0.0]
    assert qm.sparc(jitter, speed) == pytest.approx(qm.sparc(t, speed), abs=1e-3)


def test_two_overlapping_submovements_are_less_smooth():
    t, points = two_submovements()
    tm, smooth = minimum_jerk_path(100.0, 1.2)
    assert qm.dimensionless_jerk(t, points) > 2 * qm.dimensionless_jerk(tm, smooth)
    assert qm.sparc(t, qm.speed_profile(t, points)) < qm.sparc(tm, qm.speed_profile(tm, smooth)) - 0.3


@pytest.mark.parametrize("duration", [0.8, 1.0, 1.5])
def test_max_speed_change_of_minimum_jerk(duration):
    # largest speed change per interval Δ: peak acceleration (10/√3) L/T² · Δ over the peak speed 1.875 L/T
    t, points = minimum_jerk_path(100.0, duration)
    expected = (10 / np.sqrt(3)) / 1.875 * 0.01 / duration
    assert qm.max_speed_change(t, points) == pytest.approx(expected, rel=2e-3)
    # at another sampling rate the path is resampled every 10 ms: the same value
    t, points = minimum_jerk_path(85.0, duration)
    assert qm.max_speed_change(t, points) == pytest.approx(expected, rel=2e-3)


def test_max_speed_change_sees_a_jolt():
    # constant speed, then the speed doubles from one 10 ms interval to the next: a change of half the peak
    t = np.arange(101) * 0.01
    x = np.where(t <= 0.5, t, 0.5 + 2 * (t - 0.5))
    points = np.c_[x, np.zeros_like(t), np.zeros_like(t)]
    assert qm.max_speed_change(t, points) == pytest.approx(0.5, rel=1e-9)


# --- joint space ------------------------------------------------------------------------------------------------


def test_joint_path_length_in_a_metric():
    d = np.array([0.3, -0.4, 1.2])
    t = np.linspace(0.0, 1.0, 2001)
    q = np.array([0.1, 0.2, 0.3]) + t[:, None] * d
    assert qm.joint_path_length(q) == pytest.approx(np.linalg.norm(d), rel=1e-12)
    w = np.diag([4.0, 1.0, 9.0])
    assert qm.joint_path_length(q, w) == pytest.approx(np.sqrt(d @ w @ d), rel=1e-12)
    # W(t) = (1 + t)² I: length ∫ (1 + t) |d| dt = 1.5 |d| (trapezoidal mean of the ends per interval)
    per_sample = (1 + t)[:, None, None] ** 2 * np.eye(3)
    assert qm.joint_path_length(q, per_sample) == pytest.approx(1.5 * np.linalg.norm(d), rel=1e-7)
    per_interval = 0.5 * (per_sample[1:] + per_sample[:-1])
    assert qm.joint_path_length(q, per_interval) == pytest.approx(
        qm.joint_path_length(q, per_sample), rel=1e-14
    )


def test_joint_path_length_rejects_bad_metrics():
    q = np.zeros((3, 2))
    q[1] = [1.0, -1.0]
    with pytest.raises(InvalidParameterError, match="positive semi-definite"):
        qm.joint_path_length(q, np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(InvalidParameterError, match="shape"):
        qm.joint_path_length(q, np.eye(3))


# --- one movement -----------------------------------------------------------------------------------------------


def test_movement_metrics_gathers_the_metrics():
    t, points = minimum_jerk_samples()
    rotations = np.array([rz(0.8 * qpreach.timelaw.minimum_jerk(x)) for x in t / t[-1]])
    result = qm.movement_metrics(t, points, rotations)
    assert result["duration"] == pytest.approx(0.9)
    assert result["linearity_index"] == pytest.approx(0.0, abs=1e-10)
    assert result["speed_peak_ratio"] == pytest.approx(1.875, rel=1e-6)
    assert result["rotation_angle"] == pytest.approx(0.8)
    assert result["dr_max"] < 1e-12
    assert result["rotation_time_profile_error"] < 1e-9
    assert result["chord_length"] == pytest.approx(np.linalg.norm([0.3, -0.2, 0.15]))
    assert result["dimensionless_jerk"] == pytest.approx(np.sqrt(360.0), rel=1e-6)
    assert result["sparc"] == pytest.approx(-1.40, abs=0.01)
    assert result["max_speed_change"] == pytest.approx((10 / np.sqrt(3)) / 1.875 * 0.01 / 0.9, rel=2e-3)
    without = qm.movement_metrics(t, points)
    assert without["dr_max"] is None and without["rotation_angle"] is None
    # a pure rotation has no speed profile of the hand
    still = qm.movement_metrics(t, np.zeros_like(points), rotations)
    assert (
        still["dimensionless_jerk"] is None and still["sparc"] is None and still["max_speed_change"] is None
    )


# --- bad input --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "points, match",
    [
        (np.zeros((1, 3)), "at least 2"),
        (np.zeros((5, 4)), "shape"),
        (np.array([[0.0, 0, 0], [np.nan, 0, 0], [1, 0, 0]]), "non-finite"),
        (np.array([[0.0, 0, 0], [1, 1, 0], [0, 0, 0]]), "zero chord"),
        ("abc", "numeric"),
    ],
)
def test_bad_paths(points, match):
    with pytest.raises(InvalidParameterError, match=match):
        qm.linearity_index(points)


def test_bad_rotations_and_times():
    with pytest.raises(InvalidParameterError, match="proper rotation"):
        qm.max_geodesic_distance(np.array([np.eye(3), 2 * np.eye(3)]))
    with pytest.raises(InvalidParameterError, match="shape"):
        qm.rotation_distance(np.eye(3), np.eye(4))
    t, points = minimum_jerk_samples(5)
    with pytest.raises(InvalidParameterError, match="increase"):
        qm.speed_peak_ratio(t[::-1], points)
    with pytest.raises(InvalidParameterError, match="shape"):
        qm.time_profile_error(t[:3], t)


def test_bad_smoothness_input():
    t, points = minimum_jerk_samples(5)
    with pytest.raises(InvalidParameterError, match="at least 6 samples"):
        qm.dimensionless_jerk(t, points)
    with pytest.raises(InvalidParameterError, match="does not move"):
        qm.dimensionless_jerk(np.arange(8.0), np.zeros((8, 3)))
    with pytest.raises(InvalidParameterError, match="zero everywhere"):
        qm.sparc(np.arange(8.0), np.zeros(8))
    with pytest.raises(InvalidParameterError, match="cutoff"):
        qm.sparc(np.arange(8.0), np.ones(8), cutoff=0.0)
    with pytest.raises(InvalidParameterError, match="padding"):
        qm.sparc(np.arange(8.0), np.ones(8), padding=-1)
    with pytest.raises(InvalidParameterError, match="two intervals"):
        qm.max_speed_change(np.linspace(0, 0.015, 8), np.outer(np.arange(8.0), [1, 0, 0]))
    with pytest.raises(InvalidParameterError, match="interval"):
        qm.max_speed_change(t, points, interval=-1.0)
