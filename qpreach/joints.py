"""Facts about a model's joints, read from Pinocchio's joint models (never from the letters of their names).

- Which tangent components are translations (m, m/s) and which rotations (rad, rad/s): the linear and angular
  parts of each joint's motion subspace ``S`` (``JointData.S``, 6×nv), at the neutral configuration. A column
  with an angular part is a rotation (revolute, continuous, spherical, a planar joint's yaw, a free-flyer's last
  three, helical joints); a purely linear column is a translation (prismatic, a free-flyer's or planar joint's
  translations, ``JointModelTranslation``).
- Which configuration coordinates are lengths (m): a vector-space joint's coordinates are its tangent components;
  of the other joints (free-flyer, planar, spherical, continuous) Pinocchio bounds only the Euclidean part, which is
  the translations (``JointModel.hasConfigurationLimit``).
- Which coordinates get a box bound on ``dq``: only joints whose configuration space is a vector space
  (``lieGroup().name`` is ``R^n``), where ``q_i ⊕ dq_i = q_i + dq_i``; there the bound of coordinate i is a bound
  of tangent component i. Free-flyer, planar, spherical and continuous joints get velocity bounds only.
- Which joints carry no inertia: those whose whole subtree is massless (composite rigid-body inertia zero).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

__all__ = [
    "DEFAULT_ROTATION_VELOCITY",
    "DEFAULT_TRANSLATION_VELOCITY",
    "UNBOUNDED",
    "MimicJoint",
    "bounded_coordinates",
    "default_velocities",
    "has_limit",
    "length_coordinates",
    "massless_joints",
    "mimic_joints",
    "moving_joints",
    "normalisation_errors",
    "translational_tangent",
]

#: Velocity limit (rad/s) of a rotation whose URDF gives none (0, missing, non-finite, or a joint the URDF cannot
#: bound: a free-flyer's or planar root's rotation): 180 °/s, within what humans reach in brisk arm movements and
#: what most arms allow.
DEFAULT_ROTATION_VELOCITY = float(np.pi)
#: Velocity limit (m/s) of a translation whose URDF gives none (prismatic joints, a floating base's translations):
#: a brisk hand or walking speed.
DEFAULT_TRANSLATION_VELOCITY = 1.0
#: Pinocchio's "no limit" (``std::numeric_limits<double>::max()``): what it stores for unbounded coordinates.
UNBOUNDED = float(np.finfo(float).max)


class MimicJoint(NamedTuple):
    """A joint whose configuration follows another's: ``q = scaling · q_primary + offset`` (rad or m)."""

    name: str
    primary: str
    scaling: float
    offset: float


def has_limit(values: np.ndarray) -> np.ndarray:
    """Which entries of a limit vector are real limits (finite and not Pinocchio's ``±DBL_MAX``)."""
    values = np.asarray(values, dtype=float)
    return np.isfinite(values) & (np.abs(values) < UNBOUNDED)


def _subspace(model: pin.Model, jid: int) -> np.ndarray:
    joint = model.joints[jid]
    data = joint.createData()
    q = pin.neutral(model)[joint.idx_q : joint.idx_q + joint.nq]
    joint.calc(data, q)
    return np.array(data.S).reshape(6, joint.nv)


def translational_tangent(model: pin.Model) -> np.ndarray:
    """``(nv,)`` bool: True where the tangent component is a translation (m, m/s), False for a rotation."""
    out = np.zeros(model.nv, dtype=bool)
    for jid in range(1, model.njoints):
        nv = model.nvs[jid]
        if nv == 0:  # a mimic joint: its motion is its primary's
            continue
        S = _subspace(model, jid)
        out[model.idx_vs[jid] : model.idx_vs[jid] + nv] = ~np.any(np.abs(S[3:]) > 0.0, axis=0)
    return out


def _vector_space(model: pin.Model, jid: int) -> bool:
    return model.nqs[jid] > 0 and model.joints[jid].lieGroup().name.startswith("R^")


