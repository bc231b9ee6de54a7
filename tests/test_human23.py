"""The parametric 23-DOF seated human: de Leva's table, scaling, limits, postures, MuJoCo agreement.

Expectations come from the published numbers (de Leva 1996, male; AAOS ranges of motion, Norkin & White
table A.1) written out here, from anatomy (which way a positive motion moves the
hand), or from a peer library (MuJoCo), never from the generator's own intermediate numbers.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from importlib import resources

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import qpreach as qr
from qpreach.robots import human23

SIDES = ("right", "left")
# de Leva (1996), male: length (mm), mass (% body mass), radii of gyration (% length: sag, trans, long).
DE_LEVA = {
    "head": (242.9, 6.94, (30.3, 31.5, 26.1)),
    "upper_trunk": (242.1, 15.96, (50.5, 32.0, 46.5)),
    "middle_trunk": (215.5, 16.33, (48.2, 38.3, 46.8)),
    "lower_trunk": (145.7, 11.17, (61.5, 55.1, 58.7)),
    "upper_arm": (281.7, 2.71, (28.5, 26.9, 15.8)),
    "forearm": (268.9, 1.62, (27.6, 26.5, 12.1)),
    "hand": (86.2, 0.61, (62.8, 51.3, 40.1)),
}
# (from, to) of each segment: joint names, frame names, or "world" (the mid-hip point, world origin).
ENDS = {
    "lower_trunk": ("world", "lumbar_flexion"),
    "middle_trunk": ("lumbar_flexion", "thoracic_flexion"),
    "upper_trunk": ("thoracic_flexion", "cervical_flexion"),
    "head": ("cervical_flexion", "vertex"),
    "upper_arm": ("{side}_shoulder_flexion", "{side}_elbow_flexion"),
    "forearm": ("{side}_elbow_flexion", "{side}_wrist_flexion"),
    "hand": ("{side}_wrist_flexion", "{side}_metacarpale"),
}
# The joint whose child body carries each segment's mass (0: the fixed pelvis, merged into the universe).
CARRIER = {
    "lower_trunk": "universe",
    "middle_trunk": "lumbar_axial_rotation",
    "upper_trunk": "thoracic_axial_rotation",
    "head": "cervical_axial_rotation",
    "upper_arm": "{side}_shoulder_rotation",
    "forearm": "{side}_forearm_pronation",
    "hand": "{side}_wrist_deviation",
}
# Anatomical ranges (deg) from anthropometry.md: (-opposite motion, named motion).
PUBLISHED_ROM = {
    "shoulder_flexion": (-60, 180),
    "shoulder_rotation": (-90, 70),
    "elbow_flexion": (0, 150),
    "forearm_pronation": (-80, 80),
    "wrist_flexion": (-70, 80),
    "wrist_deviation": (-30, 20),
    "cervical_flexion": (-63, 64),
    "cervical_lateral_bending": (-49, 49),
    "cervical_axial_rotation": (-70, 70),
    "lumbar_flexion": (-30, 75),
    "lumbar_lateral_bending": (-35, 35),
}
TRUNK_LINKS = ("lower_trunk", "middle_trunk", "upper_trunk", "head_neck")
ARM_LINKS = ("upper_arm", "forearm", "hand_segment")


def _segments() -> list[tuple[str, str]]:
    """(segment, side) for every modelled segment: 4 midline, 3 per arm."""
    out = []
    for segment, (start, _) in ENDS.items():
        out += [(segment, side) for side in SIDES] if "{side}" in start else [(segment, "")]
    return out


def _position(robot: qr.Robot, name: str) -> np.ndarray:
    if name == "world":
        return np.zeros(3)
    if robot.model.existJointName(name):
        return robot.data.oMi[robot.model.getJointId(name)].translation.copy()
    return robot.data.oMf[robot.frame_id(name)].translation.copy()


def _lengths(robot: qr.Robot, q: np.ndarray) -> dict[tuple[str, str], float]:
    """Segment lengths (m) measured on the Pinocchio model at ``q``."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    out = {}
    for segment, side in _segments():
        a, b = (_position(robot, end.format(side=side)) for end in ENDS[segment])
        out[segment, side] = float(np.linalg.norm(b - a))
    return out


