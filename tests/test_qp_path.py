"""The QP path of the step (DESIGN.md "The QP path"): H formed from the stages, ``g = −H x₀``, daqp called
directly and warm-started from the last step's multipliers.

Its answers are checked against daqp and quadprog through qpsolvers, cold, on a reference QP built here from
DESIGN.md's formulas (Pinocchio's Jacobian and mass matrix, a full SVD of ``J L⁻ᵀ``), to 1e-8 relative, on thousands
of bounded steps of three robots (the panda with its mimic finger, ur5, the 36-DOF human), taken in sequences so
that the warm start is used as in a control loop: joints resting on a limit (the box touching zero), many bounds
active at once, velocity bounds, an ill-conditioned Hessian (c_p = 1e-4). A warm start that cannot be settled
within :data:`qpreach.solvers.WARM_ITERATIONS` falls through to a cold solve.
"""

from __future__ import annotations

import daqp
import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
from conftest import fraction, frame_pose, interior_configuration, rate_for, reference_metric, reference_rows

import qpreach as qr
from qpreach.qp import Box, Objective
from qpreach.solvers import OPTIONS, WARM_ITERATIONS, solve_daqp

#: relative agreement with the backends (‖dq − dq_backend‖∞ / ‖dq_backend‖∞)
RTOL = 1e-8
REFERENCES = ("daqp", "quadprog")
#: relative agreement with the reference QP built from DESIGN.md's formulas
FORMULATION_RTOL = 1e-6


def solve(H: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, solver: str) -> np.ndarray:
    """The backend's solution through qpsolvers, cold, with qpreach's options (daqp's primal tolerance 1e-12)."""
    x = qpsolvers.solve_qp(H, g, lb=lower, ub=upper, solver=solver, **OPTIONS.get(solver, {}))
    assert x is not None, solver
    return np.clip(x, lower, upper)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


class Episode:
    """A random bounded scene: a start with joints on their limits, a target moving away, a posture pull."""

    def __init__(self, robot: qr.Robot, rng: np.random.Generator, metric: str) -> None:
        lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        q = interior_configuration(robot, rng, margin=0.02)
        resting = rng.random(robot.nq) < 0.25  # joints exactly on a limit: a box side at zero
        q[resting] = np.where(rng.random(robot.nq) < 0.5, lo, hi)[resting]
        self.robot, self.q0, self.metric = robot, q, metric
        self.dt = float(rng.choice([0.002, 0.01, 0.05]))  # short steps: velocity bounds bind too
        pose = frame_pose(robot, q, robot.end_effector)
        reach = float(rng.choice([0.005, 0.05, 0.3]))
        self.start = pose
        self.goal = pin.SE3(
            pin.exp3(0.5 * reach * rng.normal(size=3)) @ pose.rotation,
            pose.translation + reach * rng.normal(size=3),
        )
        self.task = qr.FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=0.15)
        c_p = float(rng.choice([1e-4, 1e-2, 1.0]))
        q_ref = np.clip(q + 0.5 * rng.normal(size=robot.nq), lo, hi)
        self.posture = qr.PostureTask(q_ref, gain=rate_for(float(rng.uniform(0.1, 0.9)), self.dt), cost=c_p)
        self.filter = qr.SigmaFilter(float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.05, 1.0)))

    def target(self, k: int, steps: int) -> pin.SE3:
        """The target of step k: the goal, reached along the straight line over the episode."""
        s = min(1.0, 2.0 * (k + 1) / steps)
        return pin.SE3.Interpolate(self.start, self.goal, s)

    def ik(self, **kwargs: object) -> qr.IK:
        return qr.IK(
            self.robot, self.task, posture=self.posture, filter=self.filter, metric=self.metric, **kwargs
        )

    def reference_qp(self, q: np.ndarray) -> tuple[np.ndarray, ...]:
        """H, g and the box at q (DESIGN.md), from Pinocchio and a full SVD of J L⁻ᵀ: independent of qpreach.ik."""
        robot, dt = self.robot, self.dt
        J, e = reference_rows(robot, q, [self.task], dt)
        W = reference_metric(robot, q, self.metric)
        L = np.linalg.cholesky(W)
        _, sigma, Vt = np.linalg.svd(np.linalg.solve(L, J.T).T)  # J L⁻ᵀ = U Σ Ṽᵀ, full Ṽ
        # exact kernel directions (σ ≤ 1e-6 σ_max: a singular arm) belong to the null space (DESIGN.md)
        rank = int(np.sum(sigma > 1e-6 * sigma[0]))
        Vm, Vn = Vt[:rank].T, Vt[rank:].T
        N = L @ Vn @ Vn.T @ L.T
        z = fraction(self.posture.gain, dt) * pin.difference(robot.model, q, self.posture.q_ref)
        c_p = self.posture.cost
        H = J.T @ J + L @ Vm @ np.diag(self.filter.alpha_squared(sigma[:rank])) @ Vm.T @ L.T + c_p * N
        g = -J.T @ e - c_p * N @ z
        vdt = robot.velocity_limit * dt
        lower = np.maximum(robot.model.lowerPositionLimit - q, -vdt)
        upper = np.minimum(robot.model.upperPositionLimit - q, vdt)
        return 0.5 * (H + H.T), g, lower, upper


@pytest.fixture(scope="module")
def step_robots() -> dict[str, qr.Robot]:
    return {name: qr.load_robot(name) for name in ("panda", "ur5", "gepetto_human")}


