"""What a run with wind records (docs/wind.md §7): the wind and drag columns, the summary's
``wind`` block against the closed form of its air, and the wind panels of run.png and
run.html; a run without wind records none of it."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.evaluation.runs import RunOutcome, run_scenario
from waypoint_mpc.reports.run_figure import build_run_png
from waypoint_mpc.reports.run_folder import write_outputs
from waypoint_mpc.scenarios.loading import scenario_from_dict

GUST = {"start": 2.0, "duration": 2.0, "amplitude": [0.0, 1.0, 0.0]}
HOVER: dict[str, Any] = {
    "name": "gusty-hover",
    "plant": "point-mass",
    "mission": {"speed": 1.0, "waypoints": [[0, 0, 5], [0.5, 0, 5]]},
    "environment": {"min": [-20, -20, 0], "max": [20, 20, 20]},
    "simulation": {"max_time": 10.0, "settle_time": 1000.0},
    "planning": {"enabled": False},
    "wind": {"mean": [2.0, 0.0, 0.0], "gusts": [GUST]},
}


@pytest.fixture(scope="module")
def windy() -> RunOutcome:
    return run_scenario(scenario_from_dict(HOVER))


def test_the_summary_reports_the_air_it_flew_through(windy: RunOutcome) -> None:
    """The mean wind (2, 0, 0) plus one 1-cosine gust of 1 m/s over 2 s of a 10 s run: the
    mean's y part is the gust's integral over the run, A T / 2 / 10 s = 0.1 m/s; the gust
    is the only departure from the mean, largest at its peak: |(0, 1 - 0.1)|; x never
    varies."""
    wind = windy.summary.wind
    assert wind is not None
    np.testing.assert_allclose(wind.mean_mps, [2.0, 0.1, 0.0], atol=2e-3)
    assert wind.sigma_mps[0] == 0.0 and wind.sigma_mps[2] == 0.0
    assert wind.largest_gust_mps == pytest.approx(0.9, abs=2e-3)
    assert wind.max_aero_force_n > 0.0
    assert 0.0 < wind.cross_track_rms_m <= wind.cross_track_max_m


def test_the_files_carry_the_wind_and_the_drag(windy: RunOutcome, tmp_path: Path) -> None:
    write_outputs(windy, tmp_path / "run", figure=False)
    with (tmp_path / "run" / "timeseries.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    columns = ["wind_x_mps", "wind_y_mps", "wind_z_mps", "aero_x_N", "aero_y_N", "aero_z_N"]
    assert all(c in rows[0] for c in columns)
    at_three = next(r for r in rows if float(r["t_s"]) == pytest.approx(3.0))
    assert float(at_three["wind_y_mps"]) == pytest.approx(1.0, abs=1e-3)  # the gust's peak
    with (tmp_path / "run" / "path.csv").open() as fh:
        first = next(csv.DictReader(fh))
    assert all(c in first for c in columns)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert set(summary["wind"]) >= {"mean_speed_mps", "sigma_mps", "largest_gust_mps"}


def test_the_figures_gain_a_wind_panel(windy: RunOutcome) -> None:
    fig: Any = build_run_png(
        windy.result, windy.mission, windy.obstacles, windy.acceleration_box, "gusty"
    )
    assert [ax.get_title() for ax in fig.axes][-1] == "wind at the vehicle (ground frame)"
    pytest.importorskip("plotly")
    from waypoint_mpc.reports.interactive import build_interactive_figure

    names = {trace.name for trace in build_interactive_figure(windy, max_frames=5).data}
    assert {"wind w_x", "wind w_y", "wind w_z"} <= names


def test_a_run_without_wind_records_none_of_it(windy: RunOutcome) -> None:
    calm = {k: v for k, v in HOVER.items() if k != "wind"}
    outcome = run_scenario(scenario_from_dict({**calm, "simulation": {"max_time": 1.0}}))
    assert outcome.summary.wind is None and "wind" not in outcome.summary.to_dict()
    assert not any(c.startswith(("wind_", "aero_")) for c in outcome.result.table())