def _masses(robot: qr.Robot) -> dict[tuple[str, str], float]:
    model = robot.model
    return {
        (segment, side): model.inertias[model.getJointId(CARRIER[segment].format(side=side))].mass
        if CARRIER[segment] != "universe"
        else model.inertias[0].mass
        for segment, side in _segments()
    }


def _random_q(robot: qr.Robot, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(robot.model.lowerPositionLimit, robot.model.upperPositionLimit)


@pytest.fixture(scope="module")
def robot() -> qr.Robot:
    return qr.load_robot("human23")


def test_model_has_23_revolute_dof_with_anatomical_names(robot: qr.Robot) -> None:
    assert robot.nq == robot.nv == 23
    assert all(robot.model.nqs[j] == 1 for j in range(1, robot.model.njoints))
    motions = ("flexion", "lateral_bending", "axial_rotation")
    spine = [f"{part}_{m}" for part in ("lumbar", "thoracic", "cervical") for m in motions]
    arm = ["shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion"]
    arm += ["forearm_pronation", "wrist_flexion", "wrist_deviation"]
    expected = set(spine) | {f"{side}_{name}" for side in SIDES for name in arm}
    assert set(robot.joint_names) == expected
    for frame in ("right_hand", "left_hand", "head", "right_shoulder", "right_elbow", "right_wrist"):
        robot.frame_id(frame)
    assert robot.end_effector == "right_hand"


def test_reference_segment_lengths_equal_de_leva(robot: qr.Robot) -> None:
    rng = np.random.default_rng(0)
    for q in (pin.neutral(robot.model), robot.q_rest, _random_q(robot, rng)):
        for (segment, side), length in _lengths(robot, q).items():
            assert abs(length - DE_LEVA[segment][0] / 1000) < 1e-3, (segment, side, length)
            assert abs(length - DE_LEVA[segment][0] / 1000) < 1e-9  # exact up to the URDF's 12 digits


def test_segment_masses_and_total_equal_de_leva_share(robot: qr.Robot) -> None:
    masses = _masses(robot)
    for (segment, side), mass in masses.items():
        assert mass == pytest.approx(DE_LEVA[segment][1] / 100 * 73.0, rel=1e-9), (segment, side)
    share = (6.94 + 43.46 + 2 * (2.71 + 1.62 + 0.61)) / 100  # head + trunk + two arms
    total = sum(inertia.mass for inertia in robot.model.inertias)
    assert total == pytest.approx(share * 73.0, rel=1e-3)
    assert total == pytest.approx(sum(masses.values()), rel=1e-12)  # nothing else carries mass


def test_inertias_are_physical_and_follow_the_radii_of_gyration(robot: qr.Robot) -> None:
    model = robot.model
    massive = [inertia for inertia in model.inertias if inertia.mass > 0]
    assert len(massive) == 10
    for inertia in massive:
        moments = np.linalg.eigvalsh(inertia.inertia)
        assert moments.min() > 0
        a, b, c = np.sort(moments)
        assert a + b >= c * (1 - 1e-12)
    # Radii about the segment's anatomical axes (sagittal = antero-posterior). Forearm and hand sit in
    # mid-position at q = 0, so their anatomical antero-posterior axis is the link's y axis.
    for segment, side in _segments():
        length, share, radii = DE_LEVA[segment]
        m, L = share / 100 * 73.0, length / 1000
        sag, trans, long_ = (m * (r / 100 * L) ** 2 for r in radii)
        expected = [trans, sag, long_] if segment in ("forearm", "hand") else [sag, trans, long_]
        jid = 0 if segment == "lower_trunk" else model.getJointId(CARRIER[segment].format(side=side))
        np.testing.assert_allclose(np.diag(model.inertias[jid].inertia), expected, rtol=1e-9)


def test_mass_matrix_is_symmetric_positive_definite(robot: qr.Robot) -> None:
    model, data = robot.model, robot.data
    rng = np.random.default_rng(1)
    zero = np.zeros(model.nv)
    for _ in range(10):
        q = _random_q(robot, rng)
        mass_matrix = pin.crba(model, data, q).copy()
        bias = pin.rnea(model, data, q, zero, zero).copy()
        columns = np.column_stack(
            [pin.rnea(model, data, q, zero, e) - bias for e in np.eye(model.nv)]
        )  # independent: M e_i from inverse dynamics
        np.testing.assert_allclose(mass_matrix, columns, atol=1e-12)
        np.testing.assert_allclose(columns, columns.T, atol=1e-12)
        assert np.linalg.eigvalsh(columns).min() > 0


def test_stature_scales_lengths_and_mass_scales_masses(robot: qr.Robot) -> None:
    q = robot.q_rest
    base_lengths, base_masses = _lengths(robot, q), _masses(robot)
    taller = qr.load_robot("human23", stature=1.741 * 1.15)
    heavier = qr.load_robot("human23", mass=73.0 * 1.4)
    for key, length in _lengths(taller, q).items():
        assert length == pytest.approx(1.15 * base_lengths[key], rel=1e-9)
    for key, mass in _masses(taller).items():
        assert mass == pytest.approx(base_masses[key], rel=1e-12)
    for key, length in _lengths(heavier, q).items():
        assert length == pytest.approx(base_lengths[key], rel=1e-12)
    for key, mass in _masses(heavier).items():
        assert mass == pytest.approx(1.4 * base_masses[key], rel=1e-9)
    assert taller.source == {"name": "human23", "parameters": {"mass": 73.0, "stature": 1.741 * 1.15}}
    assert qr.load_robot("human23", stature=1.6, mass=55.0).urdf == human23.urdf_text(1.6, 55.0)


@pytest.mark.parametrize("stature, mass", [(1.741, 73.0), (1.55, 52.0)])
def test_mujoco_loads_the_urdf_with_the_same_kinematics_and_limits(stature: float, mass: float) -> None:
    robot = qr.load_robot("human23", stature=stature, mass=mass)
    mj = mujoco.MjModel.from_xml_string(robot.urdf)
    mj_data = mujoco.MjData(mj)
    names = [mj.joint(j).name for j in range(mj.njnt)]
    assert sorted(names) == sorted(robot.joint_names)
    model = robot.model
    for name in names:
        jid = model.getJointId(name)
        lo, hi = model.lowerPositionLimit[model.idx_qs[jid]], model.upperPositionLimit[model.idx_qs[jid]]
        assert mj.jnt_limited[mj.joint(name).id]
        np.testing.assert_allclose(mj.joint(name).range, [lo, hi], atol=1e-12)
    # MuJoCo bounds massless bodies at boundmass (1e-9 kg); everything else is the same mass.
    assert mj.body_mass.sum() == pytest.approx(sum(i.mass for i in model.inertias), abs=1e-6)
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(25):
        q = _random_q(robot, rng)
        for name in names:
            mj_data.qpos[mj.joint(name).qposadr[0]] = q[model.idx_qs[model.getJointId(name)]]
        mujoco.mj_kinematics(mj, mj_data)
        pin.framesForwardKinematics(model, robot.data, q)
        for frame in ("right_hand", "left_hand", "head", "right_elbow"):
            placement = robot.data.oMf[robot.frame_id(frame)]
            body = mj.body(frame).id
            worst = max(worst, np.abs(mj_data.xpos[body] - placement.translation).max())
            np.testing.assert_allclose(mj_data.xmat[body].reshape(3, 3), placement.rotation, atol=1e-9)
    assert worst < 1e-9


def test_limits_inside_anatomical_ranges() -> None:
    robot = qr.load_robot("human23")
    model = robot.model
    data = tomllib.loads(resources.files("qpreach.robots").joinpath("human23/joints.toml").read_text())
    lower = dict(zip(robot.joint_names, np.degrees(model.lowerPositionLimit), strict=True))
    upper = dict(zip(robot.joint_names, np.degrees(model.upperPositionLimit), strict=True))
    for joint in robot.joint_names:
        key = joint.removeprefix("right_").removeprefix("left_")
        low, high = PUBLISHED_ROM.get(key, (-math.inf, math.inf))
        assert low - 1e-9 <= lower[joint] < upper[joint] <= high + 1e-9, joint
    assert upper["right_shoulder_abduction"] <= 180 + 1e-9 and lower["right_elbow_flexion"] >= -1e-9
    for group in data["group"]:
        for spec in group["joint"]:
            for side in group.get("sides", [""]):
                name = spec["name"].format(side=side)
                low, high = spec["range_of_motion_deg"]
                assert low - 1e-9 <= lower[name] and upper[name] <= high + 1e-9, name
    for shared in data["combined_range"]:  # the lumbar and thoracic joints share the spine's range
        low, high = shared["range_of_motion_deg"]
        assert sum(lower[j] for j in shared["joints"]) >= low - 1e-9
        assert sum(upper[j] for j in shared["joints"]) <= high + 1e-9
    assert np.all(robot.velocity_limit > 0) and np.all(robot.velocity_limit < 10)


def test_postures_are_inside_the_limits(robot: qr.Robot) -> None:
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    assert set(robot.postures) >= {"rest", "arm_stretched"}
    np.testing.assert_array_equal(robot.q_rest, robot.posture("rest"))
    for name in ("rest", "arm_stretched"):
        q = robot.posture(name)
        assert np.all(lo <= q) and np.all(q <= hi), name


def test_rest_posture_puts_the_hands_in_front_at_elbow_height(robot: qr.Robot) -> None:
    pin.framesForwardKinematics(robot.model, robot.data, robot.q_rest)
    for side, sign in (("right", -1), ("left", 1)):
        hand = _position(robot, f"{side}_hand")
        elbow = _position(robot, f"{side}_elbow")
        shoulder = _position(robot, f"{side}_shoulder")
        assert hand[0] > 0.25  # in front of the trunk (x = 0 is the mid-hip point)
        assert hand[2] > 0.0  # above the hip centres, themselves above the seat
        assert abs(hand[2] - elbow[2]) < 0.03
        assert sign * hand[1] > 0.1  # on its own side
        assert elbow[2] < shoulder[2] - 0.25  # upper arm along the trunk


def test_arm_stretched_hangs_the_right_hand_below_the_shoulder(robot: qr.Robot) -> None:
    pin.framesForwardKinematics(robot.model, robot.data, robot.posture("arm_stretched"))
    hand, shoulder = _position(robot, "right_hand"), _position(robot, "right_shoulder")
    reach = (281.7 + 268.9 + 0.55 * 86.2) / 1000  # upper arm + forearm + wrist to palm centre
    assert shoulder[2] - hand[2] == pytest.approx(reach, abs=0.02)
    assert np.linalg.norm((hand - shoulder)[:2]) < 0.15


@pytest.mark.parametrize(
    "joint, frame, expected",
    [
        ("lumbar_flexion", "head", (1, 0, 0)),  # bends forward
        ("lumbar_lateral_bending", "head", (0, 1, 0)),  # to the left
        ("thoracic_axial_rotation", "right_shoulder", (1, 0, 0)),  # turning left brings it forward
        ("right_shoulder_flexion", "right_elbow", (1, 0, 0)),  # the arm swings forward
        ("right_shoulder_abduction", "right_elbow", (0, -1, 0)),  # away from the body
        ("left_shoulder_abduction", "left_elbow", (0, 1, 0)),
        ("right_shoulder_rotation", "right_hand", (0, 1, 0)),  # medial: hand towards the body
        ("left_shoulder_rotation", "left_hand", (0, -1, 0)),
        ("right_elbow_flexion", "right_hand", (0, 0, 1)),
        ("right_wrist_flexion", "right_hand", (0, 1, 0)),  # towards the palm (facing medially)
        ("left_wrist_flexion", "left_hand", (0, -1, 0)),
        ("right_wrist_deviation", "right_hand", (0, 0, 1)),  # radial: towards the thumb (up)
    ],
)
def test_positive_joint_motion_is_the_named_anatomical_motion(
    robot: qr.Robot, joint: str, frame: str, expected: tuple[int, int, int]
) -> None:
    """From ``rest`` (elbows at 90°, thumbs up), a small positive motion moves ``frame`` that way."""
    before = robot.q_rest
    pin.framesForwardKinematics(robot.model, robot.data, before)
    p0 = _position(robot, frame)
    value = before[robot.model.idx_qs[robot.model.getJointId(joint)]] + 0.1
    pin.framesForwardKinematics(robot.model, robot.data, robot.configuration({joint: value}, before))
    moved = _position(robot, frame) - p0
    assert np.dot(moved, expected) > 0.8 * np.linalg.norm(moved) > 0


def test_pronation_turns_the_palms_down(robot: qr.Robot) -> None:
    q = robot.configuration({"right_forearm_pronation": 1.3, "left_forearm_pronation": 1.3})
    pin.framesForwardKinematics(robot.model, robot.data, q)
    for side, palmar in (("right", 1), ("left", -1)):  # palms face the body (±y) at q = 0
        normal = palmar * robot.data.oMf[robot.frame_id(f"{side}_hand")].rotation[:, 1]
        assert normal[2] < -0.9


@pytest.mark.parametrize("posture", ["rest", "arm_stretched"])
def test_arms_clear_the_trunk_and_thighs(robot: qr.Robot, posture: str) -> None:
    model, geometry = robot.model, robot.geometry("collision")
    owner = [model.frames[g.parentFrame].name for g in geometry.geometryObjects]
    trunk = [i for i, name in enumerate(owner) if name in TRUNK_LINKS]
    arms = [i for i, name in enumerate(owner) if name.split("_", 1)[1] in ARM_LINKS]
    assert len(trunk) >= 4 and len(arms) == 2 * 3 * 3  # 3 capsules (cylinder + 2 spheres) per arm
    for i in trunk:
        for j in arms:
            geometry.addCollisionPair(pin.CollisionPair(i, j))
    geometry_data = pin.GeometryData(geometry)
    pin.computeDistances(model, robot.data, geometry, geometry_data, robot.posture(posture))
    closest = min(result.min_distance for result in geometry_data.distanceResults)
    assert closest > 0.005


def test_bad_subject_parameters_name_the_accepted_range() -> None:
    for stature in (0.0, -1.7, math.nan, math.inf, 5.0, "tall", True):
        with pytest.raises(qr.InvalidParameterError, match=r"stature .*1\.0 to 2\.3 m"):
            human23.subject_parameters(stature=stature)
    for mass in (0.0, -3.0, 1000.0, math.nan):
        with pytest.raises(qr.InvalidParameterError, match=r"mass .*25\.0 to 200\.0 kg"):
            human23.subject_parameters(mass=mass)
    with pytest.raises(qr.InvalidParameterError, match="'height'") as unknown:
        human23.subject_parameters(height=1.8)
    assert "stature (m)" in str(unknown.value) and "mass (kg)" in str(unknown.value)
    with pytest.raises(qr.InvalidParameterError, match="stature"):
        qr.load_robot("human23", stature=0.2)
    assert human23.subject_parameters() == {"mass": 73.0, "stature": 1.741}
    assert human23.subject_parameters(stature=np.float64(1.8), mass=80) == {"mass": 80.0, "stature": 1.8}


def test_unknown_posture_lists_the_names(robot: qr.Robot) -> None:
    with pytest.raises(qr.UnknownPostureError, match="arm_stretched, rest"):
        robot.posture("nope")


def test_committed_urdf_is_the_generated_default() -> None:
    committed = resources.files("qpreach.robots").joinpath("human23/human23.urdf").read_text()
    assert committed == human23.urdf_text(1.741, 73.0)


def test_command_line_writes_atomically_and_rejects_bad_input(tmp_path) -> None:
    out = tmp_path / "subject.urdf"
    command = [sys.executable, "-m", "qpreach.robots.human23", "--stature", "1.8", "--mass", "80"]
    done = subprocess.run([*command, "--out", str(out)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert out.read_text() == human23.urdf_text(1.8, 80.0)
    assert human23.main(["--stature", "0.3", "--out", str(tmp_path / "bad.urdf")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["subject.urdf"]  # no temporary left behind


def test_data_tables_are_internally_consistent() -> None:
    """The trunk sub-segments partition de Leva's trunk; both hand rows describe one hand."""
    text = resources.files("qpreach.robots").joinpath("human23/anthropometry.toml").read_text()
    segments = tomllib.loads(text)["segments"]
    parts = [segments[k] for k in ("upper_trunk", "middle_trunk", "lower_trunk")]
    assert sum(p["length"] for p in parts) == pytest.approx(segments["trunk"]["length"], abs=1e-9)
    assert sum(p["mass_fraction"] for p in parts) == pytest.approx(0.4346, abs=1e-9)
    hand, tip = segments["hand"], segments["hand_fingertip"]
    assert hand["com_fraction"] * hand["length"] == pytest.approx(
        tip["com_fraction"] * tip["length"], abs=2e-4
    )
    np.testing.assert_allclose(
        np.array(hand["radius_fraction"]) * hand["length"],
        np.array(tip["radius_fraction"]) * tip["length"],
        atol=2e-4,
    )
