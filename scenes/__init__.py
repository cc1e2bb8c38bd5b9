"""Scene definitions: declarative data plus the code that builds it.

``SCENES`` maps each scene name to its builder; ``load(name)`` returns the validated
:class:`~scenes.spec.SceneSpec`.
"""

from __future__ import annotations

from typing import Callable

from scenes import analytic
from scenes.spec import SceneSpec

DEFAULT_SCENE = "test"

SCENES: dict[str, Callable[[], SceneSpec]] = {
    "test": analytic.build,
}


def load(name: str) -> SceneSpec:
    try:
        builder = SCENES[name]
    except KeyError:
        raise KeyError(f"unknown scene {name!r}; available: {', '.join(sorted(SCENES))}") from None
    return builder()


def describe() -> list[tuple[str, str]]:
    """(name, one-line description) of every scene."""
    return [(name, load(name).description) for name in SCENES]
