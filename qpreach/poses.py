"""Poses and rotations: the one test of a proper rotation, rigid transforms from user input, frame poses at q.

A matrix ``R`` is accepted as a rotation when ``‖RᵀR − I‖_F ≤`` :data:`ROTATION_TOLERANCE` and
``|det R − 1| ≤`` :data:`ROTATION_TOLERANCE`; every validator of qpreach (task targets, reference poses, metric
inputs) applies this test, with this tolerance.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .exceptions import InvalidTargetError, QPReachError
from .robot import Robot

__all__ = ["ROTATION_TOLERANCE", "as_se3", "check_rotations", "frame_pose", "rotation_defects"]

#: Tolerance on ``‖RᵀR − I‖_F`` and ``|det R − 1|`` of an input rotation matrix.
ROTATION_TOLERANCE = 1e-6


def rotation_defects(rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``‖RᵀR − I‖_F`` and ``det R`` of each of ``rotations`` (N, 3, 3), finite entries assumed."""
    gram = np.einsum("kji,kjl->kil", rotations, rotations) - np.eye(3)
    return np.linalg.norm(gram, axis=(1, 2)), np.linalg.det(rotations)


def check_rotations(
    rotations: np.ndarray, what: str, error: type[QPReachError] = InvalidTargetError
) -> np.ndarray:
    """``rotations`` (N, 3, 3) unchanged if every one is a proper rotation, else ``error`` naming the first."""
    if not np.all(np.isfinite(rotations)):
        raise error(f"{what} has non-finite entries")
    defect, det = rotation_defects(rotations)
    bad = np.flatnonzero((defect > ROTATION_TOLERANCE) | (np.abs(det - 1.0) > ROTATION_TOLERANCE))
    if bad.size:
        k = int(bad[0])
        where = f"at {bad.size} of {len(rotations)} samples (first {k}): " if len(rotations) > 1 else ""
        raise error(
            f"{what} is not a proper rotation {where}‖RᵀR − I‖ = {defect[k]:.2e}, det = {det[k]:.6g} "
            f"(tolerance {ROTATION_TOLERANCE:g})"
        )
    return rotations


def as_se3(target: pin.SE3 | npt.ArrayLike, what: str = "target") -> pin.SE3:
    """A validated rigid transform (a copy) from a ``pin.SE3`` or a 4×4 homogeneous matrix (m)."""
    if isinstance(target, pin.SE3):
        rotation, translation = np.array(target.rotation), np.array(target.translation)
    else:
        try:
            matrix = np.asarray(target, dtype=float)
        except (TypeError, ValueError):
            raise InvalidTargetError(f"{what} must be a pinocchio.SE3 or a 4x4 matrix of numbers") from None
        if matrix.shape != (4, 4):
            raise InvalidTargetError(
                f"{what} must be a pinocchio.SE3 or a 4x4 matrix, got shape {matrix.shape}"
            )
        rotation, translation = matrix[:3, :3], matrix[:3, 3]
    if not np.all(np.isfinite(translation)):
        raise InvalidTargetError(f"{what} has non-finite entries")
    check_rotations(rotation[None], f"{what} rotation")
    return pin.SE3(rotation, translation)


def frame_pose(robot: Robot, q: np.ndarray, frame: str, data: pin.Data | None = None) -> pin.SE3:
    """World pose (a copy) of ``frame`` at configuration ``q``.

    Forward kinematics run on ``data`` (default: a new ``Data``), so that the robot's own ``Data``, which the
    step reuses, is left untouched.
    """
    data = robot.model.createData() if data is None else data
    pin.forwardKinematics(robot.model, data, q)
    return pin.updateFramePlacement(robot.model, data, robot.frame_id(frame)).copy()
