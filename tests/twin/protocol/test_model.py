"""The degradation and power equations pinned to the readings decided in MODEL_NOTES.

Every printed value of the MODEL_NOTES table is checked at noise z = 0 to the precision it is
printed with; the power draws are checked statistically with z ~ N(0, 1) from a seeded generator.
"""

from __future__ import annotations

import math
import random
import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.protocol import equations as M
from twin.protocol import params as P

SETTINGS = settings(max_examples=300, derandomize=True, deadline=None)
N_DRAWS = 10_000


def draws(seed: int, n: int = N_DRAWS) -> list[float]:
    rng = random.Random(seed)
    return [rng.gauss(0.0, 1.0) for _ in range(n)]


def assert_mean_sd(samples: list[float], mean: float, sd: float) -> None:
    """Sample mean within 5 standard errors and sample sd within 5 % of the model's."""
    n = len(samples)
    m = statistics.fmean(samples)
    s = statistics.stdev(samples)
    assert abs(m - mean) < 5.0 * sd / math.sqrt(n), (m, mean)
    # The standard error of a sample sd is sd / sqrt(2n), 0.7 % at n = 10,000.
    assert s == pytest.approx(sd, rel=0.05), (s, sd)


# --- s(x) and n(dc) --------------------------------------------------------------------------


def test_sigmoid_values_and_overflow_safety():
    assert M.sigmoid(0.0) == 0.5
    assert M.sigmoid(5.0) == pytest.approx(1.0 / (1.0 + math.exp(-5.0)))
    assert M.sigmoid(-5.0) == pytest.approx(1.0 - M.sigmoid(5.0))
    assert M.sigmoid(1e6) == 1.0
    assert M.sigmoid(-1e6) == 0.0


@pytest.mark.parametrize("z", [-3.0, 0.0, 1.0, 7.5])
def test_dc_noise_is_zero_for_a_healthy_subsystem(z):
    # n(dc) ~ N(0, 0.1 dc): no degradation, no noise.
    assert M.dc_noise(0.0, z) == 0.0


def test_dc_noise_sd_is_ten_percent_of_dc():
    assert M.dc_noise(0.5, 1.0) == pytest.approx(0.05)
    assert M.dc_noise(0.5, -2.0) == pytest.approx(-0.1)
    assert M.dc_noise(0.5, 0.0) == 0.0


def test_dc_noise_distribution():
    dc = 0.4
    assert_mean_sd([M.dc_noise(dc, z) for z in draws(1)], 0.0, P.DC_NOISE * dc)


# --- wheel speed factor D_{l,r} ----------------------------------------------------------


@pytest.mark.parametrize(
    ("dc", "load", "printed"),
    [
        (0.5, 0.0, 1.00),
        (1.0, 0.0, 0.99),
        (1.5, 0.0, 0.50),
        (0.0, 1.0, 0.99),
        (0.3, 1.0, 0.88),
        (0.5, 1.0, 0.50),
    ],
)
def test_wheel_speed_factor_matches_model_notes(dc, load, printed):
    assert round(M.wheel_speed_factor(dc, load), 2) == pytest.approx(printed)
    assert M.wheel_speed_factor(dc, load, z=0.0) == M.wheel_speed_factor(dc, load)


def test_empty_robot_loses_no_speed_below_dc_one():
    # "an empty robot loses no speed until dc > 1"
    for i in range(101):
        assert M.wheel_speed_factor(i / 100.0, 0.0) >= 0.99


def test_wheel_speed_factor_decreases_with_dc_and_load():
    dcs = [i / 20.0 for i in range(41)]
    for load in (0.0, 0.5, 1.0):
        values = [M.wheel_speed_factor(dc, load) for dc in dcs]
        assert all(a > b for a, b in zip(values, values[1:], strict=False))
    assert M.wheel_speed_factor(0.3, 1.0) < M.wheel_speed_factor(0.3, 0.5)
    assert M.wheel_speed_factor(0.3, 0.5) < M.wheel_speed_factor(0.3, 0.0)


@SETTINGS
@given(
    dc=st.floats(0.0, 20.0),
    load=st.floats(0.0, 1.0),
    z=st.floats(-1e6, 1e6),
)
def test_wheel_speed_factor_is_a_fraction(dc, load, z):
    d = M.wheel_speed_factor(dc, load, z)
    assert 0.0 <= d <= 1.0


# --- excavation rate factor D_E --------------------------------------------------------------


@pytest.mark.parametrize(
    ("dc", "printed", "digits"),
    [(0.0, 0.99, 2), (0.3, 0.88, 2), (0.4, 0.73, 2), (0.5, 0.50, 2), (1.0, 0.007, 3)],
)
def test_excavation_rate_factor_matches_model_notes(dc, printed, digits):
    assert round(M.excavation_rate_factor(dc), digits) == pytest.approx(printed)


