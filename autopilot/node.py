"""The autopilot node: SITL observations and ground-station messages in, actuator commands,
telemetry and protocol replies out, without sockets (the UDP shell is `autopilot.__main__`).

It dispatches and runs the control step. Modes, arming and the failsafes' actions are the
commander's (`autopilot.commander`); what a mission or a target may be, the acceptance policy's
(`autopilot.mission_acceptance`); missions run in the mission engine (`autopilot.mission_engine`);
what goes out unasked is timed by `autopilot.streams` and built by `autopilot.message_builders`
from the node's `VehicleStatus`; GUIDED targets are converted by `autopilot.guided`; the
protocols are `autopilot.mavlink`'s. The lockstep's bookkeeping and the SITL-loss failsafe's clock
are `autopilot.lockstep_follow`'s. Frames: NED; hand point l ahead of O.

Nothing that one message, one record or one tick raises leaves the node: it is contained
(`contain`, `wire.faults`), counted per kind (streamed as ERR_<kind>, SYS_STATUS errors_count4),
said once per cause in a STATUSTEXT and on stderr (`Outbox.said`), and the node goes on. An
exception in the control step trips the numerical failsafe instead: zero thrust, disarmed,
CRITICAL.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping

import numpy as np

from autopilot.commander import Commander, Effects, Situation
from autopilot.control_step import control_step
from autopilot.controller import TrackingController
from autopilot.gcs_watch import GcsWatch
from autopilot.lockstep_follow import Answer, SitlWatch, Step, classify, unwrapped
from autopilot.mavlink.commands import CommandRejected
from autopilot.mavlink.params import ParamStore
from autopilot.message_builders import heartbeat, statustext_message
from autopilot.mission_acceptance import accept_mission
from autopilot.mission_engine import Event
from autopilot.numeric_guard import NOT_FINITE, speed_bounds, state_trouble
from autopilot.outbox import Outbox
from autopilot.param_table import after_change, controller_from_params, param_specs
from autopilot.routes import MissionHooks, build_routes
from autopilot.sim_relay import SimParamRelay
from autopilot.sticks import Sticks
from autopilot.streams import SITL_READY, Streams
from autopilot.tracking import IntegralState, hand_point
from autopilot.vehicle_status import VehicleStatus
from wire.codec import MavlinkMessage, mavlink
from wire.errors import MissionRejected
from wire.faults import ENCODE, MESSAGE, STEP, TICK, FaultLog, describe
from wire.geo import GeoOrigin
from wire.links import RxCounters
from wire.messages import Observation, actuator_message
from wire.mission_items import MissionItem
from wire.modes import LAW_NAMES, MODE_MANUAL
from wire.planner import MissionPlan, Reference
from wire.vehicle import Vehicle, VehicleFile

__all__ = ["COMPONENT_ID", "SYSTEM_ID", "AutopilotNode", "Outbox"]

SYSTEM_ID = 1  # the default; `--instance N` makes it N + 1 (AutopilotNode's system_id)
COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
TICK_RETRY_S = 0.01  # after a tick that raised, the next is not before (no spinning on it)
_M = mavlink
KeepParams = Callable[[Mapping[str, float]], None]


class AutopilotNode:
    def __init__(
        self, file: VehicleFile, law: str = "qv", *, model: Vehicle | None = None,
        eq42_factor: bool = True, anti_windup: bool = True, origin: GeoOrigin | None = None,
        dt_us: int = 30_000, api_links: Iterable[int] = (), system_id: int = SYSTEM_ID,
        param_values: Mapping[str, float] | None = None, keep_params: KeepParams = lambda _: None,
    ) -> None:
        """`model`: the controller's own, if not the file's; `api_links` get QVTLM at once;
        `system_id`: its MAVLink system id; `param_values`: start values, not the table's
        defaults; `keep_params(values)`: told the values after each accepted change."""
        self.system_id = system_id
        if law not in LAW_NAMES:
            raise ValueError(f"unknown controller {law!r}: choose one of {LAW_NAMES}")
        self.model = file.model if model is None else model
        self.origin = GeoOrigin() if origin is None else origin
        self.dt_us = dt_us
        # HIL_ACTUATOR_CONTROLS carries f / the file's full scale (LIM_* saturate below it)
        self.full_scale = self.model.limits
        self.params = ParamStore(param_specs(law, file, model=self.model,
                                             eq42_factor=eq42_factor, anti_windup=anti_windup),
                                 param_values)
        self._keep_params = keep_params
        self.controller: TrackingController = controller_from_params(self.params.values(),
                                                                     self.model)
        self.streams = Streams(api_links)
        self._speed_bounds = tuple(speed_bounds(self.model, self.full_scale).tolist())
        self.commander = Commander(
            Effects(say=self._say, restart_control=self._restart_control, report=self._report,
                    hurry_status=lambda: self.streams.send_soon(SITL_READY)),
            params=self.params, origin=self.origin,
            speed_bounds=self._speed_bounds, model=self.model)
        self.sticks = Sticks()
        self.sim_params = SimParamRelay(file.model, system_id,  # the SITL's, listed here
                                        lambda msg: self._pending.to_sitl.append(msg))
        routes = build_routes(
            system_id, COMPONENT_ID, params=self.params, on_param_change=self._on_param_change,
            missions=MissionHooks(self._check_mission, self._take_mission, self._on_set_current),
            commander=self.commander, situation=self._situation, sticks=self.sticks,
            status=self.status, stream_commands=self.streams.commands(self.status),
            on_command_fault=lambda name, exc: self._note_fault(MESSAGE, f"command {name}", exc),
            relayed=self.sim_params)
        self.param_server, self.mission_server = routes.param_server, routes.mission_server
        self.commands, self._routes = routes.commands, routes
        self.state = IntegralState()
        self.last_obs: Observation | None = None
        self._answer: Answer | None = None
        self._psi_unwrapped: float | None = None
        self._offered: MissionPlan | None = None  # the plan of an upload being accepted
        self._pending = Outbox()  # produced by callbacks, flushed with the current reply
        self.steps_computed = 0
        self.sitl = SitlWatch()
        self.rx = RxCounters()  # the links' receive counters, kept current by the UDP shell
        self.faults = FaultLog()  # what was contained, here and in the UDP shell
        self._tick_hold_s = -math.inf  # no tick before this (one raised)
        self.gcs = GcsWatch()
        # True: a step's per-step record is built after its command has gone (`take_records`),
        # so that building it does not delay the lockstep
        self.defer_records = False
        self._records: list[Callable[[], MavlinkMessage]] = []

    def set_dt_us(self, dt_us: int) -> None:
        """The SITL's step (it announces it): a new step is a new simulation."""
        if dt_us <= 0:
            raise ValueError(f"step must be positive, got {dt_us} us")
        if dt_us != self.dt_us:
            self.dt_us = dt_us
            self._restart_control()
            self.commander.mission = None
            self.commander.motion = None  # timed in the old steps

    # --- incoming ----------------------------------------------------------------------------

    def on_sitl(self, obs: Observation, now_s: float) -> Outbox:
        """One observation: the step's command (and record). Whatever raises while it is
        computed trips the numerical failsafe: zero thrust, disarmed, CRITICAL."""
        try:
            out = self._observed(obs, now_s)
        except Exception as exc:
            out = self._step_failed(obs, exc)
        out.extend(self._take_pending())
        return out

    def _observed(self, obs: Observation, now_s: float) -> Outbox:
        last = self._answer
        seen = classify(last, obs.step, self.commander.armed)
        if seen in (Step.REPEAT, Step.LATE):
            # the SITL spoke: a repeat (our answer lost one way) is no silence
            self._heard_sitl(obs, now_s)
            # a repeat's answer was lost: the same command again
            return Outbox(to_sitl=[last.actuator]) if seen is Step.REPEAT else Outbox()
        if seen is Step.NEXT:
            self.state = last.next_state
        elif seen is Step.JUMP:  # a restarted SITL: as if lost and back, it waits for an arm
            self._restart_control()
            self._psi_unwrapped = None
            self.commander.on_sitl_jump(obs.step)
        self._heard_sitl(obs, now_s)
        trouble = state_trouble(obs.eta, obs.nu_r, self._speed_bounds)
        if trouble is not None:
            self.commander.numerical_fault(f"{trouble} at step {obs.step}")
            if trouble == NOT_FINITE:
                # nothing to compute or show: a disarmed answer, and the last state stands
                return Outbox(to_sitl=[actuator_message(obs.time_usec, np.zeros(2), False)])
        self.last_obs = obs
        self._psi_unwrapped = unwrapped(self._psi_unwrapped, obs.eta[2])
        return self._control(obs, now_s)

    def _heard_sitl(self, obs: Observation, now_s: float) -> None:
        if self.last_obs is None or self.sitl.lost:
            self.streams.send_soon(SITL_READY)  # STANDBY now: say so without waiting
        if self.sitl.heard(now_s):
            self._say(_M.MAV_SEVERITY_NOTICE, f"SITL back at step {obs.step}: arm to move")

    def _step_failed(self, obs: Observation, exc: Exception) -> Outbox:
        """The control step raised: the numerical failsafe (said CRITICAL), a disarmed zero
        command for the step, and the cause counted (on stderr once; the CRITICAL text is the
        STATUSTEXT)."""
        out = self.contain(STEP, f"control step {obs.step}", exc, say=False)
        self.commander.numerical_fault(f"control step failed at step {obs.step}: "
                                       f"{describe(exc)}")
        self._restart_control()
        out.to_sitl.append(actuator_message(obs.time_usec, np.zeros(2), False))
        return out

    def on_gcs_from(self, link: int, msg: MavlinkMessage, now_s: float) -> Outbox:
        """A message from ground-station link `link` (one that passed the link's checks: from
        its peer, signed when signing is on). If handling it raises, it is contained."""
        try:
            return self._on_gcs(link, msg, now_s)
        except Exception as exc:
            return self.contain(MESSAGE, f"{msg.get_type()} from link {link}", exc)

    def _on_gcs(self, link: int, msg: MavlinkMessage, now_s: float) -> Outbox:
        out = Outbox()
        msg_type = msg.get_type()
        if msg_type == "HEARTBEAT" and self._is_my_gcs(msg):
            silent_s = self.gcs.heard(now_s)
            if silent_s is not None:
                self.commander.on_gcs_back(silent_s)
        on_message = self._routes.on_message.get(msg_type)
        try:
            if on_message is not None:
                on_message(msg, now_s)
            else:
                for endpoint in self._routes.endpoints:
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

    def _is_my_gcs(self, msg: MavlinkMessage) -> bool:
        """The ground station this vehicle serves, whose HEARTBEAT the failsafe's clock follows:
        a ground station's (MAV_TYPE_GCS) from system SYSID_MYGCS, as in ArduPilot."""
        return (msg.type == _M.MAV_TYPE_GCS
                and msg.get_srcSystem() == round(self.params["SYSID_MYGCS"]))

    def tick(self, now_s: float) -> Outbox:
        """Streams, failsafe clocks, upload retries; a tick that raises is contained, and the
        next waits TICK_RETRY_S."""
        try:
            return self._tick(now_s)
        except Exception as exc:
            self._tick_hold_s = now_s + TICK_RETRY_S
            return self.contain(TICK, "tick", exc)

    def _tick(self, now_s: float) -> Outbox:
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
        return max(self._tick_hold_s, min(
            self.streams.next_deadline(), self.mission_server.next_deadline(),
            self.sitl.deadline_s(self.params["FS_SITL_TMO"]),
            self.gcs.deadline_s(self.params["FS_GCS_TMO"])))

    def contain(self, kind: str, where: str, exc: BaseException | str, *,
                say: bool = True) -> Outbox:
        """A fault contained (`wire.faults`), here or in the UDP shell: counted; its cause, if
        new, for stderr (`Outbox.said`) and, with `say`, a STATUSTEXT to every link. Returns
        what is pending to send."""
        self._note_fault(kind, where, exc, say=say)
        return self._take_pending()

    def _note_fault(self, kind: str, where: str, exc: BaseException | str, *,
                    say: bool = True) -> None:
        line = self.faults.record(kind, where, exc)
        if line is not None:
            self._pending.said.append(line)
            if say:
                self._say(_M.MAV_SEVERITY_WARNING, line)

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
        ctrl, cmd, missions = self.controller, self.commander, self.mission_server
        ref = self._reference(obs)
        status = {
            "mission_time_s": 0.0 if cmd.mission is None else cmd.mission.time_s(obs.step),
            "mission_seq": missions.current_seq, "mission_state": missions.mission_state(),
            "law": LAW_NAMES.index(ctrl.law), "mode": cmd.mode, "armed": cmd.armed}
        step = control_step(
            obs, ref, controller=ctrl, armed=cmd.armed,
            sticks=self.sticks.at(now_s) if cmd.mode == MODE_MANUAL else None,
            full_scale=self.full_scale, state=self.state, dt_us=self.dt_us, status=status,
            psi_unwrapped_rad=self._psi_unwrapped, on_fault=cmd.numerical_fault)
        # armed as the commander now says (a law's fault in this step has disarmed)
        actuator = actuator_message(obs.time_usec, step.f / self.full_scale, cmd.armed)
        self._answer = Answer(obs.step, cmd.armed, actuator, step.next_state)
        if cmd.armed:
            cmd.last_armed_step = obs.step
        self.steps_computed += 1
        if self.defer_records:
            self._records.append(step.record)
            return Outbox(to_sitl=[actuator])
        return Outbox(to_sitl=[actuator], telemetry=[step.record()])

    def take_records(self) -> Outbox:
        """The per-step records of the steps answered since the last call (`defer_records`);
        one that cannot be built is contained."""
        records, self._records = self._records, []
        out = Outbox()
        for build in records:
            try:
                out.telemetry.append(build())
            except Exception as exc:
                out.extend(self.contain(ENCODE, "per-step record", exc))
        return out

    def _reference(self, obs: Observation) -> Reference | None:
        ref, events = self.commander.reference(
            obs.step, hand_point(obs.eta, self.controller.cfg.hand_point_l_m))
        self._report(events)
        return ref

    # --- missions and parameters -------------------------------------------------------------

    def _check_mission(self, items: tuple[MissionItem, ...]) -> int:
        """The server's validator: the plan is built once, here, for `_take_mission`."""
        try:
            self._offered = accept_mission(items, self.model, self.params, self.origin,
                                           self._here())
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
        controller, plan = after_change(name, self.params.values(), self.model,
                                        self.mission_server.items, self.origin,
                                        self.commander.plan)
        self.controller, self.commander.plan = controller, plan
        self._keep_params(self.params.values())  # the kept file (autopilot.param_file)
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
            mission_complete=cmd.mission is not None and cmd.mission.complete,
            faults=tuple(self.faults.nonzero()))

    def _here(self) -> np.ndarray:
        """The hand point a target's or a first waypoint's distance is measured from: the last
        observation's, else the start pose's."""
        eta = self.model.start_eta if self.last_obs is None else self.last_obs.eta
        return hand_point(eta, self.controller.cfg.hand_point_l_m)

    def _situation(self) -> Situation:
        return Situation(obs=self.last_obs, sitl_lost=self.sitl.lost, dt_us=self.dt_us,
                         hand_point_l_m=self.controller.cfg.hand_point_l_m,
                         here_ned_m=self._here())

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
