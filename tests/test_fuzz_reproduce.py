"""Kill and rerun: ``qpreach reproduce`` killed with SIGKILL while it writes, then run again, leaves every
output complete and valid, and no temporary file (the rerun removes those of the killed runs)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from PIL import Image

from qpreach.atomic import temporary_prefix
from qpreach.motion import Motion

MOTIONS = ("test1", "test2", "exp2", "exp3", "test2_unfiltered")


def start(out: Path) -> subprocess.Popen:
    command = [sys.executable, "-m", "qpreach.cli", "reproduce", "--no-viewer", "--out", str(out)]
    with open(out.parent / "stderr.txt", "w") as log:  # a file, not a pipe: progress bars never block the run
        return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log)


def kill_while_writing(out: Path, finished_before: int, timeout: float = 120.0) -> list[str]:
    """Start a reproduction and SIGKILL it as soon as it has a temporary file open after ``finished_before``
    outputs are written; returns the temporary files the kill left."""
    process = start(out)
    deadline = time.monotonic() + timeout
    try:
        while process.poll() is None and time.monotonic() < deadline:
            done = [p for p in out.glob("*") if not p.name.startswith(".")] if out.exists() else []
            if len(done) >= finished_before and list(out.glob(".*.tmp")):
                process.send_signal(signal.SIGKILL)
                break
            time.sleep(0.001)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL, "the reproduction ended before it could be killed"
    return sorted(p.name for p in out.glob(".*.tmp"))


def test_reproduce_killed_while_writing_then_rerun(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    left = kill_while_writing(out, finished_before=0)  # during the first motion file
    left += kill_while_writing(out, finished_before=len(MOTIONS) - 1)  # among the later outputs
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    planted = out / f".speed_test2.png.{temporary_prefix(int(dead.stdout))}k1ll3d.tmp"  # a stale one for sure
    planted.write_bytes(b"")

    rerun = start(out)
    rerun.wait(timeout=300)
    assert rerun.returncode == 0, (tmp_path / "stderr.txt").read_text()

    print(f"temporary files left by the kills: {left}")
    assert list(out.glob(".*.tmp")) == [], f"left by the kills: {left}"
    report = json.loads((out / "results.json").read_text())
    assert [e["name"] for e in report["experiments"]] == ["test1", "test2", "exp2", "exp3"]
    for name in MOTIONS:
        motion = Motion.load(out / f"{name}.npz")
        assert motion.t.size > 100 and motion.movements
    assert report["figures"] and (out / "results.md").read_text().count("|") > 50
    for figure in report["figures"]:
        with Image.open(out / figure) as image:
            image.verify()
