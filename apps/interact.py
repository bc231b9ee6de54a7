"""``qpreach interact [--robot human23] [--tuning FILE] [--host 127.0.0.1] [--port 8080]``: a live reach session.

Serves a page with the robot and a transform gizmo at its hand. Drag the gizmo and release it: the hand
reaches it along the geodesic with minimum jerk, through the filtered step, in real time, with σ, α and the
hand speed plotted live. The panel switches the filter, the metric (inertia / identity) and the task
(position / pose); Save writes the reaches as a motion file that ``qpreach view`` scrubs. The server listens
on 127.0.0.1 unless ``--host`` says otherwise and moves to the next free port if the one asked for is busy.
Ctrl-C stops it.

Example::

    qpreach interact --tuning tasks/tuning.toml --save-dir results
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="human23", help="robot name or URDF file (default human23)")
    parser.add_argument(
        "--tuning", metavar="FILE", help="tuning file (default: the shipped tasks/tuning.toml)"
    )
    parser.add_argument("--frame", metavar="NAME", help="hand frame (default: the robot's end effector)")
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)"
    )
    parser.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; next free if busy)")
    parser.add_argument(
        "--save-dir", metavar="DIR", default=".", help="folder where Save writes the session (default: here)"
    )


def run(args: argparse.Namespace) -> int:
    from qpreach.viewer.recording import check_folder
    from qpreach.viewer.session import ReachSession

    check_folder(args.save_dir)  # before anything is built: Save must be able to write there
    session = ReachSession(
        args.robot, args.tuning, host=args.host, port=args.port, frame=args.frame, save_dir=args.save_dir
    )
    print(f"qpreach interact: {session.robot.name} at {session.url} (Ctrl-C to stop)", flush=True)
    try:
        session.wait()
    finally:
        session.stop()
    return 0
