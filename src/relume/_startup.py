"""Ctrl-C while the ``relume`` command is still importing: one line and exit 130, as once it runs.

The command's imports (numpy, scipy, typer, the command modules) take most of a second before
:func:`relume.cli.main` installs its SIGINT handler; a Ctrl-C then would be a KeyboardInterrupt
traceback from the import machinery. :func:`guard_cli_imports`, run when this module is imported
(the first thing ``relume`` imports), installs :func:`interrupted_while_importing` instead, but only in the ``relume`` command's
own process (the console script or ``python -m relume.cli``): a program that imports relume as a
library keeps its KeyboardInterrupt. ``main`` replaces the handler with its own.

Imports nothing of relume (this module runs before the rest of the package is imported).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

#: Exit status of a Ctrl-C (as :data:`relume.cli.output.EXIT_INTERRUPTED`).
EXIT_INTERRUPTED = 130


def is_cli_process() -> bool:
    """Whether this process runs the ``relume`` command: ``python [options] -m relume.cli`` or the console script."""
    argv = list(getattr(sys, "orig_argv", []))
    for i, arg in enumerate(argv[1:], start=1):
        if arg == "-mrelume.cli" or (arg == "-m" and argv[i + 1:i + 2] == ["relume.cli"]):
            return True
    script = sys.argv[0] if sys.argv else ""
    return os.path.basename(script).removesuffix(".exe") == "relume"


def interrupted_while_importing(signum, frame) -> None:
    """SIGINT before ``main`` took over: ``relume: interrupted`` on stderr, exit 130 (nothing was written yet)."""
    try:
        sys.stderr.write("relume: interrupted\n")
        sys.stderr.flush()
    finally:
        raise SystemExit(EXIT_INTERRUPTED)


def guard_cli_imports() -> None:
    """In the ``relume`` command's process, Ctrl-C during the imports is :func:`interrupted_while_importing`.

    Only where SIGINT has Python's default handler (not ignored, not a host program's own) and
    on the main thread (where handlers can be set).
    """
    if (is_cli_process() and threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        signal.signal(signal.SIGINT, interrupted_while_importing)


guard_cli_imports()
