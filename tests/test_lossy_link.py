"""A lossy link (tests/relay.py: 10 % of datagrams dropped, 5 % duplicated, 5 % reordered, on
each link): missions go up and come back exactly; the lockstep neither hangs nor double-steps, so
a run through two lossy links ends where the lossless run of the same scenario ends, step for
step; and the recording leaves out exactly the telemetry samples the relay lost, inventing none.
Real processes on free loopback ports; the ground station's side of the bookkeeping is also
checked without sockets, on samples lost, repeated and reordered on purpose."""

from __future__ import annotations

import math
import re
import signal
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from groundstation.client import VehicleConnection
from groundstation.mission_run import MissionRun
from groundstation.missions import trajectory_items
from groundstation.recording import Recorder, read_recording
from groundstation.session import run_mission
from tests.process_helpers import spawned, start_autopilot, start_sitl
from tests.relay import LossyRelay, lost_steps
from wire.codec import Codec, mavlink
from wire.modes import MODE_AUTO
from wire.records import TELEMETRY, TRUTH

DT_S = 0.03
MISSION_S = 5.0  # home, p_d(0), the speed, p_d(5 s): one 5 s segment of the seed's line
# the mission is complete at the first step whose mission time is within 1 ms of its end
MISSION_STEPS = math.ceil((MISSION_S - 1e-3) / DT_S)
LABELS = {"vehicle": "ropos", "trajectory": "linear", "controller": "qv"}


def is_mission_sample(sample: dict[str, float]) -> bool:
    return (sample["armed"] == 1.0 and sample["mode"] == MODE_AUTO
            and sample["mission_state"] == mavlink.MISSION_STATE_ACTIVE)


# --- missions through a lossy ground-station link ---------------------------------------------


