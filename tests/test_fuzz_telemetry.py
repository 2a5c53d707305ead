"""Fuzzing the ground station's telemetry reader (issue 13): a `VehicleConnection` on in-memory
links (real frames through the ground station's codec, its listeners as the flight loop
registers them: `MissionRun.on_vehicle` and, for the truth link, `on_truth`), the run committed
into a `Recorder` writing a file, as the flight loop does, then read back.

What the vehicle sends is a mission's per-step records (QVTLM) from its arming step on, in
order mostly, else repeated, late, skipped or far ahead, and malformed: a step that is NaN,
infinite, negative, fractional or beyond 2^24, a time_usec that is not step x DT_US, fields
NaN, infinite or at float32's edge, records of QVTLM's name and random data; TRUTH records
beside them; and every message of the common dialect (STATUSTEXT, NAMED_VALUE_* with the model
constants' and DT_US's names, GPS_GLOBAL_ORIGIN, HEARTBEAT, ...) with extreme fields.

After every message: nothing escaped the connection's poll (a listener's refusal is counted by
the connection, docs/reliability.md); the steps recorded so far rise strictly and each is a
well-formed record that was sent: its step a whole number in 0 .. 2^24, its time_usec step x
the run's DT_US (the first positive one the vehicle told) and within the recording's timeline
(2^53 us). At the end the recording reads back (`read_recording`), every
series with steps that rise strictly, each a well-formed step sent, at its record's time, with a
value one of that step's records carried.
"""

from __future__ import annotations

import math
import random
import tempfile
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from hypothesis import note
from hypothesis import strategies as st

from groundstation.client import GCS_COMPONENT_ID, GCS_SYSTEM_ID, VehicleConnection
from groundstation.memory_link import InMemoryLink
from groundstation.mission_run import STEP_MAX, MissionRun
from groundstation.recording import Recorder, read_recording
from tests import fuzz_campaign
from tests.fuzz_strategies import FLOAT32_EXTREMES, VEHICLE_MIX, blobs
from wire.codec import (
    Codec,
    MavlinkMessage,
    decode_char_field,
    float32,
    mavlink,
    saturated_float32,
)
from wire.messages import DT_NAME
from wire.recording.signal_table import SIGNALS
from wire.records import FLOAT_ARRAY_LEN, MODEL_CONSTANT_NAMES, TELEMETRY, TRUTH

TALLY = fuzz_campaign.TALLIES["telemetry"]
DT_US = 30_000
START, STEPS = 5, 300  # the arming step, the mission's steps to its completion
ACTION_BLOB, CHUNK, CHUNKS = 10, 32, 20  # 640 actions an example (a recording each: long)
SUITE_EXAMPLES = 34
KINDS = ("record",) * 150 + ("truth",) * 26 + ("fuzz",) * 70 + ("commit",) * 10
SCALARS = [s for s in SIGNALS if s.record is TELEMETRY]


