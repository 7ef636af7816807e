"""Signposts that cannot drift: the command list in ``cli.py``'s docstring and in
docs/cli.md, the module list of docs/index.md, one citation form for the method, every
cited section and study equation number resolving in docs/method.md, ``__version__``.

Each list is derived from what it describes (the typer app, the file tree), never typed
here, so a new command or module fails these tests until it is documented.
"""

from __future__ import annotations

import functools
import io
import re
import tokenize
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
import typer.main

import waypoint_mpc
from waypoint_mpc import cli

PACKAGE = Path(waypoint_mpc.__file__).parent
ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
METHOD = DOCS / "method.md"

OLD_CITATION = re.compile("METHOD" + r"(\.md|\s*§)")
"""The retired spelling (split so that this file does not match itself)."""

QUOTES_OLD_CITATION = {"test_signposts.py", "test_examples.py"}
"""Test files that name the old spelling in order to forbid it."""

_SECTION_CITATION = re.compile(
    r"method\.md\s+§(\d+(?:\.\d+)?)((?:\s*(?:-|\u2013|,|and)\s*§\d+(?:\.\d+)?|-\d+)*)"
)
_MORE_SECTIONS = re.compile(r"(-|\u2013)?\s*§?(\d+(?:\.\d+)?)")
_HEADING = re.compile(r"^#{2,6}\s+(\d+(?:\.\d+)*)\.?\s")
_NUMBER = r"[2-5]\.[1-9]\d*"
"""An equation of the study's chapters 2 to 5, numbered from 1 (so ``[1.0]`` and ``[9.5]``,
YAML lists in test strings, are no citations)."""
_EQUATION = re.compile(
    rf"\[({_NUMBER})(?:-({_NUMBER}))?\]"  # [4.27], [4.24-4.25]
    rf"|\beqs?\.\s*({_NUMBER})(?:-({_NUMBER}))?"  # eq. 4.39
    rf"|§\d+(?:\.\d+)?,\s*({_NUMBER})(?:-({_NUMBER}))?"  # docs/method.md §5, 4.24-4.25
)


def _commands() -> list[str]:
    return sorted(typer.main.get_command(cli.app).commands)  # a group: one per command


def _modules() -> list[Path]:
    """Every module of the package, relative to it (``__init__`` files are their package)."""
    return sorted(p.relative_to(PACKAGE) for p in PACKAGE.rglob("*.py") if p.name != "__init__.py")


def _sources() -> list[Path]:
    return sorted([*PACKAGE.rglob("*.py"), *(ROOT / "tests").glob("*.py")])


def _documents() -> list[Path]:
    return sorted([ROOT / "README.md", *DOCS.glob("*.md")])


@functools.cache  # two tests read every file
def _prose(path: Path) -> str:
    """What a file says in words: a document whole, a Python file's comments and strings."""
    text = path.read_text()
    if path.suffix != ".py":
        return text
    tokens = tokenize.generate_tokens(io.StringIO(text).readline)
    # Python 3.12 splits f-strings into parts; 3.11 gives them whole as STRING.
    kinds = {tokenize.COMMENT, tokenize.STRING, getattr(tokenize, "FSTRING_MIDDLE", -1)}
    return "\n".join(tok.string for tok in tokens if tok.type in kinds)


def _method_sections() -> set[str]:
    return {m.group(1) for line in METHOD.read_text().splitlines() if (m := _HEADING.match(line))}


def _sections_cited(text: str) -> Iterator[str]:
    """Every section a ``method.md §N`` citation names: ``§3 and §6``, ``§4-§7`` (4 to 7)."""
    for match in _SECTION_CITATION.finditer(text):
        previous = match.group(1)
        yield previous
        for more in _MORE_SECTIONS.finditer(match.group(2)):
            section = more.group(2)
            if more.group(1) and "." not in section and "." not in previous:
                yield from (str(n) for n in range(int(previous) + 1, int(section)))
            yield section
            previous = section


def _equation_numbers(first: str, last: str | None) -> list[tuple[int, int]]:
    """``4.24``, ``4.25`` -> [(4, 24), (4, 25)]: every equation of a cited range."""
    chapter, start = (int(part) for part in first.split("."))
    end = start if last is None else int(last.split(".")[1])
    if last is not None and int(last.split(".")[0]) != chapter:
        raise ValueError(f"the range {first}-{last} spans chapters")
    return [(chapter, n) for n in range(start, end + 1)]


def _equations_cited(text: str) -> Iterator[tuple[str, tuple[int, int]]]:
    for match in _EQUATION.finditer(text):
        groups = match.groups()
        for first, last in zip(groups[::2], groups[1::2], strict=True):
            if first is not None:
                for number in _equation_numbers(first, last):
                    yield match.group(0), number


def _equation_table() -> dict[tuple[int, int], str]:
    """docs/method.md's table of the study's equation numbers: equation -> section."""
    text = METHOD.read_text()
    body = text.split("## The study's equation numbers", 1)[1].split("\n## ", 1)[0]
    table: dict[tuple[int, int], str] = {}
    for line in body.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) == 3 and re.fullmatch(r"\d\.\d+(-\d\.\d+)?", cells[0]):
            first, _, last = cells[0].partition("-")
            for number in _equation_numbers(first, last or None):
                table[number] = cells[2].removeprefix("§")
    return table


