"""``qpreach bench``: the cost of one IK step in qpreach, mink and pink, per QP backend, on the same problems.

Every library gets the same URDF (mink through MuJoCo's URDF compiler), the same hand pose task (position cost
1, orientation cost = the tuning's length scale, the whole error asked in every step), the same posture task
toward the start posture (the tuning's gain in 1/s, one for all joints, as the fraction 1 − exp(−k dt) per step for
pink and mink; the tuning's cost, which pink and mink get as √c_p), the same
joint position and velocity limits, the same rate (100 Hz) and the same moving target: minimum-jerk reaches
back and forth (:mod:`qpreach.apps.bench_scenes`). Each library builds and solves its own QP with the named
qpsolvers backend, with the backend options qpreach uses (:data:`qpreach.solvers.OPTIONS`), so that all solve
to the same precision. What each does per step is in :mod:`qpreach.peers`; in short, qpreach also
computes the mass matrix, its Cholesky factor, an eigen-decomposition and the filter, which pink and mink do not.

The scenes (:data:`qpreach.apps.bench_scenes.SCENES`) are the shuttle on each robot, some with bounds active the
whole time: a joint held on its limit, velocity saturation, the panda's fingers. Each is timed with the main
backend (daqp); with several ``--solvers``, every backend is also timed on :data:`BACKENDS_SCENE`.

Steps are timed round-robin by blocks: every library takes the same 50 steps of the target sequence in turn,
in an order that rotates from block to block, so that the noise of a shared machine falls on all of them alike
while each runs as it would alone (its caches warm, as in a control loop); the timed steps are shared by
``--repeats`` passes, each restarting the motion, in alternating order. ``qpreach`` is the default step (closed
form when no bound is active, the QP otherwise); ``qpreach-qp`` forces every step through the backend.
Reported: median and 95th percentile (µs) after a warm-up, the fraction of qpreach steps that took the closed
form, the median of the steps that took the QP path (and the peers' median over those same steps), and the ratios
of the medians: all steps, and the QP path alone, so that no ratio sets qpreach's closed form against the peers'
QP. Also written to ``--out``: ``trajectory.png`` (the time of every step of experiment 3 on human23) and
``dof_scaling.png`` (both paths of a step from 9 to 60 DOF).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported for real inside run(), so that `qpreach --help` stays fast
    import numpy as np
    import pinocchio as pin
    from tqdm import tqdm

    from qpreach.peers import StepSpec
    from qpreach.robot import Robot

    from .bench_scenes import Exp3

#: the libraries timed, in table order
LIBRARIES = ("qpreach", "qpreach-qp", "mink", "pink")
#: the libraries of the collision scenes: each without and with the scene's collision avoidance
COLLISION_LIBRARIES = ("qpreach", "qpreach-collision", "mink", "mink-collision")
#: the scene whose robot the collision scenes run on (its capsules are shapes MuJoCo has too)
COLLISION_SCENE = "human23"
#: the scene on which every backend is timed (its QP path runs at every step)
BACKENDS_SCENE = "human23-limit"
#: scenes of the DOF-scaling figure
SCALING_SCENES = ("panda", "human23", "gepetto_human", "chain60")
RATE = 100.0
#: steps a library takes in a row before the next one takes the same steps (the order rotates every block)
BLOCK = 50

PER_STEP = {
    "qpreach": (
        "IK.step: Pinocchio joint Jacobians and frame placement, log3; crba, normalised mass matrix W and its "
        "Cholesky factor; W^-1 J^T; eigh of the m x m J W^-1 J^T; alpha(sigma) filter; posture in the W-null "
        "space; closed-form step; box bounds max(q_min - q, -v dt) <= dq <= min(q_max - q, v dt); if the "
        "closed form leaves the box, the n x n H, g and one box QP (lb/ub) through qpsolvers; integrate"
    ),
    "qpreach-qp": "as qpreach, but every step goes through the QP backend (shortcut=False)",
    "pink": (
        "Configuration.update (computeJointJacobians, updateFramePlacements); FrameTask: log6 body error and "
        "-Jlog6 J_local; PostureTask (identity Jacobian); H = sum J^T C^2 J + damping I (n x n); "
        "ConfigurationLimit (gain 1) and VelocityLimit as G dq <= h (4n dense rows); qpsolvers; integrate"
    ),
    "mink": (
        "Configuration.update (mj_kinematics, mj_comPos); FrameTask: mj_jacBody, SE3 rminus and jlog (C "
        "extension); PostureTask; H = W^T W + damping I; ConfigurationLimit (gain 1) and VelocityLimit as "
        "G dq <= h (4n dense rows); qpsolvers; mj_integratePos"
    ),
    "qpreach-collision": (
        "as qpreach, with CollisionAvoidance: while a Lipschitz bound proves every pair beyond the detection "
        "distance, a few vector operations; else joint Jacobians, geometry placements, coal distances of the "
        "pairs near detection (all pairs when the bound runs out), one row per pair within it"
    ),
    "mink-collision": (
        "as mink, with CollisionAvoidanceLimit on the same pairs of the same shapes (MuJoCo geoms): "
        "bounding-sphere broadphase, mj_geomDistance and two mj_jac per pair within detection distance, a row "
        "for every pair (h = inf beyond it)"
    ),
}


def configure(parser: argparse.ArgumentParser) -> None:
    from .bench_scenes import SCENES

    parser.add_argument("--json", metavar="FILE", help="write every timing and the machine as JSON")
    parser.add_argument(
        "--out", metavar="DIR", default="bench", help="folder of the figures (default: bench)"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=1000,
        metavar="N",
        help="timed steps per robot and backend, over all passes (default 1000)",
    )
    parser.add_argument(
        "--warmup",
        type=int,
        default=20,
        metavar="N",
        help="untimed steps at the start of every pass (default 20)",
    )
    parser.add_argument(
        "--scenes",
        nargs="+",
        default=None,
        metavar="SCENE",
        help="scenes of the main table (default: every one of " + ", ".join(SCENES) + ")",
    )
    parser.add_argument(
        "--solvers",
        nargs="+",
        metavar="SOLVER",
        help="qpsolvers backends (default: every installed one); the first one times the scenes, and with more than "
        f"one every backend is timed on {BACKENDS_SCENE}",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=2,
        metavar="R",
        help="passes over every robot and backend that share the timed steps (default 2: the load of a "
        "shared machine varies; every pass restarts the motion)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the trajectory run and the figures")
    parser.add_argument("--readme", metavar="FILE", help="rewrite the Performance section of this README")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    import qpreach as qr
    from qpreach.experiment import load_tuning
    from qpreach.solvers import check_solver, default_solver, installed

    try:
        from qpreach import peers
    except ImportError as exc:  # the peers are optional dependencies of qpreach
        raise qr.QPReachError(
            f"qpreach bench needs mink, pin-pink and mujoco ({exc.name} is not installed): "
            "pip install 'qpreach[bench]' (mink, pin-pink, mujoco)"
        ) from None
    from . import bench_scenes as scenes

    if args.steps < 1 or args.warmup < 0 or args.repeats < 1:
        raise qr.InvalidParameterError(
            f"--steps and --repeats must be >= 1 and --warmup >= 0, got {args.steps}, {args.repeats} "
            f"and {args.warmup}"
        )
    from qpreach.paths import output_file, output_folder

    # every output path is checked before the robots load and the timing starts
    if args.json is not None:
        output_file(args.json, qr.InvalidParameterError, "--json file")
    if args.readme is not None:
        from qpreach.readme import check_section

        check_section(args.readme, README_SECTION, "bench")
    out = output_folder(args.out, qr.InvalidParameterError, "--out folder") if not args.no_figures else None
    solvers = [check_solver(name) for name in (args.solvers or installed())]
    main_solver = solvers[0] if args.solvers else default_solver()
    scene_names = args.scenes or list(scenes.SCENES)
    for name in scene_names:
        if name not in scenes.SCENES:
            raise qr.UnknownNameError("scene", name, scenes.SCENES)
    tuning = load_tuning()
    dt = 1.0 / RATE
    machine = scenes.machine()
    print(_machine_line(machine))

    def spec_of(q_ref: np.ndarray, frame: str) -> peers.StepSpec:
        return peers.StepSpec(
            frame=frame,
            position_cost=1.0,
            orientation_cost=tuning.length_scale,
            gain=math.inf,  # the whole error every step (pink's and mink's gain 1)
            q_ref=q_ref,
            # the tuning's posture gain (1/s), one for all joints: its faster wrist and forearm pulls are left out
            # (pink's and mink's posture gain is one scalar, and a gain does not change a step's cost)
            posture_gain=tuning.posture_gain,
            posture_cost=tuning.posture_cost,
            threshold=tuning.filter.threshold,
            max_damping=tuning.filter.max_damping,
            metric=tuning.metric,
        )

    n = args.warmup + -(-args.steps // args.repeats)  # steps of one pass
    exp3 = scenes.exp3_targets() if out is not None else None
    with tempfile.TemporaryDirectory(prefix="qpreach-bench-") as chain_dir:
        built = {name: scenes.build_scene(name, chain_dir) for name in {*scene_names, BACKENDS_SCENE}}
        # cells: (table, scene, solver): every scene with the main solver, then every backend on one scene
        cells = [("scenes", built[name], main_solver) for name in scene_names]
        if len(solvers) > 1:
            cells += [("backends", built[BACKENDS_SCENE], solver) for solver in solvers]
        # the collision scenes: the human's capsules, with and without pairs within detection distance
        collision: dict[int, Any] = {}
        if COLLISION_SCENE in scene_names:
            for name, constraint in scenes.collision_scenes(built[COLLISION_SCENE].robot).items():
                collision[len(cells)] = (name, constraint)
                cells.append(("collisions", built[COLLISION_SCENE], main_solver))
        total = args.repeats * len(cells) * n + (len(exp3.timeline.targets) if exp3 is not None else 0)
        runs: list[list[dict[str, Any]]] = [[] for _ in cells]
        trajectory = None
        with tqdm(total=total, desc="bench", unit="step", file=sys.stderr) as bar, _quiet_stdout():
            for repeat in range(args.repeats):
                # every other pass goes the other way, so that no cell always runs first or last
                for i in range(len(cells))[:: 1 if repeat % 2 == 0 else -1]:
                    _, scene, solver = cells[i]
                    bar.set_description(f"{scene.name} {solver} ({repeat + 1}/{args.repeats})")
                    timeline = scenes.shuttle_targets(
                        scene.robot, scene.q0, scene.frame, n, dt, scene.duration
                    )
                    spec = spec_of(scene.q_ref, scene.frame)
                    libraries = LIBRARIES
                    if i in collision:
                        spec, libraries = spec._replace(collision=collision[i][1]), COLLISION_LIBRARIES
                    runs[i].append(
                        _time_libraries(
                            scene.robot,
                            spec,
                            solver,
                            scene.q0,
                            timeline.targets,
                            dt,
                            bar,
                            args.warmup,
                            libraries=libraries,
                        )
                    )
            if exp3 is not None:
                bar.set_description(f"exp3 {main_solver}")
                spec = spec_of(exp3.q0, exp3.frame)
                targets = exp3.timeline.targets
                trajectory = _time_libraries(
                    exp3.robot, spec, main_solver, exp3.q0, targets, 1.0 / exp3.rate, bar, 0, paths=exp3.frame
                )
    summaries = [
        {
            "scene": scene.name,
            "robot": scene.robot.name,
            "dof": scene.robot.nv,
            "solver": solver,
            "note": scene.note,
            **_summarise(cell_runs, args.warmup),
        }
        for (_, scene, solver), cell_runs in zip(cells, runs, strict=True)
    ]
    rows = [row for (table, *_), row in zip(cells, summaries, strict=True) if table == "scenes"]
    backends = [row for (table, *_), row in zip(cells, summaries, strict=True) if table == "backends"]
    collisions = [
        {**row, "scene": collision[i][0], "pairs": len(collision[i][1].pairs)}
        for i, row in enumerate(summaries)
        if i in collision
    ]
    print(_table(rows, "scene"))
    if collisions:
        print(_collision_table(collisions))
    if backends:
        print(f"\nevery backend on {BACKENDS_SCENE}:")
        print(_table(backends, "solver"))
    report: dict[str, Any] = {
        "machine": machine,
        "settings": {
            "steps": args.steps,
            "warmup": args.warmup,
            "repeats": args.repeats,
            "block": BLOCK,
            "rate_hz": RATE,
            "tuning": tuning.as_dict(),
            "shuttle": {
                "offset_m": scenes.SHUTTLE_OFFSET.tolist(),
                "turn_rad": scenes.SHUTTLE_TURN,
                "duration_s": scenes.SHUTTLE_DURATION,
            },
            "scenes": {name: note for name, (_, note) in scenes.SCENES.items()},
            "per_step": PER_STEP,
        },
        "steps": rows,
        "backends": {"scene": BACKENDS_SCENE, "rows": backends},
        "collisions": collisions,
    }
    if out is not None and trajectory is not None and exp3 is not None:
        figure = _plot_trajectory(out / "trajectory.png", trajectory, exp3, main_solver)
        report["trajectory"] = {
            "robot": exp3.robot.name,
            "solver": main_solver,
            "rate_hz": exp3.rate,
            "reaches": exp3.timeline.labels,
            "figure": str(figure),
            **_summarise([trajectory], 0),
        }
        print(_summary_line(f"exp3 ({exp3.robot.name}, whole sequence)", report["trajectory"], main_solver))
        points = [row for row in rows if row["scene"] in SCALING_SCENES]
        if len(points) >= 2:
            figure = _plot_scaling(out / "dof_scaling.png", points, main_solver)
            report["dof_scaling"] = {"figure": str(figure), "scenes": [p["scene"] for p in points]}
        print(f"figures in {out}")
    if args.json:
        from qpreach.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(report, indent=1, allow_nan=False) + "\n", qr.MotionFileError)
        print(f"wrote {args.json}")
    if args.readme:
        from qpreach.readme import rewrite_section

        readme = Path(args.readme)
        rewrite_section(readme, README_SECTION, "bench", _markdown(report, readme.parent))
        print(f"rewrote the Performance section of {readme}")
    return 0


#: the README section this command rewrites (``--readme``), see :mod:`qpreach.readme`
README_SECTION = "bench"


def _markdown(report: dict[str, Any], relative_to: Path) -> str:
    """The Performance section: the machine, the scene table, the backend table, the figures."""
    m = report["machine"]
    v = m["versions"]
    solver = report["steps"][0]["solver"] if report["steps"] else "–"
    lines = [
        f"Measured by `qpreach bench` on {m['cpu']} ({m['cores']} cores), Python {m['python']}, numpy "
        f"{v['numpy']}, pinocchio {v['pin']}, qpsolvers {v['qpsolvers']}, daqp {v['daqp']}, mink {v['mink']}, "
        f"pink {v['pin-pink']}, mujoco {v['mujoco']}: median µs per step over {report['settings']['steps']} timed "
        "steps, the libraries interleaved in blocks so that machine noise hits all of them alike. *Closed form*: "
        "the share of qpreach's steps that skip the QP; *QP path*: the median of the others, and the ratios "
        "compare it with the peers' median over those same steps.",
        "",
        f"Scenes, {solver}:",
        "",
        "| scene (DOF) | closed form | qpreach | QP path | always QP | mink | pink | qpreach/mink | qpreach/pink | QP path/mink | QP path/pink |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_markdown_row(row, f"{row['scene']} ({row['dof']})") for row in report["steps"]]
    notes = report["settings"]["scenes"]
    lines += ["", "; ".join(f"`{row['scene']}`: {notes[row['scene']]}" for row in report["steps"]) + "."]
    backends = report["backends"]["rows"]
    if backends:
        lines += [
            "",
            f"Every backend on `{report['backends']['scene']}` (the QP path at every step):",
            "",
            "| backend | closed form | qpreach | QP path | always QP | mink | pink | qpreach/mink | qpreach/pink | QP path/mink | QP path/pink |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [_markdown_row(row, row["solver"]) for row in backends]
    if report.get("collisions"):
        lines += [
            "",
            f"Collision avoidance on {COLLISION_SCENE} (the same shuttle, {report['collisions'][0]['solver']}): each "
            "library without and with it; qpreach's `CollisionAvoidance` and mink's `CollisionAvoidanceLimit` on "
            "the same pairs of the same capsules and box, the same minimum and detection distances and gain. "
            "*far*: the table 0.30 m lower and no self-collision, no pair within detection distance; *active*: "
            "the experiments' table under the forearms and self-collision.",
            "",
            "| scene (pairs) | qpreach | qpreach + collisions | mink | mink + collisions | rows per step | closed form "
            "| cost of the constraint (qpreach) | qpreach/mink, with collisions |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in report["collisions"]:
            libs, r = row["libraries"], row["ratios"]
            cells = [
                f"{libs[n]['median_us']:.0f} ({libs[n]['p95_us']:.0f})"
                if "median_us" in libs[n]
                else "failed"
                for n in COLLISION_LIBRARIES
            ]
            ours = libs["qpreach-collision"]
            ratios = [
                f"{r[k]:.2f}" if r[k] is not None else "–"
                for k in ("qpreach-collision/qpreach", "qpreach-collision/mink-collision")
            ]
            lines.append(
                f"| {row['scene']} ({row['pairs']}) | {' | '.join(cells)} | {ours.get('rows_per_step', 0):.1f} | "
                f"{100 * ours.get('closed_form_fraction', 0):.0f} % | {' | '.join(ratios)} |"
            )
    for key in ("trajectory", "dof_scaling"):
        if key in report:
            figure = Path(report[key]["figure"])
            try:
                figure = figure.resolve().relative_to(relative_to.resolve())
            except ValueError:
                pass
            lines += ["", f"![{key}]({figure})"]
    return "\n".join(lines) + "\n"


def _markdown_row(row: dict[str, Any], label: str) -> str:
    libs, r = row["libraries"], row["ratios"]

    def cell(value: float | None, digits: int = 0) -> str:
        return "–" if value is None else f"{value:.{digits}f}"

    fraction = libs["qpreach"].get("closed_form_fraction")
    cells = [
        "–" if fraction is None else f"{100 * fraction:.0f} %",
        cell(libs["qpreach"].get("median_us")) if "median_us" in libs["qpreach"] else "failed",
        cell(libs["qpreach"].get("qp_steps_median_us")),
        cell(libs["qpreach-qp"].get("median_us")) if "median_us" in libs["qpreach-qp"] else "failed",
        cell(libs["mink"].get("median_us")) if "median_us" in libs["mink"] else "failed",
        cell(libs["pink"].get("median_us")) if "median_us" in libs["pink"] else "failed",
        *(cell(r[k], 2) for k in ("qpreach/mink", "qpreach/pink", "qp-path/mink", "qp-path/pink")),
    ]
    return f"| {label} | " + " | ".join(cells) + " |"


def _time_libraries(
    robot: Robot,
    spec: StepSpec,
    solver: str,
    q0: np.ndarray,
    targets: list[pin.SE3],
    dt: float,
    bar: tqdm,
    warmup: int,
    paths: str | None = None,
    libraries: tuple[str, ...] = LIBRARIES,
) -> dict[str, Any]:
    """Step every library along ``targets``, round-robin by blocks of :data:`BLOCK` steps.

    Returns per library the time of every step (µs, NaN once it failed), which steps of qpreach took the closed
    form, the error that stopped a library, and with ``paths`` the positions of that frame at every step.
    """
    import numpy as np

    from qpreach import peers
    from qpreach.poses import frame_pose

    if warmup == 0:  # every step is timed: warm imports and first-call caches on throw-away steppers
        _warm(robot, spec, solver, q0, targets[:20], dt)
    steppers: dict[str, Any] = {}
    failures: dict[str, str] = {}
    for name in libraries:
        try:
            steppers[name] = peers.make_stepper(name, robot, spec, solver, q0)
        except Exception as exc:  # a peer that cannot set the problem up is reported, not fatal
            failures[name] = f"{type(exc).__name__}: {exc}"
    n = len(targets)
    times = {name: np.full(n, np.nan) for name in libraries}
    closed_form = {name: np.zeros(n, dtype=bool) for name in libraries if name.startswith("qpreach")}
    rows = {name: np.zeros(n, dtype=int) for name in closed_form}
    visited = {name: np.full((n, robot.nq), np.nan) for name in libraries} if paths else None
    order = list(steppers)
    clock = time.perf_counter_ns
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collection would land on whichever library happens to run
    try:
        for block, first in enumerate(range(0, n, BLOCK)):
            shift = block % max(len(order), 1)
            for name in order[shift:] + order[:shift]:
                stepper = steppers[name]
                for k in range(first, min(first + BLOCK, n)):
                    stepper.set_target(targets[k])
                    try:
                        start = clock()
                        stepper.step(dt)
                        stop = clock()
                    except Exception as exc:  # solver failures of any library: record why, stop timing it
                        failures[name] = f"step {k}: {type(exc).__name__}: {exc}"
                        order.remove(name)
                        break
                    times[name][k] = (stop - start) * 1e-3
                    if name in closed_form:
                        closed_form[name][k] = stepper.last.solver == "closed_form"
                        rows[name][k] = len(stepper.last.contacts)
                    if visited is not None:
                        visited[name][k] = stepper.q
            bar.update(min(first + BLOCK, n) - first)
    finally:
        gc.collect()
        if gc_was_enabled:
            gc.enable()
    result: dict[str, Any] = {"times": times, "closed_form": closed_form, "rows": rows, "failures": failures}
    if visited is not None:  # hand paths after the timing, so that no kinematics runs between the steps
        result["paths"] = {
            name: np.array(
                [
                    frame_pose(robot, q, paths).translation if np.isfinite(q).all() else [np.nan] * 3
                    for q in qs
                ]
            )
            for name, qs in visited.items()
        }
        result["targets"] = np.array([t.translation for t in targets])
    return result


def _summarise(runs: list[dict[str, Any]], warmup: int) -> dict[str, Any]:
    """Statistics of the steps after ``warmup``, pooled over ``runs`` (repeats of the same cell).

    Per library: median, p95, mean and max of every step; for qpreach the share of closed-form steps and the
    medians of its closed-form and QP-path steps; for every library the median over the steps on which qpreach
    took the QP path (``qp_steps_median_us``: the same steps for all).
    """
    import numpy as np

    qp_steps = ~np.concatenate([run["closed_form"]["qpreach"][warmup:] for run in runs])
    stats: dict[str, Any] = {}
    for name in runs[0]["times"]:
        samples = [run["times"][name][warmup:] for run in runs]
        pooled = np.concatenate(samples)
        done = np.isfinite(pooled)
        failures = [run["failures"][name] for run in runs if name in run["failures"]]
        entry: dict[str, Any] = {"failed": failures[0] if failures else None}
        if done.any():
            entry.update(
                median_us=float(np.median(pooled[done])),
                p95_us=float(np.percentile(pooled[done], 95)),
                mean_us=float(pooled[done].mean()),
                max_us=float(pooled[done].max()),
                steps=int(done.sum()),
                median_us_per_repeat=[
                    float(np.median(x[np.isfinite(x)])) if np.isfinite(x).any() else None for x in samples
                ],
            )
            on_qp = done & qp_steps
            entry["qp_steps_median_us"] = float(np.median(pooled[on_qp])) if on_qp.any() else None
            if name == "qpreach":
                closed = done & ~qp_steps
                entry["closed_form_fraction"] = float(closed.sum() / done.sum())
                entry["closed_form_median_us"] = float(np.median(pooled[closed])) if closed.any() else None
            elif name == "qpreach-collision":  # its own closed-form share, and its rows
                closed = np.concatenate([run["closed_form"][name][warmup:] for run in runs])
                rows = np.concatenate([run["rows"][name][warmup:] for run in runs])
                entry["closed_form_fraction"] = float(closed[done].mean())
                entry["rows_per_step"] = float(rows[done].mean())
                entry["steps_with_rows"] = float((rows[done] > 0).mean())
        stats[name] = entry
    return {"libraries": stats, "ratios": _ratios(stats)}


def _warm(
    robot: Robot, spec: StepSpec, solver: str, q0: np.ndarray, targets: list[pin.SE3], dt: float
) -> None:
    from qpreach import peers

    for name in LIBRARIES:
        with contextlib.suppress(Exception):
            stepper = peers.make_stepper(name, robot, spec, solver, q0)
            for target in targets:
                stepper.set_target(target)
                stepper.step(dt)


def _ratios(stats: dict[str, dict[str, Any]]) -> dict[str, float | None]:
    """qpreach over each peer: all steps (``qpreach/mink``), every step through the backend (``qpreach-qp/mink``),
    and qpreach's QP-path steps over the peers on those same steps (``qp-path/mink``)."""

    def ratio(a: float | None, b: float | None) -> float | None:
        return None if a is None or b is None else a / b

    out: dict[str, float | None] = {}
    if "qpreach-collision" in stats:  # a collision scene: the cost of the constraint, and the peer with it
        for ours, peer in (
            ("qpreach-collision", "qpreach"),
            ("qpreach-collision", "mink-collision"),
            ("mink-collision", "mink"),
        ):
            out[f"{ours}/{peer}"] = ratio(stats[ours].get("median_us"), stats[peer].get("median_us"))
        return out
    for peer in ("mink", "pink"):
        theirs = stats[peer]
        out[f"qpreach/{peer}"] = ratio(stats["qpreach"].get("median_us"), theirs.get("median_us"))
        out[f"qpreach-qp/{peer}"] = ratio(stats["qpreach-qp"].get("median_us"), theirs.get("median_us"))
        out[f"qp-path/{peer}"] = ratio(
            stats["qpreach"].get("qp_steps_median_us"), theirs.get("qp_steps_median_us")
        )
    return out


