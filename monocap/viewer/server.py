"""The viewer's local web server: stdlib `http.server`, threaded, bound to the loopback interface only.

Routes (all GET): ``/`` the page; ``/static/<file>`` the page's scripts (only files shipped in ``static/``);
``/api/files.json`` the headers of every file (`PackedMotion.header` plus ``id``); ``/api/<id>/positions.bin`` and
``/api/<id>/values.bin`` the float32 blobs (see `monocap.viewer.data`). Nothing is read from disk per request
except the static files; nothing is written.
"""

from __future__ import annotations

import contextlib
import errno
import json
import socket
import sys
import threading
from collections.abc import Callable, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path

from ..errors import MonocapError
from .data import PackedMotion

HOST = "127.0.0.1"
DEFAULT_PORT = 8765
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    ".md": "text/plain; charset=utf-8",
    "": "text/plain; charset=utf-8",
}


def _static_files() -> dict[str, Path]:
    """Every shipped static file by its URL path below ``/static/`` (e.g. ``three/three.module.js``)."""
    root = Path(str(resources.files("monocap.viewer") / "static"))
    return {p.relative_to(root).as_posix(): p for p in root.rglob("*") if p.is_file()}


def free_port() -> int:
    """A TCP port on the loopback interface that is free right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = sys.platform != "win32"  # on Windows SO_REUSEADDR would let us steal a port in use
    allow_reuse_port = False


def _handler(files: Sequence[PackedMotion]) -> type[BaseHTTPRequestHandler]:
    static = _static_files()
    listing = json.dumps([{"id": i, **f.header} for i, f in enumerate(files)]).encode()
    blobs = {f"/api/{i}/{kind}.bin": getattr(f, kind) for i, f in enumerate(files) for kind in ("positions", "values")}

    class Handler(BaseHTTPRequestHandler):
        server_version = "monocap-view"
        protocol_version = "HTTP/1.1"  # keep-alive: the page fetches several files

        def do_GET(self) -> None:
            path = self.path.split("?", 1)[0]
            if path in ("/", "/index.html"):
                self._send(static["index.html"].read_bytes(), _TYPES[".html"])
            elif path == "/api/files.json":
                self._send(listing, "application/json")
            elif path in blobs:
                self._send(blobs[path], "application/octet-stream")
            elif path.startswith("/static/") and path[len("/static/") :] in static:
                file = static[path[len("/static/") :]]
                self._send(file.read_bytes(), _TYPES.get(file.suffix, "application/octet-stream"))
            else:
                self.send_error(404, "not found")

        def _send(self, body: bytes, content_type: str) -> None:
            self.send_response(200)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            with contextlib.suppress(BrokenPipeError, ConnectionResetError):  # the page went away mid-transfer
                self.wfile.write(body)

        def log_message(self, format: str, *args: object) -> None:
            pass

    return Handler


def make_server(files: Sequence[PackedMotion], port: int = DEFAULT_PORT) -> ThreadingHTTPServer:
    """A server for ``files`` bound to 127.0.0.1:``port`` (0 picks a free port), not yet serving.

    Raises MonocapError, naming a free port, when ``port`` is in use.
    """
    if not 0 <= port <= 65535:
        raise MonocapError(f"--port {port} is not a TCP port; use 1-65535, or 0 to pick a free one")
    try:
        return _Server((HOST, port), _handler(files))
    except OSError as exc:
        if exc.errno in (errno.EADDRINUSE, errno.EACCES):
            why = "is in use" if exc.errno == errno.EADDRINUSE else "is not allowed for this user"
            raise MonocapError(
                f"port {port} on {HOST} {why}; try --port {free_port()} (free now) or --port 0 to pick one"
            ) from None
        raise


def url_of(server: ThreadingHTTPServer) -> str:
    """The page's URL, e.g. ``http://127.0.0.1:8765/``."""
    return f"http://{HOST}:{server.server_address[1]}/"


def serve_in_background(files: Sequence[PackedMotion], port: int = 0) -> tuple[str, Callable[[], None]]:
    """Start serving ``files`` in a daemon thread; returns ``(url, stop)`` where ``stop()`` shuts the server down."""
    server = make_server(files, port)
    thread = threading.Thread(target=server.serve_forever, name="monocap-view", daemon=True)
    thread.start()

    def stop() -> None:
        server.shutdown()
        server.server_close()
        thread.join()

    return url_of(server), stop
