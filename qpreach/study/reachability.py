"""Can the subject put the palm on the target at all? The kinematic verdict of a study row, and why a row missed.

The reach of a study row is the human-like scheme (the filtered, inertia-weighted step of paper eqs. 5–7 on a
minimum-jerk reference, 1.2 s plus at most 1 s of settling): near the stretched arm its α(σ) filter holds the hand
back on purpose, so "not reached" says what the tuned scheme does, not what the body can do. This module answers
the second question independently of that scheme.

**The verdict** (:func:`kinematic_reach`) minimises the palm's error to its goal over the joint angles, within
the joint limits, with :func:`scipy.optimize.least_squares` (trust-region reflective, ``method="trf"``, the box
``q_min ≤ q ≤ q_max`` as bounds, the Jacobian from Pinocchio's frame Jacobian):

    minimise ½‖r(q)‖²  subject to  q_min ≤ q ≤ q_max,
    r(q) = p(q) − p*                                   (position task, m)
    r(q) = [p(q) − p*;  ℓ · log₃(R*ᵀ R(q))]            (pose task, ℓ = the tuning's length scale, m/rad)

It shares nothing with the step but the model: no filter, no metric, no time law, no velocity limit, no posture
term. Gauss-Newton steps on a zero-residual problem converge quadratically, so a reachable goal is found to
~1e-10 m within a few tens of evaluations; on an unreachable one the solver stops at the closest configuration it
can find, whose error is ``reachable_error``: how far out of reach the target is (m). It starts from the reach's
end configuration (the scheme left the hand close to the goal), from the rest posture, then from
:data:`RANDOM_STARTS` configurations drawn uniformly within the limits (a fixed seed: the verdict is
deterministic), each with at most :data:`MAX_EVALUATIONS` evaluations; it stops at the first start that reaches
and otherwise keeps the smallest error.

**Tolerance**: reachable when the best configuration puts the palm within :data:`POSITION_TOLERANCE` (1 mm, and
:data:`ORIENTATION_TOLERANCE` = 0.01 rad for a pose task), the tolerances by which the tracking calls a reach
reached (:func:`qpreach.tracking.track`'s defaults), so that every reached row is reachable and a target is
"reachable but not reached" only when the scheme stopped where the body could have gone on. The verdict is local:
``True`` is a certificate (a configuration within limits that puts the palm there), ``False`` means that none of
the starts leads to one (on the shipped shelf study, 40 uniform starts more found the same verdicts). It checks joint limits only, not self-collision (the reach's constraints): on targets in
front of the subject, as on a shelf, the arm does not meet the body.

**Why a row missed** (:func:`miss_class`), from the row's own values: :data:`MISS_CLASSES`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidParameterError
from ..robot import Robot

__all__ = [
    "MAX_EVALUATIONS",
    "MISS_CLASSES",
    "ORIENTATION_TOLERANCE",
    "POSITION_TOLERANCE",
    "RANDOM_STARTS",
    "KinematicReach",
    "kinematic_reach",
    "miss_class",
]

#: Palm position error (m) within which a goal is reachable: the tracking's "reached" tolerance.
POSITION_TOLERANCE = 1e-3
#: Hand orientation error (rad) within which a pose goal is reachable: the tracking's "reached" tolerance.
ORIENTATION_TOLERANCE = 1e-2
#: Residual and Jacobian evaluations allowed per start (scipy's ``max_nfev``): the verdict's cost is bounded.
MAX_EVALUATIONS = 200
#: Starts drawn uniformly within the joint limits (fixed seed) after the given ones: near the edge of the
#: workspace the distance has several local minima (on the shelf's high rows one branch of the shoulder and
#: forearm gets the palm 3 mm closer than the other, and 40 % of uniform starts find it).
RANDOM_STARTS = 8

#: ``why`` of a row the scheme did not reach, tested in this order (rows it reached have ``None``):
#:
#: - ``"out of reach"``: not kinematically reachable (:func:`kinematic_reach` finds no configuration);
#: - ``"joint limit"``: reachable, and the reach ended with a joint within ``AT_LIMIT`` of a limit;
#: - ``"held by the filter"``: reachable, no joint at a limit, and the smallest singular value of ``J L⁻ᵀ`` at the
#:   last step below the filter's threshold ε: the α(σ) filter damps the hand's motion toward the goal;
#: - ``"too slow"``: reachable, none of the above: the hand had not arrived when the settling time ran out;
#: - ``"error"``: the reach stopped with an error (the row's ``error``); nothing is measured.
MISS_CLASSES = ("out of reach", "joint limit", "held by the filter", "too slow", "error")


class KinematicReach(NamedTuple):
    """The verdict: ``reachable``; the smallest palm position error found (m) and the orientation error there
    (rad, ``None`` for a position task); the configuration ``q`` and which start (index) gave it."""

    reachable: bool
    error: float
    orientation_error: float | None
    q: np.ndarray
    start: int


def kinematic_reach(
    robot: Robot,
    frame: str,
    goal: pin.SE3,
    starts: Iterable[np.ndarray],
    orientation: bool = False,
    length_scale: float = 0.15,
    max_evaluations: int = MAX_EVALUATIONS,
    random_starts: int = RANDOM_STARTS,
    seed: int = 0,
) -> KinematicReach:
    """Whether ``frame`` can be put on ``goal`` (world pose; only its translation for a position task) within the
    joint limits of ``robot``, by bounded least squares from each of ``starts`` (see the module documentation).

    Args:
        robot: the subject's model; every joint one coordinate (``nq == nv``, as human23), the limits finite.
        frame: the driven frame (``"right_hand"``: the palm).
        goal: the goal pose (m).
        starts: start configurations ``(nq,)``, clipped into the limits, tried first; the first start that
            reaches ends the search.
        orientation: also match ``goal.rotation`` (a pose task).
        length_scale: ℓ (m/rad) weighing the orientation residual against the position one.
        max_evaluations: evaluations of the residual allowed per start.
        random_starts: configurations drawn uniformly within the limits (``seed``) tried after ``starts``.
        seed: seed of those draws (the verdict is deterministic).
    """
    from scipy.optimize import least_squares

    model = robot.model
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    if model.nq != model.nv or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidParameterError(
            f"the kinematic verdict needs one coordinate per joint and finite limits; {robot.name} has nq = "
            f"{model.nq}, nv = {model.nv}"
        )
    data, fid = model.createData(), robot.frame_id(frame)
    target, rotation = np.array(goal.translation), np.array(goal.rotation)
    # only the joints on the frame's chain move it: the others stay where the start has them
    chain = np.array([model.idx_qs[j] for j in model.supports[model.frames[fid].parentJoint][1:]])
    q_full = np.empty(model.nq)

    def placement(x: np.ndarray) -> pin.SE3:
        q_full[chain] = x
        pin.forwardKinematics(model, data, q_full)
        return pin.updateFramePlacement(model, data, fid)

    def residual(x: np.ndarray) -> np.ndarray:
        pose = placement(x)
        r = pose.translation - target
        if orientation:
            r = np.r_[r, length_scale * pin.log3(rotation.T @ pose.rotation)]
        return r

    def jacobian(x: np.ndarray) -> np.ndarray:
        pose = placement(x)
        pin.computeJointJacobians(model, data, q_full)
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, chain]
        if not orientation:
            return J[:3]
        # log₃(R*ᵀR(q)) moves by Jlog₃ · ω_local, ω_local = Rᵀ ω_world
        angular = pin.Jlog3(rotation.T @ pose.rotation) @ pose.rotation.T @ J[3:]
        return np.vstack([J[:3], length_scale * angular])

    def errors(x: np.ndarray) -> tuple[float, float | None]:
        pose = placement(x)
        position = float(np.linalg.norm(pose.translation - target))
        if not orientation:
            return position, None
        return position, float(np.linalg.norm(pin.log3(rotation @ pose.rotation.T)))

    starts = [np.asarray(start, dtype=float) for start in starts]
    rng = np.random.default_rng(seed)
    starts += [lo + rng.random(model.nq) * (hi - lo) for _ in range(random_starts)]
    best: KinematicReach | None = None
    for k, start in enumerate(starts):
        q_full[:] = np.clip(start, lo, hi)
        q0 = q_full[chain].copy()
        solution = least_squares(
            residual,
            q0,
            jac=jacobian,
            bounds=(lo[chain], hi[chain]),
            method="trf",
            xtol=1e-10,
            ftol=1e-10,
            gtol=1e-10,
            max_nfev=max_evaluations,
        )
        position, angle = errors(np.clip(solution.x, lo[chain], hi[chain]))
        q = q_full.copy()
        reachable = position <= POSITION_TOLERANCE and (angle is None or angle <= ORIENTATION_TOLERANCE)
        if (
            best is None
            or reachable > best.reachable
            or (reachable == best.reachable and position < best.error)
        ):
            best = KinematicReach(bool(reachable), position, angle, q, k)
        if reachable:
            break
    if best is None:
        raise InvalidParameterError("kinematic_reach needs at least one start configuration")
    return best


def miss_class(row: Mapping[str, Any], threshold: float) -> str | None:
    """``why`` of a study row (see :data:`MISS_CLASSES`), from its ``reached``, ``error``, ``reachable``,
    ``final_joints_at_limit`` and ``final_sigma_min``, with the filter's threshold ε; ``None`` if reached."""
    if row.get("reached"):
        return None
    if row.get("error"):
        return "error"
    if not row.get("reachable"):
        return "out of reach"
    if row.get("final_joints_at_limit"):
        return "joint limit"
    sigma = row.get("final_sigma_min")
    if sigma is not None and sigma < threshold:
        return "held by the filter"
    return "too slow"
