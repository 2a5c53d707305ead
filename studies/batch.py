"""The batch path: many closed-loop scenarios at once, each equal to the one-at-a-time path.

A `Scenario` is one run of `studies.closed_loop.simulate_closed_loop`: a plant vehicle file, a
law (QV or CL) built through the autopilot's parameter table (`controller_for`), its gains and
hand point l, the controller's model (the plant's, or `diagonal`: m23 dropped, a model mismatch),
a current (mean, optional Gauss-Markov part with its own seeded generator, drawn exactly as
`sitl.current.CurrentField` draws), a start pose, and one of the seed's trajectories (optionally
run faster by `speed_scale`: p_d(s t), same duration). `reference_run` is that one-at-a-time path.

`simulate_batch` runs the same mathematics for a whole array of scenarios in one compiled loop
(numba): each scenario's model, gains, limits and current are reduced once to a row of constants
(`_constants`, read from the very objects the one-at-a-time path builds, so a value the autopilot
would refuse is refused here too), the reference is evaluated for every step once, and the state
lives in registers over the whole mission. The summary metrics are accumulated on the fly with the
definitions of `analysis.metrics` / `analysis.summary` (settle time = the last time the
hand-point error is outside the band, NaN when still outside at the end: the summary's "not
settled"); full per-step logs are kept only when asked for (`log=True`).

The loop is `sitl.plant.Plant.step` (BS3 on `sitl.dynamics.vehicle_dynamics`) and
`autopilot.controller.TrackingController.step` written out for scalars; it agrees with them to
rounding (tests/test_batch.py holds it to 1e-9). Frames and units are those of `sitl.dynamics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numba
import numpy as np

from analysis.metrics import SETTLE_BAND_M, WIDE_SETTLE_BAND_M
from analysis.summary import INPUTS, summarize
from analysis.trajectories import PAPER_TRAJECTORIES, ReferenceFn
from autopilot.controller import TrackingController, diagonal_model
from autopilot.param_table import controller_for, gain_values
from autopilot.tracking import PAPER_GAINS, Gains
from sitl.current import CurrentField, GaussMarkovParams
from sitl.plant import Plant, initial_state
from studies.closed_loop import ClosedLoopResult, simulate_closed_loop
from wire.planner import Reference
from wire.vehicle import VehicleFile, load_vehicle_file

DT_S = 0.03
MODELS = ("plant", "diagonal")  # the controller's model: the plant's file, or m23 dropped


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run. None means the default the autopilot would take: the paper's gains
    for the law, the vehicle file's l and start pose."""

    vehicle: str = "ropos"  # bundled name or path of the plant's vehicle file
    law: str = "qv"
    trajectory: str = "sine"
    speed_scale: float = 1.0  # the reference runs at s times its speed: p_d(s t)
    gains: Gains | None = None
    hand_point_l_m: float | None = None
    model: str = "plant"  # the controller's model: "plant" or "diagonal"
    eq42_factor: bool = True
    anti_windup: bool = True
    current_ned_m_s: tuple[float, float] = (0.0, 0.0)  # the mean [V_x, V_y]
    gauss_markov: GaussMarkovParams | None = None
    seed: int = 0  # of the current's generator
    start: tuple[float, float, float] | None = None  # [x_m, y_m, psi_rad]

    def __post_init__(self) -> None:
        if self.trajectory not in PAPER_TRAJECTORIES:
            raise ValueError(f"unknown trajectory {self.trajectory!r}: choose one of "
                             f"{', '.join(PAPER_TRAJECTORIES)}")
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}: choose one of {', '.join(MODELS)}")
        if not (math.isfinite(self.speed_scale) and self.speed_scale > 0.0):
            raise ValueError(f"speed_scale must be a positive number, got {self.speed_scale}")

    @property
    def duration_s(self) -> float:
        return PAPER_TRAJECTORIES[self.trajectory].duration_s


# ---------------------------------------------------------------- the one-at-a-time path


