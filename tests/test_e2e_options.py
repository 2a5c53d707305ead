"""End to end: an autopilot command-line option reaches the controller the real process runs.

`python -m autopilot --anti-windup off` (CTRL_AW = 0, integration while saturated) flown against
`python -m sitl` by the ground station over UDP must give the in-process run with anti-windup off,
and not the one with it on. The scenario is the XX AUV on the linear trajectory with QV, whose
saturated start is longest (120 s of simulated time, a few seconds of wall time).
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.metrics import settle_time_s
from groundstation.recording import read_recording
from groundstation.spawned_flight import fly
from tests.helpers import controller, in_process

VEHICLE, TRAJECTORY, LAW = "xx-auv", "linear", "qv"
EPS32 = float(np.finfo(np.float32).eps)
U32 = 2.0**-24  # float32 unit roundoff


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e_options")
    summary = fly(VEHICLE, TRAJECTORY, LAW, out / "aw_off.rrd",
                  autopilot_args=["--anti-windup", "off"])
    off = in_process(VEHICLE, TRAJECTORY, controller(LAW, VEHICLE, anti_windup=False))
    on = in_process(VEHICLE, TRAJECTORY, controller(LAW, VEHICLE, anti_windup=True))
    return summary, read_recording(summary["rrd"]).scalars, off, on


def tolerance_m(ref) -> float:
    """How far the process run's errors may be from the in-process run's: the MAVLink path carries
    the state as float32 (a few ulps of the largest coordinate), and the autopilot flies the
    mission spline, which on the linear trajectory is p_d with time scaled by a float32 speed
    (tests/test_planner.py): at most 0.7 t u per axis."""
    return 4 * EPS32 * float(np.abs(ref.x[:, :2]).max()) + 0.7 * ref.t_s[-1] * U32


def test_process_run_has_the_errors_of_the_run_without_anti_windup(runs) -> None:
    summary, scalars, off, on = runs
    assert summary["steps"] == len(off.t_s) == 4000
    tol = tolerance_m(off)
    for axis, name in enumerate(("errors/position/x", "errors/position/y")):
        got = scalars[name].values
        np.testing.assert_allclose(got, off.errors[:, axis], rtol=0, atol=tol)
        assert np.abs(got - on.errors[:, axis]).max() > 100 * tol  # and not those with it on


def test_process_run_winds_up_the_current_estimate_as_without_anti_windup(runs) -> None:
    """V_hat = k_I E / k_v: while saturated, E integrates only with anti-windup off. Position
    errors within tol over 120 s move E by at most 120 tol (m s), V_hat by k_I/k_v = 1/16 of it
    (eq. 50; k_vy (l + Y23) > k_v on y, so less there)."""
    _, scalars, off, on = runs
    bound = 120.0 * tolerance_m(off) * 0.25 / 4.0 + 4 * EPS32
    for axis, name in enumerate(("estimate/current/x", "estimate/current/y")):
        got = scalars[name].values
        np.testing.assert_allclose(got, off.current_estimate[:, axis], rtol=0, atol=bound)
        assert np.abs(got - on.current_estimate[:, axis]).max() > 100 * bound


@pytest.mark.parametrize("band_m", [0.05, 0.2])
def test_process_run_settles_as_without_anti_windup(runs, band_m: float) -> None:
    """The settle time of errors within tol of the in-process ones lies between the in-process
    run's settle times for the bands band + tol and band - tol; the run with anti-windup on
    settles outside that interval."""
    summary, scalars, off, on = runs
    tol = tolerance_m(off)
    error = np.hypot(scalars["errors/position/x"].values, scalars["errors/position/y"].values)
    got = settle_time_s(off.t_s, error, band_m)
    if band_m == 0.05:
        assert summary["settle_time_s"] == got  # the summary's band
    earliest = settle_time_s(off.t_s, off.hand_error_m, band_m + tol)
    latest = settle_time_s(off.t_s, off.hand_error_m, band_m - tol)
    assert None not in (got, earliest, latest)
    assert earliest <= got <= latest
    with_aw = settle_time_s(on.t_s, on.hand_error_m, band_m)
    assert with_aw is not None and not earliest <= with_aw <= latest
