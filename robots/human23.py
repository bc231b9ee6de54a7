"""Parametric 23-DOF seated virtual human ``human23`` (paper's Fig. 1, section I), after de Leva.

Every number lives in the data files of ``robots/human23/``; this module only assembles them:

- ``anthropometry.toml``: de Leva's (1996) male segment table, reference subject, accepted ranges;
- ``joints.toml``: structure, axes and sign conventions, ranges of motion, limits, velocity limits;
- ``geometry.toml``: geometric assumptions (shoulder centres, palm tool point, capsules, MuJoCo); the capsules
  (:func:`capsules`) are the collision geometry of ``qpreach.Robot.collision_model``;
- ``postures.toml``: the named postures (``rest``, ``arm_stretched``).

Scaling (de Leva): a segment of table length ``L₀`` (m), mass fraction ``μ``, centre-of-mass
fraction ``c`` and radius-of-gyration fractions ``ρ_k`` becomes, for a subject of stature ``H``
(m) and mass ``M`` (kg): ``L = L₀ · H / H₀`` (``H₀`` = 1.741 m), ``m = μ · M``, CoM at ``c · L``
from the table's first end point, principal inertia ``I_k = m (ρ_k L)²`` (kg m²) about axis ``k``
through the CoM. Geometric assumptions scale with ``H / H₀``.

Model: 23 revolute joints (lumbar, thoracic, cervical: 3 each; per arm: shoulder 3, elbow flexion,
forearm pronation, wrist 2). The pelvis (``lower_trunk``) is fixed in the world, the mid-hip point
at the origin, z up, x forward, y to the subject's left. Link frames sit at their proximal joint
centre, parallel to the world at ``q = 0`` (arms hanging, forearms in mid-position); successive
rotations about one joint centre are joined by massless links. Frames: ``right_hand`` and
``left_hand`` (palm tool-centre points), ``head``, ``vertex``, joint centres (``right_shoulder``,
``right_elbow``, ``right_wrist``, ...) and landmarks (``omphalion``, ``xiphoid``, ``c7``,
``right_metacarpale``, ...). Efforts are not modelled (0 in the URDF).

Command line: ``python -m qpreach.robots.human23 [--stature M] [--mass KG] [--out FILE]`` writes the
URDF (to standard output without ``--out``).
"""

from __future__ import annotations

import argparse
import functools
import math
import numbers
import sys
import tomllib
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from qpreach.atomic import atomic_write_text
from qpreach.exceptions import InvalidParameterError

#: Parameters of :func:`subject_parameters` and their units.
PARAMETERS = {"stature": "m", "mass": "kg"}
_RADII = ("sagittal", "transverse", "longitudinal")


class Capsule(NamedTuple):
    """A capsule of the collision and display geometry: the points within ``radius`` (m) of the segment from
    ``a`` to ``b`` (m, in the frame of link ``body``); ``a == b`` is a sphere."""

    name: str
    body: str
    a: np.ndarray
    b: np.ndarray
    radius: float


class _Body(NamedTuple):
    """A segment: ``length`` (m) along unit ``direction`` from its origin, CoM (m), mass (kg)."""

    length: float
    direction: np.ndarray
    com: np.ndarray
    mass: float
    inertia: np.ndarray  # principal moments about the CoM along the link axes (kg m²)


@functools.cache
def _data(name: str) -> dict[str, Any]:
    text = resources.files("qpreach.robots").joinpath("human23", f"{name}.toml").read_text()
    return tomllib.loads(text)


def subject_parameters(**params: Any) -> dict[str, float]:
    """Validated subject ``{"mass": kg, "stature": m}``; defaults: de Leva's 73.0 kg, 1.741 m.

    Raises:
        InvalidParameterError: an unknown key (the message lists the accepted ones), or a value
            that is not a finite number in the range of ``anthropometry.toml`` (message gives it).
    """
    subject = _data("anthropometry")["subject"]
    unknown = sorted(set(params) - set(PARAMETERS))
    if unknown:
        accepted = ", ".join(f"{key} ({unit})" for key, unit in PARAMETERS.items())
        raise InvalidParameterError(
            f"unknown human23 parameter(s) {', '.join(map(repr, unknown))}; accepted: {accepted}"
        )
    values = {}
    for key, unit in PARAMETERS.items():
        value = params.get(key, subject[f"reference_{key}"])
        low, high = subject[f"{key}_range"]
        real = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if not (real and math.isfinite(value) and low <= value <= high):
            raise InvalidParameterError(
                f"human23 {key} must be a number from {low} to {high} {unit}; got {value!r}"
            )
        values[key] = float(value)
    return dict(sorted(values.items()))


