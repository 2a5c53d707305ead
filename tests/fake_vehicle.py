"""A vehicle for the ground station's flight loop without sockets or processes: it answers
through `groundstation.memory_link.InMemoryLink`s with real MAVLink frames (the project's
codec), and flies a mission whose every number the test chose.

It answers what the ground station asks before a flight (the GPS origin and the model
constants (again with each of the ground station's HEARTBEATs, as the autopilot's come at
1 Hz), WP_SPEED, the telemetry interval, the mission upload, AUTO, arming) and, once armed,
sends the per-step records `sample(step)` of its mission, from `start` to `start + steps`
(the first step reporting the mission complete), and the truth records beside them.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence

from groundstation.client import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from groundstation.memory_link import InMemoryLink
from wire.codec import Codec, MavlinkMessage, decode_char_field, mavlink
from wire.messages import DT_NAME
from wire.modes import MODE_AUTO, MODE_MANUAL
from wire.records import TELEMETRY, TRUTH

Values = Callable[[int], Mapping[str, float]]


class FakeVehicle:
    def __init__(self, *, system_id: int, constants: Mapping[str, float], dt_us: int,
                 origin_deg: tuple[float, float], start: int, steps: int, values: Values,
                 truth: Values | None = None, lost: Collection[int] = (),
                 texts: Mapping[int, str] = {},
                 after: Mapping[int, Sequence[MavlinkMessage]] = {},
                 truth_after: Mapping[int, Sequence[MavlinkMessage]] = {}) -> None:
        """`after`, `truth_after`: more frames sent after step k's record, on the vehicle's
        link and on the truth link (a test's bad frames)."""
        self.codec = Codec(system_id, 1)
        self.truth_codec = Codec(system_id, 2)
        self.link = InMemoryLink(Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID), self._on_datagram)
        self.truth_link = InMemoryLink(Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID))
        self.constants, self.dt_us, self.origin_deg = constants, dt_us, origin_deg
        self.start, self.steps, self.values, self.truth = start, steps, values, truth
        self.lost, self.texts = set(lost), dict(texts)
        self.after, self.truth_after = dict(after), dict(truth_after)
        self.armed, self.mode = False, 0
        self.items: dict[int, MavlinkMessage] = {}
        self.count = 0
        self.arm_commands: list[bool] = []
        self._say(self._heartbeat())

    # -- what it sends ---------------------------------------------------------------------

    def _say(self, msg: MavlinkMessage) -> None:
        self.link.deliver(self.codec.encode(msg))

    def _heartbeat(self) -> MavlinkMessage:
        armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC,
            armed | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.mode,
            mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY, 3)

    def sample(self, step: int) -> dict[str, float]:
        """The record of `step`: the test's values, and where the mission is."""
        flying = self.start <= step
        state = (mavlink.MISSION_STATE_COMPLETE if step >= self.start + self.steps
                 else mavlink.MISSION_STATE_ACTIVE)
        return {**self.values(step), "step": float(step), "armed": float(flying),
                "mode": float(MODE_AUTO), "mission_state": float(state),
                "mission_time_s": max(0, step - self.start) * self.dt_us * 1e-6}

    def _say_constants(self) -> None:
        for name, value in self.constants.items():
            self._say(mavlink.MAVLink_named_value_float_message(0, name.encode(), value))
        self._say(mavlink.MAVLink_named_value_int_message(0, DT_NAME.encode(), self.dt_us))

    def _fly(self, steps: range) -> None:
        for step in steps:
            if step not in self.lost:
                self._say(TELEMETRY.message(step * self.dt_us, self.sample(step)))
                if self.truth is not None:
                    self.truth_link.deliver(self.truth_codec.encode(
                        TRUTH.message(step * self.dt_us, {**self.truth(step), "step": step})))
            for msg in self.after.get(step, ()):
                self._say(msg)
            for msg in self.truth_after.get(step, ()):
                self.truth_link.deliver(self.truth_codec.encode(msg))
            if step in self.texts:  # after the step's record: said at its time
                self._say(mavlink.MAVLink_statustext_message(
                    mavlink.MAV_SEVERITY_INFO, self.texts[step].encode()))

    # -- what it answers -------------------------------------------------------------------

    def _on_datagram(self, datagram: bytes) -> None:
        for msg in self.codec.decode_datagram(datagram):
            self._answer(msg)

    def _ack(self, command: int) -> None:
        self._say(mavlink.MAVLink_command_ack_message(command, mavlink.MAV_RESULT_ACCEPTED))

    def _answer(self, msg: MavlinkMessage) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":  # the ground station's, at 1 Hz: ours, as the autopilot's
            self._say(self._heartbeat())
            self._say_constants()
        elif kind == "COMMAND_LONG":
            self._ack(msg.command)
            self._on_command(msg)
        elif kind == "PARAM_REQUEST_READ":
            name = decode_char_field(msg.param_id)
            self._say(mavlink.MAVLink_param_value_message(
                name.encode(), 1.0 if name == "WP_SPEED" else 0.0,
                mavlink.MAV_PARAM_TYPE_REAL32, 1, 0))
        elif kind == "MISSION_COUNT":
            self.count, self.items = msg.count, {}
            self._request_item(0)
        elif kind == "MISSION_ITEM_INT":
            self.items[msg.seq] = msg
            if len(self.items) < self.count:
                self._request_item(len(self.items))
            else:
                self._say(mavlink.MAVLink_mission_ack_message(
                    GCS_SYSTEM_ID, GCS_COMPONENT_ID, mavlink.MAV_MISSION_ACCEPTED,
                    mavlink.MAV_MISSION_TYPE_MISSION))

    def _request_item(self, seq: int) -> None:
        self._say(mavlink.MAVLink_mission_request_int_message(
            GCS_SYSTEM_ID, GCS_COMPONENT_ID, seq, mavlink.MAV_MISSION_TYPE_MISSION))

    def _on_command(self, msg: MavlinkMessage) -> None:
        if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            lat, lon = self.origin_deg
            self._say(mavlink.MAVLink_gps_global_origin_message(
                round(lat * 1e7), round(lon * 1e7), 0))
        elif msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._fly(range(0, self.start))  # disarmed, before the ground station's mission
        elif msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.mode = round(msg.param2)
        elif msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1.0
            self.arm_commands.append(self.armed)
            self._say(self._heartbeat())
            if self.armed:  # the mission, and a few steps of the complete one after it
                self._fly(range(self.start, self.start + self.steps + 3))


