"""The paper's filter on robot arms (issue 10, item 8): a robot-independent ε and λ_max.

Protocol (the README's): static targets = the end-effector pose at random configurations inside the limits; plain
IK (pose task, position cost 1, orientation cost 0.15, no posture, inertia metric) from the rest posture, 300 steps
at 100 Hz; a target is reached when the position error is below 1 mm and the orientation error below 0.01 rad.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import frame_pose

import qpreach as qr
from qpreach.calibration import (
    ROBOT_MAX_DAMPING,
    ROBOT_THRESHOLD,
    robot_filter,
    sample_configurations,
    typical_sigma,
)
from qpreach.tracking import reach, track

ARMS = ("panda", "ur5", "xarm7")
TARGETS = 40
STEPS = 300
DT = 0.01


def pose_task(robot: qr.Robot, scale: float = 1.0) -> qr.FrameTask:
    return qr.FrameTask(robot.end_effector, position_cost=scale, orientation_cost=0.15 * scale)


def reached(robot: qr.Robot, flt: qr.SigmaFilter | None, targets: list[pin.SE3]) -> int:
    task = pose_task(robot)
    ik = qr.IK(robot, task, filter=flt)
    count = 0
    for target in targets:
        task.set_target(target)
        q = robot.q_rest
        for _ in range(STEPS):
            q = ik.step(q, DT).q
            pose = frame_pose(robot, q, robot.end_effector)
            if (
                np.linalg.norm(pose.translation - target.translation) < 1e-3
                and np.linalg.norm(pin.log3(target.rotation @ pose.rotation.T)) < 1e-2
            ):
                count += 1
                break
    return count


@pytest.mark.slow
@pytest.mark.parametrize("name", ARMS)
def test_robot_tuning_keeps_nine_tenths_of_the_unfiltered_success(name):
    robot = qr.load_robot(name)
    targets = [
        frame_pose(robot, q, robot.end_effector) for q in sample_configurations(robot, TARGETS, seed=1)
    ]
    plain = reached(robot, None, targets)
    tuned = reached(robot, robot_filter(robot, pose_task(robot)), targets)
    human = reached(robot, qr.SigmaFilter(0.4, 16.0), targets[:8])
    assert plain >= 0.75 * TARGETS  # the protocol's targets are mostly reachable by plain IK
    assert tuned >= 0.9 * plain
    assert human <= 1, "the human tuning stalls plain IK on an arm (the reason for a relative setting)"


@pytest.mark.parametrize(
    ("name", "elbow", "straight"), [("ur5", ("elbow_joint", 0.02), 0.5), ("xarm7", ("joint4", 0.02), 0.5)]
)
def test_robot_tuning_still_bends_a_reach_from_the_workspace_boundary(name, elbow, straight):
    """From the stretched arm (σ_min small) back to rest: straight without the filter, curved with it."""
    robot = qr.load_robot(name)
    start = robot.configuration({elbow[0]: elbow[1]})
    target = frame_pose(robot, robot.q_rest, robot.end_effector)
    li = {}
    for label, flt in (("none", None), ("robot", robot_filter(robot, pose_task(robot)))):
        task = pose_task(robot)
        ik = qr.IK(robot, task, filter=flt, posture=qr.PostureTask(robot.q_rest, gain=2.0))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qr.ReachWarning)
            motion = track(ik, start, [reach("A", target, duration=1.0)], rate=100.0, feedback_gain=10.0)
        li[label] = qr.metrics.linearity_index(motion.positions(robot.end_effector))
    assert li["none"] < straight
    assert li["robot"] > 2.0 and li["robot"] > 4 * li["none"]


def test_typical_sigma_scales_with_the_task_costs():
    """σ of (cJ) L⁻ᵀ is c σ of J L⁻ᵀ: the scale follows the costs, so relative settings do not depend on them."""
    robot = qr.load_robot("ur5")
    base = typical_sigma(robot, pose_task(robot), samples=20)
    assert typical_sigma(robot, pose_task(robot, 3.0), samples=20) == pytest.approx(3.0 * base, rel=1e-9)
    flt = robot_filter(robot, pose_task(robot), samples=20)
    assert (flt.threshold, flt.max_damping) == pytest.approx(
        (ROBOT_THRESHOLD * base, ROBOT_MAX_DAMPING * base)
    )


def test_relative_filter_input():
    assert qr.SigmaFilter.relative(0.2, 1.5, 3.0).threshold == pytest.approx(0.3)
    assert qr.SigmaFilter.relative(0.2, 1.5, 3.0).max_damping == pytest.approx(0.6)
    with pytest.raises(qr.InvalidParameterError, match="sigma_scale must be finite and > 0"):
        qr.SigmaFilter.relative(0.0, 1.0, 1.0)
    with pytest.raises(qr.InvalidParameterError, match="threshold must be a finite fraction"):
        qr.SigmaFilter.relative(0.1, -1.0, 1.0)
    with pytest.raises(qr.InvalidParameterError, match="count must be"):
        sample_configurations(qr.load_robot("ur5"), 0)