@lru_cache(maxsize=64)
def _vehicle_file(name_or_path: str) -> VehicleFile:
    return load_vehicle_file(name_or_path)


def build_controller(sc: Scenario) -> TrackingController:
    """The controller the autopilot would run for `sc`, through the parameter table."""
    file = _vehicle_file(sc.vehicle)
    model = diagonal_model(file.model) if sc.model == "diagonal" else file.model
    values = gain_values(sc.gains if sc.gains is not None else PAPER_GAINS[sc.law])
    if sc.hand_point_l_m is not None:
        values["CTRL_HAND_L"] = sc.hand_point_l_m
    return controller_for(sc.law, file, model=model, eq42_factor=sc.eq42_factor,
                          anti_windup=sc.anti_windup, values=values)


def scaled_reference(fn: ReferenceFn, speed_scale: float) -> ReferenceFn:
    """p_d(s t) with its derivatives s p_d'(s t), s^2 p_d''(s t); s = 1 is `fn` itself."""
    if speed_scale == 1.0:
        return fn

    def ref(t_s: float) -> Reference:
        r = fn(speed_scale * t_s)
        return Reference(p=r.p, v=speed_scale * r.v, a=speed_scale * speed_scale * r.a)

    return ref


def reference_run(sc: Scenario, dt_s: float = DT_S) -> tuple[TrackingController,
                                                            ClosedLoopResult]:
    """`sc` on the one-at-a-time path: sitl.plant.Plant, controller_for, simulate_closed_loop."""
    file = _vehicle_file(sc.vehicle)
    controller = build_controller(sc)
    current = CurrentField(sc.current_ned_m_s, sc.gauss_markov, sc.seed)
    traj = PAPER_TRAJECTORIES[sc.trajectory]
    result = simulate_closed_loop(
        Plant.from_vehicle(file.model), controller, scaled_reference(traj.reference,
                                                                      sc.speed_scale),
        initial_state(file.model, sc.start), traj.duration_s, dt_s, current)
    return controller, result


def reference_summary(controller: TrackingController, res: ClosedLoopResult,
                      dt_s: float = DT_S) -> dict[str, object]:
    """`analysis.summary.summarize` of a one-at-a-time run (what `groundstation run` would
    print for it, less the float32 rounding of the telemetry link), and its saturation fraction."""
    diags = [controller.diagnostics(x[2], x[3:6]) for x in res.x]
    cols = {
        "errors/position/x": res.errors[:, 0], "errors/position/y": res.errors[:, 1],
        "control/tau_u": res.f[:, 0], "control/tau_r": res.f[:, 1],
        "qv/K1": res.K_J[:, 0], "qv/K2": res.K_J[:, 1], "qv/K3": res.K_J[:, 2],
        "qv/K": np.array([d.K_total_J for d in diags]),
        "ned_reading/K1": np.array([d.K_ned_J[0] for d in diags]),
        "ned_reading/K2": np.array([d.K_ned_J[1] for d in diags]),
        "qv/delta_zeta2": res.delta_zeta2_m_s,
        "estimate/current/x": res.current_estimate[:, 0],
        "estimate/current/y": res.current_estimate[:, 1],
    }
    assert set(INPUTS) <= set(cols)
    info = {"vehicle": "", "trajectory": "", "controller": controller.law,
            "steps": len(res.t_s), "dt_s": dt_s, "wall_time_s": 0.0, "N": controller.qv.N,
            "Y23": controller.qv.Y23, "Yinv_norm": controller.qv.coupling_index, "rrd": ""}
    summary = summarize(info, res.t_s, cols)
    summary["saturation_fraction"] = float(np.mean(res.saturated))
    return summary


# ---------------------------------------------------------------- per-scenario constants

