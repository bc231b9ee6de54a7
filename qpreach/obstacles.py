"""Obstacles: fixed collision geometries of the world (a table, a shelf, a wall), for :class:`CollisionAvoidance`.

An :class:`Obstacle` is a coal collision geometry (``coal.Box``, ``coal.Capsule``, ``coal.Sphere``,
``coal.Cylinder``, ``coal.Cone``, ``coal.Ellipsoid``, ``coal.Halfspace``, a convex hull or a mesh) at a world
placement (``pin.SE3``, m). Its plain-data form (:meth:`Obstacle.as_dict`, in a motion's ``meta["obstacles"]``)
names the shape and gives its size in its own frame, so that a viewer can draw it without coal:

=============  ===============================================================================
``shape``      size keys (m); the shape's own frame is the placement's
=============  ===============================================================================
``box``        ``size``: full side lengths ``[lx, ly, lz]``, centred
``sphere``     ``radius``
``capsule``    ``radius``, ``length``: the segment from ``-length/2`` to ``length/2`` along z
``cylinder``   ``radius``, ``length`` (along z, centred)
``cone``       ``radius``, ``length`` (along z, centred, apex at ``+length/2``)
``ellipsoid``  ``radii`` ``[rx, ry, rz]``
``halfspace``  ``normal``, ``offset``: the points ``x`` with ``normal · x ≤ offset`` (its frame's coordinates)
``convex``     ``vertices`` (k, 3) and ``triangles`` (t, 3) vertex indices
``mesh``       ``vertices`` (k, 3) and ``triangles`` (t, 3) vertex indices
=============  ===============================================================================

plus ``name`` and ``placement`` (the 4×4 homogeneous matrix, world frame), or for an object the robot holds
(``frame`` given: a carried box) ``frame`` and ``placement`` in that frame, which moves with it.
"""

from __future__ import annotations

from typing import Any

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .exceptions import InvalidObstacleError
from .poses import as_se3

__all__ = ["SHAPES", "Obstacle", "describe_shape"]

#: Shape names of :func:`describe_shape`, by coal class (a subclass matches its first listed base).
SHAPES: tuple[tuple[type, str], ...] = (
    (coal.Box, "box"),
    (coal.Sphere, "sphere"),
    (coal.Capsule, "capsule"),
    (coal.Cylinder, "cylinder"),
    (coal.Cone, "cone"),
    (coal.Ellipsoid, "ellipsoid"),
    (coal.Halfspace, "halfspace"),
    (coal.ConvexBase, "convex"),
    (coal.BVHModelBase, "mesh"),
)
_CHOICES = "coal.Box, coal.Sphere, coal.Capsule, coal.Cylinder, coal.Cone, coal.Ellipsoid, coal.Halfspace, a convex hull or a mesh"


class Obstacle:
    """A fixed obstacle: ``shape`` (a coal collision geometry) at ``placement`` in the world (m).

    Args:
        name: non-empty, unique among the obstacles and the robot's collision geometries of one
            :class:`~qpreach.CollisionAvoidance` (pairs name it).
        shape: a ``coal.CollisionGeometry`` (see :data:`SHAPES`); the obstacle keeps it as given.
        placement: a ``pin.SE3`` or a 4×4 homogeneous matrix, a proper rigid transform: in the world, or in
            ``frame``.
        frame: ``None`` for an obstacle fixed in the world; the name of a robot frame for an object the robot holds
            (it moves with that frame, and counts as part of the robot: checked against the obstacles always, against
            the body with self-collision; checked when given to :class:`~qpreach.CollisionAvoidance`).

    Raises:
        InvalidObstacleError: a bad name, a shape that is not a coal geometry, a placement that is not an SE(3).
    """

    def __init__(
        self,
        name: str,
        shape: coal.CollisionGeometry,
        placement: pin.SE3 | npt.ArrayLike,
        frame: str | None = None,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise InvalidObstacleError(f"obstacle name must be a non-empty string, got {name!r}")
        if not isinstance(shape, coal.CollisionGeometry):
            raise InvalidObstacleError(
                f"obstacle {name!r}: shape must be a coal collision geometry ({_CHOICES}), "
                f"got {type(shape).__name__}"
            )
        if frame is not None and (not isinstance(frame, str) or not frame):
            raise InvalidObstacleError(
                f"obstacle {name!r}: frame must be a robot frame's name or None, got {frame!r}"
            )
        self.name = name
        self.shape = shape
        self.frame = frame
        self.placement = as_se3(placement, f"placement of obstacle {name!r}", InvalidObstacleError)

    def as_dict(self) -> dict[str, Any]:
        """Plain data: ``name``, the shape (see the module's table), ``frame`` for a held object, ``placement``
        (4×4, m: in the world, or in ``frame``)."""
        held = {} if self.frame is None else {"frame": self.frame}
        return {
            "name": self.name,
            **describe_shape(self.shape),
            **held,
            "placement": self.placement.homogeneous.tolist(),
        }

    def __repr__(self) -> str:
        where = "" if self.frame is None else f" in {self.frame!r}"
        return f"Obstacle({self.name!r}, {type(self.shape).__name__}, at {self.placement.translation.tolist()}{where})"


def describe_shape(shape: coal.CollisionGeometry) -> dict[str, Any]:
    """``{"shape": name, size keys...}`` of a coal geometry (the module's table); ``{"shape": class name}`` for a
    geometry the table does not list."""
    kind = next((name for cls, name in SHAPES if isinstance(shape, cls)), None)
    if kind == "box":
        return {"shape": kind, "size": (2.0 * np.asarray(shape.halfSide)).tolist()}
    if kind == "sphere":
        return {"shape": kind, "radius": float(shape.radius)}
    if kind in ("capsule", "cylinder", "cone"):
        return {"shape": kind, "radius": float(shape.radius), "length": 2.0 * float(shape.halfLength)}
    if kind == "ellipsoid":
        return {"shape": kind, "radii": np.asarray(shape.radii).tolist()}
    if kind == "halfspace":
        return {"shape": kind, "normal": np.asarray(shape.n).tolist(), "offset": float(shape.d)}
    if kind == "convex":
        triangles = _triangles([shape.polygons(i) for i in range(shape.num_polygons)])
        return {"shape": kind, "vertices": np.asarray(shape.points()).tolist(), "triangles": triangles}
    if kind == "mesh":
        triangles = _triangles([shape.tri_indices(i) for i in range(shape.num_tris)])
        return {"shape": kind, "vertices": np.asarray(shape.vertices()).tolist(), "triangles": triangles}
    return {"shape": type(shape).__name__}


def _triangles(polygons: list[Any]) -> list[list[int]]:
    """Fans of triangles (vertex indices) of coal polygons (``Triangle`` or larger faces)."""
    out = []
    for polygon in polygons:
        corners = [int(polygon[i]) for i in range(polygon.size())]
        out += [[corners[0], corners[k], corners[k + 1]] for k in range(1, len(corners) - 1)]
    return out
