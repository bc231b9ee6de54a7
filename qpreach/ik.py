"""The filtered, inertia-weighted QP step (paper section II.C, eqs. 5–7; DESIGN.md "The step").

For stacked task rows ``J dq ≈ e`` (m rows, n joints), metric ``W = L Lᵀ`` and posture ``z``, one step solves

    minimise   ½ dqᵀ H dq + gᵀ dq
    subject to max(q_min ⊖ q, −v_max·dt) ≤ dq ≤ min(q_max ⊖ q, v_max·dt)

    H = JᵀJ + L Ṽ_m A² Ṽ_mᵀ Lᵀ + c_p N,    g = −Jᵀe − c_p N z,    N = L Ṽ_⊥ Ṽ_⊥ᵀ Lᵀ

with ``J L⁻ᵀ = U Σ Ṽᵀ`` and ``A² = diag(α_i²)`` from the :class:`~qpreach.filter.SigmaFilter`. When no bound is
active its optimum is the paper's scheme, for any posture cost ``c_p > 0``:

    dq = W⁻¹Jᵀ(J W⁻¹Jᵀ + F)⁻¹ e + P_W z,   F = Σ α_i² u_i u_iᵀ,   P_W = I − W⁻¹Jᵀ(J W⁻¹Jᵀ)⁺J.

Everything is computed from the small m×m matrix ``G = J W⁻¹ Jᵀ = U Σ² Uᵀ`` (one symmetric eigen-decomposition):

    dq = z + W⁻¹JᵀU [(Σ² + A²)⁻¹ Uᵀe − Σ⁻² UᵀJz]
    H  = c_p W + Bᵀ diag(1 + (α² − c_p)/σ²) B,   B = UᵀJ
    g  = −Bᵀ Uᵀe − c_p (W z − Bᵀ Σ⁻² B z)

using ``L Ṽ_m A² Ṽ_mᵀ Lᵀ = JᵀU diag(α²/σ²) UᵀJ`` and ``N = W − Jᵀ G⁻¹ J``. Directions with σ below 1e-6·σ_max
are treated as exact kernel directions (pseudo-inverse semantics). If the closed-form step already satisfies
every bound it is the QP's optimum and the solver is skipped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from .exceptions import InvalidParameterError, InvalidTargetError, UnknownNameError
from .filter import NO_FILTER, SigmaFilter
from .limits import JointLimits
from .robot import Robot
from .solvers import check_solver, solve_box_qp
from .tasks import FrameTask, PostureTask

METRICS = ("inertia", "identity")

#: Null-space regulariser ``c_p`` used when no posture task is given (``z = 0``: minimum W-norm steps).
DEFAULT_NULLSPACE_COST = 1e-2

#: Singular values below this fraction of σ_max are treated as exact kernel directions.
KERNEL_RTOL = 1e-6

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.Convention.WORLD


class Step(NamedTuple):
    """Result of one :meth:`IK.step`.

    Attributes:
        dq: displacement over the step, shape ``(nv,)`` (rad or m; velocity is ``dq / dt``).
        q: next configuration ``q ⊕ dq``, shape ``(nq,)``.
        sigma: singular values of the weighted Jacobian ``J L⁻ᵀ``, descending, shape ``(m,)``.
        alpha: filter damping α_i of each singular value, shape ``(m,)``.
        active: which joints sit on a bound at the solution, shape ``(nv,)`` bool.
        outside: which joints started outside their position range (the step moves them back), ``(nv,)``.
        solver: the qpsolvers backend that solved the QP, or ``"closed_form"`` when no bound was active.
        status: ``"closed_form"``, ``"optimal"``, or ``"recovering"`` when a joint started outside its range.
        error: weighted task error ``e`` before the step, shape ``(m,)`` (task rows in stacking order).
    """

    dq: np.ndarray
    q: np.ndarray
    sigma: np.ndarray
    alpha: np.ndarray
    active: np.ndarray
    outside: np.ndarray
    solver: str
    status: str
    error: np.ndarray


class _BoundTask(NamedTuple):
    task: FrameTask
    frame_id: int
    J_rows: np.ndarray  # view of this task's rows of the stacked J
    e_rows: np.ndarray  # view of this task's entries of the stacked e
    select: slice | np.ndarray  # rows of the 6×nv frame Jacobian (a slice when contiguous: no copy)
    weight: np.ndarray  # (dim, 1) row costs
    row_weight: np.ndarray  # (dim,) the same, flat
    orientation: bool  # whether log3 is needed


def _selector(index: np.ndarray) -> slice | np.ndarray:
    if np.array_equal(index, np.arange(index[0], index[-1] + 1)):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


class IK:
    """Differential inverse kinematics with the paper's filter, the inertia metric and hard joint limits.

    Args:
        robot: from :func:`qpreach.load_robot`.
        tasks: one or several :class:`FrameTask` (rows are stacked in order: both hands, head, ...).
        posture: soft posture task in the W-weighted null space; ``None`` means ``z = 0`` (minimum W-norm).
        filter: the α(σ) filter; ``None`` disables filtering (weighted pseudo-inverse).
        metric: ``"inertia"`` for ``W = M(q)·n/tr M(q)``, ``"identity"`` for ``W = I``.
        solver: qpsolvers backend name (see :func:`qpreach.solvers.installed`); ``None`` picks the default.
        shortcut: skip the solver when the closed-form step satisfies every bound (same optimum).
        solver_options: extra keyword arguments for the backend.
    """

    def __init__(
        self,
        robot: Robot,
        tasks: FrameTask | Sequence[FrameTask],
        posture: PostureTask | None = None,
        filter: SigmaFilter | None = None,
        metric: str = "inertia",
        solver: str | None = None,
        shortcut: bool = True,
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        if metric not in METRICS:
            raise UnknownNameError("metric", metric, METRICS)
        tasks = [tasks] if isinstance(tasks, FrameTask) else list(tasks)
        if not tasks:
            raise InvalidParameterError("IK needs at least one FrameTask")
        for task in tasks:
            if not isinstance(task, FrameTask):
                raise InvalidParameterError(f"IK tasks must be FrameTask objects, got {type(task).__name__}")
        if posture is not None:
            posture.q_ref = robot.check_configuration(posture.q_ref, "posture q_ref")
            if np.ndim(posture.gain) == 1 and np.shape(posture.gain) != (robot.nv,):
                raise InvalidParameterError(
                    f"posture gain has {np.size(posture.gain)} values; robot {robot.name!r} has nv={robot.nv}"
                )
        self.robot = robot
        self.tasks = tasks
        self.posture = posture
        self.filter = NO_FILTER if filter is None else filter  # a property: checks it, caches its threshold
        self.metric = metric
        self.solver = check_solver(solver)
        self.shortcut = bool(shortcut)
        self.solver_options = dict(solver_options or {})
        self.limits = JointLimits(robot.model, robot.velocity_limit)
        self.dim = sum(task.dim for task in tasks)
        self._J = np.zeros((self.dim, robot.nv))
        self._e = np.zeros(self.dim)
        bound, start = [], 0
        for task in tasks:
            index, weight = task.rows
            rows = slice(start, start + task.dim)
            bound.append(
                _BoundTask(
                    task,
                    robot.check_moving_frame(task.frame),
                    self._J[rows],
                    self._e[rows],
                    _selector(index),
                    weight[:, None].copy(),
                    weight.copy(),
                    task.has_orientation,
                )
            )
            start += task.dim
        self._bound = bound
        self._err6 = np.zeros(6)
        self._zeros_m = np.zeros(self.dim)
        self._zeros_n = np.zeros(robot.nv)
        self._WiJt = np.zeros((robot.nv, self.dim))
        self._strict_lower = np.tril(np.ones((robot.nv, robot.nv), dtype=bool), -1)
        self._last_dq: np.ndarray | None = None

    @property
    def filter(self) -> SigmaFilter:
        """The α(σ) filter (assignable)."""
        return self._filter

    @filter.setter
    def filter(self, value: SigmaFilter) -> None:
        if not isinstance(value, SigmaFilter):
            raise InvalidParameterError(f"filter must be a SigmaFilter, got {type(value).__name__}")
        self._filter = value
        self._threshold = value.threshold if value.enabled else -1.0  # σ below it are damped; -1: off

    def step(self, q: np.ndarray, dt: float) -> Step:
        """One control step of ``dt`` seconds from configuration ``q`` toward the tasks' targets."""
        # The hot path of every application: each numpy call costs ~0.3-1 µs here, so the code avoids
        # temporaries and reductions it does not need (see ``qpreach bench``).
        robot, model, data = self.robot, self.robot.model, self.robot.data
        q = robot.check_configuration(q)
        if not (isinstance(dt, int | float | np.floating) and math.isfinite(dt) and dt > 0.0):
            raise InvalidParameterError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        J, e = self._task_rows(q)

        if self.posture is not None:
            z = self.posture.gain * pin.difference(model, q, self.posture.q_ref)
            c_p = self.posture.cost
        else:
            z = self._zeros_n
            c_p = DEFAULT_NULLSPACE_COST

        if self.metric == "inertia":
            M = pin.crba(model, data, q, _WORLD)  # the WORLD convention is the faster of the two
            scale = model.nv / M.diagonal().sum()  # W = scale·M, tr W = n
            WiJt = self._WiJt
            if robot.mimic:  # Pinocchio's sparse Cholesky does not take mimic joints
                WiJt[:] = robot.solve_mass(M, J.T)
            else:
                pin.cholesky.decompose(model, data)
                for i in range(self.dim):  # m task rows, not joints
                    WiJt[:, i] = pin.cholesky.solve(model, data, J[i])
            WiJt *= 1.0 / scale
            if not math.isfinite(WiJt.sum()):  # a singular M (massless bodies): say so, not "solver failed"
                raise robot.singular_metric_error(M)
        else:
            M, scale, WiJt = None, 1.0, J.T

        # dsyev reads the upper triangle only: G need not be symmetrised (and is faster than dsyevd at m ≤ 18)
        lam, U, _ = lapack.dsyev(J @ WiJt)
        lam, U = np.maximum(lam[::-1], 0.0), U[:, ::-1]
        sigma = np.sqrt(lam)
        # σ are sorted: with the smallest above the threshold nothing is damped
        filtered = sigma[-1] < self._threshold
        alpha2 = self.filter.alpha_squared(sigma) if filtered else self._zeros_m
        if sigma[-1] > KERNEL_RTOL * sigma[0]:
            g_inv = 1.0 / lam
            f_inv = 1.0 / (lam + alpha2) if filtered else g_inv
        else:
            kernel = sigma <= KERNEL_RTOL * sigma[0] if sigma[0] > 0.0 else np.ones(self.dim, dtype=bool)
            with np.errstate(divide="ignore"):
                g_inv = np.where(kernel, 0.0, 1.0 / lam)
                f_inv = np.where(kernel & (alpha2 <= 0.0), 0.0, 1.0 / (lam + alpha2))
        if f_inv is g_inv:  # nothing filtered: dq = z + W⁻¹JᵀG⁻¹(e − Jz)
            dq = z + WiJt @ (U @ (g_inv * (U.T @ (e - J @ z))))
        else:
            dq = z + WiJt @ (U @ (f_inv * (U.T @ e) - g_inv * (U.T @ (J @ z))))

        lower, upper, vdt_max = self.limits.box(q, dt)
        # the closed form is the optimum when it lies in the box and every joint is inside its range
        # (the box then contains 0: lower <= 0 <= upper)
        if (
            self.shortcut
            and np.minimum(dq - lower, upper - dq).min() >= 0.0
            and np.maximum(lower, -upper).max() <= 0.0
        ):
            return Step(
                dq=dq,
                q=pin.integrate(model, q, dq),
                sigma=sigma,
                alpha=np.sqrt(alpha2) if filtered else self._zeros_m.copy(),
                active=np.zeros(model.nv, dtype=bool),  # the unconstrained optimum: no bound binds
                outside=np.zeros(model.nv, dtype=bool),
                solver="closed_form",
                status="closed_form",
                error=e.copy(),
            )

        outside = self.limits.clip_outside(lower, upper, dt)
        W = self._metric_matrix(M, scale)
        B = U.T @ J
        H = B.T @ ((1.0 + (alpha2 - c_p) * g_inv)[:, None] * B)
        H += c_p * W
        H += H.T  # symmetric to the last bit, as some backends assume
        H *= 0.5
        g = -B.T @ (U.T @ e - c_p * (g_inv * (B @ z))) - c_p * (W @ z)
        # the solution is at most the unconstrained step and at most the widest bound
        dq = solve_box_qp(
            H,
            g,
            lower,
            upper,
            self.solver,
            self._last_dq,
            self.solver_options,
            scale=min(np.abs(dq).max(), vdt_max),
        )
        tol = 1e-9 * (upper - lower) + 1e-15
        active = (dq - lower <= tol) | (upper - dq <= tol)
        self._last_dq = dq
        return Step(
            dq=dq,
            q=pin.integrate(model, q, dq),
            sigma=sigma,
            alpha=np.sqrt(alpha2),
            active=active,
            outside=outside,
            solver=self.solver,
            status="recovering" if outside.any() else "optimal",
            error=e.copy(),
        )

    def linearize(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the stacked weighted task Jacobian ``J`` (m×nv) and error ``e`` (m) at ``q``."""
        J, e = self._task_rows(self.robot.check_configuration(q))
        return J.copy(), e.copy()

    def _task_rows(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stacked weighted Jacobian ``J`` (m×nv) and error ``e`` (m) at ``q`` (one kinematics pass)."""
        model, data = self.robot.model, self.robot.data
        pin.computeJointJacobians(model, data, q)
        err, err_p, err_r = self._err6, self._err6[:3], self._err6[3:]
        for task, frame_id, J_rows, e_rows, select, weight, row_weight, orientation in self._bound:
            target = task.target
            if target is None:
                raise InvalidTargetError(f"task on {task.frame!r} has no target: call set_target() first")
            placement = pin.updateFramePlacement(model, data, frame_id)
            # (6,) when nv = 1: reshape keeps it 6×nv
            J6 = pin.getFrameJacobian(model, data, frame_id, _LWA).reshape(6, -1)
            np.multiply(weight, J6[select], out=J_rows)
            np.subtract(target.translation, placement.translation, out=err_p)
            if orientation:
                err_r[:] = pin.log3(target.rotation.dot(placement.rotation.T))
            np.multiply(task.gain * row_weight, err[select], out=e_rows)
        return self._J, self._e

    def _metric_matrix(self, M: np.ndarray | None, scale: float) -> np.ndarray:
        """The metric W (n×n): the normalised mass matrix ``M`` from ``crba`` (upper triangle), or I."""
        if M is None:
            return np.eye(self.robot.nv)
        W = np.where(self._strict_lower, M.T, M)
        W *= scale
        return W

    def describe(self) -> dict[str, Any]:
        """Plain-data description of the tasks, filter, metric and solver, for result files."""
        return {
            "tasks": [task.as_dict() for task in self.tasks],
            "posture": None if self.posture is None else self.posture.as_dict(),
            "filter": self.filter.as_dict(),
            "metric": self.metric,
            "solver": self.solver,
        }
