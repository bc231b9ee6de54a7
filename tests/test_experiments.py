"""The paper's experiments at a coarse rate (50 Hz), with the single shipped tuning (issue: reproduction).

The full-rate run is ``qpreach reproduce``; the tracking is rate-independent, so the properties hold here too.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import qpreach as qr
from qpreach.experiment import available_experiments, load_experiment, load_tuning, run_experiment

RATE = 50.0
PAPER_TEST2_BAND = (
    13.65,
    22.47,
)  # captured LI range of the paper's test 2 (paper section II.D)


@pytest.fixture(scope="module")
def results():
    tuning = load_tuning()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an unreached goal would warn: make it fail here
        runs = {name: run_experiment(name, tuning, rate=RATE) for name in ("test1", "test2", "exp2", "exp3")}
        runs["test2_unfiltered"] = run_experiment(
            "test2", tuning._replace(filter=qr.SigmaFilter(0.0, 0.0)), rate=RATE
        )
    return runs


def test_shipped_experiments():
    assert available_experiments() == ["exp2", "exp3", "test1", "test2"]


def test_test1_reaches_are_straight_with_bell_shaped_speed(results):
    reaches = results["test1"].studied()
    assert len(reaches) == 7
    for m in reaches:
        assert m.metrics["linearity_index"] < 5.0, m.movement.label
        # minimum jerk: peak speed 1.875 × mean, at mid-movement, symmetric (a bell)
        assert abs(m.metrics["speed_peak_ratio"] - 1.875) < 0.15, m.movement.label
        # progress within 0.05 RMS of the minimum-jerk law (constant speed is 0.104 away)
        assert m.metrics["time_profile_error"] < 0.05, m.movement.label


def test_test2_curvature_comes_from_the_filter(results):
    (filtered,) = results["test2"].studied()
    (unfiltered,) = results["test2_unfiltered"].studied()
    lo, hi = PAPER_TEST2_BAND
    assert lo <= filtered.metrics["linearity_index"] <= hi
    assert unfiltered.metrics["linearity_index"] < 2.0
    # the filter acted: the smallest singular value started below the threshold and was damped
    motion, eps = results["test2"].motion, results["test2"].tuning.filter.threshold
    assert motion.sigma[0, -1] < eps and motion.alpha[0, -1] > 0
    assert not results["test2_unfiltered"].motion.alpha.any()


def test_rotations_stay_on_the_geodesic(results):
    (rotation,) = results["exp2"].studied()
    assert rotation.metrics["rotation_angle"] == pytest.approx(np.pi / 2, abs=0.02)
    assert rotation.metrics["linearity_index"] is None  # a pure rotation has no path shape
    moves = results["exp3"].studied()
    assert [m.movement.label for m in moves] == ["E→B", "B→D", "D→F", "F→C", "C→E", "E→A", "A→F"]
    for m in [rotation, *moves]:
        assert m.metrics["dr_max"] < 0.05, m.movement.label


def test_every_movement_ends_on_target_inside_the_limits(results):
    for name, result in results.items():
        model = result.motion.load_robot().model
        q = result.motion.q
        assert np.all(q >= model.lowerPositionLimit - 1e-9) and np.all(
            q <= model.upperPositionLimit + 1e-9
        ), name
        for m in result.movements:
            assert m.movement.reached, (name, m.movement.label)
            assert m.movement.final_position_error <= 1e-3
            assert (m.movement.final_orientation_error or 0.0) <= 1e-2


def test_task_file_errors(tmp_path):
    with pytest.raises(qr.UnknownNameError, match="exp3, test1"):
        load_experiment("exp9")
    path = tmp_path / "bad.toml"
    path.write_text("name = 'x'\n[[[broken")
    with pytest.raises(qr.TaskFileError, match="cannot read"):
        load_experiment(path)
    path.write_text(
        'name = "x"\nrobot = "human23"\nframe = "right_hand"\ntask = "position"\nrate_hz = 50\n'
        'duration_s = 1.0\n[targets]\nA = { position_m = [0.3, -0.2, 0.3] }\n[sequence]\ntargets = ["A", "B"]\n'
    )
    with pytest.raises(qr.TaskFileError, match="unknown target 'B'; targets: A"):
        load_experiment(path)
    path.write_text(path.read_text().replace('task = "position"', 'task = "dance"'))
    with pytest.raises(qr.TaskFileError, match="position, orientation, pose"):
        load_experiment(path)
    with pytest.raises(qr.TaskFileError, match="not found"):
        load_experiment(tmp_path / "missing.toml")


def test_unknown_task_file_keys_name_the_valid_keys(tmp_path):
    good = (
        'name = "x"\nrobot = "human23"\nframe = "right_hand"\ntask = "position"\nrate_hz = 50\n'
        'duration_s = 1.0\n[targets]\nA = { position_m = [0.3, -0.2, 0.3] }\n[sequence]\ntargets = ["A"]\n'
    )
    path = tmp_path / "keys.toml"
    for text, match in (
        (good.replace("rate_hz", "rate"), "unknown key 'rate' in the top level; valid keys: name, title"),
        (good + "aproach = true\n", "unknown key 'aproach' in \\[sequence\\]; valid keys: targets, approach"),
        (good.replace("position_m", "pos_m"), "target 'A' has unknown key 'pos_m'; valid keys: position_m"),
    ):
        path.write_text(text)
        with pytest.raises(qr.TaskFileError, match=match):
            load_experiment(path)
    tuning = tmp_path / "tuning.toml"
    base = "[filter]\nthreshold = 0.4\nmax_damping = 16\n[task]\nlength_scale_m_per_rad = 0.15\n"
    base += "feedback_gain_per_s = 10\n[posture]\ngain_per_s = 2\ncost = 0.01\n"
    for text, match in (
        (
            base + "[relase]\n",
            "unknown key 'relase' in the top level; valid keys: filter, task, posture, step",
        ),
        (
            base + "[release]\nhold = 0.1\n",
            "unknown key 'hold' in \\[release\\]; valid keys: mechanism, hold_gain",
        ),
        (base + "[release]\nmechanism = 'jolt'\n", "release mechanism 'jolt'.*handover, none"),
        (base + "[release]\nhold_gain = 2.0\n", "hold_gain must be in \\(0, 1\\)"),
        (
            base.replace("cost = 0.01", "cost = 0.01\nlaw = 'ramp'"),
            "law .ramp. is not one of constant, moving",
        ),
    ):
        tuning.write_text(text)
        with pytest.raises(qr.QPReachError, match=match):
            load_tuning(tuning)
    tuning.write_text(
        base + "[release]\nmechanism = 'handover'\n[posture.joint_gain_per_s]\n'*_wrist_*' = 40\n"
    )
    loaded = load_tuning(tuning)
    assert loaded.release.mechanism == "handover" and loaded.posture_law == "constant"


def test_user_task_file_runs(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        'name = "mine"\nrobot = "human23"\nframe = "right_hand"\ntask = "position"\nrate_hz = 50\n'
        "duration_s = 0.8\n[targets]\nA = { position_m = [0.35, -0.15, 0.28] }\n"
        'B = { position_m = [0.35, 0.0, 0.28] }\n[sequence]\ntargets = ["A", "B"]\napproach = true\n'
    )
    result = run_experiment(load_experiment(path), rate=50.0)
    assert [m.movement.label for m in result.movements] == ["start→A", "A→B"]
    assert result.movements[0].movement.approach and not result.movements[1].movement.approach
    end = result.motion.positions("right_hand")[-1]
    np.testing.assert_allclose(end, [0.35, 0.0, 0.28], atol=1e-3)
