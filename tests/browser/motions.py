"""Demo motions of the built-in human for the viewer tests and the screenshot (computed, not stored)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import qpreach as qr
from qpreach.tracking import reach, track


def hand_reaches(threshold: float = 0.3, duration: float = 0.6, orientation: bool = True) -> qr.motion.Motion:
    """human23, right hand: from the arm stretched down to a pose in front, then up and to the left.

    Position and orientation tasks (position only if not ``orientation``), inertia metric, σ filter
    ``(threshold, 0.3)`` (``threshold = 0``: none).
    """
    robot = qr.load_robot("human23")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_rest)
    rest = data.oMf[robot.frame_id("right_hand")]
    first = pin.SE3(
        pin.utils.rotate("x", -0.6) @ rest.rotation, rest.translation + np.array([0.12, 0.05, 0.15])
    )
    second = pin.SE3(
        pin.utils.rotate("z", 0.7) @ first.rotation, first.translation + np.array([0.0, 0.15, 0.1])
    )
    task = qr.FrameTask("right_hand", position_cost=1.0, orientation_cost=0.3 if orientation else 0.0)
    ik = qr.IK(
        robot,
        [task],
        posture=qr.PostureTask(robot.q_rest, gain=10.0, cost=1e-2),  # 1/s
        filter=qr.SigmaFilter(threshold, 0.3),
        metric="inertia",
        solver="daqp",
    )
    q0 = robot.posture("arm_stretched")
    return track(ik, q0, [reach("front", first, duration), reach("up-left", second, duration)], settle=0.2)


def many_reaches(count: int = 200, duration: float = 1.1, seed: int = 0) -> qr.motion.Motion:
    """human23's right hand through ``count`` reaches between random targets on the table of test 1.

    Position task, the shipped tuning (filter, posture pull, feedback gain), 100 Hz: a long motion, 22,001
    samples with the defaults, for the viewer's scrubbing benchmark (``tests/browser/bench_scrub.py``).
    """
    from qpreach.experiment import load_tuning

    robot = qr.load_robot("human23")
    tuning = load_tuning()
    rng = np.random.default_rng(seed)
    centre = np.array([0.38, -0.25, 0.28])
    goals = centre + rng.uniform([-0.1, -0.15, -0.05], [0.1, 0.15, 0.1], size=(count, 3))
    ik = qr.IK(
        robot,
        [qr.FrameTask("right_hand", position_cost=1.0)],
        posture=qr.PostureTask(robot.q_rest, gain=tuning.posture_gains(robot), cost=tuning.posture_cost),
        filter=tuning.filter,
        metric=tuning.metric,
        solver=tuning.solver,
    )
    reaches = [reach(f"R{k + 1}", pin.SE3(np.eye(3), goal), duration) for k, goal in enumerate(goals)]
    return track(ik, robot.q_rest, reaches, rate=100.0, settle=0.3, feedback_gain=tuning.feedback_gain)
