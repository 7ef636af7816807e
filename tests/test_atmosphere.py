"""The atmosphere against independent answers: MIL-F-8785C's numbers worked by hand, the
Dryden spectra and autocorrelations in closed form, a second implementation of the
standard's filters (scipy's discretisation of its transfer functions, the way RotorPy
builds its filter), the 1-cosine gust's formula, and seeds (docs/wind.md)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import signal

from waypoint_mpc.atmosphere.dryden import (
    STATE_SIZE,
    ScaleVariant,
    TurbulenceIntensity,
    TurbulenceParameters,
    dryden_advance,
    dryden_psd,
    low_altitude_parameters,
    mil_f_8785c_parameters,
    stationary_state,
)
from waypoint_mpc.atmosphere.field import Turbulence, WindField
from waypoint_mpc.atmosphere.gusts import GustAmplitudes, OneCosineGust, RandomGusts
from waypoint_mpc.atmosphere.mean_wind import MeanWind, ShearLaw
from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]

SIGMA = np.array([1.5, 1.0, 0.5])
LENGTH = 1.0  # [m] every axis: the record is sized in length scales
# Record: 20,000 length scales. The variance estimate of an exponentially correlated
# process over T has a relative std of sqrt(2 L / T) = 1%, so the 5% bound is 5 sigma; the
# autocorrelation integrated over [0, 3 L] scatters by about 1.2% (measured over 12 seeds),
# so the 10% bound is 8 sigma; octave-band means of the Welch PSD scatter by at most 4%
# in the lowest band (8 bins of ~200 averages, from Omega L = 0.25 up), so the 20% band
# is 5 sigma (no failure in 90 records of 15 seeds).
RECORD = 20_000.0 * LENGTH
STEPS = (0.05, 0.5)  # [m] distance per sample: a fine and a coarse integration step


def _realise(step: float, seed: int = 7) -> FloatArray:
    parameters = TurbulenceParameters(SIGMA, np.full(3, LENGTH))
    rng = np.random.default_rng(seed)
    state = stationary_state(rng, parameters)
    n = int(RECORD / step)
    out = np.empty((n, 3))
    normals = rng.standard_normal((n, STATE_SIZE))
    dryden_advance(state, normals, np.full(n, step), SIGMA, np.full(3, LENGTH), out)
    return out


@pytest.fixture(scope="module", params=STEPS, ids=lambda s: f"step-{s:g}L")
def realisation(request: pytest.FixtureRequest) -> tuple[float, FloatArray]:
    step = float(request.param)
    return step, _realise(step)


def _autocorrelation(x: FloatArray, lags: int) -> FloatArray:
    x = x - x.mean()
    n = len(x)
    spectrum = np.fft.rfft(x, 2 * n)
    full = np.fft.irfft(spectrum * np.conj(spectrum))[:lags]
    return np.asarray(full / np.arange(n, n - lags, -1))


def _dryden_autocorrelation(xi: FloatArray, length: float, longitudinal: bool) -> FloatArray:
    """MIL-F-8785C's correlations over sigma^2: e^(-xi/L) (u), (1 - xi/2L) e^(-xi/L) (v, w)."""
    decay = np.exp(-xi / length)
    return np.asarray(decay if longitudinal else (1.0 - xi / (2.0 * length)) * decay)


def test_the_variance_of_every_axis_is_sigma_squared_within_5_percent(
    realisation: tuple[float, FloatArray],
) -> None:
    _, wind = realisation
    np.testing.assert_allclose(wind.var(axis=0), SIGMA**2, rtol=0.05)


def test_the_integral_length_scale_from_the_autocorrelation_is_within_10_percent(
    realisation: tuple[float, FloatArray],
) -> None:
    """Integrated over [0, 3 L] (beyond it the estimate is noise) and compared with the same
    integral of the standard's correlation function on the same lags; the full integral
    scales are L (u) and L/2 (v, w)."""
    step, wind = realisation
    lags = round(3.0 * LENGTH / step) + 1
    xi = step * np.arange(lags)
    for axis in range(3):
        rho = _autocorrelation(wind[:, axis], lags)
        rho /= rho[0]
        exact = _dryden_autocorrelation(xi, LENGTH, axis == 0)
        measured = np.trapezoid(rho, xi) / np.trapezoid(exact, xi) * (LENGTH if axis == 0 else 0.5)
        assert measured == pytest.approx(LENGTH if axis == 0 else 0.5 * LENGTH, rel=0.10)


