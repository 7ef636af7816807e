"""run.png: the verdict in the title, numbered waypoints with start and end, collisions and
the stall marked. Checked on the matplotlib figure itself, before it becomes pixels."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np

from waypoint_mpc.evaluation.analysis import ObstacleReport, summarize
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.reports.figure_files import save_png
from waypoint_mpc.reports.run_figure import (
    DRAW_ALL_AT_MOST,
    _reused_figure,
    build_run_png,
    drawn_obstacles,
    run_figure,
)
from waypoint_mpc.simulation import ExitStatus
from waypoint_mpc.world.polytope import Polytope


def _figure(outcome: RunOutcome, summary: object | None = None) -> object:
    return build_run_png(
        outcome.result,
        outcome.mission,
        outcome.obstacles,
        outcome.acceleration_box,
        "title",
        outcome.summary if summary is None else summary,  # type: ignore[arg-type]
    )


def _texts(fig: object) -> list[str]:
    ax3d = fig.axes[0]  # type: ignore[attr-defined]
    return [t.get_text().strip() for t in ax3d.texts]


def _legend(fig: object) -> list[str]:
    ax3d = fig.axes[0]  # type: ignore[attr-defined]
    return [t.get_text() for t in ax3d.get_legend().get_texts()]


def test_title_states_the_verdict_in_green_when_complete(outcome: RunOutcome) -> None:
    fig = _figure(outcome)
    title = fig._suptitle  # type: ignore[attr-defined]
    assert title.get_text() == outcome.summary.verdict_message
    assert title.get_text().startswith("complete: 3 of 3 waypoints")
    assert title.get_color() == "tab:green"


def test_waypoints_are_numbered_with_start_and_end_marked(outcome: RunOutcome) -> None:
    fig = _figure(outcome)
    assert _texts(fig) == ["1 start", "2", "3 end"]
    assert {"start", "end", "waypoints"} <= set(_legend(fig))


def _collided(outcome: RunOutcome) -> RunOutcome:
    """The same path judged against a box laid across it: it now collides."""
    pts = outcome.result.path_positions
    middle = pts[len(pts) // 2]
    post = outcome.obstacles[0]
    across = Polytope.from_box(middle - 0.3, middle + 0.3, name="crate")
    summary = summarize(
        outcome.result,
        outcome.mission,
        [post, across],
        outcome.scenario.build_controller_config().environment,
        outcome.acceleration_box,
        outcome.scenario.controller.period,
    )
    return dataclasses.replace(outcome, obstacles=[post, across], summary=summary)


def test_a_collision_is_marked_and_failed_in_red(outcome: RunOutcome) -> None:
    fig = _figure(_collided(outcome))
    title = fig._suptitle  # type: ignore[attr-defined]
    assert title.get_text().startswith("FAILED: collided with crate")
    assert title.get_color() == "tab:red"
    assert {"collision", "inside an obstacle"} <= set(_legend(fig))


def test_a_stall_is_marked_where_the_vehicle_rested(outcome: RunOutcome) -> None:
    """The flown path cut after waypoint 2 and held still for 30 s: a stall at its end."""
    r = outcome.result
    reached_2 = r.waypoint_times[1]
    keep = r.path_times <= reached_2
    rest = r.path_positions[keep][-1]
    extra = np.arange(1, 3001) * 0.01 + reached_2
    held = dataclasses.replace(
        r,
        path_times=np.concatenate([r.path_times[keep], extra]),
        path_positions=np.vstack([r.path_positions[keep], np.tile(rest, (len(extra), 1))]),
        path_velocities=np.vstack([r.path_velocities[keep], np.zeros((len(extra), 3))]),
        waypoint_times={0: 0.0, 1: reached_2},
        exit_status=ExitStatus.TIME_LIMIT,
    )
    summary = summarize(
        held,
        outcome.mission,
        outcome.obstacles,
        outcome.scenario.build_controller_config().environment,
        outcome.acceleration_box,
        outcome.scenario.controller.period,
    )
    assert summary.stall is not None
    fig = _figure(dataclasses.replace(outcome, result=held, summary=summary))
    assert any(label.startswith("stalled 3") for label in _legend(fig))
    assert "stalled" in fig._suptitle.get_text()  # type: ignore[attr-defined]


def test_run_figure_writes_a_png(outcome: RunOutcome, tmp_path: Path) -> None:
    path = run_figure(
        outcome.result,
        outcome.mission,
        outcome.obstacles,
        outcome.acceleration_box,
        "short",
        tmp_path / "run.png",
        outcome.summary,
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_reused_figure_writes_the_file_a_new_figure_writes(
    outcome: RunOutcome, planned_outcome: RunOutcome, tmp_path: Path
) -> None:
    """run_figure draws each run on its thread's figure, emptied of the run before: after a
    planned route (corridors, via-points, a longer legend), a collision (red, other
    obstacles), a run without summary (no verdict) and the plain run again, each file is
    byte for byte the one a figure of its own writes."""
    sequence = [
        (planned_outcome, planned_outcome.summary),
        (_collided(outcome), None),
        (outcome, None),
        (_collided(outcome), _collided(outcome).summary),
        (outcome, outcome.summary),
    ]
    for k, (run, summary) in enumerate(sequence):
        args = (run.result, run.mission, run.obstacles, run.acceleration_box, f"run {k}")
        corridors = run.plan.corridors
        reused = run_figure(*args, tmp_path / f"reused-{k}.png", summary, corridors)
        fresh = save_png(build_run_png(*args, summary, corridors), tmp_path / f"new-{k}.png", 110)
        assert reused.read_bytes() == fresh.read_bytes(), k
    # The comparison is between two figures: the one run_figure drew on is kept, reused.
    assert _reused_figure(3) is _reused_figure(3)
    assert len(_reused_figure(3).axes) == 4
    assert not _reused_figure(3).axes[0].lines  # emptied


def test_a_planned_route_is_drawn_with_its_via_points(planned_outcome: RunOutcome) -> None:
    fig = build_run_png(
        planned_outcome.result,
        planned_outcome.mission,
        planned_outcome.obstacles,
        planned_outcome.acceleration_box,
        "planned",
        planned_outcome.summary,
        planned_outcome.plan.corridors,
    )
    assert {"planned route", "via-points", "user's legs"} <= set(_legend(fig))
    assert _texts(fig) == ["1 start", "2", "3 end"]  # the user's waypoints only


def test_a_unicode_name_draws_without_glyph_warnings_or_boxes(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    import warnings

    from waypoint_mpc.reports.run_figure import drawable

    title = "屋根の点検 🚁 café $x$ (point-mass)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_figure(
            outcome.result,
            outcome.mission,
            outcome.obstacles,
            outcome.acceleration_box,
            title,
            tmp_path / "run.png",
            outcome.summary,
        )
    assert [str(w.message) for w in caught] == []
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"
    # What the font lacks becomes '?'; what it has (é) stays; '$' is never mathtext.
    assert drawable(title) == r"????? ? café \$x\$ (point-mass)"


# --- large worlds: only the obstacles near the flight are drawn --------------------------


def _large_world(outcome: RunOutcome) -> tuple[list[Polytope], int]:
    """The short run's post, 24 roofs 4-5 m above its path (within 10 m of it), 30 blocks
    12-20 m beside it and 300 far away: (obstacles, how many lie within 10 m)."""
    near = [
        Polytope.from_box([x, y, 5.0], [x + 0.8, y + 0.8, 6.0], name=f"roof-{i}")
        for i, (x, y) in enumerate(itertools.product(np.linspace(-2.0, 6.0, 6), [-2, 0.5, 3, 5]))
    ]
    beside = [
        Polytope.from_box([-20.0 - i % 9, y, 0.0], [-19.0 - i % 9, y + 1.0, 2.0], f"beside-{i}")
        for i, y in enumerate(np.linspace(-5.0, 8.0, 30))
    ]
    far = [
        Polytope.from_box([100.0 + 3 * i, 0.0, 0.0], [101.0 + 3 * i, 1.0, 5.0], name=f"far-{i}")
        for i in range(300)
    ]
    return [*outcome.obstacles, *near, *beside, *far], len(outcome.obstacles) + len(near)


def _obstacle_solids(fig: object) -> int:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax3d = fig.axes[0]  # type: ignore[attr-defined]
    return sum(isinstance(c, Poly3DCollection) for c in ax3d.collections)


def test_a_large_world_draws_only_the_obstacles_near_the_flight_and_says_so(
    outcome: RunOutcome,
) -> None:
    world, n_near = _large_world(outcome)
    assert len(world) > DRAW_ALL_AT_MOST
    drawn = drawn_obstacles(world, (outcome.result.path_positions, outcome.mission.waypoints))
    assert drawn.indices.tolist() == list(range(n_near))  # the post and the roofs, in order
    caption = f"showing {n_near} of {len(world)} obstacles within 10 m of the path"
    assert drawn.caption() == caption
    fig = _figure(dataclasses.replace(outcome, obstacles=world))
    assert _obstacle_solids(fig) == n_near
    assert caption in _legend(fig)
    ax3d = fig.axes[0]  # type: ignore[attr-defined]
    assert ax3d.get_xlim()[1] < 50.0 and ax3d.get_xlim()[0] > -19.0  # far ones do not count


def test_an_obstacle_the_path_met_is_drawn_however_far(outcome: RunOutcome) -> None:
    world, n_near = _large_world(outcome)
    met = ObstacleReport("far-7", True, 0.5, 0.1, 0.0)
    summary = dataclasses.replace(outcome.summary, obstacles=[*outcome.summary.obstacles, met])
    fig = _figure(dataclasses.replace(outcome, obstacles=world), summary)
    assert _obstacle_solids(fig) == n_near + 1
    assert f"showing {n_near + 1} of {len(world)} obstacles within 10 m of the path" in _legend(fig)


def test_a_larger_perception_radius_widens_what_is_drawn(outcome: RunOutcome) -> None:
    world, n_near = _large_world(outcome)
    fig = build_run_png(
        outcome.result,
        outcome.mission,
        world,
        outcome.acceleration_box,
        "wide",
        outcome.summary,
        perception_radius=30.0,
    )
    assert _obstacle_solids(fig) == n_near + 30  # the blocks beside the path too
    assert f"showing {n_near + 30} of {len(world)} obstacles within 30 m of the path" in _legend(
        fig
    )


def test_obstacles_near_a_long_diagonal_leg_are_drawn_and_those_off_it_are_not() -> None:
    """A 400 m diagonal leg: its bounding box holds the whole world, but only obstacles
    near the leg itself are drawn."""
    on_leg = [
        Polytope.from_box([t - 1, t + 4, 0.0], [t + 1, t + 6, 10.0], f"on-{i}")
        for i, t in enumerate(np.linspace(20.0, 380.0, 10))
    ]
    corners = [
        Polytope.from_box([x, y, 0.0], [x + 2.0, y + 2.0, 10.0], f"off-{i}")
        for i, (x, y) in enumerate(
            itertools.product(np.linspace(250, 390, 15), np.linspace(0, 140, 15))
        )
    ]
    world = [*on_leg, *corners]
    leg = np.array([[0.0, 0.0, 5.0], [400.0, 400.0, 5.0]])
    drawn = drawn_obstacles(world, (leg,))
    assert drawn.indices.tolist() == list(range(len(on_leg)))
    assert drawn_obstacles(world[:DRAW_ALL_AT_MOST], (leg,)).every  # a small world: all


def test_a_small_world_is_drawn_whole_without_a_caption(outcome: RunOutcome) -> None:
    far = Polytope.from_box([100.0, 0.0, 0.0], [101.0, 1.0, 5.0], name="far")
    world = [*outcome.obstacles, far]
    drawn = drawn_obstacles(world, (outcome.result.path_positions,))
    assert drawn.every and drawn.caption() is None
    fig = _figure(dataclasses.replace(outcome, obstacles=world))
    assert _obstacle_solids(fig) == 2
    assert not [label for label in _legend(fig) if label.startswith("showing")]
