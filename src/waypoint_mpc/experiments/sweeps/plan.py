"""A sweep spec expanded into its runs, every key path and value checked first.

Each part of the spec (the top level alone, or each of ``parts`` merged with the top level)
gives the runs ``grid point x repeat``, grid points in the Cartesian order of the keys as
written (last key fastest), repeats innermost. For run ``r`` of a grid point:

- its **seed** is ``derive("seed", spec.seed, r)`` when ``paired`` (the default: repeat
  ``r`` of every grid point and part gets the same draws and world), else
  ``derive("seed", spec.seed, part, grid point, r)``; ``derive`` is a BLAKE2b hash of its
  arguments as JSON, cut to 53 bits (exact as a float, so safe in any table);
- each ``random`` key ``k`` is drawn from ``Generator(PCG64(SeedSequence([seed,
  derive("key", k)])))``, one stream per key, so adding a key changes no other key's draws;
- its world, with ``worlds``, is ``random_world(seed, ...)``;
- its **fingerprint** is a hash of everything that makes the run: part name, the base
  scenario's data, the world's arguments, the seed where draws or a world use it, the
  overrides and ``r``; its **run id** is the fingerprint's first 16 hex digits, or
  ``run_name`` formatted with the run's values.

Nothing here depends on the order in which runs are flown, so neither does any result.
Before anything flies every key path is applied to the part's base (an unknown field or a
list index out of range is refused), every grid value, every bound and choice of a
distribution and every ``worlds.*`` value is validated against the scenario schema, run ids
must be unique, and the first run of each part is built in full; each problem is named by
its spec field (``grid.mission.speed.1``) in one :class:`~.spec.SpecError`.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
import string
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.sweeps.spec import (
    NAME_PATTERN,
    Distribution,
    PartSpec,
    SpecError,
    SweepSpec,
    WorldsSpec,
    problems_of,
)
from waypoint_mpc.experiments.sweeps.worlds import (
    draw_world,
    with_world,
    with_world_seeds,
    world_template,
)
from waypoint_mpc.scenarios.loading import apply_override, load_raw, scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError

MAX_SWEEP_RUNS = 100_000
"""A spec may describe at most this many runs unless the caller allows more (``sweep
--max-runs``); counted from the spec before any run is expanded (docs/sweeps.md)."""

WORLD_KEY_PREFIX = "worlds."
"""Grid and random keys under this prefix set ``worlds`` fields instead of scenario fields."""

Problem = tuple[str, object, str]


# --- deterministic hashing and values -------------------------------------------------------


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def derive(*labels: Any) -> int:
    """A 53-bit integer from the JSON of ``labels`` (BLAKE2b): the sweep's seeds."""
    digest = hashlib.blake2b(_canonical(list(labels)).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") >> 11


def file_digest(path: str) -> str:
    """BLAKE2b of a file's bytes (``"missing"`` when it cannot be read: loading the
    scenario then refuses it with the reason)."""
    digest = hashlib.blake2b(digest_size=16)
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return "missing"
    return digest.hexdigest()


def content_hash(value: Any) -> str:
    """32 hex digits (BLAKE2b-128) of ``value``'s canonical JSON."""
    return hashlib.blake2b(_canonical(value).encode(), digest_size=16).hexdigest()


def yaml_value(value: Any) -> str:
    """``value`` as YAML text that ``yaml.safe_load`` reads back as exactly ``value`` (the
    right-hand side of a ``key=value`` override)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        # PyYAML's float needs a dot before the exponent: 1e-05 would read back as a string.
        return text.replace("e", ".0e", 1) if "e" in text and "." not in text else text
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf)
    return text.removesuffix("\n...\n").strip()


def draw(distribution: Distribution, seed: int, key: str) -> Any:
    """The value of ``random`` key ``key`` in the run of ``seed``."""
    entropy = np.random.SeedSequence([seed, derive("key", key)])
    rng = np.random.Generator(np.random.PCG64(entropy))
    if distribution.uniform is not None:
        return float(rng.uniform(*distribution.uniform))
    if distribution.normal is not None:
        n = distribution.normal
        value = float(rng.normal(n.mean, n.std))
        return value if n.clip is None else float(min(max(value, n.clip[0]), n.clip[1]))
    options = distribution.choice or []
    return copy.deepcopy(options[int(rng.integers(len(options)))])


# --- the plan ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Start:
    """Where a part's runs start: raw scenario ``data`` (the base's, or a world-only
    template), its ``source`` label for error messages, and whether each run draws a world
    into it."""

    data: dict[str, Any]
    source: str
    worlds: bool


@dataclass(frozen=True, slots=True)
class PlannedRun:
    """One run of a sweep.

    Attributes:
        index: position in spec order (the row order of the results).
        run: run id (a file name: ``runs/RUN``).
        part: the part it belongs to (the key of its :class:`Start`).
        repeat: repeat index ``r`` (0-based) at its grid point.
        seed: its seed (random draws and world).
        fingerprint: hash of everything that makes the run (resume compares it).
        params: its grid and random values by key path, as table values.
        overrides: the scenario overrides in order, ``name=RUN`` first.
        worlds: ``random_world`` keyword arguments (after the seed), or None (no world).
    """

    index: int
    run: str
    part: str
    repeat: int
    seed: int
    fingerprint: str
    params: dict[str, Any]
    overrides: tuple[str, ...]
    worlds: dict[str, Any] | None


@dataclass(frozen=True, slots=True)
class Part:
    """A part of the spec with the top level merged in (``base`` resolved: a built-in
    name or an absolute path; None for a world-only part)."""

    name: str
    prefix: str
    base: str | None
    start: Start
    set_: tuple[str, ...]
    grid: dict[str, list[Any]]
    random: dict[str, Distribution]
    worlds: WorldsSpec | None
    repeats: int
    run_name: str | None


@dataclass(frozen=True, slots=True)
class SweepPlan:
    """A checked spec and its runs, in spec order.

    Attributes:
        spec: the spec, bases resolved (what ``spec.yaml`` holds).
        parts: its parts.
        runs: every run.
        parameters: the grid and random key paths (table columns), in spec order.
        kinds: each parameter's column type: bool, int, float, str or json.
    """

    spec: SweepSpec
    parts: tuple[Part, ...]
    runs: tuple[PlannedRun, ...]
    parameters: tuple[str, ...]
    kinds: dict[str, str]

    @property
    def name(self) -> str:
        return self.spec.name or "sweep"

    @property
    def starts(self) -> dict[str, Start]:
        return {p.name: p.start for p in self.parts}

    def resolved_yaml(self) -> str:
        return self.spec.to_yaml()


def _kind_of(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    return "str" if isinstance(value, str) else "json"


def _value_kind(values: Iterable[Any]) -> str:
    """The column type of a parameter taking ``values``: int and float mix into float, any
    other mix into JSON text."""
    kinds = {_kind_of(v) for v in values if v is not None}
    if not kinds:
        return "float"
    if len(kinds) == 1:
        return kinds.pop()
    return "float" if kinds == {"int", "float"} else "json"


def _merge_kinds(a: str | None, b: str) -> str:
    if a is None or a == b:
        return b
    return "float" if {a, b} == {"int", "float"} else "json"


def column_value(kind: str, value: Any) -> Any:
    """A parameter value as its column holds it."""
    if value is None:
        return None
    if kind == "float":
        return float(value)
    if kind == "json":
        return _canonical(value)
    return value


class _Template(string.Formatter):
    """``str.format`` with dotted field names looked up whole (``{mission.speed:g}``)."""

    def get_field(self, field_name: str, args: Sequence[Any], kwargs: Mapping[str, Any]) -> Any:
        return kwargs[field_name], field_name


# --- checking a part against its base -------------------------------------------------------


def _scenario_problems(exc: ScenarioError) -> str:
    return "; ".join(f"{p} = {v!r}: {r}" for p, v, r in exc.problems)


def _build_problems(data: dict[str, Any], source: str, build: bool) -> ScenarioError | None:
    try:
        scenario_from_dict(data, source, build=build)
    except ScenarioError as exc:
        return exc
    return None


def _check_worlds_key(
    part: Part, kind: str, key: str, values: Sequence[Any], grid: bool
) -> list[Problem]:
    where = f"{part.prefix}{kind}.{key}"
    field = key.removeprefix(WORLD_KEY_PREFIX)
    if part.worlds is None:
        return [(where, key, "worlds.* keys need a worlds section")]
    if field not in WorldsSpec.model_fields:
        known = ", ".join(sorted(WorldsSpec.model_fields))
        return [(where, key, f"unknown worlds field; known: {known}")]
    out: list[Problem] = []
    for i, value in enumerate(values):
        try:
            WorldsSpec.model_validate({**part.worlds.model_dump(), field: value})
        except ValidationError as exc:
            reason = "; ".join(r for _, _, r in problems_of(exc))
            out.append((f"{where}.{i}" if grid else where, value, reason))
    return out


def _keys_and_values(part: Part) -> list[tuple[str, str, list[Any], bool]]:
    """(kind, key, values to check, is a grid key) for every key of the part."""
    out = [("grid", k, list(v), True) for k, v in part.grid.items()]
    out += [("random", k, d.representatives(), False) for k, d in part.random.items()]
    return out


def _assign(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    return apply_override(data, f"{key}={yaml_value(value)}")


def _check_part(part: Part, seed: int) -> list[Problem]:
    """Every key path and value of ``part`` against its base; empty when all is well.

    Each value is applied to the part's first grid point (every key at its first value:
    a point that is flown, so cross-field checks see what a run sees) and the scenario is
    built in full, so values the model refuses (a speed <= 0) are refused here too.
    """
    template = part.start.data
    if part.start.worlds:
        assert part.worlds is not None
        try:
            template = with_world(template, draw_world(seed, part.worlds.arguments()))
        except ConfigError as exc:
            return [(f"{part.prefix}worlds", exc.value, f"{exc.field}: {exc.reason}")]
    source = part.start.source
    if part.base is not None:
        error = _build_problems(template, source, build=False)
        if error is not None:
            return [(f"{part.prefix}base", part.base, _scenario_problems(error))]
    problems: list[Problem] = []
    for i, assignment in enumerate(part.set_):
        try:
            template = apply_override(template, assignment)
        except ScenarioError as exc:
            problems.append((f"{part.prefix}set.{i}", assignment, f"{exc.field}: {exc.reason}"))
    if problems:
        return problems
    error = _build_problems(template, source, build=False)
    if error is not None:
        return [(f"{part.prefix}set", list(part.set_), _scenario_problems(error))]
    error = _build_problems(template, source, build=True)
    if error is not None:
        if part.set_:
            return [(f"{part.prefix}set", list(part.set_), _scenario_problems(error))]
        return [(f"{part.prefix}base", part.base, _scenario_problems(error))]
    checks = _keys_and_values(part)
    first = template
    for kind, key, values, grid in checks:
        where = f"{part.prefix}{kind}.{key}"
        if kind == "random" and key in part.grid:
            problems.append((where, key, "is also a grid key"))
            continue
        if key.startswith(WORLD_KEY_PREFIX):
            problems += _check_worlds_key(part, kind, key, values, grid)
            continue
        try:
            first = _assign(first, key, values[0])
        except ScenarioError as exc:  # the path, not the value
            problems.append((where, key, f"{exc.field}: {exc.reason}"))
    if problems:
        return problems
    error = _build_problems(first, source, build=True)
    if error is not None:  # name the keys whose first value alone is refused, if any
        for kind, key, values, grid in checks:
            if not key.startswith(WORLD_KEY_PREFIX):
                alone = _build_problems(_assign(template, key, values[0]), source, build=True)
                if alone is not None:
                    where = f"{part.prefix}{kind}.{key}" + (".0" if grid else "")
                    problems.append((where, values[0], _scenario_problems(alone)))
        if problems:
            return problems
        where = f"{part.prefix}{'grid' if part.grid else 'random'}"
        firsts = {k: v[0] for _, k, v, _ in checks if not k.startswith(WORLD_KEY_PREFIX)}
        return [(where, firsts, f"every key at its first value: {_scenario_problems(error)}")]
    for kind, key, values, grid in checks:
        if key.startswith(WORLD_KEY_PREFIX):
            continue
        for i, value in enumerate(values[1:], start=1):
            error = _build_problems(_assign(first, key, value), source, build=True)
            if error is not None:
                where = f"{part.prefix}{kind}.{key}" + (f".{i}" if grid else "")
                problems.append((where, value, _scenario_problems(error)))
    return problems


@dataclass(frozen=True, slots=True)
class _Base:
    label: str
    data: dict[str, Any]
    source: str


def _resolve_base(base: str, spec_dir: Path, where: str, problems: list[Problem]) -> _Base | None:
    """A base scenario (a built-in name, or a file relative to ``spec_dir``), or None with
    the problem appended to ``problems``."""
    path = Path(base).expanduser()
    if not path.is_absolute():
        path = spec_dir / path
    try:
        if path.suffix in (".yaml", ".yml") or path.exists():
            data, source = load_raw(str(path))
            return _Base(str(path.resolve()), data, source)
        data, source = load_raw(base)
    except ScenarioError as exc:
        reason = exc.reason if exc.field in ("scenario", "(file)", "(top level)") else str(exc)
        problems.append((where, base, reason))
        return None
    return _Base(base, data, source)


def _first_run_problems(part: Part, run: PlannedRun) -> list[Problem]:
    """Build the part's first run in full (the checks that need the whole scenario)."""
    data = part.start.data
    try:
        if run.worlds is not None:
            data = with_world(data, draw_world(run.seed, run.worlds))
        for assignment in run.overrides:
            data = apply_override(data, assignment)
        if run.worlds is not None:
            data = with_world_seeds(data, run.seed)  # as the run flies it (tasks.fly)
        scenario_from_dict(data, part.start.source, build=True)
    except ScenarioError as exc:
        return [(f"{part.prefix}(first run {run.run}): {p}", v, r) for p, v, r in exc.problems]
    except ConfigError as exc:
        return [(f"{part.prefix}(first run {run.run}): {exc.field}", exc.value, exc.reason)]
    return []


