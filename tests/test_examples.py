"""The documentation's examples run as written and do what their text says.

The convention (stated for readers in docs/index.md, "Examples"):

- A fenced block tagged ``bash`` in README.md or docs/*.md holds runnable examples, one
  command per line, no continuation lines; lines starting with ``#`` are comments.
- Each command runs alone in a fresh empty directory (so ``runs/`` lands there), with this
  environment's ``waypoint-mpc`` and ``python`` first on PATH. A line may end with
  ``# exit N``, the exit code it must return; without it, 0. A line of commands joined by
  ``&&`` runs its ``waypoint-mpc`` commands (each with at most a ``> FILE`` for its stdout)
  in this process, through the console script's own entry point (``cli.app``), and its
  other commands with ``bash -c``, each as bash would in turn; any other line runs whole
  with ``bash -c``. The commands are what the documents show; what a new process adds is
  the package's import and the compiled kernels' load, 1-3 s a command, which the console
  script's own tests (tests/test_cli.py, the signal tests) pay instead.
- A block tagged ``python`` is one script; it must exit 0.
- ``<!-- example: slow -->`` or ``<!-- example: skip -->`` on the line before a block keeps
  the test from running it (the whole study, benchmarks, the HTML page; package
  installation). ``<!-- example: scenario -->`` before a ``yaml`` block marks a complete
  scenario file, which must load and pass the pre-flight check without errors.

Tests are named after the document and line of the example (``docs/cli.md:57``).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from waypoint_mpc.cli import app

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DOCUMENTS = (ROOT / "README.md", *sorted(DOCS.glob("*.md")))
EXPECTED_DOCS = {"index.md", "method.md", "scenarios.md", "cli.md", "quadrotor.md", "results.md"}
TIMEOUT_S = 120.0
"""Per example [s]; the fast ones take 0.4-2 s each (point-mass and quadrotor runs)."""

FORBIDDEN = ("../shared", "METHOD.md", "SCENARIOS.md")
"""The documentation refers to nothing outside the repository."""

MARKERS = frozenset({"slow", "skip", "scenario"})
QUICK_START = (
    "pip install . && waypoint-mpc run roof-inspection",
    "pip install -e '.[test]' && python -m pytest",
)

_FENCE = re.compile(r"^\s*```(\S*)\s*$")
_MARKER = re.compile(r"^<!--\s*example:\s*([\w-]+)\s*-->$")
_EXIT = re.compile(r"#\s*exit\s+(\d+)\s*$")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_LINK = re.compile(r"\]\(([^)\s]+)\)")


@dataclass(frozen=True, slots=True)
class Example:
    """One example: a command of a ``bash`` block, or a whole ``python``/``yaml`` block.

    Attributes:
        path: the document.
        line: 1-based line of the command (of the block's first line for a script).
        language: the fence's tag.
        text: the command or the script.
        marker: ``slow``, ``skip``, ``scenario`` or None (the comment before the block).
        exit_code: the expected exit code.
    """

    path: Path
    line: int
    language: str
    text: str
    marker: str | None
    exit_code: int = 0

    @property
    def name(self) -> str:
        try:
            return f"{self.path.relative_to(ROOT).as_posix()}:{self.line}"
        except ValueError:  # a document outside the repository (the extractor's own test)
            return f"{self.path.name}:{self.line}"

    @property
    def fast(self) -> bool:
        """Run by :func:`test_example`."""
        return self.marker is None and self.language in ("bash", "python")


def _blocks(text: str) -> Iterator[tuple[int, str, list[str], str | None]]:
    """Fenced blocks of a Markdown text: (first content line, tag, lines, marker)."""
    lines = text.splitlines()
    previous = ""  # the last non-blank line outside a block
    i = 0
    while i < len(lines):
        opening = _FENCE.match(lines[i])
        if opening is None:
            if lines[i].strip():
                previous = lines[i].strip()
            i += 1
            continue
        start = i + 1
        i = start
        while i < len(lines) and _FENCE.match(lines[i]) is None:
            i += 1
        if i == len(lines):
            raise ValueError(f"line {start}: unclosed code block")
        marked = _MARKER.match(previous)
        marker = marked.group(1) if marked else None
        if marker is not None and marker not in MARKERS:
            raise ValueError(f"line {start}: unknown example marker {marker!r}")
        yield start + 1, opening.group(1), lines[start:i], marker
        previous = ""
        i += 1


def extract(text: str, path: Path) -> list[Example]:
    """The examples of one document (every ``bash`` line, ``python`` and ``yaml`` block)."""
    out: list[Example] = []
    for first, language, lines, marker in _blocks(text):
        if language == "bash":
            for offset, raw in enumerate(lines):
                command = raw.strip()
                if not command or command.startswith("#"):
                    continue
                if command.endswith("\\"):
                    raise ValueError(f"{path.name}:{first + offset}: one command per line")
                code = _EXIT.search(command)
                out.append(
                    Example(
                        path,
                        first + offset,
                        language,
                        command,
                        marker,
                        int(code.group(1)) if code else 0,
                    )
                )
        elif language in ("python", "yaml"):
            out.append(Example(path, first, language, "\n".join(lines) + "\n", marker))
    return out


def _all_examples() -> list[Example]:
    return [e for path in DOCUMENTS for e in extract(path.read_text(), path)]


EXAMPLES = _all_examples()
FAST = [e for e in EXAMPLES if e.fast]

FLIES_NOTHING = frozenset({"scenarios", "schema"})
"""Commands that only list or print: their examples stay in the fast selection."""


def _quick(example: Example) -> bool:
    """In the fast selection (``-m "not slow"``): a bash line whose commands only list or
    print. Each of the others starts the package in a new process and most fly, plan or
    sweep, at 1-25 s each; they run in the full suite (CI)."""
    if example.language != "bash":
        return False
    commands = re.findall(r"waypoint-mpc\s+([\w-]+)", example.text)
    return bool(commands) and set(commands) <= FLIES_NOTHING


def _distinct(examples: list[Example]) -> list[Example]:
    """The first of each command or script that several documents show word for word: run
    in the same fresh empty directory, a repeat could only give the same exit code."""
    seen: set[tuple[str, str, int]] = set()
    out = []
    for e in examples:
        key = (e.language, e.text, e.exit_code)
        if key not in seen:
            seen.add(key)
            out.append(e)
    return out


RUNNABLE = [
    pytest.param(e, id=e.name, marks=[] if _quick(e) else [pytest.mark.slow])
    for e in _distinct(FAST)
]
SCENARIOS = [e for e in EXAMPLES if e.marker == "scenario"]


def _environment() -> dict[str, str]:
    """This interpreter's scripts directory (``waypoint-mpc``, ``python``) first on PATH."""
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    return env


def _tail(text: str, lines: int = 25) -> str:
    return "\n".join(text.splitlines()[-lines:])


# --- the examples ---------------------------------------------------------------------------


# --- running a line ------------------------------------------------------------------------

OPERATORS = frozenset({"&&", "||", ";", "|", "&", "(", ")", "<", ">", ">>", "<<", "<&", ">&"})
"""Tokens of bash's syntax the splitter below can meet (shlex's punctuation)."""


def _expands(command: str) -> bool:
    """Whether bash would expand something in ``command`` (a variable, a command, a glob
    or ``~``, an escape) or read a comment: such a line runs whole in bash. Brackets are
    left alone: bash matches ``[12,11,9]`` against file names, and none matches in a
    fresh directory, so the word stays as written."""
    single = double = False
    for char in command:
        if char == "'" and not double:
            single = not single
        elif char == '"' and not single:
            double = not double
        elif not single and (char in "$`\\" or (not double and char in "*?~#")):
            return True
    return False


@dataclass(frozen=True, slots=True)
class Step:
    """One command of an ``&&`` chain: ``waypoint-mpc`` arguments run in this process (with
    ``stdout_to``, the file its stdout is written to), or ``shell`` text for ``bash -c``."""

    arguments: tuple[str, ...] = ()
    stdout_to: str | None = None
    shell: str | None = None


def chain(text: str) -> list[Step] | None:
    """The steps of a line of commands joined by ``&&``, or None when the line must run
    whole in bash (other operators between commands, a ``waypoint-mpc`` command with a
    redirection other than a final ``> FILE``, expansions, or unbalanced quotes)."""
    command = _EXIT.sub("", text).strip()
    if _expands(command):
        return None
    lexer = shlex.shlex(command, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    lexer.commenters = ""
    try:
        tokens = list(lexer)
    except ValueError:  # unbalanced quotes
        return None
    segments: list[list[str]] = [[]]
    for token in tokens:
        if token == "&&":
            segments.append([])
        else:
            segments[-1].append(token)
    steps = []
    for words in segments:
        operators = [w for w in words if w in OPERATORS]
        if not words or any(w in ("||", ";", "&", "(", ")") for w in operators):
            return None
        if words[0] != "waypoint-mpc":
            steps.append(
                Step(shell=" ".join(w if w in OPERATORS else shlex.quote(w) for w in words))
            )
        elif not operators:
            steps.append(Step(arguments=tuple(words[1:])))
        elif operators == [">"] and len(words) > 3 and words[-2] == ">":
            steps.append(Step(arguments=tuple(words[1:-2]), stdout_to=words[-1]))
        else:
            return None
    return steps


@dataclass(frozen=True, slots=True)
class Finished:
    exit_code: int
    stdout: str
    stderr: str


def _process(argv: list[str], folder: Path) -> Finished:
    """``argv`` in a new process in ``folder``, with this environment's scripts on PATH."""
    done = subprocess.run(
        argv,
        cwd=folder,
        env=_environment(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )
    return Finished(done.returncode, done.stdout, done.stderr)


def _in_process(step: Step, folder: Path, monkeypatch: pytest.MonkeyPatch) -> Finished:
    """``waypoint-mpc ARGS [> FILE]`` through ``cli.app`` with ``folder`` as the working
    directory. An exception the command let through fails the test (a process would end
    with a traceback), whatever exit code the document gives."""
    with monkeypatch.context() as patch:
        patch.chdir(folder)
        result = CliRunner().invoke(app, list(step.arguments))
    if step.stdout_to is not None:
        (folder / step.stdout_to).write_bytes(result.stdout_bytes)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise AssertionError(
            f"waypoint-mpc {shlex.join(step.arguments)} raised "
            f"{type(result.exception).__name__}: {result.exception}"
        ) from result.exception
    return Finished(result.exit_code, result.stdout, result.stderr)


def run_line(text: str, folder: Path, monkeypatch: pytest.MonkeyPatch) -> Finished:
    """Run one line of a ``bash`` block as bash would, the exit code of the first command
    of an ``&&`` chain that fails (or of the last)."""
    steps = chain(text)
    if steps is None:
        return _process(["bash", "-c", text], folder)
    finished = Finished(0, "", "")
    for step in steps:
        if step.shell is not None:
            finished = _process(["bash", "-c", step.shell], folder)
        else:
            finished = _in_process(step, folder, monkeypatch)
        if finished.exit_code != 0:
            break
    return finished


STARTS_A_CLUSTER = re.compile(r"waypoint-mpc\s+(reproduce|campaign|sweep)\b")
"""Commands that fly on a local Dask cluster: in this process they borrow the session's."""


@pytest.mark.parametrize("example", RUNNABLE)
def test_example(
    example: Example,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    request: pytest.FixtureRequest,
) -> None:
    assert (Path(sys.executable).parent / "waypoint-mpc").exists(), "install the package first"
    if example.language == "bash" and STARTS_A_CLUSTER.search(example.text):
        request.getfixturevalue("reused_cluster")
    if example.language == "bash":
        done = run_line(example.text, tmp_path, monkeypatch)
    else:
        script = tmp_path / "example.py"
        script.write_text(example.text)
        done = _process([sys.executable, script.name], tmp_path)
    assert done.exit_code == example.exit_code, (
        f"{example.name}: exit code {done.exit_code}, the document says "
        f"{example.exit_code}\n$ {example.text}\n--- stdout\n{_tail(done.stdout)}"
        f"\n--- stderr\n{_tail(done.stderr)}"
    )


@pytest.mark.parametrize("example", SCENARIOS, ids=lambda e: e.name)
def test_scenario_example(example: Example, tmp_path: Path) -> None:
    from waypoint_mpc import check_scenario, load_scenario

    assert example.language == "yaml", f"{example.name}: a scenario example is a yaml block"
    path = tmp_path / "scenario.yaml"
    path.write_text(example.text)
    report = check_scenario(load_scenario(str(path)))
    assert report.ok, [f.to_dict() for f in report.errors]


# --- the convention and the documents -------------------------------------------------------


def test_documents_are_all_there() -> None:
    assert {p.name for p in DOCS.glob("*.md")} >= EXPECTED_DOCS
    assert (ROOT / "LICENSE").is_file()


def test_examples_are_found_in_the_readme_and_the_command_reference() -> None:
    """The test cannot pass on nothing: README.md and docs/cli.md have fast examples, and
    docs/cli.md shows every exit code a command can return without a signal."""
    found = {e.path.name for e in FAST}
    assert {"README.md", "cli.md"} <= found, found
    codes = {e.exit_code for e in FAST if e.path.name == "cli.md"}
    assert codes >= {0, 1, 2, 3}, codes
    assert SCENARIOS, "docs/scenarios.md shows a complete scenario file"


def test_quick_start_is_the_two_commands() -> None:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1]
    first = next(_blocks(section))
    assert first[1] == "bash"
    assert tuple(line.strip() for line in first[2] if line.strip()) == QUICK_START


@pytest.mark.parametrize("path", [*DOCUMENTS, ROOT / "LICENSE"], ids=lambda p: p.name)
def test_nothing_outside_the_repository_is_mentioned(path: Path) -> None:
    text = path.read_text()
    found = [word for word in FORBIDDEN if word in text]
    assert not found, f"{path.name} mentions {found}"


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(text: str) -> set[str]:
    """Anchors of the headings outside code blocks (GitHub numbers repeats -1, -2, ...)."""
    out: set[str] = set()
    inside = False
    for line in text.splitlines():
        if _FENCE.match(line):
            inside = not inside
            continue
        heading = _HEADING.match(line)
        if heading and not inside:
            slug = _slug(heading.group(2))
            n, candidate = 0, slug
            while candidate in out:
                n += 1
                candidate = f"{slug}-{n}"
            out.add(candidate)
    return out


def _links(text: str) -> list[str]:
    """Link targets outside code blocks."""
    out: list[str] = []
    inside = False
    for line in text.splitlines():
        if _FENCE.match(line):
            inside = not inside
        elif not inside:
            out += _LINK.findall(line)
    return out


@pytest.mark.parametrize("path", DOCUMENTS, ids=lambda p: p.name)
def test_links_resolve_inside_the_repository(path: Path) -> None:
    broken = []
    for target in _links(path.read_text()):
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        linked = (path.parent / file_part).resolve() if file_part else path
        if not linked.is_relative_to(ROOT) or not linked.exists():
            broken.append(f"{target}: no such file in the repository")
        elif anchor and linked.suffix == ".md" and anchor not in _anchors(linked.read_text()):
            broken.append(f"{target}: no heading with that anchor")
    assert not broken, broken


def test_extractor_follows_the_convention() -> None:
    text = "\n".join(
        [
            "# Title",
            "```bash",
            "# a comment",
            "waypoint-mpc scenarios",
            "",
            "waypoint-mpc run x.yaml  # exit 2",
            "```",
            "<!-- example: slow -->",
            "",
            "```bash",
            "waypoint-mpc reproduce",
            "```",
            "```text",
            "not a command",
            "```",
            "```python",
            "print(1)",
            "```",
            "<!-- example: scenario -->",
            "```yaml",
            "name: x",
            "```",
        ]
    )
    examples = extract(text, Path("doc.md"))
    summary = [(e.line, e.language, e.text, e.marker, e.exit_code) for e in examples]
    assert summary == [
        (4, "bash", "waypoint-mpc scenarios", None, 0),
        (6, "bash", "waypoint-mpc run x.yaml  # exit 2", None, 2),
        (11, "bash", "waypoint-mpc reproduce", "slow", 0),
        (17, "python", "print(1)\n", None, 0),
        (21, "yaml", "name: x\n", "scenario", 0),
    ]
    assert [e.fast for e in examples] == [True, True, False, True, False]
    with pytest.raises(ValueError, match="unknown example marker"):
        extract("<!-- example: later -->\n```bash\nls\n```\n", Path("doc.md"))
    with pytest.raises(ValueError, match="one command per line"):
        extract("```bash\nwaypoint-mpc run \\\n  thesis-a1\n```\n", Path("doc.md"))
