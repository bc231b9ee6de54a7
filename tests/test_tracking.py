"""Tracking geodesic references (DESIGN.md "Reference motions and tracking")."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import frame_pose

import qpreach as qr
from qpreach import metrics
from qpreach.tracking import ReachWarning, reach, track


@pytest.fixture(scope="module")
def human() -> qr.Robot:
    return qr.load_robot("human23")


def hand_ik(robot: qr.Robot, **kwargs) -> qr.IK:
    return qr.IK(robot, qr.FrameTask("right_hand"), posture=qr.PostureTask(robot.q_rest, gain=2.0), **kwargs)


def test_reachable_target_is_tracked_straight(human):
    """No filter, no active bound: the hand follows the straight line and ends on the target."""
    start = frame_pose(human, human.q_rest, "right_hand")
    goal = pin.SE3(start.rotation, start.translation + np.array([0.12, 0.10, 0.04]))
    motion = track(hand_ik(human), human.q_rest, reach("r", goal, 1.0), rate=100.0)
    (movement,) = motion.movements
    path = motion.positions("right_hand")[movement.start : movement.settle + 1]
    assert not motion.active.any()
    assert metrics.linearity_index(path) < 0.5
    assert movement.final_position_error < 1e-4 and movement.reached
    # the recorded targets are the minimum-jerk reference: halfway in time, halfway in space
    mid = movement.start + 50
    expected = start.translation + 0.5 * (goal.translation - start.translation)
    np.testing.assert_allclose(motion.targets["right_hand"][mid][:3, 3], expected, atol=1e-12)


def test_unreachable_goal_is_reported_and_tracking_stops(human):
    start = frame_pose(human, human.q_rest, "right_hand")
    goal = pin.SE3(start.rotation, start.translation + np.array([1.5, 0.0, 0.0]))  # 1.5 m: out of reach
    with pytest.warns(ReachWarning, match="from its goal"):
        motion = track(hand_ik(human), human.q_rest, reach("far", goal, 0.5), rate=50.0, settle=0.5)
    (movement,) = motion.movements
    assert not movement.reached and movement.final_position_error > 0.5
    assert len(motion.t) == 1 + round(0.5 * 50) + round(0.5 * 50)  # T + settle, then it stops
    lo, hi = human.model.lowerPositionLimit, human.model.upperPositionLimit
    assert np.all(motion.q >= lo - 1e-9) and np.all(motion.q <= hi + 1e-9)


def test_feedback_gain_of_one_over_dt_is_the_plain_scheme(human):
    """δX = ΔX_d + K dt e with K = 1/dt is exactly 'aim each step at the reference at t_{k+1}' (for positions):
    the same motion as a loop written here that sets the target to the minimum-jerk reference and steps."""
    start = frame_pose(human, human.q_rest, "right_hand")
    goal = pin.SE3(start.rotation, start.translation + np.array([0.1, -0.1, 0.05]))
    task = qr.FrameTask("right_hand")
    ik = qr.IK(human, task, filter=qr.SigmaFilter(0.45, 2.0))
    rate, duration = 50.0, 0.8
    clik = track(ik, human.q_rest, reach("r", goal, duration), rate=rate, settle=0.0, feedback_gain=rate)
    q, plain = human.q_rest, [human.q_rest]
    for k in range(round(duration * rate)):
        s = qr.metrics.minimum_jerk((k + 1) / rate / duration)
        task.set_target(
            pin.SE3(start.rotation, start.translation + s * (goal.translation - start.translation))
        )
        q = ik.step(q, 1.0 / rate).q
        plain.append(q)
    np.testing.assert_allclose(clik.q, np.array(plain), atol=1e-12)


def test_closed_loop_tracking_does_not_depend_on_the_rate(human):
    """With a feedback gain in 1/s, the filtered path converges as dt → 0 (here: LI within 1 % of each other)."""
    q0 = human.posture("arm_stretched")
    goal = pin.SE3(np.eye(3), np.array([0.40, -0.25, 0.35]))
    values = []
    for rate in (100.0, 200.0):
        task = qr.FrameTask("right_hand")
        ik = qr.IK(
            human,
            task,
            posture=qr.PostureTask(human.q_rest, gain=2.0),
            filter=qr.SigmaFilter(0.4, 16.0),
        )
        motion = track(ik, q0, reach("front", goal, 1.2), rate=rate, settle=1.5, feedback_gain=10.0)
        m = motion.movements[0]
        values.append(metrics.linearity_index(motion.positions("right_hand")[m.start : m.settle + 1]))
    assert values[0] > 10.0  # the filter bends the path...
    assert abs(values[0] - values[1]) < 1.0  # ...by the same amount at both rates


def test_sequence_chains_on_the_actual_pose(human):
    """Each reach's reference starts at the pose the hand actually has, not at the previous goal."""
    start = frame_pose(human, human.q_rest, "right_hand")
    goals = [start.translation + d for d in ([0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0.05])]
    reaches = [reach(f"r{k}", pin.SE3(start.rotation, g), 0.6) for k, g in enumerate(goals)]
    ik = hand_ik(human, filter=qr.SigmaFilter(0.6, 1.0))  # the filter leaves each reach short of its goal
    with pytest.warns(ReachWarning):
        motion = track(ik, human.q_rest, reaches, rate=50.0, settle=0.0, feedback_gain=5.0)
    assert [m.label for m in motion.movements] == ["r0", "r1", "r2"]
    positions = motion.positions("right_hand")
    for k, (before, after) in enumerate(zip(motion.movements, motion.movements[1:], strict=False)):
        assert after.start == before.settle
        actual = positions[after.start]
        assert np.linalg.norm(actual - goals[k]) > 1e-4  # the previous reach did end short
        s1 = qr.metrics.minimum_jerk((1 / 50.0) / 0.6)
        np.testing.assert_allclose(
            motion.targets["right_hand"][after.start + 1][:3, 3],
            actual + s1 * (goals[k + 1] - actual),
            atol=1e-12,
        )


