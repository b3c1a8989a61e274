"""CLI commands by area. Each module defines ``register(app)`` adding its commands to the
``relume`` Typer app (see :mod:`relume.cli`). Modules must import heavy dependencies lazily,
inside the commands."""