def _aliased_psd(f: FloatArray, step: float, sigma: float, longitudinal: bool) -> FloatArray:
    """The spectrum [(m/s)^2 per cycle/m] of the continuous process sampled every ``step``:
    the standard's one-sided spectrum folded about the sampling frequency."""
    fs = 1.0 / step
    total = np.zeros_like(f)
    for k in range(-400, 401):
        total += (
            2.0 * np.pi * dryden_psd(2.0 * np.pi * np.abs(f + k * fs), sigma, LENGTH, longitudinal)
        )
    return total


def test_the_welch_spectrum_of_every_axis_lies_within_20_percent_of_dryden_per_octave(
    realisation: tuple[float, FloatArray],
) -> None:
    step, wind = realisation
    nperseg = 4096 if step < 0.1 else 512
    for axis in range(3):
        f, p = signal.welch(wind[:, axis], fs=1.0 / step, nperseg=nperseg)
        expected = _aliased_psd(f, step, SIGMA[axis], axis == 0)
        edges = 8 * 2 ** np.arange(0, int(np.log2(len(f) / 16)))
        for lo, hi in itertools.pairwise(edges):
            ratio = p[lo:hi].mean() / expected[lo:hi].mean()
            assert ratio == pytest.approx(1.0, abs=0.20), (axis, f[lo], ratio)


def test_the_statistics_do_not_depend_on_the_step() -> None:
    """The fine and coarse records' variances agree within their combined 5% bounds, and
    the correlation at a common lag (L) agrees with the standard's at both."""
    fine, coarse = (_realise(step, seed=11) for step in STEPS)
    np.testing.assert_allclose(fine.var(axis=0), coarse.var(axis=0), rtol=0.07)
    for wind, step in ((fine, STEPS[0]), (coarse, STEPS[1])):
        lag = round(LENGTH / step)
        for axis in range(3):
            rho = _autocorrelation(wind[:, axis], lag + 1)
            expected = _dryden_autocorrelation(np.array([LENGTH]), LENGTH, axis == 0)[0]
            assert rho[lag] / rho[0] == pytest.approx(expected, abs=0.03)


def test_a_second_implementation_of_the_standards_filters_agrees() -> None:
    """The standard's time-domain transfer functions at V = 10 m/s, L = 10 m, discretised
    by scipy (zero-order hold, as RotorPy does), driven by white noise of the standard's
    unit one-sided spectrum (variance pi / dt): the same sigma and spectrum as ours. With
    RotorPy's drive (uniform on [-1, 1], no 1/sqrt(dt)) the same filter realises only
    sigma sqrt(dt / 3 pi), which docs/wind.md reports."""
    V, L, sigma, dt = 10.0, 10.0, 1.0, 0.01
    tau = L / V
    n = int(5_000.0 / dt)  # 5,000 time constants: sigma's estimate scatters by 2%
    rng = np.random.default_rng(3)
    drive = rng.standard_normal(n) * math.sqrt(math.pi / dt)
    u_tf = ([sigma * math.sqrt(2.0 * L / (math.pi * V))], [tau, 1.0])
    v_tf = (
        [
            sigma * math.sqrt(L / (math.pi * V)) * math.sqrt(3.0) * tau,
            sigma * math.sqrt(L / (math.pi * V)),
        ],
        [tau**2, 2.0 * tau, 1.0],
    )
    second = []
    for num, den in (u_tf, v_tf):
        b, a, _ = signal.cont2discrete((num, den), dt, method="zoh")
        second.append(signal.lfilter(np.ravel(b), a, drive))
    field = WindField(
        turbulence=Turbulence(TurbulenceParameters(np.full(3, sigma), np.full(3, L))), seed=5
    )
    ours = field.stream().sample(0.0, dt, n, np.zeros(3), np.array([V, 0.0, 0.0]))
    for mine, theirs in ((ours[:, 0], second[0]), (ours[:, 1], second[1])):
        assert theirs.std() == pytest.approx(sigma, rel=0.06)
        assert mine.std() == pytest.approx(theirs.std(), rel=0.08)
        f, p_mine = signal.welch(mine, fs=1.0 / dt, nperseg=4096)
        _, p_theirs = signal.welch(theirs, fs=1.0 / dt, nperseg=4096)
        band = (f > 0.02) & (f < 5.0)
        np.testing.assert_allclose(
            np.convolve(p_mine[band], np.ones(16), "valid"),
            np.convolve(p_theirs[band], np.ones(16), "valid"),
            rtol=0.25,
        )
    b, a, _ = signal.cont2discrete(u_tf, dt, method="zoh")
    rotorpy_like = signal.lfilter(np.ravel(b), a, rng.uniform(-1.0, 1.0, n))
    assert rotorpy_like.std() == pytest.approx(sigma * math.sqrt(dt / (3.0 * math.pi)), rel=0.06)


