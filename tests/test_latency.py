"""sitl.latency_histogram: percentiles of a bounded histogram are good to its 1 % bins."""

from __future__ import annotations

import numpy as np

from sitl.latency_histogram import RATIO, LatencyHistogram


def test_percentiles_are_within_one_bin_of_numpys() -> None:
    rng = np.random.default_rng(5)
    samples = rng.lognormal(mean=np.log(2e-4), sigma=0.8, size=20_000)
    h = LatencyHistogram()
    for s in samples:
        h.add(float(s))
    assert h.n == len(samples)
    for q in (1, 50, 90, 99, 99.9):
        exact = float(np.percentile(samples, q, method="inverted_cdf"))
        got = h.percentile_s(q)
        assert exact <= got <= exact * RATIO ** 2


def test_empty_and_out_of_range() -> None:
    h = LatencyHistogram()
    assert h.percentile_s(50) is None
    h.add(0.0)
    h.add(1e9)
    assert h.percentile_s(50) <= 1.02e-6
    assert h.percentile_s(100) >= 100.0