_CONST_NAMES = (
    # plant: M^-1 (the entries that are not structurally zero), M and D for C(nu) and D nu
    "Mi00", "Mi11", "Mi12", "Mi21", "Mi22", "pm11", "pm22", "pm23",
    "pd11", "pd22", "pd23", "pd32", "pd33",
    # controller, both laws: law (0 QV, 1 CL), l, lever arm from the pivot point and 1/it,
    # effective velocity gains, kp, ki, limits, anti-windup
    "law", "l", "lever", "inv_lever", "kvx", "kvy", "kpx", "kpy", "kix", "kiy",
    "lim_u", "lim_r", "aw",
    # the controller model's QV constants (QV law and both laws' diagnostics)
    "qY23", "N1", "N2", "N3", "qm11", "qm22", "qm23", "qd11", "qd22", "qd23", "qd32", "qd33",
    # the CL law's pivot-point model and the inverse of its input gain
    "xp", "cm11", "cm22", "cm23", "cm33", "cd11", "cd32", "cd33", "X1", "X2", "Y1", "Y2",
    "A00", "A01", "A10", "A11",
    # current: mean, Gauss-Markov on/off, its a = exp(-dt/T), sigma sqrt(1 - a^2), sigma
    "Vx", "Vy", "gm", "gm_a", "gm_b", "gm_sigma",
)
C = {name: i for i, name in enumerate(_CONST_NAMES)}
N_CONST = len(_CONST_NAMES)
# the same indices as names, which the compiled loop reads as compile-time constants
C_MI00 = 0
C_MI11 = 1
C_MI12 = 2
C_MI21 = 3
C_MI22 = 4
C_PM11 = 5
C_PM22 = 6
C_PM23 = 7
C_PD11 = 8
C_PD22 = 9
C_PD23 = 10
C_PD32 = 11
C_PD33 = 12
C_LAW = 13
C_L = 14
C_LEVER = 15
C_INV_LEVER = 16
C_KVX = 17
C_KVY = 18
C_KPX = 19
C_KPY = 20
C_KIX = 21
C_KIY = 22
C_LIM_U = 23
C_LIM_R = 24
C_AW = 25
C_QY23 = 26
C_N1 = 27
C_N2 = 28
C_N3 = 29
C_QM11 = 30
C_QM22 = 31
C_QM23 = 32
C_QD11 = 33
C_QD22 = 34
C_QD23 = 35
C_QD32 = 36
C_QD33 = 37
C_XP = 38
C_CM11 = 39
C_CM22 = 40
C_CM23 = 41
C_CM33 = 42
C_CD11 = 43
C_CD32 = 44
C_CD33 = 45
C_X1 = 46
C_X2 = 47
C_Y1 = 48
C_Y2 = 49
C_A00 = 50
C_A01 = 51
C_A10 = 52
C_A11 = 53
C_VX = 54
C_VY = 55
C_GM = 56
C_GM_A = 57
C_GM_B = 58
C_GM_SIGMA = 59
assert [globals()[f"C_{n.upper()}"] for n in _CONST_NAMES] == list(range(N_CONST))
SETTLE_BAND = SETTLE_BAND_M
WIDE_BAND = WIDE_SETTLE_BAND_M

# the on-the-fly metrics, one row per scenario
METRIC_NAMES = (
    "last_out_band", "last_out_wide", "final_error_m", "max_abs_tau_u_N", "max_abs_tau_r_Nm",
    "saturated_steps", "sum_K1", "sum_K2", "sum_K3", "sum_K", "sum_K1_ned", "sum_K2_ned",
    "max_abs_delta_zeta2_m_s", "current_estimate_x_m_s", "current_estimate_y_m_s",
)
N_METRIC = len(METRIC_NAMES)


def _current_into(row: np.ndarray, sc: Scenario, dt_s: float) -> None:
    """The current's constants into a scenario's row (as sitl.current.CurrentField has them)."""
    CurrentField(sc.current_ned_m_s, sc.gauss_markov, sc.seed)  # its checks
    row[C_VX], row[C_VY] = float(sc.current_ned_m_s[0]), float(sc.current_ned_m_s[1])
    if sc.gauss_markov is not None:
        a = math.exp(-dt_s / sc.gauss_markov.time_constant_s)
        row[C_GM], row[C_GM_A], row[C_GM_SIGMA] = 1.0, a, sc.gauss_markov.sigma_m_s
        row[C_GM_B] = sc.gauss_markov.sigma_m_s * math.sqrt(1.0 - a * a)


