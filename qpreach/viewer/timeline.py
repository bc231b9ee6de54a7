"""One timeline for several motions: shared instants, playback clock, and the controls in the page.

:class:`SharedTimeline` merges the sample times of every motion into one sorted list of instants (s); at each
instant a motion shows its last sample at or before it (its first sample before it starts, its last after it
ends), so motions recorded at different rates stay matched by time. :class:`Playback` advances the shared
index in real time × speed on a background thread, looping or stopping at the end. :class:`TimelineControls`
puts the slider, play/pause, ±1 frame, speed and loop in the Viser panel.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import viser

#: Instants closer than this (s) are the same instant of the shared timeline.
TIME_RESOLUTION = 1e-9
#: Longest time (s) between the slider's own step on an arrow key and the same key's shortcut.
KEY_ECHO = 0.3


class SharedTimeline:
    """The union of the sample times of several motions, and each motion's sample at each shared instant.

    Args:
        times: one strictly increasing array of sample times (s) per motion; none gives a single instant 0.
    """

    def __init__(self, times: Sequence[np.ndarray]) -> None:
        arrays = [np.asarray(t, dtype=float) for t in times]
        merged = np.concatenate(arrays) if arrays else np.zeros(1)
        self.times: np.ndarray = np.unique(np.round(merged / TIME_RESOLUTION) * TIME_RESOLUTION)
        #: for each motion, ``(len(times),)`` indices of its sample shown at each shared instant
        self.samples: list[np.ndarray] = [
            np.clip(np.searchsorted(t, self.times + 0.5 * TIME_RESOLUTION, side="right") - 1, 0, t.size - 1)
            for t in arrays
        ]

    def __len__(self) -> int:
        return int(self.times.size)

    @property
    def duration(self) -> float:
        """Time (s) from the first to the last instant."""
        return float(self.times[-1] - self.times[0])

    def index_at(self, t: float) -> int:
        """Index of the last instant at or before ``t`` (s), clamped to the timeline."""
        k = int(np.searchsorted(self.times, t + 0.5 * TIME_RESOLUTION, side="right")) - 1
        return min(max(k, 0), len(self) - 1)

    def sample(self, motion: int, index: int) -> int:
        """Sample of motion ``motion`` shown at shared instant ``index``."""
        return int(self.samples[motion][index])


class Playback:
    """Plays a :class:`SharedTimeline` in real time × :attr:`speed` on a daemon thread.

    The playback keeps its own clock (s), so that slow motion advances even when a frame lasts less than a
    sample; a seek from elsewhere (the user dragging the slider) resets the clock to that instant.

    Args:
        timeline: the instants to play.
        current: returns the index shown now.
        seek: shows an index (called from the playback thread).
        on_end: called (from the playback thread) when playback stops at the end without looping.
        rate: updates per second (Hz).
    """

    def __init__(
        self,
        timeline: SharedTimeline,
        current: Callable[[], int],
        seek: Callable[[int], None],
        on_end: Callable[[], None] | None = None,
        rate: float = 30.0,
    ) -> None:
        self.timeline = timeline
        self.speed = 1.0
        self.loop = True
        self._current = current
        self._seek = seek
        self._on_end = on_end
        self._period = 1.0 / rate
        self._playing = threading.Event()
        self._stopped = threading.Event()
        #: set while the thread is parked (paused, or not started): nothing moves the timeline
        self.idle = threading.Event()
        self.idle.set()
        self._clock = float(timeline.times[0])
        self._shown = -1
        self._thread: threading.Thread | None = None

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def play(self) -> None:
        """Start playing from the index shown; from the start if it is the last one."""
        self.idle.clear()
        index = self._current()
        if index >= len(self.timeline) - 1:
            index = 0
            self._seek(0)
        self._clock = float(self.timeline.times[index])
        self._shown = index
        if self._thread is None:  # started on first play, so that an idle viewer runs no thread
            self._thread = threading.Thread(target=self._run, name="qpreach-playback", daemon=True)
            self._thread.start()
        self._playing.set()

    def pause(self) -> None:
        self._playing.clear()

    def step(self, delta: int) -> int:
        """Pause and move ``delta`` instants (clamped); returns the new index."""
        self.pause()
        index = min(max(self._current() + int(delta), 0), len(self.timeline) - 1)
        self._seek(index)
        return index

    def close(self) -> None:
        """Stop the thread."""
        self._stopped.set()
        self._playing.set()  # wake it up
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def advance(self, elapsed: float) -> int | None:
        """Move the clock by ``elapsed`` s of wall time; returns the index to show (``None``: unchanged)."""
        times = self.timeline.times
        index = self._current()
        if index != self._shown:  # someone else moved the timeline
            self._clock = float(times[index])
        clock = self._clock + elapsed * self.speed
        end = float(times[-1])
        if clock > end:
            if self.loop and self.timeline.duration > 0:
                clock = float(times[0]) + (clock - end) % self.timeline.duration
            else:
                clock = end
                self.pause()
                if self._on_end is not None:
                    self._on_end()
        self._clock = clock
        new = self.timeline.index_at(clock)
        self._shown = new
        return None if new == index else new

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stopped.is_set():
            if not self._playing.is_set():
                self.idle.set()
                self._playing.wait()
                last = time.monotonic()
                continue
            time.sleep(self._period)
            now = time.monotonic()
            if self._stopped.is_set() or not self._playing.is_set():
                continue
            index = self.advance(now - last)
            last = now
            if index is not None:
                self._seek(index)


class TimelineControls:
    """The timeline folder of the page: sample slider, time readout, play/pause, ±1 frame, speed, loop.

    Moving the slider (in the page or by assigning :attr:`slider` ``.value``) calls ``show(index, False)``;
    pausing calls ``show(index, True)`` (a full redraw of what playback may have skipped). The readout sits
    below the slider, where the slider's tooltip does not cover it; ``more(index)`` adds to it (what the scene
    shows at that instant). ``marks`` are ``(index, label)`` marks on the slider (the hand-overs). :attr:`folder`
    is the folder, for more content.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        timeline: SharedTimeline,
        show: Callable[[int, bool], None],
        marks: Sequence[tuple[int, str]] = (),
        more: Callable[[int], str] | None = None,
    ) -> None:
        self.timeline = timeline
        self._show = show
        self._more = more
        gui = server.gui
        last = len(timeline) - 1
        with gui.add_folder("Timeline") as self.folder:
            self.slider = gui.add_slider(
                "Sample",
                min=0,
                max=max(last, 1),
                step=1,
                initial_value=0,
                disabled=last == 0,
                marks=tuple((int(i), label) for i, label in marks) or None,
            )
            self.readout = gui.add_markdown(self.describe(0))
            self.play_button = gui.add_button("Play", hint="play / pause")
            self.step_buttons = gui.add_button_group("Step", ("−1 frame", "+1 frame"))
            self.speed = gui.add_slider("Speed (×)", min=0.05, max=4.0, step=0.05, initial_value=1.0)
            self.loop = gui.add_checkbox("Loop", initial_value=True)
        self.playback = Playback(
            timeline, current=lambda: int(self.slider.value), seek=self.seek, on_end=self.paused
        )

        self._shown = 0
        self._page_step = (-1.0, 0)  # (time, delta) of the last one-frame move of the slider in the page

        @self.slider.on_update
        def _(event: viser.GuiEvent) -> None:
            index = min(int(self.slider.value), last)
            if event.client is not None and abs(index - self._shown) == 1:
                self._page_step = (time.monotonic(), index - self._shown)
            self._shown = index
            show(index, False)
            self.readout.content = self.describe(index)  # after the scene: the readout says it is drawn

        @self.play_button.on_click
        def _(_: object) -> None:
            self.toggle()

        @self.step_buttons.on_click
        def _(event: viser.GuiEvent) -> None:
            self.step(+1 if event.target.value.startswith("+") else -1)

        @self.speed.on_update
        def _(_: object) -> None:
            self.playback.speed = float(self.speed.value)

        @self.loop.on_update
        def _(_: object) -> None:
            self.playback.loop = bool(self.loop.value)

    def describe(self, index: int) -> str:
        """Markdown readout of instant ``index``: time (s) and sample number, then what ``more`` adds."""
        times = self.timeline.times
        text = f"**t = {times[index]:.3f} s** of {times[-1]:.3f} s · sample {index} / {len(times) - 1}"
        extra = self._more(index) if self._more is not None else ""
        return f"{text}  \n{extra}" if extra else text

    def seek(self, index: int) -> None:
        """Show instant ``index`` (moves the slider, which redraws the scene)."""
        self.slider.value = int(index)

    def toggle(self) -> None:
        """Play if paused, pause if playing."""
        if self.playback.playing:
            self.playback.pause()
            self.paused()
        else:
            self.playback.play()
            self.play_button.label = "Pause"

    def step(self, delta: int) -> None:
        """Pause and move ``delta`` instants."""
        self.playback.step(delta)
        self.paused()

    def key_step(self, delta: int) -> None:
        """:meth:`step` for the ← and → keys, unless the key already moved the slider (it has the focus and
        steps itself on the same key press: a one-frame move of the slider in the page just before)."""
        moment, moved = self._page_step
        if moved == delta and time.monotonic() - moment < KEY_ECHO:
            self._page_step = (-1.0, 0)
            return
        self.step(delta)

    def paused(self) -> None:
        """The button says Play again and the instant shown is drawn in full."""
        self.play_button.label = "Play"
        self._show(min(int(self.slider.value), len(self.timeline) - 1), True)

    def close(self) -> None:
        self.playback.close()
