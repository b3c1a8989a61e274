"""``python -m relume.cli``: the ``relume`` command."""

from . import main

main()
