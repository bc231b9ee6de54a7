"""README sections written by commands: the text between two markers, replaced in place.

A section named ``name`` written by ``qpreach COMMAND --readme README.md`` lies between the lines
``<!-- name:start (written by `qpreach COMMAND --readme README.md`) -->`` and ``<!-- name:end -->``
(:func:`markers`); :func:`rewrite_section` replaces what is between them, atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

from .atomic import atomic_write_text
from .exceptions import InvalidParameterError, QPReachError

__all__ = ["markers", "rewrite_section"]


def markers(name: str, command: str) -> tuple[str, str]:
    """The start and end markers of section ``name``, written by ``qpreach command``."""
    return (
        f"<!-- {name}:start (written by `qpreach {command} --readme README.md`) -->",
        f"<!-- {name}:end -->",
    )


def rewrite_section(readme: str | os.PathLike[str], name: str, command: str, markdown: str) -> None:
    """Replace the text between the markers of section ``name`` in ``readme`` with ``markdown``."""
    path = Path(readme)
    start, end = markers(name, command)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidParameterError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if start not in text or end not in text:
        raise InvalidParameterError(f"{path} has no markers {start!r} ... {end!r}")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    atomic_write_text(path, f"{head}{start}\n{markdown}{end}{tail}", QPReachError)
