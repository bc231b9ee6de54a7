"""The Viser viewer: timeline, overlays, plots, robots posed from files, cameras, joints, listening address, bad
input, and the page in a real (headless Debian) chromium: keyboard, navigator, presets, plots, recording."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from browser.chromium import (
    browser_page,
    dismiss_notifications,
    wait_for_plots,
    wait_for_pose,
    wait_for_scene,
)
from browser.motions import hand_reaches
from browser.pages import browser_test, in_view, labelled_input, only_client, page_of, running, wait_until
from scipy.integrate import trapezoid
from scipy.spatial.transform import Rotation, Slerp

import qpreach as qr
from qpreach.capture import write_trc
from qpreach.tracking import reach, track
from qpreach.viewer import Viewer, load_tracks, serve
from qpreach.viewer.boxes import box_rows
from qpreach.viewer.camera import PRESETS, box_corners, frame_box, preset_direction
from qpreach.viewer.joints import angle_joints, bound_active, choose_joints
from qpreach.viewer.plots import thinned, with_cursor, with_margins
from qpreach.viewer.recording import video_instants
from qpreach.viewer.scene import geometry_corners, side_by_side_offsets, track_color
from qpreach.viewer.timeline import Playback, SharedTimeline

# --- fixtures and independent references ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A filtered and an unfiltered two-reach motion of human23, a corrupt file, a text file, a missing path."""
    folder = tmp_path_factory.mktemp("motions")
    paths = {"filtered": folder / "filtered.npz", "unfiltered": folder / "unfiltered.npz"}
    hand_reaches(threshold=0.3).save(paths["filtered"])
    hand_reaches(threshold=0.0).save(paths["unfiltered"])
    paths["corrupt"] = folder / "corrupt.npz"
    paths["corrupt"].write_bytes(b"PK\x03\x04 not really a zip archive")
    paths["text"] = folder / "notes.txt"
    paths["text"].write_text("a text file, not a motion\n")
    paths["missing"] = folder / "missing.npz"
    return paths


def geometry_placements(robot: qr.Robot, q: np.ndarray) -> dict[str, pin.SE3]:
    """World placement of every visual part at ``q``, straight from Pinocchio on fresh data."""
    geometry = robot.geometry("visual")
    data, geometry_data = robot.model.createData(), pin.GeometryData(geometry)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geometry, geometry_data)
    return {obj.name: geometry_data.oMg[k].copy() for k, obj in enumerate(geometry.geometryObjects)}


def pose_error(viewer: Viewer, track: int, sample: int) -> float:
    """Largest distance (m) and rotation angle (rad) between the drawn parts and Pinocchio's placements."""
    robot = viewer.tracks[track].robot
    expected = geometry_placements(robot, viewer.tracks[track].motion.q[sample])
    nodes = viewer.robots[track].nodes
    assert set(nodes) == set(expected)
    worst = 0.0
    for name, placement in expected.items():
        w, x, y, z = nodes[name].wxyz
        rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
        worst = max(
            worst,
            float(np.linalg.norm(np.asarray(nodes[name].position) - placement.translation)),
            float(np.linalg.norm(pin.log3(rotation.T @ placement.rotation))),
        )
    return worst


def listening_addresses(port: int) -> set[str]:
    """Addresses of the sockets listening on TCP ``port``, read from the kernel's tables (Linux)."""
    found = set()
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                fields = line.split()
                address, port_hex = fields[1].split(":")
                if fields[3] != "0A" or int(port_hex, 16) != port:  # 0A: LISTEN
                    continue
                raw = bytes.fromhex(address)
                if sys.byteorder == "little":  # the kernel prints each 32-bit word in host order
                    raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
                found.add(socket.inet_ntop(family, raw))
    return found


