"""The interactive page of a run: its figure and file (fast), its wiring into the results
folder and the CLI, and the page opened in a real headless Chromium (WebGL rendered, no
errors, the slider moves the vehicle, no network use).

The browser part skips when Chromium or Playwright is missing, unless
``WAYPOINT_MPC_REQUIRE_BROWSER=1`` (CI), where it fails instead.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc.cli import app
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.reports.interactive import (
    CAMERA_EYE,
    MAX_FRAMES,
    PLOT_DIV_ID,
    build_interactive_figure,
    frame_steps,
    write_run_html,
)
from waypoint_mpc.reports.run_folder import RESULT_FILES, write_outputs
from waypoint_mpc.world.polytope import Polytope

pytestmark = pytest.mark.xdist_group("test_interactive")
"""One pytest-xdist worker runs the whole module (``--dist loadgroup``): its pages and the
browser (module fixtures) are made once."""

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
CHROMIUM = "/usr/bin/chromium"
REQUIRE_BROWSER = os.environ.get("WAYPOINT_MPC_REQUIRE_BROWSER") == "1"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",  # CI runs as root
    "--disable-gpu",
    # No GPU: WebGL through ANGLE on SwiftShader (software), which headless refuses
    # without the "unsafe" opt-in.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = {"width": 1600, "height": 950}
ANIMATE_TO_FRAME = """async ([id, name]) => {
    const options = {frame: {duration: 0, redraw: true}, transition: {duration: 0},
                     mode: 'immediate'};
    for (let attempt = 1; ; attempt++) {
        try { return await Plotly.animate(id, [name], options); }
        catch (reason) { if (attempt === 3) throw new Error('animate: ' + reason); }
    }
}"""
"""Jump the slider to frame ``name`` of the figure ``id``. Plotly.animate rejects (with no
reason) when another redraw interrupts it, which headless Chromium's first resize sometimes
does: try again, a failure is a real one."""


@pytest.fixture(scope="module")
def page_file(outcome: RunOutcome, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run_html(outcome, tmp_path_factory.mktemp("html") / "run.html")


@pytest.fixture(scope="module")
def html(page_file: Path) -> str:
    return page_file.read_text(encoding="utf-8")


# --- the figure and the file -------------------------------------------------------------


def test_frame_steps_are_evenly_spread_and_keep_first_and_last() -> None:
    np.testing.assert_array_equal(frame_steps(5), [0, 1, 2, 3, 4])
    steps = frame_steps(560)
    assert len(steps) == MAX_FRAMES
    assert (steps[0], steps[-1]) == (0, 559)
    assert np.all(np.diff(steps) > 0)
    assert len(frame_steps(0)) == 0


def test_figure_holds_one_mesh_per_obstacle_the_path_and_the_waypoints(
    outcome: RunOutcome,
) -> None:
    fig = build_interactive_figure(outcome)
    by_name: dict[str, Any] = {}
    for t in fig.data:  # the first of a name (the path has a legend proxy after it)
        by_name.setdefault(t.name, t)
    meshes = [t for t in fig.data if t.type == "mesh3d" and t.name.startswith("obstacle: ")]
    assert [t.name for t in meshes] == [f"obstacle: {o.name}" for o in outcome.obstacles]
    for mesh, obstacle in zip(meshes, outcome.obstacles, strict=True):
        # A box: 6 quadrilateral faces, 2 triangles each, on the polytope's own vertices.
        assert len(mesh.i) == 2 * len(obstacle.faces())
        corners = np.unique(np.stack([mesh.x, mesh.y, mesh.z], axis=1), axis=0)
        np.testing.assert_allclose(corners, np.unique(obstacle.vertices, axis=0))
    path = by_name["path (colour = speed)"]
    np.testing.assert_array_equal(path.x, outcome.result.path_positions[:, 0])
    speed = np.linalg.norm(outcome.result.path_velocities, axis=1)
    np.testing.assert_allclose(path.line.color, speed)
    assert path.line.showscale
    waypoints = by_name["waypoints"]
    assert list(waypoints.text) == ["1", "2", "3"]
    np.testing.assert_array_equal(waypoints.z, outcome.mission.waypoints[:, 2])
    assert by_name["reference polyline"].line.dash == "dash"
    balls = next(t for t in fig.data if t.name.startswith("detection balls"))
    radius = outcome.mission.detection_radius
    ball_points = np.stack([balls.x, balls.y, balls.z], axis=1).reshape(3, -1, 3)
    distances = np.linalg.norm(ball_points - outcome.mission.waypoints[:, None, :], axis=2)
    np.testing.assert_allclose(distances, radius)
    assert fig.layout.scene.aspectmode == "data"


def test_figure_has_commands_with_limits_and_speed_with_reference(outcome: RunOutcome) -> None:
    fig = build_interactive_figure(outcome)
    commands = [t for t in fig.data if t.name == "commanded u"]
    assert len(commands) == 3
    for i, trace in enumerate(commands):
        np.testing.assert_array_equal(trace.y, outcome.result.accelerations[:, i])
    limits = [np.asarray(t.y, dtype=float) for t in fig.data if t.name == "limits"]
    box = outcome.acceleration_box
    assert len(limits) == 6  # lower and upper per axis
    # The default thrust limit is the tilt pyramid: u_z's bounds are constant, those of
    # u_x and u_y move with u_z, -+ k (u_z + g) (docs/method.md §8.2).
    assert box.pyramid
    u_z = outcome.result.accelerations[:, 2]
    for i in range(2):
        half = box.lateral_slope * (u_z + 9.81)
        np.testing.assert_allclose(limits[2 * i], -half, rtol=0, atol=1e-12)
        np.testing.assert_allclose(limits[2 * i + 1], half, rtol=0, atol=1e-12)
    assert set(limits[4]) == {box.lower[2]} and set(limits[5]) == {box.upper[2]}
    reference = next(t for t in fig.data if t.name.startswith("reference speed"))
    assert set(reference.y) == {outcome.mission.speed}
    titles = {fig.layout[name].title.text for name in fig.layout if name.startswith("yaxis")}
    assert {"u_x [m/s²]", "u_y [m/s²]", "u_z [m/s²]", "|v| [m/s]"} <= titles


def test_frames_show_the_vehicle_and_its_predicted_horizon(outcome: RunOutcome) -> None:
    fig = build_interactive_figure(outcome)
    result = outcome.result
    assert len(fig.frames) == len(frame_steps(result.n_steps))
    assert len(fig.layout.sliders[0].steps) == len(fig.frames)
    names = [t.name for t in fig.data]
    frame = fig.frames[len(fig.frames) // 2]
    k = int(frame.name)
    moved = dict(zip([names[i] for i in frame.traces], frame.data, strict=True))
    np.testing.assert_array_equal(
        np.stack([moved["vehicle"].x, moved["vehicle"].y, moved["vehicle"].z], axis=1),
        result.positions[k : k + 1],
    )
    horizon = moved["predicted horizon"]
    np.testing.assert_array_equal(horizon.z[1:], result.predictions[k][:, 2])
    assert len(horizon.x) == result.predictions.shape[1] + 1


def test_initial_view_turns_away_from_an_obstacle_hiding_a_waypoint(outcome: RunOutcome) -> None:
    fig = build_interactive_figure(outcome)
    eye = fig.layout.scene.camera.eye
    chosen = np.array([eye.x, eye.y, eye.z])
    w = outcome.mission.waypoints
    path = outcome.result.path_positions
    everything = np.vstack([path, w, outcome.obstacles[0].vertices])
    pad = outcome.mission.detection_radius + 0.5
    lo, hi = everything.min(axis=0) - pad, everything.max(axis=0) + pad
    centre, size = (lo + hi) / 2.0, float((hi - lo).max())

    def hidden_waypoints(view: np.ndarray) -> int:
        origin = np.broadcast_to(centre + view * size, w.shape)
        return int((outcome.obstacles[0].segment_overlap(origin, w) > 0.0).sum())

    # From the preferred south-west view the post stands in front of waypoint 3.
    assert hidden_waypoints(np.array(CAMERA_EYE)) == 1
    assert hidden_waypoints(chosen) == 0
    assert chosen[2] == CAMERA_EYE[2]  # turned about the vertical only
    assert np.hypot(*chosen[:2]) == pytest.approx(np.hypot(*CAMERA_EYE[:2]))


def test_title_states_scenario_plant_and_verdict(outcome: RunOutcome) -> None:
    title = build_interactive_figure(outcome).layout.title.text
    assert "short" in title and "point-mass" in title
    assert outcome.summary.verdict_message in title
    assert "complete: 3 of 3 waypoints, no collision" in title
    assert f"mission time {outcome.summary.mission_time_s:.1f} s" in title


def test_page_is_self_contained_with_no_external_scripts(html: str, page_file: Path) -> None:
    tags = re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", html, flags=re.IGNORECASE)
    assert tags, "the page has no script tag at all"
    for tag in tags:
        assert not re.search(r"\b(?:src|href)\s*=", tag, flags=re.IGNORECASE), tag
    # (plotly.js itself mentions cdn.plot.ly, as a default for geo maps, never fetched here;
    # the browser test below refuses every network request.)
    assert "plotly.js v" in html  # the library itself, inlined
    assert f'id="{PLOT_DIV_ID}"' in html
    assert '"name":"obstacle: post"' in html
    # plotly.js alone is ~3.5-5 MB; the run's data adds little.
    assert 2e6 < page_file.stat().st_size < 8e6


def test_missing_plotly_is_a_config_error_saying_how_to_install(
    outcome: RunOutcome, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)  # import fails
    with pytest.raises(ConfigError, match=r"pip install 'waypoint-mpc\[html\]'"):
        write_run_html(outcome, tmp_path / "run.html")
    assert not (tmp_path / "run.html").exists()


# --- wiring: the results folder and the CLI -----------------------------------------------


def test_write_outputs_with_html_adds_run_html(outcome: RunOutcome, tmp_path: Path) -> None:
    assert "run.html" in RESULT_FILES
    files = write_outputs(outcome, tmp_path / "run", figure=False, html=True)
    assert "run.html" in {f.name for f in files}
    assert (tmp_path / "run" / "run.html").read_text(encoding="utf-8").startswith("<!doctype html>")
    # Off by default.
    plain = write_outputs(outcome, tmp_path / "plain", figure=False)
    assert "run.html" not in {f.name for f in plain}


def test_failed_html_write_leaves_nothing_behind(
    outcome: RunOutcome, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)
    with pytest.raises(ConfigError):
        write_outputs(outcome, tmp_path / "deep" / "run", figure=False, html=True)
    assert list(tmp_path.iterdir()) == []


def test_cli_run_html_writes_the_page(tmp_path: Path) -> None:
    short = tmp_path / "short.yaml"
    short.write_text(SHORT)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(short), "--out", str(out), "--html"])
    assert result.exit_code == 0, result.output
    assert (out / "run.html").is_file()
    assert "run.html" in result.output


def test_cli_run_html_without_plotly_fails_before_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    short = tmp_path / "short.yaml"
    short.write_text(SHORT)
    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(short), "--out", str(out), "--html"])
    assert result.exit_code == 2
    assert "pip install 'waypoint-mpc[html]'" in " ".join(result.output.split())
    assert not out.exists()


# --- the page in a real browser -------------------------------------------------------------


def _unavailable(reason: str) -> None:
    if REQUIRE_BROWSER:
        pytest.fail(f"{reason} (WAYPOINT_MPC_REQUIRE_BROWSER=1: the browser test must run)")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        _unavailable(f"no Chromium at {CHROMIUM} (Debian: apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (pip install -e '.[test]')")
    with sync_playwright() as pw:
        launched = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield launched
        finally:
            launched.close()


def _scene_pixels(page: Any) -> np.ndarray:
    """A screenshot of the 3-D scene's own rectangle, as an (h, w, 3) uint8 array."""
    from io import BytesIO

    from PIL import Image

    box = page.evaluate(
        """(id) => {
            const r = document.getElementById(id)._fullLayout.scene._scene.container
                .getBoundingClientRect();
            return {x: r.x, y: r.y, width: r.width, height: r.height};
        }""",
        PLOT_DIV_ID,
    )
    png = page.screenshot(clip=box)
    return np.asarray(Image.open(BytesIO(png)).convert("RGB"))


