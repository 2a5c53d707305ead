"""A tracking controller as the autopilot runs it: which law (`autopilot.laws.LAWS`), its
settings, its model, and the law's constants computed once from them.

The model is the controller's own (a Vehicle parameter set, by default the plant's file); giving it
a different one is how model-mismatch studies are done, e.g. `diagonal_model` drops m23. Every
setting is given: the parameter table (`autopilot.param_table`) is where defaults and checks live.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autopilot.laws import Law, law_named
from autopilot.laws.diagnostics import DiagConsts, diagnostics
from autopilot.laws.loop import RefFloats, StepFloats
from autopilot.laws.qv import QVModel, qv_model
from autopilot.laws.settings import ControllerConfig, Gains
from autopilot.tracking import ControlOutput, IntegralState, output_of, ref_floats
from wire.planner import Reference
from wire.vehicle import Vehicle


@dataclass(frozen=True)
class Diagnostics:
    """QV diagnostics of one measurement (seed eqs. 44-47) as arrays, from the controller's model,
    and the seed's NED reading of the K split beside them (`autopilot.laws.diagnostics`)."""

    zeta: np.ndarray
    K_J: np.ndarray  # [K1, K2, K3], eq. (44)
    K_total_J: float
    delta_zeta2_m_s: float
    K_ned_J: np.ndarray  # [K1, K2, K3] as the seed's numbers read them


@dataclass(frozen=True)
class TrackingController:
    """`step` on arrays; `step_floats` is the law's own float function with its constants."""

    law: str  # a name of autopilot.laws.LAWS
    cfg: ControllerConfig
    model: Vehicle  # the controller's own model
    consts: Any = field(init=False, repr=False, compare=False)  # the law's named tuple
    qv: QVModel = field(init=False, repr=False, compare=False)  # for the diagnostics
    diag_consts: DiagConsts = field(init=False, repr=False, compare=False)
    _law: Law = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        entry = law_named(self.law)
        qv = qv_model(self.model.M)
        object.__setattr__(self, "_law", entry)
        object.__setattr__(self, "consts", entry.constants(self.cfg, self.model))
        object.__setattr__(self, "qv", qv)
        object.__setattr__(self, "diag_consts", DiagConsts(qv.Y23, *qv.N))

    @property
    def entry(self) -> Law:
        return self._law

    def step(
        self, eta: np.ndarray, nu_r: np.ndarray, ref: Reference, state: IntegralState,
        dt_s: float,
    ) -> tuple[ControlOutput, IntegralState]:
        return output_of(self.step_result(eta, nu_r, ref, state, dt_s))

    def step_result(
        self, eta: np.ndarray, nu_r: np.ndarray, ref: Reference, state: IntegralState,
        dt_s: float,
    ) -> StepFloats:
        """`step`'s result before it becomes arrays."""
        return self.step_floats(
            float(eta[0]), float(eta[1]), float(eta[2]), float(nu_r[0]), float(nu_r[1]),
            float(nu_r[2]), ref_floats(ref), (float(state.E[0]), float(state.E[1])), dt_s,
        )

    def step_floats(self, x_m: float, y_m: float, psi: float, u: float, v: float, r: float,
                    ref: RefFloats, E: tuple[float, float], dt_s: float) -> StepFloats:
        return self._law.step(x_m, y_m, psi, u, v, r, ref, E, self.consts, dt_s)

    def diagnostics(self, psi_rad: float, nu_r: np.ndarray) -> Diagnostics:
        d = diagnostics(psi_rad, float(nu_r[0]), float(nu_r[1]), float(nu_r[2]),
                        self.diag_consts)
        return Diagnostics(np.array(d.zeta), np.array(d.K_J), d.K_total_J, d.delta_zeta2_m_s,
                           np.array(d.K_ned_J))

    @property
    def effective_kv(self) -> np.ndarray:
        """The velocity gain each axis applies (eq. 42's factor in, for QV), as the law's
        constants hold it."""
        return np.array([self.consts.loop.kv_x, self.consts.loop.kv_y])

    def stability_warnings(self) -> list[str]:
        """The NED axes whose error dynamics s^3 + k_v s^2 + k_p s + k_I are unstable: by
        Routh-Hurwitz, those with k_v k_p <= k_I (k_v the velocity gain the law applies)."""
        g = self.cfg.gains
        return [f"{axis} loop unstable: k_v k_p = {k_v * k_p:.3g} <= k_I = {k_i:.3g}"
                for axis, k_v, k_p, k_i in zip("xy", self.effective_kv, g.kp, g.ki, strict=True)
                if not k_v * k_p > k_i]


def make_controller(
    law: str,
    model: Vehicle,
    *,
    gains: Gains,
    hand_point_l_m: float,
    limits: np.ndarray,
    s_f: float,
    eq42_factor: bool,
    anti_windup: bool,
) -> TrackingController:
    """The controller of `law` on `model` with exactly these settings (no defaults here)."""
    cfg = ControllerConfig(
        gains=gains, hand_point_l_m=hand_point_l_m, limits=np.asarray(limits, dtype=float),
        s_f=s_f, eq42_factor=eq42_factor, anti_windup=anti_windup,
    )
    return TrackingController(law=law, cfg=cfg, model=model)


def diagonal_model(vehicle: Vehicle) -> Vehicle:
    """The same vehicle with the inertial coupling m23 ignored (a common simplification)."""
    return dataclasses.replace(vehicle, m23=0.0, name=f"{vehicle.name}-diagonal")
