"""Applications over the qpreach library, one module per ``qpreach`` sub-command (installed as ``qpreach.apps``).

Each app exposes ``configure(parser)`` and ``run(args) -> int`` and is registered in :data:`qpreach.cli.COMMANDS`;
apps import the library, never each other.
"""

__all__: list[str] = []