# --- expansion ---------------------------------------------------------------------------------


def _parts(spec: SweepSpec, spec_dir: Path) -> tuple[list[Part], list[Problem], SweepSpec]:
    """The spec's parts with the top level merged in, their bases loaded, and the spec with
    every base resolved."""
    problems: list[Problem] = []
    top = None if spec.base is None else _resolve_base(spec.base, spec_dir, "base", problems)
    given: list[tuple[str, PartSpec | None]] = (
        [(f"parts.{i}.", p) for i, p in enumerate(spec.parts)] if spec.parts else [("", None)]
    )
    parts: list[Part] = []
    resolved_parts: list[PartSpec] = []
    for prefix, p in given:
        own = p.base if p is not None else None
        base = top if own is None else _resolve_base(own, spec_dir, f"{prefix}base", problems)
        worlds = (p.worlds if p is not None else None) or spec.worlds
        if p is not None:
            resolved_parts.append(p.model_copy(update={"base": base.label}) if own and base else p)
        if (own or spec.base) is not None and base is None:
            continue  # its base is refused
        if base is None and worlds is None:
            problems.append((f"{prefix}base", None, "give a base scenario or worlds"))
            continue
        if base is not None:
            start = Start(data=base.data, source=base.source, worlds=worlds is not None)
        else:
            assert worlds is not None
            try:
                sample = draw_world(derive("template", spec.seed), worlds.arguments())
            except ConfigError as exc:
                problems.append((f"{prefix}worlds", exc.value, f"{exc.field}: {exc.reason}"))
                continue
            start = Start(data=world_template(sample), source="worlds", worlds=True)
        parts.append(
            Part(
                name=p.name if p is not None else (spec.name or "sweep"),
                prefix=prefix,
                base=None if base is None else base.label,
                start=start,
                set_=(*spec.set_, *(p.set_ if p is not None else ())),
                grid={**(spec.grid or {}), **((p.grid if p is not None else None) or {})},
                random={**(spec.random or {}), **((p.random if p is not None else None) or {})},
                worlds=worlds,
                repeats=(p.repeats if p is not None else None) or spec.repeats,
                run_name=(p.run_name if p is not None else None) or spec.run_name,
            )
        )
    resolved = spec.model_copy(
        update={
            "base": None if top is None else top.label,
            "parts": resolved_parts if spec.parts else None,
        }
    )
    return parts, problems, resolved