def _fmt(value: float | None, width: int = 7, digits: int = 1) -> str:
    return f"{'—':>{width}}" if value is None else f"{value:{width}.{digits}f}"


RATIO_COLUMNS = (("qpreach/mink", 10), ("qpreach/pink", 10), ("qp-path/mink", 9), ("qp-path/pink", 9))


def _table(rows: list[dict[str, Any]], label: str) -> str:
    """The printed table: one row per scene (or backend), medians in µs and the ratios."""
    head = (
        f"{label:15s}{'dof':>4s} {'closed':>7s}"
        + f"{'qpreach':>9s}{'QP path':>9s}{'always QP':>11s}{'mink':>9s}{'pink':>9s}"
        + f"{'all/mink':>10s}{'all/pink':>10s}{'QP/mink':>9s}{'QP/pink':>9s}"
    )
    lines = [head]
    for row in rows:
        libs, r = row["libraries"], row["ratios"]
        fraction = libs["qpreach"].get("closed_form_fraction")
        lines.append(
            f"{row[label]:15s}{row['dof']:4d} {_fmt(None if fraction is None else 100 * fraction, 6, 0)}%"
            + _fmt(libs["qpreach"].get("median_us"), 9)
            + _fmt(libs["qpreach"].get("qp_steps_median_us"), 9)
            + _fmt(libs["qpreach-qp"].get("median_us"), 11)
            + _fmt(libs["mink"].get("median_us"), 9)
            + _fmt(libs["pink"].get("median_us"), 9)
            + "".join(_fmt(r[k], w, 2) for k, w in RATIO_COLUMNS)
        )
    failures = [
        f"  {row[label]} {name}: {entry['failed']}"
        for row in rows
        for name, entry in row["libraries"].items()
        if entry.get("failed")
    ]
    if failures:
        lines += ["failures:", *failures]
    return "\n".join(lines)


