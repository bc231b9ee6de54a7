"""The viewer: a Viser server showing motions on one timeline, and :func:`serve`, the call behind ``qpreach view``.

The server listens on ``127.0.0.1`` unless another host is asked for. A busy port is not an error: the next
free one is taken and the change reported. Files that cannot be read are reported on stderr and in the page
(a panel entry and a notification to every browser that connects), and the others are shown; with no
readable file at all the page still serves, with the errors. Every browser connected to one viewer sees the
same timeline (the page says so); cameras are per browser.
"""

from __future__ import annotations

import errno
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import QPReachError, ViewerError, one_line
from .boxes import RotationBoxes
from .camera import PRESETS, CameraPose, Framing, apply_pose, follow, frame_box, preset_direction
from .captured import CaptureOptions, load_capture_track
from .contacts import ContactLines
from .joints import choose_joints, default_joints
from .keyboard import add_keys, keys_markdown
from .navigator import MovementNavigator, formatted
from .obstacles import ObstacleViews, fixed_points
from .overlays import OVERLAYS, TrackOverlays
from .plots import Plots, legend_html
from .recording import FRAME_RATES, check_output, record_video, save_picture, video_instants
from .scene import (
    LAYOUTS,
    OVERLAY_OPACITY,
    RobotView,
    add_floor,
    side_by_side_offsets,
    swept_corners,
    track_color,
    track_extent,
    track_node,
)
from .sequence import SequencePath
from .timeline import SharedTimeline, TimelineControls
from .tracks import Source, Track, load_tracks, number_repeated_names

