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


def obstacle_course() -> qr.motion.Motion:
    """Test 2's reach, then up and to the left, then further left, among obstacles of every shape the viewer draws.

    ``tasks/test2.toml`` with a second target, run by :func:`qpreach.experiment.run_experiment` with the shipped
    tuning (self-collision, the hand-over release): a shelf in front of the goal (the hand comes within the
    detection distance of it), a sphere, a cylinder, a capsule, a cone, an ellipsoid, a convex hull and a
    non-convex mesh around the subject, and a small box held in the right hand. Its second and third movements are
    named 3.1 and 3.2, as experiment 3's task file names two of its movements (``[paper.movement_*] movement``).
    """
    import coal

    from qpreach.experiment import load_experiment, run_experiment

    exp = load_experiment("test2")
    exp.targets["up"] = exp.targets["front"]._replace(
        name="up", position=exp.targets["front"].position + np.array([0.0, 0.10, 0.12])
    )
    exp.targets["left"] = exp.targets["front"]._replace(
        name="left", position=exp.targets["front"].position + np.array([-0.08, 0.22, 0.02])
    )
    exp.sequence = ["front", "up", "left"]
    exp.studied = {"front→up": "3.1", "up→left": "3.2"}

    def at(x: float, y: float, z: float, rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> pin.SE3:
        return pin.SE3(pin.rpy.rpyToMatrix(np.array(rpy)), np.array([x, y, z]))

    exp.obstacles = [
        qr.Obstacle("shelf", coal.Box(0.20, 0.50, 0.03), at(0.58, -0.25, 0.33)),
        qr.Obstacle("ball", coal.Sphere(0.06), at(0.30, -0.60, 0.45)),
        qr.Obstacle("post", coal.Cylinder(0.03, 0.40), at(0.65, 0.15, 0.40)),
        qr.Obstacle("bar", coal.Capsule(0.03, 0.30), at(0.55, -0.05, 0.70, (0.0, 1.2, 0.4))),
        qr.Obstacle("cone", coal.Cone(0.05, 0.12), at(0.70, -0.50, 0.35, (0.3, 0.0, 0.0))),
        qr.Obstacle("egg", coal.Ellipsoid(0.04, 0.06, 0.03), at(0.30, 0.25, 0.55)),
        qr.Obstacle("gem", _convex(), at(0.25, -0.55, 0.15)),
        qr.Obstacle("rock", _star_mesh(), at(0.55, 0.35, 0.30)),
        qr.Obstacle("cup", coal.Box(0.04, 0.04, 0.04), at(0.0, 0.0, -0.05), frame="right_hand"),
    ]
    return run_experiment(exp).motion


def _star_mesh():
    """A non-convex coal mesh: an octahedron whose faces are pushed in at their centres (a 3-D star)."""
    import coal

    tips = 0.05 * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    faces = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(3 * len(faces), len(tips) + len(faces))
    for a, b, c in faces:
        dent = 0.2 * (tips[a] + tips[b] + tips[c]) / 3  # a face centre pulled towards the middle
        for u, v in ((a, b), (b, c), (c, a)):
            mesh.addTriangle(tips[u], tips[v], dent)
    mesh.endModel()
    return mesh


def _convex():
    """A coal convex hull (``coal.Convex``, with its polygons) of 20 points on an ellipsoid."""
    import coal
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(3)
    points = rng.normal(size=(20, 3))
    points = 0.04 * points / np.linalg.norm(points, axis=1, keepdims=True) * np.array([1.0, 1.5, 0.8])
    hull = ConvexHull(points)
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(hull.simplices), len(points))
    for a, b, c in hull.simplices:
        mesh.addTriangle(points[a], points[b], points[c])
    mesh.endModel()
    mesh.buildConvexRepresentation(False)
    return mesh.convex