def _run_seed(spec: SweepSpec, part: str, point: list[list[Any]], repeat: int) -> int:
    if spec.paired:
        return derive("seed", spec.seed, repeat)
    return derive("seed", spec.seed, part, point, repeat)


def _expand(
    spec: SweepSpec, part: Part, first_index: int, kinds: Mapping[str, str]
) -> tuple[list[PlannedRun], list[Problem]]:
    keys = list(part.grid)
    texts = {k: [yaml_value(v) for v in part.grid[k]] for k in keys}
    choice_texts = {
        k: {_canonical(v): yaml_value(v) for v in d.choice}
        for k, d in part.random.items()
        if d.choice is not None
    }
    base_hash = content_hash(part.start.data) if part.base is not None else "worlds"
    # The obstacles of an obstacles file make the run as much as the file's path does:
    # an edited file must not be taken for the runs already in the results.
    files = [part.start.data.get("obstacles_file")] + [
        o.split("=", 1)[1] for o in part.set_ if o.startswith("obstacles_file=")
    ]
    digests = [file_digest(f) for f in files if isinstance(f, str)]
    if digests:
        base_hash = content_hash([base_hash, *digests])
    uses_seed = bool(part.random) or part.worlds is not None
    worlds_default = part.worlds.model_dump() if part.worlds is not None else None
    worlds_plain = part.worlds.arguments() if part.worlds is not None else None
    world_keys = [k for k in (*part.grid, *part.random) if k.startswith(WORLD_KEY_PREFIX)]
    runs: list[PlannedRun] = []
    problems: list[Problem] = []
    formatter = _Template()
    ranges = [range(len(part.grid[k])) for k in keys]
    for point_index in itertools.product(*ranges):
        point = {k: part.grid[k][i] for k, i in zip(keys, point_index, strict=True)}
        point_items = [[k, v] for k, v in point.items()]
        body = list(part.set_)
        for k, i in zip(keys, point_index, strict=True):
            if not k.startswith(WORLD_KEY_PREFIX):
                body.append(f"{k}={texts[k][i]}")
        for repeat in range(part.repeats):
            seed = _run_seed(spec, part.name, point_items, repeat)
            drawn = {k: draw(d, seed, k) for k, d in part.random.items()}
            overrides = list(body)
            for k, v in drawn.items():
                if not k.startswith(WORLD_KEY_PREFIX):
                    text = choice_texts[k][_canonical(v)] if k in choice_texts else None
                    overrides.append(f"{k}={text if text is not None else yaml_value(v)}")
            values = {**point, **drawn}
            worlds: dict[str, Any] | None = worlds_plain
            if worlds_default is not None and world_keys:
                fields = {k.removeprefix(WORLD_KEY_PREFIX): values[k] for k in world_keys}
                worlds = WorldsSpec.model_validate({**worlds_default, **fields}).arguments()
            fingerprint = content_hash(
                {
                    "part": part.name,
                    "base": base_hash,
                    "worlds": worlds,
                    "seed": seed if uses_seed else None,
                    "overrides": overrides,
                    "repeat": repeat,
                }
            )
            run_id = fingerprint[:16]
            if part.run_name is not None:
                fields_ = {
                    **values,
                    "part": part.name,
                    "repeat": repeat,
                    "seed": seed,
                    "id": run_id,
                }
                try:
                    run_id = formatter.format(part.run_name, **fields_)
                except (KeyError, ValueError, IndexError, TypeError) as exc:
                    known = ", ".join(sorted(fields_))
                    reason = f"cannot be formatted ({type(exc).__name__}: {exc}); fields: {known}"
                    return [], [(f"{part.prefix}run_name", part.run_name, reason)]
                if not _is_name(run_id):
                    return [], [
                        (
                            f"{part.prefix}run_name",
                            part.run_name,
                            f"gives {run_id!r}: a run id must match {NAME_PATTERN}",
                        )
                    ]
            runs.append(
                PlannedRun(
                    index=first_index + len(runs),
                    run=run_id,
                    part=part.name,
                    repeat=repeat,
                    seed=seed,
                    fingerprint=fingerprint,
                    params={k: column_value(kinds[k], v) for k, v in values.items()},
                    overrides=(f"name={yaml_value(run_id)}", *overrides),
                    worlds=worlds,
                )
            )
    return runs, problems


