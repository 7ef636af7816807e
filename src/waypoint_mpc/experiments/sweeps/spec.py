"""The sweep specification (docs/sweeps.md): its schema, as pydantic models, and loading.

A spec describes the runs of a sweep: a base scenario (or a world generator), overrides for
every run (``set``), a Cartesian ``grid`` over key paths, ``random`` draws per run,
``repeats`` and a ``seed``; optionally several ``parts``, each such a description, that
inherit the top level. This module checks only what the spec says by itself (types,
finite numbers, ordered bounds, non-empty lists); :mod:`.plan` checks every key path and
value against the scenarios they change, before anything flies.

Every error names its field path (``grid.mission.speed.1``, ``random.mission.speed.uniform``,
``parts.0.worlds.n_obstacles``) and the offending value, as scenario errors do.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from waypoint_mpc.scenarios.problems import ScenarioError

Finite = Annotated[float, Field(allow_inf_nan=False)]

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$"
"""Names of sweeps, parts and runs: they become file names (``runs/NAME``)."""

RESERVED_KEYS = frozenset({"name"})
"""Key paths a spec may not set: a run's ``name`` is its run id (see ``run_name``)."""


class SpecError(ScenarioError):
    """A sweep spec is invalid; ``problems`` lists (field path, value, reason)."""