def _model_row(vehicle: str, controller: TrackingController) -> np.ndarray:
    """The plant's and the controller's constants (no current), from sitl.plant.Plant's params
    and the controller's QV and pivot models and settings."""
    file = _vehicle_file(vehicle)
    plant = Plant.from_vehicle(file.model).params
    Mi, M, D = plant.M_inv, plant.M, plant.D
    for i, j in ((0, 1), (0, 2), (1, 0), (2, 0)):
        if Mi[i, j] != 0.0:
            raise ValueError(f"{file.model.source}: M^-1 couples surge (entry {i}{j})")
    cfg, qv, pv = controller.cfg, controller.qv, controller.pivot
    kv = controller.effective_kv
    lever = cfg.hand_point_l_m + qv.Y23 if controller.law == "qv" else cfg.hand_point_l_m - pv.x_p
    A_inv = np.linalg.inv(pv.input_gain)
    row = {
        "Mi00": Mi[0, 0], "Mi11": Mi[1, 1], "Mi12": Mi[1, 2], "Mi21": Mi[2, 1], "Mi22": Mi[2, 2],
        "pm11": M[0, 0], "pm22": M[1, 1], "pm23": M[1, 2],
        "pd11": D[0, 0], "pd22": D[1, 1], "pd23": D[1, 2], "pd32": D[2, 1], "pd33": D[2, 2],
        "law": 0.0 if controller.law == "qv" else 1.0, "l": cfg.hand_point_l_m,
        "lever": lever, "inv_lever": 1.0 / lever, "kvx": kv[0], "kvy": kv[1],
        "kpx": cfg.gains.kp_x, "kpy": cfg.gains.kp_y, "kix": cfg.gains.ki_x,
        "kiy": cfg.gains.ki_y, "lim_u": cfg.limits[0], "lim_r": cfg.limits[1],
        "aw": 1.0 if cfg.anti_windup else 0.0,
        "qY23": qv.Y23, "N1": qv.N[0], "N2": qv.N[1], "N3": qv.N[2], "qm11": qv.M[0, 0],
        "qm22": qv.M[1, 1], "qm23": qv.M[1, 2], "qd11": qv.D[0, 0], "qd22": qv.D[1, 1],
        "qd23": qv.D[1, 2], "qd32": qv.D[2, 1], "qd33": qv.D[2, 2],
        "xp": pv.x_p, "cm11": pv.M_p[0, 0], "cm22": pv.M_p[1, 1], "cm23": pv.M_p[1, 2],
        "cm33": pv.M_p[2, 2], "cd11": pv.D_p[0, 0], "cd32": pv.D_p[2, 1], "cd33": pv.D_p[2, 2],
        "X1": pv.X1, "X2": pv.X2, "Y1": pv.Y1, "Y2": pv.Y2,
        "A00": A_inv[0, 0], "A01": A_inv[0, 1], "A10": A_inv[1, 0], "A11": A_inv[1, 1],
        "Vx": 0.0, "Vy": 0.0, "gm": 0.0, "gm_a": 0.0, "gm_b": 0.0, "gm_sigma": 0.0,
    }
    return np.array([row[name] for name in _CONST_NAMES], dtype=np.float64)


def _controller_key(sc: Scenario) -> tuple[object, ...]:
    return (sc.vehicle, sc.law, sc.gains, sc.hand_point_l_m, sc.model, sc.eq42_factor,
            sc.anti_windup)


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


# ---------------------------------------------------------------- the compiled loop


