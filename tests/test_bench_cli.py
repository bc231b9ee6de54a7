"""``qpreach bench`` end to end on a tiny run: JSON, README section, bad input (timings are not asserted)."""

from __future__ import annotations

import json

from qpreach.cli import main
from qpreach.readme import markers

README_START, README_END = markers("bench", "bench")


def test_bench_writes_json_and_readme(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{README_START}\nold\n{README_END}\n")
    args = [
        "bench",
        "--steps",
        "40",
        "--warmup",
        "2",
        "--repeats",
        "1",
        "--robots",
        "panda",
        "--solvers",
        "daqp",
    ]
    code = main([*args, "--no-figures", "--json", str(tmp_path / "b.json"), "--readme", str(readme)])
    assert code == 0
    report = json.loads((tmp_path / "b.json").read_text())
    (row,) = report["steps"]
    assert row["robot"] == "panda" and row["solver"] == "daqp"
    for library in ("qpreach", "qpreach-qp", "mink", "pink"):
        assert row["libraries"][library]["median_us"] > 0
    text = readme.read_text()
    assert "old" not in text and "| panda (9) | daqp |" in text
    out = capsys.readouterr().out
    assert "qpreach/" in out and "panda" in out  # the table


def test_bench_bad_input_exits_2(capsys):
    assert main(["bench", "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err
    assert main(["bench", "--solvers", "nosuch"]) == 2
    assert "unknown solver 'nosuch'" in capsys.readouterr().err
