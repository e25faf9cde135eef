"""The ``swimenv`` command line: one subcommand per module in :mod:`swimenv.commands`.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
Errors a user can fix (bad input, infeasible problems) print one line to stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> module; modules are imported only when their command runs (keeps --help fast).
COMMANDS: dict[str, str] = {
    "simulate": "swimenv.commands.simulate",
    "solve": "swimenv.commands.solve",
    "table2": "swimenv.commands.table2",
    "figures": "swimenv.commands.figures",
    "render": "swimenv.commands.render",
    "train": "swimenv.commands.train",
    "evaluate": "swimenv.commands.evaluate",
    "tune": "swimenv.commands.tune",
    "demos": "swimenv.commands.demos",
}


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: X)" only where the help does not state its default already and X is not None."""

    def _get_help_string(self, action):
        help_ = action.help or ""
        if "default" in help_.lower() or action.default is None or action.default is False:
            return help_
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swimenv",
        description="swimenv: the optimal harmonic gait of an n-link swimmer (Blair & Iwasaki), its simulation, "
        "Gymnasium environments and RL baselines. Run `swimenv COMMAND --help` for a command's options.",
    )
    from swimenv import __version__

    parser.add_argument("--version", action="version", version=f"swimenv {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, modname in COMMANDS.items():
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP,
                           formatter_class=_DefaultsFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


class UserError(Exception):
    """An error the user can fix; printed as one line, exit code 2."""


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except (UserError, ValueError, OSError) as exc:  # OSError: missing, unreadable or unwritable paths
        print(f"swimenv {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"swimenv {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
