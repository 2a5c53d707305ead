"""cos and sin of one angle, written out in arithmetic: the one trigonometry of the laws, the
diagnostics and the plant, on every path.

Why not `math.cos`: the batch path compiles the laws and the plant with numba and runs many
scenarios side by side, several lanes at a time; libm's sin and cos are calls, which stop that
(numba from PyPI has no vector libm), and a polynomial in the batch path only would differ from
the processes' libm in the last bit, which a saturated, chaotic scenario (CyberShip II under
small limits) amplifies past any tolerance within a few thousand steps. Written once here, the
same IEEE operations in the same order run interpreted in the SITL and the autopilot and
compiled in the batch path, so both give the same floats.

The angle is reduced to r in [-pi/4, pi/4] with n = round(x 2/pi) (the 1.5 * 2^52 rounding
trick, floats only) and pi/2 in three parts (Cody and Waite: the first two of 33 bits, so n p1
and n p2 are exact for |n| < 2^20), then cos r and sin r are their Taylor series to r^18 and
r^17: the first term left out is below 2^-60 of the result, so what remains is the rounding of
the evaluation, within two units in the last place of libm's (tests/test_trig.py). The quadrant
comes from n/4 - round(n/4), in floats too: no branch, no integer, so the compiled loop over
scenarios vectorises it. Accurate for |x| < 2^20 rad (166,000 turns of an unwrapped yaw; beyond
it the reduction loses bits); NaN and infinities give NaN, as libm's do.
"""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

# pi to 60 digits, a mathematical constant; the parts of pi/2 are computed from it
_PI = "3.14159265358979323846264338327950288419716939937510582097494"


def _split_half_pi() -> tuple[float, float, float]:
    """pi/2 = p1 + p2 + p3 to within 2^-122 (half a unit of p3): p1 and p2 have at most 33
    significant bits, p3 53."""
    getcontext().prec = 80
    rest = Decimal(_PI) / 2
    parts = []
    for bits in (33, 33):
        exponent = math.frexp(float(rest))[1]
        quantum = Decimal(2) ** (exponent - bits)
        part = (rest / quantum).to_integral_value() * quantum
        parts.append(float(part))  # exact: `bits` significant bits
        rest -= part
    parts.append(float(rest))
    return parts[0], parts[1], parts[2]


P1, P2, P3 = _split_half_pi()
TWO_OVER_PI = 2.0 / math.pi
ROUND = 6755399441055744.0  # 1.5 * 2^52: v + ROUND - ROUND is v rounded to an integer
# 1 / k! for the even and odd k of the series
C2, C4, C6, C8, C10, C12, C14, C16, C18 = (
    float(Decimal(1) / math.factorial(k)) for k in (2, 4, 6, 8, 10, 12, 14, 16, 18))
S3, S5, S7, S9, S11, S13, S15, S17 = (
    float(Decimal(1) / math.factorial(k)) for k in (3, 5, 7, 9, 11, 13, 15, 17))


def cos_sin(x: float) -> tuple[float, float]:
    """(cos x, sin x)."""
    n = (x * TWO_OVER_PI + ROUND) - ROUND
    r = ((x - n * P1) - n * P2) - n * P3
    z = r * r
    c = C16 - z * C18
    c = C14 - z * c
    c = C12 - z * c
    c = C10 - z * c
    c = C8 - z * c
    c = C6 - z * c
    c = C4 - z * c
    c = 1.0 - z * C2 + z * z * c
    s = S15 - z * S17
    s = S13 - z * s
    s = S11 - z * s
    s = S9 - z * s
    s = S7 - z * s
    s = S5 - z * s
    s = S3 - z * s
    s = r - r * z * s
    # the quadrant q = n mod 4 from f = n/4 - round(n/4): 0, 1/4, +-1/2, -1/4 for q = 0, 1, 2, 3;
    # cos(r + q pi/2) = c, -s, -c, s and sin(r + q pi/2) = s, c, -s, -c
    quarter = n * 0.25
    f = quarter - ((quarter + ROUND) - ROUND)
    half = abs(f) == 0.5  # `|`, not `or`: no branch
    odd = abs(f) == 0.25
    negate_cos = (f == 0.25) | half
    negate_sin = (f == -0.25) | half
    cos_x = s if odd else c
    sin_x = c if odd else s
    return (-cos_x if negate_cos else cos_x), (-sin_x if negate_sin else sin_x)
