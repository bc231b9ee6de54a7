"""Rotation boxes (paper Figs. 4, 7, 9, 11, 13): the hand's orientation at regularly spaced instants.

Two rows of boxes, time running from left to right (world +y): on top the orientation of the motion at
``count`` regularly spaced instants of a movement, below the orientation the SO(3) geodesic gives at the
same instants, ``R(t) = exp3(s(τ) ω) R₀`` with ``ω = log3(R₁ R₀ᵀ)`` from the movement's first to its last
orientation and the minimum-jerk law ``s(τ)`` of eq. (2), ``τ = (t − t₀)/T``: the reference a reach follows.
Where the rows differ, the motion left the geodesic (``dr_max`` measures by how much).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from ..timelaw import minimum_jerk

if TYPE_CHECKING:
    import viser

    from .tracks import MovementView, Track

#: Box size (m) along the hand frame's x, y, z: three different lengths, so that every orientation shows.
BOX_SIZE = (0.08, 0.05, 0.018)
MOTION_COLOR = (236, 236, 236)  # the paper's white boxes
GEODESIC_COLOR = (255, 140, 0)  # and its orange ones


class BoxRows(NamedTuple):
    """Orientations of the motion and of the geodesic at the same sample times ``times`` (s)."""

    times: np.ndarray
    motion: np.ndarray
    geodesic: np.ndarray


def box_rows(times: np.ndarray, rotations: np.ndarray, movement: MovementView, count: int = 7) -> BoxRows:
    """The ``count`` instants of ``movement`` (nearest samples to a regular grid), motion and geodesic there.

    Args:
        times: sample times ``(T,)`` (s) of the motion.
        rotations: hand orientations ``(T, 3, 3)`` (world).
        movement: the movement whose moving part (``start`` … ``stop``) is shown.
        count: number of boxes per row (≥ 2).
    """
    start, stop = movement.start, movement.stop
    grid = np.linspace(times[start], times[stop], max(int(count), 2))
    samples = np.clip(np.searchsorted(times, grid), start, stop)
    earlier = np.clip(samples - 1, start, stop)
    samples = np.where(np.abs(times[earlier] - grid) < np.abs(times[samples] - grid), earlier, samples)
    duration = max(float(times[stop] - times[start]), 1e-12)
    s = np.asarray(minimum_jerk((times[samples] - times[start]) / duration))
    r0 = rotations[start]
    omega = pin.log3(rotations[stop] @ r0.T)
    geodesic = np.array([pin.exp3(sk * omega) @ r0 for sk in s])
    return BoxRows(times[samples], rotations[samples], geodesic)


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    return pin.Quaternion(rotation).coeffs()[[3, 0, 1, 2]]


class RotationBoxes:
    """The two rows of boxes of one track's current movement, drawn above its hand path.

    Args:
        server: the Viser server.
        count: boxes per row.
        spacing: distance (m) between neighbouring boxes of a row, and between the rows.
    """

    def __init__(self, server: viser.ViserServer, count: int = 7, spacing: float = 0.12) -> None:
        self.server = server
        self.count = count
        self.spacing = spacing
        self.visible = True
        self.key: tuple[int, int] | None = None
        self.rows: BoxRows | None = None
        self._handles: list[viser.SceneNodeHandle] = []

    def show(self, track_index: int, track: Track, movement_index: int, top: float) -> None:
        """Draw the rows of ``track``'s movement ``movement_index`` above height ``top`` (m).

        The rows stand above the hand path's centre, clear of the robot (``top``: its highest point); they
        are redrawn only when the track or the movement changes.
        """
        if track.rotations is None or self.key == (track_index, movement_index):
            return
        self.clear()
        self.key = (track_index, movement_index)
        movement = track.movements[movement_index]
        self.rows = box_rows(track.t, track.rotations, movement, self.count)
        path = track.positions[movement.start : movement.settle + 1]
        top = max(top, float(path[:, 2].max())) + 1.5 * self.spacing
        centre = path.mean(axis=0)
        offsets = (np.arange(self.count) - 0.5 * (self.count - 1)) * self.spacing
        base = f"/tracks/{track_index}/boxes"
        scene = self.server.scene
        for row, rotations, color, z in (
            ("motion", self.rows.motion, MOTION_COLOR, top + self.spacing),
            ("geodesic", self.rows.geodesic, GEODESIC_COLOR, top),
        ):
            for j, rotation in enumerate(rotations):
                position = (float(centre[0]), float(centre[1] + offsets[j]), z)
                node = f"{base}/{row}/{j}"
                frame = scene.add_frame(
                    node, wxyz=_wxyz(rotation), position=position, axes_length=0.055, axes_radius=0.0035
                )
                # no shadow: the rows float above the scene, a blob under them would read as an object
                box = scene.add_box(
                    f"{node}/box", color=color, dimensions=BOX_SIZE, cast_shadow=False, receive_shadow=False
                )
                self._handles += [frame, box]
            label = scene.add_label(
                f"{base}/{row}_label",
                row,
                position=(float(centre[0]), float(centre[1] + offsets[0] - 0.6 * self.spacing), z),
                font_screen_scale=0.8,
                anchor="center-right",
            )
            self._handles.append(label)
        self.set_visible(self.visible)

    @property
    def height(self) -> float:
        """Height (m) the rows take above the robot's highest point."""
        return 3.0 * self.spacing

    def set_visible(self, visible: bool) -> None:
        self.visible = bool(visible)
        for handle in self._handles:
            handle.visible = self.visible

    def clear(self) -> None:
        for handle in reversed(self._handles):  # children before their parent frames
            handle.remove()
        self._handles = []
        self.key = None
