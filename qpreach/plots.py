"""Figures of motions (matplotlib, written atomically as PNG).

- :func:`hand_paths`: paths of the hand with the straight chords of each movement (the paper's Fig. 2); with
  ``studied``, the sequence in black and the studied movements in red (Figs. 6a, 8a, 10a, 12a).
- :func:`speed_profiles`: hand speed against the minimum-jerk profile, in normalised time.
- :func:`rotation_profiles`: progress along the SO(3) geodesic against minimum jerk (Figs. 3, 6).
- :func:`singular_values`: σ_i and α_i over time with the filter threshold.
- :func:`sweep_maps`: LI of tests 1 and 2 over the (threshold, max_damping) grid with the tuning marked.
- :func:`release_comparison`: one movement tracked with several release mechanisms: path, speed, σ and α.
- :func:`placement_maps`: experiment 3's LI per movement over a slice of table placements.
- :func:`collision_clearance`: paths among the obstacles of a motion, and its smallest distance over time.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from . import metrics
from .atomic import atomic_path
from .exceptions import MotionFileError
from .motion import Motion, Movement
from .timelaw import minimum_jerk, minimum_jerk_velocity

#: view name -> (horizontal world axis, its sign, vertical world axis, labels); the top view looks down with the
#: subject's right to the right of the figure, the side view looks at the subject's right side
VIEWS = {
    "top": (1, -1.0, 0, "−y: to the subject's right (m)", "x: forward (m)"),
    "side": (0, 1.0, 2, "x: forward (m)", "z: up (m)"),
}


def pyplot() -> Any:
    """``matplotlib.pyplot`` on its file backend (Agg): qpreach's figures are written to files, never shown, and
    matplotlib is imported only when a figure is made (``qpreach --help`` stays fast)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` to ``path`` (PNG) atomically and close it."""
    plt = pyplot()
    with atomic_path(path, MotionFileError) as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def _window(movement: Movement) -> slice:
    return slice(movement.start, movement.settle + 1)


def hand_paths(
    runs: Sequence[tuple[str, Motion]],
    frame: str,
    view: str = "top",
    title: str = "",
    include_approach: bool = False,
    studied: dict[str, str] | None = None,
) -> Any:
    """Paths of ``frame`` for each ``(label, motion)``, every movement with its dashed chord.

    ``studied`` maps movement labels to the names the paper gives them (e.g. ``{"C→E": "3.1"}``): those are
    drawn in red and named, the rest of the sequence in black, as in the paper's Figs. 6a and 8a.
    """
    plt = pyplot()
    h, sign, v, hlabel, vlabel = VIEWS[view]
    fig, ax = plt.subplots(figsize=(5.5, 5.0))
    for (label, motion), color in zip(runs, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False):
        points = motion.positions(frame)
        first = True
        for movement in motion.movements:
            if movement.approach and not include_approach:
                continue
            p = points[_window(movement)]
            x = sign * p[:, h]
            name = (studied or {}).get(movement.label)
            shade = color if studied is None else ("tab:red" if name else "k")
            ax.plot(x, p[:, v], color=shade, lw=2.2 if name else 1.4, label=label if first else None)
            ax.plot([x[0], x[-1]], [p[0, v], p[-1, v]], color=shade, lw=0.8, ls="--", alpha=0.7)
            if (
                name
            ):  # named where it leaves its chord most (where its LI is measured), on the side it bows to
                where, away = _bow(np.column_stack([x, p[:, v]]))
                ax.annotate(f"{name}: {movement.label}", where, fontsize=8, color=shade, ha="center",
                            va="center", xytext=14 * away, textcoords="offset points")  # fmt: skip
            else:
                ax.annotate(movement.label, (x[-1], p[-1, v]), fontsize=7, color=shade, xytext=(3, 3),
                            textcoords="offset points")  # fmt: skip
            first = False
    ax.set_xlabel(hlabel)
    ax.set_ylabel(vlabel)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title or f"hand paths ({view} view); dashed: straight chords", fontsize=10)
    return fig


def _bow(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point of a 2-D ``path`` farthest from its chord, and the unit vector from the chord toward it (the
    chord's left normal when the path is straight)."""
    chord = path[-1] - path[0]
    normal = np.array([-chord[1], chord[0]]) / max(float(np.linalg.norm(chord)), 1e-12)
    offsets = (path - path[0]) @ normal
    k = int(np.argmax(np.abs(offsets)))
    return path[k], normal * (1.0 if offsets[k] >= 0.0 else -1.0)


def _against_minimum_jerk(
    curves: list[tuple[str, np.ndarray, np.ndarray]], law: Any, ylabel: str, title: str
) -> Any:
    """One figure: each ``(label, τ, values)`` curve and the minimum-jerk ``law(τ)`` dashed."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    for label, tau, values in curves:
        ax.plot(tau, values, lw=1.2, label=label)
    tau = np.linspace(0, 1, 201)
    ax.plot(tau, law(tau), "k--", lw=2, label="minimum jerk")
    ax.set_xlabel("τ = t / T")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(title, fontsize=10)
    return fig


def _studied_windows(motion: Motion):
    for movement in motion.movements:
        if not movement.approach:
            w = _window(movement)
            t = motion.t[w]
            yield movement, w, (t - t[0]) / (t[-1] - t[0]), t


def speed_profiles(motion: Motion, frame: str, title: str = "") -> Any:
    """Hand speed of each movement in normalised time ``τ`` and speed ``v·T/D``, against minimum jerk."""
    points, curves = motion.positions(frame), []
    for movement, w, tau, t in _studied_windows(motion):
        p = points[w]
        chord = np.linalg.norm(p[-1] - p[0])
        if chord >= metrics.MIN_CHORD:
            duration = t[-1] - t[0]
            curves.append((movement.label, tau, metrics.speed_profile(t, p) * duration / chord))
    title = title or "hand speed against the minimum-jerk profile"
    return _against_minimum_jerk(curves, minimum_jerk_velocity, "speed × T / D", title)


def rotation_profiles(motion: Motion, frame: str, title: str = "") -> Any:
    """Progress of each rotation along its SO(3) geodesic against the minimum-jerk law ``s(τ)``."""
    rotations, curves = motion.rotations(frame), []
    for movement, w, tau, _ in _studied_windows(motion):
        R = rotations[w]
        angle = np.linalg.norm(pin.log3(R[0].T @ R[-1]))
        if angle >= metrics.MIN_ANGLE:
            label = f"{movement.label} ({np.degrees(angle):.0f}°)"
            curves.append((label, tau, metrics.progress_along_geodesic(R)))
    title = title or "hand orientation against the minimum-jerk law"
    return _against_minimum_jerk(curves, minimum_jerk, "progress along the geodesic", title)


def singular_values(motion: Motion, threshold: float, title: str = "") -> Any:
    """σ_i (top) and α_i (bottom) of every step, with the filter threshold ε."""
    plt = pyplot()
    if motion.sigma is None or motion.alpha is None:
        raise MotionFileError("this motion has no per-step singular values")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.0, 5.0), sharex=True)
    t = motion.step_times
    top.plot(t, motion.sigma, lw=1.2)
    top.axhline(threshold, color="k", ls="--", lw=1, label=f"threshold ε = {threshold:g}")
    top.set_ylabel("σ_i of J L⁻ᵀ")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    bottom.plot(t, motion.alpha, lw=1.2)
    bottom.set_ylabel("α_i")
    bottom.set_xlabel("t (s)")
    bottom.grid(alpha=0.3)
    top.set_title(title or "singular values and filter damping", fontsize=10)
    return fig


def sweep_maps(
    grid: dict[str, Any],
    chosen: tuple[float, float],
    band: tuple[float, float],
    straight: float,
    max_jerk: float | None = None,
) -> Any:
    """Heat maps over (max_damping, threshold): test-2 LI with the captured ``band`` contoured, the largest
    test-1 LI with the ``straight`` limit contoured and, with ``max_jerk``, test 2's dimensionless jerk with that
    limit contoured (cross-hatched where a test misses issue 11's smoothness criteria); hatched where a reach
    missed its goal; ★ = the tuning."""
    plt = pyplot()
    thresholds, dampings = grid["thresholds"], grid["dampings"]
    panels = [
        (grid["test2_li"], "test 2: LI (%)", band),
        (grid["test1_max_li"], "test 1: largest LI (%)", (straight,)),
    ]
    if max_jerk is not None:
        panels.append((grid["test2_dimensionless_jerk"], "test 2: dimensionless jerk", (max_jerk,)))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), sharey=True)
    for ax, (values, label, levels) in zip(axes, panels, strict=True):
        log = "jerk" in label
        shown = np.log10(values) if log else values
        mesh = ax.pcolormesh(dampings, thresholds, shown, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=f"log10 {label}" if log else label)
        if (
            len(thresholds) > 1
            and len(dampings) > 1
            and np.nanmin(values) < max(levels) < np.nanmax(values) * 1.5
        ):
            lines = np.log10(sorted(levels)) if log else sorted(levels)
            contour = ax.contour(dampings, thresholds, shown, levels=lines, colors="w", linewidths=1)
            ax.clabel(contour, fmt=(lambda v: f"{10**v:g}") if log else "%g %%", fontsize=7)
        for mask, hatch in (
            (~np.asarray(grid["reached"]), "//"),
            (~np.asarray(grid.get("smooth", True)), "xx"),
        ):
            if np.any(mask) and (hatch == "//" or log):
                ax.contourf(
                    dampings,
                    thresholds,
                    mask.astype(float),
                    levels=[0.5, 1.5],
                    colors="none",
                    hatches=[hatch],
                )
        ax.plot(chosen[1], chosen[0], marker="*", color="r", markersize=14, label="the tuning")
        ax.set_xscale("log")
        ax.set_xlabel("max_damping λ_max")
        ax.set_title(label, fontsize=10)
    axes[0].set_ylabel("threshold ε")
    axes[0].legend(fontsize=8, loc="lower right")
    return fig


#: axis labels of the placement maps (world frame of the seated human, origin at the mid-hip point)
PLACEMENT_AXES = {
    "distance": "x, forward of the hip centres",
    "lateral": "y (negative: right of the midline)",
    "height": "z, above the hip centres",
}


def placement_maps(grid: dict[str, Any]) -> Any:
    """Experiment 3 over a slice of table placements (:func:`qpreach.apps.sweep.placement_grid`): one LI map
    per studied movement (the paper's 3.1 and 3.2 with their bands contoured), hatched where a goal was missed,
    and a map of the placements that meet every criterion; ★ = the task file's placement."""
    plt = pyplot()
    first, second = 100 * np.asarray(grid["first"]), 100 * np.asarray(grid["second"])
    labels, studied = grid["movements"], grid["studied"]
    count = len(labels) + 1
    columns = 4
    rows = -(-count // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 3.2 * rows), sharex=True, sharey=True)
    axes = np.atleast_1d(axes).ravel()
    missed = ~np.asarray(grid["reached"])
    name1, name2 = grid["axes"]
    star = (100 * grid["chosen"][1], 100 * grid["chosen"][0])
    for k, label in enumerate(labels):
        ax = axes[k]
        values = grid["linearity_index"][:, :, k]
        mesh = ax.pcolormesh(second, first, values, shading="nearest", cmap="viridis", vmin=0.0)
        fig.colorbar(mesh, ax=ax, label="LI (%)")
        name = studied.get(label)
        if name and len(first) > 1 and len(second) > 1:
            levels = [v for v in grid["bands"][label] if np.nanmin(values) < v < np.nanmax(values)]
            if levels:
                contour = ax.contour(second, first, values, levels=levels, colors="w", linewidths=1)
                ax.clabel(contour, fmt="%g %%", fontsize=7)
        if missed.any():
            ax.contourf(second, first, missed.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
        ax.plot(*star, marker="*", color="r", markersize=12)
        ax.set_title(
            f"{label}" + (f" (paper {name})" if name else ""), fontsize=9, color="tab:red" if name else "k"
        )
    ax = axes[len(labels)]
    ax.pcolormesh(second, first, np.asarray(grid["acceptable"], dtype=float), shading="nearest", cmap="Greens",
                  vmin=0.0, vmax=1.0)  # fmt: skip
    ax.plot(*star, marker="*", color="r", markersize=12)
    ax.set_title("every criterion met (green)", fontsize=9)
    for ax in axes[count:]:
        ax.set_visible(False)
    for ax in axes[(rows - 1) * columns :]:
        ax.set_xlabel(f"E {PLACEMENT_AXES[name2]} (cm)")
    for ax in axes[::columns]:
        ax.set_ylabel(f"E {PLACEMENT_AXES[name1]} (cm)")
    fig.suptitle(
        "experiment 3 over the table placement (hatched: a goal missed; ★ the task file's)", fontsize=11
    )
    fig.tight_layout()
    return fig


def release_comparison(
    runs: Sequence[tuple[str, Motion]], frame: str, threshold: float, view: str = "side", title: str = ""
) -> Any:
    """One reach tracked with several release mechanisms (``(label, motion)``, the first movement of each that
    is not an approach): its path, its speed ``v·T/D`` against minimum jerk, the smallest singular value σ_min
    with the threshold ε, and the largest damping α over time."""
    plt = pyplot()
    h, sign, v, hlabel, vlabel = VIEWS[view]
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 7.0))
    (path_ax, speed_ax), (sigma_ax, alpha_ax) = axes
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (label, motion), color in zip(runs, colors, strict=False):
        movement, w, tau, t = next(_studied_windows(motion))
        p = motion.positions(frame)[w]
        path_ax.plot(sign * p[:, h], p[:, v], color=color, lw=1.6, label=label)
        path_ax.plot(sign * p[[0, -1], h], p[[0, -1], v], color="k", lw=0.8, ls="--")
        chord = float(np.linalg.norm(p[-1] - p[0]))
        speed_ax.plot(
            tau, metrics.speed_profile(t, p) * (t[-1] - t[0]) / chord, color=color, lw=1.4, label=label
        )
        steps = slice(movement.start, movement.settle)
        st = motion.step_times[steps] - motion.t[movement.start]
        sigma_ax.plot(st, motion.sigma[steps].min(axis=1), color=color, lw=1.4, label=label)
        alpha_ax.plot(st, motion.alpha[steps].max(axis=1), color=color, lw=1.4, label=label)
    grid = np.linspace(0.0, 1.0, 201)
    speed_ax.plot(grid, minimum_jerk_velocity(grid), "k--", lw=1.5, label="minimum jerk")
    sigma_ax.axhline(threshold, color="k", ls="--", lw=1, label=f"threshold ε = {threshold:g}")
    path_ax.set(xlabel=hlabel, ylabel=vlabel, title="hand path; dashed: straight chord")
    path_ax.set_aspect("equal", adjustable="datalim")
    speed_ax.set(xlabel="τ = t / T", ylabel="speed × T / D", title="hand speed")
    sigma_ax.set(xlabel="t (s)", ylabel="σ_min of J L⁻ᵀ", title="smallest singular value")
    alpha_ax.set(xlabel="t (s)", ylabel="largest α_i", title="filter damping")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    handles, labels = speed_ax.get_legend_handles_labels()
    handles += sigma_ax.get_legend_handles_labels()[0][-1:]
    labels += sigma_ax.get_legend_handles_labels()[1][-1:]
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(title or "release of what the filter holds back", fontsize=11)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def _outline(shape: dict[str, Any], placement: np.ndarray, h: int, v: int, sign: float) -> np.ndarray | None:
    """The corners (k, 2) of a box obstacle (``Obstacle.as_dict`` form, ``placement`` 4×4) projected on a view,
    in outline order; ``None`` for other shapes."""
    if shape.get("shape") != "box":
        return None
    half = 0.5 * np.asarray(shape["size"])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = (placement[:3, :3] @ (signs * half).T).T + placement[:3, 3]
    points = np.column_stack([sign * corners[:, h], corners[:, v]])
    hull = ConvexHull(points)
    return points[np.r_[hull.vertices, hull.vertices[0]]]


def collision_clearance(motion: Motion, frames: Sequence[str], view: str = "side", title: str = "") -> Any:
    """A motion among obstacles: the paths of ``frames`` with the box obstacles (``meta["obstacles"]``; a held one
    drawn at the start, at the steps of the smallest distance and at the end), and the smallest distance of the
    pairs within detection distance over time, with the minimum distance and the pairs whose row binds."""
    plt = pyplot()
    h, sign, v, hlabel, vlabel = VIEWS[view]
    obstacles = motion.meta.get("obstacles", [])
    log = motion.meta.get("collision")
    if log is None:
        raise MotionFileError("this motion has no collision record (tracked without CollisionAvoidance)")
    fig, (ax, right) = plt.subplots(1, 2, figsize=(12.0, 5.0), gridspec_kw={"width_ratios": [1.1, 1]})
    distance = np.array([np.nan if d is None else d for d in log["distance"]])
    tightest = int(np.nanargmin(distance)) if np.isfinite(distance).any() else 0
    for obstacle in obstacles:
        if "frame" not in obstacle:
            outline = _outline(obstacle, np.asarray(obstacle["placement"]), h, v, sign)
            if outline is not None:
                ax.fill(outline[:, 0], outline[:, 1], color="0.75", alpha=0.6, lw=0)
                ax.annotate(obstacle["name"], outline.mean(axis=0), fontsize=8, ha="center", color="0.3")
            continue
        poses = np.concatenate(
            [motion.rotations(obstacle["frame"]), motion.positions(obstacle["frame"])[..., None]], 2
        )
        for n, (k, alpha) in enumerate(((0, 0.9), (tightest, 0.45), (len(motion.t) - 1, 0.9))):
            world = np.vstack([poses[k], [0.0, 0.0, 0.0, 1.0]]) @ np.asarray(obstacle["placement"])
            outline = _outline(obstacle, world, h, v, sign)
            if outline is not None:
                ax.plot(outline[:, 0], outline[:, 1], color="tab:brown", lw=1.2, alpha=alpha,
                        label=f"{obstacle['name']} (held: start, closest, end)" if n == 0 else None)  # fmt: skip
    for frame in frames:
        p = motion.positions(frame)
        ax.plot(sign * p[:, h], p[:, v], lw=1.6, label=frame)
        ax.plot([sign * p[0, h], sign * p[-1, h]], [p[0, v], p[-1, v]], "k--", lw=0.7, alpha=0.6)
    ax.set_xlabel(hlabel)
    ax.set_ylabel(vlabel)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"paths ({view} view) among the obstacles; dashed: straight chords", fontsize=10)
    t = motion.t[1:]
    right.plot(t, 1e3 * distance, color="k", lw=1.4, label="smallest distance of the pairs within detection")
    for limit, label, style in ((log["min_distance_m"][0], "minimum distance", "--"), (0.0, "contact", ":")):
        right.axhline(1e3 * limit, color="tab:red", ls=style, lw=1.0, label=label)
    binding: dict[str, np.ndarray] = {}
    for k, contacts in enumerate(log["contacts"]):
        for c in contacts:
            if c[-1]:
                name = " – ".join(log["pairs"][int(c[0])])
                binding.setdefault(name, np.zeros(len(t), dtype=bool))[k] = True
    order = sorted(binding, key=lambda n: -binding[n].sum())[:5]
    for row, name in enumerate(order):
        right.fill_between(t, 1e3 * log["detection_distance_m"][0] * (1.02 + 0.06 * row),
                           1e3 * log["detection_distance_m"][0] * (1.06 + 0.06 * row), where=binding[name],
                           step="mid", alpha=0.7, label=f"binds: {name}")  # fmt: skip
    right.set_xlabel("time (s)")
    right.set_ylabel("distance (mm)")
    right.grid(alpha=0.3)
    right.legend(fontsize=7, loc="lower right")
    right.set_title("clearance and the rows that bind", fontsize=10)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig
