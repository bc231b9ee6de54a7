"""Benchmark of the viewer in headless chromium: scrubbing cost and playback rate, long motion against test 2.

Run from the repository root (a few minutes; run it alone, it loads both cores)::

    python tests/browser/bench_scrub.py [--clicks 25] [--play 10] [--rounds 2] [--no-shadows] [--json FILE]

Two motions are served one after the other in the same browser: the paper's test 2 (121 samples) and a
motion of 200 reaches of the right hand (``motions.many_reaches``, 22,001 samples). For each:

- **scrubbing**: ``--clicks`` clicks at random places of the timeline slider, the same places for both
  motions, in ``--rounds`` turns (test 2, the long one, test 2, ...) so that drifts of the machine's load hit
  both alike. For each click, the page measures
  (``performance.now()``, from the click's ``pointerdown``) the time until the robot's hand part has the
  pose of the sample the slider shows and the line geometry three.js draws for the hand path ends there, a
  frame has been rendered after that, and the GPU has finished it (``gl.finish()``) (*pose*),
  and until every plot's cursor is at that instant (*plots*). The medians are compared: the ratio long /
  test 2 is the cost of the motion's length.
- **playback**: Play from the start for ``--play`` seconds at 1× (or the whole motion if it is shorter,
  without looping); every animation frame the page reads which
  sample is drawn (the benchmark adds a hidden scene node whose position is the sample index, sent in the
  same atomic update as the robot's pose). Reported: frames drawn per second, new poses shown per second,
  and the slope of the shown time against wall time (1.0: playback holds real time) with the largest lag
  behind it.

Timings depend on the machine: software WebGL (SwiftShader) on a shared 2-core machine is slow in absolute
terms; the ratio between the two motions is what the benchmark is for.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the browser package

from browser.chromium import browser_page, dismiss_notifications, wait_for_scene
from browser.motions import many_reaches
from qpreach.atomic import atomic_write_text
from qpreach.experiment import run_experiment
from qpreach.viewer import serve

#: Installs the measuring hooks in the page: ``table`` holds, per sample, the hand part's position and time.
HOOKS = """(table) => {
  const slider = document.querySelector('[role=slider]');
  const canvases = [...document.querySelectorAll('canvas')];
  const scene = canvases.reduce((a, b) => (a.width * a.height >= b.width * b.height ? a : b));
  const gl = scene.getContext('webgl2') || scene.getContext('webgl');
  const poses = window.__viserMutable.nodePoseData;
  const near = (a, b) => Math.abs(a[0] - b[0]) + Math.abs(a[1] - b[1]) + Math.abs(a[2] - b[2]) < 1e-4;
  const charts = () => Object.values(window.__viserTestpoints.uplots || {}).map((u) => u.chart);
  const cursorAt = (chart, t) => {
    const x = chart.data[0];
    for (let i = 1; i < x.length; i++) if (x[i] === t && x[i - 1] === t) return true;
    return false;
  };
  const lineEnd = (name) => {  // the last point of the line geometry three.js draws for node ``name``
    const node = window.__viserMutable.nodeRefFromName[name];
    let end = null;
    if (node) node.traverse((o) => {
      const a = o.geometry && o.geometry.attributes && o.geometry.attributes.instanceEnd;
      if (a) end = Array.from(a.data.array.slice(-3));
    });
    return end;
  };
  const info = window.__viserTestpoints.rendererInfo.render;
  window.__bench = {table, click: null, play: null};
  document.addEventListener('pointerdown', () => {
    const result = {t0: performance.now()};
    window.__bench.click = null;
    let poseSeen = null, plotsSeen = null, frameSeen = 0;
    const check = () => {
      const now = performance.now();
      const index = Number(slider.getAttribute('aria-valuenow'));
      const pose = poses[table.node];
      const end = lineEnd(table.path);
      const want = table.positions[index];
      const posed = pose && pose.poseUpdateState === 'updated' && near(pose.position, want) &&
        end && near(end, table.hand[index]);
      if (poseSeen === null && posed) { poseSeen = now; frameSeen = info.frame; }
      else if (poseSeen !== null && result.pose === undefined && info.frame > frameSeen) {
        gl.finish();  // a frame has been drawn with that pose and that path, and the GPU process is done
        result.pose = performance.now() - result.t0;
      }
      const t = table.times[index];
      const plotted = charts().length > 0 && charts().every((c) => cursorAt(c, t));
      if (plotsSeen === null && plotted) plotsSeen = now;
      else if (plotsSeen !== null && result.plots === undefined) result.plots = now - result.t0;
      if (result.pose !== undefined && result.plots !== undefined) { window.__bench.click = result; return; }
      if (now - result.t0 > 60000) { window.__bench.click = {...result, timeout: true}; return; }
      requestAnimationFrame(check);
    };
    requestAnimationFrame(check);
  }, {capture: true});
  window.__benchPlay = (seconds) => new Promise((resolve) => {
    const samples = [];
    const t0 = performance.now();
    const frames0 = info.frame;
    const tick = () => {
      const now = performance.now();
      const mark = poses[table.sentinel];
      if (mark && mark.poseUpdateState === 'updated') samples.push([now - t0, Math.round(mark.position[0])]);
      if (now - t0 < seconds * 1000) requestAnimationFrame(tick);
      else resolve({samples, frames: info.frame - frames0, wall: (now - t0) / 1000});
    };
    requestAnimationFrame(tick);
  });
}"""


SENTINEL = "/bench/sample"


def add_sentinel(viewer) -> None:
    """A hidden node at ``(sample, 0, 0)``, moved with every draw of track 0's overlays (same atomic update)."""
    node = viewer.server.scene.add_frame(SENTINEL, show_axes=False)
    overlay = viewer.overlays[0]
    update = overlay.update

    def marked(sample: int, movement: int) -> None:
        update(sample, movement)
        node.position = (float(sample), 0.0, 0.0)

    overlay.update = marked


