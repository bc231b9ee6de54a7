"""Geodesic reference motions: the straight line and the SO(3) geodesic covered with a time law.

A reach from pose ``(R₀, p₀)`` to pose ``(R_f, p_f)`` in time ``T`` follows, with ``s = s(t / T)`` a
:mod:`qpreach.timelaw` progress law (minimum jerk by default, paper eq. 2):

- position: the straight line ``p(s) = p₀ + s (p_f − p₀)`` (section II.A, the geodesic of R³);
- orientation: the SO(3) geodesic ``R(s) = exp3(s ω) R₀`` with ``ω = log3(R_f R₀ᵀ)`` the rotation vector of the
  whole move expressed in the world frame (section III.A, eq. 8: a rotation of angle ``θ = ‖ω‖`` about the
  fixed world axis ``ω / θ``).

Both share the same ``s(t)``: this is the geodesic of R³ × SO(3), which the paper keeps (section IV.A) rather
than the screw motion of SE(3), and it makes translation and rotation start and stop together. The world-frame
velocities are ``v = ṡ (p_f − p₀)`` and ``w = ṡ ω`` (``Ṙ Rᵀ = [w]×``, as the paper's ``Ṙ = [ŵ]R``).

Rotations of angle π: two geodesics of equal length exist (about ``+axis`` and ``−axis``) and ``log3`` picks one.
The reference follows the one Pinocchio returns unless ``axis_hint`` says which way to turn. Angles up to π are
otherwise handled as any other: the geodesic is always the shortest rotation, of angle ``θ ∈ [0, π]``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .exceptions import InvalidParameterError, InvalidTargetError
from .poses import as_se3
from .timelaw import TimeLaw, check_duration, get_time_law, minimum_jerk_segment

#: Below this distance to π (rad) a rotation is a half turn: two geodesics, ``axis_hint`` may pick one.
HALF_TURN_TOLERANCE = 1e-6


def check_pose(pose: object, what: str) -> pin.SE3:
    """``pose`` (a copy) if it is a ``pin.SE3`` with a finite translation and a proper rotation
    (:func:`qpreach.poses.check_rotations`), else :class:`InvalidTargetError`."""
    if not isinstance(pose, pin.SE3):
        raise InvalidTargetError(f"{what} must be a pinocchio.SE3, got {type(pose).__name__}")
    return as_se3(pose, what)


class PoseReference:
    """A reach along the R³ × SO(3) geodesic from ``start`` to ``goal`` in ``duration`` seconds.

    Args:
        start: initial pose (world frame; m for the translation).
        goal: final pose.
        duration: ``T`` (s), finite and > 0.
        time_law: a :data:`qpreach.timelaw.TIME_LAWS` name or a :class:`~qpreach.timelaw.TimeLaw`.
        axis_hint: for a half turn (``θ`` within :data:`HALF_TURN_TOLERANCE` of π) only, a world vector: the
            rotation turns about the axis ``±ω/θ`` that has a positive dot product with it.

    Raises:
        InvalidParameterError: ``duration`` is not finite and positive.
        InvalidTargetError: a pose is not a finite ``pin.SE3`` with a proper rotation.
        UnknownNameError: unknown ``time_law``; the message lists the valid names.
    """

    def __init__(
        self,
        start: pin.SE3,
        goal: pin.SE3,
        duration: float,
        time_law: str | TimeLaw = "minimum_jerk",
        axis_hint: ArrayLike | None = None,
    ) -> None:
        self.start = check_pose(start, "start pose")
        self.goal = check_pose(goal, "goal pose")
        self.duration = check_duration(duration, "reference duration")
        self.time_law = get_time_law(time_law)
        self.displacement = np.array(self.goal.translation - self.start.translation)
        omega = np.array(pin.log3(self.goal.rotation @ self.start.rotation.T))
        if axis_hint is not None:
            hint = np.asarray(axis_hint, dtype=float)
            if hint.shape != (3,) or not np.all(np.isfinite(hint)):
                raise InvalidParameterError(f"axis_hint must be a finite 3-vector, got {axis_hint!r}")
            if abs(np.linalg.norm(omega) - np.pi) < HALF_TURN_TOLERANCE and omega @ hint < 0.0:
                omega = -omega
        #: world-frame rotation vector of the whole move, ``log3(R_f R₀ᵀ)`` (rad)
        self.rotation_vector = omega

    @property
    def angle(self) -> float:
        """Rotation angle ``θ = ‖log3(R_f R₀ᵀ)‖`` of the move, in ``[0, π]`` (rad)."""
        return float(np.linalg.norm(self.rotation_vector))

    @property
    def distance(self) -> float:
        """Straight-line distance ``‖p_f − p₀‖`` (m)."""
        return float(np.linalg.norm(self.displacement))

    @classmethod
    def from_mean_speed(
        cls,
        start: pin.SE3,
        goal: pin.SE3,
        mean_speed: float,
        length_scale: float = 0.0,
        min_duration: float = 0.0,
        time_law: str | TimeLaw = "minimum_jerk",
    ) -> PoseReference:
        """The reach whose duration covers its SE(3) length at ``mean_speed`` (m/s), see :func:`reach_duration`."""
        length = pose_distance(start, goal, length_scale)
        return cls(start, goal, reach_duration(length, mean_speed, min_duration), time_law)

    def length(self, length_scale: float) -> float:
        """SE(3) length ``√(‖Δp‖² + (ℓ θ)²)`` (m) of the move, see :func:`pose_distance`."""
        scale = _nonnegative(length_scale, "length_scale")
        return float(np.hypot(self.distance, scale * self.angle))

    def progress(self, t: ArrayLike, order: int = 0) -> float | np.ndarray:
        """``dᵏs/dtᵏ`` at time(s) ``t`` (s); time is clamped to ``[0, T]``."""
        return self.time_law.of_time(t, self.duration, order)

    def pose(self, t: float) -> pin.SE3:
        """Reference pose at time ``t`` (s); the start before 0, the goal (exactly) after ``T``."""
        t = _finite_time(t)
        if t <= 0.0:
            return self.start.copy()
        if t >= self.duration:
            return self.goal.copy()
        s = float(self.progress(t))
        rotation = pin.exp3(s * self.rotation_vector) @ self.start.rotation
        return pin.SE3(rotation, self.start.translation + s * self.displacement)

    def sample(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(N, 3)`` (m) and rotations ``(N, 3, 3)`` at the ``N`` times ``times`` (s)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise InvalidParameterError("sample times must be a finite 1-D array of seconds")
        s = np.asarray(self.progress(t))
        positions = self.start.translation + s[:, None] * self.displacement
        rotations = np.empty((t.size, 3, 3))
        for k, sk in enumerate(s):
            rotations[k] = pin.exp3(sk * self.rotation_vector) @ self.start.rotation
        rotations[t <= 0.0] = self.start.rotation
        rotations[t >= self.duration] = self.goal.rotation
        positions[t <= 0.0] = self.start.translation
        positions[t >= self.duration] = self.goal.translation
        return positions, rotations

    def velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """World-frame linear (m/s) and angular (rad/s) velocity at ``t``: ``ṡ Δp`` and ``ṡ ω``."""
        ds = float(self.progress(_finite_time(t), order=1))
        return ds * self.displacement, ds * self.rotation_vector

    def acceleration(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """World-frame linear (m/s²) and angular (rad/s²) acceleration at ``t``: ``s̈ Δp`` and ``s̈ ω``."""
        dds = float(self.progress(_finite_time(t), order=2))
        return dds * self.displacement, dds * self.rotation_vector

    def __repr__(self) -> str:
        return (
            f"PoseReference(distance={self.distance:.4g} m, angle={self.angle:.4g} rad, "
            f"duration={self.duration:.4g} s, time_law={self.time_law.name!r})"
        )


class RetimedReference:
    """The rest of a reach re-planned from the hand's moving state: minimum jerk to rest at the goal.

    From ``start`` (pose at ``start_time``) with world-frame linear and angular velocity ``velocity`` (6,) and
    acceleration ``acceleration`` (6,), to ``goal`` at ``start_time + duration`` with zero velocity and
    acceleration, each coordinate on a :class:`~qpreach.timelaw.MinimumJerkSegment`:

    - position: ``p(t)`` the segment from ``p₀`` (with ``v₀``, ``a₀``) to ``p_f``;
    - orientation: ``R(t) = exp3(r(t)) R₀``, ``r`` the segment from 0 (with ``ω₀``, ``ω̇₀``) to
      ``log3(R_f R₀ᵀ)``. At ``r = 0`` the world angular velocity of ``R`` is ``ṙ`` and its acceleration ``r̈``
      (``dexp(r) = I + ½[r]× + …``), so the hand-over is C² in orientation as in position; when ``ω₀`` and
      ``ω̇₀`` lie on the remaining rotation axis, ``R(t)`` stays on the SO(3) geodesic to the goal.

    When ``duration`` is the time left of the original reach, this is the original minimum-jerk reference plus
    the minimum-jerk sub-movement that removes the hand's lag (Flash & Henis 1991, superposition): the two
    quintics meet the same six boundary conditions. ``pose(t)`` takes the same (absolute) times as
    :meth:`PoseReference.pose`.
    """

    def __init__(
        self,
        start: pin.SE3,
        velocity: ArrayLike,
        acceleration: ArrayLike,
        goal: pin.SE3,
        start_time: float,
        duration: float,
    ) -> None:
        self.start = check_pose(start, "hand-over start pose")
        self.goal = check_pose(goal, "hand-over goal pose")
        v, a = (np.asarray(x, dtype=float) for x in (velocity, acceleration))
        if v.shape != (6,) or a.shape != (6,) or not (np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise InvalidParameterError("hand-over velocity and acceleration must be finite 6-vectors (v, ω)")
        self.start_time = _finite_time(start_time)
        self.duration = check_duration(duration, "hand-over duration")
        remaining = np.array(pin.log3(self.goal.rotation @ self.start.rotation.T))
        self._position = minimum_jerk_segment(
            self.start.translation, v[:3], a[:3], self.goal.translation, self.duration
        )
        self._rotation = minimum_jerk_segment(np.zeros(3), v[3:], a[3:], remaining, self.duration)

    def pose(self, t: float) -> pin.SE3:
        """Reference pose at time ``t`` (s, the clock of the reach); the goal (exactly) from the end on."""
        tau = _finite_time(t) - self.start_time
        if tau >= self.duration:
            return self.goal.copy()
        rotation = pin.exp3(self._rotation.at(tau)) @ self.start.rotation
        return pin.SE3(rotation, self._position.at(tau))

    def velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Linear (m/s) velocity and the rotation-vector rate ``ṙ`` (rad/s, the angular velocity at the start)."""
        tau = _finite_time(t) - self.start_time
        return self._position.at(tau, 1), self._rotation.at(tau, 1)

    def __repr__(self) -> str:
        return (
            f"RetimedReference(from t = {self.start_time:.4g} s, duration={self.duration:.4g} s, "
            f"distance={np.linalg.norm(self.goal.translation - self.start.translation):.4g} m)"
        )


