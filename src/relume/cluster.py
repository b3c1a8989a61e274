"""Dask clusters by spec: ``local``, ``local:N`` or ``tcp://HOST:PORT`` (the ``--dask`` option).

A base module (like :mod:`relume.errors`): the virtual rig's ground truth (:mod:`relume.scenes`) and
relighting (:mod:`relume.lighting.distributed`) both start or reach clusters through it. dask and
distributed are imported lazily (the ``dask`` extra).
"""

from __future__ import annotations

import contextlib

from ._optional import attempt_import
from .errors import InputError, require


#: Seconds to wait for a remote scheduler before giving up with one error line.
CONNECT_TIMEOUT_S = 5


#: The interface a local cluster's scheduler, workers and dashboard listen on: the loopback only,
#: so that nothing on the network can submit work to (or read the dashboard of) a local run.
#: The port is any free one (``:0``), so that two runs (or a test cluster) never clash on 8787.
LOCAL_HOST = "127.0.0.1"


def parse_dask_spec(spec: str) -> tuple[str, int | str]:
    """``"local"``/``"local:N"`` -> ``("local", N)``; ``"tcp://HOST:PORT"`` -> ``("remote", address)``.

    Raises
    ------
    InputError
        For anything else, or N < 1.
    """
    s = str(spec).strip()
    if s == "local" or s.startswith("local:"):
        count = s.partition(":")[2] or "2"
        require(count.isdigit() and int(count) >= 1, f"--dask local:N needs N >= 1 workers, got {spec!r}")
        return "local", int(count)
    require(s.startswith(("tcp://", "tls://", "inproc://", "ucx://")) and ":" in s.split("://", 1)[1],
            f"--dask must be local, local:N or tcp://HOST:PORT, got {spec!r}")
    return "remote", s


@contextlib.contextmanager
def dask_client(spec: str):
    """A ``distributed.Client`` for ``spec`` (:func:`parse_dask_spec`), closed (and its local cluster stopped) on exit.

    Raises
    ------
    InputError
        If the scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S` seconds.
    """
    distributed = attempt_import("distributed")
    kind, arg = parse_dask_spec(spec)
    if kind == "local":
        cluster = distributed.LocalCluster(n_workers=arg, threads_per_worker=1, host=LOCAL_HOST,
                                           dashboard_address=f"{LOCAL_HOST}:0", processes=True, silence_logs=40)
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()
        return
    try:
        client = distributed.Client(arg, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--dask scheduler {arg!r} could not be reached within {CONNECT_TIMEOUT_S} s ({type(exc).__name__})") from None
    try:
        yield client
    finally:
        client.close()
