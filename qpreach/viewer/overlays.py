"""Overlays of one track: hand path of the current movement, its chord, current target and goal frames, markers.

The path is the polyline of the hand positions (m, world) from the start of the current movement to the
sample shown — at most :data:`TRAIL` seconds of it, so that a motion of hundreds of reaches sends a few
kilobytes per update instead of its whole history, and nothing is sent while the sample does not change. The
chord is the straight segment from the hand's position at the start of the current movement to its goal (the
straight line a reach follows, whose largest distance to the path, over its length, is the linearity index).
The target frame is the task target recorded at the sample shown (the point of the geodesic reference the
step was aiming at); the goal frame is where the current movement ends. Captured tracks also show every
marker at the sample shown (those hidden at that instant are left out).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .scene import track_color, track_node

if TYPE_CHECKING:
    import viser

    from .tracks import Track

#: Overlay names, in the order of their toggles in the page (the last four are drawn by :mod:`.boxes`,
#: :mod:`.obstacles`, :mod:`.contacts` and :mod:`.sequence`).
OVERLAYS = ("hand path", "chord", "targets", "rotation boxes", "obstacles", "near pairs", "paper's movements")
CHORD_COLOR = (60, 60, 60)
#: Longest stretch (s) of hand path drawn behind the hand.
TRAIL = 10.0
#: Radius (m) of the captured markers.
MARKER_RADIUS = 0.012


def _wxyz(homogeneous: np.ndarray) -> tuple[float, ...]:
    return tuple(pin.Quaternion(homogeneous[:3, :3]).coeffs()[[3, 0, 1, 2]])


def path_segments(positions: np.ndarray, sample: int, first: int = 0) -> np.ndarray:
    """Segments ``(max(sample − first, 1), 2, 3)`` of the polyline through ``positions[first : sample + 1]`` (m).

    Samples where the position is unknown (NaN: a hidden marker) break the line. With fewer than two
    points the path is one zero-length segment (Viser draws no empty line set).
    """
    first = min(max(first, 0), max(sample, 0))
    points = positions[first : max(sample, 0) + 1]
    if len(points) < 2:
        points = np.repeat(positions[first : first + 1], 2, axis=0)
    segments = np.stack([points[:-1], points[1:]], axis=1)
    finite = np.all(np.isfinite(segments), axis=(1, 2))
    if not finite.all():
        segments = segments[finite] if finite.any() else np.zeros((1, 2, 3))
    return segments.astype(np.float32)


def path_start(track: Track, sample: int, movement: int) -> int:
    """First sample of the path drawn at ``sample``: the movement's start, at most :data:`TRAIL` s back."""
    t = track.t
    trail = int(np.searchsorted(t, t[sample] - TRAIL, side="left"))
    return max(track.movements[movement].start, trail)


class TrackOverlays:
    """Path, chord, target, goal (and markers) of one track, children of its scene node ``/tracks/<k>``."""

    def __init__(self, server: viser.ViserServer, index: int, track: Track) -> None:
        self.track = track
        self.movement: int | None = None
        self.sample: int | None = None
        scene = server.scene
        base = track_node(index)
        color = track_color(index)
        self.path = scene.add_line_segments(
            f"{base}/path", path_segments(track.positions, 0), colors=color, thickness=0.006
        )
        self.markers = None
        if track.captured:
            self.markers = scene.add_point_cloud(
                f"{base}/markers",
                self._marker_points(0),
                colors=color,
                point_size=2 * MARKER_RADIUS,
                point_shape="circle",
                precision="float32",  # float16 would round a marker at 1 m by half a millimetre
            )
        self.chord = scene.add_line_segments(
            f"{base}/chord", np.zeros((1, 2, 3), np.float32), colors=CHORD_COLOR, thickness=0.003
        )
        self.chord_ends = [
            scene.add_icosphere(f"{base}/chord_{end}", radius=0.012, color=color) for end in ("start", "goal")
        ]
        targets = track.motion.targets.get(track.frame)
        self.targets = None if targets is None else np.asarray(targets)
        self.target = scene.add_frame(
            f"{base}/target", axes_length=0.06, axes_radius=0.004, visible=self.targets is not None
        )
        self.goal = scene.add_frame(f"{base}/goal", axes_length=0.1, axes_radius=0.005, visible=False)
        self.shown = dict.fromkeys(OVERLAYS, True)

    def _marker_points(self, sample: int) -> np.ndarray:
        points = np.array([values[sample] for values in self.track.motion.markers.values()], dtype=np.float32)
        points = points[np.all(np.isfinite(points), axis=1)]
        return points if len(points) else np.zeros((1, 3), np.float32)

    def update(self, sample: int, movement: int) -> None:
        """Draw the overlays at ``sample`` of the track, whose movement ``movement`` is current.

        Nothing is sent when neither the sample nor the movement changed.
        """
        if sample == self.sample and movement == self.movement:
            return
        self.sample = sample
        first = path_start(self.track, sample, movement)
        self.path.points = path_segments(self.track.positions, sample, first)
        if self.markers is not None:
            self.markers.points = self._marker_points(sample)
        if self.targets is not None:
            self.target.position = tuple(self.targets[sample, :3, 3])
            self.target.wxyz = _wxyz(self.targets[sample])
        if movement != self.movement:
            self.movement = movement
            view = self.track.movements[movement]
            self.chord.points = view.chord[None].astype(np.float32)
            for sphere, point in zip(self.chord_ends, view.chord, strict=True):
                sphere.position = tuple(point)
            if view.goal is not None:
                self.goal.position = tuple(view.goal[:3, 3])
                self.goal.wxyz = _wxyz(view.goal)
            self._apply()

    def set_shown(self, overlay: str, shown: bool) -> None:
        """Show or hide one of :data:`OVERLAYS` (the path, chord and targets are drawn here)."""
        self.shown[overlay] = bool(shown)
        self._apply()

    def _apply(self) -> None:
        self.path.visible = self.shown["hand path"]
        self.chord.visible = self.shown["chord"]
        for sphere in self.chord_ends:
            sphere.visible = self.shown["chord"]
        has_goal = self.movement is not None and self.track.movements[self.movement].goal is not None
        self.target.visible = self.shown["targets"] and self.targets is not None
        self.goal.visible = self.shown["targets"] and has_goal
