"""What stands between the network and the planning service's endpoints.

* :class:`Guard` (ASGI middleware): the ``Host`` header must name the service (one of the bound
  names; against DNS rebinding), every request but ``GET /health`` must carry one of the
  service's tokens (``Authorization: Bearer TOKEN``, compared in constant time) when tokens are
  on, and a body is accepted as ``application/json`` only (a browser's cross-site "simple
  request" is ``text/plain``, form or multipart). It puts the request's owner (a digest of its
  token, ``""`` without tokens) in ``scope["tamp.owner"]``.
* :func:`protocol_class`: uvicorn's HTTP/1.1 protocol with a deadline on reading a request's
  headers (a connection that sends half a header, or nothing, is closed), as uvicorn's own
  keep-alive timeout does between requests.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
from collections.abc import Iterable

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

__all__ = ["Guard", "owner_of", "protocol_class", "LOOPBACK_NAMES", "is_loopback"]

#: Names of the loopback interface accepted in a ``Host`` header.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")

_OPEN = {("GET", "/health")}


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address to bind) is the loopback interface only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def owner_of(token: str) -> str:
    """Who a token's requests belong to (a digest: tokens themselves are not kept around)."""
    return hashlib.sha256(token.encode()).hexdigest()[:32]


def _host_name(value: str) -> str:
    """The name of a ``Host`` header value, without the port (``[::1]:80`` -> ``::1``)."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:].partition("]")[0]
    if value.count(":") == 1:
        return value.partition(":")[0]
    return value


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


class Guard:
    """ASGI middleware checking the host, the token and the content type (module docstring).

    Args:
        app: the application.
        tokens: the accepted tokens (empty: no authentication).
        hosts: the names a ``Host`` header may give (empty: not checked).
        any_ip: also accept any IP address as the host (a service bound to every interface).
    """

    def __init__(
        self, app, tokens: Iterable[str] = (), hosts: Iterable[str] = (), any_ip: bool = False
    ) -> None:
        self.app = app
        self.tokens = [t.encode() for t in tokens]
        self.hosts = {h.lower() for h in hosts}
        self.any_ip = any_ip

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        refusal = self._refusal(scope, headers)
        if refusal is not None:
            status, message, extra = refusal
            await _send_error(send, status, message, extra)
            return
        await self.app(scope, receive, send)

    def _refusal(self, scope, headers: dict[str, str]):
        method, path = scope["method"], scope["path"]
        if self.hosts:
            name = _host_name(headers.get("host", ""))
            if name not in self.hosts and not (self.any_ip and _is_ip(name)):
                return 421, "request: the Host header does not name this service", ()
        scope["tamp.owner"] = ""
        if self.tokens and (method, path) not in _OPEN and method != "OPTIONS":
            scheme, _, given = headers.get("authorization", "").partition(" ")
            match = None
            for token in self.tokens:  # every token compared: no early exit
                if hmac.compare_digest(given.strip().encode(), token) and scheme.lower() == (
                    "bearer"
                ):
                    match = token
            if match is None:
                return (
                    401,
                    "request: a token is required (Authorization: Bearer TOKEN)",
                    ((b"www-authenticate", b"Bearer"),),
                )
            scope["tamp.owner"] = owner_of(match.decode())
        if method in ("POST", "PUT", "PATCH"):
            kind = headers.get("content-type", "").partition(";")[0].strip().lower()
            if kind != "application/json":
                return 415, "request: the body must be JSON (Content-Type: application/json)", ()
        return None


async def _send_error(send, status: int, message: str, extra=()) -> None:
    body = json.dumps({"error": {"tier": "input", "message": message}}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
                *extra,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


def protocol_class(header_timeout_s: float) -> type[H11Protocol]:
    """uvicorn's h11 protocol whose connections are closed when a request's headers are not
    complete ``header_timeout_s`` seconds after the connection opened or the previous answer
    went out."""

    class HeaderDeadlineProtocol(H11Protocol):
        _deadline = None

        def _arm(self) -> None:
            if self._deadline is None:
                self._deadline = self.loop.call_later(header_timeout_s, self._expire)

        def _disarm(self) -> None:
            if self._deadline is not None:
                self._deadline.cancel()
                self._deadline = None

        def _expire(self) -> None:
            self._deadline = None
            if self.conn.their_state in (h11.IDLE,) and not self.transport.is_closing():
                self.transport.close()

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            self._arm()

        def connection_lost(self, exc) -> None:
            self._disarm()
            super().connection_lost(exc)

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self.conn.their_state is h11.IDLE:
                self._arm()  # still reading headers: the deadline stands
            else:
                self._disarm()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if self.conn.their_state is h11.IDLE:
                self._arm()

    return HeaderDeadlineProtocol
