"""Free loopback ports for servers started by tests."""

import socket


def free_port_run(n: int = 3) -> int:
    """The first of ``n`` consecutive free loopback ports: a server binds control on it, frames
    on +1 and render workers on +2 (its defaults)."""
    for _ in range(100):
        with socket.socket() as first:
            first.bind(("127.0.0.1", 0))
            port = first.getsockname()[1]
            others = [socket.socket() for _ in range(n - 1)]
            try:
                for i, s in enumerate(others, start=1):
                    s.bind(("127.0.0.1", port + i))
            except OSError:
                continue
            finally:
                for s in others:
                    s.close()
            return port
    raise RuntimeError(f"no {n} consecutive free ports")
