"""``qpreach export-osim OUT.osim``: an OpenSim model of a robot whose coordinates carry the ``.mot`` names.

Example: the 5th-percentile woman of ANSUR II (stature and body mass), then her reach played in OpenSim::

    qpreach export-osim --stature 1.525 --mass 51.3 woman_p05.osim

The model's ground is qpreach's world (z up); see :mod:`qpreach.export.osim` for what the model carries.
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", metavar="OUT.osim", help="model file to write (.osim)")
    parser.add_argument("--robot", default="human23", help="robot name or URDF path (default: human23)")
    parser.add_argument("--stature", type=float, metavar="M", help="human23 stature in m (default 1.741)")
    parser.add_argument("--mass", type=float, metavar="KG", help="human23 body mass in kg (default 73.0)")
    parser.add_argument(
        "--markers",
        metavar="FRAME,...",
        help="frames exported as markers, comma-separated (default: every fixed frame of the URDF)",
    )
    parser.add_argument("--no-geometry", action="store_true", help="leave out the display geometry")


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from qpreach import load_robot
    from qpreach.export import ExportError, to_osim

    out = Path(args.out)
    if out.suffix.lower() != ".osim":
        raise ExportError(f"the model file must end in .osim, got {str(out)!r}")
    if not out.parent.is_dir():
        raise ExportError(f"folder {str(out.parent)!r} of {str(out)!r} does not exist")
    parameters = {key: getattr(args, key) for key in ("stature", "mass") if getattr(args, key) is not None}
    robot = load_robot(args.robot, **parameters)
    markers = None if args.markers is None else [m.strip() for m in args.markers.split(",") if m.strip()]
    path = to_osim(robot, out, markers=markers, geometry=not args.no_geometry)
    print(f"wrote {path} ({robot.name}, {robot.nq} coordinates)", file=sys.stderr)
    return 0
