"""The batch path: many closed-loop scenarios, each equal to the one-at-a-time path, compiled.

`simulate_batch` flies each `studies.scenarios.Scenario` with the very functions the processes
run: the law's step from `autopilot.laws.LAWS`, the plant's `sitl.dynamics.derivative` under
`sitl.integrators.bs3_step`, the current's `sitl.current.gauss_markov_next` and the diagnostics
of `autopilot.laws.diagnostics`, each compiled by numba from its own source
(`studies.compiled`). What is here is only the loop over the steps and scenarios and the
summary metrics, accumulated on the fly with the definitions of `analysis.metrics` /
`analysis.summary` (settle time = the last time the hand-point error is outside the band, NaN
when still outside at the end: the summary's "not settled"). Full per-step logs are kept only
when asked for (`log=True`). Scenarios run in threads over chunks (`workers`, default every
core): the compiled loop releases the GIL.

Every registered law has its compiled step (`_STEP`); a name that is no law is refused, naming
it. The constants of each scenario are the
named tuples the one-at-a-time path builds (`TrackingController.consts`, `Plant.consts`), read
from the very objects made through the autopilot's parameter table, so a value the autopilot
would refuse is refused here too. Frames and units are those of `sitl.dynamics`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from analysis.metrics import SETTLE_BAND_M, WIDE_SETTLE_BAND_M
from analysis.trajectories import PAPER_TRAJECTORIES
from autopilot.controller import TrackingController
from autopilot.laws import LAWS, law_named
from autopilot.laws.diagnostics import diagnostics
from sitl.current import CurrentField, gauss_markov_coefficients, gauss_markov_next
from sitl.dynamics import PlantConsts, derivative, plant_constants
from sitl.integrators import bs3_step
from studies.compiled import compiled
from studies.scenarios import DT_S, Scenario, build_controller, scaled_reference, vehicle_file

_STEP = {name: compiled(law.step) for name, law in LAWS.items()}  # numba compiles on first use
_PLANT_STEP = compiled(bs3_step)
_DERIVATIVE = compiled(derivative)
_DIAGNOSTICS = compiled(diagnostics)
_GM_NEXT = compiled(gauss_markov_next)
SETTLE_BAND = SETTLE_BAND_M
WIDE_BAND = WIDE_SETTLE_BAND_M

# the on-the-fly metrics, one row per scenario
METRIC_NAMES = (
    "last_out_band", "last_out_wide", "final_error_m", "max_abs_tau_u_N", "max_abs_tau_r_Nm",
    "saturated_steps", "sum_K1", "sum_K2", "sum_K3", "sum_K", "sum_K1_ned", "sum_K2_ned",
    "max_abs_delta_zeta2_m_s", "current_estimate_x_m_s", "current_estimate_y_m_s",
)
N_METRIC = len(METRIC_NAMES)


@numba.njit(nogil=True, inline="always")
def _nan_max(acc: float, value: float) -> float:
    """max(|value|) as numpy's max takes it: a NaN, once seen, stays."""
    a = abs(value)
    if acc != acc or a != a:
        return np.nan
    return a if a > acc else acc


