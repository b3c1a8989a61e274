"""Sizes as a user writes them: ``WIDTHxHEIGHT`` (docs/architecture.md, "CLI conventions": width first).

The one parser of ``"WxH"`` text, for image sizes, light grids and projector resolutions alike
(``relume scene --size/--lights``, the ``scene:`` rig options, ``relume capture init``).
"""

from __future__ import annotations

from .errors import require


def parse_size(text: str, name: str = "size", *, example: str = "32x32") -> tuple[int, int]:
    """``"WxH"`` (either case of x) -> ``(W, H)``, both integers >= 1.

    Parameters
    ----------
    text : str
    name : str
        The input's name in the error message (``"--image"``, ``"rig 'scene:shadow': lights"``).
    example : str, keyword-only
        A valid value shown in the error message.

    Raises
    ------
    InputError
        ``"{name} must be WIDTHxHEIGHT with positive integers (e.g. {example}), got {text!r}"``.
    """
    parts = str(text).lower().split("x")
    ok = len(parts) == 2 and all(p.strip().isdigit() and int(p) >= 1 for p in parts)
    require(ok, f"{name} must be WIDTHxHEIGHT with positive integers (e.g. {example}), got {text!r}")
    return int(parts[0]), int(parts[1])
