"""Hard bounds of the step: joint position limits and velocity limits, as a box on ``dq``.

``max(q_min ⊖ q, −v_max·dt) ≤ dq ≤ min(q_max ⊖ q, v_max·dt)`` (DESIGN.md), with each side clipped to
``[−v_max·dt, v_max·dt]``. Clipping keeps the box non-empty when a joint starts *outside* its range: the joint
must then move back toward the range, by ``v_max·dt`` per step or by what is left to reach it, whichever is less.
Position limits bound the coordinates of vector-space joints (revolute, prismatic, helical, universal,
``JointModelTranslation``, ``SphericalZYX``), where ``q ⊕ dq = q + dq`` makes a position limit a box on ``dq``
(:func:`qpreach.joints.bounded_coordinates`). A free-flyer (floating base), planar, spherical (quaternion) or
continuous joint gets velocity bounds only: its configuration is not a vector space, and its position limits (a
floating base has none) are not boxes in the tangent space. Every tangent component has a velocity bound.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .joints import bounded_coordinates

__all__ = ["JointLimits"]


class JointLimits:
    """Position and velocity limits of a model, preprocessed for fast per-step bounds."""

    def __init__(self, model: pin.Model, velocity_limit: np.ndarray) -> None:
        self.q_index, self.v_index = bounded_coordinates(model)
        # one side may be Pinocchio's "no limit" (±DBL_MAX): q_min − q stays finite, and the velocity bound wins
        self.q_min = np.array(model.lowerPositionLimit)[self.q_index]
        self.q_max = np.array(model.upperPositionLimit)[self.q_index]
        self.velocity = np.asarray(velocity_limit, dtype=float).copy()
        self.velocity_max = float(self.velocity.max())
        # every coordinate is a bounded 1-DOF joint, in order (arms, humans): no index gathering per step
        self.direct = np.array_equal(self.q_index, np.arange(model.nq)) and np.array_equal(
            self.v_index, np.arange(model.nv)
        )

    def box(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
        """``max(q_min ⊖ q, −v_max dt)``, ``min(q_max ⊖ q, v_max dt)`` and ``max(v_max) dt``, *before* the
        clipping that a joint outside its range needs (:meth:`clip_outside` applies it; the step's fast path,
        which only runs when every joint is inside, does not need it)."""
        vdt = self.velocity * dt
        if self.direct:
            lower = np.maximum(self.q_min - q, -vdt)
            upper = np.minimum(self.q_max - q, vdt)
        else:
            lower, upper = -vdt, vdt.copy()
            qb = q[self.q_index]
            lower[self.v_index] = np.maximum(self.q_min - qb, -vdt[self.v_index])
            upper[self.v_index] = np.minimum(self.q_max - qb, vdt[self.v_index])
        return lower, upper, self.velocity_max * dt

    def clip_outside(self, lower: np.ndarray, upper: np.ndarray, dt: float) -> np.ndarray:
        """Finish a :meth:`box` in place for joints outside their range; returns which joints are outside.

        ``lower > 0`` (or ``upper < 0``) only for a joint outside its range: it must come back, at most at
        ``v_max``, so that side is clipped to ``±v_max dt`` too and the box stays non-empty.
        """
        outside = (lower > 0.0) | (upper < 0.0)
        if outside.any():
            vdt = self.velocity * dt
            np.minimum(lower, vdt, out=lower)
            np.maximum(upper, -vdt, out=upper)
        return outside
