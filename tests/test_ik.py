"""The step against independent closed forms (DESIGN.md "The step"; paper eqs. 5-7)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla
from conftest import fraction, frame_pose, interior_configuration, rate_for, reference_metric, reference_rows
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import qpreach as qr
from qpreach.exceptions import RobotLoadWarning

ROBOTS = ("panda", "gepetto_human")


#: step length of the closed-form tests (s): velocity bounds far away
DT = 100.0


def reference_step(robot, q, tasks, posture, eps, lam, metric, dt=DT):
    """dq = W⁻¹Jᵀ(JW⁻¹Jᵀ + F)⁻¹e + P_W z with F from the SVD of J L⁻ᵀ (paper eqs. 5-7), for a step of ``dt``."""
    J, e = reference_rows(robot, q, tasks, dt)
    W = reference_metric(robot, q, metric)
    L = np.linalg.cholesky(W)
    Jt = sla.solve_triangular(L, J.T, lower=True).T  # J L⁻ᵀ
    U, s, _ = np.linalg.svd(Jt, full_matrices=False)
    alpha2 = np.where(s < eps, lam**2 * (1 - (s / max(eps, 1e-300)) ** 2), 0.0) if eps > 0 else 0 * s
    F = U @ np.diag(alpha2) @ U.T
    Wi = np.linalg.inv(W)
    G = J @ Wi @ J.T
    z = (
        np.zeros(robot.nv)
        if posture is None
        else fraction(posture.gain, dt) * pin.difference(robot.model, q, posture.q_ref)
    )
    P = np.eye(robot.nv) - Wi @ J.T @ np.linalg.pinv(G) @ J
    return Wi @ J.T @ np.linalg.solve(G + F, e) + P @ z, s, np.sqrt(alpha2), U, J, e


def make_problem(robot, rng, offset=0.003, orientation=0.3):
    """Random interior q and a nearby target (small enough that no bound becomes active)."""
    q = interior_configuration(robot, rng, margin=0.3)
    task = qr.FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=orientation)
    pose = frame_pose(robot, q, robot.end_effector)
    dR = pin.exp3(rng.normal(size=3) * 0.01)
    task.set_target(pin.SE3(dR @ pose.rotation, pose.translation + offset * rng.normal(size=3)))
    return q, task


def nearby(robot: qr.Robot, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A posture reference close to ``q`` (0.2 % of each range), inside the limits."""
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    return np.clip(q + 0.002 * (hi - lo) * rng.normal(size=robot.nq), lo, hi)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("metric", ["inertia", "identity"])
@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    c_p=st.floats(1e-4, 10.0),
    pull=st.floats(0.0, 0.99),
    eps=st.floats(0.05, 3.0),
    lam=st.floats(0.01, 0.5),
)
def test_step_equals_closed_form(robots, name, metric, seed, c_p, pull, eps, lam):
    robot = robots[name]
    rng = np.random.default_rng(seed)
    q, task = make_problem(robot, rng)
    q_ref = nearby(robot, q, rng)
    posture = qr.PostureTask(q_ref, gain=rate_for(pull, DT), cost=c_p)  # `pull` of the posture error per step
    flt = qr.SigmaFilter(threshold=eps, max_damping=lam)
    expected, s, alpha, *_ = reference_step(robot, q, [task], posture, eps, lam, metric)
    W = reference_metric(robot, q, metric)
    # The closed form works on the m×m G and holds 1e-8 at every conditioning met here. A QP backend reaches a
    # relative error ~κ(H)·1e-16 at best (active-set solvers factor H; proxqp stops at residuals 1e-14), with
    # κ(H) ≈ σ_max² / (c_p λ_min(W)) up to 6e10 on gepetto_human with c_p = 1e-4. Measured over 300 draws
    # (README, "The step"): closed form ≤ 2.5e-10; daqp, quadprog ≤ 8e-9; proxqp ≤ 2e-8 for κ < 1e8, 3e-5 at 6e10.
    kappa = s[0] ** 2 / (min(c_p, s[-1] ** 2 + alpha[-1] ** 2) * np.linalg.eigvalsh(W)[0])
    qp_tol = {"closed_form": 1e-8, "proxqp": max(1e-8, 1e-14 * kappa)}
    dt = DT
    # the property holds when no bound is active: check the reference step against the position limits
    # (the light panda fingers, or a light joint of the 36-DOF human, sometimes reach theirs)
    lo, hi = robot.model.lowerPositionLimit - q, robot.model.upperPositionLimit - q
    assume(np.all(lo < expected) and np.all(expected < hi))
    for solver, shortcut in (
        ("daqp", True),
        ("daqp", False),
        ("proxqp", False),
        ("quadprog", False),
    ):
        ik = qr.IK(
            robot,
            [task],
            posture=posture,
            filter=flt,
            metric=metric,
            solver=solver,
            shortcut=shortcut,
        )
        step = ik.step(q, dt)
        assert not step.active.any()
        assert step.solver == ("closed_form" if shortcut else solver)
        assert relative(step.dq, expected) < qp_tol.get(step.solver, max(1e-8, 1e-15 * kappa)), step.solver
        np.testing.assert_allclose(step.sigma, s, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(step.alpha, alpha, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("name", ROBOTS)
def test_zero_threshold_is_weighted_pseudo_inverse(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, task = make_problem(robot, rng)
        posture = qr.PostureTask(nearby(robot, q, rng), gain=rate_for(0.3, DT), cost=0.05)
        J, e = reference_rows(robot, q, [task], DT)
        W = reference_metric(robot, q, "inertia")
        Wi = np.linalg.inv(W)
        pinv_w = Wi @ J.T @ np.linalg.inv(J @ Wi @ J.T)
        z = 0.3 * pin.difference(robot.model, q, posture.q_ref)
        expected = pinv_w @ e + (np.eye(robot.nv) - pinv_w @ J) @ z
        for shortcut in (True, False):
            ik = qr.IK(robot, [task], posture=posture, filter=qr.SigmaFilter(0.0, 0.2), shortcut=shortcut)
            assert relative(ik.step(q, DT).dq, expected) < 1e-8


@pytest.mark.parametrize("name", ROBOTS)
def test_identity_metric_is_minimum_norm(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, task = make_problem(robot, rng)
        J, e = reference_rows(robot, q, [task], DT)
        ik = qr.IK(robot, [task], metric="identity")
        dq = ik.step(q, DT).dq
        assert relative(dq, np.linalg.pinv(J) @ e) < 1e-8
        # minimum norm: orthogonal to the kernel of J
        kernel = sla.null_space(J)
        assert np.abs(kernel.T @ dq).max() < 1e-10 * np.linalg.norm(dq)


def test_stacked_tasks_match_closed_form(robots):
    robot = robots["gepetto_human"]
    rng = np.random.default_rng(3)
    q = interior_configuration(robot, rng, margin=0.3)
    tasks = []
    for frame, costs in (
        ("right_hand", (1.0, 0.2)),
        ("left_hand", (1.0, 0.0)),
        ("middle_head", (0.5, 0.0)),
    ):
        task = qr.FrameTask(frame, position_cost=costs[0], orientation_cost=costs[1])
        pose = frame_pose(robot, q, frame)
        task.set_target(pin.SE3(pose.rotation, pose.translation + 0.003 * rng.normal(size=3)))
        tasks.append(task)
    posture = qr.PostureTask(nearby(robot, q, rng), gain=rate_for(0.2, DT), cost=0.01)
    expected, *_ = reference_step(robot, q, tasks, posture, 0.5, 0.1, "inertia")
    ik = qr.IK(robot, tasks, posture=posture, filter=qr.SigmaFilter(0.5, 0.1))
    assert ik.dim == 3 + 3 + 3 + 3
    step = ik.step(q, DT)
    assert not step.active.any()
    assert relative(step.dq, expected) < 1e-8


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_matches_finite_differences(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(3):
        q, task = make_problem(robot, rng, orientation=1.0)
        J, _ = qr.IK(robot, task).linearize(q)
        fd = np.zeros_like(J)
        for k in range(robot.nv):
            dv = np.zeros(robot.nv)
            dv[k] = h
            plus = frame_pose(robot, pin.integrate(robot.model, q, dv), task.frame)
            minus = frame_pose(robot, pin.integrate(robot.model, q, -dv), task.frame)
            fd[:3, k] = (plus.translation - minus.translation) / (2 * h)
            fd[3:, k] = pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)
        np.testing.assert_allclose(J, fd, atol=1e-7)


def test_filter_damps_each_direction_as_predicted(robots):
    """UR5 wrist centre with the elbow nearly straight: σ_min → 0 (3 joints move that point).

    The filtered step obtains σ²/(σ²+α²) of each uᵢᵀe; the unfiltered one grows like 1/σ_min.
    """
    robot = robots["ur5"]
    eps, lam = 0.1, 0.02
    task = qr.FrameTask("wrist_1_link", position_cost=1.0)
    norms = {"filtered": [], "unfiltered": []}
    for elbow in (1e-1, 1e-2, 1e-3):
        q = robot.configuration({"elbow_joint": elbow, "shoulder_lift_joint": -0.6, "wrist_1_joint": -0.8})
        pose = frame_pose(robot, q, "wrist_1_link")
        rng = np.random.default_rng(0)
        task.set_target(pin.SE3(pose.rotation, pose.translation + 1e-4 * rng.normal(size=3)))
        _, s, alpha, U, J, e = reference_step(robot, q, [task], None, eps, lam, "inertia")
        filtered = qr.IK(robot, task, filter=qr.SigmaFilter(eps, lam)).step(q, DT)
        unfiltered = qr.IK(robot, task).step(q, DT)
        assert not filtered.active.any() and not unfiltered.active.any()
        norms["filtered"].append(np.linalg.norm(filtered.dq))
        norms["unfiltered"].append(np.linalg.norm(unfiltered.dq))
        achieved = U.T @ (J @ filtered.dq)
        np.testing.assert_allclose(achieved, s**2 / (s**2 + alpha**2) * (U.T @ e), atol=1e-12, rtol=1e-8)
        assert s[-1] < eps  # the last direction is damped
    # the unfiltered step grows like 1/σ_min (×10 per decade of elbow angle); the filtered one does not
    assert norms["unfiltered"][2] > 50 * norms["unfiltered"][0]
    assert norms["filtered"][2] < 2 * norms["filtered"][0]
    assert max(norms["filtered"]) < 0.05 * norms["unfiltered"][2]


@pytest.mark.parametrize("name", ROBOTS)
def test_random_steps_respect_position_and_velocity_limits(robots, name):
    """5,000 random steps per robot (10,000 in all): random and unreachable targets, starts near limits."""
    robot = robots[name]
    rng = np.random.default_rng(2024)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    vmax = robot.velocity_limit
    task = qr.FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=0.2)
    ik = qr.IK(robot, task, posture=qr.PostureTask(robot.q_rest), filter=qr.SigmaFilter(0.3, 0.1))
    q = robot.q_rest
    solvers_seen = set()
    for k in range(5000):
        if k % 50 == 0:  # new episode: start within 2 % of a limit on random joints
            q = interior_configuration(robot, rng, margin=0.0)
            near = rng.random(robot.nq) < 0.5
            side = rng.random(robot.nq) < 0.5
            q[near] = np.where(side, lo + 0.02 * rng.random(robot.nq) * (hi - lo), hi - 0.02 * (hi - lo))[
                near
            ]
            reach = rng.choice([2.0, 0.3, 0.005])  # far out of reach, a brisk reach, a small correction
            target = frame_pose(robot, q, robot.end_effector).translation + reach * rng.normal(size=3)
            task.set_target(pin.SE3(pin.exp3(rng.normal(size=3)), target))
        dt = float(rng.uniform(1e-3, 0.05))
        step = ik.step(q, dt)
        solvers_seen.add(step.solver)
        assert np.all(np.abs(step.dq) <= vmax * dt * (1 + 1e-12))
        assert np.all(step.q >= lo - 1e-9) and np.all(step.q <= hi + 1e-9)
        q = step.q
    assert solvers_seen == {"closed_form", ik.solver}, "both the shortcut and the QP must have been exercised"


def test_start_outside_limits_moves_back_at_velocity_limit(robots):
    robot = robots["panda"]
    j = robot.model.idx_qs[robot.model.getJointId("panda_joint4")]
    hi, vmax, dt = robot.model.upperPositionLimit[j], robot.velocity_limit[j], 0.01
    q = robot.q_rest.copy()
    q[j] = hi + 0.2  # 0.2 rad beyond the upper limit
    task = qr.FrameTask(robot.end_effector)
    task.set_target(frame_pose(robot, robot.q_rest, robot.end_effector))
    ik = qr.IK(robot, task, posture=qr.PostureTask(robot.q_rest))
    steps = 0
    while q[j] > hi:
        step = ik.step(q, dt)
        assert step.status == "recovering" and step.outside[j]
        if q[j] - hi > vmax * dt:  # far outside: back at the velocity limit
            assert step.dq[j] == pytest.approx(-vmax * dt, rel=1e-12)
        else:  # close: at least back into the range
            assert -vmax * dt * (1 + 1e-12) <= step.dq[j] <= -(q[j] - hi)
        q, steps = step.q, steps + 1
    assert steps == int(np.ceil(0.2 / (vmax * dt) - 1e-9))
    assert ik.step(q, dt).status != "recovering"


URDF_NO_VELOCITY = """<robot name="two">
  <link name="base"/><link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="0"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/></joint>
  <link name="tip"/><joint name="tipj" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.4 0 0"/></joint>
</robot>"""


def test_missing_velocity_limits_get_the_documented_default(tmp_path):
    """velocity="0" (j1) and a continuous joint with no limit element (j2) both get the default."""
    path = tmp_path / "two.urdf"
    path.write_text(URDF_NO_VELOCITY)
    with pytest.warns(RobotLoadWarning, match="massless links"):  # the links have no inertial element
        robot = qr.load_robot(path)
    np.testing.assert_array_equal(robot.velocity_limit, [qr.robot.DEFAULT_REVOLUTE_VELOCITY] * 2)
    q = np.array([0.3, np.cos(0.5), np.sin(0.5)])  # continuous joint: (cos θ, sin θ)
    task = qr.FrameTask("tip")
    task.set_target(pin.SE3(np.eye(3), frame_pose(robot, q, "tip").translation + np.array([0.0, 0.3, 0.0])))
    step = qr.IK(robot, task, metric="identity").step(q, 0.01)
    assert np.all(np.abs(step.dq) > 0), "no joint may be frozen"
    assert np.all(np.abs(step.dq) <= qr.robot.DEFAULT_REVOLUTE_VELOCITY * 0.01 * (1 + 1e-12))


def test_per_joint_posture_gain_matches_closed_form(robots):
    """A posture gain per joint is the paper's z = K (q_ref ⊖ q) with a diagonal K; still only null space."""
    robot = robots["gepetto_human"]
    rng = np.random.default_rng(21)
    q, task = make_problem(robot, rng)
    gains = rate_for(rng.uniform(0.0, 0.5, robot.nv), DT)
    posture = qr.PostureTask(nearby(robot, q, rng), gain=gains, cost=0.02)
    expected, *_ = reference_step(robot, q, [task], posture, 0.5, 0.2, "inertia")
    step = qr.IK(robot, task, posture=posture, filter=qr.SigmaFilter(0.5, 0.2)).step(q, DT)
    assert not step.active.any()
    assert relative(step.dq, expected) < 1e-8
    with pytest.raises(qr.InvalidParameterError, match="nv=36"):
        qr.IK(robot, task, posture=qr.PostureTask(q, gain=np.full(5, 0.1)))
    with pytest.raises(qr.InvalidParameterError, match="posture gain must be"):
        qr.PostureTask(q, gain=np.array([0.1, -1.5]))


@pytest.mark.parametrize("rate", [50.0, 200.0])
def test_posture_gain_is_a_rate(rate):
    """Joints the task does not move decay toward q_ref as exp(−k t), whatever the control rate.

    human23 with a right-hand task and W = I: the left arm's Jacobian columns are zero, so the W-null-space
    projector is the identity on them and each step moves them by ``(1 − e^{−k dt})(q_ref − q)`` exactly. After
    one second of steps the error left is ``e^{−k}``: with a per-joint gain, each joint at its own rate.
    """
    robot = qr.load_robot("human23")
    left = [robot.model.idx_vs[robot.model.getJointId(n)] for n in robot.joint_names if n.startswith("left_")]
    assert len(left) == 7
    q0 = robot.q_rest.copy()
    q_ref = robot.q_rest.copy()
    q_ref[left] += 0.05  # 3° from rest, inside the ranges: no position bound, and slow: no velocity bound
    gains = np.full(robot.nv, 1.0)
    gains[left] = np.linspace(0.5, 3.0, len(left))
    task = qr.FrameTask("right_hand")
    task.set_target(frame_pose(robot, q0, "right_hand"))
    ik = qr.IK(robot, task, posture=qr.PostureTask(q_ref, gain=gains), metric="identity")
    q = q0
    for _ in range(round(rate)):
        step = ik.step(q, 1.0 / rate)
        assert not step.active.any()
        q = step.q
    np.testing.assert_allclose((q_ref - q)[left] / 0.05, np.exp(-gains[left]), rtol=1e-9)


def test_task_gain_is_a_rate(robots):
    """A task gain k asks for 1 − exp(−k dt) of the error: the step is that fraction of the full-gain step."""
    robot = robots["panda"]
    rng = np.random.default_rng(4)
    q, task = make_problem(robot, rng)
    full = qr.IK(robot, task, metric="identity").step(q, 0.01)
    for k in (0.5, 10.0, 300.0):
        task.gain = k
        step = qr.IK(robot, task, metric="identity").step(q, 0.01)
        assert not step.active.any()
        np.testing.assert_allclose(step.dq, fraction(k, 0.01) * full.dq, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(step.weighted_error, fraction(k, 0.01) * full.weighted_error, rtol=1e-12)
    with pytest.raises(qr.InvalidParameterError, match="task gain must be"):
        task.gain = 0.0
    assert task.gain == 300.0  # a rejected value leaves the gain as it was