class TelemetryWorld:
    def __init__(self, path: Path, with_truth: bool) -> None:
        self.vehicle, self.truth_tx = Codec(1, 1), Codec(1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        self.link = InMemoryLink(Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID))
        self.truth_link = InMemoryLink(Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID))
        self.conn = VehicleConnection(link=self.link, extra_links={"truth": self.truth_link},
                                      system_id=1)
        self.run = MissionRun(with_truth)
        self.conn.on_message(self._note_sent)  # first: each message as the run will take it
        self.conn.on_message(self.run.on_vehicle)
        if with_truth:
            self.conn.on_message(self.run.on_truth, "truth")
        self.path = path
        self.recorder = Recorder(path, recording_name="fuzz", flush_every=128)
        self.step = START
        self.checked = 0  # steps recorded and checked
        self.dt_us: float | None = None  # the DT_US the vehicle announced last
        self.sent: dict[int, list[dict[str, float]]] = {}  # well-formed records, by step
        for name, value in zip(MODEL_CONSTANT_NAMES, (2.0, 3.0, 4.0, 0.5, 1.5), strict=True):
            self.send(mavlink.MAVLink_named_value_float_message(0, name.encode(), value))
        self.send(mavlink.MAVLink_named_value_int_message(0, DT_NAME.encode(), DT_US))
        self.send(mavlink.MAVLink_gps_global_origin_message(368000000, -1219000000, 0, 0))
        assert self.run.facts.known
        # what the flight loop sets when it arms (pilot.Flying.prepare and take_off)
        self.run.bounds.earliest_start, self.run.critical.watching = 0, True
        self.run.bounds.mission_steps = STEPS

    def send(self, msg: MavlinkMessage, truth: bool = False, fuzzed: bool = False) -> None:
        """One frame from the vehicle (or its SITL's truth link), then the connection polled."""
        frame = (self.truth_tx if truth else self.vehicle).encode(msg)
        (self.truth_link if truth else self.link).deliver(frame)
        self.conn.poll(0.0)
        self._check_recorded()
        if fuzzed:
            TALLY.messages += 1

    def _note_sent(self, msg: MavlinkMessage) -> None:
        """What a well-formed step is: the module's docstring (the DT_US announced so far)."""
        name = msg.get_type()
        if (name == "NAMED_VALUE_INT" and decode_char_field(msg.name) == DT_NAME
                and self.dt_us is None and msg.value > 0):
            self.dt_us = float(msg.value)  # the run's step: the first one told
        if not TELEMETRY.matches(msg):
            return
        values = TELEMETRY.decode(msg)
        step = values["step"]
        if 0 <= step < STEP_MAX and step == int(step) and values["time_usec"] <= 2**53 and (
                not self.dt_us or values["time_usec"] == round(step * self.dt_us)):
            self.sent.setdefault(int(step), []).append(values)

    def _check_recorded(self) -> None:
        """The steps recorded since the last check rise and were sent well-formed."""
        steps = self.run.recorded.steps
        new = steps[max(self.checked - 1, 0):]
        assert all(a < b for a, b in pairwise(new)), list(new)
        assert all(k in self.sent for k in new), list(new)
        assert all(k in self.sent for k in self.run.buffer.pending)
        self.checked = len(steps)

    def finish(self) -> None:
        """The last samples, the file closed and read back (finish_recording's order)."""
        self.run.commit(self.recorder, DT_US * 1e-6, final=True)
        self.recorder.close()
        self.conn.close()
        data = read_recording(self.path)
        recorded = list(self.run.recorded.steps)
        for signal in SCALARS:
            series = data.scalars.get(signal.path)
            if series is None:
                assert recorded == [], f"{signal.path} missing"
                continue
            steps = series.step.tolist()
            assert steps == sorted(set(steps)) and set(steps) <= set(self.sent), signal.path
            for k, t_ns, value in zip(steps, series.sim_time_ns.tolist(),
                                      series.values.tolist(), strict=True):
                records = self.sent[k]
                assert t_ns in [round(r["time_usec"] * 1e3) for r in records], (k, t_ns)
                assert repr(value) in [repr(float(r[signal.field])) for r in records]


