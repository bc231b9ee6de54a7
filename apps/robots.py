"""``qpreach robots``: load every URDF of example-robot-data as a user would, and say which load and step.

For each URDF (or the ones given): ``load_robot(path)`` (fixed base, mimic joints on) and
``load_robot(path, floating_base=True)``; for each model that loads, ``steps`` IK steps (inertia metric, the
default solver, no filter) of a position task on the default end effector toward a target 5 cm away
(+x, +y, +z in equal parts). A model *steps* when every step returns finite joint values inside the limits;
the table gives the end-effector error left after the steps. ``--readme`` rewrites the README's robot table,
``--json`` writes every row with the warnings loading gave.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path
from typing import Any

#: the README section this command rewrites (``--readme``), see :mod:`qpreach.readme`
README_SECTION = "robots"
OFFSET = 0.05  # m, distance of the step target from the end effector
DT = 0.01  # s


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "urdfs", nargs="*", metavar="URDF", help="URDF files (default: every example-robot-data URDF)"
    )
    parser.add_argument("--steps", type=int, default=100, help="IK steps per model (default: 100)")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    parser.add_argument("--readme", metavar="FILE", help="rewrite the robot table of this README")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    import qpreach as qr
    from qpreach.robot import example_robot_data_dir

    if args.steps < 1:
        raise qr.InvalidParameterError(f"--steps must be >= 1, got {args.steps}")
    for option in ("json", "readme"):
        _check_output(getattr(args, option), f"--{option}")
    root = example_robot_data_dir() / "example-robot-data" / "robots"
    paths = [Path(p) for p in args.urdfs] or sorted(root.rglob("*.urdf"))
    rows = []
    for path in tqdm(paths, desc="robots", unit="urdf"):
        label = str(path.relative_to(root)) if path.is_relative_to(root) else str(path)
        results = {kind: _try(qr, path, kind == "floating", args.steps) for kind in ("fixed", "floating")}
        for result in results.values():  # messages name the URDF as the table does, not by its install path
            if "error" in result:
                result["error"] = (
                    result["error"].replace(str(path.resolve()), label).replace(str(path), label)
                )
        rows.append({"urdf": label, **results})
    table = _markdown(rows, args.steps, "" if args.urdfs else " of example-robot-data")
    print(table, end="")
    if args.json:
        from qpreach.atomic import atomic_write_text

        atomic_write_text(
            args.json, json.dumps({"steps": args.steps, "robots": rows}, indent=1) + "\n", qr.QPReachError
        )
        print(f"wrote {args.json}")
    if args.readme:
        from qpreach.readme import rewrite_section

        rewrite_section(Path(args.readme), README_SECTION, "robots", table)
        print(f"rewrote the robot table of {args.readme}")
    return 0


def _check_output(path: str | None, option: str) -> None:
    import qpreach as qr

    if path is not None and not Path(path).resolve().parent.is_dir():
        raise qr.InvalidParameterError(
            f"{option} {path!r}: folder {str(Path(path).resolve().parent)!r} does not exist"
        )


def _try(qr: Any, path: Path, floating: bool, steps: int) -> dict[str, Any]:
    """Load ``path`` and step it; every failure is a row, never an exception."""
    import numpy as np
    import pinocchio as pin

    row: dict[str, Any] = {"loads": False, "steps": False}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", qr.exceptions.RobotLoadWarning)
        try:
            robot = qr.load_robot(path, floating_base=floating)
        except qr.QPReachError as exc:
            row["error"] = str(exc)
            return row
    row.update(
        loads=True,
        nq=robot.nq,
        nv=robot.nv,
        floating_base=robot.floating_base,
        end_effector=robot.end_effector,
        mimic=len(robot.mimic),
        locked=sorted(robot.locked),
        armature=sorted(robot.armature),
        warnings=[str(w.message) for w in caught],
    )
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_rest)
    start = data.oMf[robot.frame_id(robot.end_effector)].copy()
    target = pin.SE3(start.rotation, start.translation + OFFSET / np.sqrt(3.0))
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    try:
        task = qr.FrameTask(robot.end_effector, position_cost=1.0)
        task.set_target(target)
        ik = qr.IK(robot, task, metric="inertia")
        q = robot.q_rest
        for _ in range(steps):
            q = ik.step(q, DT).q
            if not np.all(np.isfinite(q)) or np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
                row["error"] = "a step left the limits or returned non-finite values"
                return row
    except qr.QPReachError as exc:
        row["error"] = str(exc)
        return row
    pin.framesForwardKinematics(robot.model, data, q)
    row.update(
        steps=True,
        error_mm=1e3
        * float(
            np.linalg.norm(data.oMf[robot.frame_id(robot.end_effector)].translation - target.translation)
        ),
    )
    return row


def _cell(result: dict[str, Any]) -> tuple[str, str]:
    if not result["loads"]:
        return "–", "does not load: " + result["error"].split(";")[0].replace("|", "/")
    dof = f"{result['nq']} / {result['nv']}"
    if not result["steps"]:
        return dof, "does not step: " + result["error"].split(";")[0].replace("|", "/")
    return dof, f"✔ {result['error_mm']:.2g} mm"


def _markdown(rows: list[dict[str, Any]], steps: int, of: str) -> str:
    loads = sum(r["fixed"]["loads"] for r in rows)
    stepped = sum(r["fixed"]["steps"] for r in rows)
    floating = sum(r["floating"]["steps"] for r in rows)
    lines = [
        f"{len(rows)} URDFs{of}: {loads} load, {stepped} step with a fixed base and {floating} with "
        f"`floating_base=True` ({steps} IK steps at {1 / DT:g} Hz, inertia metric, toward a target {OFFSET * 100:g} cm "
        "from the default end effector; the cell gives the distance left, limits held at every step).",
        "",
        "| URDF | nq / nv | fixed base: steps, mm left | nq / nv floating | floating base: steps, mm left | mimic "
        "| locked | armature | end effector |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        fixed, free = row["fixed"], row["floating"]
        dof, status = _cell(fixed)
        dof_f, status_f = _cell(free)
        extra = [
            str(fixed.get("mimic", "")) if fixed["loads"] else "",
            str(len(fixed.get("locked", []))) if fixed["loads"] else "",
            str(len(fixed.get("armature", []))) if fixed["loads"] else "",
            f"`{fixed['end_effector']}`" if fixed["loads"] else "",
        ]
        lines.append(
            f"| `{row['urdf']}` | {dof} | {status} | {dof_f} | {status_f} | " + " | ".join(extra) + " |"
        )
    return "\n".join(lines) + "\n"
