"""The viewer's HTTP server: stdlib ``ThreadingHTTPServer`` on 127.0.0.1, static page + JSON API.

Routes
------
``GET /``                             the page (``static/index.html``)
``GET /static/<file>``                the page's script and style sheet (package data)
``GET /api/info``                     task, split, coefficient names and bounds, ids, run overview
``GET /api/target?id=ID``             the ideal backbone, division points, TCP, reference optimum
``GET /api/shape?coeffs=C&target=ID`` model backbone, division points, TCP, MSE1, MSE2
``GET /api/run?target=ID[&trial=KEY]`` the target's trials and one trial's generations

Errors are JSON ``{"error": message}`` with status 400 (bad input, including a malformed request
target) or 404 (unknown route), and so are the protocol-level errors the stdlib server raises
itself (400 bad request line, 414 URI too long, 431 header fields too large, 501 unsupported
method, 505 unsupported HTTP version, HTTP/0.9 included): every reply carries the same
``Content-Security-Policy``, ``X-Content-Type-Options: nosniff`` and ``Cache-Control: no-store``
headers and a neutral ``Server: contirob-viewer`` (no Python version). A request line whose
method is not an HTTP token (``\x00\x01\x02 garbage``) is a 400, never taken for HTTP/0.9.

The server binds to the loopback address only and answers only requests for itself (a guard
against DNS rebinding): the ``Host`` header must name it (``127.0.0.1`` or ``localhost``, in any
case, with its port), and so must the authority of an absolute-form target
(``GET http://127.0.0.1:PORT/api/info``); a target naming another host
(``GET http://evil.example/api/info``) is refused with 403, one of another scheme or form with
400. The page loads nothing from outside and may not be framed (a CSP of ``'self'`` with
``frame-ancestors 'none'``).

A connection that sends nothing for ``timeout`` seconds (a half-sent request, an idle
keep-alive) is closed, and so is one whose request line and headers have not all arrived
``head_timeout`` seconds after the server began to wait for them (however steadily they drip
in); a client that goes away mid-request or mid-response is dropped quietly (no traceback on
stderr).
"""

from __future__ import annotations

import io
import json
import math
import re
import sys
import time
import traceback
import typing
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import TYPE_CHECKING
from urllib.parse import parse_qs, urlsplit

from contirob_gym.viewer._defaults import HOST
from contirob_gym.viewer.app import ViewerApp, parse_coeffs

if TYPE_CHECKING:
    import socket

#: Host names accepted for ``HOST``.
LOOPBACK_NAMES = ("127.0.0.1", "localhost")
#: Content types of the static files, by suffix.
CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
}
#: Nothing but the server itself may provide scripts, styles, images or data; no page may frame it.
CSP = (
    "default-src 'self'; img-src 'self' data:; object-src 'none'; base-uri 'none'; "
    "frame-ancestors 'none'"
)
#: The ``Server`` header (the stdlib's names the Python version).
SERVER_NAME = "contirob-viewer"
#: Seconds a connection may stay silent (mid-request, or idle between keep-alive requests).
REQUEST_TIMEOUT = 10.0
#: Seconds the request line and headers may take to arrive in all (a client dripping them in one
#: byte at a time never stays silent for ``REQUEST_TIMEOUT``).
HEAD_TIMEOUT = 10.0
#: Errors of a connection whose client went away or stopped reading: dropped without a traceback.
DISCONNECTS = (ConnectionError, TimeoutError)
#: An HTTP method: a token (RFC 9110 section 5.6.2).
_TOKEN = re.compile(r"^[!#$%&'*+.^_`|~0-9A-Za-z-]+$")

_STATIC_NAME = re.compile(r"^[a-z0-9_-]+\.(html|js|css)$")


def static_files() -> dict[str, bytes]:
    """The page's files (package data ``contirob_gym/viewer/static/*``), by name."""
    root = resources.files("contirob_gym.viewer") / "static"
    return {p.name: p.read_bytes() for p in root.iterdir() if _STATIC_NAME.match(p.name)}


class ViewerServer(ThreadingHTTPServer):
    """A threading HTTP server holding the :class:`ViewerApp` and the page's files."""

    daemon_threads = True

    def __init__(
        self,
        app: ViewerApp,
        port: int,
        verbose: bool = False,
        timeout: float = REQUEST_TIMEOUT,
        head_timeout: float = HEAD_TIMEOUT,
    ) -> None:
        self.app = app
        self.verbose = verbose
        #: Socket timeout of each connection (seconds), see :data:`REQUEST_TIMEOUT`.
        self.request_timeout = float(timeout)
        #: Deadline of each request's line and headers (seconds), see :data:`HEAD_TIMEOUT`.
        self.head_timeout = float(head_timeout)
        self.files = static_files()
        app.warm_up()
        super().__init__((HOST, port), ViewerHandler)

    def handle_error(
        self, request: socket.socket | tuple[bytes, socket.socket], client_address: tuple[str, int]
    ) -> None:
        """Drop a vanished client quietly (logged with ``verbose``); print anything else."""
        exc = sys.exc_info()[1]
        if isinstance(exc, DISCONNECTS):
            if self.verbose:
                print(f"{client_address[0]}:{client_address[1]}: connection dropped "
                      f"({type(exc).__name__}: {exc})", file=sys.stderr)  # fmt: skip
            return
        super().handle_error(request, client_address)

    @property
    def port(self) -> int:
        """The bound port (useful after asking for port 0)."""
        return int(self.server_address[1])

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{HOST}:{self.port}/"


