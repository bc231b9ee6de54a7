"""QP backends, through qpsolvers: choice of solver, solver options, and failures that say why.

The step's QP is dense and small (n ≤ ~60 variables, box constraints, optional general inequality rows). Active-set dense solvers (daqp,
quadprog, proxqp) are the natural fit; the default is the fastest installed one as measured by ``qpreach bench``.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import daqp
import numpy as np
import qpsolvers
import scipy.sparse as sp

from .exceptions import SolverFailure, UnknownSolverError
from .qp import Box, Inequalities, Objective

__all__ = [
    "DAQP_EXIT_FLAGS",
    "LIMITS",
    "OPTIONS",
    "PREFERRED",
    "TIME_LIMIT",
    "WARM_START",
    "check_solver",
    "default_solver",
    "installed",
    "solve_daqp",
    "solve_qp",
]

#: Preference order of the default solver (``qpreach bench`` measures it: daqp is the fastest here).
PREFERRED = ("daqp", "proxqp", "quadprog", "piqp", "osqp")

#: Options that make each backend solve to about 1e-9, so that all of them agree on the step.
OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {"primal_tol": 1e-12},  # its default 1e-6 is absolute: a thousandth of a millimetre-sized step
    # ADMM at 1e-9 stopped "solved inaccurate" or at its iteration limit on 93 of 3,000 random steps; at 1e-8
    # with 100,000 iterations it solves all 93 (objective within 7.4e-8 of daqp's, at most 48 ms)
    "osqp": {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True},
    # small proximal term: no bias. At 1e-14 it runs out of iterations on 8 of 6,000 random steps (the IK's
    # fallback solves those); 1e-12 solves them but leaves dq up to 5e-6 rad from the optimum (3e-8 at 1e-14)
    "proxqp": {"eps_abs": 1e-14, "eps_rel": 0.0, "rho": 1e-10},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "qpalm": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
    # ECOS ends with exit flag 10 ("close to optimal", which qpsolvers counts as no solution) on 7 of 3,000 random
    # steps at 1e-10, 1 at 1e-9 (the IK's fallback solves it), none at 1e-8; its objective on the README's 360
    # step problems is then within 1.1e-7, 1.5e-6 and 4.8e-5 of the optimum: 1e-9 fails in recovery no more
    "ecos": {"abstol": 1e-9, "reltol": 1e-9, "feastol": 1e-9},
    "cvxopt": {"abstol": 1e-12, "reltol": 1e-12, "feastol": 1e-12},
    "highs": {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
}

#: Seconds any backend that takes a time limit may spend on one step's QP (a step normally takes < 10 ms).
TIME_LIMIT = 1.0
#: What stops each backend, so that no step can run forever: HiGHS cycled without end on a 23-variable step of
#: human23 (condition number 3.7e6) under its default QP iteration limit of 2³¹ − 1. Iteration limits are the
#: backends' defaults where those are finite; a backend stopped by one fails with a SolverFailure that names it.
#: quadprog takes none: the Goldfarb–Idnani dual method adds or drops one constraint per iteration and ends.
LIMITS: dict[str, dict[str, Any]] = {
    "daqp": {"iter_limit": 1000},
    "osqp": {"max_iter": 100000, "time_limit": TIME_LIMIT},
    "proxqp": {"max_iter": 10000},
    "piqp": {"max_iter": 250},
    "clarabel": {"max_iter": 200, "time_limit": TIME_LIMIT},
    "qpalm": {"max_iter": 10000, "time_limit": TIME_LIMIT},
    "scs": {"max_iters": 100000, "time_limit_secs": TIME_LIMIT},
    "ecos": {"max_iters": 100},
    "cvxopt": {"maxiters": 100},
    "highs": {"qp_iteration_limit": 10000, "time_limit": TIME_LIMIT},
}
OPTIONS = {name: {**OPTIONS.get(name, {}), **LIMITS.get(name, {})} for name in (*OPTIONS, *LIMITS)}

_DENSE = frozenset(qpsolvers.dense_solvers)
#: Active-set backends that solve the KKT system exactly: their accuracy does not depend on the scale of x.
_EXACT = frozenset({"daqp", "quadprog"})
#: Backends solved without rescaling x: the exact ones, and ECOS, whose interior point runs into numerical
#: problems (exit flag -2, "search direction unreliable") on the rescaled small steps and converges unscaled.
_UNSCALED = _EXACT | {"ecos"}
#: Backends that emit no warnings on the step's problems (no need to catch them, which costs ~2 µs).
_QUIET = frozenset({"daqp", "quadprog", "proxqp", "piqp"})

#: Backends that use a primal warm start.
WARM_START = frozenset({"proxqp", "osqp", "qpalm", "piqp", "highs"})


def installed() -> list[str]:
    """Names of the installed qpsolvers backends."""
    return list(qpsolvers.available_solvers)


def default_solver() -> str:
    """The preferred installed backend."""
    for name in PREFERRED:
        if name in qpsolvers.available_solvers:
            return name
    if not qpsolvers.available_solvers:
        raise UnknownSolverError("(any)", [])
    return qpsolvers.available_solvers[0]


def check_solver(name: str | None) -> str:
    """``name`` if it is an installed backend (``None`` picks the default); else :class:`UnknownSolverError`."""
    if name is None:
        return default_solver()
    if name not in qpsolvers.available_solvers:
        raise UnknownSolverError(name, qpsolvers.available_solvers)
    return name


def solve_qp(
    objective: Objective,
    box: Box,
    solver: str,
    rows: Inequalities | None = None,
    initvals: np.ndarray | None = None,
    options: dict[str, Any] | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """Minimise ``½ xᵀHx + gᵀx`` subject to ``lower ≤ x ≤ upper`` (and ``A x ≤ b``) with backend ``solver``.

    daqp is called directly (:func:`solve_daqp`, cold); every other backend through qpsolvers, the warm-starting
    ones from ``initvals``. ``scale`` is the expected
    magnitude of ``x``: iterative backends solve for ``y = x / scale`` (``½ yᵀHy + (g/scale)ᵀy``,
    ``A y ≤ b/scale``, same optimum), so that their absolute tolerances act as relative ones on small steps.
    Returns the solution clipped into the box (solvers meet bounds only to their tolerance; the bounds are hard).
    Raises :class:`SolverFailure` naming the solver and its status when no solution comes back.
    """
    if solver == "daqp":
        return solve_daqp(objective, box, rows, options)[0]
    H, g = objective
    lower, upper = box
    if solver in _UNSCALED or not (np.isfinite(scale) and scale > 0.0):
        scale = 1.0
    inv = 1.0 / scale
    A = b = None
    if rows is not None:
        A, b = rows.A, rows.b * inv if scale != 1.0 else rows.b
        if solver not in _DENSE:
            A = sp.csc_matrix(A)
    if scale != 1.0:
        g, lower_s, upper_s = g * inv, lower * inv, upper * inv
    else:
        lower_s, upper_s = lower, upper
    P = H if solver in _DENSE else sp.csc_matrix(H)
    kwargs = {**OPTIONS.get(solver, {}), **options} if options else OPTIONS.get(solver, {})
    if initvals is not None and solver in WARM_START:
        kwargs = {**kwargs, "initvals": initvals * inv}
    problem = qpsolvers.Problem(P, g, G=A, h=b, lb=lower_s, ub=upper_s)
    try:
        if solver in _QUIET:
            solution = qpsolvers.solve_problem(problem, solver=solver, **kwargs)
        else:  # e.g. osqp and ecos warn about their own status; the status is reported below instead
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(problem, solver=solver, **kwargs)
    except Exception as exc:  # backends raise their own types; report them uniformly
        raise SolverFailure(solver, f"{type(exc).__name__}: {exc}") from exc
    if not solution.found or solution.x is None or not np.isfinite(solution.x.sum()):
        raise SolverFailure(solver, f"{_status(solution)}{_limits(solver, kwargs)}")
    x = scale * solution.x  # a new array: some backends return read-only ones
    # solvers meet bounds to their tolerance only; the bounds are hard
    return np.minimum(np.maximum(x, lower, out=x), upper, out=x)


#: DAQP's exit flags (https://darnstrom.github.io/daqp/parameters): > 0 is a solution.
DAQP_EXIT_FLAGS = {
    -1: "infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "nonconvex problem",
    -6: "initial working set overdetermined",
}


def solve_daqp(
    objective: Objective,
    box: Box,
    rows: Inequalities | None = None,
    options: dict[str, Any] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`solve_qp` through ``daqp.solve`` on the dense arrays (the box as DAQP's simple bounds, the rows after
    it), without qpsolvers' problem building. Returns the solution and DAQP's multipliers (box first, then rows;
    ``λ < 0`` on a lower bound, ``> 0`` on an upper one, 0 off the working set)."""
    H, g = objective
    lower, upper = box
    n = g.size
    if rows is None:
        A, bupper, blower = _NO_ROWS.get(n), upper, lower
        if A is None:
            A = _NO_ROWS[n] = np.zeros((0, n))
        sense = _SENSE.get(n)
        if sense is None:
            sense = _SENSE[n] = np.zeros(n, dtype=np.intc)
    else:
        r = rows.b.size
        A = rows.A
        bupper = np.concatenate([upper, rows.b])
        blower = np.concatenate([lower, np.full(r, -1e30)])  # DAQP's "no bound"
        sense = np.zeros(n + r, dtype=np.intc)
    settings = {**OPTIONS["daqp"], **options} if options else OPTIONS["daqp"]
    try:
        x, fval, flag, info = daqp.solve(H, g, A, bupper, blower, sense, **settings)
    except Exception as exc:  # report the backend's own error types uniformly
        raise SolverFailure("daqp", f"{type(exc).__name__}: {exc}") from exc
    if flag <= 0 or not math.isfinite(fval):
        reason = DAQP_EXIT_FLAGS.get(flag, "no solution")
        raise SolverFailure("daqp", f"exit flag {flag} ({reason}){_limits('daqp', settings)}")
    # bounds are met to DAQP's tolerance only; they are hard
    return np.minimum(np.maximum(x, lower, out=x), upper, out=x), info["lam"]


#: DAQP's inputs that do not change (no rows; every constraint a plain inequality), by problem size
_NO_ROWS: dict[int, np.ndarray] = {}
_SENSE: dict[int, np.ndarray] = {}


def _limits(solver: str, options: dict[str, Any]) -> str:
    """``"; limits: max_iter 20000, time_limit 1 s"``: the limits the backend ran under (see :data:`LIMITS`)."""
    shown = [
        f"{key} {options[key]:g}{' s' if 'time' in key else ''}"
        for key in LIMITS.get(solver, {})
        if key in options
    ]
    return f"; limits: {', '.join(shown)}" if shown else ""


def _status(solution: qpsolvers.Solution) -> str:
    """Best description of why a backend returned no solution."""
    extras = solution.extras or {}
    info = extras.get("info")
    for attr in ("status", "status_val", "exitflag"):
        if info is not None and hasattr(info, attr):
            return f"status {getattr(info, attr)!s}"
    for key in ("status", "exitflag", "exitFlag", "model_status"):
        if key in extras:
            text = extras.get("infostring")  # ECOS says what its exit flag means
            return f"status {extras[key]!s}" + (f" ({text})" if text else "")
    return "no solution found (infeasible, non-convex or iteration limit)"
