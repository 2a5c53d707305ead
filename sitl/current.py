"""Ocean current in NED: constant, or a seeded first-order Gauss-Markov process around a mean.

Per NED axis, w' = -w / T + white noise, with stationary standard deviation sigma. It is sampled
exactly at the step: w[k+1] = a w[k] + sigma sqrt(1 - a^2) n[k], a = exp(-dt / T), n ~ N(0, 1), so
the process has the same variance and autocorrelation exp(-|tau| / T) whatever the step (a naive
Euler update with sigma sqrt(dt) does not). The current is held constant over each integration step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GaussMarkovParams:
    sigma_m_s: float
    time_constant_s: float

    def __post_init__(self) -> None:
        if not (self.sigma_m_s >= 0.0 and math.isfinite(self.sigma_m_s)):
            raise ValueError(f"Gauss-Markov sigma_m_s must be >= 0, got {self.sigma_m_s}")
        if not (self.time_constant_s > 0.0 and math.isfinite(self.time_constant_s)):
            raise ValueError(
                f"Gauss-Markov time_constant_s must be > 0, got {self.time_constant_s}"
            )


def gauss_markov_coefficients(dt_s: float, params: GaussMarkovParams) -> tuple[float, float]:
    """(a, b) of the exact discrete update w[k+1] = a w[k] + b n[k]."""
    a = math.exp(-dt_s / params.time_constant_s)
    return a, params.sigma_m_s * math.sqrt(1.0 - a * a)


def gauss_markov_next(w: float, a: float, b: float, noise: float) -> float:
    """One exact step of the zero-mean part, given a standard-normal draw (plain floats, which
    the batch path compiles as it is)."""
    return a * w + b * noise


def current_mean(mean_ned_m_s: tuple[float, float] | np.ndarray) -> np.ndarray:
    """The mean current [V_x, V_y] m/s as an array, refused unless two finite numbers."""
    mean = np.array(mean_ned_m_s, dtype=float)
    if mean.shape != (2,) or not np.all(np.isfinite(mean)):
        raise ValueError(f"current must be two finite numbers (V_x, V_y), got {mean_ned_m_s}")
    return mean


class CurrentField:
    """The current the plant sees: mean plus optional Gauss-Markov part, owning its seeded RNG."""

    def __init__(
        self,
        mean_ned_m_s: tuple[float, float] | np.ndarray,
        gauss_markov: GaussMarkovParams | None = None,
        seed: int = 0,
    ) -> None:
        self.mean_ned_m_s = current_mean(mean_ned_m_s)
        self.gauss_markov = gauss_markov
        self.reset(seed)

    def reset(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        if self.gauss_markov is None:
            self._w = np.zeros(2)
        else:
            # Start in the stationary distribution, so statistics do not depend on the start.
            self._w = self.gauss_markov.sigma_m_s * self._rng.standard_normal(2)

    def value(self) -> np.ndarray:
        """[V_x, V_y] in m/s (NED) for the current step."""
        return self.mean_ned_m_s + self._w

    def advance(self, dt_s: float) -> None:
        if self.gauss_markov is not None:
            a, b = gauss_markov_coefficients(dt_s, self.gauss_markov)
            n = self._rng.standard_normal(2)
            self._w = np.array([gauss_markov_next(float(self._w[0]), a, b, float(n[0])),
                                gauss_markov_next(float(self._w[1]), a, b, float(n[1]))])
