"""Fuzzing motion files: every one-byte corruption, random bytes, truncations, and headers and arrays of the
wrong kind. Each either loads the same motion or fails with a MotionFileError naming the file; the command line
answers a bad file with one line and exit status 2."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from fuzz.inputs import examples, npz_arrays, run_cli, small_motion, write_npz
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import qpreach as qr
from qpreach.motion import Motion

FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> tuple[Path, Motion]:
    path = small_motion().save(tmp_path_factory.mktemp("motion") / "m.npz")
    return path, Motion.load(path)


def assert_same(loaded: Motion, reference: Motion) -> None:
    for name in ("t", "q", "sigma", "alpha", "active", "solver", "status"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(reference, name), err_msg=name)
    assert loaded.targets.keys() == reference.targets.keys()
    for frame in reference.targets:
        np.testing.assert_array_equal(loaded.targets[frame], reference.targets[frame])
    assert loaded.movements == reference.movements and loaded.robot == reference.robot
    assert {k: v for k, v in loaded.meta.items() if k != "file"} == {
        k: v for k, v in reference.meta.items() if k != "file"
    }


def load_or_reject(path: Path) -> Motion | None:
    """The motion in ``path``, or ``None`` after checking that the refusal is a MotionFileError naming it."""
    try:
        return Motion.load(path)
    except qr.MotionFileError as exc:
        assert str(path) in str(exc)
        return None


def test_every_one_byte_corruption_fails_cleanly_or_loads_the_same_motion(original, tmp_path):
    path, reference = original
    good = path.read_bytes()
    corrupt = tmp_path / "corrupt.npz"
    outcomes: Counter[str] = Counter()
    for offset in range(len(good)):
        data = bytearray(good)
        data[offset] ^= 0xFF
        corrupt.write_bytes(data)
        loaded = load_or_reject(corrupt)
        if loaded is not None:
            assert_same(loaded, reference)  # a byte outside what the checksums cover (e.g. a timestamp)
        outcomes["rejected" if loaded is None else "same"] += 1
    assert sum(outcomes.values()) == len(good) > 2000
    assert outcomes["rejected"] > outcomes["same"]  # the zip checksums cover the data


@settings(FUZZ, max_examples=examples(40))
@given(data=st.data())
def test_random_byte_edits_fail_cleanly_or_load_the_same_motion(original, tmp_path, data):
    path, reference = original
    good = bytearray(path.read_bytes())
    edit = data.draw(st.sampled_from(["replace", "insert", "delete", "truncate", "append"]))
    offset = data.draw(st.integers(0, len(good) - 1))
    byte = data.draw(st.integers(0, 255))
    if edit == "replace":
        good[offset] = byte
    elif edit == "insert":
        good.insert(offset, byte)
    elif edit == "delete":
        del good[offset]
    elif edit == "truncate":
        good = good[:offset]
    else:
        good += bytes(data.draw(st.binary(min_size=1, max_size=64)))
    corrupt = tmp_path / "edited.npz"
    corrupt.write_bytes(bytes(good))
    loaded = load_or_reject(corrupt)
    if loaded is not None:
        assert_same(loaded, reference)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


def header_paths(header: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path into a JSON document."""
    paths = [prefix] if prefix else []
    if isinstance(header, dict):
        for key, value in header.items():
            paths += header_paths(value, (*prefix, key))
    elif isinstance(header, list):
        for k, value in enumerate(header):
            paths += header_paths(value, (*prefix, k))
    return paths


@settings(FUZZ, max_examples=examples(60))
@given(data=st.data())
def test_headers_of_the_wrong_shape_fail_cleanly(original, tmp_path, capsys, data):
    path, _ = original
    arrays, header = npz_arrays(path)
    where = data.draw(st.sampled_from(header_paths(header)))
    parent = header
    for key in where[:-1]:
        parent = parent[key]
    if data.draw(st.booleans()):
        parent[where[-1]] = data.draw(json_values)
    elif isinstance(parent, dict):
        del parent[where[-1]]
    else:
        parent.pop(where[-1])
    edited = write_npz(tmp_path / "header.npz", arrays, header)
    motion = load_or_reject(edited)
    if motion is not None:
        try:
            motion.positions("right_hand")
        except qr.QPReachError:
            pass
    code, _, err = run_cli(capsys, "analyze", str(edited))
    assert code in (0, 2), err
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


arrays_of_any_kind = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128, np.dtype("U3")]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, max_side=6),
)


