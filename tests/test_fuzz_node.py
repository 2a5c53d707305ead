"""Fuzzing the autopilot node, sans-IO (issue 13): every message of the common dialect with
extreme and random fields (tests/fuzz_strategies.py), from the ground station's links and from
the SITL's, in random states reached by real message sequences, with time advanced at random;
after every message the invariants of tests/fuzz_node_world.py hold (nothing escapes, every
frame encodes, one COMMAND_ACK per command, the mission in force changes only by a completed
upload, armed only where the rules allow).

Each example is a state to start from (`Prelude`: the SITL heard or not, a mode, a mission,
armed, a failsafe tripped, an upload or a download left half way), then a list of actions, each
a blob of ACTION_BLOB bytes: a fuzzed message (mostly), a SITL state (the next step, a repeat, a
late one, a jump; normal, not finite, diverging, at float32's edge), time advanced (the node
ticks when its deadline comes), or one of the rules that reach the states (`RULES`: modes,
arming, uploads and downloads, whole or half way, parameters, a GUIDED target, a restarted
SITL). The suite's count and its share are tests/fuzz_campaign.py's.
"""

from __future__ import annotations

import math
import random
import struct

import numpy as np
from hypothesis import note
from hypothesis import strategies as st

from groundstation.mission_client import MissionDownloader, MissionUploader
from tests import fuzz_campaign
from tests.fuzz_node_world import IDS, NodeWorld, same_items
from tests.fuzz_strategies import GCS_MIX, KNOWN_COMMANDS, PARAM_NAMES, SITL_LINK_MIX, blobs
from tests.mavlink_helpers import DT_US, MISSION, START, home, wp
from wire.codec import FLOAT32_MAX, MavlinkMessage, mavlink
from wire.modes import MODE_AUTO, MODE_GUIDED, MODE_MANUAL, MODE_NAMES, MODE_POSHOLD

_M = mavlink
TALLY = fuzz_campaign.TALLIES["node"]
ACTION_BLOB = 20
CHUNK = 8  # actions a drawn blob holds (Hypothesis's cost is per draw: fewer, longer draws)
CHUNKS = 32  # per example: 256 actions
SUITE_EXAMPLES = 500
MODES = (MODE_MANUAL, MODE_AUTO, MODE_GUIDED, MODE_POSHOLD)
SHORT_MISSION = [home(), wp(1, 0.0, 6.0), wp(2, 0.5, 6.0)]
# byte 0 of an action: its kind
KINDS = ("gcs",) * 172 + ("sitl",) * 16 + ("observe",) * 36 + ("time",) * 18 + ("rule",) * 14
SENDERS = (("gcs", 0),) * 5 + (("gcs", 1), ("other", 0), ("stranger", 1))
TICKS_S = (0.0, 0.01, 0.05, 0.1, 0.25, 0.49, 0.5, 0.51, 0.6, 1.0, 1.01, 2.0, 5.0, 5.01, 10.0,
           60.0, 121.0)


# --- SITL states -------------------------------------------------------------------------------


def sitl_state(kind: int, rng: random.Random) -> np.ndarray:
    """A state the SITL might send: mostly one near the start pose, else a broken one."""
    x = np.array([START[0] + rng.uniform(-5, 5), START[1] + rng.uniform(-5, 5),
                  rng.uniform(-math.pi, math.pi), rng.uniform(-2, 2), rng.uniform(-0.5, 0.5),
                  rng.uniform(-0.3, 0.3)])
    if kind < 180:
        return x
    i = rng.randrange(6)
    if kind < 195:
        x[i] = math.nan
    elif kind < 210:
        x[i] = rng.choice((math.inf, -math.inf))
    elif kind < 225:
        x[3 + i % 3] = rng.choice((1e4, -1e6, 3e38))  # diverging: far over every bound
    elif kind < 240:
        x[i % 2] = rng.choice((FLOAT32_MAX, -FLOAT32_MAX, 1e38))
    else:
        x = np.array(struct.unpack("<6f", rng.randbytes(24)))  # any bit patterns
    return x


def observe(world: NodeWorld, blob: bytes) -> None:
    rng = random.Random(blob)
    top = max(world.model.highest_step, 0)
    step_kind = blob[1]
    step = (top + 1 if step_kind < 160 else top if step_kind < 190
            else max(top - 1 - blob[4] % 5, 0) if step_kind < 210
            else top + 2 + blob[4] * 4 if step_kind < 230 else 0 if step_kind < 240
            else 2**40 + blob[4])
    world.observe(step, sitl_state(blob[2], rng), dt_s=blob[3] / 255 * 0.06, fuzzed=True)


