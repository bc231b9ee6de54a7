"""Obstacles in the scene: what a motion avoided (``meta["obstacles"]``) or what the live session's step avoids.

Each obstacle is drawn from its plain-data description (:meth:`qpreach.Obstacle.as_dict`, the table of
:mod:`qpreach.obstacles`), in its own frame at its placement: a box, sphere or cylinder as Viser's primitive;
a capsule, cone or ellipsoid as a triangle mesh of the same surface (trimesh); a convex hull as its triangles;
a mesh as its convex hull (the surface the distance rows see when the mesh is convex, and a tight wrap
otherwise); a half-space as a 4 m square of its boundary plane. A fixed obstacle sits at its world
placement; an object the robot holds (``frame`` given) is placed at ``oMf(q) · placement`` for the sample
shown (:meth:`ObstacleViews.update`), so it follows the hand over the timeline. A shape that cannot be drawn
is left out and named in :attr:`ObstacleViews.problems`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    import trimesh
    import viser

#: Colour (RGB 0-255) and opacity of fixed obstacles, and of objects the robot holds.
FIXED_COLOR, HELD_COLOR, OPACITY = (110, 125, 150), (200, 150, 80), 0.5
#: Side (m) of the square drawn for a half-space's boundary.
HALFSPACE_SIDE = 4.0
#: Shapes :func:`add_obstacle` draws (the names of :data:`qpreach.obstacles.SHAPES`).
DRAWN = ("box", "sphere", "capsule", "cylinder", "cone", "ellipsoid", "halfspace", "convex", "mesh")


def _wxyz(rotation: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in pin.Quaternion(np.asarray(rotation)).coeffs()[[3, 0, 1, 2]])


def shape_mesh(spec: dict[str, Any]) -> trimesh.Trimesh | None:
    """The triangle mesh (in the obstacle's own frame, m) of shapes Viser has no primitive for, else ``None``.

    Capsule: the segment ``±length/2`` along z swept by ``radius``; cone: base of ``radius`` at
    ``−length/2``, apex at ``+length/2``; ellipsoid: a unit icosphere scaled by ``radii``; convex: its
    triangles; mesh: the convex hull of its vertices; half-space: the square of :data:`HALFSPACE_SIDE` on the
    plane ``normal · x = offset``.
    """
    import trimesh

    kind = spec["shape"]
    if kind == "capsule":
        return trimesh.creation.capsule(height=float(spec["length"]), radius=float(spec["radius"]))
    if kind == "cone":
        cone = trimesh.creation.cone(radius=float(spec["radius"]), height=float(spec["length"]))
        cone.apply_translation([0.0, 0.0, -0.5 * float(spec["length"])])  # trimesh's base is at z = 0
        return cone
    if kind == "ellipsoid":
        sphere = trimesh.creation.icosphere(subdivisions=3)
        sphere.apply_scale(np.asarray(spec["radii"], dtype=float))
        return sphere
    if kind == "convex":
        return trimesh.Trimesh(np.asarray(spec["vertices"], float), np.asarray(spec["triangles"], int))
    if kind == "mesh":
        return trimesh.convex.convex_hull(np.asarray(spec["vertices"], dtype=float))
    if kind == "halfspace":
        normal = np.asarray(spec["normal"], dtype=float)
        normal = normal / np.linalg.norm(normal)
        centre = float(spec["offset"]) * normal
        u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        half = 0.5 * HALFSPACE_SIDE
        corners = [centre + half * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        return trimesh.Trimesh(np.array(corners), np.array([[0, 1, 2], [0, 2, 3]]), process=False)
    return None


def fixed_points(specs: Sequence[dict[str, Any]]) -> np.ndarray:
    """``(n, 3)`` world points (m) whose box holds every fixed, bounded obstacle of ``specs`` (the corners of
    a box, cylinder or sphere's bounding box, the vertices of the other shapes' meshes); held objects, which
    move with the robot, and half-spaces, which are unbounded, are left out."""
    points = [np.zeros((0, 3))]
    for spec in specs:
        kind = spec.get("shape")
        if spec.get("frame") or kind not in DRAWN or kind == "halfspace":
            continue
        if kind in ("box", "sphere", "cylinder"):
            if kind == "box":
                half = 0.5 * np.asarray(spec["size"], dtype=float)
            else:
                r = float(spec["radius"])
                half = np.array([r, r, r if kind == "sphere" else 0.5 * float(spec["length"])])
            signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float) * 2 - 1
            local = signs * half
        else:
            mesh = shape_mesh(spec)
            local = np.zeros((0, 3)) if mesh is None else np.asarray(mesh.vertices)
        placement = np.asarray(spec.get("placement", np.eye(4)), dtype=float)
        points.append(local @ placement[:3, :3].T + placement[:3, 3])
    return np.concatenate(points)


def add_obstacle(server: viser.ViserServer, name: str, spec: dict[str, Any]) -> viser.SceneNodeHandle:
    """Draw obstacle ``spec`` as scene node ``name`` at the identity (its placement is set by the caller).

    Raises:
        ValueError: a shape this module cannot draw (the message names the ones it can).
    """
    scene = server.scene
    color = HELD_COLOR if spec.get("frame") else FIXED_COLOR
    style: dict[str, Any] = {"opacity": OPACITY, "cast_shadow": False, "receive_shadow": False}
    kind = spec.get("shape")
    if kind == "box":
        return scene.add_box(name, color=color, dimensions=tuple(float(s) for s in spec["size"]), **style)
    if kind == "sphere":
        return scene.add_icosphere(name, radius=float(spec["radius"]), color=color, **style)
    if kind == "cylinder":
        return scene.add_cylinder(
            name, radius=float(spec["radius"]), height=float(spec["length"]), color=color, **style
        )
    mesh = shape_mesh(spec) if kind in DRAWN else None
    if mesh is None:
        raise ValueError(f"shape {kind!r} cannot be drawn; drawn shapes: {', '.join(DRAWN)}")
    side = "double" if kind == "halfspace" else "front"
    return scene.add_mesh_simple(
        name, np.asarray(mesh.vertices), np.asarray(mesh.faces), color=color, side=side, **style
    )


class ObstacleViews:
    """The obstacles ``specs`` under scene node ``root``; :meth:`update` places the held ones.

    Args:
        server: the Viser server.
        root: scene node of the obstacles (``/tracks/<k>/obstacles``, or ``/obstacles`` in the live session).
        specs: :meth:`qpreach.Obstacle.as_dict` descriptions.
    """

    def __init__(self, server: viser.ViserServer, root: str, specs: Sequence[dict[str, Any]]) -> None:
        self.handles: dict[str, viser.SceneNodeHandle] = {}
        self.held: dict[str, tuple[str, np.ndarray]] = {}  # name -> (frame, placement in it)
        self.problems: list[str] = []
        self.shown = True
        for spec in specs:
            name = str(spec.get("name", f"obstacle {len(self.handles) + 1}"))
            try:
                handle = add_obstacle(server, f"{root}/{name}", spec)
            except (ValueError, KeyError, TypeError) as exc:
                self.problems.append(f"obstacle {name!r}: {exc}")
                continue
            placement = np.asarray(spec.get("placement", np.eye(4)), dtype=float)
            if spec.get("frame"):
                self.held[name] = (str(spec["frame"]), placement)
            else:
                handle.position = tuple(float(v) for v in placement[:3, 3])
                handle.wxyz = _wxyz(placement[:3, :3])
            self.handles[name] = handle

    @property
    def frames(self) -> set[str]:
        """The robot frames that hold an obstacle."""
        return {frame for frame, _ in self.held.values()}

    def update(self, frame_pose: Callable[[str], np.ndarray]) -> None:
        """Place every held obstacle at ``frame_pose(frame) @ placement`` (4×4 world poses of its frame)."""
        for name, (frame, placement) in self.held.items():
            world = frame_pose(frame) @ placement
            handle = self.handles[name]
            handle.position = tuple(float(v) for v in world[:3, 3])
            handle.wxyz = _wxyz(world[:3, :3])

    def set_shown(self, shown: bool) -> None:
        self.shown = bool(shown)
        for handle in self.handles.values():
            handle.visible = self.shown

    def remove(self) -> None:
        for handle in self.handles.values():
            handle.remove()
        self.handles = {}
        self.held = {}
