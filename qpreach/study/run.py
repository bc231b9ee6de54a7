"""Run a study on Dask, atomically and resumably, and write its Parquet table.

``run_study(spec, out)`` computes every subject × target task of the spec that ``out`` does not already hold:

- **where**: ``workers=N`` starts a ``dask.distributed.LocalCluster`` of N single-threaded worker processes
  (its scheduler listens on 127.0.0.1 only); ``scheduler="tcp://host:8786"`` uses an existing cluster (its
  workers need qpreach installed); ``workers=0`` runs the tasks one after the other in this process, without
  Dask. Each task builds its own human (:func:`qpreach.study.task.run_task`); a progress bar counts tasks.
- **atomic and resumable**: each finished task is written at once, by this process, as one small JSON part
  file ``out/parts/<task>.json`` (atomic rename), with the task's fingerprint. A rerun into the same folder
  reuses every part whose fingerprint matches (same subject, target, settings, tuning, qpreach version) and
  computes the rest; an interrupted run leaves finished parts and at most a stray temporary file, removed on
  the next run. The table ``out/results.parquet`` is written (atomically) only once every task is done.
- **outputs**: ``results.parquet`` (one row per subject × target, in spec order, see
  :func:`~qpreach.study.task.run_task`), ``study.json`` (the spec, the run's timings and transfer sizes),
  ``summary.md`` and the figures of :mod:`qpreach.study.figures`.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..atomic import atomic_path, atomic_write_text
from ..exceptions import InvalidParameterError, QPReachError
from .spec import StudySpec, load_spec
from .task import StudyTask, run_task, study_tasks

__all__ = ["ClusterError", "StudyError", "StudyResult", "read_table", "run_study"]

PARTS = "parts"
TABLE = "results.parquet"


class StudyError(QPReachError, OSError):
    """A study cannot run or write its results (unusable output folder, failed worker)."""


class ClusterError(StudyError, ConnectionError):
    """The Dask scheduler does not answer, or the cluster cannot start."""


@dataclass
class StudyResult:
    """What a run did: the table's path, the tasks computed now and those reused from an earlier run."""

    table: Path
    computed: list[str]
    reused: list[str]
    timings: dict[str, Any] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)

    @property
    def rows(self) -> list[dict[str, Any]]:
        return read_table(self.table)


