"""The step's box QP settled by its structure: a guessed active set, solved in closed form, accepted on KKT.

With ``x₀`` the closed-form step, the unconstrained optimum (``H x₀ = −g``), the step's QP is the H-norm
projection of ``x₀`` on the box (DESIGN.md, "The QP path"):

    minimise ½ (x − x₀)ᵀ H (x − x₀)   subject to   lower ≤ x ≤ upper.

For a set A of coordinates held on one of their bounds, ``x_A = b_A``, and the others free, the minimiser is

    x = x₀ + H⁻¹E_A λ,    λ = (E_Aᵀ H⁻¹ E_A)⁻¹ (b_A − x₀_A),

where ``λ = (H (x − x₀))_A`` is the gradient on the held coordinates and the gradient is zero on the free ones.
H is positive definite, so the KKT conditions are sufficient: ``x`` is the QP's optimum when every free coordinate
lies in its box and every multiplier pushes against its bound (``λ_a ≥ 0`` at a lower bound, ``≤ 0`` at an upper
one, any sign when the two bounds coincide), each to a tolerance scaled by the problem. Otherwise the guess is
corrected (free coordinates outside their box join A, held ones with the wrong sign leave it) for at most
:data:`MAX_ITERATIONS` rounds; :func:`settle` returns ``None`` when they do not settle it, and the caller hands
the problem to a QP backend.

Only columns of ``H⁻¹`` are needed, one per held coordinate: ``columns(index)`` gives them (the step computes
them from its factorisation, without forming H). The active set is small (a few joints on a bound), so it is kept
as plain Python data: each numpy call costs about a microsecond at these sizes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

__all__ = ["DUAL_RTOL", "MAX_ITERATIONS", "PRIMAL_RTOL", "Settled", "settle"]

#: Rounds of guess correction before the problem goes to a QP backend.
MAX_ITERATIONS = 8
#: A free coordinate may leave its box by this fraction of the box's width (then it is clipped).
PRIMAL_RTOL = 1e-10
#: A multiplier may have the wrong sign by this fraction of the largest multiplier.
DUAL_RTOL = 1e-10


class Settled(NamedTuple):
    """The QP's optimum found by :func:`settle`."""

    x: np.ndarray  # the solution, inside the box
    lower: list[int]  # coordinates held on their lower bound
    upper: list[int]  # coordinates held on their upper bound
    iterations: int  # rounds used (1: the guess was right)


def settle(
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    columns: Callable[[list[int]], np.ndarray],
    guess: dict[int, bool],
    max_iterations: int = MAX_ITERATIONS,
    refine: tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]] | None = None,
) -> Settled | None:
    """The minimiser of ``½ (x − x₀)ᵀ H (x − x₀)`` over ``lower ≤ x ≤ upper``, or ``None`` if not settled.

    Args:
        x0: the unconstrained minimiser (n,).
        lower, upper: the box (n,), ``lower ≤ upper``.
        columns: ``columns(index)`` is ``H⁻¹[:, index]`` (n × len(index)) for a list of coordinates.
        guess: the guessed active set, coordinate → ``True`` at its upper bound, ``False`` at its lower one; the
            coordinates where ``x0`` leaves the box are added to it.
        max_iterations: rounds of correction.
        refine: ``(v ↦ H v, v ↦ H⁻¹ v)``: one round of iterative refinement of the accepted answer. ``H⁻¹``
            written through the step's factorisation loses digits when ``c_p`` is small (its null-space part is
            scaled by ``1/c_p``); the gradient on the free coordinates, computed with ``H`` itself, is driven back
            to zero while the held ones stay on their bounds.
    """
    held = dict(guess)
    width = upper - lower
    tol = PRIMAL_RTOL * width
    low, high = lower - tol, upper + tol
    for a in np.flatnonzero((x0 < low) | (x0 > high)).tolist():
        held.setdefault(a, bool(x0[a] > upper[a]))
    for iteration in range(1, max_iterations + 1):
        if held:
            index = list(held)
            sides = [held[a] for a in index]
            target = [float(upper[a] if up else lower[a]) for a, up in zip(index, sides, strict=True)]
            C = columns(index)
            lam = _solve_block(C[index], np.subtract(target, x0[index]))
            if lam is None:  # rounding made the block indefinite: the backend takes over
                return None
            x = x0 + C @ lam
            x[index] = target
        else:
            index, sides, lam, x = [], [], np.zeros(0), x0.copy()
        outside = np.flatnonzero((x < low) | (x > high)).tolist()
        values = lam.tolist()
        dual_tol = DUAL_RTOL * max(map(abs, values), default=0.0)
        # the wrong sign: pulling away from the bound that holds it (either sign is right when the bounds meet)
        wrong = [
            a
            for a, up, v in zip(index, sides, values, strict=True)
            if (v > dual_tol if up else v < -dual_tol) and width[a] > 0.0
        ]
        if not outside and not wrong:
            if refine is not None and index:
                product, inverse = refine
                residual = product(x - x0)
                residual[index] = (
                    0.0  # the held coordinates' gradient is their multiplier: only F's must vanish
                )
                d = inverse(residual)
                mu = _solve_block(C[index], d[index])
                if mu is not None:  # x −= H⁻¹(ρ − E_A μ), which keeps x_A on its bounds
                    x -= d - C @ mu
                    x[index] = target
            np.minimum(np.maximum(x, lower, out=x), upper, out=x)
            return Settled(x, [a for a in index if not held[a]], [a for a in index if held[a]], iteration)
        for a in wrong:
            del held[a]
        for a in outside:
            held[a] = bool(x[a] > upper[a])
    return None


def _solve_block(block: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """``block⁻¹ rhs`` for the positive definite ``block = E_Aᵀ H⁻¹ E_A``; ``None`` if it is not (rounding)."""
    if len(rhs) == 1:  # one joint on a bound, the common case: no LAPACK call
        d = float(block[0, 0])
        return rhs / d if d > 0.0 else None
    # a principal block of the positive definite H⁻¹: a Cholesky solve, which also detects indefiniteness
    _, lam, info = lapack.dposv(block, rhs, lower=1)
    return lam if info == 0 else None
