"""What the viewer draws of a motion's records besides its samples: obstacles (a held one following the hand),
the pairs within detection distance with the smallest distance and its plot, the paper's movements in red over
the black sequence, the smoothness metrics, the hand-over instants; server side and in chromium."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from browser.chromium import browser_page, dismiss_notifications, wait_for_pose, wait_for_scene
from browser.motions import obstacle_course
from browser.pages import browser_test, running, wait_until
from scipy.spatial import ConvexHull

from qpreach.experiment import run_experiment
from qpreach.motion import Motion
from qpreach.viewer.contacts import RAMP, distance_colors
from qpreach.viewer.obstacles import shape_mesh
from qpreach.viewer.sequence import PAPER_COLOR, SEQUENCE_COLOR


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> Path:
    """Test 2's reach, up and back among obstacles of every shape, a held cup; saved and read back."""
    path = tmp_path_factory.mktemp("course") / "course.npz"
    obstacle_course().save(path)
    return path


@pytest.fixture(scope="module")
def exp3(tmp_path_factory):
    """Experiment 3 as ``qpreach reproduce`` runs it: its motion file and its movement results."""
    result = run_experiment("exp3")
    path = tmp_path_factory.mktemp("exp3") / "exp3.npz"
    result.motion.save(path)
    return path, result


def frame_pose(motion: Motion, frame: str, sample: int) -> np.ndarray:
    """World pose (4×4) of a robot frame at ``sample``, from Pinocchio on fresh data."""
    robot = motion.load_robot()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, motion.q[sample])
    return data.oMf[robot.model.getFrameId(frame)].homogeneous


