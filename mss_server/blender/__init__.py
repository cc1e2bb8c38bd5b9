"""The Blender adapter: the only package that imports bpy.

It builds scenes, places cameras and renders; it decides nothing. Everything here must be
called from the main thread (bpy is not thread-safe).
"""

from mss_server.blender.renderer import BlenderRenderer

__all__ = ["BlenderRenderer"]