def postures() -> dict[str, dict[str, float]]:
    """Named postures: name → {joint name: angle (rad)}; joints not listed are 0."""
    return {
        name: {joint: math.radians(deg) for joint, deg in entry["degrees"].items()}
        for name, entry in _data("postures").items()
    }


def seat_height(stature: float) -> float:
    """World height (m, z up; negative: below the mid-hip point at the origin) of the seat surface of a subject
    of ``stature`` (m): ``geometry.toml``'s reference value scaled with stature."""
    subject = subject_parameters(stature=stature)
    scale = subject["stature"] / _data("anthropometry")["subject"]["reference_stature"]
    return float(_data("geometry")["world"]["seat_height"]) * scale


def _sides(entry: dict[str, Any]) -> list[str]:
    return entry.get("sides", [""])


def _named(template: str, side: str) -> str:
    return template.format(side=side)


def _mirror(vector: Any, side: str, axis: bool = False) -> np.ndarray:
    """Right-side data mirrored for ``side``: point y → -y, axis (pseudo-vector) x, z → -x, -z."""
    v = np.asarray(vector, dtype=float)
    if side != "left":
        return v
    return v * (np.array([-1.0, 1.0, -1.0]) if axis else np.array([1.0, -1.0, 1.0]))


def _body(entry: dict[str, Any], side: str, scale: float, mass: float) -> _Body:
    """A segment's body: ``L = L₀ · scale``, ``m = μ · mass``, ``I_k = m (ρ_k L)²`` (kg m²)."""
    segment = _data("anthropometry")["segments"][entry["segment"]]
    length = segment["length"] * scale
    direction = _mirror(entry["direction"], side)
    first = segment["end_points"].index(entry["origin"]) == 0
    com_fraction = segment["com_fraction"] if first else 1.0 - segment["com_fraction"]
    radii = dict(zip(_RADII, segment["radius_fraction"], strict=True))
    rho = np.array([radii[axis] for axis in entry.get("radius_axes", _RADII)])
    m = segment["mass_fraction"] * mass
    return _Body(length, direction, com_fraction * length * direction, m, m * (rho * length) ** 2)


def _point(spec: dict[str, Any], body: _Body, side: str, scale: float) -> np.ndarray:
    """``along`` (body length fraction, or ``"com"``) + ``offset`` (m at reference, scaled)."""
    along = spec.get("along", 0.0)
    base = body.com if along == "com" else along * body.length * body.direction
    return base + _mirror(spec.get("offset", (0.0, 0.0, 0.0)), side) * scale


def _num(x: float) -> str:
    return f"{round(float(x), 12) + 0.0:.12g}"


def _vec(v: Any) -> str:
    return " ".join(_num(x) for x in v)


def _origin(parent: ET.Element, xyz: Any, rpy: Any = (0.0, 0.0, 0.0)) -> None:
    attrs = {"xyz": _vec(xyz)}
    if np.any(np.abs(rpy) > 0.0):
        attrs["rpy"] = _vec(rpy)
    ET.SubElement(parent, "origin", attrs)


def _shape(link: ET.Element, xyz: Any, rpy: Any, tag: str, **size: float) -> None:
    for kind in ("visual", "collision"):
        element = ET.SubElement(link, kind)
        _origin(element, xyz, rpy)
        ET.SubElement(ET.SubElement(element, "geometry"), tag, {k: _num(v) for k, v in size.items()})
        if kind == "visual":
            ET.SubElement(element, "material", name="skin")