def make_server(
    app: ViewerApp,
    host: str = HOST,
    port: int = 0,
    verbose: bool = False,
    timeout: float = REQUEST_TIMEOUT,
    head_timeout: float = HEAD_TIMEOUT,
) -> ViewerServer:
    """Bind the viewer to ``127.0.0.1:port`` (``port=0``: a free port).

    ``timeout`` (seconds) closes a connection that stays silent that long mid-request or between
    keep-alive requests, or that stops reading a reply; ``head_timeout`` (seconds) closes one
    whose request line and headers have not all arrived that long after the server began to
    wait for them.

    Raises
    ------
    ValueError
        ``host`` is not the loopback address, ``port`` is not in ``[0, 65535]``, or ``timeout``
        or ``head_timeout`` is not a finite positive number.
    """
    if host not in LOOPBACK_NAMES:
        raise ValueError(
            f"host must be {HOST} (the viewer serves the local machine only), got {host!r}"
        )
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in [0, 65535] (0 = a free port), got {port!r}")
    for name, value in (("timeout", timeout), ("head_timeout", head_timeout)):
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not (math.isfinite(value) and value > 0)
        ):
            raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}")
    return ViewerServer(app, port, verbose, timeout, head_timeout)


class _DeadlineReader(io.RawIOBase):
    """The connection's raw input: each read waits at most the silence timeout, and while a
    request head is being read, no longer than what is left of its deadline."""

    def __init__(self, handler: ViewerHandler) -> None:
        self._handler = handler

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: typing.Any) -> int:
        handler = self._handler
        wait = handler.server.request_timeout
        if handler.head_deadline is not None:
            left = handler.head_deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(
                    f"request line and headers not received within "
                    f"{handler.server.head_timeout:g} s"
                )
            wait = min(wait, left)
        handler.connection.settimeout(wait)
        return handler.connection.recv_into(buffer)