def test_mil_f_8785c_low_altitude_parameters_match_the_hand_worked_light_case() -> None:
    """h = 10 m = 32.81 ft: 0.177 + 0.000823 h = 0.20400; sigma_w = 0.1 x 15 kt = 0.7717 m/s,
    sigma_u = 0.7717 / 0.204^0.4 = 1.4574 m/s, L_u = 32.81 ft / 0.204^1.2 = 67.37 m, L_w = 10 m."""
    p = low_altitude_parameters(TurbulenceIntensity.LIGHT, 10.0)
    np.testing.assert_allclose(p.sigma, [1.4574, 1.4574, 0.77167], rtol=2e-4)
    np.testing.assert_allclose(p.length_scale, [67.37, 67.37, 10.0], rtol=2e-4)
    severe = low_altitude_parameters(TurbulenceIntensity.SEVERE, 10.0)
    np.testing.assert_allclose(severe.sigma, 3.0 * p.sigma)
    handbook = low_altitude_parameters(TurbulenceIntensity.LIGHT, 10.0, ScaleVariant.MIL_HDBK_1797)
    np.testing.assert_allclose(handbook.length_scale, p.length_scale * [1.0, 0.5, 0.5])
    low = low_altitude_parameters(TurbulenceIntensity.LIGHT, 1.0)
    assert low.length_scale[2] == pytest.approx(3.048)  # the standard's 10 ft floor


def test_heights_beyond_the_low_altitude_model_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"wind\.turbulence\.height.*1000 ft"):
        low_altitude_parameters(TurbulenceIntensity.LIGHT, 400.0)


FT = 0.3048


def test_mil_f_8785c_blends_linearly_from_1000_to_2000_ft_and_uses_the_chart_above() -> None:
    """Hand-worked. At 1000 ft the low-altitude model is isotropic: 0.177 + 0.000823 x 1000 =
    1, so sigma = 0.1 W20 = 1.5 kt = 2.5317 ft/s and L = 1000 ft on every axis. At 2000 ft
    the chart (light: exceedance 1e-2) between 1750 ft (6.9 ft/s) and 3750 ft (7.4 ft/s)
    gives 6.9 + 0.5 x 250/2000 = 6.9625 ft/s, L = 1750 ft. At 1500 ft, halfway: sigma =
    4.7471 ft/s = 1.44692 m/s, L = 1375 ft = 419.10 m. At 5000 ft moderate (1e-3):
    10.6 - 0.5 x 1250/3750 = 10.4333 ft/s."""
    light = TurbulenceIntensity.LIGHT
    at_1000 = mil_f_8785c_parameters(light, 1000 * FT)
    np.testing.assert_allclose(at_1000.sigma, 2.5317 * FT, rtol=1e-4)
    np.testing.assert_allclose(at_1000.length_scale, 1000 * FT, rtol=1e-12)
    np.testing.assert_allclose(mil_f_8785c_parameters(light, 2000 * FT).sigma, 6.9625 * FT)
    mid = mil_f_8785c_parameters(light, 1500 * FT)
    np.testing.assert_allclose(mid.sigma, 1.44692, rtol=1e-4)
    np.testing.assert_allclose(mid.length_scale, 419.10, rtol=1e-4)
    handbook = mil_f_8785c_parameters(light, 1500 * FT, ScaleVariant.MIL_HDBK_1797)
    np.testing.assert_allclose(handbook.length_scale, mid.length_scale * [1.0, 0.5, 0.5])
    high = mil_f_8785c_parameters(TurbulenceIntensity.MODERATE, 5000 * FT)
    np.testing.assert_allclose(high.sigma, 10.4333 * FT, rtol=1e-4)
    np.testing.assert_allclose(high.length_scale, 1750 * FT)
    low = mil_f_8785c_parameters(light, 10.0)  # below 1000 ft: the low-altitude model
    np.testing.assert_array_equal(low.sigma, low_altitude_parameters(light, 10.0).sigma)
    with pytest.raises(ConfigError, match=r"wind\.turbulence\.height.*80000 ft"):
        mil_f_8785c_parameters(light, 25000.0)