@pytest.mark.parametrize("name", ["panda", "ur5", "gepetto_human"])
def test_qp_steps_equal_daqp_and_quadprog(step_robots, name):
    """150 episodes of 10 steps per robot, both metrics (over 1,000 QP steps per robot), warm-started as in use.

    Every step through the QP is daqp's and quadprog's solution, cold through qpsolvers, of the step's own QP
    (:meth:`IK.qp`) to 1e-8, wherever the two agree with each other to 1e-10 (they do not where H is singular to
    working precision, κ(H) ≥ 1e12: the human's three-revolute shoulders and hips in gimbal lock, where the
    normalised mass matrix loses rank; no backend determines the answer to 1e-8 there).

    The step's QP is also the reference QP, built here from DESIGN.md's formulas with a full SVD, where the weighted
    Jacobian is conditioned (σ_min ≥ 1e-3 σ_max): their data agree to ~1e-13 and the step is the reference's
    solution to 1e-6 relative (measured ≤ 5e-8: near-converged steps of 1e-6 rad on a bound whose multiplier
    vanishes move by ~1e-13 for such a difference). Near a singularity the closed form and H come from the
    eigen-decomposition of G = J W⁻¹ Jᵀ, whose small eigenvalues carry an absolute error ~ε σ_max² (σ_min ~ 1e-4
    σ_max: measured up to 2e-7 relative), so the step is as accurate as that decomposition."""
    robot = step_robots[name]
    rng = np.random.default_rng(len(name))
    qp_steps = several = touching = ill = undetermined = formulation = 0
    for k in range(150):
        episode = Episode(robot, rng, "inertia" if k % 2 else "identity")
        ik = episode.ik(solver="daqp")
        q = episode.q0
        for i in range(10):
            episode.task.set_target(episode.target(i, 10))
            (H, g), (lower, upper), _, _ = ik.qp(q, episode.dt)
            step = ik.step(q, episode.dt)
            if step.solver != "closed_form":
                assert np.all(lower <= step.dq) and np.all(step.dq <= upper)
                answers = {solver: solve(H, g, lower, upper, solver) for solver in REFERENCES}
                if relative(answers["daqp"], answers["quadprog"]) <= 1e-10:
                    for solver, x in answers.items():
                        assert relative(step.dq, x) <= RTOL, (k, i, solver)
                else:
                    undetermined += 1
                if step.sigma[-1] >= 1e-3 * step.sigma[0]:
                    Hr, gr, lower_r, upper_r = episode.reference_qp(q)
                    reference = solve(Hr, gr, lower_r, upper_r, "quadprog")
                    if relative(solve(Hr, gr, lower_r, upper_r, "daqp"), reference) <= 1e-10:
                        assert relative(step.dq, reference) <= FORMULATION_RTOL, (k, i, "reference")
                        formulation += 1
                qp_steps += 1
                several += step.active.sum() >= 3
                touching += bool(np.any((lower == 0.0) | (upper == 0.0)))
                ill += episode.posture.cost == 1e-4
            q = step.q
    assert qp_steps >= 1000, qp_steps
    assert several >= 300 and touching >= 300 and ill >= 300, (several, touching, ill)
    assert undetermined <= 0.2 * qp_steps and formulation >= 0.5 * qp_steps, (
        undetermined,
        formulation,
        qp_steps,
    )


def test_the_warm_start_is_the_last_qp_steps_working_set(step_robots):
    """After a QP step, the next one starts daqp from its multipliers: on the same problem that is one iteration;
    after a closed-form step there is no warm start (it would be stale)."""
    episode = Episode(step_robots["panda"], np.random.default_rng(3), "inertia")
    episode.task.set_target(episode.goal)
    ik = episode.ik(solver="daqp")
    step = ik.step(episode.q0, episode.dt)
    assert step.solver == "daqp" and ik._lam is not None
    H, g, lower, upper = episode.reference_qp(episode.q0)
    n = episode.robot.nv
    cold = daqp.solve(H, g, np.zeros((0, n)), upper, lower, np.zeros(n, dtype=np.intc), primal_tol=1e-12)
    warm = daqp.solve(H, g, np.zeros((0, n)), upper, lower, np.zeros(n, dtype=np.intc), primal_tol=1e-12,
                      dual_start=ik._lam)  # fmt: skip
    assert warm[3]["iterations"] == 1 < cold[3]["iterations"]
    np.testing.assert_array_equal(step.active, ik._lam != 0.0)
    episode.task.set_target(frame_pose(episode.robot, step.q, episode.robot.end_effector))
    free = qr.IK(episode.robot, episode.task, metric=episode.metric, solver="daqp")
    free._lam = ik._lam
    home = interior_configuration(episode.robot, np.random.default_rng(0), margin=0.3)
    episode.task.set_target(frame_pose(episode.robot, home, episode.robot.end_effector))
    assert free.step(home, 0.01).solver == "closed_form" and free._lam is None


def test_a_stale_warm_start_falls_through_to_a_cold_solve(step_robots):
    """Multipliers of the wrong sign on every bound: DAQP cannot leave them all within WARM_ITERATIONS, and the
    solve starts again from scratch, with the same optimum."""
    episode = Episode(step_robots["gepetto_human"], np.random.default_rng(11), "identity")
    episode.task.set_target(episode.goal)
    H, g, lower, upper = episode.reference_qp(episode.q0)
    reference = solve(H, g, lower, upper, "quadprog")
    n = episode.robot.nv
    stale = np.where(reference - lower <= 1e-12, 1.0, -1.0)  # pulling every coordinate off its own side
    A, sense = np.zeros((0, n)), np.zeros(n, dtype=np.intc)
    warm_only = daqp.solve(
        H, g, A, upper, lower, sense, primal_tol=1e-12, dual_start=stale, iter_limit=WARM_ITERATIONS
    )
    assert warm_only[2] == -4  # DAQP's iteration limit: the warm start alone does not settle it
    x, _ = solve_daqp(Objective(H, g), Box(lower, upper), dual_start=stale)
    assert relative(x, reference) <= RTOL
