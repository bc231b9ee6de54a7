"""The structured fast path of the step's box QP (qpreach.active_set; DESIGN.md "The QP path").

The fast path's answer must be the QP's optimum: it is checked against daqp and quadprog (through qpsolvers, on a
reference QP built here), to 1e-8 relative, on thousands of random bounded problems: dense random QPs, and IK steps
on three robots (the panda with its mimic finger, ur5, the 36-DOF human) with bounds active, joints resting on a
limit (the box touching zero), many bounds active at once and an ill-conditioned Hessian (c_p = 1e-4). A problem
the fast path cannot settle goes to the backend and gets the backend's answer.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
from conftest import fraction, frame_pose, interior_configuration, rate_for, reference_metric, reference_rows

import qpreach as qr
from qpreach.active_set import settle
from qpreach.solvers import OPTIONS

#: relative agreement with the backends (‖dq − dq_backend‖∞ / ‖dq_backend‖∞)
RTOL = 1e-8
REFERENCES = ("daqp", "quadprog")


def solve(H: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, solver: str) -> np.ndarray:
    """The backend's solution through qpsolvers, with qpreach's options (daqp's primal tolerance 1e-12)."""
    x = qpsolvers.solve_qp(H, g, lb=lower, ub=upper, solver=solver, **OPTIONS.get(solver, {}))
    assert x is not None, solver
    return np.clip(x, lower, upper)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def random_box_qp(rng: np.random.Generator, n: int, fixed: float = 0.0) -> tuple[np.ndarray, ...]:
    """An SPD H (condition up to 1e6), x₀ and a box that cuts x₀ on several coordinates; some boxes degenerate:
    touching zero, a bound at a value of x₀, and with ``fixed`` that share of coordinates fixed (lower = upper)."""
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    H = Q @ np.diag(np.logspace(0, -rng.uniform(0, 6), n)) @ Q.T
    H = 0.5 * (H + H.T)
    x0 = rng.normal(size=n)
    center = x0 + rng.normal(size=n) * rng.uniform(0.2, 2.0)
    half = rng.uniform(0.0, 1.5, n)
    lower, upper = center - half, center + half
    lower[rng.random(n) < 0.1] = x0[0]  # bounds exactly at x0's value somewhere
    touching = rng.random(n) < 0.15
    lower[touching], upper[touching] = 0.0, np.abs(upper[touching]) + 0.1  # boxes touching zero
    pinned = rng.random(n) < fixed
    upper[pinned] = lower[pinned]  # both bounds equal: the coordinate is fixed
    return H, x0, np.minimum(lower, upper), np.maximum(lower, upper)


@pytest.mark.parametrize(("fixed", "references"), [(0.0, REFERENCES), (0.1, ("daqp",))])
def test_settle_is_the_box_qp_optimum_on_random_dense_problems(fixed, references):
    """2,000 random QPs (n = 2 … 40): when settle accepts, its answer is daqp's and quadprog's. With fixed
    coordinates (zero-width boxes, which quadprog reads as inconsistent constraints), daqp's."""
    rng = np.random.default_rng(15)
    settled = 0
    for _ in range(2000):
        n = int(rng.integers(2, 41))
        H, x0, lower, upper = random_box_qp(rng, n, fixed)
        Hinv = np.linalg.inv(H)
        refine = (lambda v, H=H: H @ v, lambda v, Hinv=Hinv: Hinv @ v)
        result = settle(x0, lower, upper, lambda index, Hinv=Hinv: Hinv[:, index], {}, refine=refine)
        if result is None:
            continue
        settled += 1
        x = result.x
        for solver in references:
            assert relative(x, solve(H, -H @ x0, lower, upper, solver)) <= RTOL, solver
        assert np.all(lower <= x) and np.all(x <= upper)
        assert np.all(x[result.lower] == lower[result.lower]) and np.all(
            x[result.upper] == upper[result.upper]
        )
    assert settled >= 1500, (
        f"only {settled} of 2000 settled"
    )  # from an empty guess, often most coordinates held


def test_settle_starts_from_the_guess():
    """Where the coordinates x₀ puts outside the box are not the whole active set, the empty guess needs rounds of
    correction and the right guess settles in one, on the same answer."""
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(200):
        H, x0, lower, upper = random_box_qp(rng, 12)
        Hinv = np.linalg.inv(H)
        refine = (lambda v, H=H: H @ v, lambda v, Hinv=Hinv: Hinv @ v)
        first = settle(x0, lower, upper, lambda index, Hinv=Hinv: Hinv[:, index], {}, refine=refine)
        outside = set(np.flatnonzero((x0 < lower) | (x0 > upper)).tolist())
        if first is None or first.iterations == 1 or not outside <= {*first.lower, *first.upper}:
            continue
        guess = dict.fromkeys(first.lower, False) | dict.fromkeys(first.upper, True)
        again = settle(x0, lower, upper, lambda index, Hinv=Hinv: Hinv[:, index], guess, refine=refine)
        assert again is not None and again.iterations == 1
        assert relative(again.x, first.x) <= 1e-10  # the same active set, solved once more
        checked += 1
    assert checked >= 20


class StepProblem:
    """An IK step with bounds active, and its reference QP built here from DESIGN.md's formulas."""

    def __init__(self, robot: qr.Robot, rng: np.random.Generator, metric: str) -> None:
        lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        q = interior_configuration(robot, rng, margin=0.02)
        resting = rng.random(robot.nq) < 0.25  # joints exactly on a limit: a box side at zero
        q[resting] = np.where(rng.random(robot.nq) < 0.5, lo, hi)[resting]
        self.robot, self.q, self.metric = robot, q, metric
        self.dt = float(rng.choice([0.002, 0.01, 0.05]))  # short steps: velocity bounds bind too
        pose = frame_pose(robot, q, robot.end_effector)
        reach = float(rng.choice([0.005, 0.05, 0.3]))
        self.task = qr.FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=0.15)
        self.task.set_target(
            pin.SE3(
                pin.exp3(0.5 * reach * rng.normal(size=3)) @ pose.rotation,
                pose.translation + reach * rng.normal(size=3),
            )
        )
        c_p = float(rng.choice([1e-4, 1e-2, 1.0]))
        q_ref = np.clip(q + 0.5 * rng.normal(size=robot.nq), lo, hi)
        self.posture = qr.PostureTask(q_ref, gain=rate_for(float(rng.uniform(0.1, 0.9)), self.dt), cost=c_p)
        self.filter = qr.SigmaFilter(float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.05, 1.0)))

    def ik(self, **kwargs: object) -> qr.IK:
        return qr.IK(
            self.robot, self.task, posture=self.posture, filter=self.filter, metric=self.metric, **kwargs
        )

    def reference_qp(self) -> tuple[np.ndarray, ...]:
        """H, g and the box (DESIGN.md), from Pinocchio and a full SVD of J L⁻ᵀ: independent of qpreach.ik."""
        robot, q, dt = self.robot, self.q, self.dt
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
        alpha2 = self.filter.alpha_squared(sigma[:rank])
        H = J.T @ J + L @ Vm @ np.diag(alpha2) @ Vm.T @ L.T + c_p * N
        g = -J.T @ e - c_p * N @ z
        vdt = robot.velocity_limit * dt
        lower = np.maximum(robot.model.lowerPositionLimit - q, -vdt)
        upper = np.minimum(robot.model.upperPositionLimit - q, vdt)
        return 0.5 * (H + H.T), g, lower, upper