if TYPE_CHECKING:
    import viser

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
#: Video sizes offered (height, width), pixels.
VIDEO_SIZES = {"320 × 176": (176, 320), "640 × 352": (352, 640), "1280 × 720": (720, 1280)}
#: Most joint plots shown at once.
MAX_JOINT_PLOTS = 8
#: Most hand-over marks on the slider that carry a label (more are drawn unlabelled).
MAX_MARK_LABELS = 6
#: What minimum jerk gives (closed forms, README "Metrics"): the reference of the table's smoothness rows.
MINIMUM_JERK_NOTE = (
    f"*minimum jerk: dimensionless jerk √360 ≈ {np.sqrt(360.0):.0f}, SPARC ≈ −1.40, "
    f"10 ms Δv {100 * 0.01 * (10 / np.sqrt(3.0)) / 1.875:.1f} % over a 1 s reach*"
)


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def check_address(host: str, port: int) -> None:
    """Raise :class:`ViewerError` if the server could never listen on ``host``:``port``.

    A port that is merely busy passes (the server moves on to the next free one); an address that is not
    local, an unknown host name, a port out of range or a privileged port do not, with the reason.
    """
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ViewerError(f"port must be an integer in 0-65535, got {port!r}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise ViewerError(f"cannot listen on host {host!r}: {exc.strerror}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server will
        try:
            probe.bind(address)
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise ViewerError(f"cannot listen on {host}:{port}: {exc.strerror}") from None


def open_server(host: str, port: int, log: Callable[[str], None], command: str) -> viser.ViserServer:
    """A Viser server on ``host``:``port`` (the next free port if it is busy, which ``log`` is told)."""
    import viser

    check_address(host, port)
    server = viser.ViserServer(host=host, port=port, label="qpreach", verbose=False)
    bound = int(server.get_port())
    if port not in (0, bound):
        log(f"qpreach {command}: port {port} is busy; serving on port {bound} instead")
    server.gui.configure_theme(control_width="large", show_share_button=False)
    return server


def url_of(host: str, port: int) -> str:
    """Address of a page (``http://host:port``; an IPv6 host in brackets)."""
    return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"


class Viewer:
    """A running viewer over ``tracks``: robots, overlays, plots and timeline in a Viser page.

    Build it with :func:`serve`. :attr:`index` is the shared instant shown; :meth:`show` moves it (as the
    slider does). :attr:`errors` lists what could not be shown.

    Attributes:
        server: the :class:`viser.ViserServer`.
        host, port: the address it listens on (``port`` is the one actually bound).
        requested_port: the port asked for.
        tracks: the motions shown; :attr:`robots` their robot views (``None`` for marker-only tracks).
        timeline: the shared timeline; :attr:`controls` its widgets (slider, play, ...).
        save_dir: folder where videos and pictures are written.
        exports: the files written by the page's export buttons, in order.
    """

    def __init__(
        self,
        tracks: list[Track],
        errors: list[str],
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        layout: str = "overlaid",
        log: Callable[[str], None] = _stderr,
        joints: str | None = None,
        save_dir: str | os.PathLike[str] = ".",
        notes: Sequence[str] = (),
    ) -> None:
        if layout not in LAYOUTS:
            raise ViewerError(f"unknown layout {layout!r}; valid layouts: {', '.join(LAYOUTS)}")
        self.tracks = tracks
        self.errors = list(errors)
        self.notes = list(notes)
        self.host = host
        self.requested_port = port
        self.save_dir = Path(save_dir)
        self.exports: list[Path] = []
        self._log = log
        self._lock = threading.RLock()
        self._export_lock = threading.Lock()
        self._last_plot = 0.0
        self._following: set[int] = set()
        self._framing = Framing()
        self._typed = ""
        self._presets: dict[int, str] = {}
        self.index = 0
        for message in self.errors:
            log(f"qpreach view: {message}")

        self.server = open_server(host, port, log, "view")
        self.port = int(self.server.get_port())
        try:
            self._build(layout, joints)
        except BaseException:
            self.server.stop()  # no half-built server left listening
            raise

    def _build(self, layout: str, joints: str | None) -> None:
        """Scene, panels and callbacks; the page is usable once this returns."""
        tracks = self.tracks
        self.timeline = SharedTimeline([t.t for t in tracks])
        self.nodes = [self.server.scene.add_frame(track_node(k), show_axes=False) for k in range(len(tracks))]
        self.robots = [self._add_robot(k, track) for k, track in enumerate(tracks)]
        self.overlays = [TrackOverlays(self.server, k, track) for k, track in enumerate(tracks)]
        self.boxes = RotationBoxes(self.server)
        self._build_recorded_scene()
        self._extents = [self._extent(k, track) for k, track in enumerate(tracks)]
        self.floor = None
        self.controls = TimelineControls(
            self.server, self.timeline, self._draw, marks=self._handover_marks(), more=self._readout
        )
        self._build_timeline_notes()
        self.navigator = MovementNavigator(self.server, tracks, self.jump)
        self._build_camera_controls()
        self._build_overlay_controls()
        self._build_metrics()
        self._build_export()
        self._build_problems()  # after the robots, whose geometry may fail to load
        self.server.gui.main_panel.dock_right()
        self.server.gui.main_panel.set_width(420)
        self.plots: Plots | None = None
        if tracks:  # plots in a panel of their own, docked left, so that they are seen beside the scene
            panel = self.server.gui.add_panel()
            with panel.add_tab("Plots"):
                self.server.gui.add_html(f"<div style='font-size:0.85em'>{legend_html(tracks)}</div>")
                self.plots = Plots(self.server, tracks, self.timeline)
            self.joint_input = self.plots.joint_input
            panel.dock_left()
            panel.set_width(440)
            self.plots.whole_toggle.on_update(lambda _: self._toggle_whole())
            self.set_joints(joints if joints is not None else self._default_joints())
            self.joint_input.on_update(lambda event: self._joints_typed(event))
        self.keys = add_keys(
            self.server,
            {
                "play / pause": self.controls.toggle,
                "previous frame": lambda: self.controls.key_step(-1),
                "next frame": lambda: self.controls.key_step(+1),
                "previous movement": lambda: self.navigator.step(-1),
                "next movement": lambda: self.navigator.step(+1),
                "first frame": lambda: self.show(0),
                "last frame": lambda: self.show(len(self.timeline) - 1),
            },
        )
        self.set_layout(layout)
        self.server.on_client_connect(self._greet)
        self.server.on_client_disconnect(lambda client: self._client_left(client))
        self.show(0)

    # -- construction -----------------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """Address of the page (``http://host:port``; an IPv6 host in brackets)."""
        return url_of(self.host, self.port)

    def _build_recorded_scene(self) -> None:
        """What the motions record besides their samples: obstacles, near pairs, the paper's movements."""
        self.obstacles: list[ObstacleViews | None] = []
        self.contacts: list[ContactLines | None] = []
        self.sequences: list[SequencePath | None] = []
        self._contact_samples: list[int | None] = [None] * len(self.tracks)
        for k, track in enumerate(self.tracks):
            base = track_node(k)
            views = (
                ObstacleViews(self.server, f"{base}/obstacles", track.obstacles) if track.obstacles else None
            )
            if views is not None:
                self.errors.extend(f"{track.source}: {problem}" for problem in views.problems)
            self.obstacles.append(views)
            record = track.collision
            self.contacts.append(
                None
                if record is None
                else ContactLines(
                    self.server, f"{base}/contacts", record.min_distance, record.detection_distance
                )
            )
            self.sequences.append(
                SequencePath(self.server, f"{base}/paper", track) if track.paper_movements else None
            )

    def _handover_marks(self) -> list[tuple[int, str]]:
        """Slider marks at every track's hand-over instants."""
        indices = sorted({self.timeline.index_at(float(t)) for track in self.tracks for t in track.handovers})
        label = "hand-over" if len(indices) <= MAX_MARK_LABELS else ""
        return [(index, label) for index in indices]

    def _readout(self, index: int) -> str:
        """The smallest distance at instant ``index`` of every track that records its near pairs."""
        parts = []
        for k, track in enumerate(self.tracks):
            record = track.collision
            if record is None:
                continue
            closest = record.closest(self.timeline.sample(k, index))
            name = f"{track.name}: " if len(self.tracks) > 1 else ""
            if closest is None:
                parts.append(f"{name}no pair within {record.detection_distance * 1e3:.0f} mm")
            else:
                distance, pair = closest
                parts.append(f"{name}smallest distance **{distance * 1e3:.1f} mm** ({pair})")
        return " · ".join(parts)

    def _build_timeline_notes(self) -> None:
        gui = self.server.gui
        with self.controls.folder:
            self.sharing = gui.add_markdown(self._sharing_text(0))
            gui.add_markdown(keys_markdown())

    def _sharing_text(self, clients: int) -> str:
        return (
            f"*One timeline for every browser on this viewer ({clients} connected): "
            "moving it here moves it there; cameras are each browser's own.*"
        )

    def _build_problems(self) -> None:
        gui = self.server.gui
        if not self.tracks:
            gui.add_markdown("**No motion to show**: none of the files could be read.")
        with gui.add_folder("Problems", visible=bool(self.errors)) as self.problems_folder:
            self.problems = gui.add_markdown(self._problems_text())
        if self.notes:
            with gui.add_folder("About the files"):
                gui.add_markdown("\n".join(f"- {n}" for n in self.notes))

    def _problems_text(self) -> str:
        return "\n".join(f"- ⚠ {e}" for e in self.errors)

    def report(self, message: str, client: viser.ClientHandle | None = None) -> None:
        """Tell the user about bad input: stderr, the Problems folder, and a notification in the page(s)."""
        message = one_line(message)
        self.errors.append(message)
        self._log(f"qpreach view: {message}")
        self.problems.content = self._problems_text()
        self.problems_folder.visible = True
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for target in targets:
            target.add_notification("Cannot do that", message, color="red", auto_close_seconds=20.0)

    def _add_robot(self, k: int, track: Track) -> RobotView | None:
        if track.robot is None:
            return None
        tint = track_color(k) if len(self.tracks) > 1 else None
        try:
            return RobotView(self.server, track.robot, f"{track_node(k)}/robot", tint)
        except (QPReachError, ImportError, OSError, ValueError, RuntimeError) as exc:
            message = one_line(
                f"{track.source}: robot {track.robot.name!r} cannot be drawn ({exc}); showing its paths only"
            )
            self.errors.append(message)
            self._log(f"qpreach view: {message}")
            return None

    def _extent(self, k: int, track: Track) -> tuple[np.ndarray, np.ndarray]:
        """The box (m) that track ``k`` sweeps: its hand path, markers, robot geometry and fixed obstacles."""
        points = [track.positions, *track.motion.markers.values(), fixed_points(track.obstacles)]
        if self.robots[k] is not None:
            samples = [s for m in track.movements for s in (m.start, (m.start + m.stop) // 2, m.stop)]
            points.append(swept_corners(track.robot, track.motion.q, [0, *samples]))
        lower, upper = track_extent(points)
        if track.rotations is not None:
            upper = upper + np.array([0.0, 0.0, self.boxes.height])
        return lower, upper

    def _build_camera_controls(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Camera"):
            self.camera_buttons = gui.add_button_group("View", ("¾", "Front", "Side", "Top"))
            self.follow_toggle = gui.add_checkbox("Follow the hand", initial_value=False)
            self.shadow_toggle = gui.add_checkbox(
                "Shadows", initial_value=True, hint="off: faster in software WebGL (a browser without a GPU)"
            )
        self.shadow_toggle.on_update(
            lambda _: self.server.scene.configure_default_lights(cast_shadow=bool(self.shadow_toggle.value))
        )
        names = dict(zip(("¾", "Front", "Side", "Top"), PRESETS, strict=True))

        @self.camera_buttons.on_click
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.set_camera(event.client, names[str(event.target.value)])

        @self.follow_toggle.on_update
        def _(event: viser.GuiEvent) -> None:
            # a shared checkbox: the browser that ticks it follows; the others keep their camera
            if event.client is None:
                return
            if self.follow_toggle.value:
                self._following.add(event.client.client_id)
                self._follow(event.client)
            else:
                self._following.discard(event.client.client_id)

    def _build_overlay_controls(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Overlays"):
            present = {  # a toggle only for what some motion has
                "rotation boxes": any(t.rotations is not None for t in self.tracks),
                "obstacles": any(o is not None for o in self.obstacles),
                "near pairs": any(c is not None for c in self.contacts),
                "paper's movements": any(p is not None for p in self.sequences),
            }
            hints = {
                "near pairs": "a line between the witness points of each pair within the detection distance, "
                "red at d_s to green at d_i, thick where its row binds",
                "paper's movements": "the sequence in black, the movements the paper studies in red",
            }
            self.overlay_toggles = {
                name: gui.add_checkbox(
                    name.capitalize(),
                    initial_value=True,
                    visible=present.get(name, True),
                    hint=hints.get(name),
                )
                for name in OVERLAYS
            }
            names = [t.name for t in self.tracks]
            self.track_choice = gui.add_dropdown(
                "Track", names or ["-"], visible=len(names) > 1, hint="boxes, movements, plot window, follow"
            )
            self.layout = gui.add_dropdown("Layout", LAYOUTS, visible=len(names) > 1)
        for name, toggle in self.overlay_toggles.items():
            toggle.on_update(
                lambda _, name=name: self.set_overlay(name, bool(self.overlay_toggles[name].value))
            )
        self.track_choice.on_update(lambda _: self._track_chosen())
        self.layout.on_update(lambda _: self.set_layout(str(self.layout.value)))

    def _build_metrics(self) -> None:
        with self.server.gui.add_folder("Current movement"):
            self.metrics = self.server.gui.add_markdown("")

    def _build_export(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Export", expand_by_default=False):
            self.export_range = gui.add_dropdown("Range", ("current movement", "whole timeline"))
            self.export_fps = gui.add_dropdown(
                "Frames/s", tuple(str(f) for f in FRAME_RATES), initial_value="30"
            )
            self.export_size = gui.add_dropdown("Size", tuple(VIDEO_SIZES), initial_value="640 × 352")
            self.record_button = gui.add_button("Record video (MP4)", disabled=not self.tracks)
            self.picture_button = gui.add_button("Save picture with plots (PNG)", disabled=not self.tracks)
            self.export_progress = gui.add_progress_bar(0.0, visible=False)
            self.export_status = gui.add_markdown(f"Files go to `{self.save_dir.resolve()}`")

        @self.record_button.on_click
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self._export(event.client, self.record)

        @self.picture_button.on_click
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self._export(event.client, self.save_picture)

    def _greet(self, client: viser.ClientHandle) -> None:
        for message in self.errors:
            client.add_notification("Cannot show a file", message, color="red", auto_close_seconds=None)
        self.sharing.content = self._sharing_text(len(self.server.get_clients()))

        @client.camera.on_update
        def _(camera: viser.CameraHandle) -> None:
            # the first report of a browser's camera gives its canvas shape: frame the scene for it, once
            if client.client_id not in self._presets:
                if camera.image_width > 0 and camera.image_height > 0:
                    self.set_camera(client, "three-quarter")
            else:
                self._framing.reported(client)

    def _client_left(self, client: viser.ClientHandle) -> None:
        self._following.discard(client.client_id)
        self._framing.forget(client)
        self._presets.pop(client.client_id, None)
        self.sharing.content = self._sharing_text(len(self.server.get_clients()))

    # -- state ------------------------------------------------------------------------------------------------
    @property
    def chosen_track(self) -> int:
        """The track whose boxes, movements, plot window and hand the controls follow."""
        names = [t.name for t in self.tracks]
        value = str(self.track_choice.value)
        return names.index(value) if value in names else 0

    def samples(self, index: int | None = None) -> list[int]:
        """Sample of each track shown at shared instant ``index`` (default: the one shown)."""
        index = self.index if index is None else index
        return [self.timeline.sample(k, index) for k in range(len(self.tracks))]

    def movements(self, index: int | None = None) -> list[int]:
        """Current movement of each track at shared instant ``index`` (default: the one shown)."""
        return [t.movement_index(s) for t, s in zip(self.tracks, self.samples(index), strict=True)]

    def show(self, index: int, force: bool = False) -> None:
        """Show shared instant ``index`` (clamped): move the slider, pose the robots, redraw overlays and plots."""
        index = min(max(int(index), 0), len(self.timeline) - 1)
        if int(self.controls.slider.value) != index:
            self.controls.seek(index)  # the slider's callback draws
        else:
            self._draw(index, force=True)

    def jump(self, track: int, movement: int) -> None:
        """Show the first sample of movement ``movement`` of track ``track`` (the plots' window follows)."""
        self.controls.playback.pause()
        view = self.tracks[track].movements[movement]
        self.show(self.timeline.index_at(view.t_start))
        self.controls.paused()

    def pose_scene(self, index: int) -> None:
        """Pose the scene alone (robots, overlays, boxes, cameras that follow) at shared instant ``index``:
        what a video frame needs; the panels are left as they are."""
        with self._lock, self.server.atomic():
            self._pose_scene(min(max(int(index), 0), len(self.timeline) - 1))

    def _pose_scene(self, index: int) -> tuple[list[int], list[int]]:
        samples = self.samples(index)
        movements = self.movements(index)
        for robot, track, sample in zip(self.robots, self.tracks, samples, strict=True):
            if robot is not None:
                robot.display(track.motion.q[sample])
        for overlay, sample, movement in zip(self.overlays, samples, movements, strict=True):
            overlay.update(sample, movement)
        for k, sample in enumerate(samples):
            self._pose_recorded(k, sample)
        if self.tracks:
            k = self.chosen_track
            self.boxes.show(k, self.tracks[k], movements[k], top=float(self._extents[k][1][2]))
            for client in self._following_clients():
                self._follow(client, samples[k])
        return samples, movements

    def _pose_recorded(self, k: int, sample: int) -> None:
        """Held obstacles and near pairs of track ``k`` at ``sample`` (nothing sent for an unchanged sample)."""
        if self._contact_samples[k] == sample:
            return
        self._contact_samples[k] = sample
        track, views, lines = self.tracks[k], self.obstacles[k], self.contacts[k]
        if views is not None and views.held:
            motion = track.motion

            def pose(frame: str) -> np.ndarray:
                world = np.eye(4)
                world[:3, :3] = motion.rotations(frame)[sample]
                world[:3, 3] = motion.positions(frame)[sample]
                return world

            views.update(pose)
        if lines is not None and track.collision is not None:
            lines.show(track.collision.rows(sample))

    def _draw(self, index: int, force: bool = False) -> None:
        with self._lock, self.server.atomic():
            index = min(max(int(index), 0), len(self.timeline) - 1)
            _, movements = self._pose_scene(index)
            if self.tracks:
                k = self.chosen_track
                self.navigator.show(movements[k])
                description = self._describe(movements)
                if self.metrics.content != description:  # the page re-renders markdown it is sent
                    self.metrics.content = description
            now = time.monotonic()
            playing = self.controls.playback.playing
            if self.plots is not None and (
                force or not playing or now - self._last_plot >= self.plots.period()
            ):
                self.plots.update(index, movements)
                self._last_plot = now
            self.index = index  # last: what is drawn is complete

    def _describe(self, movements: list[int]) -> str:
        """The table of the current movement of every track: one column per track."""
        columns = []
        for track, m in zip(self.tracks, movements, strict=True):
            view = track.movements[m]
            errors = []
            if view.final_position_error is not None:
                errors.append(f"{view.final_position_error * 1e3:.2f} mm")
            if view.final_orientation_error is not None:
                errors.append(f"{np.degrees(view.final_orientation_error):.2f}°")
            final = " / ".join(errors) or "–"
            if not view.reached:
                final += " (not reached)"
            values = formatted(view)
            columns.append(
                {
                    "movement": f"{view.label} ({m + 1}/{len(track.movements)})",
                    "paper": "–" if view.paper is None else f"**{view.paper}**",
                    "LI %": values["LI"],
                    "dr_max": values["dr_max"],
                    "dimensionless jerk": values["DLJ"],
                    "SPARC": values["SPARC"],
                    "10 ms Δv %": values["Δv"],
                    "duration": f"{view.duration:.2f} s",
                    "final error": final,
                }
            )
        if not any(t.paper_movements for t in self.tracks):  # the row only when a motion names some
            for column in columns:
                column.pop("paper")
        rows = [
            "| | " + " | ".join(track.name for track in self.tracks) + " |",
            "|---|" + "---|" * len(self.tracks),
        ]
        for key in columns[0]:
            rows.append(f"| {key} | " + " | ".join(column[key] for column in columns) + " |")
        rows.append("")
        rows.append(MINIMUM_JERK_NOTE)
        return "\n".join(rows)

    def set_overlay(self, name: str, shown: bool) -> None:
        """Show or hide one of :data:`~qpreach.viewer.overlays.OVERLAYS` for every track."""
        with self._lock:
            if name == "rotation boxes":
                self.boxes.set_visible(shown)
            drawn = {
                "obstacles": self.obstacles,
                "near pairs": self.contacts,
                "paper's movements": self.sequences,
            }
            if name in drawn:
                for views in drawn[name]:
                    if views is not None:
                        views.set_shown(shown)
                return
            for overlay in self.overlays:
                overlay.set_shown(name, shown)

    def _track_chosen(self) -> None:
        k = self.chosen_track
        self.navigator.set_track(k)
        if self.plots is not None:
            self.plots.track = k
        self._draw(self.index, force=True)

    # -- layout and cameras -----------------------------------------------------------------------------------
    def offsets(self, layout: str | None = None) -> list[float]:
        """World-y offset (m) of each track in ``layout`` (default: the current one)."""
        layout = str(self.layout.value) if layout is None else layout
        if layout == "overlaid":
            return [0.0] * len(self.tracks)
        return side_by_side_offsets(self._extents)

    def scene_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners (m, world) of everything shown in the current layout."""
        if not self.tracks:
            return np.array([-0.5, -0.5, 0.0]), np.array([0.5, 0.5, 1.0])
        shifted = [
            np.stack([lo, hi]) + np.array([0.0, dy, 0.0])
            for (lo, hi), dy in zip(self._extents, self.offsets(), strict=True)
        ]
        return track_extent(shifted)

    def set_layout(self, layout: str) -> None:
        """``"overlaid"`` (every track at the origin) or ``"side by side"`` (offset along world y, each clear of
        the box its neighbour sweeps); every browser's camera is reframed so that every robot is in view."""
        if layout not in LAYOUTS:
            raise ViewerError(f"unknown layout {layout!r}; valid layouts: {', '.join(LAYOUTS)}")
        with self._lock:
            if self.layout.value != layout:
                self.layout.value = layout  # its callback comes back here
                return
            for k, offset in enumerate(self.offsets(layout)):
                self.nodes[k].position = (0.0, offset, 0.0)
                robot = self.robots[k]
                if robot is not None and k > 0:
                    robot.set_opacity(OVERLAY_OPACITY if layout == "overlaid" else 1.0)
            lower, upper = self.scene_box()
            if self.floor is not None:
                self.floor.remove()
            self.floor = add_floor(self.server, lower, upper)
            pose = frame_box(lower, upper, preset_direction("three-quarter"), fov=np.radians(75), aspect=1.0)
            apply_pose(self.server.initial_camera, pose)
            for client in self.server.get_clients().values():
                self.set_camera(client, self._presets.get(client.client_id, "three-quarter"))

    def set_camera(self, client: viser.ClientHandle, preset: str) -> None:
        """Frame the whole scene from preset ``preset`` (:data:`~qpreach.viewer.camera.PRESETS`) in ``client``."""
        direction = preset_direction(preset)
        self._presets[client.client_id] = preset
        camera = client.camera
        ready = camera.update_timestamp != 0.0 and camera.image_height > 0  # the browser told its canvas size
        fov = float(camera.fov) if ready and camera.fov > 0 else np.radians(75)
        aspect = float(camera.aspect) if ready and camera.aspect > 0 else 1.0
        lower, upper = self.scene_box()
        self._framing.request(client, frame_box(lower, upper, direction, fov, aspect))
        if client.client_id in self._following:
            self._follow(client)

    def look(self, client: viser.ClientHandle, position: Sequence[float], look_at: Sequence[float]) -> None:
        """Move ``client``'s camera to ``position``, looking at ``look_at`` (m, world; z up), as the presets do:
        the pose is sent again until the browser reports it."""
        pose = CameraPose(np.asarray(position, float), np.asarray(look_at, float), np.array([0.0, 0.0, 1.0]))
        self._framing.request(client, pose)

    def hand_position(self, sample: int | None = None) -> np.ndarray:
        """World position (m) of the chosen track's hand at ``sample`` (default: the one shown), layout included."""
        k = self.chosen_track
        sample = self.samples()[k] if sample is None else sample
        return self.tracks[k].positions[sample] + np.array([0.0, self.offsets()[k], 0.0])

    def _following_clients(self) -> list[viser.ClientHandle]:
        clients = self.server.get_clients()
        return [clients[c] for c in self._following if c in clients]

    def _follow(self, client: viser.ClientHandle, sample: int | None = None) -> None:
        if not self.tracks or client.camera.update_timestamp == 0.0:
            return
        point = self.hand_position(sample)
        if np.all(np.isfinite(point)):
            follow(client.camera, point)

    # -- plots ------------------------------------------------------------------------------------------------
    def _toggle_whole(self) -> None:
        assert self.plots is not None
        self.plots.whole = bool(self.plots.whole_toggle.value)
        self._draw(self.index, force=True)

    def _default_joints(self) -> str:
        assert self.plots is not None
        for k, track in enumerate(self.tracks):
            if self.plots.angle_joints[k]:
                return ", ".join(default_joints(track.motion, self.plots.angle_joints[k]))
        return ""

    def set_joints(self, text: str, client: viser.ClientHandle | None = None) -> list[str]:
        """Plot the joints named in ``text`` (names or patterns); bad names are reported, the plots kept."""
        if self.plots is None:
            return []
        try:
            names = choose_joints(text, self.plots.available_joints)
        except QPReachError as exc:
            self.report(f"joint plots: {exc}", client)
            return self.plots.joints
        if len(names) > MAX_JOINT_PLOTS:
            self.report(
                f"joint plots: {len(names)} joints match {text!r}; showing the first {MAX_JOINT_PLOTS}"
            )
            names = names[:MAX_JOINT_PLOTS]
        with self._lock:
            self.plots.set_joints(names)
            if self.joint_input.value != ", ".join(names):
                self._typed = ", ".join(names)
                self.joint_input.value = self._typed
            self._draw(self.index, force=True)
        return names

    def _joints_typed(self, event: viser.GuiEvent) -> None:
        text = str(self.joint_input.value)
        if text != self._typed:
            self.set_joints(text, event.client)

    # -- export -----------------------------------------------------------------------------------------------
    def _export_name(self, suffix: str) -> Path:
        stem = self.tracks[self.chosen_track].name.replace(" ", "_").replace("/", "_")
        return self.save_dir / f"{stem}-{datetime.now().strftime('%Y%m%d-%H%M%S-%f')}{suffix}"

    def _export(self, client: viser.ClientHandle, action: Callable[..., Path]) -> None:
        if not self._export_lock.acquire(blocking=False):
            client.add_notification("Busy", "an export is running", color="yellow", auto_close_seconds=5.0)
            return
        try:
            path = action(client)
        except QPReachError as exc:
            self.report(f"export: {exc}", client)
        else:
            self.export_status.content = f"Wrote `{path}`"
            client.send_file_download(path.name, path.read_bytes())
        finally:
            self._export_lock.release()

    def record(
        self,
        client: viser.ClientHandle,
        path: str | os.PathLike[str] | None = None,
        whole: bool | None = None,
        fps: float | None = None,
        size: tuple[int, int] | None = None,
    ) -> Path:
        """Render playback of the current movement (or the whole timeline) in ``client`` to an MP4.

        Defaults come from the Export folder of the page: range, frames per second, size; the speed is the
        timeline's. The file goes to :attr:`save_dir` unless ``path`` is given. The instant shown before
        recording is shown again after.
        """
        path = check_output(path or self._export_name(".mp4"))
        whole = str(self.export_range.value) == "whole timeline" if whole is None else whole
        fps = float(self.export_fps.value) if fps is None else float(fps)
        size = VIDEO_SIZES[str(self.export_size.value)] if size is None else size
        self.controls.playback.pause()
        before = self.index
        first, last = (0, len(self.timeline) - 1) if whole else self._movement_window()
        instants = video_instants(self.timeline, first, last, fps, self.controls.playback.speed)
        self.export_progress.visible = True
        try:
            written = record_video(
                client,
                self.pose_scene,
                instants,
                path,
                fps,
                size,
                progress=lambda done, count: setattr(self.export_progress, "value", 100.0 * done / count),
            )
        finally:
            self.export_progress.visible = False
            self.show(before)
            self.controls.paused()
        self.exports.append(written)
        return written

    def save_picture(
        self,
        client: viser.ClientHandle,
        path: str | os.PathLike[str] | None = None,
        size: tuple[int, int] | None = None,
    ) -> Path:
        """The scene as ``client`` renders it, beside the plots of the instant shown, as a PNG."""
        path = check_output(path or self._export_name(".png"))
        camera = client.camera
        if size is None:
            ready = camera.update_timestamp != 0.0 and camera.image_height > 0
            size = (int(camera.image_height), int(camera.image_width)) if ready else (720, 960)
        title = " · ".join(
            f"{t.name}: {t.movements[m].label}" for t, m in zip(self.tracks, self.movements(), strict=True)
        )
        title += f" · t = {self.timeline.times[self.index]:.3f} s"
        written = save_picture(client, self.plots, path, size, title)
        self.exports.append(written)
        return written

    def _movement_window(self) -> tuple[int, int]:
        if self.plots is not None:
            return self.plots.window_for(self.movements())
        return 0, len(self.timeline) - 1

    # -- life cycle -------------------------------------------------------------------------------------------
    def wait(self) -> None:
        """Serve until interrupted (Ctrl-C raises :class:`KeyboardInterrupt` here)."""
        while True:
            time.sleep(0.5)

    def stop(self) -> None:
        """Stop playback and the server."""
        self.controls.close()
        self.server.stop()


def serve(
    sources: Source | Iterable[Source],
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    block: bool = True,
    layout: str = "overlaid",
    log: Callable[[str], None] = _stderr,
    frame: str | None = None,
    captures: Iterable[str | os.PathLike[str]] = (),
    capture_options: CaptureOptions | None = None,
    joints: str | None = None,
    save_dir: str | os.PathLike[str] = ".",
    keep_going: bool = True,
) -> Viewer:
    """Serve a Viser page over motion files (or :class:`~qpreach.motion.Motion` objects) on one timeline.

    Args:
        sources: ``.npz`` motion files and/or motions; unreadable ones are reported and skipped.
        host: address to listen on; ``127.0.0.1`` (this machine only) unless asked otherwise.
        port: TCP port; if busy, the next free port is used (and :attr:`Viewer.port` says which).
        block: serve until Ctrl-C, then stop the server (``KeyboardInterrupt`` propagates).
        layout: ``"overlaid"`` or ``"side by side"``.
        log: where messages for the user go (default: stderr).
        frame: the hand frame (or marker) to draw and measure; a motion without it shows its default.
        captures: capture files (CSV/TSV/TXT, TRC, C3D) shown beside the motions (:mod:`.captured`).
        capture_options: how the captures are chosen, aligned and placed (default: :class:`CaptureOptions`).
        joints: joints to plot (names or patterns, comma-separated); default: the most bound-active ones.
        save_dir: folder of the videos and pictures the page exports.
        keep_going: serve what can be read and report the rest in the page; ``False``: a file that cannot be
            read is a :class:`ViewerError` before the server starts (``qpreach view`` without ``--keep-going``).

    Raises:
        ViewerError: the server cannot listen on ``host``:``port`` (not a local address, privileged port), or
            a file cannot be read and ``keep_going`` is false.
    """
    captures = list(captures)
    tracks, errors = load_tracks(sources, frame=frame)
    given = len(tracks) + len(errors) + len(captures)
    reference = next((t for t in tracks if t.robot is not None), None)
    notes: list[str] = []
    problems: list[str] = []
    for capture in captures:
        try:
            loaded = load_capture_track(capture, capture_options or CaptureOptions(), reference)
        except QPReachError as exc:
            errors.append(one_line(f"{capture}: {exc}"))
            continue
        tracks.append(loaded.track)
        notes.extend(f"{capture}: {note}" for note in loaded.notes)
        problems.extend(one_line(f"{capture}: {problem}") for problem in loaded.problems)
    if errors and not keep_going:
        unread = f"{len(errors)} of {given} file(s) cannot be shown: " if given > 1 else ""
        raise ViewerError(f"{unread}{'; '.join(errors)} (--keep-going serves the others)")
    errors.extend(problems)  # shown in the page, not a reason to stop
    number_repeated_names(tracks)
    viewer = Viewer(
        tracks,
        errors,
        host=host,
        port=port,
        layout=layout,
        log=log,
        joints=joints,
        save_dir=save_dir,
        notes=notes,
    )
    if block:
        try:
            viewer.wait()
        finally:
            viewer.stop()
    return viewer
