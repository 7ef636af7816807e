"""Property-based tests of the scenario loader (issue 9): whatever the data, text or
override, loading ends in a Scenario that builds and checks, or in a ConfigError (a
ScenarioError names the fields) -- never in another exception."""

from __future__ import annotations

from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.preflight import check_scenario
from waypoint_mpc.scenarios.loading import apply_override, scenario_from_dict
from waypoint_mpc.scenarios.safe_yaml import safe_load
from waypoint_mpc.scenarios.schema import Scenario

BASE: dict[str, Any] = yaml.safe_load(SHORT)
FULL: dict[str, Any] = scenario_from_dict(BASE).model_dump(mode="json")

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    database=None,  # nothing written beside the tests
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def _leaves(node: Any, prefix: str = "") -> list[str]:
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _leaves(v, f"{prefix}{k}.")]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _leaves(v, f"{prefix}{i}.")]
    return [prefix.rstrip(".")]


def _sections(node: Any, prefix: str = "") -> list[str]:
    if not isinstance(node, dict | list):
        return []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    here = [prefix.rstrip(".")] if prefix else []
    return here + [p for k, v in items for p in _sections(v, f"{prefix}{k}.")]


LEAVES = _leaves(FULL)
SECTIONS = _sections(FULL)
FIELD_NAMES = sorted({part for path in LEAVES + SECTIONS for part in path.split(".")})

odd_numbers = st.sampled_from(
    [
        *(1e308, -1e308, 5e-324, -5e-324, 1e-300, 0.0, -0.0),
        *(float("inf"), float("-inf"), float("nan")),
        *(2**63, -(2**63), 10**30, 201, 5000, -1),
    ]
)
numbers = st.one_of(
    odd_numbers,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.floats(min_value=-100, max_value=100),
)
odd_text = st.sampled_from(
    ["", "..", "../x", "a/b", "\x00", "\u202e", "é", "\ud7ff", "x" * 300, "null", "~", "1e308"]
)
scalars = st.one_of(
    st.none(), st.booleans(), numbers, odd_text, st.text(max_size=20), st.sampled_from(FIELD_NAMES)
)
trees = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=5),
        st.dictionaries(
            st.one_of(st.sampled_from(FIELD_NAMES), st.text(max_size=8)), children, max_size=5
        ),
    ),
    max_leaves=25,
)


def _yaml(value: object) -> str:
    """``value`` as a one-line YAML value (as a user types it after ``--set key=``)."""
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def _accepts_or_refuses(data: object) -> None:
    """The loader's contract: a ConfigError, or a scenario that builds and checks."""
    try:
        scenario = scenario_from_dict(data)
    except ConfigError as exc:
        assert str(exc)  # formats without raising
        assert len(str(exc)) < 60_000
        return
    assert isinstance(scenario, Scenario)
    scenario.validate_run()
    check_scenario(scenario)
    scenario_from_dict(yaml.safe_load(scenario.to_yaml()))  # what a run writes reloads


@pytest.mark.slow
@SETTINGS
@given(path=st.sampled_from(LEAVES), value=st.one_of(numbers, scalars))
def test_any_value_in_any_field(path: str, value: object) -> None:
    data = apply_override(
        BASE,
        f"{path}={_yaml(value)}",
    )
    _accepts_or_refuses(data)


@SETTINGS
@given(values=st.dictionaries(st.sampled_from(LEAVES), numbers, min_size=1, max_size=6))
def test_several_numbers_at_once(values: dict[str, object]) -> None:
    data = BASE
    try:
        for path, value in values.items():
            data = apply_override(data, f"{path}={_yaml(value)}")
    except ConfigError:
        return
    _accepts_or_refuses(data)


@SETTINGS
@given(path=st.sampled_from([*SECTIONS, ""]), tree=trees)
def test_any_tree_in_any_section(path: str, tree: object) -> None:
    if not path:
        _accepts_or_refuses(tree)
        return
    data: Any = yaml.safe_load(SHORT)
    node = data
    parts = path.split(".")
    try:
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = tree
        else:
            node[last] = tree
    except (KeyError, IndexError, TypeError, AttributeError):
        return
    _accepts_or_refuses(data)


@SETTINGS
@given(
    text=st.one_of(
        st.text(max_size=200),
        st.sampled_from(
            [
                "&a [*a]",
                "[" * 500,
                "!!python/object:os.system x",
                "? [1]\n: 2",
                "a: 0x" + "f" * 5000,
                "d: 2024-13-45",
                "*x",
                "{a: 1, a: 2}",
            ]
        ),
    )
)
def test_any_text_is_yaml_or_a_scenario_error(text: str) -> None:
    try:
        data = safe_load(text, "prop.yaml")
    except ConfigError:
        return
    _accepts_or_refuses(data)


@SETTINGS
@given(text=st.text(max_size=60))
def test_any_set_assignment(text: str) -> None:
    try:
        data = apply_override(BASE, text)
    except ConfigError:
        return
    _accepts_or_refuses(data)
