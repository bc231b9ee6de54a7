"""Write ``docs/viewer.png``: the viewer in headless chromium over the paper's experiment 3 (or test 2).

Run from the repository root::

    python tests/browser/screenshot.py [--out docs/viewer.png] [--scene exp3|test2]

``exp3`` (default): experiment 3 (``tasks/exp3.toml``) run with the shipped tuning, saved, served by
:func:`qpreach.viewer.serve` on a free loopback port and shown in the middle of its D→F, the paper's 3.2: the
table, the pairs within detection distance, the sequence in black with 3.1 and 3.2 in red, the metrics
table, the plots; the camera looks at the table from the front right. ``test2``: test 2 with the shipped
tuning beside the same reach without the filter, 0.4 s into the reach (while the filter holds the hand back).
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

#: Camera of the experiment-3 picture (m, world): from the front right, above the table.
EXP3_CAMERA = {"position": (1.05, -0.75, 1.05), "look_at": (0.30, 0.02, 0.30)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/viewer.png", help="PNG to write (default docs/viewer.png)")
    parser.add_argument("--scene", default="exp3", choices=("exp3", "test2"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        tuning = load_tuning()
        if args.scene == "exp3":
            files = [Path(folder) / "exp3.npz"]
            run_experiment("exp3", tuning).motion.save(files[0])
        else:
            files = [Path(folder) / "test2.npz", Path(folder) / "test2_unfiltered.npz"]
            run_experiment("test2", tuning).motion.save(files[0])
            run_experiment("test2", tuning._replace(filter=SigmaFilter(0.0, 0.0))).motion.save(files[1])
        viewer = serve(files, port=0, block=False, layout="side by side")
        try:
            track = viewer.tracks[0]
            if args.scene == "exp3":
                named = next(
                    track.movements[m] for m in track.paper_movements if track.movements[m].paper == "3.2"
                )
                viewer.show(viewer.timeline.index_at(0.5 * (named.t_start + named.t_stop)))
            else:
                viewer.show(track.movements[0].start + 40)  # 0.4 s at 100 Hz
            with browser_page(1600, 1150) as page:
                page.goto(viewer.url)
                wait_for_scene(page, viewer)
                dismiss_notifications(page)
                client = only_client(viewer.server)
                camera = client.camera
                lower, upper = viewer.scene_box()
                framed = frame_box(lower, upper, preset_direction("three-quarter"), camera.fov, camera.aspect)
                # the viewer frames the scene for this browser once it reports its canvas: wait for that view
                assert wait_until(lambda: np.allclose(camera.position, framed.position, atol=1e-3), 60.0)
                if args.scene == "exp3":  # closer, on the table: sent again until the browser reports it
                    viewer.look(client, EXP3_CAMERA["position"], EXP3_CAMERA["look_at"])
                    assert wait_until(
                        lambda: (
                            np.allclose(camera.position, EXP3_CAMERA["position"], atol=1e-3)
                            and client.client_id not in viewer._framing._pending
                        )
                    )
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
