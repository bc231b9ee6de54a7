"""C3D files through ``ezc3d``: the 3-D points (markers) of the file, in metres.

``POINT:LABELS`` (and ``LABELS2``, ... for more than 255 points) name the markers, ``POINT:UNITS`` gives their
unit (mm when absent), ``POINT:RATE`` the frame rate; a point is missing (NaN) on frames where ezc3d gives NaN
or a negative residual (the C3D convention for an invalid sample). Times are ``(first_frame + k) / rate`` s,
``first_frame`` counted from 0 as ezc3d reports it.

Before ezc3d sees the file, its 512-byte header is checked (the C3D key byte, a finite positive frame rate:
ezc3d fails on a NaN rate with ``vector::_M_default_append``); after, the frames read are compared with the
header's frame range, because ezc3d reads a file cut short as a shorter recording without a word. ezc3d runs
in a separate process (:mod:`qpreach.capture.c3d_worker`), so that a corrupt file that crashes it or makes it
allocate without bound gives a :class:`~qpreach.exceptions.CaptureError` instead of killing the caller.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import CaptureError
from ..paths import input_file
from .capture import Capture, length_factor

__all__ = ["C3DHeader", "read_c3d", "read_c3d_header"]

#: the second byte of every C3D file
C3D_KEY = 0x50
#: address space (bytes) the ezc3d process may use: a base for Python, numpy and ezc3d (their virtual size,
#: with one BLAS thread), plus a multiple of the file's size
WORKER_MEMORY = (4 * 2**30, 64)
#: the worker needs no threads: one BLAS thread keeps its virtual size, and start-up, small
WORKER_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: time (s) ezc3d may take: a base plus one second per MB of file
WORKER_TIME = (60.0, 1e-6)


class C3DHeader(NamedTuple):
    """The fields of a C3D file's first 512-byte block that qpreach checks.

    ``first_frame`` and ``last_frame`` are the header's 1-based frame numbers (``last_frame`` saturates at
    65535 in files of more frames); ``frame_rate`` in Hz, ``None`` for DEC-format files (not decoded here).
    """

    points: int
    first_frame: int
    last_frame: int
    frame_rate: float | None
    processor: str


def read_c3d_header(path: str | os.PathLike[str]) -> C3DHeader:
    """The header block of a C3D file; :class:`CaptureError` if it is not one."""
    path = input_file(path, "capture file", CaptureError)
    with open(path, "rb") as handle:
        block = handle.read(512)
        if len(block) < 512 or block[1] != C3D_KEY:
            raise CaptureError(
                f"{path} is not a C3D file: no C3D header (key byte 0x50) in its first 512 bytes"
            )
        handle.seek(max(block[0] - 1, 0) * 512)
        parameters = handle.read(4)
    processors = {84: ("Intel", "<"), 85: ("DEC", "<"), 86: ("MIPS", ">")}
    if len(parameters) < 4 or parameters[3] not in processors:
        raise CaptureError(f"{path} is not a readable C3D file: no processor type in its parameter section")
    processor, order = processors[parameters[3]]
    points, _, first, last = struct.unpack(order + "HHHH", block[2:10])
    rate = None if processor == "DEC" else float(struct.unpack(order + "f", block[20:24])[0])
    return C3DHeader(points, first, last, rate, processor)


def read_c3d(path: str | os.PathLike[str]) -> Capture:
    """Read the points of a C3D file.

    Raises:
        CaptureError: missing or unreadable file, not a C3D file, a frame rate that is not a positive number,
            a file shorter than its header says, a file ezc3d cannot read (or crashes on), no points.
    """
    path = input_file(path, "capture file", CaptureError)
    header = read_c3d_header(path)
    if header.frame_rate is not None and not (np.isfinite(header.frame_rate) and header.frame_rate > 0.0):
        raise CaptureError(f"{path}: the C3D header gives a frame rate of {header.frame_rate:g} Hz")
    raw = _run_ezc3d(path)
    parameters = json.loads(raw["parameters"].tobytes().decode())
    points = raw["points"]
    if points.ndim != 3 or points.shape[1] == 0 or points.shape[2] == 0:
        raise CaptureError(f"{path} holds no 3-D points")
    announced = header.last_frame - header.first_frame + 1
    if header.last_frame < 65535 and points.shape[2] < announced:
        raise CaptureError(
            f"{path} is truncated: its header announces {announced} frames ({header.first_frame} to "
            f"{header.last_frame}), the file holds {points.shape[2]}"
        )
    labels = _labels(parameters["labels"], points.shape[1])
    rate = (parameters["rate"] or [parameters["header_rate"]])[0]
    if not np.isfinite(rate) or rate <= 0.0:
        raise CaptureError(f"{path}: POINT:RATE is {rate}, not a positive frame rate")
    unit = str((parameters["units"] or ["mm"])[0] or "mm").strip()
    to_m = length_factor(unit)
    xyz = points[:3].transpose(2, 1, 0) * to_m  # (frames, points, 3)
    if "residuals" in raw:
        invalid = raw["residuals"][0].T < 0.0
        xyz[invalid] = np.nan
    times = (parameters["first_frame"] + np.arange(xyz.shape[0])) / rate
    markers = {name: xyz[:, k, :] for k, name in enumerate(labels)}
    source: dict[str, Any] = {"path": str(path), "format": "c3d", "length_unit": unit, "rate": rate}
    return Capture(times, markers, None, source)


def _run_ezc3d(path: Path) -> dict[str, np.ndarray]:
    """The worker's arrays for ``path``, or :class:`CaptureError` with its reason (or how it died)."""
    size = path.stat().st_size
    memory = int(WORKER_MEMORY[0] + WORKER_MEMORY[1] * size)
    timeout = WORKER_TIME[0] + WORKER_TIME[1] * size
    worker = Path(__file__).with_name("c3d_worker.py")
    with tempfile.TemporaryDirectory(prefix="qpreach-c3d-") as folder:
        result = Path(folder) / "points.npz"
        try:
            done = subprocess.run(
                [sys.executable, str(worker), str(path), str(result), str(memory)],
                capture_output=True,
                text=True,
                timeout=timeout,
                check=False,
                env={**os.environ, **WORKER_ENVIRONMENT},
            )
        except subprocess.TimeoutExpired:
            raise CaptureError(f"cannot read C3D file {path}: ezc3d took more than {timeout:.0f} s") from None
        except OSError as exc:
            raise CaptureError(f"cannot read C3D file {path}: cannot start ezc3d ({exc.strerror})") from None
        if done.returncode < 0:
            name = signal.Signals(-done.returncode).name if -done.returncode in signal.valid_signals() else ""
            raise CaptureError(
                f"cannot read C3D file {path}: ezc3d crashed on it ({name or f'signal {-done.returncode}'}); "
                "the file is corrupt"
            )
        if done.returncode != 0:
            reason = " ".join(done.stderr.split()[-60:]) or f"exit status {done.returncode}"
            raise CaptureError(f"cannot read C3D file {path}: {reason}")
        with np.load(result, allow_pickle=False) as npz:
            return {key: npz[key] for key in npz.files}


def _labels(groups: list[list[str]], count: int) -> list[str]:
    labels = [label.strip() for group in groups for label in group]
    labels = labels[:count] + [f"point{k + 1}" for k in range(len(labels), count)]
    seen: dict[str, int] = {}
    unique = []
    for label in labels:  # C3D allows repeated (or blank) labels; marker names must be unique
        label = label or "point"
        seen[label] = seen.get(label, 0) + 1
        unique.append(label if seen[label] == 1 else f"{label}_{seen[label]}")
    return unique
