"""The original MSS's names, for users coming from the Unity-based MSS of the VPU Lab.

    from mss_client.mss_names import MSSclient, MSScam
    client = MSSclient("tcp://127.0.0.1:5555")   # = mss_client.client.Client
    cam = client.create_camera("cam1", width_px=640, height_px=480, fps=10)   # an MSScam

docs/client.md has the full table (classes, methods, the GUI tools and the property file).
"""

from mss_client.camera import Camera as MSScam
from mss_client.client import Client as MSSclient
from mss_client.rig import load_rig as PropertyFileReader

MSSClient = MSSclient  # both spellings appear in the original's documents


def MSScam_control(*argv: str) -> int:
    """The camera controller GUI (`mss control`)."""
    from mss_client.cli import main

    return main(["control", *argv])


def MSScam_insert(*argv: str) -> int:
    """The camera inserter GUI with the scene's minimap (`mss insert`)."""
    from mss_client.cli import main

    return main(["insert", *argv])


__all__ = ["MSSclient", "MSSClient", "MSScam", "MSScam_control", "MSScam_insert", "PropertyFileReader"]
