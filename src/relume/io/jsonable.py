"""Values as JSON can hold them: the one sanitiser for every JSON relume writes.

Used by the command line's ``--json`` output (:func:`relume.cli.output.print_json`), the model
store's attributes (:mod:`relume.io.models`) and the validation report's ``results.json``
(:mod:`relume.evaluation.report`).
"""

from __future__ import annotations

import math

import numpy as np


def jsonable(x):
    """``x`` with every value JSON can hold: NaN and ±Inf as null, NumPy scalars and arrays as
    Python numbers and lists, tuples as lists, dataclasses as dicts of their fields.

    Dict keys that JSON cannot hold (anything but str, int, float, bool, None) become strings.
    """
    if isinstance(x, dict):
        return {_key(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "__dataclass_fields__") and not isinstance(x, type):
        return jsonable({k: getattr(x, k) for k in x.__dataclass_fields__})
    return x


def _key(k):
    k = k.item() if isinstance(k, np.generic) else k
    return k if k is None or isinstance(k, (str, int, float, bool)) else str(k)
