"""``waypoint-mpc reproduce`` through Typer's test runner: a reduced set of runs writes the
report, the table and the figures; bad input exits with 2, names the option and writes
nothing; the default directory never replaces an earlier reproduction."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from waypoint_mpc.cli import EXIT_BAD_INPUT, app

runner = CliRunner()

# Two short point-mass runs (well under a second of flight each).
QUICK = ("--plant", "point-mass", "--only", "a2-v5-beta0", "--only", "a2-v5-beta0.5")


def invoke(*args: str) -> Result:
    return runner.invoke(app, ["reproduce", *args])


def flat(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.slow
@pytest.mark.usefixtures("reused_cluster")  # 2 runs, 2 workers: the session's cluster
def test_reproduce_writes_report_table_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "study"
    result = invoke("--out", str(out), *QUICK)
    assert result.exit_code == 0, result.output
    assert "2 runs flown" in result.stdout
    # A failed mission is a verdict in the table, not a failed command.
    assert "missions failed: a2-v5-beta0 (collided)" in flat(result.stdout)
    assert {"REPORT.md", "results.md", "results.csv", "figures", "runs"} == {
        p.name for p in out.iterdir()
    }
    with (out / "results.csv").open(newline="") as fh:
        assert [row["run"] for row in csv.DictReader(fh)] == ["a2-v5-beta0", "a2-v5-beta0.5"]
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["a2-xz.png", "a2-xz.svg"]
    assert "point-mass" in (out / "REPORT.md").read_text()


def test_reproduce_refuses_a_non_empty_out_without_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = invoke("--out", str(out), *QUICK)
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--out" in result.stderr
    assert "--overwrite" in flat(result.stderr)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    result = invoke("--out", str(out), "--overwrite", *QUICK)
    assert result.exit_code == EXIT_BAD_INPUT
    assert "keep.txt" in flat(result.stderr)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (("--plant", "helicopter"), "--plant"),
        (("--only", "a3-v3-beta0"), "--only"),
        (("--workers", "0", "--only", "b-beta0"), "--workers"),
    ],
)
def test_bad_options_exit_with_2_and_name_the_option(
    tmp_path: Path, args: tuple[str, ...], option: str
) -> None:
    result = invoke("--out", str(tmp_path / "x"), *args)
    assert result.exit_code == EXIT_BAD_INPUT
    assert option in result.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_default_directory_is_a_new_runs_reproduce_each_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    quick = ("--plant", "point-mass", "--only", "a2-v3-beta0", "--workers", "1")
    assert invoke(*quick).exit_code == 0
    assert invoke(*quick).exit_code == 0
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [
        "reproduce",
        "reproduce-2",
    ]


@pytest.mark.slow
def test_html_writes_each_runs_page(tmp_path: Path) -> None:
    pytest.importorskip("plotly")
    out = tmp_path / "study"
    result = invoke(
        "--out",
        str(out),
        "--plant",
        "point-mass",
        "--only",
        "a2-v3-beta0",
        "--workers",
        "1",
        "--html",
    )
    assert result.exit_code == 0, result.output
    assert (out / "runs" / "a2-v3-beta0" / "run.html").is_file()
    assert "run.html" in (out / "REPORT.md").read_text()
