"""The tuning sweep (``qpreach reproduce --sweep``): LI of tests 1 and 2 over (threshold, max_damping).

Each grid point runs test 1 and test 2 at a coarse rate (the tracking is rate-independent, see
:func:`qpreach.tracking.track`) with the rest of the tuning unchanged, and records the largest LI of the
test-1 reaches, the LI of test 2 and whether every reach ended on its target. The maps show where the single
tuning of ``tasks/tuning.toml`` sits: test 1 straight (LI < 5 %), test 2 inside the captured band.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .experiment import Tuning

__all__ = ["DAMPINGS", "RATE", "THRESHOLDS", "run_sweep", "sweep_grid"]

#: grid of the sweep: thresholds ε and dampings λ_max
THRESHOLDS = np.round(np.linspace(0.30, 0.50, 9), 3)
DAMPINGS = np.array([1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0])
#: coarse control rate of the sweep (Hz)
RATE = 50.0


def sweep_grid(
    tuning: Tuning, thresholds: np.ndarray, dampings: np.ndarray, rate: float = RATE
) -> dict[str, np.ndarray]:
    """LI of test 2, max LI of test 1 and 'all reached' at each ``(thresholds[i], dampings[j])``."""
    from tqdm import tqdm

    from .experiment import load_experiment, run_experiment
    from .filter import SigmaFilter
    from .robot import load_robot

    test1, test2 = load_experiment("test1"), load_experiment("test2")
    robot = load_robot(test1.robot, **test1.robot_parameters)
    shape = (len(thresholds), len(dampings))
    li1, li2, reached = np.zeros(shape), np.zeros(shape), np.zeros(shape, dtype=bool)
    with tqdm(total=li1.size, unit="tuning", desc="sweep", leave=False) as bar, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unreached goals are recorded in the map, not warned about
        for i, eps in enumerate(thresholds):
            for j, lam in enumerate(dampings):
                trial = tuning._replace(filter=SigmaFilter(float(eps), float(lam), tuning.filter.profile))
                r1 = run_experiment(test1, trial, rate=rate, robot=robot)
                r2 = run_experiment(test2, trial, rate=rate, robot=robot)
                li1[i, j] = max(m.metrics["linearity_index"] for m in r1.studied())
                li2[i, j] = r2.studied()[0].metrics["linearity_index"]
                reached[i, j] = all(m.movement.reached for m in (*r1.movements, *r2.movements))
                bar.update(1)
    return {
        "thresholds": thresholds,
        "dampings": dampings,
        "test1_max_li": li1,
        "test2_li": li2,
        "reached": reached,
    }


def run_sweep(tuning: Tuning, out: Path, criteria: Mapping[str, Any]) -> dict[str, Any]:
    """Sweep the default grid, write ``sweep.png``; return the JSON-ready summary.

    ``criteria`` are the reproduction's limits: ``test1_max_li`` (%) and ``test2_li_band`` (low, high) (%).
    """
    from . import plots

    grid = sweep_grid(tuning, THRESHOLDS, DAMPINGS)
    chosen = (tuning.filter.threshold, tuning.filter.max_damping)
    band = criteria["test2_li_band"]
    figure = plots.sweep_maps(grid, chosen, band, criteria["test1_max_li"])
    plots.save(figure, out / "sweep.png")
    ok = (grid["test1_max_li"] < criteria["test1_max_li"]) & (grid["test2_li"] >= band[0])
    ok &= (grid["test2_li"] <= band[1]) & grid["reached"]
    summary = (
        f"Sweep at {RATE:g} Hz over threshold ε ∈ [{THRESHOLDS[0]:g}, {THRESHOLDS[-1]:g}] and max_damping "
        f"λ_max ∈ [{DAMPINGS[0]:g}, {DAMPINGS[-1]:g}]: {int(ok.sum())} of {ok.size} tunings keep every test-1 reach "
        f"straight (LI < {criteria['test1_max_li']:g} %), put test 2 inside the captured band "
        f"[{band[0]:g}, {band[1]:g}] % and end every reach on target; the tuning (ε = {chosen[0]:g}, "
        f"λ_max = {chosen[1]:g}) is marked ★."
    )
    return {
        "rate_hz": RATE,
        "thresholds": THRESHOLDS.tolist(),
        "max_dampings": DAMPINGS.tolist(),
        "test1_max_linearity_index": grid["test1_max_li"].tolist(),
        "test2_linearity_index": grid["test2_li"].tolist(),
        "all_reached": grid["reached"].tolist(),
        "acceptable": ok.tolist(),
        "summary": summary,
        "figure": "sweep.png",
    }
