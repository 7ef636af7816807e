"""Benchmark helpers return real-time factors (no timing assertions: machines differ)."""

from __future__ import annotations

import math

import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.bench.quadrotor_rtf import rtf_quadrotor_plant, rtf_rotorpy


def test_plant_real_time_factor_is_a_positive_number() -> None:
    rtf = rtf_quadrotor_plant(0.5)
    assert math.isfinite(rtf) and rtf > 0.0


def test_rotorpy_real_time_factor_is_a_positive_number() -> None:
    pytest.importorskip("rotorpy")
    rtf = rtf_rotorpy(0.05)
    assert rtf is not None and math.isfinite(rtf) and rtf > 0.0


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf])
def test_non_positive_duration_is_refused(bad: float) -> None:
    with pytest.raises(ConfigError, match=r"benchmark\.sim_seconds"):
        rtf_quadrotor_plant(bad)
    with pytest.raises(ConfigError, match=r"benchmark\.sim_seconds"):
        rtf_rotorpy(bad)