@pytest.fixture(scope="module")
def step_robots() -> dict[str, qr.Robot]:
    return {name: qr.load_robot(name) for name in ("panda", "ur5", "gepetto_human")}


@pytest.mark.parametrize("name", ["panda", "ur5", "gepetto_human"])
def test_fast_path_equals_daqp_and_quadprog_on_bounded_steps(step_robots, name):
    """1,000 random bounded steps per robot (3,000 in all), both metrics, the first step of an IK (no warm start):
    whatever path a step takes, it is daqp's and quadprog's solution of the reference QP to 1e-8, wherever the
    two agree with each other to 1e-10. They do not on a few problems whose H is singular to working precision
    (κ(H) ≥ 1e12: the human's three-revolute shoulders and hips in gimbal lock, where the normalised mass matrix
    loses rank; 217 of the 3,000 when measured): there the answer is not determined to 1e-8 by any backend
    (daqp and quadprog differ by up to 99 %), and a fast-path step must be at least as good as the better of them
    (its objective within 1e-12 relative)."""
    robot = step_robots[name]
    rng = np.random.default_rng(len(name))
    paths: dict[str, int] = {}
    several_active = touching = ill = undetermined = 0
    for k in range(1000):
        problem = StepProblem(robot, rng, "inertia" if k % 2 else "identity")
        step = problem.ik(solver="daqp").step(problem.q, problem.dt)
        paths[step.solver] = paths.get(step.solver, 0) + 1
        if step.solver == "closed_form":
            continue
        H, g, lower, upper = problem.reference_qp()
        answers = {solver: solve(H, g, lower, upper, solver) for solver in REFERENCES}
        assert np.all(lower <= step.dq) and np.all(step.dq <= upper)
        if relative(answers["daqp"], answers["quadprog"]) <= 1e-10:
            for solver, x in answers.items():
                assert relative(step.dq, x) <= RTOL, (k, step.solver, solver)
        else:
            undetermined += 1
            if step.solver == "active_set":  # (a step the backend solved is the backend's business here)
                f = 0.5 * step.dq @ H @ step.dq + g @ step.dq
                best = min(0.5 * x @ H @ x + g @ x for x in answers.values())
                assert f <= best + 1e-12 * abs(best), (k, f, best)
        several_active += step.active.sum() >= 3
        touching += bool(np.any((lower == 0.0) | (upper == 0.0)))
        ill += problem.posture.cost == 1e-4
    assert paths.get("active_set", 0) >= 700, paths
    assert several_active >= 100 and touching >= 100 and ill >= 100, (several_active, touching, ill)
    assert undetermined <= 250, undetermined


def test_a_problem_the_fast_path_cannot_settle_goes_to_the_backend(step_robots):
    """With no round of correction allowed, a step whose closed form leaves the box is the backend's; with them it
    is the fast path's, and both are the same optimum (a well-posed problem: daqp and quadprog agree)."""
    robot = step_robots["gepetto_human"]
    rng = np.random.default_rng(7)
    for _ in range(50):
        problem = StepProblem(robot, rng, "inertia")
        fast = problem.ik(solver="daqp").step(problem.q, problem.dt)
        H, g, lower, upper = problem.reference_qp()
        reference = solve(H, g, lower, upper, "quadprog")
        if fast.solver == "active_set" and relative(solve(H, g, lower, upper, "daqp"), reference) <= 1e-10:
            break
    assert fast.solver == "active_set"
    blocked = problem.ik(solver="daqp")
    blocked.active_set_iterations = 0
    slow = blocked.step(problem.q, problem.dt)
    assert slow.solver == "daqp"
    assert relative(fast.dq, reference) <= RTOL and relative(slow.dq, reference) <= RTOL
