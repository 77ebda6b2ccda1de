"""Who may do what: control (start, abort) needs the service's token; reading is open to clients on
this machine (loopback) and needs the token from anywhere else.

The token is a bearer token (``Authorization: Bearer <token>``; a WebSocket or the page may pass
``?token=`` instead, as browsers cannot set headers on a WebSocket), generated at start unless
given, compared in constant time.
"""

from __future__ import annotations

import ipaddress
import secrets

from fastapi import HTTPException, Request, WebSocket


def new_token() -> str:
    """A fresh random token (32 URL-safe characters)."""
    return secrets.token_urlsafe(24)


def _given(connection: Request | WebSocket) -> str | None:
    header = connection.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value:
        return value.strip()
    return connection.query_params.get("token")


def _loopback(connection: Request | WebSocket) -> bool:
    client = connection.client
    if client is None:
        return False
    try:
        return ipaddress.ip_address(client.host).is_loopback
    except ValueError:
        return False


class Access:
    """The checks the API's routes depend on."""

    def __init__(self, token: str) -> None:
        self.token = token

    def holds_token(self, connection: Request | WebSocket) -> bool:
        """The request carries the service's token."""
        given = _given(connection)
        return given is not None and secrets.compare_digest(given.encode(), self.token.encode())

    def may_read(self, connection: Request | WebSocket) -> bool:
        """Reading is open on this machine, and needs the token from elsewhere."""
        return _loopback(connection) or self.holds_token(connection)

    def control(self, request: Request) -> None:
        """A FastAPI dependency: 401 without the token, and nothing happens."""
        if not self.holds_token(request):
            raise HTTPException(
                401,
                "this needs the service's control token: send 'Authorization: Bearer <token>' "
                "(swarm-gcs serve printed it at start).",
                headers={"WWW-Authenticate": "Bearer"},
            )

    def read(self, request: Request) -> None:
        """A FastAPI dependency: 401 for a client elsewhere without the token."""
        if not self.may_read(request):
            raise HTTPException(
                401,
                "reading from another machine needs the service's token ('Authorization: Bearer <token>').",
                headers={"WWW-Authenticate": "Bearer"},
            )
