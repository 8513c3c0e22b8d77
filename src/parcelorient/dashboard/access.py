"""Who may use the dashboard: the access token, and the Host and Origin headers.

- Bound to a loopback address, the page may be read without the token (only this computer reaches
  it); bound to any other, every HTTP and WebSocket request needs it. Changing a region of
  interest always needs it. The token comes as `Authorization: Bearer <token>`, as `?token=` (the
  address printed at start carries it), or in the cookie the server sets when it was given so
  (HttpOnly, SameSite=Strict: the page's own scripts, pictures and downloads carry it).
- The Host header must name this server as an IP address, `localhost`, or one of
  `dashboard.allowed_hosts`: a web page elsewhere cannot reach it through a DNS name of its own
  that points here (DNS rebinding).
- A browser's Origin header, where sent, must be this server's own origin: a page elsewhere cannot
  drive it (a WebSocket is not bound by the browser's same-origin rule, and a form can post).
"""

from __future__ import annotations

import ipaddress
import secrets
from dataclasses import dataclass
from urllib.parse import urlsplit

LOOPBACK_NAMES = ("localhost", "localhost.localdomain")
COOKIE = "parcelorient_token"


def is_loopback(host: str) -> bool:
    """Is `host` (an address to bind) a loopback address or name?"""
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _hostname(host_header: str) -> str:
    """The name in a Host header, without its port ("[::1]:8000" -> "::1")."""
    return (urlsplit(f"//{host_header}").hostname or "").lower()


@dataclass(frozen=True, slots=True)
class Access:
    token: str
    loopback: bool  # bound to a loopback address: reading needs no token
    allowed_hosts: tuple[str, ...] = ()

    @classmethod
    def for_server(cls, host: str, token: str = "", allowed_hosts: tuple[str, ...] = ()) -> Access:
        """The rules for a server bound to `host`; a token is made when none is given."""
        return cls(token or secrets.token_urlsafe(18), is_loopback(host), tuple(h.lower() for h in allowed_hosts))

    def host_ok(self, host_header: str | None) -> bool:
        name = _hostname(host_header or "")
        if not name:
            return False
        if name in LOOPBACK_NAMES or name in self.allowed_hosts:
            return True
        try:
            ipaddress.ip_address(name)
            return True
        except ValueError:
            return False

    def origin_ok(self, origin: str | None, host_header: str | None) -> bool:
        """No Origin (not a browser, or a same-origin GET), or exactly this server's."""
        if origin is None:
            return True
        parts = urlsplit(origin)
        return parts.scheme in ("http", "https") and parts.netloc.lower() == (host_header or "").lower()

    def token_ok(self, authorization: str | None, query_token: str | None, cookie_token: str | None = None) -> bool:
        given = [t for t in (query_token, cookie_token) if t]
        if authorization and authorization.lower().startswith("bearer "):
            given.append(authorization[7:].strip())
        return any(secrets.compare_digest(t.encode(), self.token.encode()) for t in given)

    def refusal(self, headers, query_token: str | None, changes: bool = False,
                cookie_token: str | None = None) -> tuple[int, str] | None:
        """(HTTP status, why) if the request must be refused, else None. `changes`: it changes
        something (a region of interest), which always needs the token."""
        host = headers.get("host")
        if not self.host_ok(host):
            return 400, "unknown Host header; add the name to dashboard.allowed_hosts to reach the dashboard by it"
        if not self.origin_ok(headers.get("origin"), host):
            return 403, "cross-origin request refused"
        if (changes or not self.loopback) and not self.token_ok(headers.get("authorization"), query_token,
                                                                cookie_token):
            return 401, "access token missing or wrong: open the address printed at start (it carries ?token=)"
        return None