def _collision_table(rows: list[dict[str, Any]]) -> str:
    """The collision scenes: each library without and with collision avoidance, what the constraint costs."""
    head = f"{'collision scene':16s}{'pairs':>6s} {'solver':9s}" + "".join(
        f"{name + ' med/p95 µs':>26s}" for name in COLLISION_LIBRARIES
    )
    lines = [head + f"{'rows/step':>10s}{'closed':>8s}{'cost':>7s}{'vs mink':>9s}"]
    for row in rows:
        libs, r = row["libraries"], row["ratios"]
        cells = [
            f"{_fmt(libs[n].get('median_us'), 16)}/{_fmt(libs[n].get('p95_us'), 8)} " if "median_us" in libs[n]
            else f"{'failed':>26s}"
            for n in COLLISION_LIBRARIES
        ]  # fmt: skip
        ours = libs["qpreach-collision"]
        lines.append(
            f"{row['scene']:16s}{row['pairs']:6d} {row['solver']:9s}"
            + "".join(cells)
            + f"{_fmt(ours.get('rows_per_step'), 10)}{_fmt(100 * ours.get('closed_form_fraction', math.nan), 7, 0)}%"
            + f"{_fmt(r['qpreach-collision/qpreach'], 7, 2)}{_fmt(r['qpreach-collision/mink-collision'], 9, 2)}"
        )
    return "\n".join(lines)