# --- the rules: real sequences ------------------------------------------------------------------


def command(world: NodeWorld, cmd: int, *params: float) -> MavlinkMessage:
    p = [*params, *[0.0] * (7 - len(params))]
    replies = world.gcs(_M.MAVLink_command_long_message(1, 1, cmd, 0, *p))
    (ack,) = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    return ack


def set_mode(world: NodeWorld, mode: int, by_message: bool = False) -> None:
    if by_message:
        world.gcs(_M.MAVLink_set_mode_message(1, _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode))
    else:
        command(world, _M.MAV_CMD_DO_SET_MODE, _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)


def param_set(world: NodeWorld, name: str, value: float) -> None:
    world.gcs(_M.MAVLink_param_set_message(1, 1, name.encode(), value,
                                           _M.MAV_PARAM_TYPE_REAL32))


def gcs_heartbeat(world: NodeWorld) -> None:
    world.gcs(_M.MAVLink_heartbeat_message(_M.MAV_TYPE_GCS, _M.MAV_AUTOPILOT_INVALID, 0, 0,
                                           _M.MAV_STATE_ACTIVE, 3))


def transfer(world: NodeWorld, job: MissionUploader | MissionDownloader, who: str = "gcs",
             link: int = 0, limit: int = 60) -> None:
    """A mission transfer by the ground station's own client, for `limit` messages at most
    (fewer: left half way)."""
    pending, sent = job.start(world.now), 0
    while pending and sent < limit:
        replies = []
        for msg in pending[: limit - sent]:
            replies += world.gcs(msg, who, link)
            sent += 1
        pending = [r for reply in replies for r in job.handle(reply, world.now)]


def upload(world: NodeWorld, items: list, limit: int = 60) -> None:
    job = MissionUploader(items, 1, 1, own_ids=IDS["gcs"])
    transfer(world, job, limit=limit)
    if job.done and job.result == _M.MAV_MISSION_ACCEPTED:
        assert same_items(world.model.mission, tuple(items))


def download(world: NodeWorld, limit: int) -> None:
    transfer(world, MissionDownloader(1, 1, own_ids=IDS["gcs"]), limit=limit)
    world.model.downloading = True


def audit(world: NodeWorld) -> None:
    """The mission in force, downloaded by a ground station of its own: unchanged."""
    job = MissionDownloader(1, 1, own_ids=IDS["auditor"])
    transfer(world, job, "auditor", 1)
    assert job.done and job.error is None, job.error
    assert same_items(job.items, world.model.mission), (job.items, world.model.mission)


def target(world: NodeWorld, b: int) -> None:
    world.gcs(_M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, _M.MAV_FRAME_LOCAL_NED, 0b110111111000, -0.7 + b % 7, 6.0 - b % 5, 0,
        0, 0, 0, 0, 0, 0, 0, 0))


def reposition(world: NodeWorld, b: int) -> None:
    world.gcs(_M.MAVLink_command_int_message(
        1, 1, _M.MAV_FRAME_GLOBAL_INT, _M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
        368000000 + b * 10, -1219000000, 0))


PARAMS = (("FS_GCS_ENABLE", 0.0), ("FS_GCS_ENABLE", 1.0), ("FS_GCS_ENABLE", 2.0),
          ("FS_GCS_TMO", 1.0), ("FS_GCS_TMO", 5.0), ("FS_SITL_TMO", 0.5), ("FS_SITL_TMO", 60.0),
          ("MIS_DIST_1WP", 0.0), ("MIS_DIST_1WP", 1000.0), ("SYSID_MYGCS", 254.0),
          ("SYSID_MYGCS", 255.0), ("WP_SPEED", 1.0), ("WP_SPEED", 0.5))
