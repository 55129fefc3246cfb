"""The ``uavtrack`` command line: the parser's root, the one-line error convention and the dispatch.

Each subcommand is a module of :mod:`sim.commands` with ``register(subparsers)``
(its arguments and help) and ``run(args) -> int`` (its exit code). A command
whose module sets ``LOADS_SCENES`` also reports scene, render and simulation
errors as one line.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from types import ModuleType

EXIT_BAD_INPUT = 2
# The subcommands' modules in sim.commands, in the order --help lists them.
COMMAND_MODULES = ("bench", "run", "scenes", "trackers", "check_tracker", "render", "sweep", "report", "export",
                   "view", "assets")


class CLIError(Exception):
    """A user error the CLI reports in one line."""


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line, ``uavtrack <command>: error: ...``, exit 2 (subcommands inherit the class)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def commands() -> dict[str, ModuleType]:
    """Each subcommand's name (``check-tracker``) and its module (``sim.commands.check_tracker``)."""
    modules = (importlib.import_module(f"sim.commands.{name}") for name in COMMAND_MODULES)
    return {module.NAME: module for module in modules}


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="uavtrack", description="UAV closed-loop visual tracking testbed")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in commands().values():
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from tracker.errors import TrackerError

    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # named after the command they were given to, like every other usage error
            parser.prog = f"{parser.prog} {args.command}"
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # a usage error (one line, code 2) or --help (code 0)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    command = commands()[args.command]
    errors: tuple[type[BaseException], ...] = (CLIError, TrackerError)
    if getattr(command, "LOADS_SCENES", False):
        import sim  # noqa: F401  (MUJOCO_GL default before mujoco loads)
        from scenes.loader import SceneError
        from sim.sensors.camera import RenderError
        from sim.world import SimulationDiverged

        errors = errors + (SceneError, RenderError, SimulationDiverged)
    warnings.simplefilter("default")
    # One line per warning ("uavtrack run: warning: ..."), without the source line Python appends.
    warnings.formatwarning = lambda message, category, *_: f"uavtrack {args.command}: warning: {message}\n"
    try:
        return command.run(args)
    except errors as exc:
        print(f"uavtrack {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # the file system refused: name the path instead of a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"uavtrack {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"uavtrack {args.command}: interrupted; results written so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # ``python -m sim.cli``: run the imported module's main, whose CLIError is the one the commands raise
    from sim.cli import main as _main

    sys.exit(_main())
