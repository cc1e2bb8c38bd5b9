"""Scenarios: one of the scenes with its knobs set — seed, hour, weather, population, camera
rig and scripted anomalies — in a TOML file (docs/scenarios.md).

    # scenes/scenarios/rush_hour.toml
    scene = "city"             # city | eps_full | eps_lite
    seed = 7                   # the traffic's, the crowd's and so the people's looks
    hour = 8.0                 # 0–24: the sun (and night lights after dusk)
    rig = "rush_hour_rig.toml" # optional: cameras (mss_client/rig.py), relative to this file

    [weather]
    kind = "rain"              # clear | overcast | fog | rain
    rain_mm_per_h = 6.0
    fog_visibility_m = 150.0
    wet_roads = true

    [population]
    vehicles = 400             # city: motor vehicles, over the classes in the city's proportions
    cyclists = 30
    pedestrians = 200
    people = 0                 # the hall's head-count

    [[event]]
    type = "stalled_vehicle"   # see ANOMALY_TYPES
    start_s = 10.0
    duration_s = 30.0

:func:`load_scenario` reads and validates a file (errors name the file, the line and the
field, like the rig files); :func:`build` makes its :class:`~scenes.spec.SceneSpec`;
:func:`vary` draws runs of one scenario with seeds from one master seed.
"""

from __future__ import annotations

import random
import re
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError, model_validator

from scenes.crowd_spec import CrowdAnomaly, CrowdSpec
from scenes.spec import Lighting, SceneSpec, StrictModel, Weather
from scenes.traffic_spec import TrafficAnomaly, TrafficSpec

SCENARIO_DIR = Path(__file__).parent / "scenarios"
SCENES = ("city", "eps_full", "eps_lite")
TRAFFIC_ANOMALIES = ("stalled_vehicle", "sudden_stop", "speeding", "red_light_runner", "jaywalker", "lane_violation",
                     "wrong_way", "illegal_u_turn")
CROWD_ANOMALIES = ("runs", "loiters", "against_flow", "falls")
ANOMALY_TYPES = TRAFFIC_ANOMALIES + CROWD_ANOMALIES
MAX_PEOPLE = 400
MAX_VEHICLES = 600
MAX_PEDESTRIANS = 300
MAX_CYCLISTS = 100
MAX_CROWD_STEP_S = 0.05
CITY_LAYOUT_SEED = 3  # the city's buildings stay where they are; the seed varies who is in it
WET_ROAD_ROUGHNESS = 0.08  # a film of water: near-mirror asphalt in Cycles and EEVEE
# An overcast sky: no direct sun, a brighter grey sky (measured nothing; a look, like the rest).
OVERCAST_SUN_STRENGTH = 0.3
OVERCAST_SKY_RGB = (175, 178, 182)


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message says where and why."""


class ScenarioWeather(StrictModel):
    kind: Literal["clear", "overcast", "fog", "rain"] = "clear"
    fog_visibility_m: Annotated[float, Field(gt=1, le=100_000)] = 150.0
    rain_mm_per_h: Annotated[float, Field(ge=0, le=200)] = 8.0
    wet_roads: bool = False


class Population(StrictModel):
    """None keeps the scene's own number."""

    people: Annotated[int, Field(ge=0, le=MAX_PEOPLE)] | None = None  # in the hall
    vehicles: Annotated[int, Field(ge=0, le=MAX_VEHICLES)] | None = None  # in the city, motor vehicles
    cyclists: Annotated[int, Field(ge=0, le=MAX_CYCLISTS)] | None = None
    pedestrians: Annotated[int, Field(ge=0, le=MAX_PEDESTRIANS)] | None = None
    # City: the share of pedestrians who cross on red whenever a crossing shows red to them.
    jaywalk_probability: Annotated[float, Field(ge=0.0, le=1.0)] | None = None
    # Hall: people come in groups of [min, max] that walk together (CrowdSpec.group_size).
    group_size: tuple[Annotated[int, Field(ge=1, le=5)], Annotated[int, Field(ge=1, le=5)]] | None = None


class ScenarioEvent(StrictModel):
    """A scripted anomaly; ``entity`` a SUMO vehicle id (``car.3``) or a hall person
    (``person-00003``), None: the simulator picks the first that fits at ``start_s``."""

    type: Literal[ANOMALY_TYPES]  # type: ignore[valid-type]
    start_s: Annotated[float, Field(ge=0, le=86_400)]
    duration_s: Annotated[float, Field(gt=0, le=86_400)] = 20.0
    entity: Annotated[str, Field(min_length=1, max_length=63)] | None = None
    speed_factor: Annotated[float, Field(gt=1.0, lt=2.0)] = 1.8  # speeding
    speed_mps: Annotated[float, Field(gt=0.5, le=6.0)] = 3.5  # runs


