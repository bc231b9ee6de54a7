"""The sweeps (``qpreach reproduce --sweep``): the tuning, and the placement of experiment 3's table.

Tuning: each grid point of (threshold, max_damping) runs test 1 and test 2 at a coarse rate (the tracking is
rate-independent, see :func:`qpreach.tracking.track`) with the rest of the tuning unchanged, and records the
largest LI of the test-1 reaches, the LI of test 2, its smoothness (issue 11's criteria) and whether every
reach ended on its target. The maps show where the single tuning of ``tasks/tuning.toml`` sits.

Placement: experiment 3 with its table (Table I) moved over two slices around the task file's placement,
(lateral offset, distance) at its height and (distance, height) at its lateral offset, at the task file's rate
(the paper's curvature lives in a narrow band of placements): each movement's LI, whether every goal was
reached, and whether the placement meets every criterion (both of the paper's kinds of movement, rotations on
their geodesics, smooth reaches).
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .criteria import smooth_enough, smoothness
from .experiment import Tuning

__all__ = [
    "DAMPINGS",
    "DISTANCE",
    "HEIGHT",
    "LATERAL",
    "RATE",
    "THRESHOLDS",
    "placement_grid",
    "run_sweep",
    "sweep_grid",
]

#: grid of the sweep: thresholds ε and dampings λ_max
THRESHOLDS = np.round(np.linspace(0.38, 0.48, 6), 3)
DAMPINGS = np.array([16.0, 32.0, 64.0, 128.0, 256.0])
#: coarse control rate of the tuning sweep (Hz)
RATE = 50.0
#: placement slices of experiment 3's table origin E, offsets from the task file's (m)
LATERAL = np.round(np.linspace(-0.03, 0.03, 7), 3)
DISTANCE = np.round(np.linspace(-0.02, 0.04, 7), 3)
HEIGHT = np.round(np.linspace(-0.03, 0.03, 7), 3)


def sweep_grid(
    tuning: Tuning,
    thresholds: np.ndarray,
    dampings: np.ndarray,
    criteria: Mapping[str, Any],
    rate: float = RATE,
) -> dict[str, np.ndarray]:
    """At each ``(thresholds[i], dampings[j])``: LI of test 2, max LI of test 1, test 2's dimensionless jerk,
    'all reached' and whether both tests meet the smoothness ``criteria`` (:mod:`qpreach.criteria`)."""
    from tqdm import tqdm

    from .experiment import load_experiment, run_experiment
    from .filter import SigmaFilter
    from .robot import load_robot

    test1, test2 = load_experiment("test1"), load_experiment("test2")
    robot = load_robot(test1.robot, **test1.robot_parameters)
    shape = (len(thresholds), len(dampings))
    li1, li2, jerk2 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    reached, smooth = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
    with tqdm(total=li1.size, unit="tuning", desc="sweep", leave=False) as bar, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unreached goals are recorded in the map, not warned about
        for i, eps in enumerate(thresholds):
            for j, lam in enumerate(dampings):
                trial = tuning._replace(filter=SigmaFilter(float(eps), float(lam), tuning.filter.profile))
                r1 = run_experiment(test1, trial, rate=rate, robot=robot)
                r2 = run_experiment(test2, trial, rate=rate, robot=robot)
                li1[i, j] = max(m.metrics["linearity_index"] for m in r1.studied())
                li2[i, j] = r2.studied()[0].metrics["linearity_index"]
                jerk2[i, j] = r2.studied()[0].metrics["dimensionless_jerk"]
                reached[i, j] = all(m.movement.reached for m in (*r1.movements, *r2.movements))
                studied = [m.metrics for m in (*r1.studied(), *r2.studied())]
                smooth[i, j] = smooth_enough(smoothness(studied, criteria["smooth_min_chord"]), criteria)
                bar.update(1)
    return {
        "thresholds": thresholds,
        "dampings": dampings,
        "test1_max_li": li1,
        "test2_li": li2,
        "test2_dimensionless_jerk": jerk2,
        "reached": reached,
        "smooth": smooth,
    }


def placement_grid(
    tuning: Tuning,
    first: tuple[str, np.ndarray],
    second: tuple[str, np.ndarray],
    criteria: Mapping[str, Any],
    rate: float | None = None,
) -> dict[str, Any]:
    """Experiment 3 with its table origin moved by ``first`` × ``second`` offsets (m) from the task file's.

    Each axis is ``(name, offsets)`` with name ``"lateral"`` (toward the subject's left, world +y),
    ``"distance"`` (forward, +x) or ``"height"`` (+z). Returns per grid point each studied movement's LI (%),
    whether every goal was reached, the largest dr_max, whether it is smooth and whether every one of the
    reproduction's ``criteria`` holds (``movement_3_1_li_band``, ``movement_3_2_li_band``, ``rotation_max_dr``
    and the smoothness limits of :mod:`qpreach.criteria`).
    """
    from tqdm import tqdm

    from .experiment import load_experiment, run_experiment
    from .robot import load_robot

    axes = {"lateral": 1, "distance": 0, "height": 2}
    exp = load_experiment("exp3")
    robot = load_robot(exp.robot, **exp.robot_parameters)
    (name1, off1), (name2, off2) = first, second
    labels: list[str] = []
    li, reached, ok, dr = None, np.zeros((len(off1), len(off2)), dtype=bool), None, None
    smooth = np.zeros(reached.shape, dtype=bool)
    bands = {
        exp.paper_numbers[k]["movement"]: criteria[f"{k}_li_band"] for k in ("movement_3_1", "movement_3_2")
    }
    with (
        tqdm(total=reached.size, unit="placement", desc="placement", leave=False) as bar,
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore")
        for i, a in enumerate(off1):
            for j, b in enumerate(off2):
                shift = np.zeros(3)
                shift[axes[name1]] += a
                shift[axes[name2]] += b
                moved = copy.deepcopy(exp)
                for key, target in moved.targets.items():
                    moved.targets[key] = target._replace(position=target.position + shift)
                result = run_experiment(moved, tuning, rate=rate, robot=robot)
                metrics = [m.metrics for m in result.studied()]
                if li is None:
                    labels = [m["label"] for m in metrics]
                    li, dr, ok = (np.zeros((len(off1), len(off2), len(labels))), np.zeros(reached.shape),
                                  np.zeros(reached.shape, dtype=bool))  # fmt: skip
                li[i, j] = [m["linearity_index"] for m in metrics]
                dr[i, j] = max(m["dr_max"] for m in metrics)
                reached[i, j] = all(m.movement.reached for m in result.movements)
                in_bands = all(lo <= li[i, j][labels.index(k)] <= hi for k, (lo, hi) in bands.items())
                smooth[i, j] = smooth_enough(smoothness(metrics, criteria["smooth_min_chord"]), criteria)
                ok[i, j] = bool(reached[i, j] and in_bands and dr[i, j] <= criteria["rotation_max_dr"]
                                and smooth[i, j])  # fmt: skip
                bar.update(1)
    origin = exp.targets["E"].position
    return {
        "axes": (name1, name2),
        "first": origin[axes[name1]] + np.asarray(off1),
        "second": origin[axes[name2]] + np.asarray(off2),
        "chosen": (float(origin[axes[name1]]), float(origin[axes[name2]])),
        "movements": labels,
        "studied": dict(exp.studied),
        "bands": bands,
        "linearity_index": li,
        "reached": reached,
        "dr_max": dr,
        "smooth": smooth,
        "acceptable": ok,
    }


def run_sweep(tuning: Tuning, out: Path, criteria: Mapping[str, Any]) -> dict[str, Any]:
    """Sweep the default grids, write ``sweep.png`` and the placement maps; return the JSON-ready summary.

    ``criteria`` are the reproduction's limits: ``test1_max_li`` (%), ``test2_li_band`` (low, high) (%), those
    of :func:`placement_grid` and the smoothness limits of :mod:`qpreach.criteria`.
    """
    from . import plots

    grid = sweep_grid(tuning, THRESHOLDS, DAMPINGS, criteria)
    chosen = (tuning.filter.threshold, tuning.filter.max_damping)
    band = criteria["test2_li_band"]
    figure = plots.sweep_maps(
        grid, chosen, band, criteria["test1_max_li"], criteria["max_dimensionless_jerk"]
    )
    plots.save(figure, out / "sweep.png")
    ok = (grid["test1_max_li"] < criteria["test1_max_li"]) & (grid["test2_li"] >= band[0])
    ok &= (grid["test2_li"] <= band[1]) & grid["reached"] & grid["smooth"]
    summary = (
        f"Sweep at {RATE:g} Hz over threshold ε ∈ [{THRESHOLDS[0]:g}, {THRESHOLDS[-1]:g}] and max_damping "
        f"λ_max ∈ [{DAMPINGS[0]:g}, {DAMPINGS[-1]:g}] ({tuning.filter.profile} profile): {int(ok.sum())} of "
        f"{ok.size} tunings keep every test-1 reach straight (LI < {criteria['test1_max_li']:g} %), put test 2 "
        f"inside the captured band [{band[0]:g}, {band[1]:g}] %, keep both tests as smooth as captured reaches "
        f"and end every reach on target; the tuning (ε = {chosen[0]:g}, λ_max = {chosen[1]:g}) is marked ★."
    )
    placements = [
        (
            "placement_exp3.png",
            placement_grid(tuning, ("distance", DISTANCE), ("lateral", LATERAL), criteria),
        ),
        (
            "placement_exp3_height.png",
            placement_grid(tuning, ("distance", DISTANCE), ("height", HEIGHT), criteria),
        ),
    ]
    for name, slice_ in placements:
        plots.save(plots.placement_maps(slice_), out / name)
    meets = sum(int(s["acceptable"].sum()) for _, s in placements)
    total = sum(s["acceptable"].size for _, s in placements)
    summary_placement = (
        f"Placement of experiment 3's table around the task file's (E at {_cm(placements[0][1])}): {meets} of "
        f"{total} placements on two slices (distance × lateral offset, distance × height) meet every "
        "criterion with the one tuning; each movement's LI is mapped in the figures."
    )
    return {
        "rate_hz": RATE,
        "thresholds": THRESHOLDS.tolist(),
        "max_dampings": DAMPINGS.tolist(),
        "test1_max_linearity_index": grid["test1_max_li"].tolist(),
        "test2_linearity_index": grid["test2_li"].tolist(),
        "test2_dimensionless_jerk": grid["test2_dimensionless_jerk"].tolist(),
        "all_reached": grid["reached"].tolist(),
        "smooth": grid["smooth"].tolist(),
        "acceptable": ok.tolist(),
        "summary": summary,
        "figure": "sweep.png",
        "placement": {
            "summary": summary_placement,
            "figures": [name for name, _ in placements],
            "slices": [_placement_json(s) for _, s in placements],
        },
    }


def _cm(slice_: dict[str, Any]) -> str:
    return ", ".join(
        f"{name} {100 * value:.1f} cm" for name, value in zip(slice_["axes"], slice_["chosen"], strict=True)
    )


def _placement_json(slice_: dict[str, Any]) -> dict[str, Any]:
    return {
        "axes": list(slice_["axes"]),
        "first_m": slice_["first"].tolist(),
        "second_m": slice_["second"].tolist(),
        "movements": slice_["movements"],
        "linearity_index": slice_["linearity_index"].tolist(),
        "all_reached": slice_["reached"].tolist(),
        "dr_max": slice_["dr_max"].tolist(),
        "smooth": slice_["smooth"].tolist(),
        "acceptable": slice_["acceptable"].tolist(),
    }
