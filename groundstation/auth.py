"""CURVE authentication of drones (ZAP, RFC 27) against the allowlist of public keys.

ZeroMQ asks the ZAP handler about every new CURVE connection; this one accepts a client
only when its public key is in the allowlist, and names the connection after the key
(``User-Id`` = the drone id the key is filed under), which the front end then compares
with the ``drone_id`` in each header. Refusals are counted.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import zmq
import zmq.asyncio
from zmq.auth.asyncio import AsyncioAuthenticator
from zmq.utils import z85

log = logging.getLogger(__name__)

ZAP_DOMAIN = "a3d-edge"


class DroneAuthenticator(AsyncioAuthenticator):
    def __init__(
        self,
        ctx: zmq.asyncio.Context,
        allowlist: dict[bytes, str],
        on_denied: Callable[[], None],
    ) -> None:
        super().__init__(ctx)
        self.allowlist = dict(allowlist)
        self._on_denied = on_denied
        self.denied = 0

    def start(self) -> None:
        super().start()
        self.configure_curve_callback(domain=ZAP_DOMAIN, credentials_provider=self)

    # The credentials provider interface of zmq.auth: called with the Z85 client key.
    def callback(self, domain: str, key: bytes) -> bool:
        if key in self.allowlist:
            return True
        self.denied += 1
        self._on_denied()
        log.warning("refused a CURVE client with an unlisted key %s", key.decode(errors="replace"))
        return False

    def curve_user_id(self, client_public_key: bytes) -> str:
        return self.allowlist.get(z85.encode(client_public_key), "")


def make_curve_server(sock: zmq.Socket[Any], secret_key: bytes, public_key: bytes) -> None:
    """Make ``sock`` a CURVE server (set before bind)."""
    sock.setsockopt(zmq.CURVE_SERVER, 1)
    sock.setsockopt(zmq.CURVE_SECRETKEY, secret_key)
    sock.setsockopt(zmq.CURVE_PUBLICKEY, public_key)
    sock.setsockopt(zmq.ZAP_DOMAIN, ZAP_DOMAIN.encode())
