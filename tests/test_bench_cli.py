"""``qpreach bench`` end to end on a tiny run: JSON, README section, bad input (timings are not asserted)."""

from __future__ import annotations

import json

from qpreach.cli import main
from qpreach.readme import markers

README_START, README_END = markers("bench", "bench")


def test_bench_writes_json_and_readme(tmp_path, capsys):
    """Two scenes, two backends (the backend table on the joint held on its limit): every library timed, the QP
    path's columns filled where qpreach took it, the README section rewritten."""
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{README_START}\nold\n{README_END}\n")
    args = ["bench", "--steps", "40", "--warmup", "2", "--repeats", "1", "--scenes", "panda", "human23-limit"]
    args += [
        "--solvers",
        "daqp",
        "quadprog",
        "--no-figures",
        "--json",
        str(tmp_path / "b.json"),
        "--readme",
        str(readme),
    ]
    assert main(args) == 0
    report = json.loads((tmp_path / "b.json").read_text())
    assert [row["scene"] for row in report["steps"]] == ["panda", "human23-limit"]
    assert {row["solver"] for row in report["steps"]} == {"daqp"}
    assert [row["solver"] for row in report["backends"]["rows"]] == ["daqp", "quadprog"]
    for row in report["steps"] + report["backends"]["rows"]:
        libs = row["libraries"]
        for library in ("qpreach", "qpreach-qp", "mink", "pink"):
            assert libs[library]["median_us"] > 0
        if libs["qpreach"]["closed_form_fraction"] < 1.0:  # the QP path was taken: both sides timed on it
            assert libs["qpreach"]["qp_steps_median_us"] > 0 and libs["mink"]["qp_steps_median_us"] > 0
    limit = report["steps"][1]["libraries"]["qpreach"]
    assert (
        limit["closed_form_fraction"] == 0.0
    )  # the wrist on its limit, pulled past it: the QP at every step
    text = readme.read_text()
    assert "old" not in text and "| panda (9) |" in text and "| human23-limit (23) | 0 % |" in text
    assert "| quadprog |" in text
    out = capsys.readouterr().out
    assert "all/mink" in out and "human23-limit" in out  # the table


def test_bench_bad_input_exits_2(capsys):
    assert main(["bench", "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err
    assert main(["bench", "--solvers", "nosuch"]) == 2
    assert "unknown solver 'nosuch'" in capsys.readouterr().err
