"""The pairs within detection distance (collision avoidance, DESIGN.md "Collision avoidance"), step by step.

A motion made with :class:`qpreach.CollisionAvoidance` records in ``meta["collision"]``, for every step ``k``
(the step that leaves sample ``k``, its distances measured at ``q_k``), the pairs closer than the detection
distance ``d_i``: the pair, its signed distance (m), the witness points on its two geometries (m, world) and
whether its row bound the step. At sample ``s`` the viewer shows step ``s``'s pairs (the last sample, which no
step leaves, shows the last step's): a line from one witness point to the other with a dot at each end,
coloured by distance — red at (and below) the minimum distance ``d_s``, orange half-way, green at ``d_i`` —
and drawn thicker where the row binds. :meth:`CollisionRecord.closest` gives the readout's smallest distance.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    import viser

#: Columns of a contact row, as ``meta["collision"]["contact_fields"]`` names them.
CONTACT_FIELDS = ("pair", "distance", "ax", "ay", "az", "bx", "by", "bz", "active")
#: Colours (RGB 0-255) at ``d_s``, half-way and ``d_i``.
RAMP = ((220, 30, 30), (245, 160, 0), (40, 170, 60))
#: Line widths (m) of the pairs within ``d_i`` and of those whose row binds; radius (m) of the end dots.
NEAR_THICKNESS, ACTIVE_THICKNESS, END_SIZE = 0.004, 0.010, 0.012


class CollisionRecord(NamedTuple):
    """``meta["collision"]`` of a motion, as arrays.

    Attributes:
        pairs: the checked pairs (geometry or obstacle names), indexed by a row's ``pair``.
        min_distance: ``d_s`` (m), the smallest of the constraints'.
        detection_distance: ``d_i`` (m), the largest of the constraints'.
        distance: ``(steps,)`` smallest distance (m) of the pairs within ``d_i`` at each step, NaN where none.
        contacts: per step, ``(n, 9)`` rows in the order of :data:`CONTACT_FIELDS`.
    """

    pairs: list[tuple[str, str]]
    min_distance: float
    detection_distance: float
    distance: np.ndarray
    contacts: list[np.ndarray]

    def step(self, sample: int) -> int:
        """The step whose pairs are shown at ``sample``: the one leaving it (the last step at the last sample)."""
        return min(max(int(sample), 0), len(self.contacts) - 1)

    def rows(self, sample: int) -> np.ndarray:
        """``(n, 9)`` contact rows shown at ``sample``."""
        return self.contacts[self.step(sample)]

    def closest(self, sample: int) -> tuple[float, str] | None:
        """Smallest distance (m) at ``sample`` and its pair (``"a – b"``); ``None`` when no pair is within d_i."""
        return closest_pair(self.rows(sample), self.pairs)


def closest_pair(rows: np.ndarray, pairs: list[tuple[str, str]]) -> tuple[float, str] | None:
    """The smallest distance (m) of the contact ``rows`` and its pair named ``"a – b"`` (``None``: no row)."""
    if not len(rows):
        return None
    row = rows[int(np.argmin(rows[:, 1]))]
    return float(row[1]), " – ".join(pairs[int(row[0])])


def collision_record(meta: dict[str, Any] | None, steps: int) -> CollisionRecord | None:
    """The :class:`CollisionRecord` of ``meta["collision"]`` for a motion of ``steps`` steps; ``None`` when the
    motion records none (or one that does not match its steps, which is then not shown)."""
    if not meta or not meta.get("contacts") or len(meta["contacts"]) != steps:
        return None
    fields = list(meta.get("contact_fields", CONTACT_FIELDS))
    columns = [fields.index(name) for name in CONTACT_FIELDS]
    contacts = [
        np.asarray(rows, dtype=float).reshape(-1, len(fields))[:, columns] for rows in meta["contacts"]
    ]
    distance = np.array([np.nan if d is None else float(d) for d in meta.get("distance", [None] * steps)])
    return CollisionRecord(
        pairs=[(str(a), str(b)) for a, b in meta.get("pairs", [])],
        min_distance=float(min(meta.get("min_distance_m") or [0.0])),
        detection_distance=float(max(meta.get("detection_distance_m") or [0.05])),
        distance=distance,
        contacts=contacts,
    )


def distance_colors(distance: np.ndarray, min_distance: float, detection_distance: float) -> np.ndarray:
    """``(n, 3)`` RGB colours (uint8) of pairs at ``distance`` (m): :data:`RAMP` from ``d_s`` to ``d_i``."""
    span = max(detection_distance - min_distance, 1e-9)
    f = np.clip((np.asarray(distance, dtype=float) - min_distance) / span, 0.0, 1.0)[:, None]
    low, mid, high = (np.array(c, dtype=float) for c in RAMP)
    colors = np.where(f < 0.5, low + (mid - low) * (2 * f), mid + (high - mid) * (2 * f - 1))
    return np.round(colors).astype(np.uint8)


class ContactLines:
    """The lines of the pairs within ``d_i`` under scene node ``root`` (see the module docstring).

    Args:
        server: the Viser server.
        root: scene node of the lines (``/tracks/<k>/contacts``).
        min_distance, detection_distance: ``d_s`` and ``d_i`` (m) of the colour ramp.
    """

    def __init__(
        self, server: viser.ViserServer, root: str, min_distance: float, detection_distance: float
    ) -> None:
        self.min_distance = min_distance
        self.detection_distance = detection_distance
        self.shown = True
        self.rows = np.zeros((0, len(CONTACT_FIELDS)))
        scene = server.scene
        empty = np.zeros((1, 2, 3), np.float32)
        self.near = scene.add_line_segments(
            f"{root}/near", empty, colors=RAMP[2], thickness=NEAR_THICKNESS, visible=False
        )
        self.active = scene.add_line_segments(
            f"{root}/active", empty, colors=RAMP[0], thickness=ACTIVE_THICKNESS, visible=False
        )
        self.ends = scene.add_point_cloud(
            f"{root}/ends",
            np.zeros((1, 3), np.float32),
            colors=RAMP[2],
            point_size=END_SIZE,
            point_shape="circle",
            precision="float32",
            visible=False,
        )

    def show(self, rows: np.ndarray) -> None:
        """Draw the contact rows ``(n, 9)`` (:data:`CONTACT_FIELDS`)."""
        self.rows = np.asarray(rows, dtype=float).reshape(-1, len(CONTACT_FIELDS))
        segments = self.rows[:, 2:8].reshape(-1, 2, 3).astype(np.float32)
        colors = distance_colors(self.rows[:, 1], self.min_distance, self.detection_distance)
        active = self.rows[:, 8] > 0.5
        for handle, chosen in ((self.near, ~active), (self.active, active)):
            if chosen.any():
                handle.points = segments[chosen]
                handle.colors = np.repeat(colors[chosen][:, None], 2, axis=1)
        if len(self.rows):
            self.ends.points = segments.reshape(-1, 3)
            self.ends.colors = np.repeat(colors, 2, axis=0)
        self._apply(active)

    def set_shown(self, shown: bool) -> None:
        self.shown = bool(shown)
        self._apply(self.rows[:, 8] > 0.5)

    def _apply(self, active: np.ndarray) -> None:
        self.near.visible = self.shown and bool((~active).any())
        self.active.visible = self.shown and bool(active.any())
        self.ends.visible = self.shown and bool(len(active))
