"""Free loopback ports for servers started by tests: the helper `mss record --vary` uses."""

from mss_client.vary import free_port_run

__all__ = ["free_port_run"]