def test_excavation_rate_factor_decreases_to_incapable():
    values = [M.excavation_rate_factor(i / 20.0) for i in range(41)]
    assert all(a > b for a, b in zip(values, values[1:], strict=False))
    # "eventually completely incapable of excavating"
    assert M.excavation_rate_factor(2.0) < 1e-6


@SETTINGS
@given(dc=st.floats(0.0, 20.0), z=st.floats(-1e6, 1e6))
def test_excavation_rate_factor_is_a_fraction(dc, z):
    assert 0.0 <= M.excavation_rate_factor(dc, z) <= 1.0


def test_ideal_robot_digs_one_load_in_five_seconds_for_ten_percent_battery():
    # MODEL_NOTES: "ideal robot digs one full load (M_R) for 10% of battery at 0.02 P0/s, i.e. in
    # 5 s"; the D_E(0) = 0.993 reading leaves 0.7 % of the block for a sixth second.
    dug = M.excavation_rate(0.0) * 5.0
    assert dug == pytest.approx(P.BLOCK_MASS * M.excavation_rate_factor(0.0))
    assert M.excavation_rate_factor(0.0) == pytest.approx(0.993, abs=5e-4)
    assert dug == pytest.approx(1.0, abs=0.01)
    assert M.excavation_rate(0.0) == pytest.approx(P.EXCAVATION_RATE_MAX * 0.993, abs=1e-4)
    assert M.excavation_power(0.0) * 5.0 == pytest.approx(0.1)


def test_excavation_rate_is_max_times_factor():
    for dc in (0.0, 0.25, 0.5, 1.0):
        for z in (-1.0, 0.0, 2.0):
            assert M.excavation_rate(dc, z) == pytest.approx(
                P.EXCAVATION_RATE_MAX * M.excavation_rate_factor(dc, z)
            )


# --- sensing range d = d_max - D_s -----------------------------------------------------------


def test_sensing_range_matches_model_notes():
    assert M.sensing_range(0.0) == pytest.approx(2.5)
    assert M.sensing_range(0.144) == pytest.approx(2.0, abs=1e-3)
    # dc where d = 2.0 exactly: 2 - 2 exp(-2 dc) = 0.5 -> dc = ln(4/3) / 2 = 0.1438
    assert M.sensing_range(math.log(4.0 / 3.0) / 2.0) == pytest.approx(2.0)
    assert M.sensing_range(5.0) == pytest.approx(0.5, abs=1e-4)
    assert M.sensing_range(50.0) == 0.5


def test_sensing_degradation_as_printed():
    for dc in (0.0, 0.1, 0.5, 2.0):
        assert M.sensing_degradation(dc) == pytest.approx(2.0 - 2.0 * math.exp(-2.0 * dc))


def test_sensing_range_decreases_with_dc():
    values = [M.sensing_range(i / 10.0) for i in range(31)]
    assert all(a > b for a, b in zip(values, values[1:], strict=False))


@SETTINGS
@given(dc=st.floats(0.0, 10.0), z=st.floats(-50.0, 50.0))
def test_sensing_range_stays_within_physical_interval(dc, z):
    # "never below 0.5 m"; the noise cannot lift it above d_max either.
    d = M.sensing_range(dc, z)
    assert P.D_MIN <= d <= P.D_MAX


def test_sensing_range_stays_within_physical_interval_for_any_z():
    # Each pair makes dc + n < -355, so exp(-2 (dc + n)) exceeds the float range.
    for dc, z in ((0.1, -1e6), (1.0, -1e4), (10.0, -1e3)):
        assert P.D_MIN <= M.sensing_range(dc, z) <= P.D_MAX


def test_sensing_range_clips_negative_noise_to_d_max():
    # At small dc a negative draw makes D_s negative: the range is clipped to d_max.
    assert M.sensing_degradation(0.05, -20.0) < 0.0
    assert M.sensing_range(0.05, -20.0) == P.D_MAX


# --- power multiplier p = 2 - exp(-5 dc) ---------------------------------------------------


@pytest.mark.parametrize(("dc", "printed"), [(0.0, 1.0), (0.139, 1.5), (0.3, 1.78)])
def test_power_multiplier_matches_model_notes(dc, printed):
    assert round(M.power_multiplier(dc), 2) == pytest.approx(printed)


def test_power_multiplier_approximately_doubles_by_dc_03():
    assert M.power_multiplier(0.0) == 1.0
    assert 1.75 < M.power_multiplier(0.3) < 2.0
    assert M.power_multiplier(10.0) == pytest.approx(2.0)


