"""Fuzzing the SITL's command handling, sans-IO (issue 13): `sitl.lockstep.LockstepSimulator`
built as `python -m sitl` builds it (ropos, BS3, a constant current), started from a state at
rest or at float32's edge, given every message of the common dialect through the SITL's codec
(HIL_ACTUATOR_CONTROLS mostly, with NaN, +-inf and huge controls, stamped with the step it waits
for or another; COMMAND_LONG and the SIM_* announcements, which it does not take), with time
advanced and its `tick` run between them.

After every message and tick (sitl/lockstep.py's docstring is the rule):

- nothing escaped, and every frame it sends (to the autopilot, to the truth link) encodes;
- its state is finite and within float32 (ODOMETRY's range), and each ODOMETRY sent carries it;
- a message other than HIL_ACTUATOR_CONTROLS changes nothing and sends nothing;
- a command that cannot be decoded (controls[0:2] not finite) is dropped, counted, said once;
- any other command moves the state at most one step, the force applied within the actuator's
  full scale (TRUTH's T_u, T_r); an armed one stamped with the waited-for step either steps, or
  is reported (SIM_FAULT naming the step, the state kept and sent again), or is counted stale
  (one already being waited out); one of another step is stale.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import note
from hypothesis import strategies as st

from sitl.lockstep import LockstepSimulator, Outgoing, sendable
from sitl.plant import Plant, initial_state
from tests import fuzz_campaign
from tests.fuzz_strategies import SITL_MIX, SPECS, blobs, field_value
from wire.codec import FLOAT32_MAX, Codec, MavlinkMessage, decode_char_field, float32, mavlink
from wire.messages import FAULT_NAME
from wire.records import TRUTH
from wire.vehicle import load_vehicle

TALLY = fuzz_campaign.TALLIES["sitl"]
VEHICLE = load_vehicle("ropos")
PLANT = Plant.from_vehicle(VEHICLE, "bs3")
DT_US = 30_000
DT_S = DT_US * 1e-6
CURRENT = np.array([0.05, -0.08])
ACTION_BLOB, CHUNK, CHUNKS = 20, 8, 32  # 256 actions an example
SUITE_EXAMPLES = 325
KINDS = ("command",) * 180 + ("fuzz",) * 40 + ("time",) * 36
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
EDGE = 0.5 * FLOAT32_MAX


def start_state(b: bytes) -> np.ndarray:
    """At rest at the vehicle's start, mostly; else a state at float32's edge that the plant's
    next step may carry beyond it (which the SITL must refuse, not send)."""
    x = initial_state(VEHICLE)
    kind = b[0] % 8
    if kind == 5:
        x[:2] = (EDGE, -EDGE)
    elif kind == 6:
        x[3:] = (EDGE, -EDGE, 1e30)
    elif kind == 7:
        x[2:] = (1e38, 1e20, 1e20, 1e20)
    return x


@dataclass(frozen=True)
class Before:
    k: int
    x: tuple[float, ...]
    faults: int
    ignored: int
    stale: int


class SitlWorld:
    def __init__(self, x0: np.ndarray, speed: float) -> None:
        self.sim = LockstepSimulator(
            x0, DT_US, lambda k, x, f, v: PLANT.step_floats(
                k * DT_S, tuple(x), f[0], f[1], float(v[0]), float(v[1]), DT_S),
            lambda k: CURRENT, VEHICLE.limits, speed=speed)
        self.codec, self.autopilot = Codec(1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER), Codec(1, 1)
        self.now = 0.0
        self.said = 0
        self._frames(self.sim.start(self.now))

    def _before(self) -> Before:
        s = self.sim.stats
        return Before(self.sim.k, tuple(self.sim.x), s.faults, s.ignored_commands,
                      s.stale_commands)

    def message(self, msg: MavlinkMessage) -> None:
        (rx,) = self.codec.decode_datagram(self.autopilot.encode(msg))
        before = self._before()
        out = self.sim.on_message(rx, self.now)
        self._frames(out)
        self._check(rx, out, before)
        TALLY.messages += 1

    def advance(self, dt_s: float) -> None:
        self.now += dt_s
        before = self._before()
        out = self.sim.tick(self.now)
        self._frames(out)
        assert (self.sim.k, tuple(self.sim.x)) == (before.k, before.x) and not out.to_truth

    def _frames(self, out: Outgoing) -> None:
        """Every frame encodes; each ODOMETRY carries the state (float32)."""
        x = self.sim.x
        assert sendable(x), list(x)
        for msg in out.to_truth:
            self.codec.encode(msg)
        for msg in out.to_autopilot:
            frame = self.codec.encode(msg)
            if msg.get_type() == "ODOMETRY":
                (got,) = self.autopilot.decode_datagram(frame)
                assert got.time_usec == self.sim.time_usec
                assert (got.x, got.y, got.vx, got.vy, got.yawspeed) == tuple(
                    float32(v) for v in (x[0], x[1], x[3], x[4], x[5]))
        self.said += len(out.said)
        assert self.said <= 1, out.said  # an undecodable command is said once

    def _check(self, msg: MavlinkMessage, out: Outgoing, before: Before) -> None:
        sim, stats = self.sim, self.sim.stats
        same = (sim.k, tuple(sim.x)) == (before.k, before.x)
        if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
            assert same and not (out.to_autopilot or out.to_truth or out.said), msg
            return
        if not all(map(math.isfinite, msg.controls[:2])):
            assert same and stats.ignored_commands == before.ignored + 1
            assert not (out.to_autopilot or out.to_truth)
            return
        faults = [m.value for m in out.to_autopilot if m.get_type() == "NAMED_VALUE_INT"
                  and decode_char_field(m.name) == FAULT_NAME]
        stale = stats.stale_commands - before.stale
        assert sim.k - before.k in (0, 1)
        if sim.k == before.k + 1:
            (record,) = out.to_truth
            t_u, t_r = TRUTH.decode(record)["T_u_N"], TRUTH.decode(record)["T_r_Nm"]
            assert abs(t_u) <= VEHICLE.limits[0] and abs(t_r) <= VEHICLE.limits[1]
            assert faults == [] and stale == 0
        elif faults:
            assert faults == [before.k] and same and stats.faults == before.faults + 1
        elif msg.time_usec != before.k * DT_US:
            assert same and stale == 1
        elif msg.mode & ARMED:
            assert same and stale == 1, f"an armed command neither stepped nor said why: {msg}"


CONTROLS = next(s for s in SPECS[mavlink.MAVLink_hil_actuator_controls_message]
                if s.name == "controls")


def controls(blob: bytes) -> list[float]:
    """HIL_ACTUATOR_CONTROLS.controls from the dialect's pools (NaN, +-inf, float32's max,
    subnormals, ...) and randoms, or moderate ones (within and beyond full scale, 1)."""
    rng = random.Random(blob)
    if blob[3] < 128:
        return field_value(CONTROLS, blob[4], rng)  # type: ignore[return-value]
    return [rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)] + [0.0] * 14


def act(world: SitlWorld, blob: bytes) -> None:
    kind = KINDS[blob[0]]
    if kind == "time":
        world.advance(blob[1] / 255 * 0.2)
        return
    now_usec = world.sim.time_usec
    if kind == "fuzz":
        world.message(SITL_MIX.message(blob[2:], {"time_usec": (now_usec, now_usec - DT_US)}))
        return
    # a command, mostly for the step the SITL waits for, mostly armed
    other = (max(now_usec - DT_US, 0), now_usec + DT_US, 0, 2**64 - 1, now_usec + 1)
    world.message(mavlink.MAVLink_hil_actuator_controls_message(
        now_usec if blob[1] < 200 else other[blob[1] % 5], controls(blob),
        ARMED if blob[2] % 8 else 0, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP))


def fuzz_sitl(start: bytes, chunks: list[bytes]) -> None:
    world = SitlWorld(start_state(start), speed=0.0 if start[1] % 4 else 1.0)
    TALLY.examples += 1
    note(f"start {list(world.sim.x)}, speed {world.sim.speed}")
    for chunk in chunks:
        for i in range(0, len(chunk), ACTION_BLOB):
            act(world, chunk[i:i + ACTION_BLOB])


# the plant's arithmetic on a state at float32's edge overflows to inf and NaN, which numpy
# warns of; the SITL refuses such a step (SIM_FAULT), which is what is checked
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_the_sitl_takes_any_message() -> None:
    fuzz_campaign.run(
        TALLY, fuzz_sitl,
        {"start": blobs(2), "chunks": st.lists(blobs(ACTION_BLOB * CHUNK), min_size=CHUNKS,
                                               max_size=CHUNKS)},
        suite_examples=SUITE_EXAMPLES, round_examples=40, time_share=0.15)


def test_the_sitl_fuzzing_reached_its_share() -> None:
    fuzz_campaign.check_share(TALLY)