class WatchedVehicle(FakeVehicle):
    """A vehicle another ground station flies, for an observer (`groundstation record`): it
    says its constants unasked (and again with each command's answer), keeps every message it
    is sent (`received`) and, once asked for its per-step records, flies by itself: it rests
    disarmed on step `start` (that record repeated), arms there in MANUAL, goes AUTO at
    `auto`, and its first disarmed record is step `start + steps` (then repeated, with other
    values). The flight's second half goes out once the observer has read the stored
    `mission` (its MISSION_ACK), as a real flight goes on while the observer downloads."""

    def __init__(self, *, auto: int, mission: Sequence[MavlinkMessage] = (),
                 repeat_tau_u_N: float = -1.0, arms: bool = True,
                 recomputed_tau_u_N: float | None = None, disarms: bool = True,
                 **kwargs: object) -> None:
        """`arms` False: it rests on step `start` for good (nobody arms it); `disarms` False:
        its steps stop after `start + steps - 1`, armed (its SITL stopped, no disarm).
        `recomputed_tau_u_N`: the disarm comes as the SITL sends the last armed step's state
        again, so that step's record is made again, disarmed, with this force (the SITL, which
        had that step's armed command, is then on the next step)."""
        self.received: list[MavlinkMessage] = []
        self.auto, self.mission, self.repeat_tau_u_N = auto, list(mission), repeat_tau_u_N
        self.arms, self.recomputed_tau_u_N, self.disarms = arms, recomputed_tau_u_N, disarms
        self.flying = False
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self._say_constants()

    @property
    def end(self) -> int:
        return self.start + self.steps  # the first disarmed step

    def sample(self, step: int) -> dict[str, float]:
        armed = self.start <= step < self.end
        mode = MODE_AUTO if self.auto <= step < self.end else MODE_MANUAL
        return {**self.values(step), "step": float(step), "armed": float(armed),
                "mode": float(mode), "mission_state": float(mavlink.MISSION_STATE_ACTIVE),
                "mission_time_s": max(0, step - self.auto) * self.dt_us * 1e-6}

    def _rest(self, step: int, times: int, tau_u_N: float | None = None) -> None:
        """Disarmed on `step`: its record again (as a paused SITL's resends make it)."""
        values = self.sample(step) | {"armed": 0.0, "mode": float(MODE_MANUAL)} | (
            {} if tau_u_N is None else {"tau_u_N": tau_u_N})
        for _ in range(times):
            self._say(TELEMETRY.message(step * self.dt_us, values))

    def _answer(self, msg: MavlinkMessage) -> None:
        self.received.append(msg)
        kind = msg.get_type()
        if kind == "MISSION_REQUEST_LIST":
            self._say(mavlink.MAVLink_mission_count_message(
                GCS_SYSTEM_ID, GCS_COMPONENT_ID, len(self.mission),
                mavlink.MAV_MISSION_TYPE_MISSION))
        elif kind == "MISSION_REQUEST_INT":
            self._say(self.mission[msg.seq])
        elif kind == "MISSION_ACK" and self.flying:
            self._second_half()
        else:
            super()._answer(msg)

    def _on_command(self, msg: MavlinkMessage) -> None:
        if msg.command != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            super()._on_command(msg)
            self._say_constants()  # no HEARTBEAT to answer: as its 1 Hz stream comes round
            return
        self._rest(self.start, 3)
        if not self.arms:
            return
        self.armed, self.mode, self.flying = True, MODE_MANUAL, True
        self._say(self._heartbeat())
        self._fly(range(self.start, self.auto + 5))
        self.mode = MODE_AUTO
        self._say(self._heartbeat())

    def _second_half(self) -> None:
        self.flying = False
        self._fly(range(self.auto + 5, self.end + (self.recomputed_tau_u_N is None
                                                   and self.disarms)))
        if not self.disarms:
            return
        self.armed, self.mode = False, MODE_MANUAL
        self._say(self._heartbeat())
        if self.recomputed_tau_u_N is not None:
            self._rest(self.end - 1, 1, self.recomputed_tau_u_N)
        self._rest(self.end, 2, self.repeat_tau_u_N)
