"""``qpreach robots``: the robot table on a few URDFs (the full sweep of example-robot-data is the app's job)."""

from __future__ import annotations

import json

from qpreach.cli import main
from qpreach.readme import markers
from qpreach.robot import example_robot_data_dir

README_START, README_END = markers("robots", "robots")

ERD = example_robot_data_dir() / "example-robot-data" / "robots"


def test_table_json_and_readme(tmp_path, capsys):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot/>")
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{README_START}\nold\n{README_END}\ntail\n")
    urdfs = [
        str(ERD / "ur_description/urdf/ur5_robot.urdf"),
        str(ERD / "solo_description/robots/solo12.urdf"),
    ]
    code = main(
        [
            "robots",
            *urdfs,
            str(broken),
            "--steps",
            "20",
            "--json",
            str(tmp_path / "r.json"),
            "--readme",
            str(readme),
        ]
    )
    assert code == 0
    rows = {row["urdf"]: row for row in json.loads((tmp_path / "r.json").read_text())["robots"]}
    ur5 = rows["ur_description/urdf/ur5_robot.urdf"]
    assert ur5["fixed"]["steps"] and (ur5["fixed"]["nq"], ur5["floating"]["nq"]) == (6, 13)
    assert rows["solo_description/robots/solo12.urdf"]["floating"]["floating_base"]
    bad = rows[str(broken)]["fixed"]
    assert not bad["loads"] and "No name given for the robot" in bad["error"]
    text = readme.read_text()
    assert "old" not in text and text.endswith("tail\n")
    assert "3 URDFs: 2 load, 2 step" in text and "| `ur_description/urdf/ur5_robot.urdf` | 6 / 6 | ✔" in text
    assert "does not load: cannot parse URDF" in capsys.readouterr().out


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["robots", "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err
    assert main(["robots", "--json", str(tmp_path / "no" / "r.json")]) == 2
    assert "--json" in capsys.readouterr().err
