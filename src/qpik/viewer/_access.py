"""Who may steer a served robot: every browser on loopback, only token holders elsewhere.

A server bound to loopback trusts the machine's own users, as before. Bound to any other
address, anyone who can reach the port can open the page: there a control token is
required (:func:`qpik.serve` makes a random one unless one is given, and prints it), and a
browser without it can watch but not press a button, move a slider or drag a target.
Read-only servers refuse control to everyone. The token is entered in the page's
"Control" panel, once per browser tab; it is compared in constant time.
"""

from __future__ import annotations

import hmac
import secrets
import threading

__all__ = ["Access", "new_token"]

TOKEN_BYTES = 16
"""Random bytes of a generated token (22 URL-safe characters)."""


def new_token() -> str:
    """A random control token (URL-safe text)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


class Access:
    """The control policy of one server.

    Args:
        token: The control token, or None: every browser may control (loopback).
        read_only: No browser may control, token or not.
    """

    def __init__(self, *, token: str | None, read_only: bool) -> None:
        if token is not None and not (isinstance(token, str) and token.strip()):
            raise ValueError("the control token must be a non-empty string")
        self.token = token
        self.read_only = bool(read_only)
        self._granted: set[int] = set()
        self._lock = threading.Lock()

    @property
    def open(self) -> bool:
        """Every browser may control (no token, not read-only)."""
        return self.token is None and not self.read_only

    def allows(self, client_id: int | None) -> bool:
        """Whether the browser ``client_id`` may change anything."""
        if self.read_only:
            return False
        if self.token is None:
            return True
        with self._lock:
            return client_id is not None and client_id in self._granted

    def submit(self, client_id: int | None, text: str) -> bool:
        """Grant control to ``client_id`` when ``text`` is the token (constant time)."""
        if self.read_only or self.token is None or client_id is None:
            return False
        ok = hmac.compare_digest(str(text).strip().encode(), self.token.encode())
        if ok:
            with self._lock:
                self._granted.add(client_id)
        return ok

    def forget(self, client_id: int) -> None:
        """A browser left: its grant goes with it."""
        with self._lock:
            self._granted.discard(client_id)

    def refusal(self) -> str:
        """What a refused browser is told (in the panel)."""
        if self.read_only:
            return "this server is read-only: watching only"
        return "this browser may only watch: enter the control token in the Control panel"
