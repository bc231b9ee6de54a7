"""``qpreach interact [--robot human23] [--tuning FILE] [--task FILE | --obstacles FILE] [--host] [--port]``.

A live reach session. Serves a page with the robot and a transform gizmo at its hand. Drag the gizmo and
release it: the hand reaches it along the geodesic with minimum jerk, through the filtered step, in real time,
with σ, α and the hand speed plotted live. The step avoids collisions as the tuning's ``[collision]`` says (the
robot's own geometry) and the obstacles of ``--task`` (a task file or a shipped experiment's name: its
``[[obstacle]]`` tables and its robot) or ``--obstacles`` (a file of ``[[obstacle]]`` tables); they are drawn,
with the pairs within detection distance. The panel switches the filter, the metric (inertia / identity) and
the task (position / pose); Save writes the reaches as a motion file that ``qpreach view`` scrubs. The server
listens on 127.0.0.1 unless ``--host`` says otherwise and moves to the next free port if the one asked for is
busy. Ctrl-C stops it.

Example::

    qpreach interact --task exp3 --save-dir results
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot", help="robot name or URDF file (default: the --task file's robot, else human23)"
    )
    parser.add_argument(
        "--tuning", metavar="FILE", help="tuning file (default: the shipped tasks/tuning.toml)"
    )
    scene = parser.add_mutually_exclusive_group()
    scene.add_argument(
        "--task",
        metavar="FILE",
        help="a task file (or shipped experiment, e.g. exp3): its obstacles and robot",
    )
    scene.add_argument("--obstacles", metavar="FILE", help="a TOML file of [[obstacle]] tables to avoid")
    parser.add_argument("--frame", metavar="NAME", help="hand frame (default: the robot's end effector)")
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)"
    )
    parser.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; next free if busy)")
    parser.add_argument(
        "--save-dir", metavar="DIR", default=".", help="folder where Save writes the session (default: here)"
    )


def run(args: argparse.Namespace) -> int:
    from qpreach.experiment import load_experiment, read_obstacles
    from qpreach.robot import load_robot
    from qpreach.viewer.recording import check_folder
    from qpreach.viewer.session import ReachSession

    check_folder(args.save_dir)  # before anything is built: Save must be able to write there
    robot, obstacles, start = args.robot or "human23", [], None
    if args.task:
        task = load_experiment(args.task)
        obstacles = task.obstacles
        if args.robot is None:  # the task's subject, as the experiment builds it, in its start posture
            robot = load_robot(task.robot, **task.robot_parameters)
            start = robot.posture(task.start_posture)
    elif args.obstacles:
        obstacles = read_obstacles(args.obstacles)
    session = ReachSession(
        robot,
        args.tuning,
        host=args.host,
        port=args.port,
        frame=args.frame,
        save_dir=args.save_dir,
        obstacles=obstacles,
        start=start,
    )
    print(f"qpreach interact: {session.robot.name} at {session.url} (Ctrl-C to stop)", flush=True)
    try:
        session.wait()
    finally:
        session.stop()
    return 0
