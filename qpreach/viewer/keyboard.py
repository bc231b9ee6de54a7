"""Keyboard shortcuts of the viewer, registered as Viser commands (also listed in its command palette, Ctrl+K).

Space plays or pauses; ← and → step one frame; Page Up and Page Down jump to the previous and next movement;
Home and End to the first and last instant. The page ignores them while a text field has the focus.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    import viser


class Key(NamedTuple):
    """A shortcut: the key (Viser's name for it), what the page shows, and the action it triggers."""

    key: str
    shown: str
    action: str


KEYS = (
    Key("space", "Space", "play / pause"),
    Key("arrowleft", "←", "previous frame"),
    Key("arrowright", "→", "next frame"),
    Key("pageup", "Page Up", "previous movement"),
    Key("pagedown", "Page Down", "next movement"),
    Key("home", "Home", "first frame"),
    Key("end", "End", "last frame"),
)


def add_keys(
    server: viser.ViserServer, actions: Mapping[str, Callable[[], None]]
) -> list[viser.CommandHandle]:
    """Register one command per :data:`KEYS` entry whose action is in ``actions``; returns their handles."""
    handles = []
    for key in KEYS:
        if key.action not in actions:
            continue
        handle = server.gui.add_command(key.action.capitalize(), hotkey=key.key, description=key.shown)
        handle.on_trigger(lambda _, act=actions[key.action]: act())
        handles.append(handle)
    return handles


def keys_markdown() -> str:
    """One line listing the shortcuts, for the page."""
    return "Keys: " + " · ".join(f"**{k.shown}** {k.action}" for k in KEYS)
