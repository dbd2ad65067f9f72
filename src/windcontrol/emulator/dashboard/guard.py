"""What the dashboard refuses before any route runs: foreign Host headers (DNS rebinding), cross-origin
state-changing requests and websockets, bodies and frames that are too large, too deep or not JSON.

* :class:`HostGuard` (ASGI middleware): every HTTP request and websocket handshake must name one of the
  server's own hosts in ``Host`` (421 Misdirected Request, or a refused handshake, otherwise).
* :func:`same_origin`: a browser's ``Origin`` (and ``Sec-Fetch-Site``) must be the page's own; requests without
  them come from programs, not from a web page, and still need the CSRF token.
* :func:`parse_command`: at most :data:`MAX_BODY` bytes of UTF-8 JSON, an object, nested at most
  :data:`MAX_DEPTH` deep — else :class:`BadMessage` with the HTTP status and the websocket close code to use.
"""

from __future__ import annotations

import json

__all__ = ["HostGuard", "BadMessage", "parse_command", "same_origin", "host_name", "MAX_BODY", "MAX_DEPTH"]

#: largest command body or websocket text frame [bytes] (a command is ~50 bytes)
MAX_BODY = 4096
#: deepest nesting of a command's JSON (a command is one flat object)
MAX_DEPTH = 4


class BadMessage(ValueError):
    """A body or frame refused: ``status`` (HTTP) and ``close_code`` (websocket: 1003 unsupported data,
    1009 too big); ``fatal``: a websocket closes on it (else the page gets an error message and stays open)."""

    def __init__(self, message: str, status: int = 400, close_code: int = 1003, fatal: bool = True) -> None:
        super().__init__(message)
        self.status, self.close_code, self.fatal = status, close_code, fatal


def _depth(text: str) -> int:
    """Deepest nesting of brackets outside strings (a linear scan; no recursion)."""
    depth = deepest = 0
    in_str = escaped = False
    for ch in text:
        if in_str:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def parse_command(data: bytes | str) -> dict:
    """The JSON object in ``data`` (a command), or :class:`BadMessage` naming what is wrong."""
    if len(data) > MAX_BODY:
        raise BadMessage(f"command: expected at most {MAX_BODY} bytes, found {len(data)}", 400, 1009)
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError:
            raise BadMessage("command: expected UTF-8 JSON text, found undecodable bytes") from None
    if _depth(data) > MAX_DEPTH:
        raise BadMessage(f"command: expected JSON nested at most {MAX_DEPTH} deep, found {_depth(data)} levels")
    try:
        obj = json.loads(data)
    except ValueError as exc:
        raise BadMessage(f"command: expected a JSON body, found invalid JSON ({exc})", fatal=False) from None
    if not isinstance(obj, dict):
        raise BadMessage(f"command: expected a JSON object, found {type(obj).__name__}", fatal=False)
    return obj


def host_name(host_header: str) -> str:
    """'127.0.0.1:8050' → '127.0.0.1', '[::1]:8050' → '::1', 'LocalHost' → 'localhost'."""
    h = host_header.strip().lower()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def same_origin(headers: dict[str, str]) -> str | None:
    """None if the request may come from the page itself, else why not. ``headers``: lower-case names.

    A browser sends ``Origin`` on every cross-origin request and websocket handshake (and on same-origin POSTs);
    it must be ``http(s)://`` + the request's own ``Host``. ``Sec-Fetch-Site``, when sent, must be same-origin
    or none (typed in / a program).
    """
    host = headers.get("host", "")
    origin = headers.get("origin")
    if origin is not None and origin.lower() not in (f"http://{host}".lower(), f"https://{host}".lower()):
        return f"origin: expected the page's own origin http://{host}, found {origin!r}"
    site = headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        return f"origin: expected a request from the page itself (Sec-Fetch-Site same-origin), found {site!r}"
    return None


class HostGuard:
    """ASGI middleware: a request whose ``Host`` is not one of ``hosts`` gets 421 (HTTP) or a refused
    handshake (websocket, HTTP 403) before any route runs.

    Parameters
    ----------
    app : the ASGI app;  hosts : accepted host names (lower case, without port)
    """

    def __init__(self, app: object, hosts: tuple[str, ...]) -> None:
        self.app = app
        self.hosts = frozenset(h.lower() for h in hosts)

    async def __call__(self, scope: dict, receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        raw = dict(scope.get("headers") or ()).get(b"host", b"")
        host = raw.decode("latin-1")
        if host_name(host) in self.hosts:
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            await receive()  # websocket.connect
            await send({"type": "websocket.close", "code": 1008})
            return
        body = json.dumps({"detail": f"host: expected one of {sorted(self.hosts)}, found {host!r}"}).encode()
        await send({"type": "http.response.start", "status": 421,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
