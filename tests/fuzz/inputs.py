"""Well-formed inputs the fuzz tests corrupt, and the checks every failure must pass.

The property of the fuzz suite (issue 13): every failure is a :class:`qpreach.QPReachError` whose message
names the bad input; the command line prints one line on stderr and exits 2; no file that existed is damaged.
How long the random parts run is set by ``QPREACH_FUZZ`` (``default``; ``long`` for the long runs, see
DEVELOPERS.md).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import struct
import warnings
import zipfile
from collections.abc import Iterator
from pathlib import Path

import ezc3d
import numpy as np
import pinocchio as pin

import qpreach as qr
from qpreach.cli import main
from qpreach.tracking import reach, track

#: "long" multiplies the number of random cases (hypothesis examples, corruptions) by LONG_FACTOR
LONG = os.environ.get("QPREACH_FUZZ", "default") == "long"
LONG_FACTOR = 50


def examples(default: int) -> int:
    """Hypothesis ``max_examples``: ``default`` in the default run, ``LONG_FACTOR`` times more in the long one."""
    return default * LONG_FACTOR if LONG else default


# --- well-formed inputs ------------------------------------------------------------------------------------------
def small_motion() -> qr.motion.Motion:
    """A five-sample 3 cm reach of human23's right hand, no settling (a 3 kB file: every byte of it can be
    corrupted in turn)."""
    robot = qr.load_robot("human23")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_rest)
    start = data.oMf[robot.frame_id("right_hand")]
    goal = pin.SE3(start.rotation, start.translation + np.array([0.03, 0.0, 0.0]))
    ik = qr.IK(robot, qr.FrameTask("right_hand"))
    return track(ik, robot.q_rest, [reach("go", goal, 0.1)], rate=40.0, settle=0.0)


def reach_profile(rate: float, rest: float = 0.5, duration: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and positions (m) of one 0.3 m minimum-jerk reach between rests, sampled at ``rate``."""
    t = np.arange(0.0, 2 * rest + duration, 1.0 / rate)
    tau = np.clip((t - rest) / duration, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    p = np.column_stack([0.1 + 0.3 * s, np.full_like(t, -0.1), np.full_like(t, 0.8)])
    return t, p


def write_csv(path: Path, t: np.ndarray, p: np.ndarray, time_scale: float = 1.0) -> Path:
    """``time,hand_x,hand_y,hand_z`` rows (times multiplied by ``time_scale``)."""
    rows = ["time,hand_x,hand_y,hand_z"]
    rows += [f"{tk * time_scale:.12g},{x:.6f},{y:.6f},{z:.6f}" for tk, (x, y, z) in zip(t, p, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def write_c3d(path: Path, rate: float = 200.0, frames: int = 400) -> Path:
    """A one-marker C3D file written by ezc3d (mm)."""
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("wrist",)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, 1, frames))
    points[0, 0] = 100.0 + np.arange(frames)
    points[1, 0] = 200.0
    points[2, 0] = 300.0
    c3d["data"]["points"] = points
    c3d.write(str(path))
    return path


def npz_arrays(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and the JSON header of a motion file, to be edited and written back by :func:`write_npz`."""
    with np.load(path) as npz:
        arrays = {key: npz[key] for key in npz.files}
    return arrays, json.loads(arrays["header"].tobytes().decode())


def write_npz(path: Path, arrays: dict[str, np.ndarray], header: object) -> Path:
    arrays = {**arrays, "header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    np.savez_compressed(path, **arrays)
    return path


def zip_offsets(path: Path) -> dict[str, int]:
    """Byte offsets inside a zip file: the first member's compressed data, the central directory."""
    data = path.read_bytes()
    (cd_start,) = struct.unpack("<I", data[-6:-2])  # end-of-central-directory record, no comment
    with zipfile.ZipFile(path) as archive:
        first = archive.infolist()[0]
    name_length, extra_length = struct.unpack(
        "<HH", data[first.header_offset + 26 : first.header_offset + 30]
    )
    return {"data": first.header_offset + 30 + name_length + extra_length, "central": cd_start}


# --- checks --------------------------------------------------------------------------------------------------------
def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    """``qpreach ARGV`` in this process: exit status, stdout, stderr. A numpy warning is an error here."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse
            code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str, command: str | None) -> str:
    """The message of a failed command, checked to be exactly one ``qpreach COMMAND: error:`` line
    (``qpreach: error:`` when no valid command was given)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"qpreach {command}: error: " if command else "qpreach: error: "), err
    assert "Traceback" not in err
    return lines[0]


class Hang(BaseException):
    """Raised into code that runs past its deadline (a BaseException: no ``except OSError`` or ``except
    Exception`` of the code under test can take it for an error of its own)."""


@contextlib.contextmanager
def deadline(seconds: float, what: str) -> Iterator[None]:
    """Raise :class:`Hang` if the block takes longer than ``seconds`` (e.g. it opens a FIFO and blocks), and
    again every second after, in case the code under test catches it."""

    def expired(signum: int, frame: object) -> None:
        raise Hang(f"{what} still running after {seconds} s: it hangs")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds, 1.0)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def snapshot(folder: Path) -> dict[str, str]:
    """Relative path -> what it is (the SHA-256 of a regular file's bytes, a link's target, or its kind)."""
    state = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        if path.is_symlink():
            state[key] = "link:" + os.readlink(path)
        elif path.is_file():
            state[key] = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            state[key] = "dir" if path.is_dir() else "special"
    return state


@contextlib.contextmanager
def unchanged(folder: Path, allowed: frozenset[str] = frozenset()) -> Iterator[None]:
    """Assert that nothing under ``folder`` changes (but the relative paths in ``allowed``): no file that
    existed is damaged, and no file (a temporary one included) is left behind."""
    before = snapshot(folder)
    yield
    after = snapshot(folder)
    changed = sorted(
        k for k in before.keys() | after.keys() if before.get(k) != after.get(k) and k not in allowed
    )
    assert not changed, f"changed under {folder}: {changed}"


def temporary_files(folder: Path) -> list[Path]:
    """qpreach's temporary files (``.*.tmp``) anywhere under ``folder``."""
    return sorted(p for p in folder.rglob(".*.tmp"))
