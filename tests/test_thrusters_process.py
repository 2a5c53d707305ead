"""SIM_THR_EFF_U set through the autopilot changes what the real SITL's plant gets.

The real processes (`python -m sitl --speed 0 --truth ...`, `python -m autopilot`) and the
project's MAVLink client as the ground station, which talks to the autopilot only. Armed in
MANUAL with the surge stick at 500 (half of full scale: 2500 N on ROPOS), no yaw stick and no
current, the plant is u' = (T_u - d11 u) / m11 (sway and yaw stay at rest: seed eq. 3 with
v = r = 0), whose steady state is u = T_u / d11 with time constant m11 / d11 = 9.17 s.
Expected, from that alone: every truth record before the step the SITL names carries T_u =
2500 N, every one from it on 1250 N; the surge speed, 2000 steps (60 s, 6.5 time constants)
after each, within 0.2 % (e^-6.5 = 0.15 %) of 2500 / 725 and 1250 / 725 m/s.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable

from groundstation.client import VehicleConnection
from tests.process_helpers import spawned, start_autopilot, start_sitl
from wire.codec import decode_char_field, mavlink
from wire.records import TRUTH
from wire.vehicle import load_vehicle

MANUAL = 19  # ArduSub's custom_mode number
ROPOS = load_vehicle("ropos")
STICK = 500  # of 1000: half of full scale
SETTLE_STEPS = 2000  # 60 s at dt 0.03 s: 6.5 surge time constants m11 / d11
# at --speed 0 a step takes well under 5 ms of wall time even on the loaded machine
# (docs/performance.md measures about 0.3 ms); 2 x 2000 steps then need at most 20 s
RUN_TIMEOUT_S = 60.0
STICK_PERIOD_S = 0.2  # sticks hold for MANUAL_TIMEOUT_S = 1 s of wall time: resent well before


def test_thrust_efficiency_set_over_mavlink_halves_the_surge_force_and_speed() -> None:
    conn = VehicleConnection(("127.0.0.1", 0), extra_sockets={"truth": ("127.0.0.1", 0)})
    truth: dict[int, dict[str, float]] = {}
    sim_values: dict[str, float] = {}

    def on_truth(msg) -> None:
        if TRUTH.matches(msg):
            row = TRUTH.decode(msg)
            truth[round(row["step"])] = row

    def on_vehicle(msg) -> None:
        if msg.get_type() == "PARAM_VALUE":
            name = decode_char_field(msg.param_id)
            if name.startswith("SIM_"):
                sim_values[name] = msg.param_value

    conn.on_message(on_truth, "truth")
    conn.on_message(on_vehicle)
    with spawned() as spawn:
        try:
            _, port = start_sitl(spawn, "--truth", f"127.0.0.1:{conn.extra_port('truth')}",
                                 "--current", "0,0")
            start_autopilot(spawn, port, conn.port)
            conn.wait_vehicle()  # ready: the SITL has spoken, a set reaches it
            assert conn.read_param("SIM_THR_EFF_U") == 1.0
            conn.set_mode(MANUAL)
            conn.arm(True)
            _drive(conn, lambda: any(r["T_u_N"] > 0 for r in truth.values()), "a surge force")
            first = min(k for k, r in truth.items() if r["T_u_N"] > 0)
            _drive(conn, lambda: max(truth) >= first + SETTLE_STEPS, "the first steady state")
            # sent, not awaited: the sticks go on while the SITL confirms
            conn.send(mavlink.MAVLink_param_set_message(
                1, 1, b"SIM_THR_EFF_U", 0.5, mavlink.MAV_PARAM_TYPE_REAL32))

            def said() -> list[str]:
                return [t for t in conn.statustexts if t.startswith("SITL: SIM_THR_EFF_U")]

            _drive(conn, lambda: sim_values.get("SIM_THR_EFF_U") == 0.5 and bool(said()),
                   "the SITL's PARAM_VALUE and text")
            (text,) = said()
            match = re.fullmatch(r"SITL: SIM_THR_EFF_U = 0\.5 from step (\d+)", text)
            assert match, text
            changed = int(match.group(1))
            _drive(conn, lambda: max(truth) >= changed + SETTLE_STEPS, "the second steady state")
        finally:
            conn.close()
    full = STICK / 1000 * ROPOS.max_surge_force_N
    assert {truth[k]["T_u_N"] for k in range(first, changed)} == {full}
    assert {truth[k]["T_u_N"] for k in range(changed, changed + SETTLE_STEPS)} == {full / 2}
    for step, force in ((changed - 1, full), (changed + SETTLE_STEPS, full / 2)):
        assert math.isclose(truth[step]["u_r_m_s"], force / ROPOS.d11, rel_tol=2e-3)
    assert all(truth[k]["r_rad_s"] == 0.0 for k in range(first, changed + SETTLE_STEPS))


def _drive(conn: VehicleConnection, done: Callable[[], bool], what: str) -> None:
    """Hold the sticks (resent every STICK_PERIOD_S) until `done()`, within RUN_TIMEOUT_S."""
    sticks = mavlink.MAVLink_manual_control_message(1, STICK, 0, 500, 0, 0)
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while not done():
        assert time.monotonic() < deadline, f"timed out after {RUN_TIMEOUT_S} s waiting for {what}"
        conn.send(sticks)
        conn.poll(STICK_PERIOD_S)
