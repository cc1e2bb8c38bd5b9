"""The server's side of CURVE: its key pair on both sockets, and a ZAP authenticator that
admits only the clients whose public keys are in a folder (see mss_client/security.py)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import zmq
from zmq.auth.thread import ThreadAuthenticator

from mss_client.security import load_key_pair

log = logging.getLogger(__name__)


class CurveServer:
    """Started on the server's context; :meth:`configure` each server socket before it binds.
    The folder of client keys is read at start: restart the server to admit new clients."""

    def __init__(self, context: zmq.Context, server_secret_key_file: str | os.PathLike, clients_dir: str | os.PathLike) -> None:
        self.public_key, self.secret_key = load_key_pair(server_secret_key_file)
        clients = Path(clients_dir)
        if not clients.is_dir():
            raise ValueError(f"--curve-clients {clients} is not a folder of client public keys (.key files)")
        self.allowed = sorted(clients.glob("*.key"))
        if not self.allowed:
            raise ValueError(f"{clients} holds no client public key (.key file): no client could connect; create them with mss keys")
        self.authenticator = ThreadAuthenticator(context, log=logging.getLogger(__name__ + ".zap"))
        self.authenticator.start()
        self.authenticator.configure_curve(domain="*", location=str(clients))
        log.info("CURVE on: %d client keys allowed from %s", len(self.allowed), clients)

    def configure(self, sock: zmq.Socket) -> None:
        sock.curve_server = True
        sock.curve_publickey = self.public_key
        sock.curve_secretkey = self.secret_key

    def close(self) -> None:
        self.authenticator.stop()
