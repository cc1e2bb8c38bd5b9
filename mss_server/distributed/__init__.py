"""Distributed rendering of recorded worlds (``mss record --ray``: docs/scale_out.md)."""