def connects(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return True
    except OSError:
        return False


# --- timeline ------------------------------------------------------------------------------------------------


def test_shared_timeline_matches_samples_by_time():
    fast = np.arange(101) * 0.01  # 100 Hz over 1 s
    slow = 0.25 + np.arange(31) * 0.03  # 33 Hz, starting later, ending earlier
    timeline = SharedTimeline([fast, slow])
    expected = np.unique(np.round(np.concatenate([fast, slow]), 9))
    np.testing.assert_allclose(timeline.times, expected, atol=1e-9)
    for k, times in enumerate((fast, slow)):
        for j, instant in enumerate(timeline.times):
            before = np.flatnonzero(times <= instant + 1e-9)
            want = before[-1] if before.size else 0
            assert timeline.sample(k, j) == want
    assert timeline.index_at(0.255) == int(np.flatnonzero(timeline.times <= 0.255)[-1])
    assert timeline.index_at(-1.0) == 0 and timeline.index_at(9.0) == len(timeline) - 1


def test_playback_clock_speed_loop_and_end():
    timeline = SharedTimeline([np.arange(101) * 0.01])
    state = {"index": 10, "ended": 0}
    playback = Playback(
        timeline,
        current=lambda: state["index"],
        seek=lambda i: state.update(index=i),
        on_end=lambda: state.update(ended=state["ended"] + 1),
    )
    playback.speed = 2.0
    state["index"] = playback.advance(0.05)  # 0.1 s + 2 × 0.05 s
    assert state["index"] == 20
    playback.speed = 0.1  # slow motion: a frame shorter than a sample still moves the clock
    for _ in range(3):
        new = playback.advance(0.03)
        state["index"] = state["index"] if new is None else new
    assert state["index"] == timeline.index_at(0.2 + 3 * 0.003)
    state["index"] = 50  # the user drags the slider: the clock follows
    playback.speed = 1.0
    assert playback.advance(0.1) == 60
    state["index"] = 95
    playback.loop = True
    assert playback.advance(0.1) == timeline.index_at(0.05)  # wrapped around
    state["index"] = 95
    playback.loop = False
    playback._playing.set()
    assert playback.advance(0.1) == 100
    assert not playback.playing and state["ended"] == 1
    playback.close()


# --- what is drawn -------------------------------------------------------------------------------------------


def test_track_measures_each_movement(files):
    (track,), errors = load_tracks(files["filtered"])
    assert errors == [] and track.frame == "right_hand" and track.has_orientation
    robot, motion = track.robot, track.motion
    data = robot.model.createData()
    fid = robot.model.getFrameId("right_hand")
    poses = []
    for q in motion.q:
        pin.framesForwardKinematics(robot.model, data, q)
        poses.append(data.oMf[fid].copy())
    positions = np.array([p.translation for p in poses])
    rotations = np.array([p.rotation for p in poses])
    np.testing.assert_allclose(track.positions, positions, atol=1e-12)
    assert [m.label for m in track.movements] == ["front", "up-left"]
    for view, record in zip(track.movements, motion.movements, strict=True):
        window = slice(record.start, record.settle + 1)  # rest to rest, as `qpreach reproduce` measures
        path, times = positions[window], motion.t[window]
        a, b = path[0], path[-1]
        along = np.clip((path - a) @ (b - a) / np.dot(b - a, b - a), 0, 1)
        distance = np.linalg.norm(path - (a + along[:, None] * (b - a)), axis=1).max()
        assert view.linearity_index == pytest.approx(100 * distance / np.linalg.norm(b - a), rel=1e-9)
        assert view.dr_max == pytest.approx(qr.metrics.max_geodesic_distance(rotations[window]), rel=1e-9)
        # smoothness beside LI and dr_max: the metric functions on the same samples
        assert view.dimensionless_jerk == pytest.approx(qr.metrics.dimensionless_jerk(times, path), rel=1e-9)
        assert view.sparc == pytest.approx(
            qr.metrics.sparc(times, qr.metrics.speed_profile(times, path)), rel=1e-9
        )
        assert view.max_speed_change == pytest.approx(qr.metrics.max_speed_change(times, path), rel=1e-9)
        assert 0 < view.max_speed_change < 1 and view.sparc < 0 and view.dimensionless_jerk > np.sqrt(360) - 1
        np.testing.assert_allclose(view.chord[1], np.asarray(record.goals["right_hand"])[:3, 3])
    assert track.movement_index(0) == 0
    assert track.movement_index(motion.movements[1].start + 1) == 1
    assert track.threshold == 0.3


def test_rotation_boxes_are_motion_and_minimum_jerk_geodesic(files):
    (track,), _ = load_tracks(files["filtered"])
    movement = track.movements[1]
    rows = box_rows(track.t, track.rotations, movement, count=6)
    grid = np.linspace(track.t[movement.start], track.t[movement.stop], 6)
    nearest = [int(np.argmin(np.abs(track.t - g))) for g in grid]
    np.testing.assert_allclose(rows.times, track.t[nearest])
    np.testing.assert_allclose(rows.motion, track.rotations[nearest])
    tau = (rows.times - track.t[movement.start]) / (track.t[movement.stop] - track.t[movement.start])
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ends = Rotation.from_matrix([track.rotations[movement.start], track.rotations[movement.stop]])
    np.testing.assert_allclose(rows.geodesic, Slerp([0.0, 1.0], ends)(s).as_matrix(), atol=1e-9)


def test_cursor_is_a_vertical_segment_at_the_current_time():
    x = np.array([0.0, 0.1, 0.2, 0.3])
    y = np.array([1.0, 2.0, 3.0, 4.0])
    xs, ys, cursor = with_cursor(x, [y], 0.2, -1.0, 5.0)
    np.testing.assert_array_equal(xs, [0.0, 0.1, 0.2, 0.2, 0.2, 0.3])
    np.testing.assert_array_equal(ys, [1.0, 2.0, 3.0, 3.0, 3.0, 4.0])
    assert np.isnan(cursor[[0, 1, 2, 5]]).all() and list(cursor[3:5]) == [-1.0, 5.0]


@pytest.mark.parametrize("name", ["human23", "gepetto_human", "panda"])
def test_robot_is_posed_from_the_file(name, tmp_path):
    robot = qr.load_robot(name)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_rest)
    start = data.oMf[robot.frame_id(robot.end_effector)]
    goal = pin.SE3(start.rotation, start.translation + np.array([0.05, 0.05, 0.05]))
    ik = qr.IK(robot, [qr.FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=0.0)])
    track(ik, robot.q_rest, [reach("nudge", goal, 0.2)], settle=0.05).save(tmp_path / "m.npz")
    with running([tmp_path / "m.npz"]) as viewer:
        assert viewer.errors == [] and viewer.robots[0] is not None
        last = len(viewer.timeline) - 1
        for index in (0, last // 2, last):
            viewer.show(index)
            assert viewer.controls.slider.value == index
            assert pose_error(viewer, 0, viewer.samples()[0]) < 1e-6
        assert pose_error(viewer, 0, 0) > 1e-3  # the robot really moved


def test_several_files_share_the_timeline_and_plots(files):
    with running([files["filtered"], files["unfiltered"]]) as viewer:
        assert [t.name for t in viewer.tracks] == ["filtered", "unfiltered"]
        middle = viewer.tracks[0].movements[0].stop // 2
        viewer.show(middle)
        assert viewer.samples() == [middle, middle]
        assert pose_error(viewer, 0, middle) < 1e-6 and pose_error(viewer, 1, middle) < 1e-6
        # the filter changed the motion: the two robots are not in the same pose
        q0, q1 = (t.motion.q[middle] for t in viewer.tracks)
        assert np.abs(q0 - q1).max() > 1e-3
        viewer.set_layout("side by side")
        assert viewer.nodes[0].position[1] == 0.0 and viewer.nodes[1].position[1] > 0.3
        viewer.set_layout("overlaid")
        assert viewer.nodes[1].position[1] == 0.0

        x, *series, cursor = viewer.plots.plots[0].handle.data  # hand speed
        movement = viewer.tracks[0].movements[0]
        at = np.flatnonzero(np.isfinite(cursor))
        assert len(at) == 2 and np.all(x[at] == viewer.timeline.times[middle])
        keep = np.ones(x.size, bool)
        keep[at] = False
        x, speed, minimum_jerk = x[keep], series[0][keep], series[1][keep]
        moving = (x >= movement.t_start) & (x <= movement.t_stop)
        # ∫ of the minimum-jerk profile over the movement is the chord; of the speed, the path length
        assert trapezoid(minimum_jerk[moving], x[moving]) == pytest.approx(movement.chord_length, rel=2e-3)
        path = viewer.tracks[0].positions[movement.start : movement.stop + 1]
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        assert trapezoid(speed[moving], x[moving]) == pytest.approx(length, rel=0.02)

        x, *series, cursor = viewer.plots.plots[2].handle.data  # σ with the threshold
        sigma = viewer.tracks[0].motion.sigma
        assert len(series) == 2 * sigma.shape[1] + 1  # σᵢ of both motions, ε of the filtered one only
        np.testing.assert_allclose(series[sigma.shape[1]][1:-1], 0.3)  # NaN only at the two x margins
        assert np.isnan(series[sigma.shape[1]][[0, -1]]).all()
        labels = [s["label"] for s in viewer.plots.plots[2].handle.series]
        assert labels == [
            "t (s)",
            *(f"filtered σ{i + 1}" for i in range(sigma.shape[1])),
            "filtered ε",
            *(f"unfiltered σ{i + 1}" for i in range(sigma.shape[1])),
            "now",
        ]  # every curve labelled, the σᵢ of one motion in shades of its colour
        assert len({s["stroke"] for s in viewer.plots.plots[2].handle.series[1:4]}) == 3

        viewer.overlay_toggles["hand path"].value = False  # as a click on the page's checkbox does
        assert not any(o.path.visible for o in viewer.overlays) and all(
            o.chord.visible for o in viewer.overlays
        )
        viewer.overlay_toggles["rotation boxes"].value = False
        assert viewer.boxes._handles and not any(h.visible for h in viewer.boxes._handles)
        viewer.overlay_toggles["hand path"].value = True
        assert all(o.path.visible for o in viewer.overlays)
        viewer.controls.speed.value = 2.5
        viewer.controls.loop.value = False
        assert viewer.controls.playback.speed == 2.5 and not viewer.controls.playback.loop

        second = viewer.tracks[0].movements[1]
        viewer.show(second.start + 3)
        assert viewer.movements() == [1, 1]
        assert (
            "up-left" in viewer.metrics.content and f"{second.linearity_index:.2f}" in viewer.metrics.content
        )
        x, *_ = viewer.plots.plots[0].handle.data
        assert x[1] == pytest.approx(second.t_start) and x[-2] == pytest.approx(second.t_settle)
        assert x[0] < second.t_start and x[-1] > second.t_settle  # the x axis reaches past the window
        assert viewer.boxes.key == (0, 1)
        for plot in viewer.plots.plots:  # labelled axes
            assert plot.handle.axes[0]["label"] == "t (s)" and plot.handle.axes[1]["label"] == plot.unit
        # two motions: each robot wears its track colour, the one its legend square and its path have
        for k, robot in enumerate(viewer.robots):
            assert robot.tinted and all(tuple(h.color) == track_color(k) for h in robot.nodes.values())
            assert tuple(np.asarray(viewer.overlays[k].path.colors).reshape(-1, 3)[0]) == track_color(k)


def test_markers_and_undrawable_robots_show_their_paths(tmp_path):
    t = np.linspace(0.0, 1.0, 51)
    hand = np.stack([0.3 * t, 0.1 * np.sin(np.pi * t), 0.2 + 0 * t], axis=1)
    qr.motion.Motion(t=t, q=np.zeros((t.size, 0)), markers={"pelvis": 0 * hand, "hand": hand}).save(
        tmp_path / "captured.npz"
    )
    urdf = tmp_path / "arm.urdf"  # a two-joint arm whose mesh file does not exist
    inertia = (
        '<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    joint = '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="2"/>'
    urdf.write_text(
        f'<robot name="arm"><link name="base"/><link name="l1"><visual><geometry>'
        f'<mesh filename="{tmp_path}/gone.stl"/></geometry></visual>{inertia}</link><link name="l2">{inertia}</link>'
        f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>{joint}</joint>'
        f'<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/>'
        f"{joint}</joint></robot>"
    )
    q = np.stack([t, -t], axis=1)
    qr.motion.Motion(t=t, q=q, robot={"urdf": str(urdf)}).save(tmp_path / "arm.npz")
    messages: list[str] = []
    with running([tmp_path / "captured.npz", tmp_path / "arm.npz"], log=messages.append) as viewer:
        captured, _ = viewer.tracks
        assert captured.frame == "hand" and captured.rotations is None and viewer.robots[0] is None
        assert (
            viewer.robots[1] is None
            and "gone.stl" in viewer.errors[0]
            and messages == [f"qpreach view: {viewer.errors[0]}"]
        )
        assert "cannot be drawn" in viewer.problems.content
        viewer.show(25)
        np.testing.assert_allclose(viewer.overlays[0].path.points[-1, 1], hand[25], atol=1e-6)
        assert [m.label for m in captured.movements] == ["whole motion"]
        assert captured.movements[0].linearity_index == pytest.approx(
            100 * 0.1 / 0.3, rel=1e-3
        )  # a half sine of height 0.1 over a 0.3 chord


def test_a_position_task_shows_no_orientation_metrics(tmp_path):
    hand_reaches(threshold=0.3, orientation=False).save(tmp_path / "position.npz")
    with running([tmp_path / "position.npz"]) as viewer:
        (track,) = viewer.tracks
        assert not track.has_orientation and track.rotations is None and track.angular_speed is None
        assert all(m.dr_max is None and m.rotation_angle is None for m in track.movements)
        assert [p.title for p in viewer.plots.plots] == [
            "hand speed",
            "singular values σᵢ of J L⁻ᵀ, threshold ε",
            "filter damping αᵢ",
        ]  # no angular speed against a reference the task never asked for
        viewer.show(track.movements[1].start + 2)
        assert viewer.boxes._handles == []  # no rotation boxes
        rows = {
            r.split("|")[1].strip(): r.split("|")[2].strip()
            for r in viewer.metrics.content.splitlines()[2:]
            if r.startswith("|")
        }
        assert rows["dr_max"] == "–" and rows["LI %"] != "–"  # a column per track, a row per metric


def test_a_capture_file_given_as_a_motion_says_what_it_is(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    write_trc(tmp_path / "trial.trc", t, {"hand": np.stack([t, 0 * t, 0 * t], axis=1)}, units="m")
    tracks, errors = load_tracks([tmp_path / "trial.trc"])
    assert tracks == [] and len(errors) == 1
    assert "trial.trc: is a TRC marker file, not a qpreach motion" in errors[0]
    assert "motion files (.npz" in errors[0] and f"--capture {tmp_path / 'trial.trc'}" in errors[0]
    assert "pickle" not in errors[0]


def test_an_unknown_hand_frame_is_reported_and_the_default_shown(files):
    tracks, errors = load_tracks([files["filtered"]], frame="no_such_frame")
    assert [t.frame for t in tracks] == ["right_hand"]
    assert len(errors) == 1 and "unknown frame 'no_such_frame'" in errors[0] and "right_elbow" in errors[0]
    tracks, errors = load_tracks([files["filtered"]], frame="right_forearm")
    assert errors == [] and tracks[0].frame == "right_forearm"


def test_cursor_stays_inside_the_x_axis_at_both_ends():
    x = np.linspace(0.0, 1.0, 11)
    for t in (0.0, 1.0):  # the first and the last sample
        xs, y, cursor = with_margins(with_cursor(x, [x**2], t, 0.0, 1.0), 0.015)
        at = xs[np.isfinite(cursor)]
        assert np.all(at == t) and xs.min() < t < xs.max()
        assert np.isnan(y[[0, -1]]).all() and np.isnan(cursor[[0, -1]]).all()
    chosen = thinned(0, 22_000)
    assert chosen[0] == 0 and chosen[-1] == 22_000 and chosen.size <= 2001


def test_side_by_side_tracks_stay_clear_of_each_others_sweep(files):
    with running([files["filtered"], files["unfiltered"]], layout="side by side") as viewer:
        boxes = []
        for k, shown in enumerate(viewer.tracks):
            offset = np.array([0.0, viewer.nodes[k].position[1], 0.0])
            # independent: every visual part at every sample, not the viewer's thinned sweep
            corners = np.concatenate([geometry_corners(shown.robot, q) for q in shown.motion.q[::3]]) + offset
            boxes.append((corners.min(axis=0), corners.max(axis=0)))
        assert (
            boxes[1][0][1] > boxes[0][1][1] + 0.2
        )  # the second robot's reach stays 20 cm clear of the first
        lower, upper = viewer.scene_box()
        pose = frame_box(lower, upper, preset_direction("three-quarter"), np.radians(75), 1.0)
        camera = (
            viewer.server.initial_camera
        )  # what a new browser sees: both robots, from the command line on
        np.testing.assert_allclose(camera.position, pose.position)
        np.testing.assert_allclose(camera.look_at, pose.look_at)
    offsets = side_by_side_offsets(
        [(np.zeros(3), np.array([1.0, 0.4, 1.0])), (np.array([0, -0.5, 0]), np.ones(3))]
    )
    assert offsets == [0.0, pytest.approx(0.4 + 0.3 + 0.5)]


@pytest.mark.parametrize("preset", list(PRESETS))
def test_camera_presets_frame_every_corner(preset):
    lower, upper = np.array([-0.3, -0.9, 0.0]), np.array([0.6, 0.4, 1.3])
    fov, aspect = np.radians(60), 0.7
    pose = frame_box(lower, upper, preset_direction(preset), fov, aspect)
    forward = pose.look_at - pose.position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, pose.up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    local = (box_corners(lower, upper) - pose.position) @ np.stack([right, down, forward], axis=1)
    image = np.abs(local[:, :2] / local[:, 2:]) / np.array([np.tan(fov / 2) * aspect, np.tan(fov / 2)])
    assert np.all(local[:, 2] > 0) and image.max() <= 1.0  # every corner in the picture
    assert image.max() == pytest.approx(0.9, abs=1e-9)  # and the nearest edge at the 90 % margin: tight
    np.testing.assert_allclose(-forward, preset_direction(preset))


def test_joint_angles_limits_and_bound_active_samples(files):
    (track,), _ = load_tracks(files["filtered"])
    joints = angle_joints(track.robot)
    urdf = ET.fromstring(track.robot.urdf)  # independent of Pinocchio: the URDF's own numbers
    revolute = {j.get("name"): j for j in urdf.iter("joint") if j.get("type") == "revolute"}
    assert set(joints) == set(revolute)
    for name, joint in joints.items():
        limit = revolute[name].find("limit")
        assert joint.lower == pytest.approx(np.degrees(float(limit.get("lower"))))
        assert joint.upper == pytest.approx(np.degrees(float(limit.get("upper"))))
    elbow = joints["right_elbow_flexion"]
    flags = bound_active(track.motion, elbow.v_index)
    assert not flags[0] and np.array_equal(flags[1:], track.motion.active[:, elbow.v_index])
    assert choose_joints("right_elbow_*, right_wrist_flexion", joints) == [
        "right_elbow_flexion",
        "right_wrist_flexion",
    ]
    with pytest.raises(qr.UnknownNameError, match=r"unknown joint 'elbow'.*right_elbow_flexion"):
        choose_joints("elbow", joints)


def test_video_frames_cover_the_range_at_the_frame_rate():
    timeline = SharedTimeline([np.arange(121) * 0.01])  # 1.2 s at 100 Hz
    instants = video_instants(timeline, 10, 110, fps=30.0, speed=1.0)
    assert len(instants) == 31  # 1.0 s at 30 frames/s: frames at 0, 1/30, ..., 30/30 s
    expected = [timeline.index_at(0.1 + j / 30) for j in range(31)]
    assert list(instants) == expected and instants[-1] == 110
    assert len(video_instants(timeline, 10, 110, fps=30.0, speed=0.5)) == 61  # slow motion: twice as long
    with pytest.raises(qr.ViewerError, match="frame rate"):
        video_instants(timeline, 0, 10, fps=0.0, speed=1.0)


# --- listening address and bad input -------------------------------------------------------------------------


def test_listens_on_loopback_only_unless_asked(files):
    with running([files["filtered"]]) as viewer:
        assert viewer.host == "127.0.0.1" and viewer.url == f"http://127.0.0.1:{viewer.port}"
        assert listening_addresses(viewer.port) == {"127.0.0.1"}
        assert connects("127.0.0.1", viewer.port)
        assert not connects("127.0.0.2", viewer.port)  # another address of this machine: refused
        assert "viser" in page_of(viewer.url).lower()
    with running([files["filtered"]], host="0.0.0.0") as viewer:  # the check can fail: all interfaces
        assert listening_addresses(viewer.port) == {"0.0.0.0"}
        assert connects("127.0.0.2", viewer.port)


def test_busy_port_moves_to_the_next_free_one_and_says_so(files):
    messages: list[str] = []
    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen()
        busy = squatter.getsockname()[1]
        with running([files["filtered"]], port=busy, log=messages.append) as viewer:
            assert viewer.requested_port == busy and viewer.port != busy
            assert messages == [f"qpreach view: port {busy} is busy; serving on port {viewer.port} instead"]
            assert "viser" in page_of(viewer.url).lower()


def test_addresses_it_can_never_listen_on_are_clear_errors(files):
    with pytest.raises(qr.ViewerError, match=re.escape("203.0.113.9")):
        serve([files["filtered"]], host="203.0.113.9", port=0, block=False)
    with pytest.raises(qr.ViewerError, match=re.escape("0-65535")):
        serve([files["filtered"]], port=70000, block=False)
    with pytest.raises(qr.ViewerError, match=re.escape("no-such-host.invalid")):
        serve([files["filtered"]], host="no-such-host.invalid", port=0, block=False)


def test_unreadable_files_are_reported_and_the_rest_served(files):
    bad = [files["missing"], files["corrupt"], files["text"]]
    messages: list[str] = []
    with running([files["filtered"], *bad], log=messages.append) as viewer:
        assert [t.name for t in viewer.tracks] == ["filtered"]
        assert len(viewer.errors) == 3 and len(messages) == 3
        for path, error, message in zip(bad, viewer.errors, messages, strict=True):
            assert error.startswith(str(path)) and str(path) in message
            assert str(path) in viewer.problems.content
        assert "not found" in viewer.errors[0] and "not a readable" in viewer.errors[1]
        assert "viser" in page_of(viewer.url).lower()
    with running(bad, log=messages.append) as viewer:  # nothing readable: still serves, with the errors
        assert viewer.tracks == [] and len(viewer.errors) == 3 and viewer.plots is None
        assert "viser" in page_of(viewer.url).lower()


def test_command_prints_the_url_serves_and_stops_on_ctrl_c(files):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    command = [sys.executable, "-m", "qpreach.cli", "view", str(files["filtered"]), str(files["missing"])]
    command.append("--keep-going")  # serve the readable file; without it the missing one is exit status 2
    process = subprocess.Popen(
        [*command, "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                break
            if line.startswith("qpreach view:"):
                url = line.split(" at ")[1].split()[0]
        assert url == f"http://127.0.0.1:{port}", process.stderr.read() if url is None else url
        assert "viser" in page_of(url).lower()
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130
    assert f"qpreach view: {files['missing']}: motion file not found" in stderr
    assert "Traceback" not in stderr


def test_command_rejects_a_host_it_cannot_listen_on(files):
    result = subprocess.run(
        [sys.executable, "-m", "qpreach.cli", "view", str(files["filtered"]), "--host", "203.0.113.9"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert (
        result.stderr.strip().splitlines()[-1].startswith("qpreach view: error: cannot listen on 203.0.113.9")
    )
    assert "Traceback" not in result.stderr


# --- in the browser ------------------------------------------------------------------------------------------


def scene_picture(page) -> np.ndarray:
    """RGB pixels of the three.js canvas (the largest canvas of the page)."""
    from io import BytesIO

    from PIL import Image

    box = page.evaluate(
        """() => {
            const canvases = [...document.querySelectorAll('canvas')];
            const c = canvases.reduce((a, b) => (a.width * a.height >= b.width * b.height ? a : b));
            const r = c.getBoundingClientRect();
            return {x: r.x, y: r.y, width: r.width, height: r.height};
        }"""
    )
    return np.asarray(Image.open(BytesIO(page.screenshot(clip=box))).convert("RGB"), dtype=float)


def robot_handles(viewer: Viewer) -> list:
    """The scene nodes of every drawn robot part (what a pose update moves)."""
    return [h for robot in viewer.robots if robot is not None for h in robot.nodes.values()]


def drawn_picture(page, viewer: Viewer) -> np.ndarray:
    """The canvas once the page has drawn every robot part where the server put it."""
    wait_for_pose(page, robot_handles(viewer))
    return scene_picture(page)


@pytest.fixture(scope="module")
def page_and_viewer(files, tmp_path_factory):
    messages: list[str] = []
    exports = tmp_path_factory.mktemp("exports")
    with running(
        [files["filtered"], files["unfiltered"], files["missing"]], log=messages.append, save_dir=exports
    ) as viewer:
        # Software WebGL (SwiftShader) renders shadow maps slowly on a CPU; the page works the same without.
        viewer.shadow_toggle.value = False
        viewer.messages = messages
        with browser_page(1280, 800) as page:
            page.goto(viewer.url)
            wait_for_scene(page, viewer)
            yield page, viewer


def canvas_point(page) -> tuple[float, float]:
    """A point of the 3-D canvas away from every control (a click there gives it the keyboard)."""
    box = page.evaluate(
        """() => { const c = [...document.querySelectorAll('canvas')]
            .reduce((a, b) => (a.width * a.height >= b.width * b.height ? a : b)).getBoundingClientRect();
            return [c.x + 0.5 * c.width, c.y + 0.9 * c.height]; }"""
    )
    return box[0], box[1]


@browser_test
def test_page_shows_scene_controls_plots_and_errors(page_and_viewer):
    page, viewer = page_and_viewer
    picture = drawn_picture(page, viewer)
    assert picture.std() > 10  # not a blank canvas
    assert len(np.unique(picture.reshape(-1, 3), axis=0)) > 200  # shaded robots, grid, overlays
    for text in (
        "Sample", "Play", "−1 frame", "+1 frame", "Speed (×)", "Loop", "Hand path", "Chord",
        "Movement", "◀ previous", "next ▶", "¾", "Front", "Side", "Top", "Follow the hand", "Joints",
    ):  # fmt: skip
        assert page.get_by_text(text, exact=True).first.is_visible(), text
    page.get_by_text("One timeline for every browser on this viewer (1 connected)").first.wait_for(
        state="visible"
    )
    assert page.get_by_text("Page Up", exact=True).first.is_visible()  # the keys are listed
    assert page.get_by_role("slider").count() == 2  # sample and speed
    assert len(viewer.plots.joint_plots) == 3  # default: the three joints most often on a bound
    assert page.locator(".u-wrap canvas").count() == len(viewer.plots.all_plots) == 7
    axes = page.evaluate(
        "() => Object.values(window.__viserTestpoints.uplots).map(u => u.chart.axes[0].label)"
    )
    assert axes == ["t (s)"] * 7
    assert page.get_by_text("Cannot show a file").first.is_visible()
    assert page.get_by_text(str(viewer.errors[0]).split(":")[0]).first.is_visible()
    assert viewer.messages == [f"qpreach view: {viewer.errors[0]}"]


@browser_test
def test_slider_moves_the_robot_on_the_server_and_on_screen(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    viewer.show(0)
    before = drawn_picture(page, viewer)
    last = len(viewer.timeline) - 1
    thumb = page.get_by_role("slider").first
    thumb.focus()
    thumb.press("End")  # through the browser: the keyboard moves the slider to its end
    assert wait_until(lambda: viewer.index == last)
    assert (
        pose_error(viewer, 0, viewer.samples()[0]) < 1e-6
        and pose_error(viewer, 1, viewer.samples()[1]) < 1e-6
    )
    after = drawn_picture(page, viewer)
    assert np.abs(after - before).mean() > 1.0  # the picture changed
    viewer.controls.slider.value = last // 3  # and from the server: the page's slider follows
    assert wait_until(lambda: thumb.get_attribute("aria-valuenow") == str(last // 3))
    assert pose_error(viewer, 0, viewer.samples()[0]) < 1e-6
    assert np.abs(drawn_picture(page, viewer) - after).mean() > 1.0


@browser_test
def test_play_advances_time_and_pause_stops_it(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    viewer.show(0)
    readout = page.get_by_text("t = 0.000 s").first
    assert wait_until(readout.is_visible)
    page.get_by_role("button", name="Play").click()
    assert wait_until(lambda: viewer.index > 10)
    page.get_by_role("button", name="Pause").click()
    assert wait_until(lambda: not viewer.controls.playback.playing)
    assert viewer.controls.playback.idle.wait(
        5.0
    )  # the playback thread is parked: nothing moves the timeline
    paused = viewer.index
    time_shown = viewer.timeline.times[paused]
    assert wait_until(page.get_by_text(f"t = {time_shown:.3f} s").first.is_visible)  # the page's readout
    assert viewer.index == paused
    assert pose_error(viewer, 0, viewer.samples()[0]) < 1e-6
    page.get_by_role("button", name="+1 frame").click()
    assert wait_until(lambda: viewer.index == paused + 1)
    page.get_by_role("button", name="−1 frame").click()
    page.get_by_role("button", name="−1 frame").click()
    assert wait_until(lambda: viewer.index == paused - 1)


@browser_test
def test_keyboard_plays_steps_and_jumps(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    viewer.show(5)
    page.mouse.click(*canvas_point(page))
    last = len(viewer.timeline) - 1
    second = viewer.timeline.index_at(viewer.tracks[0].movements[1].t_start)
    for key, expected in (
        ("ArrowRight", 6), ("ArrowRight", 7), ("ArrowLeft", 6), ("End", last), ("Home", 0),
        ("PageDown", second), ("PageUp", 0),
    ):  # fmt: skip
        page.keyboard.press(key)
        assert wait_until(lambda expected=expected: viewer.index == expected), (key, viewer.index, expected)
    page.keyboard.press("Space")
    assert wait_until(lambda: viewer.controls.playback.playing and viewer.index > 3)
    page.keyboard.press("Space")
    assert wait_until(lambda: not viewer.controls.playback.playing)
    # with the slider focused it steps itself on an arrow key: the shortcut does not step once more
    viewer.controls.playback.idle.wait(5.0)
    viewer.show(20)
    thumb = page.get_by_role("slider").first
    thumb.focus()
    thumb.press("ArrowRight")
    assert wait_until(lambda: viewer.index == 21)
    page.mouse.click(*canvas_point(page))
    page.keyboard.press("ArrowRight")  # and the shortcut alone steps one
    assert wait_until(lambda: viewer.index == 22)
    assert viewer.index == 22 and viewer.controls.playback.idle.is_set()


@browser_test
def test_navigator_lists_movements_and_jumps_to_one(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    viewer.show(0)
    second = viewer.tracks[0].movements[1]
    option = (
        (
            f"2. up-left · LI {second.linearity_index:.2f} % · dr_max {second.dr_max:.3f} · "
            f"DLJ {second.dimensionless_jerk:.0f} · SPARC {second.sparc:.2f} · Δv {100 * second.max_speed_change:.1f} %"
        )
        .replace("-", "−")
        .replace("up−left", "up-left")
    )
    assert list(viewer.navigator.dropdown.options)[1] == option
    page.get_by_role("combobox", name="Movement").click()  # Mantine's select: its input, then the option
    page.get_by_role("option", name=option).click()
    start = viewer.timeline.index_at(second.t_start)
    assert wait_until(lambda: viewer.index == start)
    assert viewer.movements() == [1, 1]
    x = viewer.plots.plots[0].handle.data[0]
    assert x[1] == pytest.approx(second.t_start) and x[-2] == pytest.approx(second.t_settle)
    wait_for_plots(page, viewer.timeline.times[start])  # the page's plots show that window
    first_x = page.evaluate("() => Object.values(window.__viserTestpoints.uplots)[0].chart.data[0][1]")
    assert first_x == pytest.approx(second.t_start)
    page.get_by_role("button", name="◀ previous").click()
    assert wait_until(lambda: viewer.index == 0)
    first_option = viewer.navigator.dropdown.options[0]
    assert wait_until(lambda: viewer.navigator.dropdown.value == first_option)


def robot_corners(viewer: Viewer) -> np.ndarray:
    """World corners (m) of every visual part of every robot at the sample shown, layout offsets included."""
    corners = []
    for k, (shown, sample) in enumerate(zip(viewer.tracks, viewer.samples(), strict=True)):
        offset = np.array([0.0, viewer.nodes[k].position[1], 0.0])
        corners.append(geometry_corners(shown.robot, shown.motion.q[sample]) + offset)
    return np.concatenate(corners)


@browser_test
def test_camera_presets_reframe_and_follow_the_hand(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    client = only_client(viewer.server)
    viewer.show(viewer.tracks[0].movements[0].stop)
    for button, preset in (("Side", "side"), ("Top", "top"), ("Front", "front"), ("¾", "three-quarter")):
        page.get_by_role("button", name=button, exact=True).click()
        axis = -preset_direction(preset)  # the camera looks along it

        def looks(axis=axis) -> bool:
            w, x, y, z = client.camera.wxyz
            return float(pin.Quaternion(w, x, y, z).normalized().matrix()[:, 2] @ axis) > 0.999

        assert wait_until(looks), preset  # the browser moved its camera and reported it back
        image = in_view(client.camera, robot_corners(viewer))
        assert np.abs(image).max() <= 1.0, preset  # every part of both robots in the picture
    viewer.layout.value = "side by side"  # a layout change reframes the browser's camera
    assert wait_until(lambda: viewer.nodes[1].position[1] > 0.3)
    assert wait_until(lambda: np.abs(in_view(client.camera, robot_corners(viewer))).max() <= 1.0)
    page.get_by_text("Follow the hand", exact=True).click()
    for index in (10, 40):
        viewer.show(index)
        hand = viewer.tracks[0].positions[viewer.samples()[0]]
        assert wait_until(lambda hand=hand: np.allclose(client.camera.look_at, hand, atol=1e-6)), index
    page.get_by_text("Follow the hand", exact=True).click()
    viewer.layout.value = "overlaid"
    assert wait_until(lambda: np.abs(in_view(client.camera, robot_corners(viewer))).max() <= 1.0)


@browser_test
def test_the_cursor_is_drawn_at_the_first_and_the_last_instant(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    page.get_by_text("Plot whole timeline", exact=True).click()
    assert wait_until(lambda: viewer.plots.whole)
    try:
        for index in (0, len(viewer.timeline) - 1):
            viewer.show(index)
            t = float(viewer.timeline.times[index])
            wait_for_plots(page, t)
            spans = page.evaluate(
                "() => Object.values(window.__viserTestpoints.uplots).map(u => [u.chart.scales.x.min,"
                " u.chart.scales.x.max])"
            )
            assert all(low < t < high for low, high in spans), (index, spans)
    finally:
        page.get_by_text("Plot whole timeline", exact=True).click()
        assert wait_until(lambda: not viewer.plots.whole)


@browser_test
def test_joint_plots_follow_the_names_typed_and_report_unknown_ones(page_and_viewer):
    page, viewer = page_and_viewer
    dismiss_notifications(page)
    viewer.show(viewer.tracks[0].movements[0].start + 5)
    box = labelled_input(page, "Joints")
    box.fill("right_elbow_flexion")
    box.press("Enter")
    assert wait_until(lambda: viewer.plots.joints == ["right_elbow_flexion"])
    assert wait_until(lambda: page.locator(".u-wrap canvas").count() == 5)
    (plot,) = viewer.plots.joint_plots
    x, *series, cursor = plot.handle.data
    labels = [s["label"] for s in plot.handle.series]
    assert labels == [
        "t (s)", "filtered", "filtered on a bound", "unfiltered", "unfiltered on a bound",
        "lower limit", "upper limit", "now",
    ]  # fmt: skip
    track, motion = viewer.tracks[0], viewer.tracks[0].motion
    joint = angle_joints(track.robot)["right_elbow_flexion"]
    keep = np.isfinite(series[0]) & ~np.isfinite(cursor)
    samples = np.searchsorted(track.t, x[keep] + 1e-9, side="right") - 1
    np.testing.assert_allclose(series[0][keep], np.degrees(motion.q[samples, joint.q_index]), atol=1e-9)
    on_bound = np.isfinite(series[1][keep])
    assert np.array_equal(on_bound, motion.active[samples - 1, joint.v_index] & (samples > 0))
    urdf = ET.fromstring(track.robot.urdf)
    limit = next(j for j in urdf.iter("joint") if j.get("name") == "right_elbow_flexion").find("limit")
    np.testing.assert_allclose(series[4][keep], np.degrees(float(limit.get("lower"))))
    np.testing.assert_allclose(series[5][keep], np.degrees(float(limit.get("upper"))))
    box.fill("right_elbow_flexion, no_such_joint")
    box.press("Enter")
    page.get_by_text("unknown joint 'no_such_joint'").first.wait_for(state="visible", timeout=30_000)
    assert any("unknown joint 'no_such_joint'" in m for m in viewer.messages)  # and on stderr
    assert viewer.plots.joints == ["right_elbow_flexion"] and "viser" in page_of(viewer.url).lower()


@browser_test
def test_the_page_records_a_video_and_a_picture_with_the_plots(page_and_viewer):
    import imageio_ffmpeg
    from PIL import Image

    page, viewer = page_and_viewer
    dismiss_notifications(page)
    viewer.export_fps.value = "10"
    viewer.export_size.value = "320 × 176"
    viewer.export_range.value = "current movement"
    viewer.show(viewer.tracks[0].movements[0].start + 3)
    first, last = viewer.plots.window_for(viewer.movements())
    span = viewer.timeline.times[last] - viewer.timeline.times[first]
    expected = int(np.floor(span * 10.0 + 1e-9)) + 1  # 10 frames/s over the movement's window, both ends
    assert len(video_instants(viewer.timeline, first, last, 10.0, 1.0)) == expected
    before = len(viewer.exports)
    page.get_by_text("Export", exact=True).click()  # the folder starts folded
    page.get_by_role("button", name="Record video (MP4)").click()
    assert wait_until(lambda: len(viewer.exports) > before, timeout=180)
    video = viewer.exports[before]
    with page.expect_download(timeout=30_000) as download:  # the page offers it: a link in a notification
        page.get_by_role("link", name=video.name).click()
    assert download.value.suggested_filename == video.name
    assert video.suffix == ".mp4" and video.parent == viewer.save_dir
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = reader.__next__()
    frames = [np.frombuffer(f, np.uint8).reshape(176, 320, 3) for f in reader]
    assert meta["size"] == (320, 176) and len(frames) == expected > 3
    assert np.abs(frames[-1].astype(float) - frames[0]).mean() > 0.5  # the robot moved in the video
    page.get_by_role("button", name="Save picture with plots (PNG)").click()
    assert wait_until(lambda: len(viewer.exports) > before + 1, timeout=60)
    picture = viewer.exports[before + 1]
    width, _ = Image.open(picture).size
    client = only_client(viewer.server)
    assert picture.suffix == ".png" and width > client.camera.image_width + 400  # the scene, then the plots