def _summary_line(what: str, result: dict[str, Any], solver: str) -> str:
    parts = []
    for name in LIBRARIES:
        entry = result["libraries"][name]
        parts.append(
            f"{name} {_fmt(entry.get('median_us'), 0)} µs" if "median_us" in entry else f"{name} failed"
        )
    return f"{what}, {solver}: median " + ", ".join(parts)


def _machine_line(machine: dict[str, Any]) -> str:
    v = machine["versions"]
    return (
        f"machine: {machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, numpy {v['numpy']}, "
        f"pinocchio {v['pin']}, qpsolvers {v['qpsolvers']}, mink {v['mink']}, pink {v['pin-pink']}, "
        f"mujoco {v['mujoco']}"
    )


def _plot_trajectory(path: Path, result: dict[str, Any], exp3: Exp3, solver: str) -> Path:
    import numpy as np

    from qpreach import plots

    plt = plots.pyplot()
    times, paths, targets = result["times"], result["paths"], result["targets"]
    stats = _summarise([result], 0)["libraries"]
    dt = 1.0 / exp3.rate
    fig, (ax, top) = plt.subplots(1, 2, figsize=(13, 5.6), gridspec_kw={"width_ratios": [2.6, 1]})
    t = (np.arange(len(targets)) + 1) * dt
    for name in LIBRARIES:
        entry = stats[name]
        if "median_us" not in entry:
            continue
        label = f"{name} (median {entry['median_us']:.0f} µs)"
        raw = ax.plot(t, times[name], lw=0.5, alpha=0.35)[0]
        ax.plot(t, _rolling_median(times[name], 25), lw=1.4, color=raw.get_color(), label=label)
    through_qp = ~result["closed_form"]["qpreach"] & np.isfinite(times["qpreach"])
    if through_qp.any():
        ax.fill_between(
            t,
            0,
            1,
            where=through_qp,
            transform=ax.get_xaxis_transform(),
            color="C0",
            alpha=0.1,
            lw=0,
            label=f"qpreach steps through the QP ({through_qp.mean():.0%})",
        )
    for start, label in zip(exp3.timeline.starts, exp3.timeline.labels, strict=True):
        ax.axvline(start * dt, color="0.8", lw=0.6, zorder=0)
        ax.text(start * dt, 1.0, f" {label}", transform=ax.get_xaxis_transform(), fontsize=7, va="top")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("time of the step (µs); bold: running median of 25")
    ax.set_title(f"Experiment 3 on {exp3.robot.name} at {exp3.rate:.0f} Hz, {solver}: every step")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3)
    for name in LIBRARIES:
        if np.isfinite(paths[name]).any():
            # qpreach-qp takes the same steps as qpreach: dashed, so that the line under it stays visible
            style = "--" if name == "qpreach-qp" else "-"
            top.plot(paths[name][:, 0], paths[name][:, 1], style, lw=0.8, label=name)
    top.plot(targets[:, 0], targets[:, 1], "k:", lw=0.8, label="target")
    top.set_aspect("equal")
    top.set_xlabel("x forward (m)")
    top.set_ylabel("y left (m)")
    top.set_title("hand path (top view)")
    top.legend(fontsize=7)
    fig.tight_layout()
    return plots.save(fig, path)


