"""CLI commands by area. Each module defines ``register(app)`` adding its commands to the
``relume`` Typer app (see :mod:`relume.cli`). Modules must import heavy dependencies lazily,
inside the commands.

May import: what :mod:`relume.cli` may, and :mod:`relume.cli.output`; not :mod:`relume.cli` itself
(it imports them to register them).
"""

#: Help of every command's ``--force`` (see :func:`relume.io.atomic.check_output`).
FORCE_HELP = "Replace an existing output that relume did not write (never ., /, the home folder, a parent of the working folder or an input)."
