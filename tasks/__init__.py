"""Task files (TOML) of the paper's experiments and the shared tuning, installed as ``qpreach.task_data``.

Data only: :mod:`qpreach.experiment` reads them; the task classes (``FrameTask``, ``PostureTask``) are
:mod:`qpreach.tasks`.
"""

__all__: list[str] = []