def _finite(value: Any, where: str = "") -> Any:
    """Refuse NaN and infinities anywhere inside a value (lists and mappings included)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{where}not a finite number ({value}); every number must be finite")
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            _finite(item, f"{where}item {i} is ")
    elif isinstance(value, dict):
        for key, item in value.items():
            _finite(item, f"{where}{key} is ")
    return value


def _key_path(key: str) -> str:
    parts = key.split(".")
    if not key or any(not p for p in parts) or any(c.isspace() or c == "=" for c in key):
        raise ValueError("a key path is dotted field names and list indices, e.g. mission.speed")
    if key in RESERVED_KEYS:
        raise ValueError("a run's name is its run id; name runs with run_name instead")
    return key


def _override(assignment: str) -> str:
    key, sep, raw = assignment.partition("=")
    if not sep:
        raise ValueError("expected key.path=value (a --set override)")
    _key_path(key.strip())
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise ValueError(f"the value is not valid YAML: {exc}") from None
    _finite(value, "the value: ")
    return assignment


def _grid_values(values: list[Any]) -> list[Any]:
    if not values:
        raise ValueError("empty grid: give at least one value (or leave the key out)")
    for i, value in enumerate(values):
        if values.index(value) != i:
            raise ValueError(
                f"value {value!r} appears twice (item {i}): use repeats to fly a point again"
            )
    return values


def _ordered(bounds: tuple[float, float] | None) -> tuple[float, float] | None:
    if bounds is not None and bounds[0] > bounds[1]:
        raise ValueError(f"inverted bounds: {bounds[0]} > {bounds[1]}; write [low, high]")
    return bounds


def _range(value: Any) -> Any:
    """``5`` is the range ``[5, 5]``."""
    return [value, value] if isinstance(value, int) and not isinstance(value, bool) else value


def _not_null(value: Any) -> Any:
    if value is None:
        raise ValueError("empty: give at least one entry, or leave the field out")
    return value


KeyPath = Annotated[str, AfterValidator(_key_path)]
Override = Annotated[str, AfterValidator(_override)]
FiniteAny = Annotated[Any, AfterValidator(_finite)]
GridValues = Annotated[list[FiniteAny], AfterValidator(_grid_values)]
Bounds = Annotated[tuple[Finite, Finite], AfterValidator(_ordered)]
IntRange = Annotated[tuple[int, int], BeforeValidator(_range)]
Name = Annotated[str, Field(pattern=NAME_PATTERN, max_length=100)]


class _Strict(BaseModel):
    model_config = ConfigDict(
        extra="forbid", frozen=True, populate_by_name=True, use_attribute_docstrings=True
    )


class NormalSpec(_Strict):
    """A normal distribution, optionally clipped (clamped) to ``clip = [low, high]``."""

    mean: Finite
    """Mean, in the unit of the field drawn."""
    std: Annotated[Finite, Field(ge=0.0)]
    """Standard deviation (>= 0), same unit."""
    clip: Bounds | None = None
    """Draws below ``low`` become ``low``, above ``high`` become ``high``."""


class Distribution(_Strict):
    """What a ``random`` key draws per run: exactly one of ``uniform``, ``normal``, ``choice``."""

    uniform: Bounds | None = None
    """``[low, high]``: uniform on the interval (floats)."""
    normal: NormalSpec | None = None
    """``{mean, std, clip}``: normal, optionally clamped."""
    choice: list[FiniteAny] | None = None
    """A list of values (any YAML), each equally likely."""

    @field_validator("choice")
    @classmethod
    def _some_choice(cls, values: list[Any] | None) -> list[Any] | None:
        if values is not None and not values:
            raise ValueError("empty choice: give at least one value")
        return values

    @model_validator(mode="after")
    def _exactly_one(self) -> Distribution:
        given = [n for n in ("uniform", "normal", "choice") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of uniform: [low, high], normal: {mean, std}, choice: [...]"
                + (f" (got {', '.join(given)})" if given else "")
            )
        return self

    def representatives(self) -> list[Any]:
        """Values that stand for the distribution when it is checked against a scenario."""
        if self.uniform is not None:
            return list(dict.fromkeys(self.uniform))
        if self.normal is not None:
            clip = list(self.normal.clip) if self.normal.clip is not None else []
            return list(dict.fromkeys([self.normal.mean, *clip]))
        return list(self.choice or [])


ObstacleKind = Literal["box", "hull", "rotated_box"]


class WorldsSpec(_Strict):
    """A random world per run, from ``waypoint_mpc.world.random_worlds.random_world`` (its
    docstring spells out the distribution); the run's seed is the world's seed."""

    size: tuple[Finite, Finite, Finite] = (60.0, 60.0, 30.0)
    """The environment box ``[0, size]`` [m]."""
    n_obstacles: IntRange = (3, 15)
    """Number of obstacles, an inclusive range ``[low, high]`` (or one number)."""
    kinds: list[ObstacleKind] = ["box", "hull", "rotated_box"]
    """Obstacle kinds to draw from."""
    n_waypoints: IntRange = (3, 7)
    """Number of waypoints, an inclusive range (or one number), at least 2."""
    leg_class: Literal["crossing", "clear", "any"] = "crossing"
    """crossing: some leg crosses an obstacle; clear: every leg keeps clear_distance; any."""
    margin: Annotated[Finite, Field(ge=0.0)] = 1.5
    """Least distance [m] of every waypoint from the obstacles and the box's faces."""
    clear_distance: Annotated[Finite, Field(ge=0.0)] = 1.0
    """Distance [m] that clear legs keep from every obstacle."""
    min_leg: Annotated[Finite, Field(gt=0.0)] | None = None
    """Least leg length [m]; null: 0.2 min(X, Y)."""
    max_tries: Annotated[int, Field(ge=1)] = 200
    """Waypoint sets drawn at most until the leg class holds."""
    n_moving: IntRange = (0, 0)
    """Moving obstacles crossing the legs (``world.random_moving``; docs/moving.md §6), an
    inclusive range (or one number); 0: none (the world as without them)."""
    moving_speed: Annotated[Finite, Field(gt=0.0, le=100.0)] = 1.5
    """The moving obstacles' top speed [m/s]."""

    @field_validator("n_obstacles", "n_moving")
    @classmethod
    def _obstacles(cls, value: tuple[int, int]) -> tuple[int, int]:
        if not 0 <= value[0] <= value[1]:
            raise ValueError("need 0 <= low <= high")
        return value

    @field_validator("n_waypoints")
    @classmethod
    def _waypoints(cls, value: tuple[int, int]) -> tuple[int, int]:
        if not 2 <= value[0] <= value[1]:
            raise ValueError("need 2 <= low <= high")
        return value

    @field_validator("kinds")
    @classmethod
    def _kinds(cls, value: list[str]) -> list[str]:
        if not value:
            raise ValueError("give at least one kind: box, hull, rotated_box")
        return value

    @model_validator(mode="after")
    def _room(self) -> WorldsSpec:
        if any(s <= 2.0 * self.margin for s in self.size):
            raise ValueError(f"every side of size must exceed 2 margin = {2 * self.margin} m")
        return self

    def arguments(self) -> dict[str, Any]:
        """Keyword arguments of ``random_world`` (after the seed), and ``moving`` those of
        ``random_moving_obstacles`` when there are moving obstacles (``worlds.draw_world``
        takes it out)."""
        return {
            "size": tuple(self.size),
            "n_obstacles": tuple(self.n_obstacles),
            "kinds": tuple(self.kinds),
            "n_waypoints": tuple(self.n_waypoints),
            "leg_class": self.leg_class,
            "margin": self.margin,
            "clear_distance": self.clear_distance,
            "min_leg": self.min_leg,
            "max_tries": self.max_tries,
        } | (
            {"moving": {"n_moving": tuple(self.n_moving), "top_speed": self.moving_speed}}
            if self.n_moving[1] > 0
            else {}
        )


