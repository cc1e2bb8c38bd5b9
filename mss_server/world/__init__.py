"""The world model: pure simulation, no Blender, no sockets.

:class:`~mss_server.world.world.World` gives the state of every entity (pose, velocity,
class, instance id) at any simulation time on one shared clock.
"""

from mss_server.world.world import EntityState, World, WorldState, state_at_once

# Traffic (SUMO) and Crowd (JuPedSim) live in mss_server.world.traffic and .crowd and are
# imported only by the scenes that have them.
__all__ = ["EntityState", "World", "WorldState", "state_at_once"]
