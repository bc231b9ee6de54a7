"""The paper's studied movements over the sequence, as its Figs. 6a, 8a, 10a and 12a draw them.

For a motion whose movements the paper names (``meta["paper_movements"]``, e.g. experiment 3's
``{"C→E": "3.1", "D→F": "3.2"}``) the hand path of the whole sequence is drawn in black — every movement
under study from its start to the end of its settling, approach moves left out, as ``qpreach reproduce``'s
path figure does — the named movements over it in red, thicker, each with its name (``3.1: C→E``) above the
point halfway along its moving part (not the middle sample: a movement that creeps to its goal while it
settles would put it at the goal, where the next movement starts). The drawing does not change with the instant shown (nothing is sent while scrubbing).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .overlays import path_segments

if TYPE_CHECKING:
    import viser

    from .tracks import Track

SEQUENCE_COLOR = (20, 20, 20)
PAPER_COLOR = (214, 39, 40)  # the red of the paper's figures (and of docs/results/paths_exp3.png)
#: Height (m) of a name above the middle of its movement's path.
LABEL_LIFT = 0.03


def sequence_segments(track: Track, named: bool) -> np.ndarray:
    """Segments ``(n, 2, 3)`` (m, world) of the movements under study that the paper names (``named``) or not."""
    parts = [
        path_segments(track.positions, view.settle, view.start)
        for view in track.movements
        if not view.approach and (view.paper is not None) == named
    ]
    return np.concatenate(parts) if parts else np.zeros((1, 2, 3), np.float32)


def label_position(track: Track, movement: int) -> np.ndarray:
    """Where the name of ``movement`` stands (m, world): :data:`LABEL_LIFT` above the sample of its moving part
    (``start … stop``) nearest to halfway along the path's length."""
    view = track.movements[movement]
    path = track.positions[view.start : view.stop + 1]
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    travelled = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(steps), steps, 0.0))])
    middle = int(np.argmin(np.abs(travelled - 0.5 * travelled[-1])))
    return path[middle] + np.array([0.0, 0.0, LABEL_LIFT])


class SequencePath:
    """The black sequence and the red named movements of ``track`` under its scene node ``root``."""

    def __init__(self, server: viser.ViserServer, root: str, track: Track) -> None:
        scene = server.scene
        self.sequence = scene.add_line_segments(
            f"{root}/sequence", sequence_segments(track, named=False), colors=SEQUENCE_COLOR, thickness=0.004
        )
        self.named = scene.add_line_segments(
            f"{root}/named", sequence_segments(track, named=True), colors=PAPER_COLOR, thickness=0.008
        )
        self.labels = [
            scene.add_label(
                f"{root}/label_{m}",
                f"{track.movements[m].paper}: {track.movements[m].label}",
                position=tuple(label_position(track, m)),
                font_screen_scale=0.9,
                anchor="bottom-center",
            )
            for m in track.paper_movements
        ]

    def set_shown(self, shown: bool) -> None:
        for handle in (self.sequence, self.named, *self.labels):
            handle.visible = bool(shown)
