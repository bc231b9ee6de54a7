"""Write ``docs/viewer.png``: the viewer in headless chromium over the paper's test 2, filtered and not.

Run from the repository root::

    python tests/browser/screenshot.py [--out docs/viewer.png] [--layout "side by side"]

Test 2 (``tasks/test2.toml``) is run with the shipped tuning and with the filter off, saved, served by
:func:`qpreach.viewer.serve` on a free loopback port and shown 0.4 s into the reach (from the arm stretched
along the body, while the filter holds the hand back), with every overlay and the plots.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the browser package

import numpy as np

from browser.chromium import (
    browser_page,
    dismiss_notifications,
    wait_for_plots,
    wait_for_pose,
    wait_for_scene,
)
from browser.pages import only_client, wait_until
from qpreach.atomic import atomic_path
from qpreach.experiment import load_tuning, run_experiment
from qpreach.filter import SigmaFilter
from qpreach.viewer import serve
from qpreach.viewer.camera import frame_box, preset_direction


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/viewer.png", help="PNG to write (default docs/viewer.png)")
    parser.add_argument("--layout", default="side by side", choices=("overlaid", "side by side"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        files = [Path(folder) / "test2.npz", Path(folder) / "test2_unfiltered.npz"]
        tuning = load_tuning()
        run_experiment("test2", tuning).motion.save(files[0])
        run_experiment("test2", tuning._replace(filter=SigmaFilter(0.0, 0.0))).motion.save(files[1])
        viewer = serve(files, port=0, block=False, layout=args.layout)
        try:
            first = viewer.tracks[0].movements[0]
            viewer.show(first.start + 40)  # 0.4 s at 100 Hz
            with browser_page(1600, 1000) as page:
                page.goto(viewer.url)
                wait_for_scene(page, viewer)
                dismiss_notifications(page)
                client = only_client(viewer.server)
                camera = client.camera
                lower, upper = viewer.scene_box()
                framed = frame_box(lower, upper, preset_direction("three-quarter"), camera.fov, camera.aspect)
                # the viewer frames the scene for this browser once it reports its canvas: wait for that view
                assert wait_until(lambda: np.allclose(camera.position, framed.position, atol=1e-3))
                wait_for_pose(page, [h for r in viewer.robots for h in r.nodes.values()])
                wait_for_plots(page, float(viewer.timeline.times[viewer.index]))
                out = Path(args.out)
                out.parent.mkdir(parents=True, exist_ok=True)
                with atomic_path(out) as tmp:
                    page.screenshot(path=str(tmp), type="png")
        finally:
            viewer.stop()
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