@numba.njit(nogil=True)
def _fly(step, k_law, k_plant, k_diag, ref, noise, current, x0, dt, metrics, x_final, log,
         x_log, f_log, xi_log, err_log, sat_log):
    """One scenario: the law, the plant, the current and the metrics, step by step.
    current = (V_x, V_y, Gauss-Markov on, a, b, sigma); noise: its standard normals."""
    steps = ref.shape[0]
    x = x0
    vx0, vy0, gm, a, b, sigma = current
    w1 = sigma * noise[0, 0] if gm else 0.0
    w2 = sigma * noise[0, 1] if gm else 0.0
    E = (0.0, 0.0)
    last_band = -1.0
    last_wide = -1.0
    err = 0.0
    max_u = 0.0
    max_r = 0.0
    n_sat = 0.0
    sK1 = 0.0
    sK2 = 0.0
    sK3 = 0.0
    sK = 0.0
    sK1n = 0.0
    sK2n = 0.0
    max_dz2 = 0.0
    vh = (0.0, 0.0)
    for k in range(steps):
        r = (ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], ref[k, 4], ref[k, 5])
        out = step(x[0], x[1], x[2], x[3], x[4], x[5], r, E, k_law, dt)
        E = out.E_next
        vh = out.current_estimate
        d = _DIAGNOSTICS(x[2], x[3], x[4], x[5], k_diag)
        sK1 += d.K_J[0]
        sK2 += d.K_J[1]
        sK3 += d.K_J[2]
        sK += d.K_total_J
        sK1n += d.K_ned_J[0]
        sK2n += d.K_ned_J[1]
        max_dz2 = _nan_max(max_dz2, d.delta_zeta2_m_s)
        max_u = _nan_max(max_u, out.f[0])
        max_r = _nan_max(max_r, out.f[1])
        if out.saturated:
            n_sat += 1.0
        err = math.hypot(out.errors[0], out.errors[1])
        if not (err <= SETTLE_BAND):
            last_band = k
        if not (err <= WIDE_BAND):
            last_wide = k
        if log:
            for j in range(6):
                x_log[k, j] = x[j]
            f_log[k, 0] = out.f[0]
            f_log[k, 1] = out.f[1]
            for j in range(4):
                xi_log[k, j] = out.xi[j]
                err_log[k, j] = out.errors[j]
            sat_log[k] = out.saturated
        x = _PLANT_STEP(_DERIVATIVE, k * dt, x, dt, out.f[0], out.f[1], vx0 + w1, vy0 + w2,
                        k_plant)
        if gm and k + 1 < steps:  # CurrentField.advance: the scenario's next two normals
            w1 = _GM_NEXT(w1, a, b, noise[k + 1, 0])
            w2 = _GM_NEXT(w2, a, b, noise[k + 1, 1])
    values = (last_band, last_wide, err, max_u, max_r, n_sat, sK1, sK2, sK3, sK, sK1n, sK2n,
              max_dz2, vh[0], vh[1])
    for j in range(N_METRIC):
        metrics[j] = values[j]
    for j in range(6):
        x_final[j] = x[j]


# ---------------------------------------------------------------- the public batch API


@dataclass(frozen=True)
class BatchLogs:
    """Per-step logs, [scenario, step, ...], as `ClosedLoopResult` holds them for one run."""

    x: np.ndarray  # (S, steps, 6)
    f: np.ndarray  # (S, steps, 2)
    xi: np.ndarray  # (S, steps, 4)
    errors: np.ndarray  # (S, steps, 4)
    saturated: np.ndarray  # (S, steps) bool
    ref_p: np.ndarray  # (S, steps, 2)


@dataclass(frozen=True)
class BatchResult:
    """The summary metrics per scenario (names as `analysis.summary`'s keys), the final
    states, and the per-step logs when asked for."""

    metrics: dict[str, np.ndarray]
    x_final: np.ndarray  # (S, 6)
    steps: np.ndarray  # (S,) control steps of each scenario's mission
    logs: BatchLogs | None = None
    setup_s: float = 0.0
    loop_s: float = 0.0


METRIC_COLUMNS = (
    "settle_time_s", "settle_time_0.2m_s", "final_error_m", "max_abs_tau_u_N",
    "max_abs_tau_r_Nm", "saturation_fraction", "mean_K1_J", "mean_K2_J", "mean_K3_J",
    "mean_K_total_J", "mean_K1_ned_J", "mean_K2_ned_J", "max_abs_delta_zeta2_m_s",
    "current_estimate_x_m_s", "current_estimate_y_m_s",
)


