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
from .paths import input_file, output_file

__all__ = ["check_section", "markers", "rewrite_section"]


def markers(name: str, command: str) -> tuple[str, str]:
    """The start and end markers of section ``name``, written by ``qpreach command``."""
    return (
        f"<!-- {name}:start (written by `qpreach {command} --readme README.md`) -->",
        f"<!-- {name}:end -->",
    )


def check_section(readme: str | os.PathLike[str], name: str, command: str) -> str:
    """The text of ``readme`` if section ``name`` can be rewritten in it (a readable and writable UTF-8 file
    holding both markers), else :class:`InvalidParameterError` naming the problem. Commands call it before
    their work, so that a bad ``--readme`` does not cost the run."""
    path = input_file(readme, "--readme file", InvalidParameterError)
    output_file(path, InvalidParameterError, "--readme file")
    start, end = markers(name, command)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidParameterError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if start not in text or end not in text:
        raise InvalidParameterError(f"{path} has no markers {start!r} ... {end!r}")
    return text


def rewrite_section(readme: str | os.PathLike[str], name: str, command: str, markdown: str) -> None:
    """Replace the text between the markers of section ``name`` in ``readme`` with ``markdown``."""
    path = Path(readme)
    start, end = markers(name, command)
    text = check_section(path, name, command)
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    atomic_write_text(path, f"{head}{start}\n{markdown}{end}{tail}", QPReachError)
