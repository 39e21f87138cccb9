"""The ``torsion`` command: one module per subcommand under ``torsion.cli``.

Each module defines ``add_parser(subparsers)`` (registering its parser with
``set_defaults(func=...)``) and its ``func(args) -> int``. Core errors
(:class:`torsion.errors.TorsionError`) become a one-line message and exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from torsion.errors import TorsionError

#: subcommand -> module under torsion.cli (imported lazily, so a missing
#: optional dependency of one command does not break the others).
COMMANDS = {
    "model": "model",
    "design": "design",
    "closed-loop": "closed_loop",
    "bode": "bode",
    "sweep": "sweep",
    "report": "report",
    "bag": "bag",
    "bench": "bench",
    "live": "live",
    "fit": "fit",
    "campaign": "campaign",
    "tune": "tune",
}


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="torsion",
                                     description="torsion bench: coupled-drive models, laws, sweeps, bags.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    wanted = [a for a in argv if not a.startswith("-")][:1]
    for name, module in COMMANDS.items():
        if wanted and wanted[0] in COMMANDS and wanted[0] != name:
            sub.add_parser(name, help=f"see 'torsion {name} --help'")
            continue
        try:
            mod = importlib.import_module(f"torsion.cli.{module}")
        except ModuleNotFoundError as err:
            if err.name != f"torsion.cli.{module}":
                raise
            continue
        mod.add_parser(sub)
    return parser


def _terminated(signum: int, frame: object) -> None:
    raise KeyboardInterrupt     # SIGTERM as Ctrl-C: the commands' cleanups (their child processes) run


def main(argv: list[str] | None = None) -> int:
    """The command line. A clean stop (Ctrl-C, SIGTERM) stops what the command started (its nodes,
    an emulator, a benchmark's processes), says so in one line and exits 0."""
    import signal
    import threading
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminated)
    try:
        return int(args.func(args) or 0)
    except TorsionError as err:
        print(f"torsion {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print(f"torsion {args.command}: interrupted; what it started is stopped", file=sys.stderr)
        return 0


if __name__ == "__main__":
    sys.exit(main())
