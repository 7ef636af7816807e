"""The study's run list (docs/scenarios.md): its families, the grid of speeds and perception
radii, and the compact record a flown run hands back for the table and the figures.

The run list is the sweep spec shipped as ``experiments/specs/study.yaml`` (one part per
family: its base scenario, its grid of ``mission.speed`` and
``controller.perception_radius``, its run names); :func:`study_runs` expands it, and
``reproduce`` flies the runs with the sweep engine (``experiments.sweeps``)."""

from __future__ import annotations

import enum
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.sweeps.plan import PlannedRun, SweepPlan, plan_sweep
from waypoint_mpc.experiments.sweeps.spec import builtin_spec
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.sections import PlantKind
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

STUDY_SPEC = "study"
"""The shipped sweep spec that lists the study's runs (``experiments/specs/study.yaml``)."""


@functools.cache
def study_plan() -> SweepPlan:
    """The study's spec expanded: one part per family (A1, A2, B), one run per grid point."""
    return plan_sweep(builtin_spec(STUDY_SPEC), source=STUDY_SPEC, check=False)


class Family(enum.Enum):
    """The study's scenario families, each a built-in scenario varied by overrides."""

    A1 = "A1"
    A2 = "A2"
    B = "B"

    @property
    def scenario(self) -> str:
        """The built-in scenario the family varies (its part's base in the study's spec)."""
        base = next(p.base for p in study_plan().parts if p.name == self.value)
        assert base is not None
        return base

    @property
    def title(self) -> str:
        return {
            Family.A1: 'sequence A1 ("side face")',
            Family.A2: 'sequence A2 ("top face")',
            Family.B: "scenario B (roof inspection)",
        }[self]


@dataclass(frozen=True, slots=True)
class StudyRun:
    """One run of the study: a family at reference speed ``speed`` [m/s] and perception
    radius ``perception_radius`` [m], plus optional further ``overrides`` (``key.path=value``,
    e.g. a shorter ``simulation.max_time`` in tests)."""

    family: Family
    speed: float
    perception_radius: float
    overrides: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """``a1-v3-beta0.5``, ``b-beta1.5``: the run's folder under ``runs/``."""
        beta = f"beta{self.perception_radius:g}"
        if self.family is Family.B:
            return f"b-{beta}"
        return f"{self.family.value.lower()}-v{self.speed:g}-{beta}"

    def scenario_overrides(self, plant: PlantKind | None = None) -> list[str]:
        """The ``load_scenario`` overrides of this run (the name first, so that every
        written ``scenario.yaml`` and ``summary.json`` carries the run's own name)."""
        out = [
            f"name={self.name}",
            f"mission.speed={self.speed!r}",
            f"controller.perception_radius={self.perception_radius!r}",
        ]
        if plant is not None:
            out.append(f"plant={plant.value}")
        return [*out, *self.overrides]

    def load(self, plant: PlantKind | None = None) -> Scenario:
        return load_scenario(self.family.scenario, self.scenario_overrides(plant))


def study_runs() -> tuple[StudyRun, ...]:
    """All 26 runs of docs/scenarios.md, as the study's spec lists them: A1 and A2 over
    every (v, beta), then B over beta."""
    return tuple(
        StudyRun(
            Family(run.part),
            float(run.params["mission.speed"]),
            float(run.params["controller.perception_radius"]),
        )
        for run in study_plan().runs
    )


def planned_run(run: StudyRun, index: int, plant: PlantKind | None = None) -> PlannedRun:
    """``run`` as the sweep engine flies it: the part of its family (whose base is the
    family's scenario) with :meth:`StudyRun.scenario_overrides`, the name first."""
    return PlannedRun(
        index=index,
        run=run.name,
        part=run.family.value,
        repeat=0,
        seed=0,
        fingerprint=run.name,
        params={"mission.speed": run.speed, "controller.perception_radius": run.perception_radius},
        overrides=tuple(run.scenario_overrides(plant)),
        worlds=None,
    )


def select_runs(names: Sequence[str]) -> tuple[StudyRun, ...]:
    """The study's runs of the given names (as in the table, e.g. ``a2-v5-beta0.1``), in
    study order; an unknown name is refused with the list of known ones."""
    runs = study_runs()
    known = {r.name for r in runs}
    for name in names:
        if name not in known:
            raise ConfigError(
                "--only", name, f"no such run; the study's runs are {', '.join(sorted(known))}"
            )
    wanted = set(names)
    return tuple(r for r in runs if r.name in wanted)


@dataclass(frozen=True, slots=True, eq=False)
class RunRecord:
    """What a worker hands back for the figures and the table (not the whole outcome).

    Attributes:
        run: the run flown.
        summary: ``summary.json`` exactly as written (re-read from the file).
        path_positions: the plant's dense path [m] (L, 3).
        command_times: controller instants ``k T`` [s] (K,).
        accelerations: commanded accelerations ``u`` [m/s^2] (K, 3), gravity included.
        acceleration_lower, acceleration_upper: the acceleration box [m/s^2] (3,).
        waypoints: ``w_1..w_q`` [m] (q, 3).
        obstacles: the obstacles flown past.
    """

    run: StudyRun
    summary: dict[str, Any]
    path_positions: FloatArray
    command_times: FloatArray
    accelerations: FloatArray
    acceleration_lower: FloatArray
    acceleration_upper: FloatArray
    waypoints: FloatArray
    obstacles: tuple[Polytope, ...]
