"""A rig spec's text: ``NAME,key=value,...`` options and ``dataset:PATH[,noise=S,...]``.

Parsing only (no rig opened), so that what records a rig (a checkpoint's identity) reads a spec
as :mod:`relume.capture.rigs.registry` opens it.
"""

from __future__ import annotations

import re

from ...errors import require


def parse_options(text: str, spec: str, allowed: tuple[str, ...]) -> tuple[str, dict[str, str]]:
    """``"NAME,key=value,..."`` -> ``("NAME", {"key": "value"})``, keys checked against ``allowed``."""
    name, *parts = text.split(",")
    options: dict[str, str] = {}
    for part in parts:
        key, eq, value = part.partition("=")
        require(bool(eq) and key.strip() in allowed and value.strip() != "",
                f"rig {spec!r}: options must be key=value with key one of {', '.join(allowed)}, got {part!r}")
        options[key.strip()] = value.strip()
    return name.strip(), options


#: Options of ``dataset:PATH``: ``noise=S``, every image with fresh additive Gaussian noise of
#: ``S x RMS(T)`` (a camera at a fixed exposure, :class:`~relume.capture.rigs.matrix.NoisyRig`),
#: and ``noise_seed=N``, its draws' seed.
DATASET_OPTIONS = ("noise", "noise_seed")


def split_dataset_spec(text: str, spec: str) -> tuple[str, dict]:
    """``PATH[,noise=S[,noise_seed=N]]`` (what follows ``dataset:``) as ``(path, options)``: options
    only where the text ends in them (a path may hold commas)."""
    match = re.search(r",(?:%s)=" % "|".join(DATASET_OPTIONS), text)
    if match is None:
        return text, {}
    return text[:match.start()], parse_options("x" + text[match.start():], spec, DATASET_OPTIONS)[1]