def read_table(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a study table (Parquet) as dictionaries."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def _prepare(out: Path) -> Path:
    parts = out / PARTS
    try:
        parts.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudyError(f"cannot create the study folder {out}: {exc.strerror or exc}") from None
    for stray in parts.glob(".*.tmp"):  # left by a run killed while it wrote a part
        with contextlib.suppress(OSError):
            stray.unlink()
    return parts


def _finished(parts: Path, task: StudyTask) -> dict[str, Any] | None:
    path = parts / f"{task.id}.json"
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if (
        not isinstance(record, dict)
        or record.get("key") != task.key
        or not isinstance(record.get("row"), dict)
    ):
        return None
    return record


def _write_part(parts: Path, task: StudyTask, row: dict[str, Any], timing: dict[str, float]) -> None:
    record = {"task": task.id, "key": task.key, "timing": timing, "row": row}
    atomic_write_text(parts / f"{task.id}.json", json.dumps(record, allow_nan=True) + "\n", StudyError)


def _serial(tasks: list[StudyTask]) -> Iterator[tuple[StudyTask, tuple[dict[str, Any], float]]]:
    for task in tasks:
        yield task, run_task(task)


@contextlib.contextmanager
def _client(workers: int, scheduler: str | None, timeout: float) -> Iterator[Any]:
    import logging

    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(
                f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s "
                f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no answer'})"
            ) from None
        with client:
            yield client
        return
    try:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,  # the step is single-threaded numpy and Pinocchio: one task per core
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    except (OSError, RuntimeError, TimeoutError) as exc:
        raise ClusterError(f"cannot start a local Dask cluster of {workers} workers: {exc}") from None
    with cluster, Client(cluster) as client:
        yield client


def _dask(client: Any, tasks: list[StudyTask]) -> Iterator[tuple[StudyTask, tuple[dict[str, Any], float]]]:
    from dask.distributed import as_completed

    futures = {
        client.submit(run_task, task, key=f"qpreach-study-{task.id}-{task.key}", pure=False): task
        for task in tasks
    }
    for future in as_completed(futures):
        try:
            result = future.result()
        except QPReachError:
            raise
        except Exception as exc:  # a worker died or could not run qpreach: no Python traceback to the user
            raise StudyError(
                f"task {futures[future].id} failed on the cluster: {type(exc).__name__}: {exc}"
            ) from None
        yield futures[future], result


def _table(rows: list[dict[str, Any]], spec: StudySpec, path: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    table = pa.table({name: [row.get(name) for row in rows] for name in columns})
    metadata = {"qpreach.study": json.dumps({"name": spec.name, "spec": spec.path})}
    table = table.replace_schema_metadata(metadata)
    with atomic_path(path, StudyError) as tmp:
        pq.write_table(table, tmp)
    return path


def run_study(
    spec: StudySpec | str | os.PathLike[str],
    out: str | os.PathLike[str],
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    connect_timeout: float = 10.0,
    figures: bool = True,
    on_task: Callable[[str], None] | None = None,
) -> StudyResult:
    """Run every task of ``spec`` missing from ``out``; see the module documentation.

    Args:
        spec: a :class:`~qpreach.study.spec.StudySpec` or the path of its TOML file.
        out: the study folder (created if needed); rerunning into it resumes.
        workers: worker processes of the local cluster; 0 runs serially in this process without Dask.
        scheduler: address of an existing Dask scheduler (then ``workers`` is not used).
        progress: show a progress bar counting tasks.
        connect_timeout: seconds to wait for the scheduler before :class:`ClusterError`.
        figures: also write the figures and ``summary.md``.
        on_task: called with each task id when its part is written.
    """
    spec = spec if isinstance(spec, StudySpec) else load_spec(spec)
    if not (isinstance(workers, int) and workers >= 0):
        raise InvalidParameterError(
            f"workers must be a whole number ≥ 0 (0: serial, no Dask), got {workers!r}"
        )
    if not (connect_timeout > 0):
        raise InvalidParameterError(f"connect_timeout must be > 0 s, got {connect_timeout!r}")
    out = Path(out)
    parts = _prepare(out)
    tasks = study_tasks(spec)
    done = {task.id: record for task in tasks if (record := _finished(parts, task)) is not None}
    todo = [task for task in tasks if task.id not in done]
    timings: dict[str, Any] = {"tasks": len(tasks), "reused": len(done), "computed": len(todo)}
    sizes: list[tuple[int, int]] = []

    bar = tqdm(total=len(tasks), initial=len(done), unit="task", desc=spec.name, disable=not progress)
    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if todo and (workers > 0 or scheduler is not None):
            client = stack.enter_context(_client(workers, scheduler, connect_timeout))
            timings["cluster"] = scheduler or f"LocalCluster({workers} workers)"
            timings["workers"] = len(client.scheduler_info().get("workers", {}))
            runner: Iterable[Any] = _dask(client, todo)
        else:
            timings["cluster"], timings["workers"], runner = "serial", 0, _serial(todo)
        timings["startup_s"] = time.perf_counter() - started
        computing = time.perf_counter()
        for task, (row, timing) in runner:
            _write_part(parts, task, row, timing)
            done[task.id] = {"row": row, "timing": timing}
            sizes.append((len(pickle.dumps(task)), len(pickle.dumps((row, timing)))))
            bar.update(1)
            if on_task is not None:
                on_task(task.id)
        timings["compute_s"] = time.perf_counter() - computing
    bar.close()
    if todo:
        wall = sorted(done[t.id]["timing"]["wall_s"] for t in todo)
        cpu = sorted(done[t.id]["timing"]["cpu_s"] for t in todo)
        timings.update(
            tasks_per_s=len(todo) / timings["compute_s"] if timings["compute_s"] > 0 else None,
            task_wall_s_median=wall[len(wall) // 2],
            task_cpu_s_median=cpu[len(cpu) // 2],
            task_cpu_s_mean=sum(cpu) / len(cpu),
            bytes_in_per_task=sum(s[0] for s in sizes) / len(sizes),
            bytes_out_per_task=sum(s[1] for s in sizes) / len(sizes),
        )
    rows = [done[task.id]["row"] for task in tasks]
    table = _table(rows, spec, out / TABLE)
    computed = {t.id for t in todo}
    result = StudyResult(table, [t.id for t in todo], [t.id for t in tasks if t.id not in computed], timings)
    record = {"spec": spec.as_dict(), "timings": timings}
    atomic_write_text(out / "study.json", json.dumps(record, indent=1) + "\n", StudyError)
    if figures:
        from .figures import write_figures

        result.figures = write_figures(rows, spec, out)
    return result