@pytest.mark.parametrize("dc", [0.0, 0.01, 0.139, 0.15, 0.3, 1.0, 3.0])
def test_dc_at_power_multiplier_inverts_power_multiplier(dc):
    assert M.dc_at_power_multiplier(M.power_multiplier(dc)) == pytest.approx(dc, abs=1e-9)


def test_dc_at_power_multiplier_of_one_and_a_half():
    assert M.dc_at_power_multiplier(1.5) == pytest.approx(math.log(2.0) / 5.0)
    assert M.dc_at_power_multiplier(1.5) == pytest.approx(0.139, abs=1e-3)


@pytest.mark.parametrize("p", [0.0, 0.999, 2.0, 2.5, -1.0, math.nan, math.inf, -math.inf])
def test_dc_at_power_multiplier_rejects_out_of_range(p):
    with pytest.raises(ValueError, match="power multiplier"):
        M.dc_at_power_multiplier(p)


# --- wheel power ---------------------------------------------------------------------------


@pytest.mark.parametrize("share", [0.0, -0.5])
def test_idle_wheel_draws_nothing(share):
    for z in (-3.0, 0.0, 3.0):
        assert M.wheel_power(share, 1.0, 0.5, z) == 0.0


def test_wheel_power_at_full_share_empty_and_ideal():
    assert M.wheel_power(1.0, 0.0, 0.0) == pytest.approx(P.WHEEL_POWER)
    assert M.wheel_power(1.0, 0.0, 0.0) == pytest.approx(2.2e-3)


@pytest.mark.parametrize("share", [0.1, 0.25, 0.5, 0.9])
def test_wheel_power_is_proportional_to_share(share):
    for load, dc, z in ((0.0, 0.0, 0.0), (1.0, 0.3, 0.0), (0.5, 0.1, 1.3)):
        assert M.wheel_power(share, load, dc, z) == pytest.approx(
            share * M.wheel_power(1.0, load, dc, z)
        )


@pytest.mark.parametrize("dc", [0.0, 0.15, 0.3])
def test_wheel_power_doubles_with_full_load(dc):
    assert M.wheel_power(1.0, 1.0, dc) == pytest.approx(2.0 * M.wheel_power(1.0, 0.0, dc))


def test_wheel_power_scales_with_power_multiplier():
    for dc in (0.139, 0.3):
        assert M.wheel_power(1.0, 0.0, dc) == pytest.approx(M.power_multiplier(dc) * P.WHEEL_POWER)


@pytest.mark.parametrize("load", [0.0, 1.0])
def test_wheel_power_distribution(load):
    samples = [M.wheel_power(1.0, load, 0.0, z) for z in draws(2)]
    assert_mean_sd(samples, (1.0 + load) * 2.2e-3, 2.2e-4)


def test_wheel_power_distribution_degraded():
    dc = 0.3
    samples = [M.wheel_power(1.0, 0.0, dc, z) for z in draws(3)]
    assert_mean_sd(samples, M.power_multiplier(dc) * 2.2e-3, 2.2e-4)


@SETTINGS
@given(
    share=st.floats(-1.0, 1.0),
    load=st.floats(0.0, 1.0),
    dc=st.floats(0.0, 10.0),
    z=st.floats(-1e3, 1e3),
)
def test_wheel_power_is_never_negative(share, load, dc, z):
    assert M.wheel_power(share, load, dc, z) >= 0.0


# --- sensing and excavation power ----------------------------------------------------------


def test_sensing_power_at_zero_noise():
    assert M.sensing_power() == pytest.approx(1.67e-4)
    assert M.sensing_power(0.0) == P.SENSING_POWER


def test_sensing_power_distribution():
    assert_mean_sd([M.sensing_power(z) for z in draws(4)], 1.67e-4, 1.67e-5)


@pytest.mark.parametrize("dc", [0.0, 0.139, 0.3])
def test_excavation_power_at_zero_noise(dc):
    assert M.excavation_power(dc) == pytest.approx(M.power_multiplier(dc) * 0.02)


@pytest.mark.parametrize("dc", [0.0, 0.3])
def test_excavation_power_distribution(dc):
    p = M.power_multiplier(dc)
    samples = [M.excavation_power(dc, z) for z in draws(5)]
    assert_mean_sd(samples, p * 0.02, p * 0.002)


@SETTINGS
@given(dc=st.floats(0.0, 10.0), z=st.floats(-1e3, 1e3))
def test_power_draws_are_never_negative(dc, z):
    assert M.sensing_power(z) >= 0.0
    assert M.excavation_power(dc, z) >= 0.0
