"""The ``relume`` command: thin commands over library functions (DESIGN.md, CLI conventions).

Data go to stdout (JSON with ``--json``), progress and logs to stderr. Every user error prints one
line on stderr and exits with code 2. Each area registers its commands from its own module
(``relume.commands.*``) so this file stays a table of contents.
"""

from __future__ import annotations

import json
import math
import sys


import typer

from .errors import InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Capture light transport from a few hundred images and relight it (kernel Nyström).")


def fail(message: str) -> None:
    """Print one error line on stderr and exit with code 2."""
    typer.echo(f"relume: error: {message}", err=True)
    raise typer.Exit(2)


def _clean(x):
    """JSON cannot hold NaN or Inf: write them as null."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def print_json(obj) -> None:
    sys.stdout.write(json.dumps(_clean(obj)) + "\n")


@app.command()
def demo(
    out: str = typer.Option("demo", "--out", help="Folder for the demo's outputs."),
):
    """The main job on the built-in scene: ground truth, simulated capture, error table, images."""
    from .demo import run_demo

    try:
        run_demo(out)
    except InputError as exc:
        fail(str(exc))


def _register_optional_commands() -> None:
    """Commands of other areas, each in ``relume.commands.<area>`` exposing ``register(app)``."""
    import importlib
    import pkgutil

    from . import commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(app)


_register_optional_commands()


def main() -> None:
    """Entry point of the ``relume`` script."""
    try:
        app()
    except InputError as exc:  # raised outside a command's own handler
        typer.echo(f"relume: error: {exc}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