def length_coordinates(model: pin.Model) -> np.ndarray:
    """``(nq,)`` bool: True where the configuration coordinate is a length (m), e.g. for OpenSim's ``.mot``."""
    out = np.zeros(model.nq, dtype=bool)
    tangent = translational_tangent(model)
    for jid in range(1, model.njoints):
        iq, nq, iv = model.idx_qs[jid], model.nqs[jid], model.idx_vs[jid]
        if nq == 0:
            continue
        if _vector_space(model, jid):
            out[iq : iq + nq] = tangent[iv : iv + nq]
        else:  # free-flyer, planar: the translations are the Euclidean part Pinocchio can bound
            out[iq : iq + nq] = np.array(model.joints[jid].hasConfigurationLimit, dtype=bool)[:nq]
    return out


def bounded_coordinates(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """``(q_index, v_index)`` of the coordinates with a position limit that bounds ``dq`` coordinate-wise.

    Only vector-space joints (``q ⊕ dq = q + dq``) qualify; a coordinate qualifies when at least one of its limits
    is real (:func:`has_limit`). A free-flyer's, planar joint's, spherical joint's or continuous joint's
    coordinates never do: their position limits (if any) are not boxes in the tangent space.
    """
    lo, hi = has_limit(model.lowerPositionLimit), has_limit(model.upperPositionLimit)
    q_idx: list[int] = []
    v_idx: list[int] = []
    for jid in range(1, model.njoints):
        if not _vector_space(model, jid):
            continue
        iq, iv = model.idx_qs[jid], model.idx_vs[jid]
        for k in range(model.nqs[jid]):
            if lo[iq + k] or hi[iq + k]:
                q_idx.append(iq + k)
                v_idx.append(iv + k)
    return np.array(q_idx, dtype=int), np.array(v_idx, dtype=int)


def default_velocities(model: pin.Model) -> np.ndarray:
    """``(nv,)`` default velocity limits by tangent kind: :data:`DEFAULT_TRANSLATION_VELOCITY` (m/s) for
    translations, :data:`DEFAULT_ROTATION_VELOCITY` (rad/s) for rotations."""
    return np.where(translational_tangent(model), DEFAULT_TRANSLATION_VELOCITY, DEFAULT_ROTATION_VELOCITY)


def moving_joints(model: pin.Model, frame_id: int) -> list[int]:
    """Joints (ids, root first) whose motion moves frame ``frame_id``; empty for a frame fixed to the world."""
    return [int(j) for j in model.supports[model.frames[frame_id].parentJoint] if j > 0]


def mimic_joints(model: pin.Model) -> list[MimicJoint]:
    """The model's mimic joints (Pinocchio's ``JointModelMimic``), with their primary joint, scaling, offset."""
    out = []
    for mimicking, primary in zip(model.mimicking_joints, model.mimicked_joints, strict=True):
        joint = model.joints[mimicking].extract()
        out.append(MimicJoint(model.names[mimicking], model.names[primary], joint.scaling, joint.offset))
    return out


def massless_joints(model: pin.Model) -> list[int]:
    """Joints (ids) whose whole subtree has no mass and no rotational inertia: their column of ``M(q)`` is zero
    at every configuration, which makes the mass matrix singular."""
    data = model.createData()
    pin.crba(model, data, pin.neutral(model))
    out = []
    for jid in range(1, model.njoints):
        inertia = data.Ycrb[jid]  # composite rigid-body inertia of the subtree
        if model.nvs[jid] > 0 and inertia.mass <= 0.0 and not np.any(np.abs(inertia.inertia) > 0.0):
            out.append(jid)
    return out


def normalisation_errors(model: pin.Model, q: np.ndarray, tolerance: float) -> list[tuple[str, float]]:
    """``(joint, norm)`` of every unit-norm part of ``q`` (a quaternion, a (cos, sin) pair) whose norm is off 1
    by more than ``tolerance``; empty when ``q`` is normalised (Pinocchio's ``isNormalized``).

    The unit-norm part of a joint is what Pinocchio does not bound: the coordinates outside the Euclidean part
    (``hasConfigurationLimit`` false), e.g. ``q[3:7]`` of a free-flyer.
    """
    if pin.isNormalized(model, q, tolerance):
        return []
    out = []
    for jid in range(1, model.njoints):
        iq, nq = model.idx_qs[jid], model.nqs[jid]
        if nq == 0 or _vector_space(model, jid):
            continue
        euclidean = np.array(model.joints[jid].hasConfigurationLimit, dtype=bool)[:nq]
        norm = float(np.linalg.norm(q[iq : iq + nq][~euclidean]))
        if abs(norm - 1.0) > tolerance:
            out.append((model.names[jid], norm))
    return out
