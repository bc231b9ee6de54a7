"""Bad input gets a QPReachError subclass whose message names the problem and the valid choices."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
from conftest import frame_pose

import qpreach as qr


@pytest.fixture(scope="module")
def panda() -> qr.Robot:
    return qr.load_robot("panda")


def ik_for(robot: qr.Robot, **kwargs) -> qr.IK:
    task = qr.FrameTask(robot.end_effector)
    task.set_target(frame_pose(robot, robot.q_rest, robot.end_effector))
    return qr.IK(robot, task, **kwargs)


def test_unknown_frame_lists_the_frames(panda):
    with pytest.raises(qr.UnknownFrameError, match=r"unknown frame 'hand'.*panda_hand_tcp") as info:
        qr.IK(panda, qr.FrameTask("hand"))
    assert isinstance(info.value, qr.QPReachError) and "panda_link7" in info.value.choices


def test_unknown_robot_lists_the_robots():
    with pytest.raises(qr.UnknownRobotError, match="gepetto_human, go2, human23, panda"):
        qr.load_robot("pandaa")


def test_unreadable_urdf(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(qr.RobotLoadError, match="cannot parse URDF"):
        qr.load_robot(path)
    with pytest.raises(qr.RobotLoadError, match="does not exist"):
        qr.load_robot(tmp_path / "missing.urdf")
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(qr.RobotLoadError):
        qr.load_robot(path)


def test_parameters_only_for_the_human(panda):
    with pytest.raises(qr.InvalidParameterError, match="takes no parameters"):
        qr.load_robot("panda", stature=1.8)


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.full(8, np.nan), "non-finite entries at panda_joint1"),  # 8: finger_joint2 mimics finger_joint1
        (np.zeros(7), r"shape \(7,\).*expects \(8,\)"),
    ],
)
def test_bad_configuration(panda, q, message):
    with pytest.raises(qr.InvalidConfigurationError, match=message):
        ik_for(panda).step(q, 0.01)


def test_inf_in_one_joint_is_named(panda):
    q = panda.q_rest.copy()
    q[3] = np.inf
    with pytest.raises(qr.InvalidConfigurationError, match="panda_joint4"):
        ik_for(panda).step(q, 0.01)


@pytest.mark.parametrize(
    "dt", [0.0, -0.01, np.nan, np.inf, 5e-324, 1e-10, 1e4]
)  # 5e-324: dq / dt was inf (long fuzz run)
def test_bad_dt(panda, dt):
    with pytest.raises(qr.InvalidParameterError, match="dt must be"):
        ik_for(panda).step(panda.q_rest, dt)


def test_bad_target(panda):
    task = qr.FrameTask(panda.end_effector)
    with pytest.raises(qr.InvalidTargetError, match="non-finite"):
        task.set_target(pin.SE3(np.eye(3), np.array([0.0, np.nan, 0.0])))
    with pytest.raises(qr.InvalidTargetError, match="proper rotation"):
        task.set_target(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(qr.InvalidTargetError, match="has no target"):
        qr.IK(panda, qr.FrameTask(panda.end_effector)).step(panda.q_rest, 0.01)


@pytest.mark.parametrize(("threshold", "damping"), [(-0.1, 0.1), (0.1, -1.0), (np.nan, 0.1)])
def test_bad_filter(threshold, damping):
    with pytest.raises(qr.InvalidParameterError, match="must be finite and >= 0"):
        qr.SigmaFilter(threshold, damping)
    with pytest.raises(qr.UnknownNameError, match="linear, quadratic, quartic, smooth"):
        qr.SigmaFilter(0.1, 0.1, profile="cubic")


def test_unknown_solver_lists_installed_ones(panda):
    with pytest.raises(qr.UnknownSolverError, match="unknown solver 'gurobi2'") as info:
        ik_for(panda, solver="gurobi2")
    assert info.value.choices == sorted(qpsolvers.available_solvers)


def test_solver_failure_names_the_solver_and_its_status(panda):
    robot = panda
    task = qr.FrameTask(robot.end_effector)
    pose = frame_pose(robot, robot.q_rest, robot.end_effector)
    task.set_target(pin.SE3(pose.rotation, pose.translation + np.array([0.3, 0.0, 0.0])))
    ik = qr.IK(robot, task, solver="osqp", shortcut=False, solver_options={"max_iter": 1}, fallback=None)
    with pytest.raises(qr.SolverFailure, match="'osqp' failed: status maximum iterations reached") as info:
        ik.step(robot.q_rest, 0.01)
    assert info.value.solver == "osqp"
    assert "limits: max_iter 1, time_limit 1 s" in str(info.value)  # the limit it ran out of is named
    if "ecos" in qpsolvers.available_solvers:  # ECOS reports its exit flag and what it means
        ik = qr.IK(robot, task, solver="ecos", shortcut=False, solver_options={"max_iters": 1}, fallback=None)
        with pytest.raises(
            qr.SolverFailure, match=r"'ecos' failed: status -1 \(Maximum number of iterations"
        ):
            ik.step(robot.q_rest, 0.01)


def test_bad_costs_and_gains():
    with pytest.raises(qr.InvalidParameterError, match="no rows"):
        qr.FrameTask("x", position_cost=0.0)
    for gain in (0.0, -1.0, np.nan, "fast", [1.0, 2.0]):
        with pytest.raises(qr.InvalidParameterError, match="task gain must be"):
            qr.FrameTask("x", gain=gain)
    for gain in (-0.1, np.nan, [0.5, np.nan]):
        with pytest.raises(qr.InvalidParameterError, match="posture gain must be"):
            qr.PostureTask(np.zeros(3), gain=gain)
    with pytest.raises(qr.InvalidParameterError, match="posture cost"):
        qr.PostureTask(np.zeros(3), cost=0.0)
    with pytest.raises(qr.InvalidParameterError, match="position_cost must be finite"):
        qr.FrameTask("x", position_cost=[1.0, 2.0])  # neither one value nor three


def test_length_scale_and_orientation_cost_are_not_both_given():
    with pytest.raises(qr.InvalidParameterError, match=r"length_scale .* or orientation_cost, not both"):
        qr.FrameTask("x", orientation_cost=0.5, length_scale=0.15)
    task = qr.FrameTask("x", position_cost=2.0, length_scale=0.15)  # δ = ℓ β
    np.testing.assert_allclose(task.orientation_cost, 0.3)
    assert qr.FrameTask("x", orientation_cost=0.5).orientation_cost.tolist() == [0.5] * 3


def test_bad_metric_and_posture_shape(panda):
    with pytest.raises(qr.UnknownNameError, match="identity, inertia"):
        ik_for(panda, metric="kinetic")
    with pytest.raises(qr.InvalidConfigurationError, match="posture q_ref"):
        ik_for(panda, posture=qr.PostureTask(np.zeros(3)))
