"""Camera presets: front, side, top and three-quarter views framing every robot, and "follow the hand".

A preset is a viewing direction ``u`` (unit, from the scene towards the camera, world frame: x forward, y to
the subjects' left, z up). :func:`frame_box` puts the camera on the line ``c + D u`` through the centre ``c``
of the scene's box at the smallest distance ``D`` at which every corner of the box is inside the view, with a
margin: for a corner ``p`` with coordinates ``(x, y, z) = ((p − c)·r, (p − c)·w, (p − c)·u)`` in the camera's
right / up / back axes, ``|x| ≤ (D − z) tan(φ_h/2)`` and ``|y| ≤ (D − z) tan(φ_v/2)``, ``φ_v`` the vertical
field of view and ``tan(φ_h/2) = aspect · tan(φ_v/2)``.

Each browser has its own camera: a preset applies to the browser that asks for it, and following the hand is
a per-browser mode that keeps the camera's offset from the hand (so orbiting and zooming still work) while
the look-at point moves with it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..exceptions import UnknownNameError

if TYPE_CHECKING:
    import viser

#: preset -> viewing direction (from the scene towards the camera); "top" is tilted 3° so that the view has
#: an up direction (forward, +x, at the top of the picture).
PRESETS: dict[str, tuple[float, float, float]] = {
    "three-quarter": (1.0, -0.75, 0.45),
    "front": (1.0, 0.0, 0.0),
    "side": (0.0, -1.0, 0.0),
    "top": (-0.05, 0.0, 1.0),
}
UP = np.array([0.0, 0.0, 1.0])
#: share of the half-width and half-height of the picture that the box may take
FILL = 0.9


class CameraPose(NamedTuple):
    """Where a camera stands (m, world), the point it looks at, and its up direction."""

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray


def preset_direction(name: str) -> np.ndarray:
    """Unit viewing direction of preset ``name``; :class:`UnknownNameError` lists the presets."""
    if name not in PRESETS:
        raise UnknownNameError("camera preset", name, PRESETS)
    direction = np.asarray(PRESETS[name], dtype=float)
    return direction / np.linalg.norm(direction)


def box_corners(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The 8 corners ``(8, 3)`` of the axis-aligned box ``lower``-``upper``."""
    signs = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=float)
    return lower + signs * (np.asarray(upper) - lower)


def frame_box(
    lower: np.ndarray, upper: np.ndarray, direction: np.ndarray, fov: float, aspect: float
) -> CameraPose:
    """The camera on ``centre + D·direction`` closest to the box that still sees all of it (module docstring).

    Args:
        lower, upper: corners (m) of the box to frame.
        direction: unit vector from the box centre towards the camera.
        fov: vertical field of view (rad).
        aspect: width / height of the picture.
    """
    centre = 0.5 * (np.asarray(lower, dtype=float) + np.asarray(upper, dtype=float))
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    w = UP - (UP @ u) * u
    w /= np.linalg.norm(w)
    r = np.cross(w, u)
    tan_v = FILL * np.tan(0.5 * fov)
    tan_h = aspect * np.tan(0.5 * fov) * FILL
    offsets = box_corners(lower, upper) - centre
    x, y, z = offsets @ r, offsets @ w, offsets @ u
    distance = float(np.max(np.maximum(z + np.abs(x) / tan_h, z + np.abs(y) / tan_v)))
    distance = max(distance, float(np.max(z)) + 0.05, 0.1)  # in front of the nearest corner
    return CameraPose(centre + distance * u, centre, UP.copy())


def apply_pose(camera: viser.CameraHandle | viser.InitialCameraConfig, pose: CameraPose) -> None:
    """Move a browser's camera (or the initial camera of new browsers) to ``pose``.

    Viser's camera moves its look-at point with its position: the position is set first, then the look-at.
    """
    up = tuple(float(v) for v in pose.up)
    if hasattr(camera, "up_direction"):
        camera.up_direction = up
    else:
        camera.up = up
    camera.position = tuple(float(v) for v in pose.position)
    camera.look_at = tuple(float(v) for v in pose.look_at)


def follow(camera: viser.CameraHandle, point: np.ndarray) -> None:
    """Look at ``point`` (m, world) from the camera's current offset to its look-at point."""
    offset = np.asarray(camera.position) - np.asarray(camera.look_at)
    target = np.asarray(point, dtype=float)
    camera.position = tuple(float(v) for v in target + offset)
    camera.look_at = tuple(float(v) for v in target)


class Framing:
    """Moves browsers' cameras to poses, and again until each browser reports it got there.

    A browser that has just connected may still apply its initial camera after a pose was sent to it (the
    two race); every camera report from it re-sends the pose it has not reached yet, at most
    :attr:`attempts` times, and never once it reached it (from then on the user's orbiting is left alone).
    """

    def __init__(self, attempts: int = 20, tolerance: float = 1e-3) -> None:
        self.attempts = attempts
        self.tolerance = tolerance
        self._pending: dict[int, tuple[CameraPose, int]] = {}

    def request(self, client: viser.ClientHandle, pose: CameraPose) -> None:
        """Send ``pose`` to ``client`` now, and again on its camera reports until it is there."""
        self._pending[client.client_id] = (pose, 0)
        with client.atomic():
            apply_pose(client.camera, pose)

    def reported(self, client: viser.ClientHandle) -> None:
        """``client`` reported its camera (call from its ``camera.on_update``)."""
        pending = self._pending.get(client.client_id)
        if pending is None:
            return
        pose, tries = pending
        camera = client.camera
        arrived = np.allclose(camera.position, pose.position, atol=self.tolerance) and np.allclose(
            camera.look_at, pose.look_at, atol=self.tolerance
        )
        if arrived or tries >= self.attempts:
            del self._pending[client.client_id]
            return
        self._pending[client.client_id] = (pose, tries + 1)
        with client.atomic():  # the camera's state is the browser's report: its setters send the difference
            apply_pose(camera, pose)

    def forget(self, client: viser.ClientHandle) -> None:
        self._pending.pop(client.client_id, None)
