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

Steps are timed round-robin by blocks: every library takes the same 50 steps of the target sequence in turn,
in an order that rotates from block to block, so that the noise of a shared machine falls on all of them alike
while each runs as it would alone (its caches warm, as in a control loop); the timed steps are shared by
``--repeats`` passes, each restarting the motion, in alternating order. ``qpreach`` is the default step (closed
form when no bound is active, the QP otherwise); ``qpreach-qp`` forces every step through the backend.
Reported: median and 95th percentile (µs) after a warm-up, the fraction of qpreach steps that took the closed
form, and the ratios of the medians. Also written to ``--out``: ``trajectory.png`` (the time of every step of
experiment 3 on human23) and ``dof_scaling.png`` (the cost of a step from 9 to 60 DOF).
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
DEFAULT_ROBOTS = ("human23", "panda", "gepetto_human")
#: robots of the DOF-scaling figure (the synthetic chain is generated)
SCALING_ROBOTS = ("panda", "human23", "gepetto_human", "chain60")
CHAIN_DOF = 60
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
}


def configure(parser: argparse.ArgumentParser) -> None:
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
        "--robots",
        nargs="+",
        default=list(DEFAULT_ROBOTS),
        metavar="ROBOT",
        help=f"robots (names or URDF paths; default: {' '.join(DEFAULT_ROBOTS)})",
    )
    parser.add_argument(
        "--solvers", nargs="+", metavar="SOLVER", help="qpsolvers backends (default: every installed one)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=2,
        metavar="R",
        help="passes over every robot and backend that share the timed steps (default 2: the load of a "
        "shared machine varies; every pass restarts the motion)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the trajectory and DOF-scaling runs")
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
    solvers = [check_solver(name) for name in (args.solvers or installed())]
    # mink (MuJoCo) and pink move mimic joints independently: give qpreach the same joints
    robots = [qr.load_robot(name, mimic=False) for name in args.robots]
    out = _output_folder(args.out) if not args.no_figures else None
    tuning = load_tuning()
    dt = 1.0 / RATE
    machine = scenes.machine()
    print(_machine_line(machine))

    def spec_of(robot: qr.Robot, q0: np.ndarray, frame: str) -> peers.StepSpec:
        return peers.StepSpec(
            frame=frame,
            position_cost=1.0,
            orientation_cost=tuning.length_scale,
            gain=math.inf,  # the whole error every step (pink's and mink's gain 1)
            q_ref=q0,
            # the tuning's posture gain (1/s), one for all joints: its faster wrist and forearm pulls are left out
            # (pink's and mink's posture gain is one scalar, and a gain does not change a step's cost)
            posture_gain=tuning.posture_gain,
            posture_cost=tuning.posture_cost,
            threshold=tuning.filter.threshold,
            max_damping=tuning.filter.max_damping,
            metric=tuning.metric,
        )

    main_solver = solvers[0] if args.solvers else default_solver()
    n = args.warmup + -(-args.steps // args.repeats)  # steps of one pass
    exp3 = chain = None
    if out is not None:
        exp3 = scenes.exp3_targets()
    with tempfile.TemporaryDirectory(prefix="qpreach-bench-") as chain_dir:
        # cells: (what, robot, start, solver); the table's, then the DOF-scaling figure's
        cells = [("steps", r, r.q_rest.copy(), s) for r in robots for s in solvers]
        if out is not None:
            chain = qr.load_robot(scenes.serial_chain_urdf(CHAIN_DOF, chain_dir))
            for name in SCALING_ROBOTS:
                robot = chain if name.startswith("chain") else qr.load_robot(name, mimic=False)
                q0 = scenes.chain_posture(robot) if robot is chain else robot.q_rest.copy()
                cells.append(("scaling", robot, q0, main_solver))
        total = args.repeats * len(cells) * n + (len(exp3.timeline.targets) if exp3 is not None else 0)
        runs: list[list[dict[str, Any]]] = [[] for _ in cells]
        trajectory = None
        with tqdm(total=total, desc="bench", unit="step", file=sys.stderr) as bar, _quiet_stdout():
            for repeat in range(args.repeats):
                # every other pass goes the other way, so that no cell always runs first or last
                for i in range(len(cells))[:: 1 if repeat % 2 == 0 else -1]:
                    _, robot, q0, solver = cells[i]
                    bar.set_description(f"{robot.name} {solver} ({repeat + 1}/{args.repeats})")
                    frame = robot.end_effector
                    timeline = scenes.shuttle_targets(robot, q0, frame, n, dt)
                    runs[i].append(
                        _time_libraries(
                            robot,
                            spec_of(robot, q0, frame),
                            solver,
                            q0,
                            timeline.targets,
                            dt,
                            bar,
                            args.warmup,
                        )
                    )
            if exp3 is not None:
                bar.set_description(f"exp3 {main_solver}")
                spec = spec_of(exp3.robot, exp3.q0, exp3.frame)
                targets = exp3.timeline.targets
                trajectory = _time_libraries(
                    exp3.robot, spec, main_solver, exp3.q0, targets, 1.0 / exp3.rate, bar, 0, paths=exp3.frame
                )
    summaries = [
        {"robot": robot.name, "dof": robot.nv, "solver": solver, **_summarise(cell_runs, args.warmup)}
        for (_, robot, _, solver), cell_runs in zip(cells, runs, strict=True)
    ]
    rows = [row for (what, *_), row in zip(cells, summaries, strict=True) if what == "steps"]
    scaling = [row for (what, *_), row in zip(cells, summaries, strict=True) if what == "scaling"]
    print(_table(rows))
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
            "per_step": PER_STEP,
        },
        "steps": rows,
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
        what = f"exp3 ({exp3.robot.name}, whole sequence)"
        print(_summary_line(what, report["trajectory"], main_solver))
        figure = _plot_scaling(out / "dof_scaling.png", scaling, main_solver)
        report["dof_scaling"] = {"figure": str(figure), "points": scaling}
        for point in scaling:
            print(_summary_line(f"{point['robot']} ({point['dof']} DOF)", point, main_solver))
        print(f"figures: {out / 'trajectory.png'}, {out / 'dof_scaling.png'}")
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
    """The Performance section: the machine, the table of medians and ratios, the figures."""
    m = report["machine"]
    v = m["versions"]
    lines = [
        f"Measured by `qpreach bench` on {m['cpu']} ({m['cores']} cores), Python {m['python']}, numpy "
        f"{v['numpy']}, pinocchio {v['pin']}, qpsolvers {v['qpsolvers']}, mink {v['mink']}, pink {v['pin-pink']}, "
        f"mujoco {v['mujoco']}: median (p95) µs per step over {report['settings']['steps']} timed steps, "
        "the libraries interleaved in blocks so that machine noise hits all of them alike.",
        "",
        "| robot (DOF) | solver | qpreach | qpreach, always QP | mink | pink | closed form | qpreach/mink | qpreach/pink |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report["steps"]:
        libs, r = row["libraries"], row["ratios"]
        cells = [
            f"{libs[n]['median_us']:.0f} ({libs[n]['p95_us']:.0f})" if "median_us" in libs[n] else "failed"
            for n in LIBRARIES
        ]
        fraction = libs["qpreach"].get("closed_form_fraction")
        ratios = [f"{r[k]:.2f}" if r[k] is not None else "–" for k in ("qpreach/mink", "qpreach/pink")]
        share = "–" if fraction is None else f"{100 * fraction:.0f} %"
        lines.append(
            f"| {row['robot']} ({row['dof']}) | {row['solver']} | {' | '.join(cells)} | {share} | {' | '.join(ratios)} |"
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
    for name in LIBRARIES:
        try:
            steppers[name] = peers.make_stepper(name, robot, spec, solver, q0)
        except Exception as exc:  # a peer that cannot set the problem up is reported, not fatal
            failures[name] = f"{type(exc).__name__}: {exc}"
    n = len(targets)
    times = {name: np.full(n, np.nan) for name in LIBRARIES}
    closed_form = {name: np.zeros(n, dtype=bool) for name in ("qpreach", "qpreach-qp")}
    visited = {name: np.full((n, robot.nq), np.nan) for name in LIBRARIES} if paths else None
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
                    if visited is not None:
                        visited[name][k] = stepper.q
            bar.update(min(first + BLOCK, n) - first)
    finally:
        gc.collect()
        if gc_was_enabled:
            gc.enable()
    result: dict[str, Any] = {"times": times, "closed_form": closed_form, "failures": failures}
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
    """Statistics of the steps after ``warmup``, pooled over ``runs`` (repeats of the same cell)."""
    import numpy as np

    stats: dict[str, Any] = {}
    for name in LIBRARIES:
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
            if name in runs[0]["closed_form"]:
                closed = np.concatenate([run["closed_form"][name][warmup:] for run in runs])
                entry["closed_form_fraction"] = float(closed[done].mean())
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
    out: dict[str, float | None] = {}
    for ours in ("qpreach", "qpreach-qp"):
        for peer in ("mink", "pink"):
            a, b = stats[ours].get("median_us"), stats[peer].get("median_us")
            out[f"{ours}/{peer}"] = None if a is None or b is None else a / b
    return out


def _fmt(value: float | None, width: int = 7, digits: int = 1) -> str:
    return f"{'—':>{width}}" if value is None else f"{value:{width}.{digits}f}"


def _table(rows: list[dict[str, Any]]) -> str:
    head = (
        f"{'robot':14s}{'dof':>4s} {'solver':9s}"
        + "".join(f"{name + ' med/p95 µs':>19s}" for name in LIBRARIES)
        + f"{'closed':>8s}{'qpreach/':>10s}{'qpreach/':>10s}{'QP/':>7s}{'QP/':>7s}"
    )
    sub = (
        f"{'':27s}"
        + " " * 19 * len(LIBRARIES)
        + f"{'form':>8s}{'mink':>10s}{'pink':>10s}{'mink':>7s}{'pink':>7s}"
    )
    lines = [head, sub]
    for row in rows:
        cells = []
        for name in LIBRARIES:
            entry = row["libraries"][name]
            if "median_us" not in entry:
                cells.append(f"{'failed':>19s}")
            else:
                cells.append(f"{_fmt(entry['median_us'], 9)}/{_fmt(entry['p95_us'], 8)} ")
        fraction = row["libraries"]["qpreach"].get("closed_form_fraction")
        r = row["ratios"]
        lines.append(
            f"{row['robot']:14s}{row['dof']:4d} {row['solver']:9s}"
            + "".join(cells)
            + f"{_fmt(None if fraction is None else 100 * fraction, 7, 0)}%"
            + f"{_fmt(r['qpreach/mink'], 10, 2)}{_fmt(r['qpreach/pink'], 10, 2)}"
            + f"{_fmt(r['qpreach-qp/mink'], 7, 2)}{_fmt(r['qpreach-qp/pink'], 7, 2)}"
        )
    failures = [
        f"  {row['robot']} {row['solver']} {name}: {entry['failed']}"
        for row in rows
        for name, entry in row["libraries"].items()
        if entry.get("failed")
    ]
    if failures:
        lines += ["failures:", *failures]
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


def _output_folder(path: str) -> Path:
    import qpreach as qr

    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise qr.MotionFileError(f"cannot create output folder {folder}: {exc.strerror or exc}") from None
    return folder


def _plot_trajectory(path: Path, result: dict[str, Any], exp3: Exp3, solver: str) -> Path:
    import numpy as np

    from qpreach import plots

    plt = _pyplot()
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
            top.plot(paths[name][:, 0], paths[name][:, 1], lw=0.8, label=name)
    top.plot(targets[:, 0], targets[:, 1], "k:", lw=0.8, label="target")
    top.set_aspect("equal")
    top.set_xlabel("x forward (m)")
    top.set_ylabel("y left (m)")
    top.set_title("hand path (top view)")
    top.legend(fontsize=7)
    fig.tight_layout()
    return plots.save(fig, path)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    return plt


def _rolling_median(values: np.ndarray, width: int) -> np.ndarray:
    import numpy as np

    padded = np.pad(values, (width // 2, width - 1 - width // 2), mode="edge")
    return np.nanmedian(np.lib.stride_tricks.sliding_window_view(padded, width), axis=1)


def _plot_scaling(path: Path, points: list[dict[str, Any]], solver: str) -> Path:
    import numpy as np

    from qpreach import plots

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.8))
    dof = np.array([p["dof"] for p in points])
    for name in LIBRARIES:
        med = np.array([p["libraries"][name].get("median_us", np.nan) for p in points])
        p95 = np.array([p["libraries"][name].get("p95_us", np.nan) for p in points])
        line = ax.plot(dof, med, "o-", label=f"{name} median")[0]
        ax.plot(dof, p95, "--", color=line.get_color(), lw=0.8, alpha=0.7)
    for p in points:
        fraction = p["libraries"]["qpreach"].get("closed_form_fraction")
        if fraction is not None:
            ax.annotate(
                f"closed form {fraction:.0%}",
                (p["dof"], p["libraries"]["qpreach"]["median_us"]),
                fontsize=7,
                color="C0",
                xytext=(4, -10),
                textcoords="offset points",
            )
        ax.annotate(
            p["robot"],
            (p["dof"], 0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            rotation=90,
            xytext=(2, 4),
            textcoords="offset points",
        )
    ax.set_xlabel("degrees of freedom")
    ax.set_ylabel("time of one step (µs); dashed: 95th percentile")
    ax.set_title(f"Cost of one IK step as the DOF grow ({solver})")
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
