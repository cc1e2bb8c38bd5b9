"""MSS client side: the thin, dependency-light package.

It holds what both the server and its clients must agree on — camera math
(:mod:`mss_client.geometry`) and the semantic taxonomy (:mod:`mss_client.semantics`) — and
imports neither Blender nor anything heavy.
"""

__version__ = "0.1.0"