def hand_table(viewer) -> dict:
    """Per sample of the (single) track: world position of the hand's first visual part and of the hand."""
    track = viewer.tracks[0]
    robot = track.robot
    geometry = robot.geometry("visual")
    part = next(k for k, o in enumerate(geometry.geometryObjects) if o.name.startswith(track.frame))
    data, gdata = robot.model.createData(), pin.GeometryData(geometry)
    positions = []
    for q in track.motion.q:
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, geometry, gdata)
        positions.append(gdata.oMg[part].translation.tolist())
    return {
        "node": f"/tracks/0/robot/visual/{geometry.geometryObjects[part].name}",
        "path": "/tracks/0/path",
        "sentinel": SENTINEL,
        "positions": positions,
        "hand": track.positions.tolist(),
        "times": viewer.timeline.times.tolist(),
    }


def click_slider(page, fraction: float) -> dict:
    """Click the timeline slider at ``fraction`` of its length; the page's measurement of that click."""
    track = page.evaluate(
        "() => { const r = document.querySelector('[role=slider]').parentElement.getBoundingClientRect();"
        " return [r.x, r.y, r.width, r.height]; }"
    )
    page.evaluate("() => { window.__bench.click = null; }")
    page.mouse.click(track[0] + fraction * track[2], track[1] + track[3] / 2)
    page.wait_for_function("() => window.__bench.click !== null", timeout=120_000)
    return page.evaluate("() => window.__bench.click")


def playback(page, viewer, seconds: float) -> dict:
    """Play (from the start, 1×, looping only if the motion is longer than ``seconds``) and measure."""
    viewer.show(0)
    page.wait_for_function(
        "(name) => { const m = window.__viserMutable.nodePoseData[name];"
        " return m && m.poseUpdateState === 'updated' && Math.round(m.position[0]) === 0; }",
        arg=SENTINEL,
        timeout=60_000,
    )
    viewer.controls.loop.value = False
    seconds = min(seconds, viewer.timeline.duration + 0.5)
    viewer.controls.toggle()  # play
    try:
        record = page.evaluate("(s) => window.__benchPlay(s)", seconds)
    finally:
        if viewer.controls.playback.playing:
            viewer.controls.toggle()
    samples = np.array(record["samples"], dtype=float).reshape(-1, 2)
    wall = samples[:, 0] / 1000.0
    shown = np.asarray(viewer.timeline.times)[samples[:, 1].astype(int)]
    moving = (shown > shown[0]) & (shown < viewer.timeline.times[-1]) if len(shown) else np.zeros(0, bool)
    slope = lag = float("nan")
    if moving.sum() > 2:
        slope = float(np.polyfit(wall[moving], shown[moving], 1)[0])
        lag = float(np.max((wall[moving] - wall[moving][0]) - (shown[moving] - shown[moving][0])))
    changes = int(np.count_nonzero(np.diff(samples[:, 1]) != 0))
    return {
        "frames_per_s": record["frames"] / record["wall"],
        "poses_per_s": changes / record["wall"],
        "real_time_slope": slope,
        "largest_lag_s": lag,
        "played_s": record["wall"],
    }


