"""Population reach studies: specs, the Dask run against a serial one, resuming a killed run, the table.

A tiny spec (two ANSUR II subjects × a few targets) keeps this module within a few tens of seconds, most of it
the start of a two-worker LocalCluster.
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import qpreach as qr
from qpreach import metrics
from qpreach.cli import main
from qpreach.exceptions import TaskFileError
from qpreach.study import load_spec, percentile_subject, read_table, run_study, study_tasks
from qpreach.study.task import joint_limit_margin, weighted_path_length

ROOT = Path(__file__).resolve().parents[1]

TINY = """
name = "tiny"
task = "{task}"
rate_hz = {rate}
duration_s = {duration}
settle_max_s = 0.5

[[subjects]]
sex = "female"
percentile = 5

[[subjects]]
name = "tall"
stature_m = 1.90
mass_kg = 95.0

[targets]
reference = "seat"
heading_deg = 20.0
points = {{ near = [0.40, -0.15, 0.45], high = [0.45, -0.25, 0.75] }}
grid = {{ origin_m = [0.50, 0.0, 0.35], column_step_m = [0.0, -0.2, 0.0], row_step_m = [0.0, 0.0, 0.3], columns = 2, rows = 1 }}
"""


def write_spec(folder: Path, task: str = "position", rate: float = 100.0, duration: float = 1.0) -> Path:
    text = TINY.format(task=task, rate=rate, duration=duration)
    path = folder / f"{task}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("study")


@pytest.fixture(scope="module")
def serial(folder):
    """The tiny study run serially in this process (no Dask)."""
    return run_study(write_spec(folder), folder / "serial", workers=0, progress=False)


def assert_same_rows(a: list[dict], b: list[dict], tolerance: float = 1e-12) -> None:
    assert [r["task"] for r in a] == [r["task"] for r in b]
    assert a[0].keys() == b[0].keys()
    for left, right in zip(a, b, strict=True):
        for key, value in left.items():
            other = right[key]
            if isinstance(value, float) and isinstance(other, float):
                assert other == pytest.approx(value, rel=0.0, abs=tolerance), (left["task"], key)
            else:
                assert value == other, (left["task"], key)


# -- the population table -----------------------------------------------------------------------------------


def test_percentile_subjects_come_from_the_shipped_ansur2_table():
    women = [percentile_subject("ansur2", "female", p) for p in range(1, 100)]
    men = [percentile_subject("ansur2", "male", p) for p in range(1, 100)]
    for group in (women, men):  # percentiles of one sample never decrease
        assert all(a.stature <= b.stature and a.mass <= b.mass for a, b in itertools.pairwise(group))
    assert all(w.stature < m.stature for w, m in zip(women, men, strict=True))
    # ANSUR II working databases: women's mean stature 1628.5 mm, men's 1756.2 mm (Gordon et al. 2014); with
    # near-normal statures the median lies within a few mm of the mean
    assert women[49].stature == pytest.approx(1.6285, abs=0.005)
    assert men[49].stature == pytest.approx(1.7562, abs=0.005)
    for bad in (0, 100, 5.5, True):
        with pytest.raises(TaskFileError, match=r"whole number from 1 to 99"):
            percentile_subject("ansur2", "female", bad)
    with pytest.raises(qr.UnknownNameError, match="valid sexs: female, male"):
        percentile_subject("ansur2", "other", 5)


# -- specs ----------------------------------------------------------------------------------------------------


def test_spec_targets_in_seat_coordinates_move_with_the_hips(folder):
    spec = load_spec(write_spec(folder))
    assert [t.name for t in spec.targets] == ["near", "high", "r1c1", "r1c2"]
    tasks = study_tasks(spec)
    assert len(tasks) == 8 and tasks[0].id == "female_p05__near" and tasks[4].id == "tall__near"
    small = spec.subjects[0]
    assert (small.stature, small.mass) == (1.525, 51.3)  # ANSUR II female 5th percentile
    for task in tasks:
        seat = task.target.position
        # the seat surface lies 0.08 m (at 1.741 m, scaled with stature) below the mid-hip point
        expected = (seat[0], seat[1], seat[2] - 0.08 * task.subject.stature / 1.741)
        np.testing.assert_allclose(task.goal, expected, atol=1e-15)
    assert tasks[3].goal[1] == pytest.approx(-0.2)  # second column, one step to the right


BAD_SPECS = [
    ("colour = 'red'", r"unknown key 'colour'; valid keys: duration_s, frame, mean_speed_m_s"),
    (
        "[[subjects]]\nsex = 'female'\npercentile = 0",
        r"subjects\[2\]: percentile must be a whole number from 1 to 99, got 0",
    ),
    (
        "[[subjects]]\nsex = 'male'\npercentile = 100",
        r"percentile must be a whole number from 1 to 99, got 100",
    ),
    (
        "[[subjects]]\nsex = 'male'\npercentile = 50\nheight = 2",
        r"subjects\[2\]: unknown key 'height'; valid keys: mass_kg, name",
    ),
    ("[[subjects]]\nsex = 'x'\npercentile = 50", r"unknown sex 'x'; valid sexs: female, male"),
    ("[[subjects]]\nstature_m = 3.0\nmass_kg = 70", r"human23 stature must be a number from 1.0 to 2.3 m"),
]


@pytest.mark.parametrize(("addition", "message"), BAD_SPECS)
def test_bad_spec_gives_one_clear_line(folder, capsys, addition, message):
    path = write_spec(folder)
    text = path.read_text()
    if addition.startswith("[[subjects]]"):
        text = text.replace("[targets]", addition + "\n\n[targets]")
    else:
        text = addition + "\n" + text
    path.write_text(text)
    with pytest.raises(TaskFileError, match=message):
        load_spec(path)
    assert main(["study", str(path), "--out", str(folder / "bad"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpreach study: error: ") and err.count("\n") == 1
    assert not (folder / "bad" / "results.parquet").exists()


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "points = { near = [0.40, -0.15, 0.45], high = [0.45, -0.25, 0.75] }\ngrid",
            "points = {}\nxgrid",
            "unknown key 'xgrid'",
        ),
        ("points = { near = [0.40, -0.15, 0.45], high = [0.45, -0.25, 0.75] }\n", "points = {}\n", None),
        ("columns = 2", "columns = 0", r"'columns' must be at least 1, got 0"),
        ("near = [0.40, -0.15, 0.45]", "near = [0.40, -0.15]", r"'points.near' must be 3 finite numbers"),
        ('reference = "seat"', 'reference = "table"', r"reference 'table' is not one of seat, world"),
        ('task = "position"', 'task = "walk"', r"task 'walk' is not one of position, pose"),
        ("duration_s = 1.0", "duration_s = -1.0", r"'duration_s' must be a finite number > 0"),
        ('name = "tiny"', 'name = "tiny"\nframe = "palm"', r"unknown frame 'palm'; valid frames: c7"),
        (
            'name = "tiny"',
            'name = "tiny"\npopulation = "nhanes"',
            r"unknown population 'nhanes'; valid populations: ansur2",
        ),
    ],
)
def test_bad_targets_and_settings(folder, old, new, message):
    path = write_spec(folder)
    text = path.read_text()
    assert old in text
    text = text.replace(old, new)
    if message is None:  # no points and no grid: an empty target list
        text = text.split("grid = ")[0]
        message = r"the target list is empty"
    path.write_text(text)
    with pytest.raises(TaskFileError, match=message):
        load_spec(path)


def test_unknown_spec_file_and_bad_worker_counts(folder, capsys):
    assert main(["study", str(folder / "none.toml"), "--out", str(folder / "x")]) == 2
    assert "study spec not found" in capsys.readouterr().err
    shipped = load_spec("study_shelf")  # a shipped spec by name: 6 ANSUR II subjects × a 7 × 5 shelf
    assert len(shipped.subjects) == 6 and len(shipped.targets) == 35
    assert [(s.sex, s.percentile) for s in shipped.subjects][::5] == [("female", 5), ("male", 95)]
    spec = write_spec(folder)
    assert main(["study", str(spec), "--out", str(folder / "x"), "--workers", "-1"]) == 2
    assert "--workers must be ≥ 0" in capsys.readouterr().err
    assert (
        main(
            [
                "study",
                str(spec),
                "--out",
                str(folder / "x"),
                "--workers",
                "1",
                "--scheduler",
                "tcp://127.0.0.1:1",
            ]
        )
        == 2
    )
    assert "not both" in capsys.readouterr().err


def test_a_scheduler_that_does_not_answer(folder, capsys):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    started = time.monotonic()
    argv = ["study", str(write_spec(folder)), "--out", str(folder / "nowhere"), "--no-progress"]
    assert main([*argv, "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "1"]) == 2
    assert time.monotonic() - started < 30
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at 'tcp://127.0.0.1:{port}' within 1 s" in err
    assert err.count("\n") == 1


# -- runs -----------------------------------------------------------------------------------------------------


def test_the_dask_run_equals_the_serial_run(folder, serial):
    dask = run_study(write_spec(folder), folder / "dask", workers=2, progress=False, figures=False)
    assert dask.timings["workers"] == 2 and dask.timings["cluster"] == "LocalCluster(2 workers)"
    assert sorted(dask.computed) == sorted(serial.computed) and len(dask.computed) == 8
    assert_same_rows(serial.rows, dask.rows)


def test_an_existing_scheduler(folder, serial):
    """``scheduler=``: the address of a cluster started elsewhere (here one worker thread in this process)."""
    import logging

    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:  # fmt: skip
        result = run_study(
            write_spec(folder),
            folder / "remote",
            scheduler=cluster.scheduler_address,
            progress=False,
            figures=False,
        )
    assert result.timings["cluster"] == cluster.scheduler_address and result.timings["workers"] == 1
    assert_same_rows(serial.rows, result.rows)


def test_rows_hold_every_movement_metric_and_the_study_columns(serial):
    rows = serial.rows
    t = np.linspace(0.0, 1.0, 11)
    keys = metrics.movement_metrics(t, np.c_[t, t**2, 0 * t], np.repeat(np.eye(3)[None], 11, axis=0)).keys()
    for row in rows:
        assert set(keys) <= set(row)  # new metrics of movement_metrics appear without touching the study
        assert row["error"] is None
        assert row["reached"] == (row["final_position_error"] <= 1e-3)
        assert row["dr_max"] is None  # position task
        assert row["reach_duration"] == 1.0
        assert row["joint_path_length"] > 0 and math.isfinite(row["min_limit_margin"])
    near = {r["subject"]: r for r in rows if r["target"] == "near"}
    assert near["female_p05"]["reached"] and near["tall"]["reached"]
    assert near["female_p05"]["linearity_index"] < 5.0  # the comfortable workspace: a straight reach
    assert near["female_p05"]["stature_m"] == 1.525 and near["tall"]["percentile"] is None


def test_pose_study_measures_the_rotation(folder):
    path = write_spec(folder, task="pose")
    result = run_study(path, folder / "pose", workers=0, progress=False, figures=False)
    near = next(r for r in result.rows if r["task"] == "female_p05__near")
    assert near["final_orientation_error"] is not None and near["dr_max"] is not None
    assert near["rotation_angle"] > np.radians(5.0)  # the hand turns toward its 20° heading


def test_resume_after_a_killed_run_recomputes_only_what_is_missing(folder, serial):
    spec = write_spec(folder, rate=200.0, duration=2.0)  # slower tasks, so that the kill lands mid-run
    out = folder / "killed"
    command = [sys.executable, "-m", "qpreach.cli", "study", str(spec), "--out", str(out), "--workers", "0",
               "--no-progress", "--no-figures"]  # fmt: skip
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    parts = out / "parts"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if len(list(parts.glob("*.json"))) >= 2:
                break
            time.sleep(0.005)
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL, process.stderr.read().decode()
    finished = {p.stem: p.read_bytes() for p in parts.glob("*.json")}
    assert 2 <= len(finished) < 8, "the run ended before it was killed: make its tasks slower"
    assert not (out / "results.parquet").exists()

    result = run_study(spec, out, workers=0, progress=False, figures=False)
    assert sorted(result.reused) == sorted(finished)
    assert len(result.computed) == 8 - len(finished) and not set(result.computed) & set(finished)
    assert {p.stem: p.read_bytes() for p in parts.glob("*.json") if p.stem in finished} == finished
    assert not list(parts.glob(".*.tmp"))
    fresh = run_study(spec, folder / "fresh", workers=0, progress=False, figures=False)
    assert_same_rows(fresh.rows, result.rows, tolerance=0.0)
    again = run_study(spec, out, workers=0, progress=False, figures=False)
    assert again.computed == [] and len(again.reused) == 8


def test_a_changed_spec_recomputes_only_the_changed_tasks(folder, serial):
    spec = write_spec(folder)
    text = spec.read_text().replace("stature_m = 1.90", "stature_m = 1.85")
    changed = folder / "changed.toml"
    changed.write_text(text)
    out = folder / "changed"  # a copy of the serial study: its female subject is unchanged
    shutil.copytree(folder / "serial", out)
    result = run_study(changed, out, workers=0, progress=False, figures=False)
    assert sorted(result.computed) == sorted(t for t in serial.computed if t.startswith("tall__"))
    rows = read_table(out / "results.parquet")
    assert len(rows) == 8 and {r["stature_m"] for r in rows if r["subject"] == "tall"} == {1.85}


def test_figures_summary_and_readme(folder, serial, capsys):
    out = folder / "serial"
    for name in ("envelope.png", "li_distribution.png"):
        assert (out / name).stat().st_size > 10_000
    summary = (out / "summary.md").read_text()
    rows = serial.rows
    for subject in ("female P5", "tall"):
        line = next(x for x in summary.splitlines() if x.startswith(f"| {subject} "))
        name = "female_p05" if subject == "female P5" else "tall"
        reached = sum(r["reached"] for r in rows if r["subject"] == name)
        assert f"| {reached}/4 |" in line
    missed = sum(not r["reached"] for r in rows)
    assert (f"Not reached: {missed} of 8;" in summary) if missed else ("Every target reached." in summary)
    readme = folder / "README.md"
    from qpreach.readme import markers

    README_START, README_END = markers("study", "study tasks/study_shelf.toml --out docs/study")

    readme.write_text(f"# x\n\n{README_START}\nOLD SECTION\n{README_END}\n\nafter\n")
    argv = ["study", str(write_spec(folder)), "--out", str(out), "--workers", "0", "--no-progress"]
    assert main([*argv, "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert (
        "OLD SECTION" not in text and "| female P5 |" in text and "![envelope](serial/envelope.png)" in text
    )
    assert text.endswith("after\n")
    assert "8 tasks (0 computed, 8 reused) on serial" in capsys.readouterr().err


# -- the measurements of a row --------------------------------------------------------------------------------


def test_joint_limit_margin_and_weighted_path_length():
    robot = qr.load_robot("human23")
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q = np.tile(robot.q_rest, (3, 1))
    iq = robot.model.idx_qs[robot.model.getJointId("right_elbow_flexion")]
    q[1, iq] = hi[iq] - 0.01  # 0.01 rad below the elbow's flexion limit
    margin, joint = joint_limit_margin(robot, q)
    assert joint == "right_elbow_flexion" and margin == pytest.approx(0.01)
    assert joint_limit_margin(robot, np.clip(q, lo, hi))[0] >= 0.0

    # a straight joint path: its W-length is ∫ √(dᵀ W(q(s)) d) ds, here by scipy's quad on crba
    from scipy.integrate import quad

    start, d = robot.q_rest, np.zeros(robot.nq)
    d[robot.model.idx_qs[robot.model.getJointId("right_shoulder_flexion")]] = 1.2
    d[robot.model.idx_qs[robot.model.getJointId("lumbar_flexion")]] = 0.3

    def speed(s: float) -> float:
        M = pin.crba(robot.model, robot.model.createData(), start + s * d)
        M = np.triu(M) + np.triu(M, 1).T
        return float(np.sqrt(d @ (M * robot.nv / np.trace(M)) @ d))

    exact = quad(speed, 0.0, 1.0, epsabs=1e-12)[0]
    path = start + np.linspace(0.0, 1.0, 201)[:, None] * d
    assert weighted_path_length(robot, path, "inertia") == pytest.approx(exact, rel=1e-4)
    assert weighted_path_length(robot, path, "identity") == pytest.approx(np.linalg.norm(d), rel=1e-12)


@pytest.mark.slow
def test_bench_times_serial_one_and_two_workers(folder, capsys):
    import json

    from qpreach.readme import markers

    BENCH_START, BENCH_END = markers("study-bench", "study tasks/study_shelf.toml --out docs/study --bench")

    readme = folder / "BENCH.md"
    readme.write_text(f"{BENCH_START}\n{BENCH_END}\n")
    out = folder / "bench"
    argv = ["study", str(write_spec(folder)), "--out", str(out), "--bench", "--no-progress"]
    assert main([*argv, "--readme", str(readme)]) == 0
    runs = json.loads((out / "bench.json").read_text())["runs"]
    assert [r["workers"] for r in runs] == [0, 1, 2]
    for run in runs:
        assert run["computed"] == 8 and run["reused"] == 0  # each run from scratch
        assert 0 < run["task_cpu_s_median"] and 100 < run["bytes_in_per_task"] < 10_000
    assert not (out / "results.parquet").exists()  # the timed runs go to temporary folders
    rows = [line for line in readme.read_text().splitlines() if line.startswith("| ")]
    assert len(rows) == 4 and rows[1].startswith("| 0 (serial, no Dask) |")
    capsys.readouterr()
