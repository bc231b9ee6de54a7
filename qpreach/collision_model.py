"""The robot's collision geometry (:attr:`qpreach.Robot.collision_model`): what collision avoidance measures.

- ``human23``: the capsules of ``robots/human23/geometry.toml`` as real ``coal.Capsule`` objects (a ``coal.Sphere``
  where both ends coincide, the head), named as in that file (``right_forearm``, ``abdomen``, ...), scaled to the
  subject. The URDF, which has no capsule element, carries each one as a cylinder and two spheres.
- any other robot: its URDF ``<collision>`` elements (Pinocchio's ``COLLISION`` geometry model, names
  ``<link>_<k>``), with every mesh replaced by its convex hull (coal's ``buildConvexRepresentation``): coal's
  distance between a triangle soup and anything is unsigned (zero inside) and its normal undefined in contact,
  while the hull's is signed, as a distance constraint needs. A mesh whose hull cannot be built stays a mesh.

Every geometry is placed on its parent joint (``placement`` in that joint's frame), as Pinocchio does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["build_collision_model"]

_Z = np.array([0.0, 0.0, 1.0])


def build_collision_model(robot: Robot) -> pin.GeometryModel:
    """A new collision ``GeometryModel`` of ``robot`` (see the module docstring); empty when the robot has none."""
    if robot.source.get("name") == "human23":
        return _human_capsules(robot)
    model = robot.geometry("collision").clone()
    for obj in model.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase):
            try:
                obj.geometry.buildConvexRepresentation(False)
                hull = obj.geometry.convex
            except (RuntimeError, ValueError):  # a degenerate (flat) mesh: qhull finds no hull
                hull = None
            if hull is not None:
                obj.geometry = hull
    return model


def _human_capsules(robot: Robot) -> pin.GeometryModel:
    from .robots import human23

    model = robot.model
    geometry = pin.GeometryModel()
    for capsule in human23.capsules(**robot.source.get("parameters", {})):
        frame_id = robot.frame_id(capsule.body)
        frame = model.frames[frame_id]
        axis = capsule.b - capsule.a
        length = float(np.linalg.norm(axis))
        if length > 1e-9:
            rotation = pin.Quaternion.FromTwoVectors(_Z, axis / length).matrix()
            shape: coal.CollisionGeometry = coal.Capsule(capsule.radius, length)
        else:
            rotation, shape = np.eye(3), coal.Sphere(capsule.radius)
        placement = frame.placement * pin.SE3(rotation, 0.5 * (capsule.a + capsule.b))
        obj = pin.GeometryObject(capsule.name, frame.parentJoint, frame_id, placement, shape)
        obj.meshColor = np.array([0.86, 0.7, 0.58, 1.0])
        geometry.addGeometryObject(obj)
    return geometry
