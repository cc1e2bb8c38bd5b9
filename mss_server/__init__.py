"""MSS server side. Only :mod:`mss_server.blender` imports bpy."""
