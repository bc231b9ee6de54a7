"""Tasks: the rows of the step's least-squares objective (frame, relative-frame and centre-of-mass tasks) and the
null-space posture.

Gains are rates in 1/s (:mod:`qpreach.tasks.gain`); costs weigh rows against each other.
"""

from .com_task import ComTask
from .frame_task import FrameTask
from .gain import check_rates, fraction_per_step
from .posture_task import DEFAULT_POSTURE_GAIN, PostureTask
from .relative_frame_task import RelativeFrameTask
from .rows import RowTask, TaskRows, check_costs

#: the task classes whose rows :class:`qpreach.IK` stacks
ROW_TASKS = (FrameTask, RelativeFrameTask, ComTask)

__all__ = [
    "DEFAULT_POSTURE_GAIN",
    "ROW_TASKS",
    "ComTask",
    "FrameTask",
    "PostureTask",
    "RelativeFrameTask",
    "RowTask",
    "TaskRows",
    "check_costs",
    "check_rates",
    "fraction_per_step",
]
