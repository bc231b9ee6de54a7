"""Captured markers on the viewer's timeline (``qpreach view sim.npz --capture trial.trc``).

A capture file (CSV/TSV/TXT, TRC or C3D, read by :func:`qpreach.capture.load_capture`, with the import and
analysis preset of a known data set when its columns match one) becomes a marker-only
:class:`~qpreach.viewer.tracks.Track`:

- one trial of it (``trial``, default the first);
- its hand marker conditioned and segmented as ``qpreach analyze`` does (:func:`qpreach.capture.
  analyze_capture`: gap filling, zero-lag low-pass, speed threshold), so the linearity index and the speed
  shown are those ``qpreach analyze`` reports (NaN across the occlusions too long to fill); every other
  marker is drawn as recorded (on the conditioned sample times; hidden where it was not seen);
- each accepted movement is a movement of the track (its rejected ones are listed in the page);
- its time shifted onto the simulation's: ``align="reach"`` (default) starts its first accepted movement with
  the first movement under study of the first simulated motion, ``"start"`` starts it with that motion;
- placed in the model's world by ``register``, pairs ``(marker, frame)``: with one or two pairs a translation
  (the mean offset from the markers to the frames), with three or more the rigid transform of least squares
  (Kabsch, :meth:`scipy.spatial.transform.Rotation.align_vectors`), fitted on the markers as recorded at the
  capture's first sample where they are all seen, against the frames at the same instant of the simulation;
  without ``register`` the capture stays in its own frame.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..capture import AnalysisSettings, analyze_capture, load_capture, load_preset, matching_preset
from ..exceptions import InvalidParameterError, QPReachError, UnknownFrameError, UnknownNameError
from ..motion import Motion, Movement
from .tracks import Track, hand_marker, make_track

ALIGNMENTS = ("reach", "start")


class CaptureOptions(NamedTuple):
    """How a capture is shown (see the module docstring).

    Attributes:
        marker: the hand marker (default: the preset's, else the first named like a hand, else the first).
        trial: label of the trial to show (default: the first).
        align: ``"reach"`` or ``"start"``.
        register: ``(marker, frame)`` pairs placing the capture in the model's world; empty: its own frame.
    """

    marker: str | None = None
    trial: str | None = None
    align: str = "reach"
    register: tuple[tuple[str, str], ...] = ()


def parse_pairs(specs: list[str] | None) -> tuple[tuple[str, str], ...]:
    """``MARKER=FRAME`` words as pairs; :class:`InvalidParameterError` names a malformed one."""
    pairs = []
    for spec in specs or []:
        marker, sep, frame = spec.partition("=")
        if not sep or not marker.strip() or not frame.strip():
            raise InvalidParameterError(f"--register expects MARKER=FRAME, got {spec!r}")
        pairs.append((marker.strip(), frame.strip()))
    return tuple(pairs)


class CaptureTrack(NamedTuple):
    """A capture prepared for the viewer: the track, what the page says about it, and what went wrong."""

    track: Track
    notes: list[str]
    problems: list[str]


def load_capture_track(
    path: str | os.PathLike[str], options: CaptureOptions, reference: Track | None
) -> CaptureTrack:
    """The capture at ``path`` as a track, with the notes the page shows about it.

    ``reference`` is the simulated track the capture is aligned with and registered to (``None``: no
    simulation; the capture then starts at t = 0 in its own frame). A registration that cannot be done (a
    marker or a frame that does not exist) is a problem, not a failure: the capture is shown in its own frame.

    Raises:
        QPReachError: the file cannot be read (CaptureError), a trial or hand marker that does not exist
            (UnknownNameError), an alignment that is not one of :data:`ALIGNMENTS`.
    """
    if options.align not in ALIGNMENTS:
        raise UnknownNameError("capture alignment", options.align, ALIGNMENTS)
    path = Path(path)
    notes: list[str] = []
    problems: list[str] = []
    preset_name = matching_preset(path) if path.suffix.lower() in (".csv", ".tsv", ".txt") else None
    preset = load_preset(preset_name) if preset_name else {"import": {}, "analysis": {}}
    if preset_name:
        notes.append(f"read with the {preset_name!r} preset")
    capture = load_capture(path, **preset["import"])
    trials = capture.split()
    labels = [str(label) for label, _ in trials]
    if options.trial is not None and options.trial not in labels:
        raise UnknownNameError("trial", options.trial, labels)
    position = labels.index(options.trial) if options.trial is not None else 0
    label, part = trials[position]
    if label is not None:
        notes.append(f"trial {label} ({position + 1} of {len(trials)})")
    markers = part.marker_names
    hand = options.marker or preset["analysis"].get("marker") or hand_marker(markers)
    if hand not in part.markers:
        raise UnknownNameError("marker", hand, markers)
    settings = AnalysisSettings(**{**preset["analysis"], "marker": hand})
    trial = analyze_capture(part, settings).trials[0]
    times = trial.times
    recorded = {name: _on(times, part.times, values) for name, values in part.markers.items()}
    drawn = {**recorded, hand: trial.positions}
    accepted = [m for m in trial.movements if m.accepted]
    for m in trial.movements:
        if not m.accepted:
            notes.append(f"movement {m.number} ({m.start_time:.2f}-{m.end_time:.2f} s) left out: {m.reason}")

    shift = _shift(times, accepted, reference, options.align)
    placed = False
    if options.register:
        try:
            if reference is None:
                raise InvalidParameterError(
                    "registration needs a simulated motion to register the capture to"
                )
            rotation, offset = _register(recorded, times + shift, reference, options.register)
        except QPReachError as exc:
            problems.append(f"cannot register the capture ({exc}); it is shown in its own frame")
        else:
            drawn = {name: values @ rotation.T + offset for name, values in drawn.items()}
            notes.append("registered on " + ", ".join(f"{m} → {f}" for m, f in options.register))
            placed = True
    if not placed:
        notes.append("in its own frame")
    if shift:
        notes.append(f"time shifted by {shift:+.3f} s")
    movements = [
        Movement(
            label=f"movement {m.number}",
            start=m.segment.start,
            stop=m.segment.stop,
            settle=m.segment.stop,
            duration=float(times[m.segment.stop] - times[m.segment.start]),
        )
        for m in accepted
    ]
    motion = Motion(
        t=times + shift,
        q=np.zeros((times.size, 0)),
        markers=drawn,
        movements=movements,
        meta={"kind": "captured", "file": str(path), "marker": hand, "trial": label},
    )
    track = make_track(
        motion,
        name=path.stem,
        source=str(path),
        frame=hand,
        speed=trial.speed,
        measured=[m.metrics for m in accepted],  # what `qpreach analyze` reports for them
    )
    return CaptureTrack(track, notes, problems)


def _on(times: np.ndarray, recorded: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (recorded at ``recorded``) at ``times``: as they are when the instants are the same, else
    linearly interpolated per coordinate (NaN where a neighbour is missing)."""
    if recorded.shape == times.shape and np.allclose(recorded, times):
        return np.asarray(values, dtype=float)
    return np.stack([np.interp(times, recorded, values[:, i]) for i in range(3)], axis=1)


def _shift(times: np.ndarray, accepted: list, reference: Track | None, align: str) -> float:
    """Seconds added to the capture's times (module docstring)."""
    if reference is None:
        return -float(times[0])
    studied = [m for m in reference.movements if not m.approach] or reference.movements
    if align == "reach" and accepted:
        return studied[0].t_start - float(accepted[0].start_time)
    return float(reference.t[0] - times[0])


def _register(
    markers: dict[str, np.ndarray], times: np.ndarray, reference: Track, pairs: tuple[tuple[str, str], ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and translation (m) taking the capture's markers onto the reference's frames."""
    robot = reference.robot
    frames = [] if robot is None else robot.frames
    for marker, frame in pairs:
        if marker not in markers:
            raise UnknownNameError("marker", marker, markers, hint="in --register")
        if robot is None or not robot.model.existFrame(frame):
            raise UnknownFrameError(frame, frames)
    seen = np.all([np.all(np.isfinite(markers[m]), axis=1) for m, _ in pairs], axis=0)
    if not seen.any():
        raise InvalidParameterError(
            "the markers of --register are never all seen at once: " + ", ".join(m for m, _ in pairs)
        )
    k = int(np.argmax(seen))
    sample = int(np.clip(np.searchsorted(reference.t, times[k], side="right") - 1, 0, reference.t.size - 1))
    source = np.array([markers[m][k] for m, _ in pairs])
    target = np.array([reference.motion.positions(f)[sample] for _, f in pairs])
    if len(pairs) < 3:
        return np.eye(3), (target - source).mean(axis=0)
    from scipy.spatial.transform import Rotation

    rotation, _ = Rotation.align_vectors(target - target.mean(axis=0), source - source.mean(axis=0))
    matrix = rotation.as_matrix()
    return matrix, target.mean(axis=0) - matrix @ source.mean(axis=0)
