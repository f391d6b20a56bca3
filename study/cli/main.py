# PYTHON_ARGCOMPLETE_OK
"""The ``gearsweep`` command line: the parser and the dispatch."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Sequence

from gearsweep.errors import InputError
from gearsweep.study.cli import faults

#: The subcommands in the order ``gearsweep --help`` lists them: each module registers its
#: parser with ``add_parser(sub)`` and runs with ``run(args)`` (lazy imports inside ``run``).
#: They are imported by :func:`build_parser`, inside :func:`main`'s handling of Ctrl-C.
COMMANDS = (
    "init",
    "examples",
    "simulate",
    "plot",
    "keys",
    "run",
    "status",
    "report",
    "bench",
    "sensitivity",
    "compare",
    "export",
    "basins",
    "continuation",
    "refine",
    "converge",
)


#: What stays after Ctrl-C, by the commands that keep work (``report`` writes to a staging
#: folder that is removed: the old report stays as it was).
RESUMABLE = {
    "run": "; complete parts stay",
    "refine": "; complete parts stay",
    "converge": "; complete parts stay",
    "report": "; the earlier report, if any, is unchanged",
}


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``gearsweep``."""
    import gearsweep

    parser = argparse.ArgumentParser(
        prog="gearsweep",
        description="Helical gear pair with fractal (W-M) backlash: Warp ensemble simulations.",
    )
    parser.add_argument("--version", action="version", version=f"gearsweep {gearsweep.__version__}")
    _verbosity_flags(parser, 0)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"gearsweep.study.cli.{name}").add_parser(sub)
    return parser


def _verbosity_flags(parser: argparse.ArgumentParser, default) -> None:
    """``-q`` / ``-v`` (before or after the subcommand)."""
    parser.add_argument(
        "-q", "--quiet", action="store_true", default=default, help="results and errors only"
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=default, help="more detail (repeatable)"
    )


def _complete(parser: argparse.ArgumentParser) -> None:
    """Shell completion (docs/study.md) where the optional ``argcomplete`` is installed and the
    shell asks (``_ARGCOMPLETE`` set): it answers and exits; otherwise nothing is imported."""
    if "_ARGCOMPLETE" not in os.environ:
        return
    try:
        import argcomplete
    except ImportError:
        return
    argcomplete.autocomplete(parser)


def _subparsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return [p for a in actions for p in dict.fromkeys(a.choices.values())]


def unknown_command(argv: Sequence[str], commands: Sequence[str]) -> str | None:
    """The error line for a mistyped command (``gearsweep rn`` -> did you mean 'run'?), None
    where the first word is a command (or there is none: argparse answers)."""
    from gearsweep.study import console

    word = next((a for a in argv if not a.startswith("-")), None)
    if word is None or word in commands:
        return None
    hint = console.did_you_mean(word, commands)
    return f"unknown command {word!r}{hint}: allowed {', '.join(commands)} (gearsweep --help)"


def _quiet_pipe() -> int:
    """The reader of stdout went away (``gearsweep keys | head -1``): no message, and stdout
    pointed at /dev/null so that the exit's flush cannot fail again; 128 + SIGPIPE."""
    with contextlib.suppress(OSError, ValueError):  # a captured stdout has no descriptor
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return faults.EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for bad input). Called as the process itself
    (``argv`` None), a Ctrl-C after the command has returned (while the process shuts down,
    e.g. a second one after a run stopped) no longer changes its exit code."""
    code = _dispatch(argv)
    if argv is None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


def _dispatch(argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and run the command: every error is one line and an exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    before = None
    try:  # from the start: Ctrl-C while the commands load is one line too
        from gearsweep.study import console

        before = console.VERBOSITY  # restored at the end: main() called in-process leaves none
        parser = build_parser()
        subparsers = _subparsers(parser)
        for choice in subparsers:
            _verbosity_flags(choice, argparse.SUPPRESS)
        _complete(parser)
        wrong = unknown_command(argv, [p.prog.split()[-1] for p in subparsers])
        if wrong:
            parser.print_usage(sys.stderr)
            print(f"gearsweep: error: {wrong}", file=sys.stderr)
            return faults.EXIT_INPUT
        args = parser.parse_args(argv)  # --help and --version print here
        console.set_verbosity(getattr(args, "quiet", False), getattr(args, "verbose", 0))
        code = args.func(args)
        sys.stdout.flush()  # a closed pipe fails here, inside the handlers, not at exit
        return code
    except BrokenPipeError:
        return _quiet_pipe()
    except InputError as err:
        print(f"gearsweep: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        kept = RESUMABLE.get(next((a for a in argv if not a.startswith("-")), ""), "")
        print(f"gearsweep: interrupted (Ctrl-C){kept}", file=sys.stderr)
        return faults.EXIT_INTERRUPTED
    except OSError as err:
        print(f"gearsweep: error: {faults.os_error_line(err)}", file=sys.stderr)
        return faults.EXIT_IO
    except Exception as err:  # never a traceback: one line, exit 1 (GEARSWEEP_TRACEBACK=1 shows it)
        if os.environ.get("GEARSWEEP_TRACEBACK"):
            raise
        print(f"gearsweep: error: {faults.unexpected_line(err)}", file=sys.stderr)
        return faults.EXIT_INTERNAL
    finally:
        if before is not None:
            console.VERBOSITY = before


if __name__ == "__main__":
    sys.exit(main())
