"""Tasks: the rows of the step's least-squares objective (frame tasks) and the null-space posture.

Gains are rates in 1/s (:mod:`qpreach.tasks.gain`); costs weigh rows against each other.
"""

from .frame_task import FrameTask, TaskRows
from .gain import check_rates, fraction_per_step
from .posture_task import DEFAULT_POSTURE_GAIN, PostureTask

__all__ = ["DEFAULT_POSTURE_GAIN", "FrameTask", "PostureTask", "TaskRows", "check_rates", "fraction_per_step"]
