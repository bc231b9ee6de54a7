"""qpreach's step equals pink's and mink's on the same problem: the three solve the same QP family.

The problems are set up by ``qpreach.peers`` (the benchmark's own set-ups), on the same URDF; mink
runs on the MuJoCo model compiled from it. With the filter off (``SigmaFilter(0, 0)``) and ``metric="identity"``:

- qpreach minimises ``½‖J dq − e‖² + ½ c_p ‖dq − z‖²_N`` over the box
  ``B = [max(q_min − q, −v dt), min(q_max − q, v dt)]``, with rows ``β J_p``, ``δ J_r`` (``LOCAL_WORLD_ALIGNED``),
  ``e = (β (p* − p), δ log3(R* Rᵀ))``, ``z = f (q_ref ⊖ q)`` and N the projector on the null space of J;
- pink and mink minimise ``½‖C (Jlog6(T_tb) J_b dq − log6(T_bt))‖² + ½ w² ‖dq − f (q_ref ⊖ q)‖² + ½ μ ‖dq‖²``
  over B (``J_b`` the body-frame Jacobian, ``T_tb`` the frame in the target's frame, ``C = diag(β I₃, δ I₃)``);
  their ConfigurationLimit (gain 1, not the defaults 0.5 and 0.95) and VelocityLimit (the robot's limits) make
  the same box.

Matched: costs β, δ; the whole task error asked in one step (qpreach's gain ∞, pink's and mink's gain 1) and
LM damping 0 everywhere; Tikhonov damping μ = 0; ``w² = c_p``; the same ``q_ref`` and posture fraction
``f = 1 − exp(−k_p dt)`` (qpreach's gain k_p in 1/s, pink's and mink's gain f). Three differences remain; the cases are those where they vanish or are bounded:

1. *Task error.* pink and mink take the Newton step of the SE(3) logarithm, ``J_b dq = log6(T_bt)``; qpreach
   ``J_b dq = (R_bᵀ(p* − p), log3(R_bᵀ R*))``. They coincide when the target differs from the frame by a pure
   translation (``log6 = (V(θ)⁻¹ρ, θ)``, ``V = I`` at θ = 0) or a pure rotation about the frame origin (ρ = 0):
   the targets here are one or the other.
2. *Residual weighting.* Where the task can be met within the box, the residual is zero and its weighting is
   irrelevant. Where it cannot, pink weights it by ``C Jlog6(T_tb)``, which for a translation ρ still couples
   the rows by ``½[ρ]×``; mink's ``jlog`` is the identity at θ = 0 (``mink/lie/se3.py``, ``ljacinv``), and with
   isotropic costs per block the body-to-world rotation drops out of the norm: mink then solves *qpreach's* QP.
   That case is checked against mink alone.
3. *Posture.* qpreach's posture acts in the null space of J, pink's and mink's on all of dq. As c_p → 0 both
   tend to the same lexicographic optimum: the task's optimum over B, then the posture's among those (the
   optimal J dq is unique there, so ``(I − N) dq`` is fixed and ``‖dq − z‖²`` and ``‖dq − z‖²_N`` differ by a
   constant). The gap is O(c_p |z| / σ²) with σ the smallest singular value of the joints left free; with
   ``c_p = 1e-10`` and H's condition number ~1/c_p costing daqp ~1e-8, the tolerance is 1e-6 rad on steps of
   1e-3 – 1e-1 rad. Measured over 30 seeds: free steps ≤ 1.1e-7, bounded steps with the task met ≤ 1.5e-7, mink on
   the unmet task ≤ 9e-11 (the same QP); pink on the unmet task differs by up to 3e-3 rad (its SE(3) weighting).

Outside these cases the libraries differ, by amounts that can be predicted: with a target both turned and moved
(difference 1) on the 6-DOF ur5, J is square and every step is the solution of its own linear system, so
``dq_qpreach − dq_peer`` is the difference between the solution of qpreach's rows and the (posture-regularised)
solution of the log6 rows, both computed here with numpy (:func:`test_combined_target_gap_is_the_log6_error_and_the_posture_bias`).
With 1 cm and 0.05 rad the gap is 3e-4 – 1.3e-3 rad (the log6 coupling of rotation and translation,
``½ θ × ρ``, at c_p = 1e-10), and the posture's bias ``O(c_p / σ_min²)`` changes it at c_p = 1e-4.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import frame_pose, interior_configuration

import qpreach as qr
from qpreach import peers

ROBOTS = ("panda", "gepetto_human")
SEEDS = (0, 1, 2)
SOLVER = "daqp"
POSTURE_COST = 1e-10  # c_p of qpreach; pink and mink get w = √c_p
TOL = 1e-6  # rad


@pytest.fixture(scope="module")
def robots() -> dict[str, qr.Robot]:
    """The peers move mimic joints independently (MuJoCo's mimic equality is no mink task): so does qpreach here."""
    return {name: qr.load_robot(name, mimic=False) for name in (*ROBOTS, "ur5")}


def spec(robot: qr.Robot, q_ref: np.ndarray, posture_gain: float) -> peers.StepSpec:
    return peers.StepSpec(
        frame=robot.end_effector,
        position_cost=1.0,
        orientation_cost=0.5,
        gain=math.inf,  # the whole error every step (gain 1 in pink and mink)
        q_ref=q_ref,
        posture_gain=posture_gain,
        posture_cost=POSTURE_COST,
        threshold=0.0,
        max_damping=0.0,
        metric="identity",
        damping=0.0,
    )


def steps(
    robot: qr.Robot, problem: peers.StepSpec, q: np.ndarray, target: pin.SE3, dt: float
) -> tuple[qr.Step, dict[str, np.ndarray]]:
    """qpreach's Step and every library's dq for one step from ``q`` toward ``target``."""
    dq = {}
    for library in ("qpreach", "pink", "mink"):
        stepper = peers.make_stepper(library, robot, problem, SOLVER, q)
        stepper.set_target(target)
        dq[library] = stepper.step(dt)
        if library == "qpreach":
            step = stepper.last
    return step, dq


def moved(pose: pin.SE3, motion: str, size: float, rng: np.random.Generator) -> pin.SE3:
    """``pose`` moved by a pure translation (``size`` m) or a pure rotation about its origin (``size`` rad)."""
    direction = rng.normal(size=3)
    direction *= size / np.linalg.norm(direction)
    if motion == "translation":
        return pin.SE3(pose.rotation, pose.translation + direction)
    return pin.SE3(pin.exp3(direction) @ pose.rotation, pose.translation)


def hand_jacobian(robot: qr.Robot, q: np.ndarray) -> np.ndarray:
    return pin.computeFrameJacobian(
        robot.model, robot.model.createData(), q, robot.frame_id(robot.end_effector)
    )


def relevant_joints(robot: qr.Robot, q: np.ndarray) -> np.ndarray:
    """Joints that move the task frame (non-zero Jacobian column)."""
    return np.linalg.norm(hand_jacobian(robot, q), axis=0) > 1e-9


def task_residual(
    robot: qr.Robot, problem: peers.StepSpec, q: np.ndarray, target: pin.SE3, dq: np.ndarray
) -> float:
    """``max |J dq − e|`` of qpreach's linearised task at ``q`` (zero: the step meets the task)."""
    ik = peers.QPReachStepper(robot, problem, SOLVER, q).ik
    ik.tasks[0].set_target(target)
    J, e = ik.linearize(q)
    return float(np.abs(J @ dq - e).max())


@pytest.mark.parametrize("name", ROBOTS)
def test_mujoco_model_is_the_pinocchio_model(robots, name: str) -> None:
    """mink's MuJoCo model, compiled from the same URDF: same joints, limits, hand pose and Jacobian."""
    robot = robots[name]
    model = peers.mujoco_model(robot)
    perm = peers.joint_permutation(robot, model)
    names = [model.joint(k).name for k in range(model.njnt)]
    assert [robot.joint_names[i] for i in perm] == names
    assert np.allclose(model.jnt_range[:, 0], robot.model.lowerPositionLimit[perm], atol=1e-12)
    assert np.allclose(model.jnt_range[:, 1], robot.model.upperPositionLimit[perm], atol=1e-12)
    stepper = peers.MinkStepper(robot, spec(robot, robot.q_rest, 0.0), SOLVER, robot.q_rest)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = interior_configuration(robot, rng)
        stepper.configuration.update(q[perm])
        frame = stepper.configuration.get_transform_frame_to_world(robot.end_effector, "body")
        pose_mj = stepper.world.inverse() * pin.SE3(frame.as_matrix())
        assert (
            np.abs(pin.log6(pose_mj.inverse() * frame_pose(robot, q, robot.end_effector)).vector).max()
            < 1e-12
        )
        J_mj = stepper.configuration.get_frame_jacobian(robot.end_effector, "body")[:, stepper.inverse]
        J_pin = pin.computeFrameJacobian(
            robot.model, robot.model.createData(), q, robot.frame_id(robot.end_effector)
        )
        assert np.abs(J_mj - J_pin).max() < 1e-12


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("posture", ["regulariser", "pull"])
@pytest.mark.parametrize("motion", ["translation", "rotation"])
@pytest.mark.parametrize("name", ROBOTS)
def test_free_step_equals_pink_and_mink(robots, name: str, motion: str, posture: str, seed: int) -> None:
    """No bound active: minimum-norm step (``z = 0``) or with a posture pull in the null space."""
    robot = robots[name]
    rng = np.random.default_rng(seed)
    q = interior_configuration(robot, rng, margin=0.3)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q_ref = np.clip(q + 0.05 * rng.normal(size=robot.nq), lo, hi)
    problem = spec(robot, q_ref, 1.0 if posture == "pull" else 0.0)  # 1/s: 63 % of the pull in the 1 s step
    target = moved(
        frame_pose(robot, q, robot.end_effector), motion, 0.01 if motion == "translation" else 0.05, rng
    )
    step, dq = steps(robot, problem, q, target, dt=1.0)
    assert step.solver == "closed_form" and not step.active.any()
    assert np.abs(dq["qpreach"]).max() > 1e-3
    for library in ("pink", "mink"):
        assert np.abs(dq[library] - dq["qpreach"]).max() <= TOL, library


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("bound", ["velocity", "position"])
@pytest.mark.parametrize("motion", ["translation", "rotation"])
@pytest.mark.parametrize("name", ROBOTS)
def test_bounded_step_equals_pink_and_mink_when_the_task_is_met(
    robots, name: str, motion: str, bound: str, seed: int
) -> None:
    """The posture pulls joints against their velocity (or position) bounds; the others still meet the task."""
    robot = robots[name]
    rng = np.random.default_rng(seed)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q = interior_configuration(robot, rng, margin=0.3)
    relevant = relevant_joints(robot, q)
    side = np.where(rng.random(robot.nq) < 0.5, -1.0, 1.0)

    def place(pulled: np.ndarray) -> np.ndarray:  # position case: 1 mrad short of the limit
        return np.where(pulled, np.where(side > 0, hi - 1e-3, lo + 1e-3), q) if bound == "position" else q

    # pull every joint that does not move the hand, and some that do, while the others keep a well-conditioned
    # Jacobian (so that they can still meet the task)
    pulled, count = ~relevant, max(1, relevant.sum() - 7)
    for joint in rng.permutation(np.flatnonzero(relevant)):
        if (pulled & relevant).sum() == count:
            break
        trial = pulled.copy()
        trial[joint] = True
        if np.linalg.svd(hand_jacobian(robot, place(trial))[:, ~trial], compute_uv=False).min() > 0.05:
            pulled = trial
    assert (pulled & relevant).any()
    q = place(pulled)
    if bound == "velocity":
        q_ref = np.where(pulled, np.clip(q + 0.2 * side, lo, hi), q)
    else:  # pulled 0.2 rad past the limit
        q_ref = np.where(pulled, np.where(side > 0, hi + 0.2, lo - 0.2), q)
    problem = spec(robot, q_ref, math.inf)  # the whole pull in one step
    target = moved(
        frame_pose(robot, q, robot.end_effector), motion, 0.002 if motion == "translation" else 0.01, rng
    )
    dt = 0.01
    step, dq = steps(robot, problem, q, target, dt)
    vdt = robot.velocity_limit * dt
    at_position_limit = np.minimum(hi - q, q - lo) < vdt
    assert step.active.any()
    if bound == "position":
        assert (step.active & at_position_limit).any()
    # the condition of this case: the task is met, up to the O(c_p) pull of the posture
    assert task_residual(robot, problem, q, target, dq["qpreach"]) < 1e-6
    for library in ("pink", "mink"):
        assert np.abs(dq[library] - dq["qpreach"]).max() <= TOL, library


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("bound", ["velocity", "position"])
@pytest.mark.parametrize("name", ROBOTS)
def test_bounded_step_equals_mink_when_the_task_is_not_met(robots, name: str, bound: str, seed: int) -> None:
    """A far target (pure translation) that the bounds keep out of reach: mink solves qpreach's very QP."""
    robot = robots[name]
    rng = np.random.default_rng(seed)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q = interior_configuration(robot, rng, margin=0.3)
    dt = 0.002
    offset = moved(pin.SE3.Identity(), "translation", 0.05, rng).translation
    problem = spec(robot, q, 0.0)  # z = 0 (the posture target is the start)
    if bound == "position":  # some arm joints start 0.1 mrad short of the limit they move toward
        pose = frame_pose(robot, q, robot.end_effector)
        target = pin.SE3(pose.rotation, pose.translation + offset)
        dq = steps(robot, problem, q, target, dt)[1]["qpreach"]
        pick = relevant_joints(robot, q) & (rng.random(robot.nq) < 0.5)
        q = np.where(pick, np.where(dq > 0, hi - 1e-4, lo + 1e-4), q)
        problem = spec(robot, q, 0.0)
    pose = frame_pose(robot, q, robot.end_effector)
    target = pin.SE3(pose.rotation, pose.translation + offset)  # a pure translation from where the hand is
    step, dq = steps(robot, problem, q, target, dt)
    vdt = robot.velocity_limit * dt
    assert step.active.any()
    if bound == "position":
        assert (step.active & (np.minimum(hi - q, q - lo) < vdt)).any()
    assert task_residual(robot, problem, q, target, dq["qpreach"]) > 1e-3  # the bounds keep the task unmet
    assert np.abs(dq["mink"] - dq["qpreach"]).max() <= TOL


@pytest.mark.parametrize("posture_cost", [1e-10, 1e-4])
@pytest.mark.parametrize("seed", SEEDS)
def test_combined_target_gap_is_the_log6_error_and_the_posture_bias(
    robots, seed: int, posture_cost: float
) -> None:
    """A target turned by 0.05 rad and moved by 1 cm on ur5 (6 joints, 6 rows): qpreach solves its rows
    ``C J_w dq = C (p* − p, log3(R* Rᵀ))`` exactly; pink and mink solve
    ``min ‖C (Jlog6(T_tb) J_b dq − log6(T_bt))‖² + c_p ‖dq‖²`` (z = 0). Both references are computed here with
    numpy; the libraries' difference is theirs."""
    robot = robots["ur5"]
    rng = np.random.default_rng(seed)
    q = interior_configuration(robot, rng, margin=0.3)
    pose = frame_pose(robot, q, robot.end_effector)
    turn, move = rng.normal(size=3), rng.normal(size=3)
    target = pin.SE3(
        pin.exp3(0.05 * turn / np.linalg.norm(turn)) @ pose.rotation,
        pose.translation + 0.01 * move / np.linalg.norm(move),
    )
    problem = spec(robot, q, 0.0)._replace(posture_cost=posture_cost)
    step, dq = steps(robot, problem, q, target, dt=1.0)  # bounds far away
    assert step.solver == "closed_form"
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id(robot.end_effector)
    C = np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])  # β, δ of spec()
    J_world = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    error = np.r_[target.translation - pose.translation, pin.log3(target.rotation @ pose.rotation.T)]
    ours = np.linalg.solve(C @ J_world, C @ error)
    body = pose.inverse() * target
    A = C @ pin.Jlog6(body.inverse()) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
    b = C @ pin.log6(body).vector
    theirs = np.linalg.solve(A.T @ A + posture_cost * np.eye(robot.nv), A.T @ b)
    sigma_min = np.linalg.svd(C @ J_world, compute_uv=False).min()
    assert sigma_min > 0.05  # away from singularities: both systems are well posed
    np.testing.assert_allclose(dq["qpreach"], ours, atol=1e-12)
    for library in ("pink", "mink"):
        np.testing.assert_allclose(dq[library], theirs, atol=1e-10, err_msg=library)
        gap = dq["qpreach"] - dq[library]
        np.testing.assert_allclose(gap, ours - theirs, atol=1e-10, err_msg=library)
        assert (
            np.abs(gap).max() > 1e-4
        )  # the gap is real: the claim of equality is limited to the cases above