@pytest.mark.parametrize(
    ("sigma", "length", "field"),
    [
        ((-1.0, 1.0, 1.0), (1.0, 1.0, 1.0), "sigma"),
        ((1.0, 1.0, 1.0), (1.0, 0.0, 1.0), "length_scale"),
    ],
)
def test_negative_sigma_and_non_positive_length_scales_are_refused(
    sigma: tuple[float, ...], length: tuple[float, ...], field: str
) -> None:
    with pytest.raises(ConfigError, match=rf"wind\.turbulence\.{field}"):
        TurbulenceParameters(np.array(sigma), np.array(length))


def _light_field(seed: int, **extra: object) -> WindField:
    """Light turbulence advected at a floor of 50 m/s, above any airspeed here, so the
    advection speed is the same whatever the calls."""
    turbulence = Turbulence(low_altitude_parameters(TurbulenceIntensity.LIGHT, 10.0), 50.0)
    return WindField(MeanWind(np.array([3.0, 1.0, 0.0])), turbulence, seed=seed, **extra)  # type: ignore[arg-type]


def _fly(stream_field: WindField, chunk: int, n: int = 600) -> FloatArray:
    stream = stream_field.stream()
    parts = []
    for start in range(0, n, chunk):
        parts.append(stream.sample(start * 0.002, 0.002, chunk, np.zeros(3), np.zeros(3)))
    return np.concatenate(parts)


def test_the_same_seed_gives_bit_identical_wind_whatever_the_control_period() -> None:
    """50 samples a call (0.1 s at 500 Hz) or 25 (0.05 s): the same wind, bit for bit, at
    the same advection speed (the noise drawn does not depend on the calls)."""
    a = _fly(_light_field(4), 50)
    assert np.array_equal(a, _fly(_light_field(4), 50))
    assert np.array_equal(a, _fly(_light_field(4), 25))
    assert not np.array_equal(a, _fly(_light_field(5), 50))


def test_random_gusts_leave_the_turbulence_of_the_seed_unchanged() -> None:
    gusts = RandomGusts(rate=5.0, amplitude=2.0, duration=0.5)
    plain = _fly(_light_field(4), 50)
    gusty = _fly(_light_field(4, random_gusts=gusts), 50)
    times = 0.002 * np.arange(len(plain))
    replay = _light_field(4, random_gusts=gusts).stream().gusts
    np.testing.assert_allclose(gusty - plain, replay.velocities(times), atol=1e-12)
    assert np.abs(gusty - plain).max() > 0.1