def pose_distance(start: pin.SE3, goal: pin.SE3, length_scale: float) -> float:
    """SE(3) length ``√(‖p_f − p₀‖² + (ℓ θ)²)`` (m) of the geodesic move, ``θ`` its rotation angle (rad).

    ``ℓ`` (m/rad) is the length scale of eq. (11): with the block-diagonal metric ``diag(β I, δ I)``,
    ``ℓ = δ / β`` (the ratio of the orientation and position costs of a frame task), so that one radian
    weighs as much as ``ℓ`` metres.
    """
    a, b = check_pose(start, "start pose"), check_pose(goal, "goal pose")
    scale = _nonnegative(length_scale, "length_scale")
    angle = float(np.linalg.norm(pin.log3(b.rotation @ a.rotation.T)))
    return float(np.hypot(np.linalg.norm(b.translation - a.translation), scale * angle))


def reach_duration(length: float, mean_speed: float, min_duration: float = 0.0) -> float:
    """Duration ``max(length / mean_speed, min_duration)`` (s) of a move of ``length`` (m) at ``mean_speed``.

    The mean speed is the length over the duration whatever the time law (the minimum-jerk peak is 1.875 times
    it). A zero-length move needs ``min_duration > 0``: it then holds the pose for that long.

    Raises:
        InvalidParameterError: negative length, speed ≤ 0, or a zero-length move without ``min_duration``.
    """
    length = _nonnegative(length, "move length")
    speed = float(mean_speed)
    if not np.isfinite(speed) or speed <= 0.0:
        raise InvalidParameterError(f"mean speed must be finite and > 0 m/s, got {mean_speed!r}")
    duration = max(length / speed, _nonnegative(min_duration, "min_duration"))
    if duration <= 0.0:
        raise InvalidParameterError("the move has zero length: give min_duration > 0 to hold the pose")
    return duration