class Scenario(StrictModel):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")] = "scenario"
    description: str = ""
    scene: Literal[SCENES]  # type: ignore[valid-type]
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0
    hour: Annotated[float, Field(ge=0, le=24)] | None = None  # None: the scene's own (city 13:00)
    weather: ScenarioWeather = ScenarioWeather()
    population: Population = Population()
    rig: str | None = None  # a rig file, relative to the scenario's folder
    # The city's junctions per side (4: the shipped 255 m grid). 600 vehicles jam 4 × 4 (about
    # 430 fit on its roads); a larger grid spreads them (docs/scenarios.md).
    city_grid: Annotated[int, Field(ge=2, le=12)] | None = None
    # The hall's crowd step (JuPedSim's dt, default 0.01 s). 0.02 s runs 400 people 1.6× faster
    # and pushes discs 3.2 cm into walls against 1.5 cm (docs/scenarios.md, Density); beyond
    # 0.05 s the integration error grows 5–10× (docs/world_steps.md).
    crowd_step_s: Annotated[float, Field(gt=0, le=MAX_CROWD_STEP_S)] | None = None
    events: list[ScenarioEvent] = Field(default_factory=list, alias="event")

    model_config = {**StrictModel.model_config, "populate_by_name": True}

    @model_validator(mode="after")
    def _fits_scene(self) -> "Scenario":
        hall = self.scene != "city"
        for i, e in enumerate(self.events):
            if hall != (e.type in CROWD_ANOMALIES):
                where = "the hall" if hall else "the city"
                fits = CROWD_ANOMALIES if hall else TRAFFIC_ANOMALIES
                raise ValueError(f"event {i + 1}: {e.type!r} does not happen in {where}; there: {', '.join(fits)}")
        p = self.population
        if not hall and p.group_size is not None:
            raise ValueError("group_size is the hall's: city pedestrians walk alone")
        if hall and (p.vehicles or p.cyclists or p.pedestrians or p.jaywalk_probability):
            raise ValueError("the hall has people, not vehicles, cyclists or pedestrians: set population.people")
        if hall and self.city_grid is not None:
            raise ValueError("city_grid is the city's; the hall has a fixed floor plan")
        if self.crowd_step_s is not None:
            if not hall:
                raise ValueError("crowd_step_s is the hall's crowd step; the city's traffic steps at SUMO's 0.1 s")
            radius = CrowdSpec.model_fields["radius_m"].default
            for i, e in enumerate(self.events):  # a runner moves farther per step than any walker
                if e.type == "runs" and e.speed_mps * self.crowd_step_s > radius:
                    raise ValueError(f"event {i + 1}: a runner at {e.speed_mps} m/s moves {e.speed_mps * self.crowd_step_s:.3f} m "
                                     f"per crowd step of {self.crowd_step_s} s, more than their radius {radius} m: "
                                     f"give a smaller crowd_step_s or speed_mps")
        if not hall and p.people:
            raise ValueError("the city has pedestrians, vehicles and cyclists, not people: set population.pedestrians")
        return self

    def to_toml(self) -> str:
        """The scenario as a file :func:`parse_scenario` reads back to an equal scenario."""
        lines = [f"name = {_toml(self.name)}", f"description = {_toml(self.description)}", f"scene = {_toml(self.scene)}",
                 f"seed = {self.seed}"]
        if self.hour is not None:
            lines.append(f"hour = {self.hour!r}")
        if self.rig is not None:
            lines.append(f"rig = {_toml(self.rig)}")
        if self.city_grid is not None:
            lines.append(f"city_grid = {self.city_grid}")
        if self.crowd_step_s is not None:
            lines.append(f"crowd_step_s = {self.crowd_step_s!r}")
        lines += ["", "[weather]"] + [f"{k} = {_toml(v)}" for k, v in self.weather.model_dump().items()]
        pop = {k: v for k, v in self.population.model_dump().items() if v is not None}
        lines += ["", "[population]"] + [f"{k} = {list(v) if isinstance(v, tuple) else v}" for k, v in pop.items()]
        for e in self.events:
            lines += ["", "[[event]]"] + [f"{k} = {_toml(v)}" for k, v in e.model_dump().items() if v is not None]
        return "\n".join(lines) + "\n"


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


# ---------------------------------------------------------------------------- reading


