"""The subcommands of ``batchlfd``, one module per group.

Each module holds its ``cmd_*`` functions (parsed ``args`` in, exit code out) and an
``add_parsers(sub)`` that declares their arguments on the main parser's subparsers;
:func:`batchlfd.cli.build_parser` composes them. What several commands share (consoles,
output and device checks, the goal and world arguments) is in :mod:`batchlfd.commands.common`.
"""
