"""The one error type a user can cause.

Every mistake a user can make (a bad argument, a missing or foreign file, NaN in the data, an
index out of range) raises :class:`InputError`, a ``ValueError`` whose message names the input and
the rule it broke, then the value: ``"samples must be >= 1 and < n_lights=256, got 300"``.
The CLI prints that message on one line of stderr and exits with code 2.
"""

from __future__ import annotations

#: The largest seed: seeds are unsigned 32-bit integers, as a capture session stores them and as
#: the sampler of the virtual rig takes them (Mitsuba's ``seed``), so every command takes the same.
MAX_SEED = 2**32 - 1


class InputError(ValueError):
    """A user-caused error: the message names the input, the rule, then the value."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InputError(message)


def check_int(value, name: str, lo: int, hi: int) -> int:
    """``value`` as an int, or :class:`InputError` unless it is an integer in ``[lo, hi]``.

    ``bool`` is refused; a float is accepted only when integral (``1e3``).
    """
    ok = not isinstance(value, bool)
    if ok and isinstance(value, float):
        ok = value.is_integer()
    try:
        v = int(value) if ok else None
    except (TypeError, ValueError, OverflowError):
        v = None
    require(v is not None and lo <= v <= hi, f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return v


def check_seed(seed, name: str = "--seed", *, count: int = 1) -> int:
    """``seed`` as an int, or :class:`InputError` unless ``seed .. seed + count - 1`` lie in ``[0, MAX_SEED]``.

    ``count`` is the number of consecutive seeds used (trials ``seed, seed + 1, ...``).
    """
    s = check_int(seed, name, 0, MAX_SEED)
    require(s + int(count) - 1 <= MAX_SEED,
            f"{name} must leave room for {count} consecutive seeds (seed + {count - 1} <= {MAX_SEED}), got {seed}")
    return s