class _Runs(_Strict):
    """The fields that describe runs, at the top level and in each part."""

    base: str | None = None
    """A built-in scenario name or a scenario file (relative to the spec file)."""
    set_: list[Override] = Field(default=[], alias="set")
    """``key.path=value`` overrides (YAML values, as ``--set``) applied to every run."""
    grid: Annotated[dict[KeyPath, GridValues] | None, BeforeValidator(_not_null)] = None
    """Key path -> list of values; the runs are their Cartesian product (last key fastest)."""
    random: Annotated[dict[KeyPath, Distribution] | None, BeforeValidator(_not_null)] = None
    """Key path -> distribution, drawn per run from its seed."""
    worlds: WorldsSpec | None = None
    """A random world per run (replaces the base's environment, obstacles and waypoints)."""
    run_name: str | None = None
    """Template of run ids, e.g. ``a1-v{mission.speed:g}``; fields: grid and random key
    paths, ``part``, ``repeat``, ``seed``, ``id``. Default: ``id``, a hash of the run."""

    @field_validator("grid", "random")
    @classmethod
    def _some_keys(cls, value: dict[str, Any] | None) -> dict[str, Any] | None:
        if value is not None and not value:
            raise ValueError("empty: give at least one key path, or leave the field out")
        return value


class PartSpec(_Runs):
    """One part of a sweep: its own base, overrides, grid... Fields left out are inherited
    from the top level (``set``, ``grid`` and ``random`` are merged with it)."""

    name: Name
    """Part name (the ``part`` column)."""
    description: str = ""
    """Free text."""
    repeats: Annotated[int, Field(ge=1)] | None = None
    """Runs per grid point; null: the top level's."""


class SweepSpec(_Runs):
    """A whole sweep (docs/sweeps.md)."""

    name: Name | None = None
    """Sweep name; default the spec file's name."""
    description: str = ""
    """Free text."""
    seed: Annotated[int, Field(ge=0)] = 0
    """Seed every run's seed derives from."""
    paired: bool = True
    """True: repeat r of every grid point and part gets the same seed (the same random draws
    and world: grid points compare on identical missions). False: a seed per run."""
    repeats: Annotated[int, Field(ge=1)] = 1
    """Runs per grid point (each with its own seed)."""
    parts: list[PartSpec] | None = None
    """Several parts, each a base with its own grid; default one part, the top level."""

    @field_validator("parts")
    @classmethod
    def _unique_parts(cls, parts: list[PartSpec] | None) -> list[PartSpec] | None:
        if parts is not None:
            if not parts:
                raise ValueError("give at least one part, or leave parts out")
            names = [p.name for p in parts]
            twice = sorted({n for n in names if names.count(n) > 1})
            if twice:
                raise ValueError(f"part names must be unique: {', '.join(twice)}")
        return parts

    def to_yaml(self) -> str:
        """The spec as YAML, every default filled in (fields in the documented order)."""
        data = self.model_dump(mode="json", by_alias=True, exclude_none=True)
        if "parts" in data:
            data["parts"] = [_ordered_fields(p, PART_ORDER) for p in data["parts"]]
        return yaml.safe_dump(
            _ordered_fields(data, SPEC_ORDER),
            sort_keys=False,
            default_flow_style=None,
            width=100,
        )


