"""The semantic taxonomy: 19 classes with a fixed id and palette colour.

The ids are part of the protocol: a semantic map is a uint8 image of these ids, and its
colour image uses exactly these RGB values. Colours follow the Cityscapes palette where a
Cityscapes class matches, so existing tools read them the way users expect.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SemanticClass:
    id: int
    name: str
    rgb: tuple[int, int, int]
    description: str


CLASSES: tuple[SemanticClass, ...] = (
    SemanticClass(0, "sky", (70, 130, 180), "sky and anything at infinity"),
    SemanticClass(1, "road", (128, 64, 128), "drivable surface, lanes and road markings"),
    SemanticClass(2, "sidewalk", (244, 35, 232), "sidewalks, crossings' kerbs, plazas"),
    SemanticClass(3, "building", (70, 70, 70), "building exteriors"),
    SemanticClass(4, "structure", (102, 102, 156), "interior structure with no finer class: pillars, beams"),
    SemanticClass(5, "vegetation", (107, 142, 35), "trees, hedges, grass"),
    SemanticClass(6, "person", (220, 20, 60), "pedestrians"),
    SemanticClass(7, "car", (0, 0, 142), "cars and vans"),
    SemanticClass(8, "bus_truck", (0, 60, 100), "buses and trucks"),
    SemanticClass(9, "aircraft", (0, 0, 230), "drones and helicopters"),
    SemanticClass(10, "pole_sign", (250, 170, 30), "poles, signs, traffic lights, street lights"),
    SemanticClass(11, "other", (190, 153, 153), "everything else (posters, bins)"),
    # Indoor classes (ids 12–18, added after the first twelve, which keep their ids).
    SemanticClass(12, "floor", (80, 50, 50), "floors and door thresholds indoors"),
    SemanticClass(13, "wall", (120, 120, 120), "interior walls, their skirting and panelling"),
    SemanticClass(14, "ceiling", (120, 120, 80), "ceilings and the lamp panels in them"),
    SemanticClass(15, "stairs", (255, 224, 0), "steps and landings"),
    SemanticClass(16, "window", (230, 230, 230), "window panes, their frames and glazing over doors"),
    SemanticClass(17, "door", (8, 255, 51), "doors and door frames"),
    SemanticClass(18, "furniture", (204, 5, 255), "desks, benches, counters, vending machines, notice boards; street benches"),
)

CLASS_BY_NAME: dict[str, SemanticClass] = {c.name: c for c in CLASSES}

# Row i is the colour of class i; uint8 so palette[semantic_map] is the colour image.
PALETTE_RGB: np.ndarray = np.array([c.rgb for c in CLASSES], dtype=np.uint8)
PALETTE_RGB.setflags(write=False)


def class_id(name: str) -> int:
    """The id of a class by name, with an error listing the valid names."""
    try:
        return CLASS_BY_NAME[name].id
    except KeyError:
        valid = ", ".join(CLASS_BY_NAME)
        raise ValueError(f"unknown semantic class {name!r}; valid classes: {valid}") from None


def colorize(semantic: np.ndarray) -> np.ndarray:
    """H×W×3 uint8 colour image of an H×W map of class ids."""
    if semantic.dtype != np.uint8:
        raise TypeError(f"semantic map must be uint8 class ids, got {semantic.dtype}")
    if semantic.size and int(semantic.max()) >= len(CLASSES):
        raise ValueError(f"semantic map holds id {int(semantic.max())}, not a class id")
    return PALETTE_RGB[semantic]


def classes_json() -> list[dict]:
    """The taxonomy as plain data (for classes.json and the protocol)."""
    return [{"id": c.id, "name": c.name, "rgb": list(c.rgb), "description": c.description} for c in CLASSES]