def _settle(last_out: np.ndarray, steps: np.ndarray, dt_s: float) -> np.ndarray:
    """analysis.metrics.settle_time_s from the last step outside the band: 0 if never,
    NaN (not settled) if the last sample is outside, else that sample's time."""
    t = last_out * dt_s
    t[last_out < 0] = 0.0
    t[last_out == steps - 1] = np.nan
    return t


def _finish(m: np.ndarray, steps: np.ndarray, dt_s: float) -> dict[str, np.ndarray]:
    out = {
        "settle_time_s": _settle(m[:, 0].copy(), steps, dt_s),
        "settle_time_0.2m_s": _settle(m[:, 1].copy(), steps, dt_s),
        "final_error_m": m[:, 2], "max_abs_tau_u_N": m[:, 3], "max_abs_tau_r_Nm": m[:, 4],
        "saturation_fraction": m[:, 5] / steps,
        "mean_K1_J": m[:, 6] / steps, "mean_K2_J": m[:, 7] / steps,
        "mean_K3_J": m[:, 8] / steps, "mean_K_total_J": m[:, 9] / steps,
        "mean_K1_ned_J": m[:, 10] / steps, "mean_K2_ned_J": m[:, 11] / steps,
        "max_abs_delta_zeta2_m_s": m[:, 12], "current_estimate_x_m_s": m[:, 13],
        "current_estimate_y_m_s": m[:, 14],
    }
    return {k: out[k] for k in METRIC_COLUMNS}


@lru_cache(maxsize=32)
def reference_table(trajectory: str, speed_scale: float, steps: int,
                    dt_s: float = DT_S) -> np.ndarray:
    """(steps, 6): [p_x, p_y, v_x, v_y, a_x, a_y] at t_k = k dt, from the trajectory's own
    function, evaluated once per step (not once per scenario and step)."""
    fn = scaled_reference(PAPER_TRAJECTORIES[trajectory].reference, speed_scale)
    out = np.empty((steps, 6))
    for k in range(steps):
        r = fn(k * dt_s)
        out[k, 0:2], out[k, 2:4], out[k, 4:6] = r.p, r.v, r.a
    out.flags.writeable = False  # cached: shared by every call
    return out


@lru_cache(maxsize=64)
def _plant(vehicle: str) -> PlantConsts:
    return plant_constants(vehicle_file(vehicle).model)


def _controller_key(sc: Scenario) -> tuple[object, ...]:
    return (sc.vehicle, sc.law, sc.gains, sc.hand_point_l_m, sc.model, sc.eq42_factor,
            sc.anti_windup)


@dataclass(frozen=True)
class _Prepared:
    """One scenario made ready for the compiled loop."""

    controller: TrackingController
    plant: PlantConsts
    ref: np.ndarray
    noise: np.ndarray
    current: tuple[float, float, bool, float, float, float]
    x0: tuple[float, float, float, float, float, float]


def _controllers(scenarios: Sequence[Scenario]) -> dict[tuple[object, ...], TrackingController]:
    """Each distinct controller of the batch, built once through the parameter table (an
    unknown law, or a value the autopilot would refuse, is named here, before any thread)."""
    out: dict[tuple[object, ...], TrackingController] = {}
    for sc in scenarios:
        key = _controller_key(sc)
        if key not in out:
            law_named(sc.law)  # every registered law has its compiled step in _STEP
            out[key] = build_controller(sc)
    return out


