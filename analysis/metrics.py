"""Tracking metrics shared by everything that judges a run (ground station, studies)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

SETTLE_BAND_M = 0.05
WIDE_SETTLE_BAND_M = 0.2  # the second band the paper table reports


def settle_time_s(
    t_s: npt.ArrayLike, error_m: npt.ArrayLike, band_m: float = SETTLE_BAND_M
) -> float | None:
    """The last time the error is outside the band (0 if it never is), or None (not settled)
    when the error is still outside at the last sample: then nothing says it would stay in.
    A NaN error counts as outside."""
    t = np.asarray(t_s, dtype=np.float64)
    error = np.asarray(error_m, dtype=np.float64)
    if error.shape != t.shape:
        raise ValueError(f"settle_time_s: {t.shape} times for {error.shape} errors")
    if error.size == 0:
        raise ValueError("settle_time_s: no samples")
    outside = np.nonzero(~(error <= band_m))[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == error.size - 1:
        return None
    return float(t[outside[-1]])
