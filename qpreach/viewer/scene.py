"""The 3-D scene: each motion's robot (Pinocchio's ``ViserVisualizer``), its colour, and where it stands.

Every track lives under its own scene node ``/tracks/<k>``; the robot, path, chord, targets and boxes of a
track are children of that node, so that laying the tracks out *side by side* is one translation per track
(along the world y axis, the subjects' left) and *overlaid* puts them all back at the origin. The first
track keeps the colours of its URDF; the others are tinted with their track colour and drawn translucent
while overlaid, so that two motions of one robot (filtered against unfiltered, say) stay distinguishable.
Meshes are loaded by :class:`pinocchio.visualize.ViserVisualizer` (URDF primitives, STL, DAE through trimesh).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..robot import Robot

if TYPE_CHECKING:
    import viser

#: Track colours (RGB 0-255): tab10 without its orange, which is the geodesic's colour in the boxes.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (44, 160, 44),
    (148, 103, 189),
    (214, 39, 40),
    (140, 86, 75),
    (23, 190, 207),
    (227, 119, 194),
)
#: Opacity of the tinted robots (tracks after the first) when overlaid.
OVERLAY_OPACITY = 0.45
LAYOUTS = ("overlaid", "side by side")


def track_color(index: int) -> tuple[int, int, int]:
    """RGB colour (0-255) of track ``index``."""
    return PALETTE[index % len(PALETTE)]


def hex_color(rgb: Sequence[int]) -> str:
    """``#rrggbb`` of an RGB colour (0-255), for the plots."""
    return "#" + "".join(f"{int(c):02x}" for c in rgb)


def track_node(index: int) -> str:
    """Scene node under which everything of track ``index`` is drawn."""
    return f"/tracks/{index}"


class RobotView:
    """A robot drawn by Pinocchio's :class:`~pinocchio.visualize.ViserVisualizer` under ``root``.

    Args:
        server: the Viser server.
        robot: the robot (its visual geometry is parsed on first use).
        root: scene node of the robot (``/tracks/<k>/robot``).
        color: RGB (0-255) tint of every part, or ``None`` for the URDF colours.
    """

    def __init__(
        self, server: viser.ViserServer, robot: Robot, root: str, color: tuple[int, int, int] | None
    ) -> None:
        from pinocchio.visualize import ViserVisualizer

        self.robot = robot
        self.root = root
        self.tinted = color is not None
        rgba = None if color is None else [c / 255.0 for c in color] + [1.0]
        # An empty collision model: ViserVisualizer updates it unconditionally, but nothing of it is shown.
        self.visualizer = ViserVisualizer(robot.model, pin.GeometryModel(), robot.geometry("visual"))
        self.visualizer.initViewer(viewer=server)
        self.visualizer.loadViewerModel(rootNodeName=root, visual_color=rgba)

    @property
    def nodes(self) -> dict[str, viser.SceneNodeHandle]:
        """Scene handle of each visual geometry object, by geometry name."""
        prefix = f"{self.root}/visual/"
        return {
            name.removeprefix(prefix): handle
            for name, handle in self.visualizer.frames.items()
            if name.startswith(prefix)
        }

    def display(self, q: np.ndarray) -> None:
        """Pose the robot at configuration ``q`` (nq,)."""
        self.visualizer.display(q)

    def set_opacity(self, opacity: float) -> None:
        """Opacity (0-1) of the parts that have one (meshes and primitives; DAE scenes keep theirs)."""
        for handle in self.nodes.values():
            if hasattr(handle, "opacity"):
                handle.opacity = float(opacity)


def geometry_corners(robot: Robot, q: np.ndarray) -> np.ndarray:
    """World positions (m) of the corners of every visual part's bounding box at ``q``, ``(8·n, 3)``.

    Frames alone miss the flesh around them (a foot below its ankle frame); the parts' local boxes do not.
    """
    geometry = robot.geometry("visual")
    data = robot.model.createData()
    geometry_data = pin.GeometryData(geometry)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geometry, geometry_data)
    signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float)
    corners = []
    for placement, obj in zip(geometry_data.oMg, geometry.geometryObjects, strict=True):
        obj.geometry.computeLocalAABB()
        lo, hi = np.asarray(obj.geometry.aabb_local.min_), np.asarray(obj.geometry.aabb_local.max_)
        local = lo + signs * (hi - lo)
        corners.append(local @ placement.rotation.T + placement.translation)
    if not corners:
        data_frames = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data_frames, q)
        return np.array([m.translation for m in data_frames.oMf])
    return np.concatenate(corners)


def swept_corners(robot: Robot, q: np.ndarray, samples: Sequence[int], count: int = 40) -> np.ndarray:
    """:func:`geometry_corners` at ``samples`` of the motion ``q`` (T, nq), thinned to at most ``count`` of them.

    The box the robot sweeps: a reaching hand leaves the box of the first posture, and a neighbour laid out
    beside it must stay clear of it.
    """
    chosen = np.unique(np.asarray(samples, dtype=int))
    if chosen.size > count:
        chosen = chosen[np.linspace(0, chosen.size - 1, count).round().astype(int)]
    return np.concatenate([geometry_corners(robot, q[k]) for k in chosen])


def track_extent(points: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (m) of the axis-aligned box around the finite rows of all ``points`` (N, 3)."""
    allpoints = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 3) for p in points])
    allpoints = allpoints[np.all(np.isfinite(allpoints), axis=1)]
    if not len(allpoints):
        return np.zeros(3), np.zeros(3)
    return allpoints.min(axis=0), allpoints.max(axis=0)


def side_by_side_offsets(
    extents: Sequence[tuple[np.ndarray, np.ndarray]], margin: float = 0.3
) -> list[float]:
    """World-y offsets (m) of tracks laid out side by side, the first at 0: each box starts ``margin`` past the
    end of the previous one (along +y, the subjects' left), whatever their widths."""
    offsets, edge = [], None
    for lo, hi in extents:
        offset = 0.0 if edge is None else edge + margin - float(lo[1])
        offsets.append(offset)
        edge = float(hi[1]) + offset
    return offsets


def add_floor(server: viser.ViserServer, lower: np.ndarray, upper: np.ndarray) -> viser.SceneNodeHandle:
    """Floor grid (0.1 m cells, 0.5 m sections) under the box ``lower``-``upper`` (m), twice its size."""
    centre = 0.5 * (lower + upper)
    size = float(np.linalg.norm(upper - lower)) or 1.0
    return server.scene.add_grid(
        "/floor",
        width=max(4.0, 2 * size),
        height=max(4.0, 2 * size),
        cell_size=0.1,
        section_size=0.5,
        position=(centre[0], centre[1], float(lower[2]) - 1e-3),
    )