def _prepare(sc: Scenario, steps: int, dt_s: float,
             controllers: dict[tuple[object, ...], TrackingController]) -> _Prepared:
    CurrentField(sc.current_ned_m_s, sc.gauss_markov, sc.seed)  # its checks
    vx, vy = float(sc.current_ned_m_s[0]), float(sc.current_ned_m_s[1])
    if sc.gauss_markov is None:
        current = (vx, vy, False, 0.0, 0.0, 0.0)
        noise = np.zeros((0, 2))
    else:
        # CurrentField's order: two normals for the stationary start, then two per advance
        a, b = gauss_markov_coefficients(dt_s, sc.gauss_markov)
        current = (vx, vy, True, a, b, sc.gauss_markov.sigma_m_s)
        noise = np.random.default_rng(sc.seed).standard_normal((steps, 2))
    start = vehicle_file(sc.vehicle).model.start_eta if sc.start is None else sc.start
    x0 = (float(start[0]), float(start[1]), float(start[2]), 0.0, 0.0, 0.0)
    return _Prepared(controllers[_controller_key(sc)], _plant(sc.vehicle),
                     reference_table(sc.trajectory, sc.speed_scale, steps, dt_s), noise,
                     current, x0)


def _empty_logs() -> tuple[np.ndarray, ...]:
    return (np.empty((0, 6)), np.empty((0, 2)), np.empty((0, 4)), np.empty((0, 4)),
            np.empty(0, dtype=np.bool_))


def _run_part(scenarios: Sequence[Scenario], part: np.ndarray, steps_of: np.ndarray,
              dt_s: float, controllers: dict[tuple[object, ...], TrackingController],
              m: np.ndarray, x_final: np.ndarray, logs: BatchLogs | None) -> tuple[float, float]:
    """The scenarios of `part`, one after another (in one thread); (setup, loop) seconds."""
    setup = loop = 0.0
    for i in part:
        ts = time.perf_counter()
        sc, steps = scenarios[i], int(steps_of[i])
        p = _prepare(sc, steps, dt_s, controllers)
        bufs = _empty_logs() if logs is None else (
            logs.x[i, :steps], logs.f[i, :steps], logs.xi[i, :steps], logs.errors[i, :steps],
            logs.saturated[i, :steps])
        if logs is not None:
            logs.ref_p[i, :steps] = p.ref[:, 0:2]
        tl = time.perf_counter()
        _fly(_STEP[sc.law], p.controller.consts, p.plant, p.controller.diag_consts, p.ref,
             p.noise, p.current, p.x0, dt_s, m[i], x_final[i], logs is not None, *bufs)
        setup += tl - ts
        loop += time.perf_counter() - tl
    return setup, loop


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


def simulate_batch(scenarios: Sequence[Scenario], dt_s: float = DT_S, *, log: bool = False,
                   workers: int | None = None) -> BatchResult:
    """Every scenario on the compiled batch path; results in the order given. `workers`
    threads (default: every core this process may use) each fly a share of the scenarios."""
    if not scenarios:
        raise ValueError("simulate_batch: no scenarios")
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ValueError(f"simulate_batch: workers must be at least 1, got {workers}")
    n = len(scenarios)
    steps_of = np.array([round(sc.duration_s / dt_s) for sc in scenarios], dtype=np.int64)
    m = np.empty((n, N_METRIC))
    x_final = np.empty((n, 6))
    logs = None
    if log:
        s = int(steps_of.max())
        logs = BatchLogs(np.full((n, s, 6), np.nan), np.full((n, s, 2), np.nan),
                         np.full((n, s, 4), np.nan), np.full((n, s, 4), np.nan),
                         np.zeros((n, s), dtype=bool), np.full((n, s, 2), np.nan))
    controllers = _controllers(scenarios)
    parts = np.array_split(np.arange(n), min(workers, n))
    if len(parts) == 1:
        times = [_run_part(scenarios, parts[0], steps_of, dt_s, controllers, m, x_final, logs)]
    else:
        with ThreadPoolExecutor(max_workers=len(parts)) as pool:
            times = list(pool.map(lambda p: _run_part(scenarios, p, steps_of, dt_s, controllers,
                                                      m, x_final, logs), parts))
    setup = sum(t[0] for t in times)
    loop = sum(t[1] for t in times)
    return BatchResult(_finish(m, steps_of, dt_s), x_final, steps_of, logs, setup_s=setup,
                       loop_s=loop)
