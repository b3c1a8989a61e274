"""Importing Mitsuba with the right variant, once per process.

``llvm_ad_rgb`` (vectorised, JIT-compiled on the CPU) when libLLVM 19 is on the machine, else
``scalar_rgb``. Dr.Jit finds LLVM through ``DRJIT_LIBLLVM_PATH``; the machine's default LLVM 15
crashes it (``Cannot select: fminimum``, ECOSYSTEM.md), so the variable is set before the first
import when it is unset and the file exists. The choice is logged on stderr once.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .._optional import attempt_import

#: The LLVM that Mitsuba 3.9's llvm variants work with here (installed by ``make env``).
LIBLLVM_19 = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"
#: Variant used when LLVM 19 is found, and the fallback.
FAST_VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"

_chosen: str | None = None


def choose_variant() -> str:
    """The variant this process renders with (without importing Mitsuba)."""
    if os.environ.get("RELUME_MITSUBA_VARIANT"):
        return os.environ["RELUME_MITSUBA_VARIANT"]
    path = os.environ.get("DRJIT_LIBLLVM_PATH") or (LIBLLVM_19 if Path(LIBLLVM_19).exists() else "")
    return FAST_VARIANT if path and Path(path).exists() else FALLBACK_VARIANT


def mitsuba(*, quiet: bool = False):
    """Import ``mitsuba`` with the variant of :func:`choose_variant` set, and return the module.

    ``RELUME_MITSUBA_VARIANT`` overrides the choice (``scalar_rgb`` for comparisons).
    """
    global _chosen
    if "DRJIT_LIBLLVM_PATH" not in os.environ and Path(LIBLLVM_19).exists():
        os.environ["DRJIT_LIBLLVM_PATH"] = LIBLLVM_19
    mi = attempt_import("mitsuba")
    if _chosen is None:
        variant = choose_variant()
        try:
            mi.set_variant(variant)
        except (ImportError, AttributeError, RuntimeError) as exc:  # variant not compiled in / no LLVM
            print(f"relume: mitsuba variant {variant} unavailable ({exc}); using {FALLBACK_VARIANT}", file=sys.stderr)
            variant = FALLBACK_VARIANT
            mi.set_variant(variant)
        _chosen = variant
        if not quiet:
            if os.environ.get("RELUME_MITSUBA_VARIANT"):
                reason = "RELUME_MITSUBA_VARIANT"
            elif variant.startswith("llvm"):
                reason = f"libLLVM at {os.environ.get('DRJIT_LIBLLVM_PATH')}"
            else:
                reason = "no libLLVM 19"
            _banner.append(f"relume: mitsuba {mi.__version__} variant {variant} ({reason})")
    return mi


#: The line saying which variant renders, printed (once) by :func:`announce` before the first render.
_banner: list[str] = []


def announce() -> None:
    """Print the renderer's variant line on stderr once, just before the first render.

    Not on import: a scene file or option that turns out bad is then one error line, not two.
    """
    while _banner:
        print(_banner.pop(), file=sys.stderr)


def variant() -> str | None:
    """The variant set by :func:`mitsuba`, or None before the first render."""
    return _chosen
