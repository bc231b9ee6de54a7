"""Run by :func:`qpreach.capture.c3d.read_c3d` as a separate process: read one C3D file with ezc3d.

``python c3d_worker.py SOURCE.c3d RESULT.npz``: writes the 3-D points, their residuals, the ``POINT``
parameters qpreach uses and the header's first frame to ``RESULT.npz`` (exit status 0), or prints the reason
on stderr (status 1). ezc3d is a C++ parser that dereferences the sizes a file declares: one corrupted byte of
the parameter section crashes it (SIGSEGV in 82 of 1,536 one-byte corruptions of a small file), or makes it
allocate without bound. In a process of its own, a crash is a message for the caller, and the process gets a
memory limit. Imports only numpy and ezc3d (not qpreach), so it starts in about 0.2 s.
"""

from __future__ import annotations

import json
import sys

__all__ = ["main"]


def _values(group: dict, name: str) -> list:
    entry = group.get(name)
    if entry is None:
        return []
    return [v.item() if hasattr(v, "item") else v for v in list(entry["value"])]


def main(argv: list[str]) -> int:
    import resource

    source, result, memory = argv[0], argv[1], int(argv[2])
    if memory > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    import ezc3d
    import numpy as np

    try:
        c3d = ezc3d.c3d(source)
        if "POINT" not in c3d["parameters"]:
            print("it has no POINT parameter group", file=sys.stderr)
            return 1
        point = c3d["parameters"]["POINT"]
        points = np.asarray(c3d["data"]["points"], dtype=float)
        residuals = c3d["data"]["meta_points"]["residuals"]
        labels = [
            [str(label) for label in _values(point, key)]
            for key in ["LABELS", *(f"LABELS{k}" for k in range(2, 100))]
            if key in point
        ]
        parameters = {
            "labels": labels,
            "rate": [float(v) for v in _values(point, "RATE")],
            "units": [str(v) for v in _values(point, "UNITS")],
            "header_rate": float(c3d["header"]["points"]["frame_rate"]),
            "first_frame": int(c3d["header"]["points"]["first_frame"]),
        }
        arrays = {"points": points, "parameters": np.frombuffer(json.dumps(parameters).encode(), np.uint8)}
        if residuals is not None and np.size(residuals):
            arrays["residuals"] = np.asarray(residuals, dtype=float)
        np.savez(result, **arrays)
    except MemoryError:
        print("reading it needs more memory than the file can justify (corrupt sizes?)", file=sys.stderr)
        return 1
    except Exception as exc:  # ezc3d raises RuntimeError, IOError, ValueError with its own wording
        print(" ".join(str(exc).split()) or type(exc).__name__, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