def _is_name(text: str) -> bool:
    return bool(re.fullmatch(NAME_PATTERN, text)) and len(text) <= 100


def _parameter_kinds(parts: Sequence[Part]) -> dict[str, str]:
    kinds: dict[str, str] = {}
    for part in parts:
        for key, values in part.grid.items():
            kinds[key] = _merge_kinds(kinds.get(key), _value_kind(values))
        for key, d in part.random.items():
            kind = _value_kind(d.choice) if d.choice is not None else "float"
            kinds[key] = _merge_kinds(kinds.get(key), kind)
    return kinds


def spec_size(spec: SweepSpec) -> int:
    """The number of runs ``spec`` describes (grid points x repeats, over its parts),
    counted from the spec alone: nothing is expanded."""
    total = 0
    parts: list[PartSpec | None] = list(spec.parts) if spec.parts else [None]
    for p in parts:
        grid = {**(spec.grid or {}), **((p.grid if p is not None else None) or {})}
        repeats = (p.repeats if p is not None else None) or spec.repeats
        total += math.prod(len(values) for values in grid.values()) * repeats
    return total


def plan_sweep(
    spec: SweepSpec,
    spec_dir: Path = Path("."),
    source: str = "sweep spec",
    check: bool = True,
    max_runs: int = MAX_SWEEP_RUNS,
) -> SweepPlan:
    """Expand ``spec`` into its runs, refusing it (:class:`SpecError`, every problem named
    by its spec field) if any key path, value, bound or run id is wrong, or if it describes
    more than ``max_runs`` runs (checked first, from the spec's size). Bases given as files
    are read relative to ``spec_dir``. ``check=False`` skips the checks against the
    scenarios (for a spec known to be good: the shipped study)."""
    size = spec_size(spec)
    if size > max_runs:
        counts = " x ".join(f"{len(v)} ({k})" for k, v in (spec.grid or {}).items()) or "its parts"
        raise SpecError(
            [
                (
                    "grid",
                    f"{size} runs",
                    f"the spec describes {size} runs ({counts}, x {spec.repeats} repeats); "
                    f"a sweep may fly at most {max_runs}: shrink the grid or repeats, or "
                    "pass --max-runs N to allow more",
                )
            ],
            source,
        )
    parts, problems, resolved = _parts(spec, Path(spec_dir))
    if not problems and check:
        for part in parts:
            point = [[k, v[0]] for k, v in part.grid.items()]
            problems += _check_part(part, _run_seed(spec, part.name, point, 0))
    if problems:
        raise SpecError(problems, source)
    kinds = _parameter_kinds(parts)
    runs: list[PlannedRun] = []
    for part in parts:
        expanded, part_problems = _expand(spec, part, len(runs), kinds)
        problems += part_problems
        runs += expanded
    seen: dict[str, PlannedRun] = {}
    for run in runs:
        twin = seen.setdefault(run.run, run)
        if twin is not run:
            part = next(p for p in parts if p.name == run.part)
            problems.append(
                (
                    f"{part.prefix}run_name",
                    part.run_name,
                    f"gives the run id {run.run!r} to more than one run; add fields that "
                    "differ between them (e.g. {repeat})",
                )
            )
            break
    if not problems and check:
        for part in parts:
            first = next(r for r in runs if r.part == part.name)
            problems += _first_run_problems(part, first)
    if problems:
        raise SpecError(problems, source)
    parameters = list(dict.fromkeys(k for p in parts for k in (*p.grid, *p.random)))
    return SweepPlan(
        spec=resolved,
        parts=tuple(parts),
        runs=tuple(runs),
        parameters=tuple(parameters),
        kinds={k: kinds[k] for k in parameters},
    )


def _shipped_specs_folder() -> Path:
    """The folder of the shipped specs, for their relative bases (``.`` if not on disk)."""
    from importlib import resources

    folder = Path(str(resources.files("waypoint_mpc.experiments") / "specs"))
    return folder if folder.is_dir() else Path(".")


def load_plan(path: Path | str, check: bool = True, max_runs: int = MAX_SWEEP_RUNS) -> SweepPlan:
    """Read, validate and expand the spec file at ``path`` (bases relative to its folder),
    or the shipped spec of that name (``study``); at most ``max_runs`` runs."""
    from waypoint_mpc.experiments.sweeps.spec import load_spec

    spec = load_spec(path)
    path = Path(path)
    # A shipped spec's relative bases are beside it (experiments/specs/, e.g. fleet/).
    folder = path.resolve().parent if path.is_file() else _shipped_specs_folder()
    return plan_sweep(spec, folder, str(path), check=check, max_runs=max_runs)
