"""The parts of the step's quadratic program, each built by its own stage of :meth:`qpreach.IK.step`.

``minimise ½ dqᵀ H dq + gᵀ dq  subject to  lower ≤ dq ≤ upper  and  A dq ≤ b``: the objective
(:class:`Objective`), the box of joint position and velocity limits (:class:`Box`) and optional general
inequality rows (:class:`Inequalities`, e.g. distance constraints).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Box", "Inequalities", "Objective"]


class Objective(NamedTuple):
    """``½ dqᵀ H dq + gᵀ dq``: ``H`` (n×n, symmetric positive definite) and ``g`` (n,)."""

    H: np.ndarray
    g: np.ndarray


class Box(NamedTuple):
    """``lower ≤ dq ≤ upper`` (n,), with ``lower ≤ upper``."""

    lower: np.ndarray
    upper: np.ndarray

    def contains(self, dq: np.ndarray) -> bool:
        """Whether ``dq`` satisfies every bound."""
        return bool(np.minimum(dq - self.lower, self.upper - dq).min() >= 0.0)


class Inequalities(NamedTuple):
    """General inequality rows ``A dq ≤ b``: ``A`` (r×n), ``b`` (r,)."""

    A: np.ndarray
    b: np.ndarray

    def contains(self, dq: np.ndarray) -> bool:
        """Whether ``dq`` satisfies every row."""
        return bool((self.A @ dq <= self.b).all())