def _distinct_colours(pixels: np.ndarray) -> int:
    return len(np.unique(pixels.reshape(-1, 3), axis=0))


@pytest.mark.slow  # starts Chromium (~10 s); the page's contents are checked in the fast ones
def test_page_renders_in_headless_chromium_and_the_slider_moves_the_vehicle(
    browser: Any, page_file: Path, outcome: RunOutcome
) -> None:
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    page = browser.new_page(viewport=VIEWPORT)
    problems: list[str] = []
    requests: list[str] = []
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}"))
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))

    def refuse_network(route: Any) -> None:
        requests.append(route.request.url)
        route.abort()

    page.route(re.compile(r"^(?!file:|data:|blob:)"), refuse_network)
    page.goto(page_file.as_uri())
    # Plotly has laid out the figure and built the WebGL scene...
    try:
        page.wait_for_function(
            """(id) => {
                const gd = document.getElementById(id);
                return gd && gd._fullLayout && gd._fullLayout.scene
                    && gd._fullLayout.scene._scene && gd._fullLayout.scene._scene.glplot;
            }""",
            arg=PLOT_DIV_ID,
            timeout=30_000,
        )
    except PlaywrightTimeout as exc:  # say what the page reported
        pytest.fail(f"the WebGL scene never came up ({exc}); page messages: {problems}")
    # ...and drawn it (two animation frames after the scene exists).
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    webgl_canvases = page.evaluate(
        """(id) => [...document.getElementById(id).querySelectorAll('canvas')].filter(
            c => c.width > 0 && c.height > 0
                && (c.getContext('webgl2') || c.getContext('webgl'))).length""",
        PLOT_DIV_ID,
    )
    assert webgl_canvases >= 1, "no WebGL canvas in the plot"

    # The scene draws something rich (shaded solids, a colour-mapped path, labels)...
    full = _scene_pixels(page)
    assert float(full.std()) > 20.0
    assert _distinct_colours(full) > 500
    # ...and the obstacle meshes are part of it: hiding them changes many pixels.
    meshes = [i for i, t in enumerate(build_interactive_figure(outcome).data) if t.type == "mesh3d"]
    obstacle_traces = meshes[: len(outcome.obstacles)]
    page.evaluate(
        "([id, idx]) => Plotly.restyle(id, {visible: false}, idx)",
        [PLOT_DIV_ID, obstacle_traces],
    )
    page.wait_for_timeout(300)
    without = _scene_pixels(page)
    changed = np.any(np.abs(full.astype(int) - without.astype(int)) > 30, axis=2).mean()
    assert changed > 0.01, f"hiding the obstacles changed only {changed:.2%} of the scene"
    page.evaluate(
        "([id, idx]) => Plotly.restyle(id, {visible: true}, idx)",
        [PLOT_DIV_ID, obstacle_traces],
    )

    # Jump the slider to a late frame: the vehicle marker moves to that step's position.
    frames = page.evaluate(
        "(id) => document.getElementById(id)._transitionData._frames.map(f => f.name)", PLOT_DIV_ID
    )
    assert len(frames) == len(frame_steps(outcome.result.n_steps))
    target = frames[(3 * len(frames)) // 4]
    page.evaluate(ANIMATE_TO_FRAME, [PLOT_DIV_ID, target])
    page.wait_for_timeout(300)
    vehicle = page.evaluate(
        """(id) => { const t = document.getElementById(id).data.find(d => d.name === 'vehicle');
            return [t.x[0], t.y[0], t.z[0]]; }""",
        PLOT_DIV_ID,
    )
    np.testing.assert_allclose(vehicle, outcome.result.positions[int(target)], atol=1e-9)

    # A click on the slider rail moves it too (the user's way), and it changes the scene.
    before = _scene_pixels(page)
    rail = page.locator(".slider-container .slider-rail-rect").bounding_box()
    assert rail is not None
    page.mouse.click(rail["x"] + 0.2 * rail["width"], rail["y"] + rail["height"] / 2)
    page.wait_for_timeout(500)
    active = page.evaluate(
        "(id) => document.getElementById(id)._fullLayout.sliders[0].active", PLOT_DIV_ID
    )
    assert 0 < active < len(frames) // 2
    assert np.any(_scene_pixels(page) != before)

    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / "run-html.png"
    page.screenshot(path=str(shot))
    print(f"screenshot of the interactive page: {shot}")
    page.close()

    errors = [p for p in problems if p.startswith("page error") or "console error" in p]
    assert not errors, errors
    # plotly.js warnings (bad attribute values) would show as console warnings/traces.
    assert not [p for p in problems if "WARN:" in p], problems
    assert not requests, f"the page tried to reach the network: {requests}"


def test_a_planned_route_shows_its_via_points_user_legs_and_corridors(
    planned_outcome: RunOutcome,
) -> None:
    plan = planned_outcome.plan
    assert plan.planned and plan.via_points >= 1
    fig = build_interactive_figure(planned_outcome)
    by_name = {t.name: t for t in fig.data if t.name}
    route = by_name["planned route"]
    np.testing.assert_array_equal(route.x, planned_outcome.mission.waypoints[:, 0])
    assert "reference polyline" not in by_name
    assert len(by_name["via-points"].x) == plan.via_points
    user = planned_outcome.mission.waypoints[plan.user_index]
    np.testing.assert_array_equal(by_name["user's legs"].x, user[:, 0])
    assert list(by_name["waypoints"].text) == ["1", "2", "3"]  # the user's, not the route's
    corridors = [t for t in fig.data if t.name == "corridors"]
    assert len(corridors) == len(plan.corridors)
    assert sum(bool(t.showlegend) for t in corridors) == 1  # one legend entry for all


# --- large worlds: the page draws what run.png draws --------------------------------------


def _city_block_world(outcome: RunOutcome) -> tuple[list[Polytope], int]:
    """The short run's post, 8 roofs above its path and 300 boxes far away."""
    near = [
        Polytope.from_box([x, y, 5.0], [x + 0.8, y + 0.8, 6.0], name=f"roof-{i}")
        for i, (x, y) in enumerate([(x, y) for x in (-1.0, 2.0, 5.0, 7.0) for y in (-2.0, 3.0)])
    ]
    far = [
        Polytope.from_box([100.0 + 3 * i, 0.0, 0.0], [101.0 + 3 * i, 1.0, 5.0], name=f"far-{i}")
        for i in range(300)
    ]
    return [*outcome.obstacles, *near, *far], len(outcome.obstacles) + len(near)


def test_a_large_world_shows_the_obstacles_near_the_flight_and_says_how_many(
    outcome: RunOutcome,
) -> None:
    world, n_near = _city_block_world(outcome)
    fig = build_interactive_figure(dataclasses.replace(outcome, obstacles=world))
    meshes = [t.name for t in fig.data if t.type == "mesh3d" and t.name.startswith("obstacle: ")]
    assert meshes == [f"obstacle: {o.name}" for o in world[:n_near]]
    caption = f"showing {n_near} of {len(world)} obstacles within 10 m of the path"
    assert caption in fig.layout.title.text
    assert f"obstacles ({caption})" in {t.name for t in fig.data}
    # The scene and the camera are those of a world of the drawn obstacles alone.
    alone = build_interactive_figure(dataclasses.replace(outcome, obstacles=world[:n_near]))
    assert fig.layout.scene.xaxis.range == alone.layout.scene.xaxis.range
    assert fig.layout.scene.xaxis.range[1] < 20.0
    assert fig.layout.scene.camera.eye == alone.layout.scene.camera.eye
    assert "showing" not in alone.layout.title.text  # a small world: all of it, as before
