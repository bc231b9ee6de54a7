"""Population reach studies: subjects × targets on Dask, a Parquet table, figures (``qpreach study``).

>>> from qpreach.study import run_study
>>> result = run_study("tasks/study_shelf.toml", "shelf", workers=2)   # doctest: +SKIP
>>> result.rows[0]["linearity_index"]                                  # doctest: +SKIP
>>> result.rows[0]["reachable"], result.rows[0]["why"]                 # doctest: +SKIP
"""

from .population import Anthropometry, available_populations, percentile_subject
from .reachability import MISS_CLASSES, KinematicReach, kinematic_reach, miss_class
from .run import ClusterError, StudyError, StudyResult, read_table, run_study
from .spec import StudySpec, StudyTarget, Subject, load_spec
from .task import StudyTask, run_task, study_tasks

__all__ = [
    "MISS_CLASSES",
    "Anthropometry",
    "ClusterError",
    "KinematicReach",
    "StudyError",
    "StudyResult",
    "StudySpec",
    "StudyTarget",
    "StudyTask",
    "Subject",
    "available_populations",
    "kinematic_reach",
    "load_spec",
    "miss_class",
    "percentile_subject",
    "read_table",
    "run_study",
    "run_task",
    "study_tasks",
]