def test_missions_go_up_and_come_back_exactly_through_a_lossy_link() -> None:
    """One autopilot, three ground stations, each behind a relay with its own seed; each uploads
    its own mission and downloads it again, item by item."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as nobody:
        nobody.bind(("127.0.0.1", 0))  # no SITL: a mission upload needs none
        no_sitl = nobody.getsockname()[1]
        missions = {3: trajectory_items("linear"), 4: trajectory_items("sine")[:18],
                    5: trajectory_items("linear")[:9]}
        conns = {seed: VehicleConnection(("127.0.0.1", 0)) for seed in missions}
        relays = {seed: LossyRelay(conns[seed].port, seed) for seed in missions}
        try:
            for relay in relays.values():
                relay.start()
            with spawned() as spawn:
                links = [a for r in relays.values()
                         for a in ("--gcs", f"udpout:127.0.0.1:{r.port}")]
                spawn("autopilot", "--sitl", f"127.0.0.1:{no_sitl}", *links)
                for seed, items in missions.items():
                    conn = conns[seed]
                    conn.wait_vehicle(ready=False)
                    conn.upload(items)
                    back = conn.download()
                    # `current` marks the current item (0) in a download
                    assert [replace(item, current=0) for item in back] == items, seed
        finally:
            for seed in missions:
                relays[seed].stop()
                conns[seed].close()
    for seed, relay in relays.items():
        both = [relay.counts(d) for d in ("up", "down")]
        # the link really was lossy, as drawn: every fate happened, and the loss both ways
        assert all(sum(getattr(c, fate) for c in both) > 0
                   for fate in ("dropped", "duplicated", "reordered")), (seed, both)
        assert all(c.dropped for c in both), (seed, both)
        assert sum(c.dropped for c in both) >= 0.05 * sum(c.received for c in both)


# --- one scenario, lossless and through two lossy links -------------------------------------


@dataclass
class Flown:
    recording: Path
    summary: dict
    truth: dict[int, list[float]]  # every TRUTH record the SITL sent, by step
    truth_records: int
    sitl_steps: int  # the SITL's own count, from its last line
    relays: tuple[LossyRelay, LossyRelay] | None


def fly(tmp: Path, name: str, seeds: tuple[int, int] | None) -> Flown:
    """The 5 s mission with the SITL at --speed 0; with `seeds`, a relay on the SITL link and one
    on the ground-station link. Truth goes straight to the ground station (not relayed)."""
    conn = VehicleConnection(("127.0.0.1", 0), {"truth": ("127.0.0.1", 0)})
    truth: list[dict[str, float]] = []
    conn.on_message(lambda m: truth.append(TRUTH.decode(m)) if TRUTH.matches(m) else None,
                    "truth")
    relays: tuple[LossyRelay, LossyRelay] | None = None
    out = tmp / f"{name}.rrd"
    try:
        with spawned() as spawn:
            sitl, sitl_port = start_sitl(spawn, "--truth", f"127.0.0.1:{conn.extra_port('truth')}")
            gcs_port = conn.port
            if seeds is not None:
                relays = (LossyRelay(sitl_port, seeds[0]),
                          LossyRelay(conn.port, seeds[1], duplicate_first_telemetry=1))
                for relay in relays:
                    relay.start()
                sitl_port, gcs_port = relays[0].port, relays[1].port
            start_autopilot(spawn, sitl_port, gcs_port, gcs_port)
            summary = run_mission(conn, trajectory_items("linear")[:4], out, LABELS,
                                  with_truth=True)
            # the station keeping after the mission: the comparison below reads the step after
            # the last mission step, so the SITL is stopped only once it has computed that step
            # (run_mission returns on the report of mission end, which may beat it)
            deadline = time.monotonic() + 60.0
            while (not any(t["step"] > MISSION_STEPS for t in truth)
                   and time.monotonic() < deadline):
                conn.poll(0.1)
            sitl.terminate()
            _, err = sitl.communicate(timeout=30)
            assert sitl.returncode == 128 + signal.SIGTERM and b"Traceback" not in err, err
            sitl_steps = int(re.search(rb"stopped at step (\d+)", err).group(1))
            deadline = time.monotonic() + 10.0
            while len(truth) < sitl_steps and time.monotonic() < deadline:
                conn.poll(0.1)  # the truth records still in the socket
    finally:
        conn.close()
        for relay in relays or ():
            relay.stop()
    by_step = {round(t["step"]): [t[f] for f in TRUTH.fields] for t in truth}
    return Flown(out, summary, by_step, len(truth), sitl_steps, relays)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Flown, Flown]]:
    tmp = tmp_path_factory.mktemp("lossy")
    yield fly(tmp, "lossless", None), fly(tmp, "lossy", (11, 12))


def test_the_lockstep_through_two_lossy_links_ends_where_the_lossless_run_ends(runs) -> None:
    lossless, lossy = runs
    assert lossy.relays is not None
    sitl_link, gcs_link = lossy.relays
    assert gcs_link.counts("up").dropped and gcs_link.counts("down").received
    assert sitl_link.counts("up").dropped and sitl_link.counts("down").dropped
    assert sitl_link.counts("down").duplicated and sitl_link.counts("up").reordered
    for run in (lossless, lossy):
        # one TRUTH per step computed: steps 0 .. K-1, each once (no double step, no step
        # skipped), K being the SITL's own count
        assert run.truth_records == run.sitl_steps == len(run.truth)
        assert sorted(run.truth) == list(range(run.sitl_steps))
        assert run.sitl_steps > MISSION_STEPS  # it flew the whole mission (no hang)
        assert run.summary["steps"] == MISSION_STEPS
    # the same plant state and force at every step both runs computed: the mission and the
    # station keeping after it, up to where one of them was disarmed
    common = min(lossless.sitl_steps, lossy.sitl_steps)
    for k in range(common):
        assert lossy.truth[k] == lossless.truth[k], k
    final = lossless.truth[MISSION_STEPS]
    assert lossy.truth[MISSION_STEPS] == final and math.hypot(final[1], final[2]) > 1.0


def test_the_recording_counts_the_samples_the_relay_lost_and_invents_none(runs) -> None:
    lossless, lossy = runs
    reference = read_recording(lossless.recording)
    recorded = read_recording(lossy.recording)
    all_steps = reference.scalars["qv/K"].step
    np.testing.assert_array_equal(all_steps, np.arange(MISSION_STEPS))
    assert reference.run_info["telemetry_lost"] == 0
    assert lossy.relays is not None
    relayed = lossy.relays[1].telemetry("up")  # autopilot -> ground station
    lost = lost_steps(relayed, is_mission_sample)
    assert lost and lost < set(range(MISSION_STEPS))  # the relay did lose some
    duplicated = sum(r.copies == 2 for r in relayed)
    assert duplicated > 0  # and repeated some, which must be recorded once
    assert recorded.run_info["telemetry_lost"] == len(lost)
    assert recorded.run_info["steps"] == MISSION_STEPS
    assert lossy.summary["telemetry_samples"] == MISSION_STEPS - len(lost)
    for path, series in recorded.scalars.items():
        # exactly the steps that got through, once each, and no other
        np.testing.assert_array_equal(series.step, sorted(set(range(MISSION_STEPS)) - lost),
                                      err_msg=path)
        # with the values of the lossless run at those steps: nothing made up
        ref = reference.scalars[path]
        np.testing.assert_array_equal(series.values, ref.values[series.step], err_msg=path)


# --- the ground station's bookkeeping, without sockets ------------------------------------------


START = 3


def sample_message(step: int, end: int) -> mavlink.MAVLink_message:
    """The autopilot's record of `step` for a mission armed at START that completes at `end`."""
    state = (mavlink.MISSION_STATE_ACTIVE if step < end else mavlink.MISSION_STATE_COMPLETE)
    values = {f: 10.0 * step + i for i, f in enumerate(TELEMETRY.fields)} | {
        "step": step, "armed": float(step >= START), "mode": MODE_AUTO,
        "mission_state": state, "mission_time_s": max(0, step - START) * DT_S}
    msg = TELEMETRY.message(step * 30_000, values)
    (decoded,) = Codec(255, 190).decode_datagram(Codec(1, 1).encode(msg))
    return decoded


@pytest.mark.parametrize(("order", "lost"), [
    # the first sample of the mission and the first complete one lost, one repeated
    ([k for k in range(0, 60) if k not in (START, 20)] + [7], {START}),
    # two samples swapped, one repeated after it was recorded, two lost in the middle
    ([*range(0, 10), 11, 10, *range(12, 15), 12, *range(17, 60)], {15, 16}),
    # the last sample of the mission lost: the end is still known, the gap given up
    ([k for k in range(0, 60) if k != 19], {19}),
])
def test_lost_repeated_and_reordered_samples(tmp_path: Path, order: list[int],
                                             lost: set[int]) -> None:
    end = 20
    run = MissionRun(with_truth=False)
    run.bounds.earliest_start = 1
    run.bounds.mission_steps = end - START  # what the plan says
    with Recorder(tmp_path / "r.rrd", recording_name="r") as rec:
        for k in order:
            run.on_vehicle(sample_message(k, end))
            run.commit(rec, DT_S)
        assert run.done  # every gap given up, REORDER_WINDOW_STEPS later
        run.commit(rec, DT_S, final=True)
    assert (run.bounds.start_step, run.bounds.end_step) == (START, end)
    assert list(run.recorded.steps) == sorted(set(range(START, end)) - lost)
    assert run.telemetry_lost == len(lost)
    steps = read_recording(tmp_path / "r.rrd").scalars["qv/K"].step
    np.testing.assert_array_equal(steps, run.recorded.steps)

