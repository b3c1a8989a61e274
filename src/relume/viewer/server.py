"""``relume view``: the viewer served from this machine (standard library ``http.server``).

The server answers only a fixed table of paths: the page's files (``static/``), ``/model/manifest.json``
and the packed factors ``/model/*.bin`` (held in memory, sent in chunks), and ``/favicon.ico``.
Any other path, ``..`` or an encoded one included, is a 404: nothing outside the model and the
page's assets can be read. It binds 127.0.0.1 unless another host is asked for explicitly.
"""

from __future__ import annotations

import errno
import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from ..errors import InputError, require
from ..io.jsonable import jsonable
from .export import STATIC_FILES, static_dir

#: The host the viewer binds by default: this machine only.
LOCAL_HOST = "127.0.0.1"
#: Hosts that are this machine (accepted without ``--host``).
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")

#: Bytes per write when sending a factor file (the page's progress bar moves per chunk).
SEND_CHUNK = 1 << 20

_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
          ".svg": "image/svg+xml", ".json": "application/json", ".bin": "application/octet-stream"}


def check_host(host: str, *, explicit: bool) -> str:
    """The host to bind: 127.0.0.1, or another only when asked for with ``--host``.

    Raises
    ------
    InputError
        For a non-local host without ``explicit``.
    """
    require(explicit or host in LOCAL_HOSTS,
            f"--host must be given explicitly to serve beyond this machine (the viewer binds {LOCAL_HOST}), got {host!r}")
    return host


def routes(packed) -> dict:
    """URL path -> (content type, bytes or a callable giving them): everything the server may send."""
    src = static_dir()
    table = {}
    for name in STATIC_FILES:
        data = (src / name).read_bytes()
        table["/" + name] = (_TYPES[name[name.rfind("."):]], data)
    table["/"] = table["/index.html"]
    table["/favicon.ico"] = table["/favicon.svg"]
    table["/model/manifest.json"] = (_TYPES[".json"], json.dumps(jsonable(packed.manifest)).encode())
    for name in packed.arrays:
        table["/model/" + name] = (_TYPES[".bin"], (lambda name=name: packed.file_bytes(name)))
    return table


class _Handler(BaseHTTPRequestHandler):
    server_version = "relume-view"
    table: dict = {}
    cache: dict = {}
    lock = threading.Lock()

    def log_message(self, format, *args):  # noqa: A002 - quiet: the terminal shows the URL only
        pass

    def _body(self, path):
        kind, data = self.table[path]
        if callable(data):
            with self.lock:
                if path not in self.cache:
                    self.cache[path] = data()
                data = self.cache[path]
        return kind, data

    def _send_head(self, path: str) -> bytes | None:
        """The status line and headers for ``path`` (a 404 for anything outside the table); its body or None."""
        if path not in self.table:
            self.send_error(HTTPStatus.NOT_FOUND, "not part of this viewer")
            return None
        kind, data = self._body(path)
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        return data

    def do_GET(self):  # noqa: N802 - http.server's name
        data = self._send_head(self.path.split("?", 1)[0].split("#", 1)[0])
        if data is None:
            return
        view = memoryview(data)
        try:
            for a in range(0, len(view), SEND_CHUNK):
                self.wfile.write(view[a : a + SEND_CHUNK])
        except (BrokenPipeError, ConnectionResetError):
            pass

    def do_HEAD(self):  # noqa: N802
        self._send_head(self.path.split("?", 1)[0].split("#", 1)[0])


def make_server(packed, *, host: str = LOCAL_HOST, port: int = 8765, explicit_host: bool = False) -> ThreadingHTTPServer:
    """A server for a packed model (not yet serving: call ``serve_forever``).

    Parameters
    ----------
    packed : PackedModel or None
        None: bound but serving nothing until :func:`attach` (so a port in use is found before the model loads).
    host : str, keyword-only
    port : int, keyword-only
        0 picks a free port (``server.server_address[1]``).
    explicit_host : bool, keyword-only
        Whether ``host`` was asked for (``--host``): required for a non-local host.

    Raises
    ------
    InputError
        A non-local host without ``explicit_host``, a port out of range or in use.
    """
    check_host(host, explicit=explicit_host)
    require(0 <= int(port) <= 65535, f"--port must be in [0, 65535], got {port}")
    handler = type("Handler", (_Handler,), {"table": {}, "cache": {}, "lock": threading.Lock()})
    try:
        server = ThreadingHTTPServer((host, int(port)), handler)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise InputError(f"--port {port} must be free, it is in use on {host} (choose another with --port)") from None
        raise InputError(f"--host {host!r} must be an address of this machine that can be bound, could not bind it ({exc.strerror})") from None
    server.daemon_threads = True
    if packed is not None:
        attach(server, packed)
    return server


def attach(server, packed) -> None:
    """Serve ``packed`` from a server made before the model was loaded (the port is checked first)."""
    server.RequestHandlerClass.table = routes(packed)


def url_of(server) -> str:
    host, port = server.server_address[:2]
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/"
