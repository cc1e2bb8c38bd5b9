"""CURVE keys for using a server beyond loopback: encryption and client authentication.

ZeroMQ's CURVE (``zmq.auth``): the server has a key pair and a folder of the public keys of
the clients it accepts; each client has its own pair and knows the server's public key. Both
the control socket and the frame socket use it. Key files are ZeroMQ's certificate format
(``NAME.key`` public, ``NAME.key_secret`` public + secret), written by :func:`generate_keys`
(``mss keys``).
"""

from __future__ import annotations

import os
from pathlib import Path

import zmq
import zmq.auth

KeyPair = tuple[bytes, bytes]  # (public, secret), Z85


def generate_keys(out_dir: str | os.PathLike, names: list[str]) -> list[Path]:
    """A key pair per name in ``out_dir``; returns the files written. The secret files are
    readable by their owner only."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names:
        if (out / f"{name}.key").exists() or (out / f"{name}.key_secret").exists():
            raise FileExistsError(f"{out / name}.key(_secret) exists already: choose another name or folder")
        public, secret = zmq.auth.create_certificates(str(out), name)
        os.chmod(secret, 0o600)
        written += [Path(public), Path(secret)]
    return written


def load_public_key(key: bytes | str | os.PathLike) -> bytes:
    """A Z85 public key given as itself (40 bytes) or as a key file."""
    if isinstance(key, bytes) and len(key) == 40:
        return key
    public, _ = zmq.auth.load_certificate(str(key))
    return public


def load_key_pair(keys: KeyPair | str | os.PathLike) -> KeyPair:
    """(public, secret) given as a pair or as a ``.key_secret`` file."""
    if isinstance(keys, tuple):
        return keys
    public, secret = zmq.auth.load_certificate(str(keys))
    if secret is None:
        raise ValueError(f"{keys} holds no secret key: give the .key_secret file")
    return public, secret


def configure_client(sock: zmq.Socket, server_public_key: bytes, client_keys: KeyPair) -> None:
    """Make ``sock`` a CURVE client of the server with ``server_public_key`` (before connect)."""
    sock.curve_serverkey = server_public_key
    sock.curve_publickey, sock.curve_secretkey = client_keys
