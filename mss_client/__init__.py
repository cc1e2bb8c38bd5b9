"""MSS client side: the thin, dependency-light package.

    from mss_client import Client, Camera

is the entry point (docs/client.md): :class:`~mss_client.client.Client` talks to a server,
:class:`~mss_client.camera.Camera` is a handle on one of its cameras, and every mistake or
failure is an :class:`~mss_client.errors.MSSError`. The package also holds what both the
server and its clients must agree on — camera math (:mod:`mss_client.geometry`) and the
semantic taxonomy (:mod:`mss_client.semantics`) — and imports neither Blender nor anything
heavy: ``Client`` and friends load ZeroMQ only when first used.
"""

__version__ = "0.1.0"

_LAZY = {
    "Client": "mss_client.client",
    "Subscriber": "mss_client.client",
    "Camera": "mss_client.camera",
    "Frame": "mss_client.decoding",
    "MSSError": "mss_client.errors",
}
__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mss_client' has no attribute {name!r}")
