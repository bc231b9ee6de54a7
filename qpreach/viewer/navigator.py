"""The movement navigator: a list of the chosen track's movements with their LI and dr_max, and ◀ / ▶.

Choosing a movement shows its first sample, which also sets the plots' window to it (they follow the chosen
track's current movement). The list follows the timeline: it always shows the movement of the instant shown.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import viser

    from .tracks import MovementView, Track


def describe(number: int, view: MovementView) -> str:
    """``"3. E→B · LI 0.22 % · dr_max 0.002"`` (``–`` where a metric is undefined)."""
    li = "–" if view.linearity_index is None else f"{view.linearity_index:.2f} %"
    dr = "–" if view.dr_max is None else f"{view.dr_max:.3f}"
    return f"{number}. {view.label} · LI {li} · dr_max {dr}"


class MovementNavigator:
    """The "Movements" controls of the page.

    Args:
        server: the Viser server.
        tracks: the tracks shown.
        jump: called with ``(track, movement)`` when the user chooses a movement.
    """

    def __init__(
        self, server: viser.ViserServer, tracks: list[Track], jump: Callable[[int, int], None]
    ) -> None:
        self.tracks = tracks
        self.track = 0
        self._jump = jump
        self._shown: str | None = None
        gui = server.gui
        with gui.add_folder("Movements"):
            options = self.options(0) if tracks else ["-"]
            self.dropdown = gui.add_dropdown(
                "Movement", options, initial_value=options[0], disabled=not tracks
            )
            self.buttons = gui.add_button_group("Go to", ("◀ previous", "next ▶"), disabled=not tracks)
        self.dropdown.on_update(lambda _: self._chosen())
        self.buttons.on_click(lambda event: self.step(-1 if event.target.value.startswith("◀") else 1))
        self.current = 0

    def options(self, track: int) -> list[str]:
        return [describe(m + 1, view) for m, view in enumerate(self.tracks[track].movements)]

    def set_track(self, track: int) -> None:
        """List the movements of ``track``."""
        self.track = track
        self._shown = None
        self.dropdown.options = self.options(track)

    def show(self, movement: int) -> None:
        """Select ``movement`` of the chosen track in the list (the instant shown is in it)."""
        self.current = movement
        value = self.dropdown.options[movement]
        if value != self._shown:
            self._shown = value
            if self.dropdown.value != value:
                self.dropdown.value = value  # its callback sees the movement shown and does not jump

    def step(self, delta: int) -> None:
        """Jump to the movement ``delta`` places after the current one (clamped)."""
        if not self.tracks:
            return
        count = len(self.tracks[self.track].movements)
        self._jump(self.track, min(max(self.current + delta, 0), count - 1))

    def _chosen(self) -> None:
        value = str(self.dropdown.value)
        if value == self._shown or value not in self.dropdown.options:
            return
        self._jump(self.track, list(self.dropdown.options).index(value))
