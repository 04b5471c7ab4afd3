"""The paper's degradation and power equations, as MODEL_NOTES decides to read them.

Pure scalar functions, no state and no randomness of their own: the caller passes the noise draw
``z ~ N(0, 1)`` so that the world owns every random number (one generator, fixed draw order).
The robot agent imports these only to derive its PFDDR thresholds from the published model.
"""

from __future__ import annotations

import math

from twin.protocol import params as P


def sigmoid(x: float) -> float:
    """s(x) = 1 / (1 + exp(-x)), overflow-safe."""
    if x >= 0.0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


def dc_noise(dc: float, z: float) -> float:
    """n(dc) ~ N(0, 0.1 dc): "sigma is 10% of the core value it is added to"."""
    return P.DC_NOISE * dc * z


def wheel_speed_factor(dc: float, load: float, z: float = 0.0) -> float:
    """D_{l,r} = s(-10 (dc + n + load - 1.5)), with load = M_L / M_R (MODEL_NOTES reading).

    Empty robot: 1.00 at dc 0.5, 0.99 at 1.0, 0.50 at 1.5; full robot: 0.99 at 0, 0.50 at 0.5.
    """
    return sigmoid(-10.0 * (dc + dc_noise(dc, z) + load - 1.5))


def excavation_rate_factor(dc: float, z: float = 0.0) -> float:
    """D_E = s(-10 (dc_E + n - 0.5)): 0.99 at 0, 0.88 at 0.3, 0.50 at 0.5, 0.007 at 1.0."""
    return sigmoid(-10.0 * (dc + dc_noise(dc, z) - 0.5))


def sensing_degradation(dc: float, z: float = 0.0) -> float:
    """D_s = 2 - 2 exp(-2 (dc_s + n)), as printed."""
    return 2.0 - 2.0 * math.exp(-2.0 * (dc + dc_noise(dc, z)))


def sensing_range(dc: float, z: float = 0.0) -> float:
    """d = d_max - D_s, "never below 0.5 m": 2.5 m at 0, 2.0 m at dc ≈ 0.144, 0.5 m in the limit.

    The noise can push the argument of D_s slightly below zero at tiny dc; the range is clipped
    to the physical interval [d_min, d_max].
    """
    x = max(0.0, dc + dc_noise(dc, z))  # clip first: exp() of a huge negative draw overflows
    d = P.D_MAX - (2.0 - 2.0 * math.exp(-2.0 * x))
    return min(P.D_MAX, max(P.D_MIN, d))


def power_multiplier(dc: float) -> float:
    """p = 2 - exp(-5 dc): 1.0 at 0, 1.5 at 0.139, 1.78 at 0.3 ("approximately doubles")."""
    return 2.0 - math.exp(-5.0 * dc)


def dc_at_power_multiplier(p: float) -> float:
    """Inverse of :func:`power_multiplier`: the dc at which the draw is ``p`` times ideal."""
    if not 1.0 <= p < 2.0:
        raise ValueError(f"power multiplier must be in [1, 2), got {p}")
    return -math.log(2.0 - p) / 5.0


def wheel_power(share: float, load: float, dc: float, z: float = 0.0) -> float:
    """Draw of one wheel in P0/s: share x ((1 + load) p 2.2e-3 + N(0, 2.2e-4)).

    ``share`` is |commanded speed| / v_max in [0, 1]: "a wheel draws in proportion to the share of
    full speed it is commanded (an idle wheel draws nothing)". Never negative.
    """
    if share <= 0.0:
        return 0.0
    core = (1.0 + load) * power_multiplier(dc) * P.WHEEL_POWER
    return max(0.0, share * (core + P.WHEEL_POWER_SIGMA * z))


def sensing_power(z: float = 0.0) -> float:
    """Sensing and communication draw in P0/s, always on: 1.67e-4 + N(0, 1.67e-5)."""
    return max(0.0, P.SENSING_POWER + P.SENSING_POWER_SIGMA * z)


def excavation_power(dc: float, z: float = 0.0) -> float:
    """Excavation draw in P0/s while digging: p_E (0.02 + N(0, 0.002))."""
    return max(0.0, power_multiplier(dc) * (P.EXCAVATION_POWER + P.EXCAVATION_POWER_SIGMA * z))


def excavation_rate(dc: float, z: float = 0.0) -> float:
    """ΔE = ΔE_max D_E in M_R per second."""
    return P.EXCAVATION_RATE_MAX * excavation_rate_factor(dc, z)
