"""A capture session as a :class:`~relume.capture.rigs.base.Rig` (``relume acquire --rig session:DIR``).

Asking it for anything the session has not captured is an error that says what to capture next;
``relume acquire --rig session:DIR`` replays the session's loop (same seed and batch: the same
lights and pixels) on its data.
"""

from __future__ import annotations

import numpy as np

from ...errors import require
from .base import OpenedRig
from .session import Session


class SessionRig:
    """The Rig protocol over what a session has captured: asking for anything else is an error
    that says what to capture next. ``relume acquire --rig session:DIR`` replays the session's loop
    (same seed and batch: the same lights and pixels) on its data."""

    def __init__(self, session: Session):
        self.session = session
        self.image_shape = session.image_shape
        self.light_shape = session.light_shape
        self._samples = None

    def _data(self):
        if self._samples is None:
            self._samples = self.session.samples()
            require(self._samples is not None, f"session {str(self.session.path)!r} has no complete batch yet")
        return self._samples

    def columns(self, lights):
        s = self._data()
        where = {int(j): k for k, j in enumerate(s.lights)}
        missing = [int(j) for j in lights if int(j) not in where]
        require(not missing, f"session {str(self.session.path)!r} has not captured light {missing[:3]}; run relume capture plan")
        H, W, C = self.image_shape
        idx = [where[int(j)] for j in lights]
        return np.ascontiguousarray(s.columns[:, idx].T.reshape(len(idx), H, W, C))

    def rows(self, pixels):
        s = self._data()
        where = {int(p): k for k, p in enumerate(s.pixels)}
        missing = [int(p) for p in pixels if int(p) not in where]
        require(not missing, f"session {str(self.session.path)!r} has not captured pixel {missing[:3]}; run relume capture plan")
        C = self.image_shape[2]
        out = np.stack([s.rows[where[int(p)] * C:(where[int(p)] + 1) * C] for p in pixels]) if len(pixels) else np.zeros((0, C, s.n))
        return out.reshape((len(pixels), C) + tuple(self.light_shape))


def open_session_rig(path: str, spec: str):
    """Open ``session:DIR`` for :func:`relume.capture.rigs.registry.open_rig`."""
    session = Session(path)
    return OpenedRig(rig=SessionRig(session), spec=spec, symmetric=False, light_positions=None, truth=None,
                     description={"session": session.config},
                     settings={"batch": session.batch, "seed": session.seed, "eps": session.eps})