def measure(
    page,
    paths: dict[str, Path],
    clicks: int,
    play: float,
    rounds: int = 2,
    shadows: bool = True,
    seed: int = 1,
) -> dict:
    """Clicks on each motion's page in turns of ``clicks / rounds`` (so that drifts of the machine's load hit
    every motion alike), then playback of each."""
    viewers = {}
    for name, path in paths.items():
        viewers[name] = serve([path], port=0, block=False, log=lambda message: None)
        viewers[name].shadow_toggle.value = shadows
        add_sentinel(viewers[name])

    def visit(name: str):
        viewer = viewers[name]
        page.goto(viewer.url)
        wait_for_scene(page, viewer)
        dismiss_notifications(page)
        page.evaluate(HOOKS, hand_table(viewer))
        return viewer

    try:
        rng = np.random.default_rng(seed)
        fractions = rng.uniform(0.03, 0.97, clicks)
        done: dict[str, list[dict]] = {name: [] for name in paths}
        for part in np.array_split(fractions, rounds):
            for name in paths:
                visit(name)
                click_slider(page, 0.5)  # warm-up, not counted: the first update after loading the page
                done[name].extend(click_slider(page, float(f)) for f in part)
        results = {}
        for name in paths:
            viewer = visit(name)
            poses = [c["pose"] for c in done[name] if "pose" in c]
            plots = [c["plots"] for c in done[name] if "plots" in c]
            results[name] = {
                "samples": len(viewer.timeline),
                "movements": len(viewer.tracks[0].movements),
                "pose_ms_median": statistics.median(poses),
                "plots_ms_median": statistics.median(plots),
                "pose_ms_p90": float(np.percentile(poses, 90)),
                "timeouts": sum(1 for c in done[name] if c.get("timeout")),
                **playback(page, viewer, play),
            }
        return results
    finally:
        for viewer in viewers.values():
            viewer.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clicks", type=int, default=25, help="timeline clicks per motion (default 25)")
    parser.add_argument(
        "--play", type=float, default=10.0, help="seconds of playback per motion (default 10)"
    )
    parser.add_argument("--rounds", type=int, default=2, help="turns the clicks are split into (default 2)")
    parser.add_argument(
        "--no-shadows", action="store_true", help="as with the page's Shadows box unticked (default: shadows)"
    )
    parser.add_argument("--json", metavar="FILE", help="write the numbers as JSON")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        short, long = Path(folder) / "test2.npz", Path(folder) / "reaches200.npz"
        run_experiment("test2").motion.save(short)
        many_reaches().save(long)
        with browser_page(1600, 1000) as page:
            results = measure(
                page, {"test2": short, "200 reaches": long}, args.clicks, args.play, args.rounds
            )
    ratio_pose = results["200 reaches"]["pose_ms_median"] / results["test2"]["pose_ms_median"]
    ratio_plots = results["200 reaches"]["plots_ms_median"] / results["test2"]["plots_ms_median"]
    print(
        f"{'motion':>12} {'samples':>8} {'pose ms':>8} {'p90 ms':>7} {'plots ms':>9} {'frames/s':>9} "
        f"{'poses/s':>8} {'real-time':>9} {'lag s':>6}"
    )
    for name, r in results.items():
        print(
            f"{name:>12} {r['samples']:8d} {r['pose_ms_median']:8.0f} {r['pose_ms_p90']:7.0f} "
            f"{r['plots_ms_median']:9.0f} {r['frames_per_s']:9.1f} {r['poses_per_s']:8.1f} "
            f"{r['real_time_slope']:9.2f} {r['largest_lag_s']:6.2f}"
        )
    print(
        f"scrubbing cost, 200 reaches / test 2: pose {ratio_pose:.2f}×, plots {ratio_plots:.2f}× (goal ≤ 1.5×)"
    )
    print("\nAs markdown (README, Viewer):\n")
    print(
        "| motion | samples | click → pose (median, p90) | click → plots | playback: frames/s | shown time / wall time | largest lag |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, r in results.items():
        slope, lag = r["real_time_slope"], r["largest_lag_s"]
        played = "–" if np.isnan(slope) else f"{slope:.2f}"  # too few frames in its 1.2 s for a slope
        print(
            f"| {name} | {r['samples']:,} | {r['pose_ms_median']:.0f} ms, {r['pose_ms_p90']:.0f} ms | "
            f"{r['plots_ms_median']:.0f} ms | {r['frames_per_s']:.1f} | {played} | "
            f"{'–' if np.isnan(lag) else f'{lag:.2f} s'} |"
        )
    print(
        f"\nScrubbing cost of the long motion: {ratio_pose:.2f}× test 2's (pose), {ratio_plots:.2f}× (plots)."
    )
    if args.json:
        document = {
            "results": results,
            "ratio_pose": ratio_pose,
            "ratio_plots": ratio_plots,
            "clicks": args.clicks,
            "rounds": args.rounds,
            "play_s": args.play,
            "shadows": not args.no_shadows,
        }
        atomic_write_text(args.json, json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
