"""``qpreach view FILE... [--capture FILE] [--host 127.0.0.1] [--port 8080]``: the Viser web viewer over motion files.

Serves a page showing each motion's robot posed from the file, on one shared timeline (slider, play/pause,
speed, loop, ±1 frame, keyboard: Space, ←/→, Page Up/Down, Home/End), a movement navigator, camera presets
(¾, front, side, top, follow the hand), the hand path, the chord of the current movement, the targets, the
rotation boxes of the paper's Fig. 4 (motion above, SO(3) geodesic below) and plots of the hand speed against
minimum jerk, of σ with the filter threshold, of α and of chosen joint angles with their limits. Several files
are overlaid (translucent, tinted) or laid out side by side; captured markers (CSV/TRC/C3D) are shown on the
same timeline with ``--capture``. The page records videos (MP4) and pictures with the plots (PNG) into
``--save-dir``. The server listens on 127.0.0.1 unless ``--host`` says otherwise, moves to the next free port
if the one asked for is busy. A file that cannot be read is an error (one line, exit status 2) unless
``--keep-going``, which serves the others and lists it in the page. Ctrl-C stops it.

Example::

    qpreach view results/test2.npz results/test2_unfiltered.npz --layout side-by-side
    qpreach view results/test1.npz --capture trial.trc --register hand=right_hand
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", metavar="FILE", nargs="*", help="motion files (.npz written by qpreach)")
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)"
    )
    parser.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; next free if busy)")
    parser.add_argument(
        "--keep-going",
        action="store_true",
        help="serve even if some files cannot be read, listing them in the page (default: exit with status 2)",
    )
    parser.add_argument(
        "--layout",
        choices=("overlaid", "side-by-side"),
        default="overlaid",
        help="several files: robots in one place or offset side by side (default overlaid)",
    )
    parser.add_argument(
        "--frame", metavar="NAME", help="hand frame to draw and measure (default: the task's)"
    )
    parser.add_argument(
        "--joints",
        metavar="NAMES",
        help="joints to plot, comma-separated names or patterns (default: the most bound-active ones)",
    )
    parser.add_argument(
        "--save-dir", metavar="DIR", default=".", help="folder of the videos and pictures (default: here)"
    )
    capture = parser.add_argument_group("captured markers")
    capture.add_argument(
        "--capture", metavar="FILE", action="append", default=[], help="capture file (CSV/TSV/TXT, TRC, C3D)"
    )
    capture.add_argument(
        "--marker", metavar="NAME", help="the capture's hand marker (default: named like a hand)"
    )
    capture.add_argument(
        "--trial", metavar="LABEL", help="trial of a multi-trial capture (default: the first)"
    )
    capture.add_argument(
        "--align",
        choices=("reach", "start"),
        default="reach",
        help="start the capture's first movement with the motion's first one (default), or its first sample",
    )
    capture.add_argument(
        "--register",
        metavar="MARKER=FRAME",
        action="append",
        help="place the capture on the model: 1-2 pairs translate it, 3 or more fit a rigid transform "
        "(repeat; default: the capture's own frame)",
    )


def run(args: argparse.Namespace) -> int:
    from qpreach.exceptions import InvalidParameterError
    from qpreach.viewer import serve
    from qpreach.viewer.captured import CaptureOptions, parse_pairs
    from qpreach.viewer.recording import check_folder

    if not args.files and not args.capture:
        raise InvalidParameterError("give at least one motion FILE or a --capture FILE")
    check_folder(args.save_dir)  # before any work: the page's exports must be writable there
    options = CaptureOptions(
        marker=args.marker, trial=args.trial, align=args.align, register=parse_pairs(args.register)
    )
    layout = "side by side" if args.layout == "side-by-side" else "overlaid"
    viewer = serve(
        args.files,
        host=args.host,
        port=args.port,
        block=False,
        layout=layout,
        frame=args.frame,
        captures=args.capture,
        capture_options=options,
        joints=args.joints,
        save_dir=args.save_dir,
        keep_going=args.keep_going,
    )
    shown = len(viewer.tracks)
    given = len(args.files) + len(args.capture)
    print(f"qpreach view: {shown} of {given} file(s) at {viewer.url} (Ctrl-C to stop)", flush=True)
    try:
        viewer.wait()
    finally:
        viewer.stop()
    return 0
