"""Fuzzing the tuning and task files (TOML): values of the wrong type, missing keys and tables, broken
syntax, invalid UTF-8. Each file is read or refused with a TaskFileError (or another QPReachError) that
names the file and says what is wrong in TOML terms: no raw exception, no Python class repr."""

from __future__ import annotations

import re
import warnings

import pytest
from fuzz.inputs import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpreach as qr
from qpreach.experiment import available_experiments, load_experiment, load_tuning, task_file

FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

#: TOML values of every kind (and a few that are not TOML)
LITERALS = [
    '"abc"',
    '""',
    "5",
    "-1",
    "0",
    "nan",
    "inf",
    "-inf",
    "1e300",
    "true",
    "[1, 2]",
    "[]",
    '["a"]',
    "{ a = 1 }",
    "{}",
    "1979-05-27",
    "07:32:00",
    "not toml",
    "[[1], [2, [3]]]",
]
FILES = ["tuning", *available_experiments()]


def mutate(data: st.DataObject, text: str) -> str:
    lines = text.splitlines()
    assignments = [k for k, line in enumerate(lines) if re.match(r"^\s*[\w\"*.-]+\s*=", line)]
    edit = data.draw(st.sampled_from(["value", "value", "delete", "table", "truncate", "duplicate"]))
    if edit == "value":
        k = data.draw(st.sampled_from(assignments))
        key = lines[k].split("=", 1)[0]
        lines[k] = f"{key}= {data.draw(st.sampled_from(LITERALS))}"
    elif edit == "delete":
        del lines[data.draw(st.sampled_from(assignments))]
    elif edit == "table":
        headers = [k for k, line in enumerate(lines) if line.startswith("[")] or [0]
        k = data.draw(st.sampled_from(headers))
        key = data.draw(
            st.sampled_from(["filter", "task", "posture", "step", "targets", "sequence", "layout"])
        )
        lines[k] = f"{key} = {data.draw(st.sampled_from(LITERALS))}"
    elif edit == "truncate":
        return text[: data.draw(st.integers(0, len(text)))]
    else:
        k = data.draw(st.sampled_from(assignments))
        lines.insert(k, lines[k])
    return "\n".join(lines) + "\n"


def read(name: str, path) -> None:
    reader = load_tuning if name == "tuning" else load_experiment
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            reader(path)
        except qr.QPReachError as exc:
            message = str(exc)
            assert "<class" not in message, message
            assert str(path) in message or "unknown" in message, message


@settings(FUZZ, max_examples=examples(150))
@given(name=st.sampled_from(FILES), data=st.data())
def test_mutated_task_files(tmp_path, name, data):
    path = tmp_path / f"{name}.toml"
    path.write_text(mutate(data, task_file(f"{name}.toml").read_text(encoding="utf-8")), encoding="utf-8")
    read(name, path)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda t: re.sub(r"(?m)^threshold = .*$", 'threshold = "0.4"', t),
            r"'threshold' must be a number, got '0.4' \(a string\)",
        ),
        (
            lambda t: re.sub(r"(?m)^threshold = .*$", "threshold = true", t),
            r"'threshold' must be a number, got True \(true or false\)",
        ),
        (
            lambda t: re.sub(r"(?m)^metric = .*$", "metric = 1", t),
            r"'metric' must be a string, got 1 \(an integer\)",
        ),
        (
            lambda t: t.replace('[step]\nmetric = "inertia"\nsolver = "daqp"', "").replace(
                "[filter]", "step = 5\n[filter]"
            ),
            r"\[step\] must be a table, got 5 \(an integer\)",
        ),
        (
            lambda t: t.replace("[posture.joint_gain_per_s]", "[posture.joint_gain_per_s.x]"),
            r"must be a number, got \{",
        ),
    ],
)
def test_tuning_type_errors_speak_toml(tmp_path, edit, message):
    path = tmp_path / "tuning.toml"
    path.write_text(edit(task_file("tuning.toml").read_text(encoding="utf-8")), encoding="utf-8")
    with pytest.raises(qr.TaskFileError, match=message):
        load_tuning(path)


def test_tuning_file_of_invalid_utf8_and_not_a_file(tmp_path):
    path = tmp_path / "tuning.toml"
    path.write_bytes(task_file("tuning.toml").read_bytes().replace(b"threshold", b"thr\xe9shold"))
    with pytest.raises(qr.TaskFileError, match=r"tuning.toml is not UTF-8 text: byte b'\\xe9' at offset \d+"):
        load_tuning(path)
    with pytest.raises(qr.TaskFileError, match="is a folder"):
        load_tuning(tmp_path)