def test_bad_reaches_are_rejected(human):
    ik = hand_ik(human)
    goal = frame_pose(human, human.q_rest, "right_hand")
    with pytest.raises(qr.UnknownNameError, match="right_hand"):
        track(ik, human.q_rest, reach("x", {"left_hand": goal}, 1.0))
    with pytest.raises(qr.InvalidParameterError, match="duration"):
        track(ik, human.q_rest, reach("x", goal, 0.0))
    with pytest.raises(qr.InvalidParameterError, match="rate"):
        track(ik, human.q_rest, reach("x", goal, 1.0), rate=-5.0)
    with pytest.raises(qr.InvalidTargetError):
        track(ik, human.q_rest, reach("x", pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])), 1.0))
    for gain in (0.0, -2.0, np.nan, np.inf, None):
        with pytest.raises(
            qr.InvalidParameterError, match=r"feedback_gain \(1/s\) must be a finite number > 0"
        ):
            track(ik, human.q_rest, reach("x", goal, 1.0), feedback_gain=gain)
    with pytest.raises(qr.InvalidParameterError, match=r"settle \(s\) must be a finite number >= 0"):
        track(ik, human.q_rest, reach("x", goal, 1.0), settle=-0.1)


def test_default_feedback_gain_is_the_tunings():
    from qpreach.experiment import load_tuning
    from qpreach.tracking import DEFAULT_FEEDBACK_GAIN

    assert DEFAULT_FEEDBACK_GAIN == load_tuning().feedback_gain == 10.0


