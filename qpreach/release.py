"""The smooth release of what the filter holds back: the minimum-jerk hand-over (DESIGN.md "Release").

While the α(σ) filter damps a direction ``u_i`` (paper eqs. 6–7), the hand obtains only the fraction
``g_i = σ_i² / (σ_i² + α_i²)`` of the displacement asked along it: the closed-loop error grows there. When ``σ_i``
climbs back toward ε the gain returns to 1 within a few steps and the whole request passes at once: the
reference's velocity along ``u_i`` plus ``K·e``, the lag accumulated while held. The hand's speed jumps (test 2 of
the paper: a third of the peak speed within 10 ms).

The hand-over: at the step where the held direction lets go (its gain rises through :attr:`Release.hold_gain`),
the rest of the reach is re-planned from where the hand *is*, with the velocity and acceleration it *has*, to
rest at the goal: a :class:`~qpreach.reference.RetimedReference` (minimum jerk with six boundary conditions, Flash
& Hogan 1985) lasting the time left of the reach (at least :attr:`Release.min_duration`). That step is taken
again toward the re-planned reference. The request is then continuous with the hand's own motion and the lag is
caught up as a minimum-jerk sub-movement (Flash & Henis 1991) instead of a jolt. Each step stays the paper's
scheme (eq. 5): only the task displacement it is asked for changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .exceptions import InvalidParameterError, UnknownNameError
from .reference import RetimedReference

__all__ = ["MECHANISMS", "Release", "closed_loop_gain", "hand_state"]

#: ``"handover"``: re-plan the rest of the reach when the filter lets go; ``"none"``: the plain closed loop.
MECHANISMS = ("handover", "none")


class Release(NamedTuple):
    """How tracking releases what the filter held back.

    Attributes:
        mechanism: one of :data:`MECHANISMS`.
        hold_gain: a direction is *held* while the filter passes less than this fraction of the displacement
            asked along it (``σ²/(σ² + α²) < hold_gain``); the hand-over happens when no direction is held any
            more after one was.
        window: the hand's velocity and acceleration at the hand-over are those of the cubic fitted (least
            squares) to its last ``window`` seconds of samples (at least four samples), whatever the rate.
        min_duration: shortest hand-over (s), used when the reach's own time is (nearly) up.
    """

    mechanism: str = "handover"
    hold_gain: float = 0.01
    window: float = 0.04
    min_duration: float = 0.2

    def checked(self) -> Release:
        """This release if its values are valid, else :class:`InvalidParameterError` / :class:`UnknownNameError`."""
        if self.mechanism not in MECHANISMS:
            raise UnknownNameError("release mechanism", self.mechanism, MECHANISMS)
        if not (isinstance(self.hold_gain, int | float) and 0.0 < self.hold_gain < 1.0):
            raise InvalidParameterError(f"release hold_gain must be in (0, 1), got {self.hold_gain!r}")
        for name in ("window", "min_duration"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0.0):
                raise InvalidParameterError(f"release {name} must be finite and > 0 s, got {value!r}")
        return self

    @property
    def enabled(self) -> bool:
        return self.mechanism == "handover"

    def held(self, sigma: np.ndarray, alpha: np.ndarray) -> bool:
        """Whether some direction of a step is held (its closed-loop gain below :attr:`hold_gain`)."""
        return bool(closed_loop_gain(sigma, alpha).min() < self.hold_gain)

    def retime(
        self,
        poses: Sequence[pin.SE3],
        dt: float,
        goal: pin.SE3,
        t: float,
        time_left: float,
    ) -> RetimedReference:
        """The re-planned rest of a reach at time ``t`` (s, the reach's clock), from the frame's recent ``poses``
        (oldest first, one per step of ``dt`` s, the last one now) to ``goal``."""
        velocity, acceleration = hand_state(poses, dt, self.window)
        duration = max(float(time_left), self.min_duration)
        return RetimedReference(poses[-1], velocity, acceleration, goal, t, duration)


def closed_loop_gain(sigma: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``σ_i² / (σ_i² + α_i²)`` per direction: the fraction of the asked task displacement along ``u_i`` that the
    filtered step obtains (1 where ``α_i = 0``, including exact kernel directions)."""
    s2, a2 = np.square(sigma), np.square(alpha)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(a2 > 0.0, s2 / (s2 + a2), 1.0)


def hand_state(poses: Sequence[pin.SE3], dt: float, window: float) -> tuple[np.ndarray, np.ndarray]:
    """World-frame velocity ``(v, ω)`` and acceleration ``(a, ω̇)`` (6-vectors) at the last of ``poses``.

    The cubic ``x(t) = x + ẋ t + ½ ẍ t² + ⅙ x⃛ t³`` is fitted by least squares to the samples of the last
    ``window`` s (``t ≤ 0``, at least four samples; fewer poses than that are padded with the oldest, a hand at
    rest before its first sample): the translations, and the rotation vectors ``log3(R_k R_Nᵀ)`` of each
    orientation relative to the last one. Exact on a cubic; on smooth motion the error is of order ``window²``
    times the fourth derivative, without the lag of a lower-order fit and independent of the rate, unlike
    differences of the last two or three samples.
    """
    count = max(4, round(window / dt) + 1)
    recent = list(poses)[-count:]
    recent = [recent[0]] * (count - len(recent)) + recent
    times = dt * (np.arange(count) - (count - 1))
    design = np.c_[np.ones(count), times, 0.5 * times**2, times**3 / 6.0]
    last = recent[-1].rotation
    samples = np.array(
        [np.r_[pose.translation, pin.log3(pose.rotation @ last.T)] for pose in recent]
    )  # (count, 6)
    coefficients = np.linalg.lstsq(design, samples, rcond=None)[0]
    return coefficients[1], coefficients[2]
