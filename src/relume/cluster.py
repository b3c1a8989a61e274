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
    host, port = _host_port(s)
    require(host != "" and port.isdigit() and 1 <= int(port) <= 65535,
            f"--dask tcp://HOST:PORT needs a host and a port in [1, 65535], got {spec!r}")
    return "remote", s


def _host_port(address: str) -> tuple[str, str]:
    """``"tcp://HOST:PORT"`` -> ``("HOST", "PORT")`` (an IPv6 host without its brackets)."""
    host, _, port = address.split("://", 1)[1].rpartition(":")
    return host.removeprefix("[").removesuffix("]"), port


#: The most bytes a scheduler's first message (its comm handshake, about 60 bytes) may claim.
MAX_HANDSHAKE_BYTES = 1 << 20


def _recv_exactly(sock, count: int, deadline: float) -> bytes:
    """``count`` bytes from ``sock`` before the ``time.monotonic()`` ``deadline``, else ``TimeoutError``/``EOFError``."""
    import time

    data = bytearray()
    while len(data) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(count - len(data))
        if not chunk:
            raise EOFError
        data += chunk
    return bytes(data)


def _handshake_problem(message: bytes) -> str | None:
    """Why ``message`` (a first message, its length prefix removed) is not a scheduler's handshake, or None.

    distributed's TCP comm sends ``n_frames`` and each frame's length (little-endian uint64) then the
    frames; a handshake is one msgpack map with ``python`` and ``pickle-protocol`` keys.
    """
    import struct

    if len(message) < 16:
        return "its first message is too short"
    (n_frames,) = struct.unpack_from("<Q", message)
    if not 1 <= n_frames <= (len(message) - 8) // 8:
        return "its first message's frames are malformed"
    lengths = struct.unpack_from(f"<{n_frames}Q", message, 8)
    if 8 * (1 + n_frames) + sum(lengths) != len(message):
        return "its first message's frames are malformed"
    header = message[8 * (1 + n_frames):]
    if not (b"python" in header and b"pickle-protocol" in header):
        return "its first message is not a comm handshake"
    return None


def _probe_scheduler(address: str) -> None:
    """Refuse a ``tcp://`` peer that is not a Dask scheduler, within :data:`CONNECT_TIMEOUT_S` seconds.

    A scheduler sends its comm handshake as soon as it accepts a connection; distributed's client
    waits for it without a timeout, and allocates what its first 8 bytes claim. So this reads that
    message with a raw socket first (an HTTP server, a silent service, garbage: one error line).

    Raises
    ------
    InputError
        If nothing listens, or the peer sends nothing, too much or not a handshake in time.
    """
    import socket
    import struct
    import time

    host, port = _host_port(address)
    deadline = time.monotonic() + CONNECT_TIMEOUT_S
    try:
        sock = socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S)
    except OSError as exc:
        raise InputError(f"--dask scheduler {address!r} could not be reached within {CONNECT_TIMEOUT_S} s "
                         f"({type(exc).__name__})") from None
    with sock:
        try:
            (size,) = struct.unpack("<Q", _recv_exactly(sock, 8, deadline))
            problem = (f"its first message claims {size} bytes (a handshake is under {MAX_HANDSHAKE_BYTES})"
                       if size > MAX_HANDSHAKE_BYTES else _handshake_problem(_recv_exactly(sock, size, deadline)))
        except TimeoutError:
            problem = f"it sent no comm handshake within {CONNECT_TIMEOUT_S} s"
        except (EOFError, OSError):
            problem = "it closed the connection before its comm handshake"
    require(problem is None, f"--dask scheduler {address!r} is not a Dask scheduler: {problem}")


@contextlib.contextmanager
def dask_client(spec: str):
    """A ``distributed.Client`` for ``spec`` (:func:`parse_dask_spec`), closed (and its local cluster stopped) on exit.

    Raises
    ------
    InputError
        If the scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S` seconds, or a ``tcp://``
        peer is not a Dask scheduler (:func:`_probe_scheduler`).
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
    if arg.startswith("tcp://"):
        _probe_scheduler(arg)
    try:
        client = distributed.Client(arg, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--dask scheduler {arg!r} could not be reached within {CONNECT_TIMEOUT_S} s ({type(exc).__name__})") from None
    try:
        yield client
    finally:
        client.close()