class ViewerHandler(BaseHTTPRequestHandler):
    """Serves the page and the JSON API of :class:`ViewerServer` (HTTP/1.1 keep-alive)."""

    protocol_version = "HTTP/1.1"
    #: Headers and body go out as two writes; with Nagle's algorithm on, the second waits for
    #: the client's delayed ACK (~40 ms per request on Linux).
    disable_nagle_algorithm = True
    #: Socket timeout (seconds); each connection takes its server's ``request_timeout``.
    timeout = REQUEST_TIMEOUT
    server: ViewerServer

    #: Monotonic time by which the current request's line and headers must have arrived.
    head_deadline: float | None = None

    def setup(self) -> None:
        # typeshed declares timeout a ClassVar; StreamRequestHandler reads it off the instance
        self.timeout = self.server.request_timeout  # type: ignore[misc]
        super().setup()
        self.rfile = io.BufferedReader(_DeadlineReader(self))

    def handle_one_request(self) -> None:
        # the stdlib closes the connection on a TimeoutError while reading the head
        self.head_deadline = time.monotonic() + self.server.head_timeout
        try:
            super().handle_one_request()
        finally:
            self.head_deadline = None

    def version_string(self) -> str:
        return SERVER_NAME

    def log_message(self, format: str, *args: object) -> None:
        if self.server.verbose:
            super().log_message(format, *args)

    def parse_request(self) -> bool:
        # (typeshed lists neither raw_requestline nor a None command; the stdlib sets both)
        requestline = str(self.raw_requestline, "iso-8859-1").rstrip("\r\n")  # type: ignore[attr-defined]
        words = requestline.split()
        if words and not _TOKEN.match(words[0]):  # not a method: not HTTP at all
            self.command, self.requestline, self.request_version = None, requestline, "HTTP/1.0"  # type: ignore[assignment]
            self.send_error(HTTPStatus.BAD_REQUEST, f"bad request line {requestline!r}: the "
                            "method is not an HTTP token")  # fmt: skip
            return False
        if len(words) == 2:  # HTTP/0.9: its replies have no status line, no headers
            self.command, self.requestline, self.request_version = None, requestline, "HTTP/1.0"  # type: ignore[assignment]
            self.send_error(HTTPStatus.HTTP_VERSION_NOT_SUPPORTED, "HTTP/0.9 is not supported; "
                            "send an HTTP/1.0 or HTTP/1.1 request")  # fmt: skip
            return False
        ok = super().parse_request()
        if ok:  # the head is in: the body and the reply have the silence timeout only
            self.head_deadline = None
            self.connection.settimeout(self.server.request_timeout)
        return ok

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """A protocol-level error (from the stdlib server) as JSON with the usual headers.

        The status line carries the standard reason phrase only; ``message`` (which may quote the
        request) goes into the JSON body. The connection is closed afterwards.
        """
        self.log_error("code %d, message %s", code, message)
        if self.request_version == "HTTP/0.9":  # the request line was not understood
            self.request_version = "HTTP/1.0"  # so that the status line and headers are sent
        try:
            reason = HTTPStatus(code).phrase
        except ValueError:
            reason = "Error"
        self._error(code, message or reason, close=True)

    def _send(self, status: int, body: bytes, content_type: str, close: bool = False) -> None:
        self.send_response(status)
        if close:
            self.send_header("Connection", "close")
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("Content-Security-Policy", CSP)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj: object, status: int = HTTPStatus.OK, close: bool = False) -> None:
        body = json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
        self._send(status, body, "application/json", close)

    def _error(self, status: int, message: str, close: bool = False) -> None:
        self._json({"error": message}, status, close)

    def _is_self(self, authority: str) -> bool:
        """Whether ``host:port`` names this server (host names compared case-insensitively)."""
        return authority.lower() in {f"{name}:{self.server.port}" for name in LOOPBACK_NAMES}

    def _host_ok(self) -> bool:
        return self._is_self(self.headers.get("Host", ""))

    def do_HEAD(self) -> None:
        self.do_GET()

    def do_GET(self) -> None:
        if not self._host_ok():
            self._error(HTTPStatus.FORBIDDEN, f"Host header {self.headers.get('Host')!r} refused; "
                        f"open {self.server.url}")  # fmt: skip
            return
        if self.path.startswith("/"):  # origin form: a path (even "//host/x") and a query
            path, _, query_text = self.path.partition("?")
            path = path.partition("#")[0]
        else:  # absolute form: it must name this server, which the Host header named
            try:
                url = urlsplit(self.path)
                port = url.port
            except ValueError as exc:  # e.g. "http://[/x": an unclosed IPv6 bracket
                message = f"malformed request target {self.path!r} ({exc})"
                self._error(HTTPStatus.BAD_REQUEST, message, close=True)
                return
            if url.scheme.lower() != "http" or not url.hostname:
                self._error(HTTPStatus.BAD_REQUEST, f"malformed request target {self.path!r}: "
                            "expected a path or http://HOST:PORT/path", close=True)  # fmt: skip
                return
            if not self._is_self(f"{url.hostname}:{80 if port is None else port}"):
                self._error(HTTPStatus.FORBIDDEN, f"request target {self.path!r} names another "
                            f"host; this server is {self.server.url}", close=True)  # fmt: skip
                return
            path, query_text = url.path or "/", url.query
        query = {k: v[-1] for k, v in parse_qs(query_text, keep_blank_values=True).items()}
        try:
            self._route(path, query)
        except DISCONNECTS:
            raise  # the client went away: nothing to answer (ViewerServer.handle_error)
        except ValueError as exc:
            self._error(HTTPStatus.BAD_REQUEST, str(exc))
        except Exception as exc:
            traceback.print_exc(file=sys.stderr)
            self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(exc).__name__}: {exc}")

    def _route(self, path: str, query: dict[str, str]) -> None:
        app = self.server.app
        if path in ("/", "/index.html"):
            self._static("index.html")
        elif path.startswith("/static/"):
            self._static(path[len("/static/") :])
        elif path == "/favicon.ico":
            self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
        elif path == "/api/info":
            self._json(app.info())
        elif path == "/api/target":
            self._json(app.target(query.get("id", app.target_id)))
        elif path == "/api/shape":
            if "coeffs" not in query:
                raise ValueError(f"coeffs: missing; expected {2 * app.task.K} comma-separated "
                                 f"numbers, e.g. /api/shape?coeffs=0,0,0,0,0,0")  # fmt: skip
            coeffs = parse_coeffs(query["coeffs"], 2 * app.task.K)
            self._json(app.shape(coeffs, query.get("target", app.target_id)))
        elif path == "/api/run":
            self._json(app.run_view(query.get("target", app.target_id), query.get("trial")))
        else:
            self._error(HTTPStatus.NOT_FOUND, f"no such page {path!r}")

    def _static(self, name: str) -> None:
        body = self.server.files.get(name)
        if body is None:
            self._error(HTTPStatus.NOT_FOUND, f"no such file {name!r}")
            return
        suffix = name[name.rindex(".") :]
        self._send(HTTPStatus.OK, body, CONTENT_TYPES[suffix])