@numba.njit(cache=True, nogil=True)
def _rhs(c: np.ndarray, cps: float, sps: float, u: float, v: float, r: float, f0: float,
         f1: float, Vx: float, Vy: float) -> tuple[float, float, float, float, float, float]:
    """sitl.dynamics.vehicle_dynamics for scalars (cos, sin of psi given)."""
    gx = cps * u - sps * v + Vx
    gy = sps * u + cps * v + Vy
    c13 = -c[C_PM22] * v - c[C_PM23] * r
    c23 = c[C_PM11] * u
    t0 = f0 - c13 * r - c[C_PD11] * u
    t1 = -c23 * r - (c[C_PD22] * v + c[C_PD23] * r)
    t2 = f1 - (-c13 * u - c23 * v) - (c[C_PD32] * v + c[C_PD33] * r)
    return (gx, gy, r, c[C_MI00] * t0, c[C_MI11] * t1 + c[C_MI12] * t2,
            c[C_MI21] * t1 + c[C_MI22] * t2)


@numba.njit(cache=True, nogil=True, inline="always")
def _clip(value: float, limit: float) -> tuple[float, bool]:
    """autopilot.tracking.finish_floats's clip of one axis: the value within +-limit, and
    whether it was clipped (a NaN passes through and counts as clipped, as it does there)."""
    if value > limit:
        return limit, True
    if value < -limit:
        return -limit, True
    return value, value != value