def _capsule(link: ET.Element, a: np.ndarray, b: np.ndarray, radius: float) -> None:
    """A cylinder from ``a`` to ``b`` capped by spheres of ``radius`` (URDF has no capsule)."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length > 1e-9:
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / length).matrix()
        rpy = pin.rpy.matrixToRpy(rotation)
        _shape(link, (a + b) / 2, rpy, "cylinder", radius=radius, length=length)
    for centre in (a, b) if length > 1e-9 else (a,):
        _shape(link, centre, (0.0, 0.0, 0.0), "sphere", radius=radius)


def _joint(robot: ET.Element, name: str, parent: str, child: str, xyz: Any, **limit: Any) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type="revolute" if limit else "fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, xyz)
    if limit:
        ET.SubElement(joint, "axis", xyz=_vec(limit.pop("axis")))
        ET.SubElement(joint, "limit", {k: _num(v) for k, v in limit.items()})


def _scale(subject: dict[str, float]) -> float:
    return subject["stature"] / _data("anthropometry")["subject"]["reference_stature"]


def _bodies(scale: float, mass: float) -> dict[str, _Body]:
    """Every segment's body, by link name (the root and each joint group's child)."""
    joints = _data("joints")
    root = joints["root"]
    bodies = {root["body"]: _body(root, "", scale, mass)}
    for group in joints["group"]:
        for side in _sides(group):
            bodies[_named(group["child"], side)] = _body(group, side, scale, mass)
    return bodies


def capsules(**parameters: float) -> list[Capsule]:
    """The capsules of ``geometry.toml`` for the subject of :func:`subject_parameters` (``stature`` in m, ``mass``
    in kg; de Leva's reference subject by default), in file order, sides expanded."""
    subject = subject_parameters(**parameters)
    scale = _scale(subject)
    bodies = _bodies(scale, subject["mass"])
    out = []
    for capsule in _data("geometry")["capsule"]:
        for side in _sides(capsule):
            body = _named(capsule["body"], side)
            a, b = (_point(capsule[end], bodies[body], side, scale) for end in ("a", "b"))
            out.append(Capsule(_named(capsule["name"], side), body, a, b, capsule["radius"] * scale))
    return out


def urdf_text(stature: float, mass: float) -> str:
    """URDF of the subject of ``stature`` (m) and ``mass`` (kg), for Pinocchio and for MuJoCo."""
    subject = subject_parameters(stature=stature, mass=mass)
    scale = _scale(subject)
    joints, geometry = _data("joints"), _data("geometry")
    robot = ET.Element("robot", name="human23")
    robot.append(
        ET.Comment(
            f" Generated by qpreach.robots.human23 for stature {subject['stature']:g} m, mass "
            f"{subject['mass']:g} kg from robots/human23/*.toml (de Leva 1996). Do not edit. "
        )
    )
    compiler = {"fusestatic": "false", "discardvisual": "false"}
    compiler |= {key: _num(value) for key, value in geometry["mujoco"].items()}
    ET.SubElement(ET.SubElement(robot, "mujoco"), "compiler", compiler)
    ET.SubElement(ET.SubElement(robot, "material", name="skin"), "color", rgba="0.86 0.7 0.58 1")

    bodies = _bodies(scale, subject["mass"])
    links = [joints["root"]["body"]]
    for group in joints["group"]:
        for side in _sides(group):
            parent, child = _named(group["parent"], side), _named(group["child"], side)
            up = bodies[parent]
            offset = geometry["offsets"].get(group.get("offset", ""), (0.0, 0.0, 0.0))
            xyz = up.length * up.direction + _mirror(offset, side) * scale
            for k, spec in enumerate(group["joint"]):
                name = _named(spec["name"], side)
                link = child if k == len(group["joint"]) - 1 else f"{name}_link"
                axis = _mirror(spec["axis"], side, axis=True)
                origin = xyz if k == 0 else (0.0, 0.0, 0.0)
                lower, upper = np.radians(spec["limit_deg"])
                limit = {"lower": lower, "upper": upper, "effort": 0.0, "velocity": spec["velocity"]}
                _joint(robot, name, parent, link, origin, axis=axis, **limit)
                links.append(link)
                parent = link
    for frame in geometry["frame"]:
        for side in _sides(frame):
            name, body = _named(frame["name"], side), _named(frame["body"], side)
            _joint(robot, f"{name}_fixed", body, name, _point(frame, bodies[body], side, scale))
            links.append(name)

    elements = {name: ET.SubElement(robot, "link", name=name) for name in links}
    for name, body in bodies.items():
        inertial = ET.SubElement(elements[name], "inertial")
        _origin(inertial, body.com)
        ET.SubElement(inertial, "mass", value=_num(body.mass))
        moments = dict(zip(("ixx", "iyy", "izz"), map(_num, body.inertia), strict=True))
        ET.SubElement(inertial, "inertia", moments | {"ixy": "0", "ixz": "0", "iyz": "0"})
    for capsule in capsules(**subject):
        _capsule(elements[capsule.body], capsule.a, capsule.b, capsule.radius)
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: write the URDF of a subject; bad input prints one line and returns 2."""
    parser = argparse.ArgumentParser(
        prog="python -m qpreach.robots.human23", description="Write the URDF of the human23 model."
    )
    parser.add_argument("--stature", type=float, help="stature in m (default 1.741, de Leva)")
    parser.add_argument("--mass", type=float, help="body mass in kg (default 73.0, de Leva)")
    parser.add_argument("--out", type=Path, help="URDF file to write (default: standard output)")
    args = parser.parse_args(argv)
    given = {key: getattr(args, key) for key in PARAMETERS if getattr(args, key) is not None}
    try:
        text = urdf_text(**subject_parameters(**given))
        if args.out is None:
            sys.stdout.write(text)
        else:
            atomic_write_text(args.out, text, InvalidParameterError)
    except InvalidParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
