"""The ``swimenv`` command line: one subcommand per module in :mod:`swimenv.commands`.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
Errors a user can fix (bad input, infeasible problems) print one line to stderr and exit 2, never a
traceback (:func:`main`); anything else is a bug: one line and exit 1 (``SWIMENV_TRACEBACK=1``
re-raises it).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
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


_NEGATIVE_NUMBER = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$|^-(?:inf|nan|infinity)$", re.IGNORECASE)


_GYM_SUFFIX = re.compile(r" was raised from the environment creator for \S+ with kwargs \(.*\)$", re.DOTALL)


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
        # argparse takes "-1e9" or "-inf" for an option (its pattern knows only -1 and -1.5): then
        # `--speed -1e9` said "expected one argument"; these parse as the negative numbers they are
        p._negative_number_matcher = _NEGATIVE_NUMBER
    return parser


class UserError(Exception):
    """An error the user can fix; printed as one line, exit code 2."""


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (a multi-line message is joined with "; ")."""
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    # gymnasium appends " was raised from the environment creator for ID with kwargs ({...})" to an
    # env's own error: the env's message names the argument already
    text = _GYM_SUFFIX.sub("", text)
    return "; ".join(ln.strip() for ln in text.splitlines() if ln.strip())


def _user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input: printed as one line, exit 2.

    ValueError / TypeError: a value or type the commands or the env refuse (they name the
    parameter and its range); OSError: missing, unreadable or unwritable paths; gymnasium's own
    errors (unknown ids, wrong versions) once gymnasium is imported.
    """
    errors: list[type[BaseException]] = [UserError, ValueError, TypeError, OSError]
    gym_error = sys.modules.get("gymnasium.error")
    if gym_error is not None:
        errors.append(gym_error.Error)
    return tuple(errors)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except _user_errors() as exc:
        print(f"swimenv {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"swimenv {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: one line and exit 1 (SWIMENV_TRACEBACK=1 shows it)
        if os.environ.get("SWIMENV_TRACEBACK"):
            raise
        print(f"swimenv {args.command}: internal error: {type(exc).__name__}: {one_line(exc)} (please report it; "
              "SWIMENV_TRACEBACK=1 shows the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
