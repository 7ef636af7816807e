"""Every numeric option of every command, at its extremes (issue 25): refused with exit 2,
naming the option and its range, before any work and without a traceback; and every
command's ``--help`` keeps its bracketed units and its paragraphs (docs/cli.md §3)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.core import TyperOption
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, OPTION_RANGES, app

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
COMMANDS: dict[str, Any] = typer.main.get_command(app).commands  # type: ignore[attr-defined]
EXTREMES = ["1e308", "-1e308", "nan", "inf", "-inf", "1" * 400, "-" + "9" * 400]


def required_arguments(command: str, tmp_path: Path) -> list[str]:
    """The least a command needs so that only the option under test is wrong."""
    return {
        "import": ["example:block.plan"],
        "export": ["thesis-a1", "--format", "plan"],
        "inspect": ["example:block.geojson", "--standoff", "3", "--out", str(tmp_path / "i.yaml")],
        "sweep": ["study", "--out", str(tmp_path / "sweep")],
        "reproduce": ["--out", str(tmp_path / "study")],
        "campaign": ["--out", str(tmp_path / "campaign")],
        "serve": ["roof-inspection"],
        "offboard": ["roof-inspection"],
        "generate": ["swap", "--out", str(tmp_path / "fleet.yaml")],
    }.get(command, [])


def numeric_options() -> list[tuple[str, str]]:
    found = []
    for name, command in sorted(COMMANDS.items()):
        for param in command.params:
            if not isinstance(param, TyperOption):
                continue
            if param.type_descriptor.annotation in (int, float):
                found.append((name, param.opts[0]))
            elif param.opts[0] == "--origin":
                found.append((name, "--origin"))
    return found


def test_every_numeric_option_has_a_documented_range() -> None:
    options = {option for _, option in numeric_options()} - {"--origin"}
    assert options == set(OPTION_RANGES)
    cli_md = (ROOT / "docs" / "cli.md").read_text()
    table = cli_md[cli_md.index("### Option ranges") :]
    for option, (low, high, _) in OPTION_RANGES.items():
        assert f"`{option}`" in table and f"{low:g}" in table and f"{high:g}" in table, option
    assert "`--origin`" in table


@pytest.mark.parametrize("value", EXTREMES)
@pytest.mark.parametrize(("command", "option"), numeric_options())
def test_every_numeric_option_at_an_extreme_is_refused(
    tmp_path: Path, command: str, option: str, value: str
) -> None:
    args = required_arguments(command, tmp_path)
    if option in args:  # the value under test replaces the required one
        i = args.index(option)
        del args[i : i + 2]
    given = f"47.39,8.54,{value}" if option == "--origin" else value
    result = runner.invoke(app, [command, *args, f"{option}={given}"])
    output = " ".join(result.output.split())
    assert result.exit_code == EXIT_BAD_INPUT, output
    assert "Traceback" not in output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert option in output, output
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(("option", "value"), [("--workers", "0"), ("--workers", "5000")])
def test_a_range_refusal_names_the_option_value_and_range(
    tmp_path: Path, option: str, value: str
) -> None:
    result = runner.invoke(app, ["campaign", f"{option}={value}"])
    output = " ".join(result.output.split())
    assert result.exit_code == EXIT_BAD_INPUT
    assert f"{option} = {value}: must be a number in [1, 1024] processes" in output


def help_text(command: str) -> str:
    result = runner.invoke(app, [command, "--help"], env={"COLUMNS": "200", "TERM": "dumb"})
    assert result.exit_code == 0, result.output
    return result.output


UNIT = re.compile(r"\[[^\[\]\s]{1,12}\]")


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_keeps_every_bracketed_unit(command: str) -> None:
    texts = [COMMANDS[command].help or ""] + [
        p.help or "" for p in COMMANDS[command].params if isinstance(p, TyperOption)
    ]
    units = {u for text in texts for u in UNIT.findall(text)}
    shown = " ".join(help_text(command).split())
    for unit in units:
        assert unit in shown, (command, unit)


def test_the_units_in_cli_source_are_all_checked() -> None:
    source = (ROOT / "src" / "waypoint_mpc" / "cli.py").read_text()
    helps = re.findall(r'help="([^"]*)"', source)
    units = {u for text in helps for u in UNIT.findall(text)}
    assert {"[m/s]", "[m]", "[s]"} <= units
    all_help = " ".join(" ".join(help_text(c).split()) for c in COMMANDS)
    for unit in units:
        assert unit in all_help, unit


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_paragraphs_are_not_broken_mid_sentence(command: str) -> None:
    paragraphs = (COMMANDS[command].help or "").split("\n\n")[1:]
    lines = [line.strip(" │") for line in help_text(command).splitlines()]
    for paragraph in paragraphs:
        words = " ".join(paragraph.replace("`", "").split())
        head = words[:150]  # shorter than the 200-column line: on one line unless broken
        assert any(head in line for line in lines), (command, head, lines)