def _rolling_median(values: np.ndarray, width: int) -> np.ndarray:
    import numpy as np

    padded = np.pad(values, (width // 2, width - 1 - width // 2), mode="edge")
    return np.nanmedian(np.lib.stride_tricks.sliding_window_view(padded, width), axis=1)


def _plot_scaling(path: Path, points: list[dict[str, Any]], solver: str) -> Path:
    """Median cost of a step against the DOF: qpreach's closed-form and QP-path steps, every step through the
    backend, and mink and pink over the steps on which qpreach took each path."""
    import numpy as np

    from qpreach import plots

    plt = plots.pyplot()
    points = sorted(points, key=lambda p: p["dof"])
    fig, ax = plt.subplots(figsize=(7, 4.8))
    dof = np.array([p["dof"] for p in points])

    def series(name: str, key: str) -> np.ndarray:
        return np.array([p["libraries"][name].get(key) or np.nan for p in points], dtype=float)

    def plot(values: np.ndarray, style: str, **kwargs: Any) -> None:
        known = np.isfinite(values)  # a scene may have no step on one path
        ax.plot(dof[known], values[known], style, **kwargs)

    plot(series("qpreach", "closed_form_median_us"), "o-", color="C0", label="qpreach, closed-form steps")
    plot(
        series("qpreach", "qp_steps_median_us"),
        "s",
        color="C1",
        label="qpreach, QP-path steps (scenes that have some)",
    )
    plot(
        series("qpreach-qp", "median_us"), "^:", color="C1", lw=1, label="qpreach, every step through the QP"
    )
    for name, color in (("mink", "C2"), ("pink", "C3")):
        plot(series(name, "median_us"), "o--", color=color, label=f"{name} (every step)")
    for p in points:
        fraction = p["libraries"]["qpreach"].get("closed_form_fraction")
        ax.annotate(
            f"{p['scene']}\nclosed form {fraction:.0%}" if fraction is not None else p["scene"],
            (p["dof"], 0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            xytext=(2, 4),
            textcoords="offset points",
        )
    ax.set_xlabel("degrees of freedom")
    ax.set_ylabel("median time of one step (µs)")
    ax.set_title(f"Cost of one IK step as the DOF grow ({solver}): both paths of qpreach")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return plots.save(fig, path)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence what backends print from C (OSQP's polishing notes, the HiGHS banner) while timing."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no file descriptor 1 (embedded interpreters): nothing to silence
        yield
        return
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
