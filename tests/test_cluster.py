"""``--dask`` addresses (:mod:`relume.cluster`): what is not a Dask scheduler is one error line, soon.

A peer that accepts the connection but is not a scheduler (an HTTP server, a service that sends
nothing, one that sends garbage) must not hang the command or allocate what its first bytes claim
(issue 30, items 6-7). The servers are tiny threads on the loopback; the time bounds are hang
guards only (the rule is :data:`relume.cluster.CONNECT_TIMEOUT_S`).
"""

from __future__ import annotations

import socket
import threading

import pytest
from typer.testing import CliRunner

from relume.cli import app
from relume.cluster import CONNECT_TIMEOUT_S, dask_client, parse_dask_spec
from relume.errors import InputError

distributed = pytest.importorskip("distributed")

#: Far above CONNECT_TIMEOUT_S but far below the minute the bug took: only a hang fails it.
HANG_GUARD_S = CONNECT_TIMEOUT_S + 20


class FakePeer:
    """A loopback TCP server that accepts and answers each connection with ``reply`` (None: says nothing)."""

    def __init__(self, reply: bytes | None):
        self.reply = reply
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.closing = threading.Event()
        self.conns: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self):
        self.sock.settimeout(0.2)
        while not self.closing.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.reply is not None:
                conn.sendall(self.reply)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.closing.set()
        self.thread.join()
        for conn in self.conns:
            conn.close()
        self.sock.close()


def error_of(call):
    """The exception ``call()`` raises, run in a thread so that a hang fails the test (after HANG_GUARD_S)."""
    ended, box = threading.Event(), []

    def target():
        try:
            call()
            box.append(None)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            box.append(exc)
        ended.set()

    threading.Thread(target=target, daemon=True).start()
    assert ended.wait(HANG_GUARD_S), f"still connecting after {HANG_GUARD_S} s"
    return box[0]


HTTP_REPLY = b"HTTP/1.1 200 OK\r\nContent-Type: text/html\r\nContent-Length: 5\r\n\r\nhello"
#: 16 bytes whose first 8 claim 3.07 EiB (the length the HTTP reply's first bytes claim too).
RANDOM_REPLY = bytes.fromhex("4854545032303020" "9f3a0c11d2e47b55")
#: A plausible length, then frames that are not a handshake.
FRAMED_REPLY = (24).to_bytes(8, "little") + (1).to_bytes(8, "little") + (8).to_bytes(8, "little") + b"notmsgpk"


@pytest.mark.parametrize("reply", [None, HTTP_REPLY, RANDOM_REPLY, FRAMED_REPLY],
                         ids=["silent", "http", "random", "framed-garbage"])
def test_a_peer_that_is_not_a_scheduler_is_one_input_error_soon(reply):
    with FakePeer(reply) as peer:
        error = error_of(lambda: dask_client(peer.address).__enter__())
    assert isinstance(error, InputError), repr(error)
    message = str(error)
    assert "is not a Dask scheduler" in message, message
    assert "\n" not in message and peer.address in message and "--dask" in message


def test_cli_render_on_an_http_server_is_one_line(make_stored_model, tmp_path):
    _, path = make_stored_model(3)
    with FakePeer(HTTP_REPLY) as peer:
        r = CliRunner().invoke(app, ["render", str(path), "--light", "0.5,0.5", "--dask", peer.address,
                                     "-o", str(tmp_path / "x.png")])
    assert r.exit_code == 2, (r.output, r.exception)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relume: error:") and "not a Dask scheduler" in lines[0], lines
    assert not (tmp_path / "x.png").exists()


def test_a_real_scheduler_still_connects():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None, processes=False,
                                  protocol="tcp", host="127.0.0.1") as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        with dask_client(cluster.scheduler_address) as client:
            assert client.submit(sum, [1, 2]).result(timeout=30) == 3


@pytest.mark.parametrize("spec", ["tcp://h:abc", "tcp://h:0", "tcp://h:65536", "tcp://h:", "tcp://:8786",
                                  "tcp://h:-1", "tcp://h:8786/x"])
def test_a_dask_address_needs_a_host_and_a_port_in_1_65535(spec):
    with pytest.raises(InputError, match="--dask") as err:
        parse_dask_spec(spec)
    assert "port" in str(err.value) or "HOST:PORT" in str(err.value)


def test_a_bracketed_ipv6_address_is_accepted():
    assert parse_dask_spec("tcp://[::1]:8786") == ("remote", "tcp://[::1]:8786")
