"""Which requests a browser can make the api act on: Host allow-list, Origin check, JSON only.

A loopback api is still reachable from a web page the operator has open: through DNS
rebinding (a foreign name that resolves to 127.0.0.1: the browser sends that name as
``Host``), a cross-site form post (an ``Origin`` of another site, a form-encoded or
``text/plain`` body, which needs no CORS preflight) or a WebSocket opened from any page (no
same-origin policy for WebSockets: only ``Origin`` tells). ``RequestPolicy`` refuses each:

- a ``Host`` whose name is not loopback (localhost, 127.0.0.1, [::1]) nor configured: 421;
- on every state-changing request (any method but GET, HEAD, OPTIONS) and every WebSocket
  handshake, an ``Origin`` that is not this very origin (``scheme://Host``) nor configured:
  403 (clients that are not browsers send no ``Origin`` and are not concerned);
- a POST whose body is not JSON (a body without ``Content-Type: application/json``, or any
  other declared type, even with no body): 415. A POST with neither body nor Content-Type
  (how the monitor posts /stop) is fine.

Every refusal is a JSON body ``{"detail": ...}``; WebSocket handshakes are closed with 403.
"""

from urllib.parse import urlsplit

from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

LOOPBACK_HOSTS: tuple[str, ...] = ("localhost", "127.0.0.1", "::1")
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_MAX_SHOWN = 80  # a refused header is quoted, not copied whole, in the answer


def host_name(host: str) -> str:
    """The lower-case name of a ``Host`` value, without port or IPv6 brackets."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def is_json_media_type(content_type: str) -> bool:
    """True for application/json and application/*+json, whatever the parameters."""
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


class RequestPolicy:
    """ASGI middleware refusing foreign Hosts, foreign Origins and non-JSON commands.

    ``allowed_hosts``: names accepted in ``Host`` beside the loopback ones (e.g. the name a
    reverse proxy forwards); ``allowed_origins``: origins (``https://ops.example``) accepted
    beside the api's own.
    """

    def __init__(
        self,
        app: ASGIApp,
        allowed_hosts: tuple[str, ...] = (),
        allowed_origins: tuple[str, ...] = (),
    ) -> None:
        self.app = app
        self.allowed_hosts = frozenset(LOOPBACK_HOSTS) | {host_name(h) for h in allowed_hosts}
        self.allowed_origins = frozenset(origin.rstrip("/").lower() for origin in allowed_origins)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        refusal = self.refusal(scope)
        if refusal is None:
            await self.app(scope, receive, send)
            return
        status, detail = refusal
        if scope["type"] == "websocket":
            # Closing before accepting: uvicorn answers the handshake 403.
            await send({"type": "websocket.close", "code": 1008, "reason": detail[:120]})
            return
        await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)

    def refusal(self, scope: Scope) -> tuple[int, str] | None:
        """(status, reason) if the request in ``scope`` is refused, else None."""
        headers = Headers(scope=scope)
        host = headers.get("host", "")
        if host_name(host) not in self.allowed_hosts:
            return 421, (
                f"Host {_quote(host)} is not served here: only loopback names and the "
                "configured --allow-host names are"
            )
        method = scope.get("method", "GET")
        if scope["type"] == "websocket" or method not in SAFE_METHODS:
            origin = headers.get("origin")
            if origin is not None and not self._origin_allowed(origin, scope, host):
                return 403, f"Origin {_quote(origin)} may not command this api (cross-site)"
        if scope["type"] == "http" and method == "POST":
            content_type = headers.get("content-type")
            has_body = headers.get("content-length", "0") != "0" or "transfer-encoding" in headers
            if (content_type is not None or has_body) and not is_json_media_type(
                content_type or ""
            ):
                shown = _quote(content_type) if content_type is not None else "none"
                return 415, f"commands take application/json bodies only, not Content-Type {shown}"
        return None

    def _origin_allowed(self, origin: str, scope: Scope, host: str) -> bool:
        origin = origin.strip().rstrip("/").lower()
        if origin in self.allowed_origins:
            return True
        parts = urlsplit(origin)
        scheme = {"http": "http", "https": "https", "ws": "http", "wss": "https"}.get(
            scope.get("scheme", "http"), "http"
        )
        return parts.scheme == scheme and parts.netloc == host.strip().lower() and not parts.path


def _quote(text: str) -> str:
    safe = text.encode("utf-8", "backslashreplace").decode("utf-8")[:_MAX_SHOWN]
    return repr(safe)