def test_tracking_leaves_the_callers_tasks_as_they_were(human):
    """track drives the targets while it runs, then restores them (also a missing one); IK never writes q_ref."""
    start = frame_pose(human, human.q_rest, "right_hand")
    hand, head = qr.FrameTask("right_hand"), qr.FrameTask("head", position_cost=0.5)
    mine = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.0, 0.01]))
    hand.set_target(mine)
    q_ref = human.q_rest.copy()
    posture = qr.PostureTask(q_ref, gain=2.0)
    ik = qr.IK(human, [hand, head], posture=posture)
    assert posture.q_ref is not q_ref and np.array_equal(posture.q_ref, human.q_rest)
    stored = posture.q_ref
    goal = pin.SE3(start.rotation, start.translation + np.array([0.1, 0.0, 0.0]))
    motion = track(ik, human.q_rest, reach("r", {"right_hand": goal}, 0.5), rate=50.0)
    assert motion.movements[0].reached
    assert hand.target.isApprox(mine, 1e-15) and head.target is None
    assert posture.q_ref is stored and np.array_equal(stored, human.q_rest)
    # the head held the pose it had at q0 while tracking ran
    np.testing.assert_allclose(
        motion.targets["head"][-1], frame_pose(human, human.q_rest, "head").homogeneous
    )
    with pytest.raises(qr.InvalidTargetError):  # a failing track restores them too
        track(ik, human.q_rest, reach("x", pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])), 1.0))
    assert hand.target.isApprox(mine, 1e-15) and head.target is None


def test_step_reports_velocity_and_errors_in_si_units(human):
    """velocity = dq/dt; task_error = [p* − p, log3(R* Rᵀ)] (m, rad) per task; weighted_error = the rows' e."""
    start = frame_pose(human, human.q_rest, "right_hand")
    turn = pin.utils.rotate("z", 0.2)
    target = pin.SE3(turn @ start.rotation, start.translation + np.array([0.02, -0.01, 0.03]))
    hand = qr.FrameTask("right_hand", position_cost=2.0, orientation_cost=0.3, gain=20.0)
    hand.set_target(target)
    dt = 0.01
    step = qr.IK(human, hand).step(human.q_rest, dt)
    np.testing.assert_allclose(step.velocity, step.dq / dt, rtol=1e-15)
    assert step.task_error.shape == (1, 6)
    np.testing.assert_allclose(step.task_error[0, :3], [0.02, -0.01, 0.03], atol=1e-15)
    np.testing.assert_allclose(step.task_error[0, 3:], [0.0, 0.0, 0.2], atol=1e-12)
    share = 1.0 - np.exp(-20.0 * dt)
    np.testing.assert_allclose(
        step.weighted_error,
        share * np.r_[2.0 * step.task_error[0, :3], 0.3 * step.task_error[0, 3:]],
        rtol=1e-12,
    )


def test_moving_posture_reference_starts_at_rest_and_is_restored(human):
    """From `arm_stretched` the wrist and forearm are far from `rest`: a stiff pull toward the fixed reference
    turns them fast in the first step; the reference moving with the reach does not, and is put back."""
    from qpreach.release import Release

    q0 = human.posture("arm_stretched")
    goal = pin.SE3(np.eye(3), np.array([0.40, -0.25, 0.35]))
    gains = np.full(human.nv, 2.0)  # 1/s, the tuning's, and its 40 /s on the forearm
    gains[human.model.idx_vs[human.model.getJointId("right_forearm_pronation")]] = 40.0
    speeds = {}
    for law in ("constant", "moving"):
        posture = qr.PostureTask(human.q_rest, gain=gains)
        ik = qr.IK(human, qr.FrameTask("right_hand"), posture=posture)
        motion = track(ik, q0, reach("front", goal, 1.2), rate=100.0, feedback_gain=10.0, posture_law=law,
                       release=Release("handover"))  # fmt: skip
        speeds[law] = np.abs(np.diff(motion.q[:2], axis=0)).max() * 100.0
        np.testing.assert_array_equal(posture.q_ref, human.q_rest)  # no hidden change
        assert motion.meta["posture_law"] == law and motion.movements[0].reached
    assert speeds["constant"] > 2.0 and speeds["moving"] < 0.05


def test_bad_release_and_posture_law(human):
    from qpreach.exceptions import UnknownNameError
    from qpreach.release import Release

    ik = hand_ik(human)
    goal = frame_pose(human, human.q_rest, "right_hand")
    with pytest.raises(UnknownNameError, match="constant, moving"):
        track(ik, human.q_rest, reach("r", goal, 0.5), posture_law="ramp")
    with pytest.raises(UnknownNameError, match="handover, none"):
        track(ik, human.q_rest, reach("r", goal, 0.5), release=Release("sometimes"))