@numba.njit(cache=True, nogil=True)
def _run(consts, ref, ref_index, noise, noise_index, x0, dt, metrics, x_final,
         log, x_log, f_log, xi_log, err_log, sat_log):
    n_scen = consts.shape[0]
    steps = ref.shape[1]
    band = SETTLE_BAND
    wide = WIDE_BAND
    for i in range(n_scen):
        c = consts[i]
        g = ref_index[i]
        X, Y, psi, u, v, r = x0[i, 0], x0[i, 1], x0[i, 2], x0[i, 3], x0[i, 4], x0[i, 5]
        law = c[C_LAW]
        lh, L, inv_L = c[C_L], c[C_LEVER], c[C_INV_LEVER]
        kvx, kvy, kpx, kpy, kix, kiy = (c[C_KVX], c[C_KVY], c[C_KPX], c[C_KPY], c[C_KIX],
                                        c[C_KIY])
        lim_u, lim_r, aw = c[C_LIM_U], c[C_LIM_R], c[C_AW] != 0.0
        qY23, N1, N2, N3 = c[C_QY23], c[C_N1], c[C_N2], c[C_N3]
        gm = c[C_GM] != 0.0
        ni = noise_index[i]
        w1 = 0.0
        w2 = 0.0
        if gm:
            w1 = c[C_GM_SIGMA] * noise[ni, 0, 0]
            w2 = c[C_GM_SIGMA] * noise[ni, 0, 1]
        E1 = 0.0
        E2 = 0.0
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
        vhx = 0.0
        vhy = 0.0
        for k in range(steps):
            px, py = ref[g, k, 0], ref[g, k, 1]
            vxd, vyd = ref[g, k, 2], ref[g, k, 3]
            axd, ayd = ref[g, k, 4], ref[g, k, 5]
            cps = math.cos(psi)
            sps = math.sin(psi)
            hx = X + lh * cps
            hy = Y + lh * sps
            if law == 0.0:  # QV, autopilot.qv_controller.qv_control
                z1 = u
                z2 = v - qY23 * r
                z3 = r
                vr = z2 + qY23 * z3
                c13s = -(c[C_QM22] * vr + c[C_QM23] * z3)
                c23s = c[C_QM11] * z1
                F1 = -(c13s * z3 + c[C_QD11] * z1) / N1
                F2 = -(c23s * z3 + c[C_QD22] * vr + c[C_QD23] * z3) / N2
                F3 = (c13s * z1 + (c23s - (c[C_QD32] + qY23 * c[C_QD22])) * vr
                      - (qY23 * (c23s + c[C_QD23]) + c[C_QD33]) * z3) / N3
                surge = z1
                lat = z2 + L * z3
                ab0 = F1 - z2 * z3 - L * z3 * z3
                ab1 = F2 + z1 * z3 + L * F3
            else:  # CL, autopilot.cl_controller.cl_control
                vp = v + c[C_XP] * r
                surge = u
                lat = vp + L * r
                m22v = c[C_CM22] * vp + c[C_CM23] * r
                Fr = (-(m22v * u - c[C_CM11] * u * vp) - c[C_CD32] * vp
                      - c[C_CD33] * r) / c[C_CM33]
                Fur = (m22v * r - c[C_CD11] * u) / c[C_CM11]
                Xu = -c[C_X1] * u + c[C_X2]
                Yu = -c[C_Y1] * u - c[C_Y2]
                ab0 = Fur - vp * r - L * r * r
                ab1 = u * r + Xu * r + Yu * vp + Fr * L
            xi3 = cps * surge - sps * lat
            xi4 = sps * surge + cps * lat
            Fx = cps * ab0 - sps * ab1
            Fy = sps * ab0 + cps * ab1
            ex = hx - px
            ey = hy - py
            mux = -kvx * (xi3 - vxd) - kpx * ex - kix * E1 + axd
            muy = -kvy * (xi4 - vyd) - kpy * ey - kiy * E2 + ayd
            b1 = mux - Fx
            b2 = muy - Fy
            tau1 = cps * b1 + sps * b2
            tau2 = (cps * b2 - sps * b1) * inv_L
            if law == 0.0:
                fu0 = N1 * tau1
                fu1 = N3 * tau2
            else:
                fu0 = c[C_A00] * tau1 + c[C_A01] * tau2
                fu1 = c[C_A10] * tau1 + c[C_A11] * tau2
            # autopilot.tracking.finish_step: clip once, conditional integration
            f0, sat0 = _clip(fu0, lim_u)
            f1, sat1 = _clip(fu1, lim_r)
            sat = sat0 or sat1
            vhx = kix * E1 / kvx
            vhy = kiy * E2 / kvy
            if not (sat and aw):
                E1 = E1 + dt * ex
                E2 = E2 + dt * ey
            # diagnostics from the controller's model (TrackingController.diagnostics)
            dz2 = v - qY23 * r
            K1 = 0.5 * N1 * u * u
            K2 = 0.5 * N2 * dz2 * dz2
            K3 = 0.5 * N3 * r * r
            nx = cps * u - sps * v
            ny = sps * u + cps * v
            sK1 += K1
            sK2 += K2
            sK3 += K3
            sK += K1 + K2 + K3
            sK1n += 0.5 * N1 * (nx * nx)
            sK2n += 0.5 * N2 * (ny * ny)
            a = abs(dz2 - v)
            if a > max_dz2 or a != a:
                max_dz2 = a if max_dz2 == max_dz2 else max_dz2
            a = abs(f0)
            if a > max_u or a != a:
                max_u = a if max_u == max_u else max_u
            a = abs(f1)
            if a > max_r or a != a:
                max_r = a if max_r == max_r else max_r
            if sat:
                n_sat += 1.0
            err = math.hypot(ex, ey)
            if not (err <= band):
                last_band = k
            if not (err <= wide):
                last_wide = k
            if log:
                x_log[i, k, 0] = X
                x_log[i, k, 1] = Y
                x_log[i, k, 2] = psi
                x_log[i, k, 3] = u
                x_log[i, k, 4] = v
                x_log[i, k, 5] = r
                f_log[i, k, 0] = f0
                f_log[i, k, 1] = f1
                xi_log[i, k, 0] = hx
                xi_log[i, k, 1] = hy
                xi_log[i, k, 2] = xi3
                xi_log[i, k, 3] = xi4
                err_log[i, k, 0] = ex
                err_log[i, k, 1] = ey
                err_log[i, k, 2] = xi3 + vhx - vxd
                err_log[i, k, 3] = xi4 + vhy - vyd
                sat_log[i, k] = sat
            # the plant: BS3 (sitl.integrators.bs3_step) with force and current held
            Vx = c[C_VX] + w1
            Vy = c[C_VY] + w2
            d1 = _rhs(c, cps, sps, u, v, r, f0, f1, Vx, Vy)
            h = 0.5 * dt
            psi2 = psi + h * d1[2]
            u2 = u + h * d1[3]
            v2 = v + h * d1[4]
            r2 = r + h * d1[5]
            d2 = _rhs(c, math.cos(psi2), math.sin(psi2), u2, v2, r2, f0, f1, Vx, Vy)
            h = 0.75 * dt
            psi3 = psi + h * d2[2]
            u3 = u + h * d2[3]
            v3 = v + h * d2[4]
            r3 = r + h * d2[5]
            d3 = _rhs(c, math.cos(psi3), math.sin(psi3), u3, v3, r3, f0, f1, Vx, Vy)
            X = X + dt * (2.0 / 9.0 * d1[0] + 1.0 / 3.0 * d2[0] + 4.0 / 9.0 * d3[0])
            Y = Y + dt * (2.0 / 9.0 * d1[1] + 1.0 / 3.0 * d2[1] + 4.0 / 9.0 * d3[1])
            psi = psi + dt * (2.0 / 9.0 * d1[2] + 1.0 / 3.0 * d2[2] + 4.0 / 9.0 * d3[2])
            u = u + dt * (2.0 / 9.0 * d1[3] + 1.0 / 3.0 * d2[3] + 4.0 / 9.0 * d3[3])
            v = v + dt * (2.0 / 9.0 * d1[4] + 1.0 / 3.0 * d2[4] + 4.0 / 9.0 * d3[4])
            r = r + dt * (2.0 / 9.0 * d1[5] + 1.0 / 3.0 * d2[5] + 4.0 / 9.0 * d3[5])
            if gm:  # sitl.current.gauss_markov_step, the scenario's next two normals
                w1 = c[C_GM_A] * w1 + c[C_GM_B] * noise[ni, k + 1, 0]
                w2 = c[C_GM_A] * w2 + c[C_GM_B] * noise[ni, k + 1, 1]
        m = metrics[i]
        m[0] = last_band
        m[1] = last_wide
        m[2] = err
        m[3] = max_u
        m[4] = max_r
        m[5] = n_sat
        m[6] = sK1
        m[7] = sK2
        m[8] = sK3
        m[9] = sK
        m[10] = sK1n
        m[11] = sK2n
        m[12] = max_dz2
        m[13] = vhx
        m[14] = vhy
        x_final[i, 0] = X
        x_final[i, 1] = Y
        x_final[i, 2] = psi
        x_final[i, 3] = u
        x_final[i, 4] = v
        x_final[i, 5] = r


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


