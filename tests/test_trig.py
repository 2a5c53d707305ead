"""wire.trig.cos_sin against libm and against pi computed independently (Machin's formula): the
split of pi/2, two units in the last place at most over every range the yaw reaches, the
special values, and the same floats interpreted and compiled."""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import numba
import numpy as np
import pytest

from wire.trig import P1, P2, P3, cos_sin


def machin_pi(digits: int = 70) -> Decimal:
    """pi = 16 atan(1/5) - 4 atan(1/239), the series summed in Decimal."""
    getcontext().prec = digits + 10

    def atan_inv(n: int) -> Decimal:
        x, total, k = Decimal(1) / n, Decimal(0), 0
        term = x
        while term != 0:
            total += term / (2 * k + 1) * (-1) ** k
            k += 1
            term = x ** (2 * k + 1)
        return total

    return 16 * atan_inv(5) - 4 * atan_inv(239)


def significant_bits(value: float) -> int:
    mantissa, _ = math.frexp(value)
    bits = 0
    while mantissa != int(mantissa):
        mantissa *= 2
        bits += 1
    return bits


def test_the_split_of_half_pi() -> None:
    half_pi = machin_pi() / 2
    # p3 (in [2^-69, 2^-68)) is rounded to 53 bits: within half its last unit, 2^-122
    assert abs(Decimal(P1) + Decimal(P2) + Decimal(P3) - half_pi) <= Decimal(2) ** -122
    assert significant_bits(P1) <= 33 and significant_bits(P2) <= 33
    # so n p1 and n p2 are exact for |n| < 2^20: 33 + 20 bits fit in a double's 53
    n = float(2**20 - 1)
    assert Decimal(n * P1) == Decimal(n) * Decimal(P1)
    assert Decimal(n * P2) == Decimal(n) * Decimal(P2)


def ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return np.abs(got - want) / np.spacing(np.abs(want))


@pytest.mark.parametrize("span", [1e-6, 1.0, math.pi, 10.0, 1e3, 2.0**20])
def test_within_two_units_in_the_last_place_of_libm(span: float) -> None:
    rng = np.random.default_rng(int(span * 1000) % 2**32)
    x = np.concatenate([rng.uniform(-span, span, 20_000),
                        np.arange(-64, 65) * (math.pi / 4)])  # the quadrant boundaries
    got = np.array([cos_sin(float(v)) for v in x])
    assert ulps(got[:, 0], np.cos(x)).max() <= 2.0
    assert ulps(got[:, 1], np.sin(x)).max() <= 2.0
    assert np.abs(got[:, 0] ** 2 + got[:, 1] ** 2 - 1.0).max() <= 4 * np.finfo(float).eps


def test_special_values() -> None:
    for v in (math.nan, math.inf, -math.inf):
        c, s = cos_sin(v)
        assert math.isnan(c) and math.isnan(s)
    assert cos_sin(0.0) == (1.0, 0.0)
    assert cos_sin(5e-324) == (1.0, 5e-324)


def test_the_same_floats_interpreted_and_compiled() -> None:
    compiled = numba.njit(error_model="numpy")(cos_sin)
    for v in np.random.default_rng(2).uniform(-50.0, 50.0, 2000):
        assert compiled(float(v)) == cos_sin(float(v))
