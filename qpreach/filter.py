"""The paper's singular-value filter α(σ) (section II.C, eqs. 6–7).

The filtered, weighted pseudo-inverse ``J⁺_{W,F} = W⁻¹Jᵀ(JW⁻¹Jᵀ + F)⁻¹`` with ``F = Σ α_i² u_i u_iᵀ`` damps each
singular direction ``u_i`` of the weighted Jacobian ``J̃ = J L⁻ᵀ`` (``W = L Lᵀ``) by its own ``α_i``:
``α_i = 0`` when ``σ_i ≥ ε`` (the straight line is cheap enough) and a continuous ``α_i(σ_i)`` below the
threshold ``ε``, reaching ``λ_max`` at ``σ_i = 0``. The task-space displacement obtained along ``u_i`` is then
``σ_i² / (σ_i² + α_i²)`` of the requested one: the hand leaves the straight line exactly where following it
would cost too much joint motion.

Units: ``σ`` and ``ε`` are in task units per unit of W-norm of ``dq`` (m per √(normalised inertia)·rad for the
inertia metric); ``λ_max`` has the units of ``σ``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .exceptions import InvalidParameterError, UnknownNameError
from .values import is_real

#: Largest threshold ε and max_damping λ_max accepted (units of σ): λ_max² overflowed at 1e300.
MAX_FILTER_VALUE = 1e6


def _quadratic(x: np.ndarray) -> np.ndarray:
    """α²/λ² = 1 − x², the numerical filtering of Maciejewski & Klein, Chiaverini (DESIGN default)."""
    return 1.0 - x * x


def _linear(x: np.ndarray) -> np.ndarray:
    """α/λ = 1 − x: steeper near the threshold."""
    return (1.0 - x) ** 2


def _smooth(x: np.ndarray) -> np.ndarray:
    """α²/λ² = 1 − (3x² − 2x³): C¹ at the threshold (dα²/dσ = 0 there)."""
    return 1.0 - x * x * (3.0 - 2.0 * x)


def _quartic(x: np.ndarray) -> np.ndarray:
    """α²/λ² = (1 − x)⁴: α² and its first three derivatives vanish at the threshold, so the closed-loop gain
    ``g = σ²/(σ² + α²)`` of a direction leaves 1 smoothly; it falls to ½ about ``√(ε/λ)·ε`` below ε (against
    ``ε³/(2λ²)`` for the quadratic profile), so that a hand entering or leaving the filtered region at speed
    slows down or speeds up over several steps rather than in one."""
    return (1.0 - x) ** 4


#: profile name -> α²/λ_max² as a function of x = σ/ε ∈ [0, 1); each is 1 at x = 0 and 0 at x = 1.
PROFILES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "quadratic": _quadratic,
    "linear": _linear,
    "smooth": _smooth,
    "quartic": _quartic,
}


@dataclass(frozen=True, slots=True)
class SigmaFilter:
    """α(σ) filter: ``α = 0`` for ``σ ≥ threshold``, ``α² = max_damping² · p(σ/threshold)`` below.

    Attributes:
        threshold: ε ≥ 0; ``0`` disables the filter (plain weighted pseudo-inverse).
        max_damping: λ_max ≥ 0, the damping reached at σ = 0.
        profile: one of :data:`PROFILES` (default ``"quadratic"``: ``α² = λ²(1 − (σ/ε)²)``).
    """

    threshold: float = 0.0
    max_damping: float = 0.0
    profile: str = "quadratic"

    def __post_init__(self) -> None:
        for name in ("threshold", "max_damping"):  # λ_max² must not overflow: 1e6 is far above any σ in m
            value = getattr(self, name)
            if not (is_real(value) and 0.0 <= value <= MAX_FILTER_VALUE):  # NaN fails too
                raise InvalidParameterError(
                    f"SigmaFilter {name} must be finite and >= 0 (at most {MAX_FILTER_VALUE:g}), got {value!r}"
                )
            object.__setattr__(self, name, float(value))
        if not isinstance(self.profile, str) or self.profile not in PROFILES:
            raise UnknownNameError("filter profile", self.profile, PROFILES)

    @classmethod
    def relative(
        cls, sigma_scale: float, threshold: float, max_damping: float, profile: str = "quadratic"
    ) -> SigmaFilter:
        """A filter whose ε and λ_max are fractions of a singular-value scale of the robot, e.g.
        :func:`qpreach.calibration.typical_sigma` (the median σ_max of ``J L⁻ᵀ`` over its workspace), so that one
        setting carries across robots: ``ε = threshold · sigma_scale``, ``λ_max = max_damping · sigma_scale``."""
        if not (is_real(sigma_scale) and np.isfinite(sigma_scale) and sigma_scale > 0):
            raise InvalidParameterError(
                f"SigmaFilter sigma_scale must be finite and > 0, got {sigma_scale!r}"
            )
        for name, value in (("threshold", threshold), ("max_damping", max_damping)):
            if not (is_real(value) and np.isfinite(value) and value >= 0):
                raise InvalidParameterError(
                    f"SigmaFilter.relative {name} must be a finite fraction >= 0, got {value!r}"
                )
        return cls(float(threshold * sigma_scale), float(max_damping * sigma_scale), profile)

    @property
    def enabled(self) -> bool:
        """True when the filter damps anything (ε > 0 and λ_max > 0)."""
        return self.threshold > 0.0 and self.max_damping > 0.0

    def as_dict(self) -> dict[str, float | str]:
        """Plain-data form, for result files and JSON."""
        return {
            "threshold": self.threshold,
            "max_damping": self.max_damping,
            "profile": self.profile,
        }

    def alpha_squared(self, sigma: np.ndarray) -> np.ndarray:
        """α_i² for singular values ``sigma`` (any shape)."""
        sigma = np.asarray(sigma, dtype=float)
        if not self.enabled:
            return np.zeros_like(sigma)
        x = np.minimum(sigma / self.threshold, 1.0)
        return self.max_damping**2 * PROFILES[self.profile](x)

    def alpha(self, sigma: np.ndarray) -> np.ndarray:
        """α_i ≥ 0 for singular values ``sigma``."""
        return np.sqrt(self.alpha_squared(sigma))


#: The filter that does nothing (threshold 0).
NO_FILTER = SigmaFilter()
