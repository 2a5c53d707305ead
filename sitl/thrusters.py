"""Thrusters with dynamics: what force the plant gets from the force the autopilot commands.

Per actuator channel (surge force T_u in N, yaw moment T_r in N m), in this order:
1. deadband: a command with |c| <= deadband gives no thrust (target 0), a larger one its value;
2. stuck (a fault): the output stays where it is, whatever is commanded;
3. first-order lag tau a' = target - a, solved exactly over the step with the target held
   (zero-order hold, as the plant holds its inputs): a+ = target + (a - target) exp(-dt/tau);
4. rate limit: the change over the step at most rate * dt either way;
5. the vehicle file's thrust limit: |a+| <= limit;
6. efficiency (a fault, share 0..1): the plant gets efficiency * a+, the thruster's state stays
   a+ (a fouled propeller delivers less of what its motor does).
The output at the end of the step is the force held over that step. That is a lead of one step
on the continuous lag (the force over [t_k, t_k + dt] is the lag's value at t_k + dt), chosen so
that tau = 0 is the ideal thruster exactly, with no step of delay added; the lag's impulse over
a step is off by at most |a+ - a| dt / 2, small while tau >> dt. The exact solution of the lag
(not an Euler step) keeps it stable and exact at grid points for any tau and dt. The rate limit
is applied per step, after the lag, as a slew limit on the motor.
A value of 0 switches off the lag, the rate limit and the deadband; with all three off, no fault
and efficiency 1, the output is the command bit for bit (`is_ideal`), which the seed's numbers
need. Pure functions `f(t, x, u, params)`; `ThrusterBank` is the SITL's state around them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

from wire.sim_params import CHANNELS
from wire.vehicle import Vehicle

Pair = tuple[float, float]  # (surge N, yaw N m)


class ChannelParams(NamedTuple):
    """One channel's thruster: lag time constant s, rate limit per s, deadband, limit (in the
    channel's unit), efficiency 0..1, stuck."""

    tau_s: float = 0.0
    rate_per_s: float = 0.0
    deadband: float = 0.0
    limit: float = math.inf
    efficiency: float = 1.0
    stuck: bool = False


class ThrusterParams(NamedTuple):
    surge: ChannelParams
    yaw: ChannelParams


def is_ideal(p: ChannelParams) -> bool:
    """No lag, rate limit, deadband or fault: the output is the command, exactly."""
    return (p.tau_s == 0.0 and p.rate_per_s == 0.0 and p.deadband == 0.0
            and p.efficiency == 1.0 and not p.stuck)


def channel_step(t_s: float, a: float, command: float, p: ChannelParams,
                 dt_s: float) -> tuple[float, float]:
    """(the thruster's state a+ at the step's end, the force it delivers over the step) for a
    state a and a command held over dt_s."""
    if p.stuck:
        return a, p.efficiency * a
    target = 0.0 if p.deadband > 0.0 and abs(command) <= p.deadband else command
    out = target
    if p.tau_s > 0.0:
        out = target + (a - target) * math.exp(-dt_s / p.tau_s)
    if p.rate_per_s > 0.0:
        max_change = p.rate_per_s * dt_s
        if out - a > max_change:
            out = a + max_change
        elif out - a < -max_change:
            out = a - max_change
    out = min(max(out, -p.limit), p.limit)
    return out, p.efficiency * out  # 1.0 * out is out, bit for bit


def thrusters_step(t_s: float, x: Pair, u: Pair, p: ThrusterParams,
                   dt_s: float) -> tuple[Pair, Pair]:
    """(next state, delivered (T_u, T_r)) for state x and command u = (T_u, T_r), both channels."""
    a_u, f_u = channel_step(t_s, x[0], u[0], p.surge, dt_s)
    a_r, f_r = channel_step(t_s, x[1], u[1], p.yaw, dt_s)
    return (a_u, a_r), (f_u, f_r)


def thruster_params(values: Mapping[str, float], vehicle: Vehicle) -> ThrusterParams:
    """The thrusters the SIM_* parameter values (`wire.sim_params`) describe, with the vehicle
    file's limits."""
    stuck_mask = round(values["SIM_THR_STUCK"])
    channels = []
    for bit, (suffix, limit) in enumerate(zip(CHANNELS, vehicle.limits.tolist(), strict=True)):
        channels.append(ChannelParams(
            tau_s=values[f"SIM_THR_TAU_{suffix}"], rate_per_s=values[f"SIM_THR_RATE_{suffix}"],
            deadband=values[f"SIM_THR_DB_{suffix}"], limit=limit,
            efficiency=values[f"SIM_THR_EFF_{suffix}"], stuck=bool(stuck_mask >> bit & 1)))
    return ThrusterParams(*channels)


class ThrusterBank:
    """The thrusters' state in the SITL: `output` computes a step's force from the committed
    state (nothing changes), `taken` commits it once the lockstep has taken the step (a step not
    taken, its state not finite, leaves the thrusters as they were)."""

    def __init__(self, params: ThrusterParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = dt_s
        self.x: Pair = (0.0, 0.0)  # at rest, no thrust, as the plant starts
        self._pending: Pair = self.x

    def output(self, k: int, command: Pair) -> Pair:
        self._pending, force = thrusters_step(k * self.dt_s, self.x, command, self.params,
                                              self.dt_s)
        return force

    def taken(self) -> None:
        self.x = self._pending
