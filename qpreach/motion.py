"""Motions: sampled trajectories with what produced them, one self-describing file each.

A :class:`Motion` holds the sample times (s), the configurations (or, for captured data, marker positions),
the task targets at each sample, the per-step record of the solver (σ, α, active bounds, solver, status) and
the list of movements it contains. ``Motion.save`` writes one ``.npz`` file: numeric arrays plus a JSON
metadata record (format version, qpreach version, robot and its parameters, tasks, filter, solver, rate);
``Motion.load`` reads it back exactly. Exports: CSV, OpenSim ``.mot`` (joint angles, degrees) and ``.trc``
(marker trajectories of chosen frames).
"""

from __future__ import annotations

import csv
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .atomic import atomic_path, atomic_write_text
from .exceptions import MotionFileError, UnknownFrameError
from .joints import length_coordinates
from .robot import Robot, robot_from_source

FORMAT = "qpreach-motion"
FORMAT_VERSION = 1


@dataclass
class Movement:
    """One movement (a reach) of a motion: samples ``start … stop`` (inclusive), then settling until ``settle``.

    ``approach`` marks a positioning move that is not one of the movements under study.

    ``goals`` maps each driven frame to its goal as a 4×4 homogeneous matrix (list of lists, world frame, m).
    Final errors are measured at ``settle`` (m, rad); ``None`` when the task has no such rows.
    """

    label: str
    start: int
    stop: int
    settle: int
    duration: float
    goals: dict[str, list[list[float]]] = field(default_factory=dict)
    final_position_error: float | None = None
    final_orientation_error: float | None = None
    reached: bool = True
    approach: bool = False

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class Motion:
    """A sampled motion (simulated or captured).

    Attributes:
        t: sample times, shape ``(T,)`` (s), strictly increasing.
        q: configurations, shape ``(T, nq)``; ``(T, 0)`` for a captured motion without a model.
        robot: how to rebuild the robot: ``{"name": ..., "parameters": {...}}`` or ``{"urdf": path}``;
            ``None`` for captured data.
        targets: frame -> ``(T, 4, 4)`` task targets (world, m) at each sample.
        markers: name -> ``(T, 3)`` captured positions (m), for motions without a model.
        sigma, alpha: ``(T-1, m)`` per-step singular values of ``J L⁻ᵀ`` and filter damping.
        active: ``(T-1, nv)`` per-step active bounds.
        solver, status: ``(T-1,)`` per-step solver names and statuses.
        movements: the reaches of the motion.
        meta: everything else that describes how it was produced (tasks, filter, metric, rate, ...).
    """

    t: np.ndarray
    q: np.ndarray
    robot: dict[str, Any] | None = None
    targets: dict[str, np.ndarray] = field(default_factory=dict)
    markers: dict[str, np.ndarray] = field(default_factory=dict)
    sigma: np.ndarray | None = None
    alpha: np.ndarray | None = None
    active: np.ndarray | None = None
    solver: np.ndarray | None = None
    status: np.ndarray | None = None
    movements: list[Movement] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.q = np.asarray(self.q, dtype=float).reshape(self.t.size, -1)
        self._robot: Robot | None = None
        self._fk: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    # -- kinematics -------------------------------------------------------------------------------------------
    def load_robot(self) -> Robot:
        """The robot this motion was computed with (rebuilt from :attr:`robot`, then cached)."""
        if self._robot is None:
            if self.robot is None:
                raise MotionFileError("this motion has no robot model (captured data): only markers")
            self._robot = robot_from_source(self.robot)
        return self._robot

    def use_robot(self, robot: Robot) -> None:
        """Reuse an already loaded robot for forward kinematics (it must be the one the motion names)."""
        if robot.nq != self.q.shape[1]:
            raise MotionFileError(f"robot {robot.name!r} has nq={robot.nq}, this motion {self.q.shape[1]}")
        self._robot = robot

    @property
    def names(self) -> list[str]:
        """Frames (and markers) whose trajectory :meth:`positions` can give."""
        names = list(self.markers)
        if self.robot is not None:
            names += self.load_robot().frames
        return names

    def _frame_trajectory(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        if frame not in self._fk:
            robot = self.load_robot()
            fid = robot.frame_id(frame)
            model, data = robot.model, robot.model.createData()
            positions = np.empty((self.t.size, 3))
            rotations = np.empty((self.t.size, 3, 3))
            for k, qk in enumerate(self.q):
                pin.forwardKinematics(model, data, qk)
                placement = pin.updateFramePlacement(model, data, fid)
                positions[k], rotations[k] = placement.translation, placement.rotation
            self._fk[frame] = (positions, rotations)
        return self._fk[frame]

    def positions(self, frame: str) -> np.ndarray:
        """Trajectory ``(T, 3)`` (m, world) of a frame (forward kinematics) or of a captured marker."""
        if frame in self.markers:
            return self.markers[frame]
        if self.robot is None:
            raise UnknownFrameError(frame, self.markers)
        return self._frame_trajectory(frame)[0]

    def rotations(self, frame: str) -> np.ndarray:
        """Orientation ``(T, 3, 3)`` (world) of a frame."""
        if self.robot is None:
            raise MotionFileError("captured markers carry no orientation")
        return self._frame_trajectory(frame)[1]

    @property
    def step_times(self) -> np.ndarray:
        """Times ``(T-1,)`` of the steps (each leaves sample k at ``t[k]``)."""
        return self.t[:-1]

    # -- files ------------------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the motion to ``path`` (``.npz``) atomically; returns the path."""
        from . import __version__

        arrays: dict[str, np.ndarray] = {"t": self.t, "q": self.q}
        for name in ("sigma", "alpha", "active"):
            value = getattr(self, name)
            if value is not None:
                arrays[name] = np.asarray(value)
        for name in ("solver", "status"):
            value = getattr(self, name)
            if value is not None:
                arrays[name] = np.asarray(value, dtype=str)
        target_names = list(self.targets)
        marker_names = list(self.markers)
        for k, frame in enumerate(target_names):
            arrays[f"target_{k}"] = np.asarray(self.targets[frame], dtype=float)
        for k, name in enumerate(marker_names):
            arrays[f"marker_{k}"] = np.asarray(self.markers[name], dtype=float)
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "qpreach_version": __version__,
            "robot": self.robot,
            "targets": target_names,
            "markers": marker_names,
            "movements": [m.as_dict() for m in self.movements],
            "meta": self.meta,
        }
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        with atomic_path(path, MotionFileError) as tmp:
            with open(tmp, "wb") as handle:
                np.savez_compressed(handle, **arrays)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Motion:
        """Read a file written by :meth:`save`; :class:`MotionFileError` if it is missing, corrupt or too new."""
        path = Path(path)
        if not path.is_file():
            raise MotionFileError(f"motion file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {key: npz[key] for key in npz.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise MotionFileError(f"{path} is not a readable qpreach motion file ({exc})") from None
        try:
            header = json.loads(arrays.pop("header").tobytes().decode())
        except (KeyError, ValueError, UnicodeDecodeError):
            raise MotionFileError(f"{path} has no qpreach header: not a motion file") from None
        if header.get("format") != FORMAT:
            raise MotionFileError(f"{path} is not a qpreach motion file (format {header.get('format')!r})")
        version = header.get("format_version")
        if not isinstance(version, int) or version > FORMAT_VERSION:
            raise MotionFileError(
                f"{path} has motion format version {version!r}; this qpreach reads up to {FORMAT_VERSION}: "
                "upgrade qpreach"
            )
        try:
            motion = cls(
                t=arrays["t"],
                q=arrays["q"],
                robot=header["robot"],
                targets={f: arrays[f"target_{k}"] for k, f in enumerate(header["targets"])},
                markers={m: arrays[f"marker_{k}"] for k, m in enumerate(header["markers"])},
                sigma=arrays.get("sigma"),
                alpha=arrays.get("alpha"),
                active=arrays.get("active"),
                solver=arrays.get("solver"),
                status=arrays.get("status"),
                movements=[Movement(**m) for m in header["movements"]],
                meta=header["meta"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise MotionFileError(f"{path} is incomplete or inconsistent: {exc}") from None
        motion.meta.setdefault("file", str(path))
        return motion

    # -- exports ----------------------------------------------------------------------------------------------
    def coordinate_names(self) -> list[str]:
        """Column names of ``q``: joint names (``joint[i]`` for multi-coordinate joints)."""
        robot = self.load_robot()
        return [robot._q_name(i) for i in range(robot.nq)]

    def to_csv(self, path: str | os.PathLike[str], frames: list[str] | None = None) -> Path:
        """CSV: time (s), every joint coordinate (rad or m), and the positions (m) of ``frames``."""
        frames = list(frames or [])
        columns = ["time", *(self.coordinate_names() if self.robot is not None else [])]
        data = [self.t[:, None], self.q]
        for frame in frames:
            columns += [f"{frame}_{axis}" for axis in "xyz"]
            data.append(self.positions(frame))
        table = np.hstack(data)
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows([[repr(float(v)) for v in row] for row in table])
        return atomic_write_text(path, buffer.getvalue(), MotionFileError)

    def to_mot(self, path: str | os.PathLike[str]) -> Path:
        """OpenSim ``.mot``: joint angles in degrees (prismatic coordinates in m), ``inDegrees=yes``."""
        from .capture.mot import write_mot

        robot = self.load_robot()
        names = self.coordinate_names()
        prismatic = {names[i] for i in np.flatnonzero(length_coordinates(robot.model))}
        columns = {name: self.q[:, k] for k, name in enumerate(names)}
        return write_mot(path, self.t, columns, in_degrees=True, translational=prismatic, name=robot.name)

    def to_trc(self, path: str | os.PathLike[str], frames: list[str]) -> Path:
        """OpenSim ``.trc``: the trajectories of ``frames`` (or markers) as virtual markers, in metres."""
        from .capture.trc import write_trc

        return write_trc(path, self.t, {frame: self.positions(frame) for frame in frames}, units="m")
