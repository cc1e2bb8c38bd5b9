"""Scene definitions: declarative data plus the code that builds it.

``SCENES`` maps each scene name to its one-line description and builder; ``load(name)``
returns the validated :class:`~scenes.spec.SceneSpec`. Builders import what only they
need (the city imports SUMO's network tools; the hall never does).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

from scenes.spec import SceneSpec

DEFAULT_SCENE = "test"


class SceneEntry(NamedTuple):
    description: str
    build: Callable[[], SceneSpec]


def _test() -> SceneSpec:
    from scenes import analytic

    return analytic.build()


def _hall(full: bool) -> Callable[[], SceneSpec]:
    def build() -> SceneSpec:
        from scenes import hall

        return hall.build(full)

    return build


def _city(hour: float) -> Callable[[], SceneSpec]:
    def build() -> SceneSpec:
        from scenes import city

        return city.build(hour=hour)

    return build


SCENES: dict[str, SceneEntry] = {
    "test": SceneEntry("built-in test scene: a street corner of primitives with a bus, a walker and a drone moving", _test),
    "eps_lite": SceneEntry("EPS hall, lite: a 250 m² university entrance hall, 30 people walking (JuPedSim)", _hall(False)),
    "eps_full": SceneEntry("EPS hall, full: the ~600 m² L-shaped hall with stairs, reception, desks, 60 people (JuPedSim)", _hall(True)),
    "city_day": SceneEntry("city by day: ~65,000 m² street grid, SUMO traffic and pedestrians, drones, a helicopter", _city(13.0)),
    "city_night": SceneEntry("city at night: the same city at 22:00 with street lights, lit windows and headlights", _city(22.0)),
}


def load(name: str) -> SceneSpec:
    try:
        entry = SCENES[name]
    except KeyError:
        raise KeyError(f"unknown scene {name!r}; available: {', '.join(SCENES)}") from None
    return entry.build()


def describe() -> list[tuple[str, str]]:
    """(name, one-line description) of every scene, without building any."""
    return [(name, entry.description) for name, entry in SCENES.items()]