def _settle(last_out: np.ndarray, steps: int, dt_s: float) -> np.ndarray:
    """analysis.metrics.settle_time_s from the last step outside the band: 0 if never,
    NaN (not settled) if the last sample is outside, else that sample's time."""
    t = last_out * dt_s
    t[last_out < 0] = 0.0
    t[last_out == steps - 1] = np.nan
    return t


def _finish(m: np.ndarray, steps: int, dt_s: float) -> dict[str, np.ndarray]:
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


@dataclass
class _Prepared:
    consts: np.ndarray
    x0: np.ndarray
    ref: np.ndarray
    ref_index: np.ndarray
    steps: int
    scenarios: list[Scenario] = field(default_factory=list)


def _prepare(scenarios: Sequence[Scenario], dt_s: float) -> _Prepared:
    steps = {round(sc.duration_s / dt_s) for sc in scenarios}
    assert len(steps) == 1
    n = steps.pop()
    rows: dict[tuple[object, ...], np.ndarray] = {}
    consts = np.empty((len(scenarios), N_CONST))
    x0 = np.zeros((len(scenarios), 6))
    refs: dict[tuple[str, float], int] = {}
    ref_index = np.empty(len(scenarios), dtype=np.int64)
    for i, sc in enumerate(scenarios):
        key = _controller_key(sc)
        if key not in rows:
            rows[key] = _model_row(sc.vehicle, build_controller(sc))
        consts[i] = rows[key]
        if sc.current_ned_m_s != (0.0, 0.0) or sc.gauss_markov is not None:
            _current_into(consts[i], sc, dt_s)
        x0[i, 0:3] = _vehicle_file(sc.vehicle).model.start_eta if sc.start is None else sc.start
        ref_index[i] = refs.setdefault((sc.trajectory, sc.speed_scale), len(refs))
    ref = np.empty((len(refs), n, 6))
    for (traj, s), g in refs.items():
        ref[g] = reference_table(traj, s, n, dt_s)
    return _Prepared(consts, x0, ref, ref_index, n, list(scenarios))


