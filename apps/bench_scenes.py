"""Scenes of ``qpreach bench``: the moving targets every library tracks, the synthetic chain, the machine.

Targets move like a hand does: minimum-jerk reaches along the R³ × SO(3) geodesic (:class:`PoseReference`),
sampled at the control rate, the step leaving sample k aiming at the reference at ``t_{k+1}``. Every step
therefore starts away from its target, as in use, and never at convergence.

- :func:`shuttle_targets`: back-and-forth reaches between the hand's start pose and a goal offset by
  :data:`SHUTTLE_OFFSET` and turned by :data:`SHUTTLE_TURN` about the vertical, each in
  :data:`SHUTTLE_DURATION`, for as many steps as asked.
- :data:`SCENES` / :func:`build_scene`: what the table times, the shuttle on a robot, some with bounds active the
  whole time (a joint held on its limit by the posture pulling past it, velocity saturation, the panda).
- :func:`collision_scenes`: the human's collision avoidance on the shuttle, with pairs within detection distance at
  every step (the table of the experiments under the forearms, the body's own capsules) or with none (a table
  :data:`FAR_DROP` lower, no self-collision).
- :func:`exp3_targets`: the paper's experiment 3 sequence E ⇒ B ⇒ D ⇒ F ⇒ C ⇒ E ⇒ A ⇒ F from the task file
  ``tasks/exp3.toml`` (targets, durations) and the shipped tuning, through :func:`qpreach.experiment.build_reaches`.
"""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

import qpreach as qr
from qpreach.experiment import Tuning
from qpreach.poses import frame_pose
from qpreach.reference import PoseReference

#: world-frame offset (m) of the shuttle's far pose from the start pose: forward, to the right, up
SHUTTLE_OFFSET = np.array([0.10, -0.05, 0.05])
#: rotation (rad) of the shuttle's far pose about the world vertical
SHUTTLE_TURN = 0.4
#: duration (s) of each shuttle reach: 12 cm and 23° in 1 s, a brisk but ordinary arm movement
SHUTTLE_DURATION = 1.0
#: hold (s) at each goal of the experiment-3 sequence before the next reach starts
EXP3_HOLD = 0.3
#: the joint a "-limit" scene holds on its upper limit (the free arm resting fully flexed while the right hand
#: reaches), and how far past it the posture reference pulls it (rad)
LIMIT_JOINT = "left_elbow_flexion"
LIMIT_PULL = 0.3
#: duration (s) of each reach of a "-fast" scene: the same shuttle, fast enough to saturate joint velocities
FAST_DURATION = 0.1
#: how much lower (m) the table of the collision scene without any pair within detection distance is
FAR_DROP = 0.30

#: packages whose versions describe a run
VERSIONS = (
    "numpy",
    "scipy",
    "pin",
    "qpsolvers",
    "mink",
    "pin-pink",
    "mujoco",
    "daqp",
    "proxsuite",
    "quadprog",
)


class Timeline(NamedTuple):
    """Targets of a sequence of reaches: ``targets[k]`` is the aim of step k; ``starts`` the first step of each."""

    targets: list[pin.SE3]
    labels: list[str]
    starts: list[int]


def _sample(references: list[tuple[str, PoseReference, float]], dt: float) -> Timeline:
    targets: list[pin.SE3] = []
    labels, starts = [], []
    for label, reference, hold in references:
        labels.append(label)
        starts.append(len(targets))
        n = round((reference.duration + hold) / dt)
        targets.extend(reference.pose((i + 1) * dt) for i in range(n))
    return Timeline(targets, labels, starts)


