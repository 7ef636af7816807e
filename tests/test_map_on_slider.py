"""A mapped run's map and range returns on run.html's time slider (docs/unknown.md §5):
each frame shows exactly the voxels mapped, and the returns sensed, by its time, from time
buckets shown or hidden and the frame's own bucket's rows carried in the frame; the page's
frames carry flags and one bucket each, not the whole map per frame; and the page in a real
headless Chromium moves the map and the returns with the slider."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from test_interactive import ANIMATE_TO_FRAME, browser  # noqa: F401  (its Chromium, reused)
from test_unknown_map import MAPPED, scenario_file
from waypoint_mpc.evaluation.runs import RunOutcome, run_scenario
from waypoint_mpc.reports.interactive import (
    MAX_MAP_VOXELS,
    MAX_SENSED_POINTS,
    PLOT_DIV_ID,
    build_interactive_figure,
    frame_steps,
    map_on_slider,
    write_run_html,
)
from waypoint_mpc.scenarios.loading import load_scenario

pytestmark = pytest.mark.xdist_group("test_interactive")
"""With test_interactive's worker: its browser fixture is reused."""


def test_the_buckets_of_a_hand_case() -> None:
    # Six voxels mapped at 0.5, 0.5, 1, 2, 2 and 3.5 s; frames at 0, 1, 2, 3, 4 s. The first
    # frame not before each: 1, 1, 1, 2, 2, 4. Two buckets of about equal size end at the
    # frames of the running count's median and maximum (frames 2 and 4).
    voxels = np.array([[0, 0, 0, t] for t in (0.5, 0.5, 1.0, 2.0, 2.0, 3.5)], dtype=float)
    slider = map_on_slider(voxels, np.arange(5.0), buckets=2)
    np.testing.assert_array_equal(slider.first_frame, [1, 1, 1, 2, 2, 4])
    np.testing.assert_array_equal(slider.bucket_ends, [2, 4])
    assert [slider.bucket_of_frame(f) for f in range(5)] == [0, 0, 1, 1, 2]
    np.testing.assert_array_equal(slider.bucket_voxels(1), [0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(slider.known_at(1), [1, 1, 1, 0, 0, 0])


def test_a_long_flights_map_is_thinned_and_its_frames_carry_one_bucket_each() -> None:
    rng = np.random.default_rng(3)
    voxels = np.column_stack([rng.uniform(0, 9, (30_000, 3)), np.sort(rng.uniform(0, 60, 30_000))])
    frame_times = np.linspace(0.0, 60.0, 180)
    slider = map_on_slider(voxels, frame_times)
    assert len(slider.shown) <= MAX_MAP_VOXELS
    sizes = [int(slider.bucket_voxels(b).sum()) for b in range(len(slider.bucket_ends))]
    assert sum(sizes) == len(slider.shown)  # every voxel in one bucket
    # Equal shares (24 buckets): no bucket holds more than twice its share.
    assert max(sizes) <= 2 * len(slider.shown) / 24


def _frame_voxels(fig: Any, frame: Any, map_traces: list[int]) -> Counter[tuple[float, ...]]:
    """The points a frame shows of ``map_traces`` (the map's, or the returns'): the buckets
    it makes visible and its own bucket's data."""
    shown: Counter[tuple[float, ...]] = Counter()
    by_trace = dict(zip(frame.traces, frame.data, strict=True))
    for index in map_traces[:-1]:
        if by_trace[index].visible:
            trace = fig.data[index]
            shown.update(zip(trace.x, trace.y, trace.z, strict=True))
    own = by_trace[map_traces[-1]]
    shown.update(zip(own.x, own.y, own.z, strict=True))
    return shown


@pytest.fixture(scope="module")
def mapped(tmp_path_factory: pytest.TempPathFactory) -> RunOutcome:
    return run_scenario(load_scenario(scenario_file(tmp_path_factory.mktemp("map"), MAPPED)))


def _map_traces(fig: Any, group: str = "map") -> list[int]:
    return [i for i, t in enumerate(fig.data) if t.legendgroup == group]


def test_each_frame_shows_exactly_the_map_known_at_its_time(mapped: RunOutcome) -> None:
    result = mapped.result
    voxels = result.mapped_voxels
    assert voxels is not None and 0 < len(voxels) <= MAX_MAP_VOXELS  # none thinned here
    fig = build_interactive_figure(mapped, max_frames=40)
    steps = frame_steps(result.n_steps, 40)
    map_traces = _map_traces(fig)
    assert len(map_traces) >= 3  # some buckets and the frame's own
    # Before the slider moves, the whole map, each voxel once.
    whole = Counter(tuple(v[:3]) for v in voxels)
    drawn: Counter[tuple[float, ...]] = Counter()
    for index in map_traces:
        t = fig.data[index]
        drawn.update(zip(t.x, t.y, t.z, strict=True))
    assert drawn == whole
    grew = 0
    for frame, step in zip(fig.frames, steps, strict=True):
        known = Counter(tuple(v[:3]) for v in voxels if v[3] <= result.times[step] + 1e-6)
        assert _frame_voxels(fig, frame, map_traces) == known
        grew += len(known) > 0
    assert 0 < grew < len(steps)  # the map grows during the flight


def test_each_frame_shows_exactly_the_returns_sensed_by_its_time(mapped: RunOutcome) -> None:
    result = mapped.result
    assert result.sensed_points is not None and result.sensed_times is not None
    returns = np.column_stack([result.sensed_points, result.sensed_times])
    # By hand: the page thins the returns (in the order sensed, so in time order) evenly to
    # 5000 and each frame shows those of them sensed by its time (1 us of slack).
    assert len(returns) > MAX_SENSED_POINTS  # thinned here (about 5700 returns)
    drawn_rows = returns[:: -(-len(returns) // MAX_SENSED_POINTS)]
    fig = build_interactive_figure(mapped, max_frames=40)
    steps = frame_steps(result.n_steps, 40)
    traces = _map_traces(fig, "returns")
    assert len(traces) >= 3  # some buckets and the frame's own
    drawn: Counter[tuple[float, ...]] = Counter()
    for index in traces:
        drawn.update(zip(fig.data[index].x, fig.data[index].y, fig.data[index].z, strict=True))
    assert drawn == Counter(tuple(r[:3]) for r in drawn_rows)  # before the slider moves
    counts = []
    for frame, step in zip(fig.frames, steps, strict=True):
        by_then = drawn_rows[drawn_rows[:, 3] <= result.times[step] + 1e-6]
        assert _frame_voxels(fig, frame, traces) == Counter(tuple(r[:3]) for r in by_then)
        counts.append(len(by_then))
    assert counts == sorted(counts) and counts[0] < counts[len(counts) // 2] < counts[-1]


@pytest.mark.slow  # starts Chromium (~10 s)
def test_the_slider_moves_the_map_and_returns_in_headless_chromium(
    browser: Any,  # noqa: F811
    mapped: RunOutcome,
    tmp_path: Path,
) -> None:
    page_file = write_run_html(mapped, tmp_path / "run.html")
    fig = build_interactive_figure(mapped)
    page = browser.new_page(viewport={"width": 1600, "height": 950})
    page.goto(page_file.as_uri())
    page.wait_for_function(
        "(id) => { const gd = document.getElementById(id); return gd && gd._fullData; }",
        arg=PLOT_DIV_ID,
        timeout=30_000,
    )
    for frame in (fig.frames[len(fig.frames) // 3], fig.frames[-1]):
        page.evaluate(ANIMATE_TO_FRAME, [PLOT_DIV_ID, frame.name])
        for traces in (_map_traces(fig), _map_traces(fig, "returns")):
            # What plotly draws: each trace's visibility and its points' count.
            drawn = page.evaluate(
                "([id, idx]) => idx.map(i => { const d = document.getElementById(id)._fullData[i];"
                " return d.visible === true ? d._length : 0; })",
                [PLOT_DIV_ID, traces],
            )
            assert sum(drawn) == sum(_frame_voxels(fig, frame, traces).values())
    page.close()
