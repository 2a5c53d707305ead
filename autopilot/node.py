"""The autopilot node: SITL observations and ground-station messages in, actuator commands,
telemetry and protocol replies out, without sockets (the UDP shell is `autopilot.__main__`).

It dispatches and runs the control step. Modes, arming and the failsafes' actions are the
commander's (`autopilot.commander`); what a mission or a target may be, the acceptance policy's
(`autopilot.mission_acceptance`); missions run in the mission engine (`autopilot.mission_engine`);
what goes out unasked is timed by `autopilot.streams` and built by `autopilot.message_builders`
from the node's `VehicleStatus`; GUIDED targets are converted by `autopilot.guided`; the
protocols are `autopilot.mavlink`'s. The lockstep's bookkeeping and the SITL-loss failsafe's clock
are `autopilot.lockstep_follow`'s. Frames: NED; hand point l ahead of O.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from autopilot.commander import Commander, Effects, Situation
from autopilot.controller import TrackingController
from autopilot.gcs_watch import GcsWatch
from autopilot.lockstep_follow import Answer, SitlWatch, Step, classify, unwrapped
from autopilot.mavlink.commands import CommandHandler, CommandRejected, set_mission_current_callback
from autopilot.mavlink.mission_server import MissionServer
from autopilot.mavlink.params import ParamRejected, ParamServer, ParamStore
from autopilot.message_builders import heartbeat, statustext_message
from autopilot.mission_acceptance import accept_mission, plan_for, speed_problem
from autopilot.mission_engine import Event
from autopilot.numeric_guard import NOT_FINITE, force_trouble, speed_bounds, state_trouble
from autopilot.outbox import Outbox
from autopilot.param_table import controller_from_params, param_specs
from autopilot.step_record import telemetry_message
from autopilot.sticks import Sticks
from autopilot.streams import SITL_READY, Streams
from autopilot.tracking import IntegralState, hand_point, output_of
from autopilot.vehicle_status import VehicleStatus
from wire.codec import MavlinkMessage, mavlink
from wire.errors import MissionRejected
from wire.geo import GeoOrigin
from wire.links import RxCounters
from wire.messages import Observation, actuator_message
from wire.mission_items import MissionItem
from wire.modes import LAW_NAMES, MODE_AUTO, MODE_GUIDED, MODE_MANUAL, MODE_POSHOLD
from wire.planner import MissionPlan, Reference
from wire.vehicle import Vehicle, VehicleFile

__all__ = ["COMPONENT_ID", "SYSTEM_ID", "AutopilotNode", "Outbox"]

SYSTEM_ID = 1  # the default; `--instance N` makes it N + 1 (AutopilotNode's system_id)
COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
_M = mavlink


@dataclass(frozen=True)
class _Endpoint:
    """A protocol endpoint, and the (request, reply) types its protocol sends to every link."""

    handle: Callable[[MavlinkMessage, float, int], list[MavlinkMessage]]
    to_every_link: frozenset[tuple[str, str]] = frozenset()


class AutopilotNode:
    def __init__(
        self, file: VehicleFile, law: str = "qv", *, model: Vehicle | None = None,
        eq42_factor: bool = True, anti_windup: bool = True, origin: GeoOrigin | None = None,
        dt_us: int = 30_000, api_links: Iterable[int] = (), system_id: int = SYSTEM_ID,
    ) -> None:
        """`model`: the controller's own, if not the file's; `api_links` get QVTLM at once;
        `system_id`: this vehicle's MAVLink system id, the one its protocols answer to."""
        self.system_id = system_id
        self._for_us = (0, system_id)  # target_system of a message for this vehicle
        if law not in LAW_NAMES:
            raise ValueError(f"unknown controller {law!r}: choose one of {LAW_NAMES}")
        self.model = file.model if model is None else model
        self.origin = GeoOrigin() if origin is None else origin
        self.dt_us = dt_us
        # HIL_ACTUATOR_CONTROLS carries f / the file's full scale (LIM_* saturate below it)
        self.full_scale = self.model.limits
        self.params = ParamStore(param_specs(law, file, model=self.model,
                                             eq42_factor=eq42_factor, anti_windup=anti_windup))
        self.controller: TrackingController = controller_from_params(self.params.values(),
                                                                     self.model)
        self.streams = Streams(api_links)
        self._speed_bounds = tuple(speed_bounds(self.model, self.full_scale).tolist())
        self.commander = Commander(
            Effects(say=self._say, restart_control=self._restart_control, report=self._report,
                    hurry_status=lambda: self.streams.send_soon(SITL_READY)),
            params=self.params, origin=self.origin,
            speed_bounds=self._speed_bounds)
        self._wire_protocols(system_id)
        self.sticks = Sticks()
        self.state = IntegralState()
        self.last_obs: Observation | None = None
        self._answer: Answer | None = None
        self._psi_unwrapped: float | None = None
        self._offered: MissionPlan | None = None  # the plan of an upload being accepted
        self._pending = Outbox()  # produced by callbacks, flushed with the current reply
        self.steps_computed = 0
        self.sitl = SitlWatch()
        self.rx = RxCounters()  # the links' receive counters, kept current by the UDP shell
        self.gcs = GcsWatch()
        # True: a step's per-step record is built after its command has gone (`take_records`),
        # so that building it does not delay the lockstep
        self.defer_records = False
        self._records: list[Callable[[], MavlinkMessage]] = []

    def _wire_protocols(self, system_id: int) -> None:
        """The protocol endpoints, and which messages and commands go to whom."""
        cmd = self.commander
        self.param_server = ParamServer(self.params, self._on_param_change, system_id=system_id,
                                        component_id=COMPONENT_ID)
        self.mission_server = MissionServer(
            system_id, COMPONENT_ID, validate=self._check_mission,
            on_mission_changed=self._take_mission, on_set_current=self._on_set_current,
            status=self.status)
        self.commands = CommandHandler(system_id, COMPONENT_ID, {
            _M.MAV_CMD_COMPONENT_ARM_DISARM: lambda p: cmd.arm(p, self._situation()),
            _M.MAV_CMD_DO_SET_MODE: lambda p: cmd.set_mode_command(p, self._situation()),
            _M.MAV_CMD_MISSION_START: lambda p: cmd.mission_start(p, self._situation()),
            _M.MAV_CMD_DO_SET_MISSION_CURRENT: set_mission_current_callback(self.mission_server),
            _M.MAV_CMD_DO_REPOSITION: lambda p: cmd.reposition(p, self._situation()),
            **self.streams.commands(self.status),
        })
        self._endpoints = (
            _Endpoint(lambda msg, now_s, link: self.mission_server.handle(msg, now_s)),
            # the parameter protocol: every ground station learns the value a PARAM_SET leaves
            _Endpoint(lambda msg, now_s, link: self.param_server.handle(msg, now_s),
                      frozenset({("PARAM_SET", "PARAM_VALUE")})),
            _Endpoint(lambda msg, now_s, link: self.commands.handle(msg, now_s, link=link)),
        )
        # messages with no protocol of their own, each for this vehicle only
        self._on_message: dict[str, Callable[[MavlinkMessage, float], None]] = {
            "SET_MODE": lambda msg, now_s: cmd.set_mode(msg.custom_mode, self._situation())
            if msg.target_system in self._for_us else None,
            "MANUAL_CONTROL": lambda msg, now_s: self.sticks.on_message(msg, now_s)
            if msg.target in self._for_us else None,
            "SET_POSITION_TARGET_LOCAL_NED": lambda msg, now_s: cmd.position_target(
                msg, self._situation()) if msg.target_system in self._for_us else None,
        }

    def set_dt_us(self, dt_us: int) -> None:
        """The SITL's step (it announces it): a new step is a new simulation."""
        if dt_us <= 0:
            raise ValueError(f"step must be positive, got {dt_us} us")
        if dt_us != self.dt_us:
            self.dt_us = dt_us
            self._restart_control()
            self.commander.mission = None

    # --- incoming ----------------------------------------------------------------------------

    def on_sitl(self, obs: Observation, now_s: float) -> Outbox:
        last = self._answer
        seen = classify(last, obs.step, self.commander.armed)
        if seen is Step.REPEAT:
            return Outbox(to_sitl=[last.actuator])  # its answer was lost: the same command again
        if seen is Step.LATE:
            return Outbox()
        if seen is Step.NEXT:
            self.state = last.next_state
        elif seen is Step.JUMP:  # a restarted SITL: as if lost and back, it waits for an arm
            self._restart_control()
            self._psi_unwrapped = None
            self.commander.on_sitl_jump(obs.step)
        if self.last_obs is None or self.sitl.lost:
            self.streams.send_soon(SITL_READY)  # STANDBY now: say so without waiting
        if self.sitl.heard(now_s):
            self._say(_M.MAV_SEVERITY_NOTICE, f"SITL back at step {obs.step}: arm to move")
        trouble = state_trouble(obs.eta, obs.nu_r, self._speed_bounds)
        if trouble is not None:
            self.commander.numerical_fault(f"{trouble} at step {obs.step}")
            if trouble == NOT_FINITE:
                # nothing to compute or show: a disarmed answer, and the last state stands
                out = Outbox(to_sitl=[actuator_message(obs.time_usec, np.zeros(2), False)])
                out.extend(self._take_pending())
                return out
        self.last_obs = obs
        self._psi_unwrapped = unwrapped(self._psi_unwrapped, obs.eta[2])
        out = self._control(obs, now_s)
        out.extend(self._take_pending())
        return out

    def on_gcs_from(self, link: int, msg: MavlinkMessage, now_s: float) -> Outbox:
        """A message from ground-station link `link`."""
        out = Outbox()
        msg_type = msg.get_type()
        if msg_type == "HEARTBEAT" and msg.type == _M.MAV_TYPE_GCS:
            silent_s = self.gcs.heard(now_s)
            if silent_s is not None:
                self.commander.on_gcs_back(silent_s)
        on_message = self._on_message.get(msg_type)
        try:
            if on_message is not None:
                on_message(msg, now_s)
            else:
                for endpoint in self._endpoints:
                    for reply in endpoint.handle(msg, now_s, link):
                        if (msg_type, reply.get_type()) in endpoint.to_every_link:
                            out.broadcast.append(reply)
                        else:
                            out.to_link.append((link, reply))
        except CommandRejected as exc:  # from SET_MODE, which has no ACK of its own
            out.to_link += [(link, m) for m in statustext_message(_M.MAV_SEVERITY_WARNING,
                                                                  exc.reason)]
        out.extend(self._take_pending())
        return out

    def tick(self, now_s: float) -> Outbox:
        silent_s = self.sitl.check(now_s, self.params["FS_SITL_TMO"])
        if silent_s is not None:
            self.commander.on_sitl_lost(silent_s)
        gcs_silent_s = self.gcs.check(now_s, self.params["FS_GCS_TMO"])
        if gcs_silent_s is not None:
            self.commander.on_gcs_lost(gcs_silent_s, self._situation())
        out = Outbox(broadcast=self.mission_server.tick(now_s))
        out.extend(self.streams.tick(now_s, self.status))
        out.extend(self._take_pending())
        return out

    def next_deadline(self) -> float:
        """When `tick` next has something to do (the I/O loop need not call it before)."""
        return min(self.streams.next_deadline(), self.mission_server.next_deadline(),
                   self.sitl.deadline_s(self.params["FS_SITL_TMO"]),
                   self.gcs.deadline_s(self.params["FS_GCS_TMO"]))

    def on_sitl_fault(self, step: int) -> Outbox:
        """The SITL could not integrate `step` (SIM_FAULT): it kept its state; so do we."""
        self.commander.numerical_fault(f"SITL could not integrate step {step} (state not finite)")
        return self._take_pending()

    def telemetry_targets(self, msg: MavlinkMessage) -> list[int]:
        """The links a per-step record goes to (its field 0 is its step)."""
        return self.streams.telemetry_targets(round(msg.data[0]), self.dt_us)

    def heartbeat(self) -> MavlinkMessage:
        return heartbeat(self.status())

    # --- control -----------------------------------------------------------------------------

    def _control(self, obs: Observation, now_s: float) -> Outbox:
        ctrl, cmd = self.controller, self.commander
        ref = self._reference(obs)
        f, control, next_state = np.zeros(2), None, self.state
        if cmd.armed and cmd.mode == MODE_MANUAL:
            f = np.clip(self.sticks.at(now_s) * self.full_scale, -ctrl.cfg.limits,
                        ctrl.cfg.limits)
        elif cmd.armed and ref is not None:
            # the law on plain floats; its arrays (ControlOutput) only for the per-step record
            result = ctrl.step_result(obs.eta, obs.nu_r, ref, self.state, self.dt_us * 1e-6)
            f, control = np.array(result.f), (ref, result)
            next_state = IntegralState(np.array(result.E_next))
            trouble = force_trouble(result.f)
            if trouble is not None:
                cmd.numerical_fault(f"{trouble} at step {obs.step}")
                f, control, next_state = np.zeros(2), None, self.state
        actuator = actuator_message(obs.time_usec, f / self.full_scale, cmd.armed)
        self._answer = Answer(obs.step, cmd.armed, actuator, next_state)
        if cmd.armed:
            cmd.last_armed_step = obs.step
        self.steps_computed += 1
        missions = self.mission_server
        status = {
            "mission_time_s": 0.0 if cmd.mission is None else cmd.mission.time_s(obs.step),
            "mission_seq": missions.current_seq, "mission_state": missions.mission_state(),
            "law": LAW_NAMES.index(ctrl.law), "mode": cmd.mode, "armed": cmd.armed}
        psi_unwrapped = self._psi_unwrapped

        def record() -> MavlinkMessage:
            ran = None if control is None else (control[0], output_of(control[1])[0])
            return telemetry_message(
                obs, psi_unwrapped_rad=psi_unwrapped, hand_m=hand_point(
                    obs.eta, ctrl.cfg.hand_point_l_m), f=f, s_f=ctrl.cfg.s_f,
                diag=ctrl.diagnostics(obs.eta[2], obs.nu_r), control=ran, status=status)

        if self.defer_records:
            self._records.append(record)
            return Outbox(to_sitl=[actuator])
        return Outbox(to_sitl=[actuator], telemetry=[record()])

    def take_records(self) -> Outbox:
        """The per-step records of the steps answered since the last call (`defer_records`)."""
        records, self._records = self._records, []
        return Outbox(telemetry=[build() for build in records])

    def _reference(self, obs: Observation) -> Reference | None:
        cmd = self.commander
        if cmd.mode == MODE_AUTO and cmd.mission is not None:
            ref, events = cmd.mission.update(obs.step)
            self._report(events)
            return ref
        if cmd.mode in (MODE_POSHOLD, MODE_GUIDED, MODE_AUTO):
            if cmd.hold_point is None:
                cmd.hold_point = hand_point(obs.eta, self.controller.cfg.hand_point_l_m)
            return Reference.hold(cmd.hold_point)
        return None

    # --- missions and parameters -------------------------------------------------------------

    def _check_mission(self, items: tuple[MissionItem, ...]) -> int:
        """The server's validator: the plan is built once, here, for `_take_mission`."""
        eta = self.model.start_eta if self.last_obs is None else self.last_obs.eta
        try:
            self._offered = accept_mission(items, self.model, self.params, self.origin,
                                           hand_point(eta, self.controller.cfg.hand_point_l_m))
        except MissionRejected as exc:
            self._offered = None
            self._say(_M.MAV_SEVERITY_WARNING, f"Mission refused: {exc.reason}")
            return exc.result
        return _M.MAV_MISSION_ACCEPTED

    def _take_mission(self, items: tuple[MissionItem, ...]) -> None:
        plan, self._offered = self._offered, None
        self.commander.take_plan(plan)

    def _on_set_current(self, seq: int, reset: bool) -> bool:
        """A ground station's current item: the running mission flies to it next."""
        mission = self.commander.mission
        if mission is None or self.last_obs is None:
            return True
        return mission.set_current(seq, self.last_obs.step)

    def _on_param_change(self, name: str, value: float) -> None:
        """Everything a value changes is built first: a refusal leaves nothing half-applied."""
        try:
            controller = controller_from_params(self.params.values(), self.model)
        except ValueError as exc:
            raise ParamRejected(str(exc)) from exc
        plan = self.commander.plan
        if name in ("WP_SPEED", "LIM_SURGE_N"):
            problem = speed_problem(self.model, self.params)
            if problem is not None:
                raise ParamRejected(problem)
            if self.mission_server.items:
                try:  # the mission stored is flown at the new speed, within the new top speed
                    plan = plan_for(self.mission_server.items, self.model, self.params,
                                    self.origin)
                except MissionRejected as exc:
                    raise ParamRejected(f"the mission stored: {exc.reason}") from exc
        self.controller, self.commander.plan = controller, plan
        self._say(_M.MAV_SEVERITY_INFO, f"{name} = {value:g}")
        for warning in controller.stability_warnings():
            self._say(_M.MAV_SEVERITY_WARNING, warning)

    # --- helpers -----------------------------------------------------------------------------

    def status(self) -> VehicleStatus:
        """The vehicle's status record now, for the streams and the mission server."""
        cmd, missions = self.commander, self.mission_server
        return VehicleStatus(
            mode=cmd.mode, armed=cmd.armed, origin=self.origin, qv=self.controller.qv,
            dt_us=self.dt_us, obs=self.last_obs, sitl_lost=self.sitl.lost, rx=self.rx,
            fault=cmd.fault, mission_items=len(missions.items), mission_seq=missions.current_seq,
            mission_running=cmd.mission is not None,
            mission_complete=cmd.mission is not None and cmd.mission.complete)

    def _situation(self) -> Situation:
        return Situation(obs=self.last_obs, sitl_lost=self.sitl.lost, dt_us=self.dt_us,
                         hand_point_l_m=self.controller.cfg.hand_point_l_m)

    def _restart_control(self) -> None:
        """Integral state from zero, this step computed afresh (new mission, mode, arming...)."""
        self.state = IntegralState()
        self._answer = None

    def _report(self, events: Iterable[Event]) -> None:
        """The mission engine's events, announced to every link."""
        self._pending.broadcast += self.mission_server.report(events)

    def _say(self, severity: int, text: str) -> None:
        self._pending.broadcast += statustext_message(severity, text)

    def _take_pending(self) -> Outbox:
        out, self._pending = self._pending, Outbox()
        return out