@settings(FUZZ, max_examples=examples(60))
@given(data=st.data())
def test_arrays_of_the_wrong_kind_fail_cleanly(original, tmp_path, data):
    path, _ = original
    arrays, header = npz_arrays(path)
    name = data.draw(st.sampled_from(sorted(k for k in arrays if k != "header")))
    arrays[name] = data.draw(arrays_of_any_kind)
    edited = write_npz(tmp_path / "arrays.npz", {k: v for k, v in arrays.items() if k != "header"}, header)
    motion = load_or_reject(edited)
    if motion is not None:
        try:  # what loads is usable, or says why not when the robot is rebuilt (q of another width)
            motion.positions("right_hand")
        except qr.MotionFileError as exc:
            assert "configuration coordinates" in str(exc)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda h: [1, 2], "not an object"),
        (lambda h: {**h, "meta": None}, "meta must be a dict"),
        (lambda h: {**h, "robot": "human23"}, "robot must be None"),
        (lambda h: {**h, "format_version": 0}, "invalid motion format version 0"),
        (lambda h: {**h, "format_version": -1}, "invalid motion format version -1"),
        (lambda h: {**h, "format_version": True}, "invalid motion format version True"),
        (lambda h: {**h, "format_version": "1"}, "invalid motion format version '1'"),
        (
            lambda h: {**h, "targets": ["right_hand", "left_hand"]},
            "'target_1' named by the header is missing",
        ),
        (lambda h: {**h, "movements": [{**h["movements"][0], "stop": 99}]}, "settle < 5"),
        (lambda h: {**h, "movements": [{"label": "x"}]}, "movement 'x'"),
    ],
)
def test_bad_headers_name_the_field(original, tmp_path, edit, message):
    arrays, header = npz_arrays(original[0])
    path = write_npz(tmp_path / "h.npz", {k: v for k, v in arrays.items() if k != "header"}, edit(header))
    with pytest.raises(qr.MotionFileError, match=message):
        Motion.load(path)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("t", lambda t: np.r_[t[:2], t[1], t[3:]], r"t must increase strictly: t\[2\]"),
        ("t", lambda t: np.r_[t[:2], np.nan, t[3:]], r"t\[2\] is nan"),
        ("t", lambda t: t[:, None], r"t has shape \(5, 1\)"),
        ("q", lambda q: q.astype(complex), "q must be numeric"),
        ("q", lambda q: q[:3], r"q has shape \(3, 23\); expected \(5, any\)"),
        ("sigma", lambda s: s[:, :2], "sigma has shape .* but alpha"),
        ("solver", lambda s: s[:1], "solver must be 4 strings"),
    ],
)
def test_bad_arrays_name_the_array(original, tmp_path, name, value, message):
    arrays, header = npz_arrays(original[0])
    arrays[name] = value(arrays[name])
    path = write_npz(tmp_path / "a.npz", {k: v for k, v in arrays.items() if k != "header"}, header)
    with pytest.raises(qr.MotionFileError, match=message):
        Motion.load(path)


def test_configurations_narrower_than_the_robot(original, tmp_path):
    arrays, header = npz_arrays(original[0])
    arrays["q"] = arrays["q"][:, :5]
    path = write_npz(tmp_path / "narrow.npz", {k: v for k, v in arrays.items() if k != "header"}, header)
    motion = Motion.load(path)  # the robot is rebuilt lazily, on first use
    with pytest.raises(
        qr.MotionFileError, match=r"has 23 configuration coordinates, but the motion .* has 5"
    ):
        motion.positions("right_hand")


def test_files_that_are_not_motion_files(tmp_path):
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(qr.MotionFileError, match=r"it is a NumPy \.npy array"):
        Motion.load(tmp_path / "array.npy")
    (tmp_path / "text.npz").write_text(json.dumps({"format": "qpreach-motion"}))
    with pytest.raises(qr.MotionFileError, match="not a zip archive"):
        Motion.load(tmp_path / "text.npz")
    with pytest.raises(qr.MotionFileError, match="is a folder"):
        Motion.load(tmp_path)


def test_a_file_declaring_huge_arrays_is_refused_before_reading(original, tmp_path, monkeypatch):
    monkeypatch.setattr("qpreach.motion.MAX_ARRAY_BYTES", 1000)
    with pytest.raises(qr.MotionFileError, match=r"declares .* GiB of arrays"):
        Motion.load(original[0])
