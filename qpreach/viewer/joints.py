"""Joint-angle series of a motion: which joints can be plotted, their limits, and the samples on a bound.

Joints with one revolute coordinate (Pinocchio's ``JointModelRX``/``RY``/``RZ``/``RevoluteUnaligned``) are
plotted in degrees with their position limits. A joint is *bound-active* at sample ``k + 1`` when the step
leaving sample ``k`` ended with that joint on a bound of the QP (its position limit or its velocity limit:
``Motion.active``), so the mark sits where the bound held the joint.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from ..exceptions import UnknownNameError
from ..motion import Motion
from ..robot import Robot

#: Pinocchio joint types with one angle coordinate
REVOLUTE = frozenset({"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"})
#: limits at least this large (rad) are "no limit" (URDF continuous joints and Pinocchio's defaults)
NO_LIMIT = 1e3


class AngleJoint(NamedTuple):
    """A joint with one angle: its coordinate in ``q`` and in ``v``, and its limits (deg, NaN: none)."""

    name: str
    q_index: int
    v_index: int
    lower: float
    upper: float


def angle_joints(robot: Robot) -> dict[str, AngleJoint]:
    """The joints of ``robot`` with one revolute coordinate, by name, in model order."""
    model = robot.model
    joints = {}
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.shortname() not in REVOLUTE or joint.nq != 1:
            continue
        iq, iv = int(joint.idx_q), int(joint.idx_v)
        lower, upper = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
        joints[model.names[jid]] = AngleJoint(
            model.names[jid],
            iq,
            iv,
            np.degrees(lower) if abs(lower) < NO_LIMIT else np.nan,
            np.degrees(upper) if abs(upper) < NO_LIMIT else np.nan,
        )
    return joints


def choose_joints(text: str, available: Iterable[str]) -> list[str]:
    """The joints named in ``text``: names or shell patterns (``right_*``) separated by commas or spaces.

    Raises:
        UnknownNameError: a name or pattern that matches no joint of ``available`` (the message lists them).
    """
    names = list(available)
    chosen: list[str] = []
    for word in text.replace(",", " ").split():
        matches = (
            fnmatch.filter(names, word) if any(c in word for c in "*?[") else [w for w in names if w == word]
        )
        if not matches:
            raise UnknownNameError("joint", word, names, hint="joints with one revolute coordinate")
        chosen.extend(m for m in matches if m not in chosen)
    return chosen


def bound_active(motion: Motion, v_index: int) -> np.ndarray:
    """``(T,)`` booleans: the joint sat on a bound at the end of the step that reached each sample."""
    flags = np.zeros(motion.t.size, dtype=bool)
    if motion.active is not None and motion.active.size:
        flags[1 : 1 + len(motion.active)] = np.asarray(motion.active, dtype=bool)[:, v_index]
    return flags


def default_joints(motion: Motion, joints: dict[str, AngleJoint], count: int = 3) -> list[str]:
    """The ``count`` joints most often bound-active in ``motion``, else those that moved the most."""
    if not joints:
        return []
    names = list(joints)
    active = np.array([bound_active(motion, joints[n].v_index).sum() for n in names])
    travel = np.array([np.ptp(motion.q[:, joints[n].q_index]) for n in names])
    order = np.lexsort((-travel, -active))  # most active first, ties by travel
    return [names[k] for k in order[:count]]
