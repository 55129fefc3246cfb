"""The ``uavtrack`` subcommands, one module each, with ``register(subparsers)`` and ``run(args) -> int``.

:mod:`sim.cli` builds the parser from them and dispatches; :mod:`sim.commands.arguments` holds the argument types and
options several of them share.
"""