def load_scenario(path: str | Path) -> Scenario:
    """A scenario file, or a shipped scenario by name (``rush_hour``)."""
    path = Path(path)
    if not path.suffix and not path.exists() and (SCENARIO_DIR / f"{path}.toml").exists():
        path = SCENARIO_DIR / f"{path}.toml"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        shipped = ", ".join(shipped_names())
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror or exc} (shipped: {shipped})") from exc
    scenario = parse_scenario(text, str(path))
    if scenario.rig is not None and not Path(scenario.rig).is_absolute():
        scenario = scenario.model_copy(update={"rig": str((path.parent / scenario.rig).resolve())})
    return scenario


def parse_scenario(text: str, source: str = "<scenario>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message carries "(at line L, column C)"
        line = re.search(r"line (\d+)", str(exc))
        raise ScenarioError(f"{source}:{line.group(1) if line else '?'}: not valid TOML: {exc}") from exc
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        loc = tuple(err["loc"])
        field = ".".join(str(x) for x in loc) or "?"
        raise ScenarioError(f"{source}:{_line_of(text.splitlines(), loc)}: field {field}: {err['msg']}") from exc


def _line_of(lines: list[str], loc: tuple) -> int:
    """1-based line that sets the field at ``loc`` (``('weather', 'kind')``, ``('event', 2, 'type')``),
    or else the line of its table, or 1."""
    tables = [i for i, s in enumerate(lines) if re.match(r"\s*\[", s)]

    def block(i: int) -> tuple[int, int]:
        return i, next((j for j in tables if j > i), len(lines))

    start, end = 0, (tables[0] if tables else len(lines))  # top-level keys come before the tables
    key = str(loc[0]) if loc else ""
    if loc and loc[0] == "event":
        events = [i for i in tables if re.match(r"\s*\[\[\s*event\s*\]\]", lines[i])]
        if len(loc) < 2 or not isinstance(loc[1], int) or loc[1] >= len(events):
            return events[0] + 1 if events else 1
        start, end = block(events[loc[1]])
        if len(loc) < 3:
            return start + 1
        key = str(loc[2])
    elif loc and loc[0] in ("weather", "population") and len(loc) > 1:
        table = next((i for i in tables if re.match(rf"\s*\[\s*{loc[0]}\s*\]", lines[i])), None)
        if table is not None:
            start, end = block(table)
            key = str(loc[1])
    pattern = re.compile(rf"(^|[\s{{,]){re.escape(key)}\s*=")
    for i in range(start, end):
        if key and pattern.search(lines[i].split("#", 1)[0]):
            return i + 1
    return start + 1


# ---------------------------------------------------------------------------- building


def build(scenario: Scenario) -> SceneSpec:
    """The scene of ``scenario`` with its seed, hour, weather, population and anomalies."""
    if scenario.scene == "city":
        return _city(scenario)
    return _hall(scenario)


def _weather(s: Scenario) -> Weather:
    w = s.weather
    if w.kind == "fog":
        return Weather(kind="fog", visibility_m=w.fog_visibility_m)
    if w.kind == "rain":
        return Weather(kind="rain", rain_mm_per_h=w.rain_mm_per_h, visibility_m=w.fog_visibility_m)
    return Weather()


def _overcast(lighting: Lighting) -> Lighting:
    if lighting.night:
        return lighting
    return lighting.model_copy(update={"sun_strength": min(lighting.sun_strength, OVERCAST_SUN_STRENGTH), "sky_rgb": OVERCAST_SKY_RGB,
                                       "physical_sky": False})


def _city(s: Scenario) -> SceneSpec:
    from scenes import city

    base = TrafficSpec()
    p = s.population
    vehicles = []
    motor = [v for v in base.vehicles if v.sumo_vclass != "bicycle"]
    total = sum(v.count for v in motor)
    want = total if p.vehicles is None else p.vehicles
    # Largest remainders: the classes keep the city's proportions and add up to ``want``.
    shares = [v.count * want / total for v in motor]
    counts = [int(x) for x in shares]
    for i in sorted(range(len(motor)), key=lambda i: -(shares[i] - counts[i]))[: want - sum(counts)]:
        counts[i] += 1
    for v, n in zip(motor, counts):
        vehicles.append(v.model_copy(update={"count": n}))
    for v in base.vehicles:
        if v.sumo_vclass == "bicycle":
            vehicles.append(v.model_copy(update={"count": v.count if p.cyclists is None else p.cyclists}))
    anomalies = [TrafficAnomaly(type=e.type, start_s=e.start_s, duration_s=e.duration_s, vehicle=e.entity, speed_factor=e.speed_factor)
                 for e in s.events]
    grid = {} if s.city_grid is None else {"grid_x": s.city_grid, "grid_y": s.city_grid}
    traffic = TrafficSpec(vehicles=vehicles, pedestrians=base.pedestrians if p.pedestrians is None else p.pedestrians,
                          jaywalk_probability=p.jaywalk_probability or 0.0, seed=s.seed, anomalies=anomalies, **grid)
    spec = city.build(hour=13.0 if s.hour is None else s.hour, weather=_weather(s), seed=CITY_LAYOUT_SEED, traffic=traffic)
    update: dict = {"description": f"{spec.description} — scenario {s.name} (seed {s.seed})"}
    if s.weather.kind == "overcast":
        update["lighting"] = _overcast(spec.lighting)
    if s.weather.wet_roads or s.weather.kind == "rain":
        update["objects"] = [o.model_copy(update={"roughness": WET_ROAD_ROUGHNESS}) if o.class_name == "road" else o for o in spec.objects]
    return spec.model_copy(update=update)


def _hall(s: Scenario) -> SceneSpec:
    from scenes import hall

    spec = hall.build(s.scene == "eps_full", seed=s.seed)
    crowd = spec.crowd
    data = crowd.model_dump()
    if s.population.people is not None:
        data["agents"] = s.population.people
    if s.population.group_size is not None:
        data["group_size"] = s.population.group_size
    if s.crowd_step_s is not None:
        data["step_s"] = s.crowd_step_s
    data["anomalies"] = [CrowdAnomaly(type=e.type, start_s=e.start_s, duration_s=e.duration_s, person=e.entity, speed_mps=e.speed_mps).model_dump()
                         for e in s.events]
    crowd = CrowdSpec(**data)
    update: dict = {"crowd": crowd, "description": f"{spec.description} — scenario {s.name} (seed {s.seed}, {crowd.agents} people)"}
    if s.hour is not None:
        light = Lighting.at_time_of_day(s.hour).model_copy(update={"exposure_ev": spec.lighting.exposure_ev})
        update["lighting"] = _overcast(light) if s.weather.kind == "overcast" else light
    elif s.weather.kind == "overcast":
        update["lighting"] = _overcast(spec.lighting)
    if s.weather.kind in ("fog", "rain"):
        update["weather"] = _weather(s)
    return spec.model_copy(update=update)


# ---------------------------------------------------------------------------- varying


def with_overrides(scenario: Scenario, seed: int | None = None, hour: float | None = None, weather: str | None = None,
                   people: int | None = None, vehicles: int | None = None) -> Scenario:
    """The scenario with the command line's knobs (``--seed --hour --weather --people
    --vehicles``) over its own; validated again."""
    data = scenario.model_dump()
    if seed is not None:
        data["seed"] = seed
    if hour is not None:
        data["hour"] = hour
    if weather is not None:
        data["weather"]["kind"] = weather
    if people is not None:
        data["population"]["people"] = people
    if vehicles is not None:
        data["population"]["vehicles"] = vehicles
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        raise ScenarioError(f"{'.'.join(str(x) for x in err['loc']) or 'scenario'}: {err['msg']}") from exc


def vary(scenario: Scenario, runs: int, master_seed: int) -> list[Scenario]:
    """``runs`` copies of ``scenario`` with seeds drawn from ``master_seed`` (distinct, the
    same for the same master seed), each named ``<name>_run<k>``."""
    rng = random.Random(f"mss-vary/{master_seed}")
    seeds: list[int] = []
    while len(seeds) < runs:
        s = rng.randrange(2**31)
        if s not in seeds:
            seeds.append(s)
    return [scenario.model_copy(update={"seed": s, "name": f"{scenario.name}_run{k}"}) for k, s in enumerate(seeds)]


def shipped() -> dict[str, Path]:
    """The scenarios in scenes/scenarios/, by name."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml")) if not p.stem.endswith("_rig")}


__all__ = [
    "ANOMALY_TYPES", "CROWD_ANOMALIES", "Population", "Scenario", "ScenarioError", "ScenarioEvent", "ScenarioWeather",
    "TRAFFIC_ANOMALIES", "build", "load_scenario", "parse_scenario", "shipped", "vary", "with_overrides",
]


def for_scene(name: str) -> Scenario:
    """The scenario that is a shipped scene as it is (for knobs on ``mss serve --scene``)."""
    if name in ("city_day", "city_night"):
        return Scenario(name=name, scene="city", seed=TrafficSpec().seed, hour=13.0 if name == "city_day" else 22.0)
    if name in ("eps_full", "eps_lite"):
        return Scenario(name=name, scene=name, seed=0)
    raise ScenarioError(f"scene {name!r} has no scenario knobs; they work on: city_day, city_night, eps_full, eps_lite")


def shipped_names() -> list[str]:
    return list(shipped())
