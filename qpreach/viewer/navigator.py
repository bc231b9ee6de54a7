"""The movement navigator: a list of the chosen track's movements with their metrics, and ◀ / ▶.

Each entry names the movement (and the paper's name for it, ``3.1``), its linearity index, ``dr_max`` and
smoothness — dimensionless jerk (DLJ; √360 ≈ 19 for minimum jerk), SPARC (≈ −1.40) and the largest 10 ms
speed change (Δv, % of the peak) — the numbers of :mod:`qpreach.metrics` that ``qpreach reproduce`` prints.

Choosing a movement shows its first sample, which also sets the plots' window to it (they follow the chosen
track's current movement). The list follows the timeline: it always shows the movement of the instant shown.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import viser

    from .tracks import MovementView, Track


def formatted(view: MovementView) -> dict[str, str]:
    """The metrics of ``view`` as text: ``LI`` (%), ``dr_max``, ``DLJ``, ``SPARC``, ``Δv`` (%); ``–`` where
    a metric is undefined."""

    def text(value: float | None, spec: str, scale: float = 1.0) -> str:
        return "–" if value is None else format(scale * value, spec).replace("-", "−")

    return {
        "LI": text(view.linearity_index, ".2f"),
        "dr_max": text(view.dr_max, ".3f"),
        "DLJ": text(view.dimensionless_jerk, ".0f"),
        "SPARC": text(view.sparc, ".2f"),
        "Δv": text(view.max_speed_change, ".1f", 100.0),
    }


def describe(number: int, view: MovementView) -> str:
    """``"6. C→E · paper 3.1 · LI 2.69 % · dr_max 0.009 · DLJ 119 · SPARC −1.40 · Δv 3.1 %"``."""
    values = formatted(view)
    paper = "" if view.paper is None else f" · paper {view.paper}"
    unit = {"LI": " %", "Δv": " %"}
    metrics = " · ".join(
        f"{key} {value}{unit.get(key, '') if value != '–' else ''}" for key, value in values.items()
    )
    return f"{number}. {view.label}{paper} · {metrics}"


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
