"""The lockstep's polling window (wire/spin_window.py), on answer times made up for the test:
it settles at 1.5 times their 90th percentile, polls only while that much time has not passed
since the request, and does not poll at all when answers come later than its cap."""

from __future__ import annotations

import math

import pytest

from wire.spin_window import MARGIN, SAMPLES, SpinWindow


def feed(window: SpinWindow, answer_times_s: list[float], t0: float = 100.0) -> float:
    t = t0
    for waited in answer_times_s:
        window.sent(t)
        window.answered(t + waited)
        t += 1.0
    return t


def test_the_start_window_holds_until_enough_answers_are_seen() -> None:
    w = SpinWindow(300e-6, 2e-3)
    feed(w, [1e-3] * (SAMPLES - 1))
    assert w.window_s == 300e-6
    feed(w, [1e-3])
    assert w.window_s == pytest.approx(MARGIN * 1e-3)


def test_the_window_is_the_margin_over_the_ninetieth_percentile() -> None:
    """32 answers of 10, 20, ..., 320 us: the 90th percentile is the 29th smallest (ceil(0.9 x
    32) = 29), 290 us; with the margin of 1.5, 435 us."""
    w = SpinWindow(0.0, 2e-3)
    times = [10e-6 * k for k in range(1, SAMPLES + 1)]
    feed(w, times[::-1])  # order does not matter
    assert w.window_s == pytest.approx(1.5 * 290e-6)


def test_poll_only_while_the_answer_is_due() -> None:
    w = SpinWindow(400e-6, 2e-3)
    assert w.awaiting(5.0) == 0.0  # nothing asked
    w.sent(5.0)
    assert w.awaiting(5.0) == pytest.approx(400e-6)
    assert w.awaiting(5.0 + 100e-6) == pytest.approx(300e-6)  # measured from the request
    assert w.awaiting(5.0 + 500e-6) == 0.0
    w.answered(5.0 + 200e-6)
    assert w.awaiting(5.0 + 250e-6) == 0.0  # answered: nothing awaited


def test_answers_later_than_the_cap_switch_the_polling_off_and_back_on() -> None:
    """A paced lockstep at 30 ms a step: polling would only burn the core."""
    w = SpinWindow(150e-6, 2e-3)
    t = feed(w, [0.030] * SAMPLES)
    assert w.window_s == 0.0
    w.sent(t)
    assert w.awaiting(t) == 0.0
    feed(w, [100e-6] * SAMPLES, t0=t + 1.0)  # flat out again
    assert w.window_s == pytest.approx(MARGIN * 100e-6)


def test_an_answer_without_a_request_is_not_a_sample() -> None:
    w = SpinWindow(150e-6, 2e-3)
    for k in range(3 * SAMPLES):
        w.answered(float(k))  # e.g. a repeated state: nothing was asked
    assert w.window_s == 150e-6
    with pytest.raises(ValueError, match="start_s <= cap_s"):
        SpinWindow(3e-3, 2e-3)
    assert not math.isnan(w.awaiting(0.0))
