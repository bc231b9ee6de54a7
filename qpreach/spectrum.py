"""The spectrum stage of the step: singular values of the weighted Jacobian and the filter's damping.

From the m×m matrix ``G = J W⁻¹ Jᵀ = U Σ² Uᵀ`` (one symmetric eigen-decomposition; ``σ_i`` are the singular
values of ``J L⁻ᵀ`` and ``u_i`` its left singular vectors) and the :class:`~qpreach.filter.SigmaFilter`:
``α_i²`` (paper eqs. 6–7), ``1/σ_i²`` (``G⁻¹`` in the basis U) and ``1/(σ_i² + α_i²)`` (``(G + F)⁻¹``).
Directions with ``σ ≤`` :data:`KERNEL_RTOL` ``σ_max`` are exact kernel directions: ``1/σ² = 0`` there, and
``1/(σ² + α²) = 0`` unless the filter damps them (pseudo-inverse semantics).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from .filter import SigmaFilter

__all__ = ["KERNEL_RTOL", "Spectrum", "spectrum"]

#: Singular values below this fraction of σ_max are treated as exact kernel directions.
KERNEL_RTOL = 1e-6

_new = tuple.__new__  # builds a Spectrum without the generated __new__'s argument handling (0.2 µs per step)


class Spectrum(NamedTuple):
    """Eigen-decomposition of ``G`` with the filter applied; arrays of shape ``(m,)`` but ``U`` (m×m).

    ``f_inv is g_inv`` when nothing is damped (the closed form then takes its shorter expression).
    """

    sigma: np.ndarray  # singular values of J L⁻ᵀ, descending
    U: np.ndarray  # left singular vectors (columns)
    alpha2: np.ndarray  # α_i², zero above the threshold
    g_inv: np.ndarray  # 1/σ_i², 0 on kernel directions
    f_inv: np.ndarray  # 1/(σ_i² + α_i²)
    filtered: bool  # whether any σ_i is below the threshold


def spectrum(G: np.ndarray, flt: SigmaFilter, threshold: float, zeros: np.ndarray) -> Spectrum:
    """The :class:`Spectrum` of ``G`` (only its upper triangle is read) under ``flt``.

    ``threshold`` is ``flt.threshold`` when the filter is enabled, else ``-1`` (nothing damped); ``zeros`` a
    zero vector of length m, returned as ``alpha2`` when nothing is damped (callers must not write into it).
    """
    # dsyev reads the upper triangle only: G need not be symmetrised (and is faster than dsyevd at m ≤ 18)
    lam, U, _ = lapack.dsyev(G)
    smallest, largest = float(lam[0]), float(lam[-1])  # ascending
    if smallest < 0.0:  # rounding below a zero eigenvalue
        np.maximum(lam, 0.0, out=lam)
        smallest = 0.0
    lam, U = lam[::-1], U[:, ::-1]
    sigma = np.sqrt(lam)
    # σ are sorted: with the smallest above the threshold nothing is damped
    filtered = smallest < threshold * threshold if threshold > 0.0 else False
    alpha2 = flt.alpha_squared(sigma) if filtered else zeros
    if smallest > KERNEL_RTOL * KERNEL_RTOL * largest:
        g_inv = 1.0 / lam
        f_inv = 1.0 / (lam + alpha2) if filtered else g_inv
    else:
        kernel = sigma <= KERNEL_RTOL * sigma[0] if sigma[0] > 0.0 else np.ones(len(sigma), dtype=bool)
        with np.errstate(divide="ignore"):
            g_inv = np.where(kernel, 0.0, 1.0 / lam)
            f_inv = np.where(kernel & (alpha2 <= 0.0), 0.0, 1.0 / (lam + alpha2))
    return _new(Spectrum, (sigma, U, alpha2, g_inv, f_inv, filtered))