RUN_FIELDS = ("base", "set", "grid", "random", "worlds", "run_name")
SPEC_ORDER = ("name", "description", "seed", "paired", "repeats", *RUN_FIELDS, "parts")
PART_ORDER = ("name", "description", "repeats", *RUN_FIELDS)


def _ordered_fields(data: dict[str, Any], order: tuple[str, ...]) -> dict[str, Any]:
    return {k: data[k] for k in (*order, *data) if k in data}


# --- loading -------------------------------------------------------------------------------


def _strip(message: str) -> str:
    return message.removeprefix("Value error, ").removeprefix("Assertion failed, ")


def _known_fields(loc: tuple[Any, ...]) -> list[str] | None:
    """The fields known where an unknown field was found (``loc`` ends with its name)."""
    model: type[BaseModel] | None = SweepSpec
    nested: dict[str, type[BaseModel]] = {
        "parts": PartSpec,
        "worlds": WorldsSpec,
        "random": Distribution,
        "normal": NormalSpec,
    }
    keyed = False  # the previous part was a mapping or a list: this one is a key or index
    for part in loc[:-1]:
        if keyed:
            keyed = False
            continue
        model = nested.get(str(part))
        if model is None:
            return None
        keyed = part in ("parts", "random")
    if model is None:
        return None
    return sorted(f.alias or name for name, f in model.model_fields.items())


def problems_of(error: ValidationError, prefix: str = "") -> list[tuple[str, object, str]]:
    """(field path, value, reason) of each pydantic error, paths in ``--set`` form."""
    out: list[tuple[str, object, str]] = []
    for item in error.errors():
        loc = tuple(item["loc"])
        path = prefix + (".".join(str(p) for p in loc if p != "[key]") or "(top level)")
        reason = _strip(item["msg"])
        if item["type"] == "extra_forbidden":
            known = _known_fields(loc)
            reason = "unknown field" + (f"; known here: {', '.join(known)}" if known else "")
        out.append((path, item.get("input"), reason))
    return out


def spec_from_dict(data: object, source: str = "sweep spec") -> SweepSpec:
    """Validate raw data (from YAML) into a :class:`SweepSpec`."""
    if not isinstance(data, dict):
        raise SpecError(
            [("(top level)", type(data).__name__, "a sweep spec is a mapping of fields")], source
        )
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(problems_of(exc), source) from None


def default_name(path: Path) -> str:
    """A sweep's default name: its file's stem, with characters a file name avoids replaced."""
    stem = "".join(c if c.isalnum() or c in "_.+-" else "-" for c in path.stem)
    return stem.lstrip("._+-")[:100] or "sweep"


def builtin_spec_names() -> list[str]:
    """The sweep specs shipped with the package (``experiments/specs/*.yaml``)."""
    folder = resources.files("waypoint_mpc.experiments") / "specs"
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


def _read(text: str, source: str) -> SweepSpec:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SpecError([("(file)", source, f"not valid YAML: {exc}")], source) from None
    return spec_from_dict(data, source)


def builtin_spec(name: str) -> SweepSpec:
    """A shipped spec by name (``study``: the study's 26 runs)."""
    if name not in builtin_spec_names():
        raise SpecError(
            [("SPEC", name, f"no such file or built-in spec; built-ins: {builtin_spec_names()}")],
            name,
        )
    text = (resources.files("waypoint_mpc.experiments") / "specs" / f"{name}.yaml").read_text()
    return _read(text, name)


def load_spec(path: Path | str) -> SweepSpec:
    """Read and validate the spec file at ``path``, or the shipped spec of that name when no
    such file exists (its name defaults to the file's stem)."""
    path = Path(path)
    if not path.is_file():
        if path.suffix not in (".yaml", ".yml") and str(path) in builtin_spec_names():
            return builtin_spec(str(path))
        raise SpecError([("SPEC", str(path), "file not found")], str(path))
    spec = _read(path.read_text(), str(path))
    if spec.name is None:
        spec = spec.model_copy(update={"name": default_name(path)})
    return spec
