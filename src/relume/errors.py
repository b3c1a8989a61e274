"""The one error type a user can cause.

Every mistake a user can make (a bad argument, a missing or foreign file, NaN in the data, an
index out of range) raises :class:`InputError`, a ``ValueError`` whose message names the input and
the rule it broke, then the value: ``"samples must be >= 1 and < n_lights=256, got 300"``.
The CLI prints that message on one line of stderr and exits with code 2.
"""

from __future__ import annotations


class InputError(ValueError):
    """A user-caused error: the message names the input, the rule, then the value."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InputError(message)