def via_point_references(
    poses: Sequence[pin.SE3],
    durations: float | Sequence[float] | None = None,
    *,
    mean_speed: float | None = None,
    length_scale: float = 0.0,
    min_duration: float = 0.0,
    time_law: str | TimeLaw = "minimum_jerk",
) -> list[PoseReference]:
    """One :class:`PoseReference` per leg of ``poses[0] ⇒ poses[1] ⇒ …``, each starting where the last ended.

    Durations come from ``durations`` (one for every leg, or one number for all legs) or, when it is ``None``,
    from ``mean_speed`` (m/s) and each leg's SE(3) length with ``length_scale`` (m/rad), see
    :func:`reach_duration`. Legs that do not move then last ``min_duration``.
    """
    legs = list(poses)
    if len(legs) < 2:
        raise InvalidParameterError(f"a via-point sequence needs at least 2 poses, got {len(legs)}")
    checked = [check_pose(p, f"pose {k}") for k, p in enumerate(legs)]
    n = len(checked) - 1
    if durations is None:
        if mean_speed is None:
            raise InvalidParameterError("give either durations or mean_speed")
        return [
            PoseReference.from_mean_speed(a, b, mean_speed, length_scale, min_duration, time_law)
            for a, b in itertools.pairwise(checked)
        ]
    try:
        per_leg = np.asarray(durations, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"durations must be numbers of seconds, got {durations!r}") from None
    if per_leg.ndim == 0:
        per_leg = np.full(n, float(per_leg))
    if per_leg.shape != (n,):
        raise InvalidParameterError(f"{n} legs need {n} durations, got {per_leg.size}")
    return [PoseReference(checked[k], checked[k + 1], per_leg[k], time_law) for k in range(n)]


def _finite_time(t: float) -> float:
    value = float(t)
    if not np.isfinite(value):
        raise InvalidParameterError(f"time must be finite, got {t!r}")
    return value


def _nonnegative(value: float, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(number) or number < 0.0:
        raise InvalidParameterError(f"{what} must be finite and ≥ 0, got {value!r}")
    return number