def shuttle_targets(
    robot: qr.Robot, q0: np.ndarray, frame: str, steps: int, dt: float, duration: float = SHUTTLE_DURATION
) -> Timeline:
    """``steps`` targets going back and forth between the pose of ``frame`` at ``q0`` and the shuttle goal, each
    reach in ``duration`` s."""
    start = frame_pose(robot, q0, frame)
    goal = pin.SE3(pin.utils.rotate("z", SHUTTLE_TURN) @ start.rotation, start.translation + SHUTTLE_OFFSET)
    per_reach = round(duration / dt)
    legs = [
        ("out", PoseReference(start, goal, duration)),
        ("back", PoseReference(goal, start, duration)),
    ]
    n_reaches = -(-steps // per_reach)
    timeline = _sample([(*legs[i % 2], 0.0) for i in range(n_reaches)], dt)
    return Timeline(timeline.targets[:steps], timeline.labels, timeline.starts)


class Scene(NamedTuple):
    """A benchmark scene: a robot, its start and posture reference, the task frame and the shuttle's duration."""

    name: str
    robot: qr.Robot
    q0: np.ndarray
    q_ref: np.ndarray  # posture reference (q0, or q0 with a joint pulled past its limit)
    frame: str
    duration: float  # s, each shuttle reach
    note: str


#: scene -> (robot, what it exercises); the robot's end effector is the task frame
SCENES: dict[str, tuple[str, str]] = {
    "human23": ("human23", "the hand shuttle, no bound active"),
    "human23-limit": (
        "human23",
        f"the left elbow held on its flexion limit while the right hand reaches, the posture pulling it {LIMIT_PULL} rad past",
    ),
    "human23-fast": ("human23", f"the shuttle in {FAST_DURATION} s: joints saturate their velocity limits"),
    "panda": ("panda", "the fingers on their limits, coupled to the hand by the inertia metric"),
    "gepetto_human": ("gepetto_human", "the hand shuttle on the 36-DOF human"),
    "chain60": ("chain60", "a 60-DOF serial chain (1.2 m, 3 rad/s): the n×n work"),
}


def build_scene(name: str, chain_folder: str | os.PathLike[str]) -> Scene:
    """The scene ``name`` of :data:`SCENES` (the 60-DOF chain's URDF is written in ``chain_folder``)."""
    if name not in SCENES:
        raise qr.UnknownNameError("scene", name, SCENES)
    robot_name, note = SCENES[name]
    duration = FAST_DURATION if name.endswith("-fast") else SHUTTLE_DURATION
    if robot_name == "chain60":
        robot = qr.load_robot(serial_chain_urdf(60, chain_folder))
        q0 = chain_posture(robot)
    else:
        # mink (MuJoCo) and pink move mimic joints independently: give qpreach the same joints
        robot = qr.load_robot(robot_name, mimic=False)
        q0 = robot.q_rest.copy()
    q_ref = q0.copy()
    if name.endswith("-limit"):
        joint = robot.model.idx_qs[robot.model.getJointId(LIMIT_JOINT)]
        q0[joint] = robot.model.upperPositionLimit[joint]
        q_ref = q0.copy()
        q_ref[joint] += LIMIT_PULL
    return Scene(name, robot, q0, q_ref, robot.end_effector, duration, note)


def collision_scenes(robot: qr.Robot) -> dict[str, qr.CollisionAvoidance]:
    """The collision scenes of ``robot`` (the human): ``"active"`` — the table of ``tasks/test1.toml`` (under the
    forearms of ``rest``) and self-collision, pairs within detection distance at every step; ``"far"`` — that
    table :data:`FAR_DROP` lower and no self-collision, no pair within detection distance."""
    from qpreach.experiment import load_experiment

    (table,) = load_experiment("test1").obstacles
    placement = pin.SE3(
        table.placement.rotation, table.placement.translation - np.array([0.0, 0.0, FAR_DROP])
    )
    lowered = qr.Obstacle(table.name, table.shape, placement)
    return {
        "active": qr.CollisionAvoidance(robot, [table], self_collision=True),
        "far": qr.CollisionAvoidance(robot, [lowered], self_collision=False),
    }


class Exp3(NamedTuple):
    """Experiment 3 as the benchmark runs it: robot, start posture, tuning, and the targets of every step."""

    robot: qr.Robot
    q0: np.ndarray
    frame: str
    tuning: Tuning
    rate: float
    timeline: Timeline


def exp3_targets() -> Exp3:
    """The experiment-3 sequence of ``tasks/exp3.toml`` at the file's rate, each reach followed by a short hold."""
    from qpreach import experiment

    exp = experiment.load_experiment("exp3")
    tuning = experiment.load_tuning()
    robot = qr.load_robot(exp.robot, **exp.robot_parameters)
    q0 = robot.posture(exp.start_posture)
    previous = frame_pose(robot, q0, exp.frame)
    references = []
    for reach in experiment.build_reaches(exp, previous, tuning):
        goal = reach.goals[exp.frame]
        references.append((reach.label, PoseReference(previous, goal, reach.duration), EXP3_HOLD))
        previous = goal
    return Exp3(robot, q0, exp.frame, tuning, exp.rate, _sample(references, 1.0 / exp.rate))


def serial_chain_urdf(n: int, folder: str | os.PathLike[str]) -> Path:
    """Write ``chain{n}.urdf`` in ``folder``: n revolute joints about z, y, x in turn, 1.2 m long in all.

    Links are thin rods of 1 kg (inertia about their centre), limits ±2.5 rad, velocity limits 3 rad/s; the
    fixed frame ``tool`` ends the chain. A kinematic stress test for the cost of a step as the DOF grow.
    """
    length = 1.2 / n
    inertia = 1.0 * length**2 / 12.0
    lines = ['<?xml version="1.0"?>', f'<robot name="chain{n}">', '  <link name="base"/>']
    for i in range(n):
        axis = ("0 0 1", "0 1 0", "1 0 0")[i % 3]
        offset = 0.0 if i == 0 else length
        lines += [
            f'  <link name="link{i}"><inertial><origin xyz="{length / 2} 0 0"/><mass value="1"/>'
            f'<inertia ixx="1e-5" iyy="{inertia}" izz="{inertia}" ixy="0" ixz="0" iyz="0"/></inertial></link>',
            f'  <joint name="joint{i}" type="revolute"><parent link="{"base" if i == 0 else f"link{i - 1}"}"/>'
            f'<child link="link{i}"/><origin xyz="{offset} 0 0"/><axis xyz="{axis}"/>'
            '<limit lower="-2.5" upper="2.5" effort="10" velocity="3"/></joint>',
        ]
    lines += [
        '  <link name="tool"/>',
        f'  <joint name="tool_fixed" type="fixed"><parent link="link{n - 1}"/><child link="tool"/>'
        f'<origin xyz="{length} 0 0"/></joint>',
        "</robot>",
    ]
    path = Path(folder) / f"chain{n}.urdf"
    path.write_text("\n".join(lines) + "\n")
    return path


def chain_posture(robot: qr.Robot) -> np.ndarray:
    """A curled configuration of the synthetic chain (the straight one is singular along its axis)."""
    q = np.zeros(robot.nq)
    q[0::3] = 1.5 * np.pi / robot.nq  # the z joints bend the chain into an arc of 135° in all
    q[1::3] = 0.5 * np.pi / robot.nq  # the y joints lift it out of the plane
    return q


def machine() -> dict[str, Any]:
    """CPU model, cores, Python and the versions of the libraries the benchmark runs."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for name in VERSIONS:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "qpreach": qr.__version__,
        "versions": versions,
    }