def test_the_one_cosine_gust_follows_its_closed_form() -> None:
    """w = A/2 (1 - cos(2 pi (t - t0) / T)) on [t0, t0 + T]: 0 at the ends, A/2 a quarter in,
    A half way, and nothing outside."""
    gust = OneCosineGust(start=2.0, duration=4.0, amplitude=np.array([2.0, -1.0, 0.5]))
    times = np.array([1.9, 2.0, 3.0, 4.0, 5.0, 6.0, 6.1])
    shape = np.array([0.0, 0.0, 0.5, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(gust.velocities(times), shape[:, None] * gust.amplitude, atol=1e-15)
    calm = WindField(gusts=(gust,)).stream()
    np.testing.assert_allclose(
        calm.sample(3.0, 1.0, 3, np.zeros(3), np.zeros(3)),
        shape[2:5, None] * gust.amplitude,
        atol=1e-15,
    )


def test_random_gusts_arrive_at_their_rate_with_their_mean_amplitude() -> None:
    """2,000 arrivals: the count's Poisson std is 2.2%, the Rayleigh mean's 1.2%."""
    model = RandomGusts(rate=0.5, amplitude=3.0, distribution=GustAmplitudes.RAYLEIGH)
    rng = np.random.default_rng(0)
    starts, speeds, t = [], [], 0.0
    for _ in range(2000):
        gust = model.draw(rng, t)
        t = gust.start
        starts.append(t)
        speeds.append(float(np.linalg.norm(gust.amplitude)))
        assert gust.amplitude[2] == 0.0
    assert 2000 / starts[-1] == pytest.approx(0.5, rel=0.1)
    assert np.mean(speeds) == pytest.approx(3.0, rel=0.06)


def test_shear_laws_scale_the_mean_wind_with_height() -> None:
    power = MeanWind(np.array([4.0, 0.0, 0.0]), 10.0, ShearLaw.POWER, exponent=1.0 / 7.0)
    np.testing.assert_allclose(power.at(20.0), [4.0 * 2.0 ** (1.0 / 7.0), 0.0, 0.0])
    assert power.factor(0.0) == 0.0
    log = MeanWind(np.array([4.0, 0.0, 0.0]), 10.0, ShearLaw.LOG, roughness_length=0.1)
    assert log.factor(10.0) == pytest.approx(1.0)
    assert log.factor(1.0) == pytest.approx(math.log(10.0) / math.log(100.0))
    assert log.factor(0.05) == 0.0
    with pytest.raises(ConfigError, match=r"wind\.roughness_length.*below the reference height"):
        MeanWind(np.zeros(3), 10.0, ShearLaw.LOG, roughness_length=20.0)


def test_the_turbulence_is_advected_at_the_airspeed_with_its_floor() -> None:
    """In time, the u correlation decays as e^(-V t / L): at V = 20 m/s the lag of L / V has
    correlation 1/e; hovering in calm air the floor V_min = 2 m/s sets it."""
    parameters = TurbulenceParameters(np.ones(3), np.full(3, 10.0))
    for velocity, speed in ((np.array([20.0, 0.0, 0.0]), 20.0), (np.zeros(3), 2.0)):
        field = WindField(turbulence=Turbulence(parameters), seed=9)
        dt = 0.05
        n = int(4000.0 * 10.0 / speed / dt)  # 4,000 length scales
        wind = field.stream().sample(0.0, dt, n, np.zeros(3), velocity)
        lag = round(10.0 / speed / dt)
        rho = _autocorrelation(wind[:, 0], lag + 1)
        assert rho[lag] / rho[0] == pytest.approx(math.exp(-1.0), abs=0.04)


def test_the_longitudinal_turbulence_lies_along_the_horizontal_mean_wind() -> None:
    """u only (sigma_v = sigma_w = 0) in a mean wind towards +y: the turbulence is all on y
    (x changes by cos(pi/2) u ~ 1e-16 u at most), and the mean is kept."""
    field = WindField(
        mean=MeanWind(np.array([0.0, 3.0, 0.0])),
        turbulence=Turbulence(TurbulenceParameters(np.array([2.0, 0.0, 0.0]), np.full(3, 10.0))),
        seed=1,
    )
    wind = field.stream().sample(0.0, 0.01, 200, np.zeros(3), np.zeros(3))
    assert np.max(np.abs(wind[:, 0])) < 1e-12
    assert np.std(wind[:, 1]) > 0.5
    np.testing.assert_array_equal(wind[:, 2], 0.0)