def rotation_of(wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    return pin.Quaternion(w, x, y, z).normalized().matrix()


def table_of(markdown: str) -> dict[str, list[str]]:
    """The metrics table: row name -> one cell per track."""
    rows = [line.split("|")[1:-1] for line in markdown.splitlines() if line.startswith("|")]
    return {row[0].strip(): [cell.strip() for cell in row[1:]] for row in rows[2:]}


def rows_at(motion: Motion, sample: int) -> np.ndarray:
    """``meta["collision"]`` contact rows of the step leaving ``sample`` (the last step at the last sample)."""
    contacts = motion.meta["collision"]["contacts"]
    return np.asarray(contacts[min(sample, len(contacts) - 1)], dtype=float).reshape(-1, 9)


# --- obstacles -----------------------------------------------------------------------------------------------


def test_obstacles_are_drawn_at_their_placements_and_the_held_one_follows_the_hand(course):
    motion = Motion.load(course)
    specs = {spec["name"]: spec for spec in motion.meta["obstacles"]}
    assert len(specs) == 9 and specs["cup"]["frame"] == "right_hand"
    with running([course]) as viewer:
        (views,) = viewer.obstacles
        assert views.problems == [] and set(views.handles) == set(specs)
        for name, spec in specs.items():
            handle, placement = views.handles[name], np.asarray(spec["placement"])
            if name != "cup":
                np.testing.assert_allclose(handle.position, placement[:3, 3], atol=1e-9)
                np.testing.assert_allclose(rotation_of(handle.wxyz), placement[:3, :3], atol=1e-9)
        # the primitives at the coal sizes, the other surfaces closed forms of their shapes
        assert views.handles["shelf"].dimensions == pytest.approx(specs["shelf"]["size"])
        assert views.handles["ball"].radius == pytest.approx(0.06)
        assert (views.handles["post"].radius, views.handles["post"].height) == pytest.approx((0.03, 0.40))
        bar = np.asarray(views.handles["bar"].vertices)  # capsule: radius 0.03 around the z segment ±0.15
        nearest = np.stack([0 * bar[:, 0], 0 * bar[:, 1], np.clip(bar[:, 2], -0.15, 0.15)], axis=1)
        np.testing.assert_allclose(np.linalg.norm(bar - nearest, axis=1), 0.03, atol=1e-6)
        egg = np.asarray(views.handles["egg"].vertices)
        np.testing.assert_allclose((egg / [0.04, 0.06, 0.03]) ** 2 @ np.ones(3), 1.0, atol=1e-9)
        cone = np.asarray(views.handles["cone"].vertices)  # apex at +length/2, base of radius r at -length/2
        assert cone[:, 2].max() == pytest.approx(0.06) and cone[:, 2].min() == pytest.approx(-0.06)
        base = cone[np.isclose(cone[:, 2], -0.06)]
        assert np.linalg.norm(base[:, :2], axis=1).max() == pytest.approx(0.05)
        for name in ("gem", "rock"):  # a convex hull as itself, a non-convex mesh as its hull (scipy's)
            drawn = ConvexHull(np.asarray(views.handles[name].vertices)).volume
            assert drawn == pytest.approx(
                ConvexHull(np.asarray(specs[name]["vertices"])).volume, rel=1e-6
            )  # float32
        star = shape_mesh(specs["rock"])
        assert star.is_convex and len(star.vertices) == 6  # the 8 dents are inside
        # the cup goes where the hand takes it, sample after sample
        held = np.asarray(specs["cup"]["placement"])
        for sample in (0, motion.movements[0].stop, motion.t.size - 1):
            viewer.show(sample)
            expected = frame_pose(motion, "right_hand", sample) @ held
            np.testing.assert_allclose(views.handles["cup"].position, expected[:3, 3], atol=1e-9)
            np.testing.assert_allclose(rotation_of(views.handles["cup"].wxyz), expected[:3, :3], atol=1e-9)
        viewer.set_overlay("obstacles", False)
        assert not any(h.visible for h in views.handles.values())
        viewer.set_overlay("obstacles", True)
        assert all(h.visible for h in views.handles.values())


# --- pairs within detection distance -------------------------------------------------------------------------


def test_near_pairs_are_the_recorded_witness_lines_with_the_smallest_distance(course):
    motion = Motion.load(course)
    collision = motion.meta["collision"]
    d_s, d_i = min(collision["min_distance_m"]), max(collision["detection_distance_m"])
    # a sample where the hand is within d_i of the shelf and some row binds
    sample = next(
        k
        for k in range(motion.t.size - 1)
        if (rows := rows_at(motion, k))[:, 8].any()
        and any("shelf" in collision["pairs"][int(p)] for p in rows[:, 0])
    )
    rows = rows_at(motion, sample)
    with running([course]) as viewer:
        viewer.show(sample)
        (lines,) = viewer.contacts
        active = rows[:, 8] > 0.5
        np.testing.assert_allclose(lines.active.points, rows[active, 2:8].reshape(-1, 2, 3), atol=1e-6)
        np.testing.assert_allclose(lines.near.points, rows[~active, 2:8].reshape(-1, 2, 3), atol=1e-6)
        assert lines.active.visible and lines.near.visible == bool((~active).any())
        np.testing.assert_allclose(lines.ends.points, rows[:, 2:8].reshape(-1, 3), atol=1e-6)
        # the smallest distance in the readout: the recorded one of that step, and its pair
        smallest = collision["distance"][sample]
        pair = collision["pairs"][int(rows[np.argmin(rows[:, 1]), 0])]
        assert rows[:, 1].min() == pytest.approx(smallest)
        assert f"smallest distance **{smallest * 1e3:.1f} mm** ({pair[0]} – {pair[1]})" in (
            viewer.controls.readout.content
        )
        # the distance plot: the recorded smallest distance (mm) over the window, d_s and d_i
        plot = next(p for p in viewer.plots.plots if p.unit == "mm")
        x, curves, _ = viewer.plots.curves(plot, viewer.index, viewer.movements())
        labels = [options["label"] for _, options in curves]
        assert labels == ["course", "course d_s", "course d_i"]
        view = viewer.tracks[0].movements[viewer.movements()[0]]
        inside = (x >= view.t_start) & (x <= view.t_settle)
        samples = np.searchsorted(motion.t, x[inside] - 1e-9)
        recorded = np.array([np.nan if d is None else d for d in collision["distance"]])
        np.testing.assert_allclose(
            curves[0][0][inside], 1e3 * recorded[np.minimum(samples, samples.size - 1)]
        )
        assert np.all(curves[1][0] == 1e3 * d_s) and np.all(curves[2][0] == 1e3 * d_i)
        viewer.set_overlay("near pairs", False)
        assert not (lines.active.visible or lines.near.visible or lines.ends.visible)
        viewer.set_overlay("near pairs", True)
        assert lines.active.visible


def test_pair_colours_run_from_red_at_d_s_to_green_at_d_i():
    colours = distance_colors(np.array([0.0, 0.02, 0.035, 0.05, 0.08]), 0.02, 0.05)
    np.testing.assert_array_equal(colours[[0, 1]], [RAMP[0], RAMP[0]])  # at and below d_s
    np.testing.assert_array_equal(colours[2], RAMP[1])  # half-way
    np.testing.assert_array_equal(colours[[3, 4]], [RAMP[2], RAMP[2]])  # at and beyond d_i


# --- hand-overs ----------------------------------------------------------------------------------------------


def test_hand_overs_are_marked_on_the_slider_and_the_speed_and_sigma_plots(course):
    motion = Motion.load(course)
    (record,) = motion.meta["handovers"]  # one, in the first reach
    movement = next(m for m in motion.movements if m.label == record["movement"])
    expected = motion.t[movement.start] + record["time"]
    with running([course]) as viewer:
        (track,) = viewer.tracks
        np.testing.assert_allclose(track.handovers, [expected])
        assert viewer._handover_marks() == [(viewer.timeline.index_at(expected), "hand-over")]
        viewer.show(movement.start + 5)
        marked = {}
        for plot in viewer.plots.plots:
            data, series, _ = viewer.plots._content(plot, viewer.index, viewer.movements())
            labels = [s["label"] for s in series]
            if "course hand-over" in labels:
                column = np.asarray(data[labels.index("course hand-over")], dtype=float)
                x = np.asarray(data[0], dtype=float)
                marked[plot.title] = (x[np.isfinite(column)], column[np.isfinite(column)])
        assert set(marked) == {"hand speed", "singular values σᵢ of J L⁻ᵀ, threshold ε"}
        for times, values in marked.values():  # a vertical segment at the instant, floor to ceiling
            np.testing.assert_allclose(times, [expected, expected])
            assert values[0] < values[1]


# --- the paper's movements and the smoothness metrics --------------------------------------------------------


def test_the_papers_movements_are_red_over_the_black_sequence_with_their_names(exp3):
    path, result = exp3
    motion = result.motion
    assert motion.meta["paper_movements"] == {"C→E": "3.1", "D→F": "3.2"}  # tasks/exp3.toml names them
    with running([path]) as viewer:
        (track,), (drawn,) = viewer.tracks, viewer.sequences
        positions = track.positions

        def segments(labels: set[str]) -> np.ndarray:
            chosen = [m for m in motion.movements if m.label in labels]
            return np.concatenate(
                [
                    np.stack([positions[m.start : m.settle], positions[m.start + 1 : m.settle + 1]], 1)
                    for m in chosen
                ]
            )

        studied = {m.label for m in motion.movements if not m.approach}
        np.testing.assert_allclose(drawn.named.points, segments({"C→E", "D→F"}), atol=1e-6)
        np.testing.assert_allclose(drawn.sequence.points, segments(studied - {"C→E", "D→F"}), atol=1e-6)
        assert np.all(np.asarray(drawn.named.colors).reshape(-1, 3) == PAPER_COLOR)
        assert np.all(np.asarray(drawn.sequence.colors).reshape(-1, 3) == SEQUENCE_COLOR)
        assert sorted(label.text for label in drawn.labels) == ["3.1: C→E", "3.2: D→F"]
        for label in drawn.labels:  # each name just above its own path
            movement = next(m for m in motion.movements if label.text.endswith(m.label))
            own = positions[movement.start : movement.stop + 1]
            assert np.linalg.norm(own - np.asarray(label.position), axis=1).min() < 0.031
        # the navigator and the metrics table name them too, with the smoothness reproduce measures
        options = list(viewer.navigator.dropdown.options)
        named_options = [o for o in options if "paper" in o]
        assert len(named_options) == 2 and any(" D→F · paper 3.2 · LI" in o for o in named_options)
        assert any(" C→E · paper 3.1 · LI" in o for o in named_options)
        named = next(k for k, m in enumerate(motion.movements) if m.label == "D→F")
        viewer.show(
            viewer.timeline.index_at(0.5 * (track.movements[named].t_start + track.movements[named].t_stop))
        )
        table = table_of(viewer.metrics.content)
        values = next(r.metrics for r in result.movements if r.movement.label == "D→F")
        assert table["paper"] == ["**3.2**"] and table["movement"][0].startswith("D→F")
        assert table["LI %"] == [f"{values['linearity_index']:.2f}"]
        assert table["dimensionless jerk"] == [f"{values['dimensionless_jerk']:.0f}"]
        assert table["SPARC"] == [f"{values['sparc']:.2f}".replace("-", "−")]
        assert table["10 ms Δv %"] == [f"{100 * values['max_speed_change']:.1f}"]
        viewer.set_overlay("paper's movements", False)
        assert not (drawn.named.visible or drawn.sequence.visible or any(x.visible for x in drawn.labels))


# --- in the browser ------------------------------------------------------------------------------------------


def node_props(page, name: str) -> dict:
    """The props of scene node ``name`` as the page holds them (the messages Viser sent it)."""
    return page.evaluate(
        "(name) => { const n = window.__viserSceneTree.getState()[name]; return n ? n.message.props : null; }",
        name,
    )


def red_pixels(page) -> int:
    """Pixels of the 3-D canvas within 30 of the paper's red."""
    from test_viewer import scene_picture

    picture = scene_picture(page)
    return int((np.abs(picture - np.array(PAPER_COLOR)).max(axis=2) < 30).sum())


@browser_test
def test_the_page_draws_obstacles_near_pairs_paper_movements_and_hand_overs(course):
    motion = Motion.load(course)
    collision = motion.meta["collision"]
    sample = next(k for k in range(motion.t.size - 1) if rows_at(motion, k)[:, 8].any())
    with running([course]) as viewer:
        viewer.shadow_toggle.value = False  # software WebGL draws shadow maps slowly
        with browser_page(1280, 800) as page:
            page.goto(viewer.url)
            wait_for_scene(page, viewer)
            dismiss_notifications(page)
            viewer.show(sample)
            (views,), (lines,) = viewer.obstacles, viewer.contacts
            wait_for_pose(page, [*viewer.robots[0].nodes.values(), views.handles["cup"]])
            # every obstacle is in the page, the cup where the hand holds it at this sample
            for name, handle in views.handles.items():
                assert node_props(page, handle.name) is not None, name
            # the near pairs' lines as the page holds them: the recorded witness points of the step
            rows = rows_at(motion, sample)
            active = rows[:, 8] > 0.5

            def page_segments(handle) -> np.ndarray:
                points = page.evaluate(
                    "(name) => Array.from(window.__viserSceneTree.getState()[name].message.props.points)",
                    handle.name,
                )
                return np.asarray(points, dtype=float).reshape(-1, 2, 3)

            assert wait_until(lambda: page_segments(lines.active).shape == (int(active.sum()), 2, 3))
            np.testing.assert_allclose(
                page_segments(lines.active), rows[active, 2:8].reshape(-1, 2, 3), atol=1e-6
            )
            smallest = collision["distance"][sample] * 1e3
            page.get_by_text(f"{smallest:.1f} mm", exact=True).first.wait_for(state="visible")
            # the paper's names on the scene, the hand-over on the slider, the distance plot among the charts
            page.get_by_text("hand-over", exact=True).first.wait_for(state="visible")
            names = [node_props(page, label.name)["text"] for label in viewer.sequences[0].labels]
            assert names == ["3.1: front→up", "3.2: up→left"]
            labels = page.evaluate(
                "() => Object.values(window.__viserTestpoints.uplots).map(u => u.chart.series.map(s => s.label))"
            )
            assert any("course d_s" in series for series in labels)
            assert sum("course hand-over" in series for series in labels) == 2  # speed and σ
            # the toggles, clicked in the page, hide what they name there (three.js objects made invisible)
            visibility = "const s = window.__viserSceneTree.getState()[n]; return s && s.effectiveVisibility"
            shown = f"(names) => names.every(n => {{ {visibility} === true; }})"
            hidden = f"(names) => names.every(n => {{ {visibility} === false; }})"
            pairs = [lines.active.name, lines.ends.name]
            red = [viewer.sequences[0].named.name, *(label.name for label in viewer.sequences[0].labels)]
            solids = [h.name for h in views.handles.values()]
            page.wait_for_function(shown, arg=pairs + red + solids)
            with_red = red_pixels(page)
            page.get_by_text("Near pairs", exact=True).click()  # pairs at d_s are red too: off first
            page.wait_for_function(hidden, arg=pairs)
            page.get_by_text("Paper's movements", exact=True).click()
            page.wait_for_function(hidden, arg=red)
            wait_for_pose(page, list(viewer.robots[0].nodes.values()))  # a frame drawn since
            # the red paths are gone from the picture (polled: software WebGL may show one more frame of them)
            assert with_red > 50
            assert wait_until(lambda: red_pixels(page) < 0.5 * with_red, timeout=10.0)
            page.get_by_text("Obstacles", exact=True).click()
            page.wait_for_function(hidden, arg=solids)
            assert not any(h.visible for h in views.handles.values())