RULES = (
    lambda w, b: set_mode(w, MODES[b % 4], by_message=b >= 128),
    lambda w, b: command(w, _M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
    lambda w, b: command(w, _M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0),
    lambda w, b: upload(w, MISSION if b % 2 else SHORT_MISSION),
    lambda w, b: upload(w, MISSION, limit=1 + b % 4),  # left half way
    lambda w, b: download(w, 1 + b % 3),  # left half way
    lambda w, b: gcs_heartbeat(w),
    lambda w, b: param_set(w, *PARAMS[b % len(PARAMS)]),
    lambda w, b: command(w, _M.MAV_CMD_MISSION_START),
    lambda w, b: audit(w),
    target,
    lambda w, b: w.announce(),  # a SITL restarted
    lambda w, b: w.gcs(_M.MAVLink_manual_control_message(1, 4 * b - 500, 0, 500, 500 - 4 * b,
                                                         0)),
    reposition,
)


# --- one example --------------------------------------------------------------------------------


def act(world: NodeWorld, blob: bytes) -> None:
    kind = KINDS[blob[0]]
    if kind == "gcs":
        who, link = SENDERS[blob[1] % len(SENDERS)]
        world.gcs(GCS_MIX.message(blob[2:]), who, link, fuzzed=True)
    elif kind == "sitl":
        top, dt_us = max(world.model.highest_step, 0), world.intake.dt_us or DT_US
        world.sitl(SITL_LINK_MIX.message(blob[2:], {"time_usec": ((top + 1) * dt_us,
                                                                  top * dt_us)}), fuzzed=True)
    elif kind == "observe":
        observe(world, blob)
    elif kind == "time":
        world.advance(TICKS_S[blob[1] % len(TICKS_S)] if blob[2] < 200 else blob[1] / 40)
    else:
        RULES[blob[1] % len(RULES)](world, blob[2])


def set_up(world: NodeWorld, p: bytes) -> str:
    """A state reached by real messages, chosen by the 8 bytes `p`; what it is, in words."""
    said = []
    if p[6] % 2:
        param_set(world, "FS_SITL_TMO", 60.0)  # the SITL's silence is no loss here
    if p[0] < 224:
        world.announce()
        for k in range(2):
            world.observe(k, np.array([*START, 0.0, 0.0, 0.0]))
        said.append("SITL heard")
    if p[2] % 2:
        upload(world, MISSION)
        said.append("mission")
    mode = MODES[p[1] % 4]
    set_mode(world, mode)
    said.append(MODE_NAMES[mode])
    if p[3] % 3:
        command(world, _M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        said.append("arm")
    failsafe = p[4] % 5
    if failsafe == 1:
        world.advance(world.node.params["FS_SITL_TMO"] + 0.05)
    elif failsafe in (2, 3):
        param_set(world, "FS_GCS_ENABLE", failsafe - 1)
        param_set(world, "FS_GCS_TMO", 1.0)
        gcs_heartbeat(world)
        for k in range(2, 6):  # the SITL still speaking (FS_SITL_TMO is 0.5 s at least)
            world.observe(k, np.array([*START, 0.0, 0.0, 0.0]), dt_s=0.3)
    elif failsafe == 4:
        world.observe(2, np.array([math.nan, *START[1:], 0.0, 0.0, 0.0]))
    said.append(("", "SITL lost", "GCS lost, hold", "GCS lost, stop", "NaN state")[failsafe])
    if p[5] % 4 in (1, 3):
        upload(world, SHORT_MISSION, limit=2)
        said.append("mid-upload")
    if p[5] % 4 in (2, 3):
        download(world, 2)
        said.append("mid-download")
    return ", ".join(filter(None, said))


def fuzz_node(prelude: bytes, chunks: list[bytes]) -> None:
    world = NodeWorld(TALLY)
    TALLY.examples += 1
    try:
        note(f"from: {set_up(world, prelude)}")
        for chunk in chunks:
            for i in range(0, len(chunk), ACTION_BLOB):
                act(world, chunk[i:i + ACTION_BLOB])
        audit(world)
    except BaseException:
        note("the last events:\n" + "\n".join(f"  {when}: {what}" for when, what in world.log))
        raise


def test_the_node_takes_any_message_in_any_state() -> None:
    fuzz_campaign.run(
        TALLY, fuzz_node,
        {"prelude": blobs(8), "chunks": st.lists(blobs(ACTION_BLOB * CHUNK), min_size=CHUNKS,
                                                 max_size=CHUNKS)},
        suite_examples=SUITE_EXAMPLES, round_examples=40, time_share=0.7)


def test_the_fuzzing_knows_the_nodes_commands_and_parameters() -> None:
    world = NodeWorld(TALLY)
    assert set(KNOWN_COMMANDS) == set(world.node.commands._registry)
    assert set(PARAM_NAMES) == set(world.node.params.values())


def test_the_node_fuzzing_reached_its_share_and_every_state() -> None:
    fuzz_campaign.check_share(TALLY)
    states = " | ".join(sorted(TALLY.states))
    for mode in MODE_NAMES.values():
        for armed in (" armed", " disarmed"):
            assert mode + armed in states, f"never {mode}{armed}: {states}"
    for state in ("mid-upload", "mid-download", "after a failsafe", "no SITL data"):
        assert state in states, f"never {state}: {states}"
