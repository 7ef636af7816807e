"""run.png: the verdict in the title, numbered waypoints with start and end, collisions and
the stall marked. Checked on the matplotlib figure itself, before it becomes pixels."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from waypoint_mpc.evaluation.analysis import summarize
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.reports.run_figure import build_run_figure, run_figure
from waypoint_mpc.simulation import ExitStatus
from waypoint_mpc.world.polytope import Polytope


def _figure(outcome: RunOutcome, summary: object | None = None) -> object:
    return build_run_figure(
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


def test_a_collision_is_marked_and_failed_in_red(outcome: RunOutcome) -> None:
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
    changed = dataclasses.replace(outcome, obstacles=[post, across], summary=summary)
    fig = _figure(changed)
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


def test_a_planned_route_is_drawn_with_its_via_points(planned_outcome: RunOutcome) -> None:
    fig = build_run_figure(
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
