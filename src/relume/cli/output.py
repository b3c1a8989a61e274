"""What every command writes: data on stdout (JSON with ``--json``), one error line on stderr,
one line and exit 130 on Ctrl-C.

Shared by :mod:`relume.cli` and its per-area command modules (:mod:`relume.cli.commands`), which
import it rather than the package that registers them.
"""

from __future__ import annotations

import json
import sys

import typer

from ..io.jsonable import jsonable


#: Exit status of a command stopped by Ctrl-C (SIGINT): 128 + signal 2, as shells report it.
EXIT_INTERRUPTED = 130
#: Exit status of every user-caused error (docs/architecture.md, "CLI conventions"), usage errors included.
EXIT_USER_ERROR = 2


class _State:
    """What :func:`main` needs to know after a command ended: was SIGINT received, was it reported."""

    sigint = False
    reported = False


def interrupted(message: str = "") -> None:
    """Print the one line of a Ctrl-C (``relume: interrupted[; message]``) and exit with code 130."""
    _State.reported = True
    typer.echo("relume: interrupted" + (f"; {one_line(message)}" if message else ""), err=True)
    raise typer.Exit(EXIT_INTERRUPTED)


def one_line(message) -> str:
    """``message`` on one line: its lines joined with "; ", blank ones dropped."""
    return "; ".join(line.strip() for line in str(message).splitlines() if line.strip())


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` wraps a KeyboardInterrupt (Dr.Jit re-raises one from its callbacks as its own error)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt) or "KeyboardInterrupt" in str(exc):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` ends a command stopped by Ctrl-C: a KeyboardInterrupt, one wrapped by a library,
    or any exception raised after SIGINT arrived."""
    return isinstance(exc, KeyboardInterrupt) or _State.sigint or _caused_by_interrupt(exc)


def fail(message: str) -> None:
    """Print one error line on stderr and exit with code 2."""
    typer.echo(f"relume: error: {one_line(message)}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def print_json(obj) -> None:
    """``obj`` as one line of JSON on stdout (NaN and Inf as null: :func:`relume.io.jsonable.jsonable`)."""
    sys.stdout.write(json.dumps(jsonable(obj)) + "\n")