def record_values(world: TelemetryWorld, blob: bytes) -> tuple[int, dict[str, float]]:
    """The next record: mostly the next step of the mission, its fields plausible; else out of
    order, or with fields broken (the module's docstring)."""
    rng = random.Random(blob)
    move = blob[1]
    step = (world.step + 1 if move < 180 else world.step if move < 200
            else world.step - 1 - move % 3 if move < 215 else world.step + 2 + move % 4
            if move < 235 else world.step + 25 + rng.randrange(10**6) if move < 245
            else max(world.step - 100, 0))
    world.step = max(world.step, step) if move < 235 else world.step
    running = step < START + STEPS
    values = {f: rng.uniform(-5, 5) for f in TELEMETRY.fields}
    values |= {"step": float(step), "mission_time_s": (step - START) * DT_US * 1e-6,
               "armed": 1.0, "mode": 3.0, "mission_seq": 1.0,
               "mission_state": float(mavlink.MISSION_STATE_ACTIVE if running
                                      else mavlink.MISSION_STATE_COMPLETE)}
    time_usec = step * DT_US
    broken = blob[2]
    if broken >= 160:  # one field (or the time) broken
        field = TELEMETRY.fields[broken % len(TELEMETRY.fields)] if broken < 250 else "time"
        bad = rng.choice((*FLOAT32_EXTREMES, 1.5, -1.0, 2.0**24, 2.0**30, 7.0))
        if field == "time":
            time_usec = rng.choice((time_usec + 1, 0, 2**64 - 1, max(time_usec - 1, 0)))
        else:
            values[field] = bad
    return time_usec, values


def act(world: TelemetryWorld, blob: bytes) -> None:
    kind = KINDS[blob[0]]
    if kind == "commit":
        world.run.commit(world.recorder, DT_US * 1e-6)
    elif kind == "fuzz":
        world.send(VEHICLE_MIX.message(blob[2:], {"time_usec": (world.step * DT_US,)}),
                   truth=blob[1] >= 240, fuzzed=True)
    elif kind == "truth":
        step = world.step - blob[1] % 3
        values = [float(step), *np.random.default_rng(blob[2]).uniform(-5, 5, 10)]
        if blob[3] >= 200:
            values[blob[3] % len(values)] = FLOAT32_EXTREMES[blob[4] % len(FLOAT32_EXTREMES)]
        record = TRUTH.message(step * DT_US, [0.0] * len(TRUTH.fields))
        record.data[: len(values)] = [saturated_float32(v) for v in values]  # any step
        world.send(record, truth=True, fuzzed=True)
    else:
        time_usec, values = record_values(world, blob)
        world.send(qvtlm(time_usec, values), fuzzed=True)


def qvtlm(time_usec: int, values: dict[str, float]) -> MavlinkMessage:
    """A QVTLM record of any values (TELEMETRY.message wants a step it can round)."""
    data = [saturated_float32(values[f]) for f in TELEMETRY.fields]
    data += [0.0] * (FLOAT_ARRAY_LEN - len(data))
    step = values["step"]
    array_id = int(step) % 65536 if math.isfinite(step) else 0
    return mavlink.MAVLink_debug_float_array_message(time_usec, TELEMETRY.name.encode(),
                                                     array_id, data)


def fuzz_telemetry(setup: bytes, chunks: list[bytes]) -> None:
    TALLY.examples += 1
    with tempfile.TemporaryDirectory() as tmp:
        world = TelemetryWorld(Path(tmp) / "fuzz.rrd", with_truth=setup[0] % 2 == 1)
        note(f"truth recorded: {world.run.buffer.with_truth}")
        for chunk in chunks:
            for i in range(0, len(chunk), ACTION_BLOB):
                act(world, chunk[i:i + ACTION_BLOB])
        world.finish()
        note(f"faults the connection contained: {world.conn.fault_counts()}")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy on a map point of 3.4e38 m
def test_the_telemetry_reader_takes_any_frame() -> None:
    fuzz_campaign.run(
        TALLY, fuzz_telemetry,
        {"setup": blobs(1), "chunks": st.lists(blobs(ACTION_BLOB * CHUNK), min_size=CHUNKS,
                                               max_size=CHUNKS)},
        suite_examples=SUITE_EXAMPLES, round_examples=20, time_share=0.15)


def test_the_telemetry_fuzzing_reached_its_share() -> None:
    fuzz_campaign.check_share(TALLY)


def test_a_recorded_value_is_the_records_float32() -> None:
    """What the checks above compare with: a record carries float32, the recording float64."""
    assert float32(0.1) != 0.1 and repr(float32(0.1)) == repr(float(np.float32(0.1)))
