"""Side-panel plots (uPlot), with a cursor at the instant shown.

- hand speed (m/s) against the minimum-jerk profile of the current movement,
  ``v(t) = (L/T) · ds/dτ``, ``ds/dτ = 30τ²(1 − τ)²`` (eq. 2), ``L`` the chord to the goal, ``T`` the duration;
- hand angular speed (rad/s) against the same law for the rotation, ``(θ/T) · ds/dτ``, ``θ`` the angle from
  the first to the last orientation of the movement (paper section III.A), for tasks that drive the
  orientation;
- the singular values σᵢ of ``J L⁻ᵀ`` at each step with the filter threshold ε (``meta["ik"]["filter"]``);
- the damping αᵢ the filter gave each singular direction;
- the smallest distance (mm) of the pairs within detection distance at each step, with the minimum distance
  ``d_s`` and the detection distance ``d_i`` (motions made with collision avoidance, :mod:`.contacts`; the
  curve breaks where no pair is within ``d_i``);
- one plot per chosen joint: its angle (°) with its position limits and the samples where it sat on a bound
  of the QP (:mod:`.joints`).

The hand-over instants of a motion (``meta["handovers"]``: where the filter let a held direction go and the
rest of the reach was re-planned) are dotted vertical lines on the speed and σ plots.

Each plot covers the current movement of the chosen track (from its start to the end of its settling), or
the whole timeline. Motions share the time axis of the :class:`~qpreach.viewer.timeline.SharedTimeline`;
each one is drawn in its track colour (σ₁, σ₂, … in lighter shades of it), the minimum-jerk references,
thresholds and limits dashed, the cursor as a red vertical line. uPlot draws a vertical line only between two
samples at the same abscissa, so the cursor is two extra points at the current time (every other series
takes its current value there), and the x axis reaches a little past both ends of the window (two points
where every series is NaN) so that the cursor stays in view at the first and last sample. The y range of a
plot is the range of its curves over the whole motion (every movement's minimum-jerk peak included), the
same for every window: a move of the cursor or to another movement only sends new data, and uPlot never
rebuilds the chart (it does when its options change), so the plots do not blank while the timeline plays
and movements compare at one scale. Windows longer than :data:`MAX_POINTS` instants are thinned to that
many.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..timelaw import minimum_jerk_velocity
from .joints import AngleJoint, angle_joints, bound_active
from .scene import hex_color, track_color
from .timeline import SharedTimeline

if TYPE_CHECKING:
    import viser

    from .tracks import Track

CURSOR_COLOR = "#e03131"
LIMIT_COLOR = "#868e96"
#: Dash pattern (pixels) of the hand-over lines, and how much of black their track colour is mixed with.
HANDOVER_DASH, HANDOVER_SHADE = [2, 3], 0.35
#: Most instants sent per curve; longer windows are thinned (a plot is ~400 pixels wide).
MAX_POINTS = 2000
#: Plot width (pixels) the redraw period is matched to while playing: redrawing faster moves no pixel.
PLOT_PIXELS = 400
#: Shortest interval (s) between two plot redraws while playing.
PLOT_PERIOD = 0.1
#: Mix with white of the curves σ₁, σ₂, ... of one track, so that each keeps its track colour.
SHADES = (0.0, 0.35, 0.6, 0.75, 0.45, 0.2)
#: Share of the window's span added on both sides of the x axis.
X_MARGIN = 0.015
#: Curves of a plot: values on the plotted instants and their uPlot series options.
Curves = list[tuple[np.ndarray, dict[str, Any]]]


def with_cursor(
    x: np.ndarray, series: Sequence[np.ndarray], t: float, low: float, high: float
) -> tuple[np.ndarray, ...]:
    """``(x, *series, cursor)`` with two points inserted at ``t``: the cursor runs from ``low`` to ``high``.

    Every series takes, at the inserted points, its value at the last sample at or before ``t`` (its first
    value before ``x`` starts); the cursor series is NaN (not drawn) everywhere else.
    """
    return with_verticals(x, series, [([t], low, high)])


def with_verticals(
    x: np.ndarray, series: Sequence[np.ndarray], lines: Sequence[tuple[Sequence[float], float, float]]
) -> tuple[np.ndarray, ...]:
    """:func:`with_cursor` for several vertical lines: ``(x, *series, *verticals)``, one more series per
    ``(times, low, high)`` of ``lines``, a segment from ``low`` to ``high`` at each of its ``times``.

    Two points are inserted at each time; the curves hold their value there, every vertical series is NaN
    except at its own points (uPlot draws each segment alone, and no vertical picks up another's values).
    """
    xs, curves = np.asarray(x, dtype=float), [np.asarray(y, dtype=float) for y in series]
    verticals = [np.full(xs.size, np.nan) for _ in lines]
    inserts = sorted((float(t), k) for k, (times, _, _) in enumerate(lines) for t in times)
    for t, k in inserts:
        j = int(np.searchsorted(xs, t, side="right"))
        at = max(j - 1, 0)
        xs = np.concatenate([xs[:j], [t, t], xs[j:]])
        curves = [np.concatenate([y[:j], [y[at], y[at]], y[j:]]) for y in curves]
        for m, (_, low, high) in enumerate(lines):
            pair = [low, high] if m == k else [np.nan, np.nan]
            verticals[m] = np.concatenate([verticals[m][:j], pair, verticals[m][j:]])
    return (xs, *curves, *verticals)


def with_margins(data: tuple[np.ndarray, ...], margin: float) -> tuple[np.ndarray, ...]:
    """``data`` (x first) with one instant added ``margin`` s before and after, where every series is NaN."""
    x, *series = data
    xs = np.concatenate([[x[0] - margin], x, [x[-1] + margin]])
    return (xs, *(np.concatenate([[np.nan], y, [np.nan]]) for y in series))


def value_range(series: Sequence[np.ndarray], zero: bool = True) -> tuple[float, float]:
    """A y range holding every finite value of ``series`` (and 0 if ``zero``), with 8 % headroom above
    (and below, when it does not start at 0)."""
    finite = np.concatenate([np.asarray(y, dtype=float)[np.isfinite(y)] for y in series] or [np.zeros(1)])
    if not finite.size:
        return 0.0, 1.0
    low, high = float(finite.min()), float(finite.max())
    if zero:
        low, high = min(low, 0.0), max(high, 0.0)
    if high <= low:
        high = low + 1.0
    margin = 0.08 * (high - low)
    return (low if zero and low == 0.0 else low - margin), high + margin


def thinned(first: int, last: int, limit: int = MAX_POINTS) -> np.ndarray:
    """Indices ``first … last`` (inclusive), every k-th of them so that at most ``limit`` remain (``last`` kept)."""
    stride = max(1, int(np.ceil((last - first + 1) / limit)))
    indices = np.arange(first, last + 1, stride)
    return indices if indices[-1] == last else np.append(indices, last)


def shade(rgb: Sequence[int], amount: float) -> str:
    """``#rrggbb`` of ``rgb`` mixed with white by ``amount`` (0: the colour itself)."""
    return hex_color([round(c + (255 - c) * amount) for c in rgb])


def darker(rgb: Sequence[int], amount: float) -> str:
    """``#rrggbb`` of ``rgb`` mixed with black by ``amount``."""
    return hex_color([round(c * (1.0 - amount)) for c in rgb])


def line(
    label: str, color: str, dashed: bool = False, width: float = 2.0, dash: list[int] | None = None
) -> dict[str, Any]:
    """uPlot options of a curve (``dashed``: 6 px on, 4 off; ``dash``: another pattern)."""
    options: dict[str, Any] = {"label": label, "stroke": color, "width": width, "points": {"show": False}}
    if dashed or dash:
        options["dash"] = dash or [6, 4]
        options["width"] = 1.5
    return options


def marks(label: str, color: str) -> dict[str, Any]:
    """uPlot options of a series drawn as dots only (NaN where there is no mark)."""
    return {
        "label": label,
        "stroke": "rgba(0,0,0,0)",
        "width": 1,
        "points": {"show": True, "size": 7, "stroke": color, "fill": color},
    }


@dataclass
class Plot:
    """One chart: its title, y unit, how to build its curves for a window, and its uPlot handle."""

    title: str
    unit: str
    build: Callable[[np.ndarray, list[np.ndarray], list[int]], Curves]
    key: str = ""
    zero: bool = True
    #: the highest value the plot's references reach in any movement (a minimum-jerk peak), if any
    peak: Callable[[], float] | None = None
    handle: Any = None
    series: tuple[dict[str, Any], ...] = field(default_factory=tuple)
    #: y range over the whole motion (see the module docstring)
    scale: tuple[float, float] | None = None
    #: whether the plot marks the hand-over instants
    handovers: bool = False


class Plots:
    """The plots of the page (in the current GUI container); :meth:`update` redraws them for the instant shown.

    Args:
        server: the Viser server.
        tracks: the motions shown.
        timeline: their shared timeline.
    """

    def __init__(self, server: viser.ViserServer, tracks: Sequence[Track], timeline: SharedTimeline) -> None:
        self.server = server
        self.tracks = list(tracks)
        self.timeline = timeline
        self.whole = False
        #: the track whose current movement sets the window
        self.track = 0
        self.window: tuple[int, int] | None = None
        self.index = 0
        self.movements = [0] * len(self.tracks)
        peak = float(minimum_jerk_velocity(0.5))  # the profile's largest value, at mid-movement
        self.plots = [
            Plot(
                "hand speed",
                "m/s",
                self._speed,
                peak=lambda: peak * self._largest(lambda v: v.chord_length),
                handovers=True,
            )
        ]
        if any(t.angular_speed is not None for t in self.tracks):
            self.plots.append(
                Plot(
                    "hand angular speed",
                    "rad/s",
                    self._angular_speed,
                    peak=lambda: peak * self._largest(lambda v: v.rotation_angle or 0.0),
                )
            )
        if any(t.motion.sigma is not None for t in self.tracks):
            self.plots.append(
                Plot("singular values σᵢ of J L⁻ᵀ, threshold ε", "σ", self._sigma, handovers=True)
            )
        if any(t.motion.alpha is not None for t in self.tracks):
            self.plots.append(Plot("filter damping αᵢ", "α", self._alpha))
        if any(t.collision is not None for t in self.tracks):
            self.plots.append(Plot("smallest distance within d_i, minimum d_s", "mm", self._distance))
        #: per track, its joints with one angle (none for captured markers)
        self.angle_joints = [angle_joints(t.robot) if t.robot is not None else {} for t in self.tracks]
        self.joint_plots: list[Plot] = []
        gui = server.gui
        gui.add_html(
            f"<div style='font-size:0.8em'>dashed: minimum jerk, threshold ε, d_s, joint limits · "
            f"dotted: hand-over · "
            f"<span style='color:{CURSOR_COLOR}'>│</span> now · click a legend entry to hide its curve</div>"
        )
        self.whole_toggle = gui.add_checkbox("Plot whole timeline", initial_value=False)
        for plot in self.plots:
            self._add(plot)
        with gui.add_folder("Joint angles") as self.joint_folder:
            self.joint_input = gui.add_text(
                "Joints", initial_value="", hint="joint names or patterns (right_*), comma-separated"
            )
        self.window = self.window_for(self.movements)

    @property
    def all_plots(self) -> list[Plot]:
        return self.plots + self.joint_plots

    @property
    def joints(self) -> list[str]:
        """The joints that have a plot, in order."""
        return [p.key for p in self.joint_plots]

    def set_joints(self, names: Sequence[str]) -> None:
        """One angle plot per joint of ``names`` (joints with one revolute coordinate of some track)."""
        for plot in self.joint_plots:
            plot.handle.remove()
        self.joint_plots = [
            Plot(
                f"{name} (°)",
                "°",
                lambda x, w, m, name=name: self._joint(name, x, w, m),
                key=name,
                zero=False,
            )
            for name in names
        ]
        with self.joint_folder:
            for plot in self.joint_plots:
                self._add(plot)

    @property
    def available_joints(self) -> list[str]:
        """Joints with one revolute coordinate in at least one track, in model order."""
        names: list[str] = []
        for joints in self.angle_joints:
            names.extend(n for n in joints if n not in names)
        return names

    def _largest(self, amplitude: Callable[[Any], float]) -> float:
        """Largest ``amplitude / duration`` over every movement of every track."""
        rates = [amplitude(v) / max(v.duration, 1e-12) for t in self.tracks for v in t.movements]
        return max(rates, default=0.0)

    def _scale(self, plot: Plot) -> tuple[float, float]:
        """y range of ``plot``: its curves over the whole timeline, and its references' peak."""
        chosen = thinned(0, len(self.timeline) - 1)
        x = self.timeline.times[chosen]
        built = plot.build(x, [s[chosen] for s in self.timeline.samples], [0] * len(self.tracks))
        values = [y for y, _ in built] or [np.zeros(1)]
        if plot.peak is not None:
            values.append(np.array([plot.peak()]))
        return value_range(values, plot.zero)

    def _add(self, plot: Plot) -> None:
        plot.scale = self._scale(plot)
        data, series, scales = self._content(plot, self.index, self.movements)
        plot.series = series
        plot.handle = self.server.gui.add_uplot(
            data=data,
            series=series,
            title=plot.title,
            scales=scales,
            axes=[{"label": "t (s)", "size": 36}, {"label": plot.unit, "size": 52}],
            legend={"show": True, "live": False},
            aspect=2.4,
            padding=(12, 24, 0, 0),
        )

    # -- series -----------------------------------------------------------------------------------------------
    def _column(self, k: int, values: np.ndarray, x: np.ndarray, window: np.ndarray) -> np.ndarray:
        """Track ``k``'s per-sample (T,) or per-step (T-1, ...) ``values`` on the shared instants ``x``."""
        track = self.tracks[k]
        samples = np.minimum(window, len(values) - 1)
        column = np.asarray(values, dtype=float)[samples]
        outside = (x < track.t[0]) | (x > track.t[-1])
        column[outside] = np.nan
        return column

    def _minimum_jerk(self, k: int, x: np.ndarray, movement: int, amplitude: float) -> np.ndarray:
        view = self.tracks[k].movements[movement]
        duration = max(view.duration, 1e-12)
        return amplitude / duration * np.asarray(minimum_jerk_velocity((x - view.t_start) / duration))

    def _speed(self, x: np.ndarray, windows: list[np.ndarray], movements: list[int]) -> Curves:
        series: Curves = []
        for k, track in enumerate(self.tracks):
            color = hex_color(track_color(k))
            amplitude = track.movements[movements[k]].chord_length
            series.append((self._column(k, track.speed, x, windows[k]), line(f"{track.name}", color)))
            series.append(
                (
                    self._minimum_jerk(k, x, movements[k], amplitude),
                    line(f"{track.name} minimum jerk", color, dashed=True),
                )
            )
        return series

    def _angular_speed(self, x: np.ndarray, windows: list[np.ndarray], movements: list[int]) -> Curves:
        series: Curves = []
        for k, track in enumerate(self.tracks):
            if track.angular_speed is None:
                continue
            color = hex_color(track_color(k))
            angle = track.movements[movements[k]].rotation_angle or 0.0
            series.append((self._column(k, track.angular_speed, x, windows[k]), line(track.name, color)))
            series.append(
                (
                    self._minimum_jerk(k, x, movements[k], angle),
                    line(f"{track.name} minimum jerk", color, True),
                )
            )
        return series

    def _sigma(self, x: np.ndarray, windows: list[np.ndarray], movements: list[int]) -> Curves:
        return self._per_step(x, windows, "sigma", "σ", with_threshold=True)

    def _alpha(self, x: np.ndarray, windows: list[np.ndarray], movements: list[int]) -> Curves:
        return self._per_step(x, windows, "alpha", "α", with_threshold=False)

    def _per_step(
        self, x: np.ndarray, windows: list[np.ndarray], attribute: str, symbol: str, with_threshold: bool
    ) -> Curves:
        """One curve per column of a per-step array of each motion (σ_i or α_i), plus ε if asked."""
        series: Curves = []
        for k, track in enumerate(self.tracks):
            values = getattr(track.motion, attribute)
            if values is None:
                continue
            rgb = track_color(k)
            for i in range(values.shape[1]):
                color = shade(rgb, SHADES[i % len(SHADES)])
                series.append(
                    (
                        self._column(k, values[:, i], x, windows[k]),
                        line(f"{track.name} {symbol}{i + 1}", color),
                    )
                )
            if with_threshold and track.threshold:
                series.append(
                    (np.full(x.size, track.threshold), line(f"{track.name} ε", hex_color(rgb), dashed=True))
                )
        return series

    def _distance(self, x: np.ndarray, windows: list[np.ndarray], movements: list[int]) -> Curves:
        """The smallest distance (mm) of each track recording collisions, its ``d_s`` and ``d_i``."""
        series: Curves = []
        for k, track in enumerate(self.tracks):
            record = track.collision
            if record is None:
                continue
            color = hex_color(track_color(k))
            series.append((1e3 * self._column(k, record.distance, x, windows[k]), line(track.name, color)))
            for label, value, stroke in (
                ("d_s", record.min_distance, color),
                ("d_i", record.detection_distance, LIMIT_COLOR),
            ):
                series.append((np.full(x.size, 1e3 * value), line(f"{track.name} {label}", stroke, True)))
        return series

    def handover_lines(self, plot: Plot, x: np.ndarray) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """Hand-over instants (s) inside ``x``'s span of every track that has some, with their series options."""
        if not plot.handovers:
            return []
        lines = []
        for k, track in enumerate(self.tracks):
            if track.handovers.size:
                inside = track.handovers[(track.handovers >= x[0]) & (track.handovers <= x[-1])]
                color = darker(track_color(k), HANDOVER_SHADE)
                lines.append((inside, line(f"{track.name} hand-over", color, dash=HANDOVER_DASH)))
        return lines

    def _joint(self, name: str, x: np.ndarray, windows: list[np.ndarray], movements: list[int]) -> Curves:
        """The angle (°) of joint ``name`` in every track that has it, its limits, its bound-active samples."""
        series: Curves = []
        limits: AngleJoint | None = None
        for k, track in enumerate(self.tracks):
            joint = self.angle_joints[k].get(name)
            if joint is None:
                continue
            limits = limits or joint
            color = hex_color(track_color(k))
            angle = self._column(k, np.degrees(track.motion.q[:, joint.q_index]), x, windows[k])
            on_bound = self._column(k, bound_active(track.motion, joint.v_index), x, windows[k]) > 0.5
            series.append((angle, line(track.name, color)))
            series.append((np.where(on_bound, angle, np.nan), marks(f"{track.name} on a bound", color)))
        if limits is not None:
            for label, value in (("lower limit", limits.lower), ("upper limit", limits.upper)):
                series.append((np.full(x.size, value), line(label, LIMIT_COLOR, dashed=True)))
        return series

    # -- drawing ----------------------------------------------------------------------------------------------
    def window_for(self, movements: Sequence[int]) -> tuple[int, int]:
        """Shared indices (first, last) of the plotted window: the chosen track's current movement, or all."""
        if self.whole or not self.tracks:
            return 0, len(self.timeline) - 1
        view = self.tracks[self.track].movements[movements[self.track]]
        first, last = self.timeline.index_at(view.t_start), self.timeline.index_at(view.t_settle)
        if last <= first:  # a window of one instant: widen it so that the x axis has a span
            first, last = max(first - 1, 0), min(last + 1, len(self.timeline) - 1)
        return first, last

    def period(self) -> float:
        """Shortest interval (s) between redraws while playing: the time the cursor takes to cross a pixel."""
        first, last = self.window or self.window_for(self.movements)
        span = float(self.timeline.times[last] - self.timeline.times[first])
        return max(PLOT_PERIOD, span / PLOT_PIXELS)

    def update(self, index: int, movements: Sequence[int]) -> None:
        """Redraw every plot for shared instant ``index``, ``movements[k]`` current in track ``k``."""
        self.index, self.movements = int(index), list(movements)
        self.window = self.window_for(movements)
        for plot in self.all_plots:
            data, series, scales = self._content(plot, index, movements)
            if series != plot.series:  # new labels (a track without a curve in this window): rebuild
                plot.series = series
                plot.handle.series = series
            if plot.handle.scales != scales:  # not while the cursor moves: uPlot rebuilds the chart
                plot.handle.scales = scales
            plot.handle.data = data

    def curves(
        self, plot: Plot, index: int, movements: Sequence[int]
    ) -> tuple[np.ndarray, Curves, tuple[float, float]]:
        """Instants (s), curves and the cursor's y span of ``plot`` at shared instant ``index``."""
        first, last = self.window_for(movements)
        chosen = thinned(first, last)
        x = self.timeline.times[chosen]
        windows = [s[chosen] for s in self.timeline.samples]
        built = plot.build(x, windows, list(movements))
        return x, built, value_range([y for y, _ in built] or [np.zeros(x.size)], plot.zero)

    def _content(
        self, plot: Plot, index: int, movements: Sequence[int]
    ) -> tuple[tuple[np.ndarray, ...], tuple[dict[str, Any], ...], dict[str, Any]]:
        """uPlot ``data``, ``series`` and ``scales`` of ``plot`` at shared instant ``index``."""
        x, built, _ = self.curves(plot, index, movements)
        low, high = plot.scale or self._scale(plot)
        values = [y for y, _ in built] or [np.full(x.size, np.nan)]
        handovers = self.handover_lines(plot, x)
        verticals = [(times, low, high) for times, _ in handovers]
        data = with_verticals(x, values, [*verticals, ([float(self.timeline.times[index])], low, high)])
        span = float(x[-1] - x[0]) or 1.0
        data = with_margins(data, X_MARGIN * span)
        series = (
            {"label": "t (s)"},
            *(s for _, s in built),
            *(() if built else (line("-", "#999999"),)),
            *(s for _, s in handovers),
            line("now", CURSOR_COLOR, width=1.5),
        )
        return data, series, {"x": {"time": False}, "y": {"range": [low, high]}}


def legend_html(tracks: Sequence[Track]) -> str:
    """One coloured square and name per track (HTML), for the page."""
    return " · ".join(
        f"<span style='color:{hex_color(track_color(k))}'>■</span> {html.escape(t.name)}"
        for k, t in enumerate(tracks)
    )