# --- commands ------------------------------------------------------------------------


def test_the_cli_docstring_lists_every_command_once_and_no_other() -> None:
    doc = cli.__doc__ or ""
    block = doc.split("The commands:", 1)[1].split("\n\n", 2)[1]
    listed = [line.split()[0] for line in block.splitlines()]
    assert sorted(listed) == _commands()
    assert len(listed) == len(set(listed))


@pytest.mark.parametrize("command", _commands())
def test_docs_cli_shows_every_command_in_the_synopsis_and_a_heading(command: str) -> None:
    text = (DOCS / "cli.md").read_text()
    synopsis = text.split("## 1. Synopsis", 1)[1].split("\n## ", 1)[0]
    assert re.search(rf"^waypoint-mpc {command}\b", synopsis, re.M), f"synopsis lacks {command}"
    headings = [line for line in text.splitlines() if line.startswith("### ")]
    assert any(f"`{command}`" in line for line in headings), f"no ### heading names {command}"
    contents = text.split("## Contents", 1)[1].split("\n## ", 1)[0]
    assert f"[`{command}`]" in contents, f"the contents list lacks {command}"


def test_docs_cli_documents_no_command_the_app_lacks() -> None:
    text = (DOCS / "cli.md").read_text()
    commands = text.split("## 2. Commands", 1)[1].split("\n## ", 1)[0]
    named = {
        name
        for line in commands.splitlines()
        if line.startswith("### ")
        for name in re.findall(r"`([\w-]+)`", line)
    }
    assert named == set(_commands())


# --- modules --------------------------------------------------------------------------


def _layout_rows() -> dict[str, str]:
    """docs/index.md's package-layout table: first cell (a subpackage or module) -> row."""
    text = (DOCS / "index.md").read_text()
    layout = text.split("## Package layout", 1)[1].split("\n## ", 1)[0]
    rows: dict[str, str] = {}
    for line in layout.splitlines():
        if match := re.match(r"^\|\s*`([\w.]+)`\s*\|", line):
            rows[match.group(1)] = line
    return rows


@pytest.mark.parametrize("module", _modules(), ids=str)
def test_docs_index_names_every_module_in_its_subpackages_row(module: Path) -> None:
    top, *inner = module.with_suffix("").parts
    rows = _layout_rows()
    assert top in rows, f"docs/index.md's package layout has no row for `{top}`"
    for part in inner[:-1]:  # a nested subpackage is named with a slash: `quadrotor/`
        assert f"`{part}/`" in rows[top], f"the `{top}` row does not name `{part}/`"
    if inner:
        assert f"`{inner[-1]}`" in rows[top], f"the `{top}` row does not name `{inner[-1]}`"


def test_docs_index_has_no_row_for_a_module_that_is_gone() -> None:
    top_level = {p.parts[0].removesuffix(".py") for p in _modules()}
    assert set(_layout_rows()) <= top_level


# --- citations ------------------------------------------------------------------------


def test_the_method_is_cited_in_one_form() -> None:
    old = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in _sources()
        if path.name not in QUOTES_OLD_CITATION
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if OLD_CITATION.search(line)
    ]
    assert not old, "cite the method as `docs/method.md §N`:\n" + "\n".join(old)


def test_section_citations_are_read_as_written() -> None:
    text = "docs/method.md §4-§7, docs/method.md §3 and §6; method.md §2-3, §10.2; §5, 4.24"
    assert list(_sections_cited(text)) == ["4", "5", "6", "7", "3", "6", "2", "3", "10.2"]


def test_every_cited_section_is_a_heading_of_docs_method() -> None:
    sections = _method_sections()
    missing = {
        f"{path.relative_to(ROOT)}: §{section}"
        for path in [*_sources(), *_documents()]
        for section in _sections_cited(_prose(path))
        if section not in sections
    }
    assert not missing, "cited, but not a heading of docs/method.md:\n" + "\n".join(sorted(missing))


def test_equation_citations_are_read_as_written() -> None:
    text = "[4.27], eq. 4.39, eqs. 4.9-4.11, (docs/method.md §5, 4.24-4.25), [1.0], [0.5, 1.0]"
    assert [number for _, number in _equations_cited(text)] == [
        (4, 27),
        (4, 39),
        (4, 9),
        (4, 10),
        (4, 11),
        (4, 24),
        (4, 25),
    ]


def test_the_equation_table_maps_to_sections_that_exist() -> None:
    table = _equation_table()
    assert (4, 27) in table and (4, 10) in table  # a number, and one inside a range
    assert set(table.values()) <= _method_sections()


def test_every_cited_study_equation_is_in_the_table() -> None:
    table = _equation_table()
    missing = {
        f"{path.relative_to(ROOT)}: {cited}"
        for path in [*_sources(), *_documents()]
        for cited, number in _equations_cited(_prose(path))
        if number not in table
    }
    assert not missing, "not in docs/method.md's equation table:\n" + "\n".join(sorted(missing))


# --- version --------------------------------------------------------------------------


def test_the_version_is_the_one_pyproject_declares() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert waypoint_mpc.__version__ == project["version"]