def _noise(scenarios: Sequence[Scenario], steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Each Gauss-Markov scenario's standard normals in CurrentField's order: two for the
    stationary start, then two per advance (a fresh default_rng(seed) per scenario)."""
    index = np.full(len(scenarios), -1, dtype=np.int64)
    gm = [i for i, sc in enumerate(scenarios) if sc.gauss_markov is not None]
    noise = np.empty((len(gm), steps, 2))
    for j, i in enumerate(gm):
        index[i] = j
        noise[j] = np.random.default_rng(scenarios[i].seed).standard_normal((steps, 2))
    return noise, index


def simulate_batch(scenarios: Sequence[Scenario], dt_s: float = DT_S, *, log: bool = False,
                   chunk: int = 1024) -> BatchResult:
    """Every scenario on the compiled batch path; results in the order given. Scenarios of
    different mission lengths (trajectories) are run group by group."""
    import time

    if not scenarios:
        raise ValueError("simulate_batch: no scenarios")
    n = len(scenarios)
    steps_of = np.array([round(sc.duration_s / dt_s) for sc in scenarios], dtype=np.int64)
    metrics = {k: np.empty(n) for k in METRIC_COLUMNS}
    x_final = np.empty((n, 6))
    max_steps = int(steps_of.max())
    logs = None
    if log:
        logs = BatchLogs(np.full((n, max_steps, 6), np.nan), np.full((n, max_steps, 2), np.nan),
                         np.full((n, max_steps, 4), np.nan), np.full((n, max_steps, 4), np.nan),
                         np.zeros((n, max_steps), dtype=bool), np.full((n, max_steps, 2), np.nan))
    setup = 0.0
    loop = 0.0
    for steps in np.unique(steps_of):
        idx = np.nonzero(steps_of == steps)[0]
        for start in range(0, len(idx), chunk):
            part = idx[start:start + chunk]
            ts = time.perf_counter()
            group = [scenarios[i] for i in part]
            prep = _prepare(group, dt_s)
            noise, noise_index = _noise(group, prep.steps)
            m = np.empty((len(part), N_METRIC))
            xf = np.empty((len(part), 6))
            if log:
                buf = (np.empty((len(part), prep.steps, 6)), np.empty((len(part), prep.steps, 2)),
                       np.empty((len(part), prep.steps, 4)), np.empty((len(part), prep.steps, 4)),
                       np.empty((len(part), prep.steps), dtype=np.bool_))
            else:
                buf = (np.empty((0, 0, 6)), np.empty((0, 0, 2)), np.empty((0, 0, 4)),
                       np.empty((0, 0, 4)), np.empty((0, 0), dtype=np.bool_))
            tl = time.perf_counter()
            setup += tl - ts
            _run(prep.consts, prep.ref, prep.ref_index, noise, noise_index, prep.x0, dt_s,
                 m, xf, log, *buf)
            loop += time.perf_counter() - tl
            for k, v in _finish(m, prep.steps, dt_s).items():
                metrics[k][part] = v
            x_final[part] = xf
            if logs is not None:
                for dst, src in zip((logs.x, logs.f, logs.xi, logs.errors, logs.saturated),
                                    buf, strict=True):
                    dst[part, :prep.steps] = src
                logs.ref_p[part, :prep.steps] = prep.ref[prep.ref_index, :, 0:2]
    return BatchResult(metrics, x_final, steps_of, logs, setup_s=setup, loop_s=loop)
