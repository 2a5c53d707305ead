"""sitl.thrusters: each stage against its own definition (sitl/thrusters.py's docstring).

- the lag's step response at the grid points against the closed form c (1 - exp(-t/tau));
- the rate limit: a ramp of rate * dt per step until the command is reached, by hand;
- the deadband: commands at and inside it give nothing, outside it their value;
- faults: a stuck channel holds its output whatever is commanded, efficiency scales what is
  delivered and not the thruster's state;
- ideal thrusters (all zero, efficiency 1) return the command bit for bit, for any float;
- the SITL's lockstep with a ThrusterBank: ideal gives the very truth of no bank at all; the
  same SIM_* sets at the same steps give the same truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl.lockstep import LockstepSimulator
from sitl.plant import Plant, initial_state
from sitl.sim_param_server import SimParams
from sitl.thrusters import (
    ChannelParams,
    ThrusterBank,
    ThrusterParams,
    channel_step,
    thruster_params,
    thrusters_step,
)
from wire.messages import actuator_message, decode_actuator
from wire.params import ParamStore
from wire.records import TRUTH
from wire.sim_params import sim_param_specs
from wire.vehicle import load_vehicle

DT = 0.03
VEHICLE = load_vehicle("ropos")


def run(p: ChannelParams, commands: list[float], a0: float = 0.0) -> tuple[list, list]:
    """States and delivered forces of one channel over the commands, one per step."""
    states, forces, a = [], [], a0
    for k, c in enumerate(commands):
        a, f = channel_step(k * DT, a, c, p, DT)
        states.append(a)
        forces.append(f)
    return states, forces


@pytest.mark.parametrize("tau_s", [0.01, 0.3, 2.0])
def test_lag_step_response_is_the_exponential_at_the_grid_points(tau_s: float) -> None:
    c, n = 1000.0, 200
    _, forces = run(ChannelParams(tau_s=tau_s, limit=5000.0), [c] * n)
    t_end = DT * np.arange(1, n + 1)  # the force over step k is the lag's value at (k + 1) dt
    np.testing.assert_allclose(forces, c * (1.0 - np.exp(-t_end / tau_s)), rtol=1e-12,
                               atol=1e-9)


def test_lag_decays_to_zero_from_where_it_was() -> None:
    _, forces = run(ChannelParams(tau_s=0.5, limit=5000.0), [0.0] * 50, a0=800.0)
    np.testing.assert_allclose(forces, 800.0 * np.exp(-DT * np.arange(1, 51) / 0.5),
                               rtol=1e-12)


def test_rate_limit_ramps_by_rate_times_dt() -> None:
    # 1000 N/s over 0.03 s steps: 30 N a step; 100 N is reached in the 4th step (30, 60, 90, 100)
    _, forces = run(ChannelParams(rate_per_s=1000.0, limit=5000.0), [100.0] * 5)
    np.testing.assert_allclose(forces, [30.0, 60.0, 90.0, 100.0, 100.0], rtol=1e-12)
    _, down = run(ChannelParams(rate_per_s=1000.0, limit=5000.0), [-50.0] * 3, a0=20.0)
    np.testing.assert_allclose(down, [-10.0, -40.0, -50.0], rtol=1e-12)


def test_rate_limit_after_the_lag() -> None:
    # the lag asks 1000 (1 - e^-0.1) = 95.16 N in the first step; the rate allows 30 N
    p = ChannelParams(tau_s=0.3, rate_per_s=1000.0, limit=5000.0)
    (a1,), _ = run(p, [1000.0])
    assert a1 == pytest.approx(30.0, rel=1e-12)
    # near the target the lag's step is below 30 N and is taken whole
    a, _ = channel_step(0.0, 990.0, 1000.0, p, DT)
    assert a == pytest.approx(1000.0 - 10.0 * math.exp(-0.1), rel=1e-12)


def test_deadband() -> None:
    p = ChannelParams(deadband=50.0, limit=5000.0)
    _, forces = run(p, [0.0, 49.9, 50.0, -50.0, 50.1, -300.0])
    assert forces == [0.0, 0.0, 0.0, 0.0, 50.1, -300.0]


def test_limit() -> None:
    _, forces = run(ChannelParams(limit=100.0), [150.0, -150.0, 99.0])
    assert forces == [100.0, -100.0, 99.0]


def test_stuck_holds_its_output() -> None:
    p = ChannelParams(tau_s=0.3, limit=5000.0)
    states, _ = run(p, [1000.0] * 10)
    held = states[-1]
    stuck_states, stuck_forces = run(p._replace(stuck=True), [-1000.0, 0.0, 3000.0], a0=held)
    assert stuck_states == stuck_forces == [held] * 3


def test_efficiency_scales_the_delivered_force_not_the_state() -> None:
    p = ChannelParams(tau_s=0.3, limit=5000.0)
    states, forces = run(p, [1000.0] * 30)
    half_states, half_forces = run(p._replace(efficiency=0.5), [1000.0] * 30)
    assert half_states == states
    np.testing.assert_allclose(half_forces, 0.5 * np.array(forces), rtol=1e-15)
    _, none = run(p._replace(efficiency=0.0), [1000.0] * 3)
    assert none == [0.0, 0.0, 0.0]


@given(st.floats(-5000.0, 5000.0), st.floats(-5000.0, 5000.0), st.floats(-5000.0, 5000.0))
def test_ideal_is_the_command_bit_for_bit(c_u: float, c_r: float, a: float) -> None:
    ideal = ChannelParams(limit=5000.0)
    x, f = thrusters_step(0.0, (a, a), (c_u, c_r), ThrusterParams(ideal, ideal), DT)
    assert x == f
    assert math.copysign(1.0, f[0]) == math.copysign(1.0, c_u)  # even the sign of a zero
    assert f == (c_u, c_r)


def test_parameters_from_the_table() -> None:
    values = ParamStore(sim_param_specs(VEHICLE), {
        "SIM_THR_TAU_U": 0.4, "SIM_THR_RATE_R": 200.0, "SIM_THR_DB_U": 25.0,
        "SIM_THR_EFF_R": 0.25, "SIM_THR_STUCK": 2}).values()
    p = thruster_params(values, VEHICLE)
    assert p.surge == ChannelParams(0.4, 0.0, 25.0, 5000.0, 1.0, False)
    assert p.yaw == ChannelParams(0.0, 200.0, 0.0, 5000.0, 0.25, True)


# --- in the lockstep ----------------------------------------------------------------------------

PLANT = Plant.from_vehicle(VEHICLE)
DT_US = 30_000


def truth_run(actuators, steps: int, sets: dict[int, tuple[str, float]] | None = None,
              sim_params: SimParams | None = None) -> list[list[float]]:
    """The truth records of `steps` steps of a fixed command pattern, with `sets` applied (to
    `sim_params`, whose bank is `actuators`) at the steps given."""
    sim = LockstepSimulator(initial_state(VEHICLE), DT_US,
                            lambda k, x, f, v: PLANT.step_floats(k * DT, tuple(x), f[0], f[1],
                                                                 float(v[0]), float(v[1]), DT),
                            lambda k: np.array([0.05, -0.08]), VEHICLE.limits,
                            speed=0.0, actuators=actuators)
    sim.start(0.0)
    rows = []
    for k in range(steps):
        if sets and k in sets:
            assert sim_params is not None
            name, value = sets[k]
            sim_params.store.set(name, value)
            sim_params._on_change(name, value)
        u, r = math.sin(0.05 * k), 0.5 * math.cos(0.03 * k)
        out = sim.on_command(decode_actuator(actuator_message(sim.time_usec, np.array([u, r]),
                                                              True)), 0.0)
        (record,) = out.to_truth
        # the record (float32) and the state itself (float64): bit for bit means both
        rows.append([*TRUTH.decode(record).values(), *map(float, sim.x)])
    return rows


def test_ideal_bank_gives_the_truth_of_no_bank() -> None:
    params = SimParams(VEHICLE, DT, system_id=1, component_id=191)
    assert truth_run(params.thrusters, 300) == truth_run(None, 300)


def test_same_sets_at_the_same_steps_give_the_same_truth() -> None:
    sets = {40: ("SIM_THR_TAU_U", 0.5), 90: ("SIM_THR_EFF_R", 0.3), 150: ("SIM_THR_STUCK", 1)}
    runs = []
    for _ in range(2):
        params = SimParams(VEHICLE, DT, system_id=1, component_id=191)
        runs.append(truth_run(params.thrusters, 250, sets, params))
    assert runs[0] == runs[1]
    assert runs[0] != truth_run(None, 250)
    before = SimParams(VEHICLE, DT, system_id=1, component_id=191)
    early = truth_run(before.thrusters, 250, {39: sets[40], 90: sets[90], 150: sets[150]},
                      before)
    assert early[:39] == runs[0][:39] and early[39] != runs[0][39]


def test_bank_state_is_kept_only_for_steps_taken() -> None:
    bank = ThrusterBank(ThrusterParams(ChannelParams(tau_s=0.3, limit=5000.0),
                                       ChannelParams(limit=5000.0)), DT)
    first = bank.output(0, (1000.0, 10.0))
    assert bank.output(0, (1000.0, 10.0)) == first  # not taken: computed again from rest
    bank.taken()
    assert bank.x == first
