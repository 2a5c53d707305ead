"""The autopilot node: SITL observations and ground-station messages in, actuator commands,
telemetry and protocol replies out, without sockets (the UDP shell is `autopilot.__main__`).

It holds the mode and arming state and dispatches the rest: missions run in the mission engine
(`autopilot.mission_engine`), what goes out unasked is built and timed by `autopilot.streams`,
GUIDED targets are converted by `autopilot.guided`, the protocols are `autopilot.mavlink`'s.
Modes are ArduSub's custom_mode numbers: MANUAL 19 (MANUAL_CONTROL sticks drive surge and yaw),
AUTO 3 (the mission), GUIDED 4 (hold a target point), POSHOLD 16 (hold where the hand point was).
Arming in AUTO with a mission, or MAV_CMD_MISSION_START while armed, starts the mission: mission
time 0 is that control step. The lockstep's bookkeeping and the SITL-loss failsafe's clock are
`autopilot.lockstep_follow`'s. Frames: NED; hand point l ahead of O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from autopilot.controller import TrackingController
from autopilot.gcs_watch import ACTION_WORDS, GcsAction, GcsWatch
from autopilot.guided import TargetError, position_target_ned, reposition_target_ned
from autopilot.mavlink.commands import (
    CommandHandler,
    CommandParams,
    CommandRejected,
    set_mission_current_callback,
    statustext_message,
)
from autopilot.mavlink.mission_server import MissionServer
from autopilot.mavlink.params import ParamRejected, ParamServer, ParamStore
from autopilot.mission_engine import MissionEngine
from autopilot.param_table import controller_from_params, param_specs
from autopilot.numeric_guard import NOT_FINITE, force_trouble, speed_bounds, state_trouble
from autopilot.lockstep_follow import Answer, SitlWatch, Step, classify, unwrapped
from autopilot.sticks import Sticks
from autopilot.streams import SITL_READY, Outbox, Snapshot, Streams, heartbeat, telemetry_message
from autopilot.tracking import IntegralState, hand_point
from wire.codec import MavlinkMessage, mavlink
from wire.errors import MissionRejected
from wire.geo import GeoOrigin
from wire.links import RxCounters
from wire.messages import Observation, actuator_message
from wire.mission_items import MissionItem
from wire.modes import CONTROLLERS, MODE_AUTO, MODE_GUIDED, MODE_MANUAL, MODE_NAMES, MODE_POSHOLD
from wire.planner import MissionPlan, Reference, plan_mission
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
        if law not in CONTROLLERS:
            raise ValueError(f"unknown controller {law!r}: choose one of {CONTROLLERS}")
        self.model = file.model if model is None else model
        self.origin = GeoOrigin() if origin is None else origin
        self.dt_us = dt_us
        # HIL_ACTUATOR_CONTROLS carries f / the file's full scale (LIM_* saturate below it)
        self.full_scale = self.model.limits
        self.params = ParamStore(param_specs(law, file, model=self.model,
                                             eq42_factor=eq42_factor, anti_windup=anti_windup))
        self.controller: TrackingController = controller_from_params(self.params.values(),
                                                                     self.model)
        self.param_server = ParamServer(self.params, self._on_param_change, system_id=system_id,
                                        component_id=COMPONENT_ID)
        self.mission_server = MissionServer(
            system_id, COMPONENT_ID, validate=self._check_mission,
            on_mission_changed=self._take_mission, on_set_current=self._on_set_current,
            running=lambda: self.mission, mission_mode=lambda: int(self.mode == MODE_AUTO))
        self.streams = Streams(api_links)
        self.commands = CommandHandler(system_id, COMPONENT_ID, {
            _M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            _M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            _M.MAV_CMD_MISSION_START: self._cmd_mission_start,
            _M.MAV_CMD_DO_SET_MISSION_CURRENT: set_mission_current_callback(self.mission_server),
            _M.MAV_CMD_DO_REPOSITION: self._cmd_reposition,
            **self.streams.commands(self._snapshot),
        })
        self._endpoints = (
            _Endpoint(lambda msg, now_s, link: self.mission_server.handle(msg, now_s)),
            # the parameter protocol: every ground station learns the value a PARAM_SET leaves
            _Endpoint(lambda msg, now_s, link: self.param_server.handle(msg, now_s),
                      frozenset({("PARAM_SET", "PARAM_VALUE")})),
            _Endpoint(lambda msg, now_s, link: self.commands.handle(msg, now_s, link=link)),
        )
        self._on_message: dict[str, Callable[[MavlinkMessage, float], None]] = {
            "SET_MODE": self._on_set_mode, "MANUAL_CONTROL": self._on_manual_control,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_position_target,
        }
        self.mode = MODE_MANUAL
        self.armed = False
        self.plan: MissionPlan | None = None  # the stored mission's, flown at the next start
        self._offered: MissionPlan | None = None  # the plan of an upload being accepted
        self.mission: MissionEngine | None = None  # the mission running
        self.hold_point: np.ndarray | None = None
        self.sticks = Sticks()
        self.state = IntegralState()
        self.last_obs: Observation | None = None
        self._answer: Answer | None = None
        self._last_armed_step: int | None = None
        self._psi_unwrapped: float | None = None
        self._pending = Outbox()  # produced by callbacks, flushed with the current reply
        self.steps_computed = 0
        self.sitl = SitlWatch()
        self.rx = RxCounters()  # the links' receive counters, kept current by the UDP shell
        self.gcs = GcsWatch()
        self._gcs_action_taken = ""  # what the ground-station failsafe did, told on its return
        self.fault: str | None = None  # numerical trouble that disarmed us, until re-armed
        # True: a step's per-step record is built after its command has gone (`take_records`),
        # so that building it does not delay the lockstep
        self.defer_records = False
        self._records: list[Callable[[], MavlinkMessage]] = []
        self._speed_bounds = tuple(speed_bounds(self.model, self.full_scale).tolist())

    def set_dt_us(self, dt_us: int) -> None:
        """The SITL's step (it announces it): a new step is a new simulation."""
        if dt_us <= 0:
            raise ValueError(f"step must be positive, got {dt_us} us")
        if dt_us != self.dt_us:
            self.dt_us = dt_us
            self._restart_control()
            self.mission = None

    # --- incoming ----------------------------------------------------------------------------

    def on_sitl(self, obs: Observation, now_s: float) -> Outbox:
        last = self._answer
        seen = classify(last, obs.step, self.armed)
        if seen is Step.REPEAT:
            return Outbox(to_sitl=[last.actuator])  # its answer was lost: the same command again
        if seen is Step.LATE:
            return Outbox()
        if seen is Step.NEXT:
            self.state = last.next_state
        elif seen is Step.JUMP:  # a restarted SITL: as if lost and back, it waits for an arm
            self._restart_control()
            self._psi_unwrapped = None
            if self.mission is not None and obs.step < self.mission.start_step:
                self.mission = None
            action = ", disarmed: arm to move" if self._failsafe_disarm() else ""
            self._say(_M.MAV_SEVERITY_WARNING,
                      f"SITL step jumped to {obs.step}: state reset{action}")
        if self.last_obs is None or self.sitl.lost:
            self.streams.send_soon(SITL_READY)  # STANDBY now: say so without waiting
        if self.sitl.heard(now_s):
            self._say(_M.MAV_SEVERITY_NOTICE, f"SITL back at step {obs.step}: arm to move")
        trouble = state_trouble(obs.eta, obs.nu_r, self._speed_bounds)
        if trouble is not None:
            self._numerical_fault(f"{trouble} at step {obs.step}")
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
            self._on_gcs_heartbeat(now_s)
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
            self._on_sitl_lost(silent_s)
        gcs_silent_s = self.gcs.check(now_s, self.params["FS_GCS_TMO"])
        if gcs_silent_s is not None:
            self._on_gcs_lost(gcs_silent_s)
        out = Outbox(broadcast=self.mission_server.tick(now_s))
        out.extend(self.streams.tick(now_s, self._snapshot))
        out.extend(self._take_pending())
        return out

    def next_deadline(self) -> float:
        """When `tick` next has something to do (the I/O loop need not call it before)."""
        return min(self.streams.next_deadline(), self.mission_server.next_deadline(),
                   self.sitl.deadline_s(self.params["FS_SITL_TMO"]),
                   self.gcs.deadline_s(self.params["FS_GCS_TMO"]))

    def _on_sitl_lost(self, silent_s: float) -> None:
        """The failsafe: no thrust (disarmed, so the SITL's clock stands still when it comes
        back), CRITICAL, and a warning; the SITL's return makes it STANDBY, waiting for an arm."""
        action = ": disarmed" if self._failsafe_disarm() else ""
        self._say(_M.MAV_SEVERITY_CRITICAL, f"SITL lost: no state for {silent_s:.2f} s{action}")
        self.streams.send_soon(SITL_READY)

    def _failsafe_disarm(self) -> bool:
        """Disarm with no command asking (a failsafe): no thrust, the integral state afresh.
        True if it was armed."""
        if not self.armed:
            return False
        self.armed = False
        self._restart_control()
        return True

    def on_sitl_fault(self, step: int) -> Outbox:
        """The SITL could not integrate `step` (SIM_FAULT): it kept its state; so do we."""
        self._numerical_fault(f"SITL could not integrate step {step} (state not finite)")
        return self._take_pending()

    def _numerical_fault(self, reason: str) -> None:
        """Zero thrust (disarmed: the SITL's clock stands still), CRITICAL until re-armed."""
        if self.fault is not None and not self.armed:
            return  # said already, and nothing moves
        self.fault = reason
        action = ": disarmed" if self._failsafe_disarm() else ""
        self._say(_M.MAV_SEVERITY_CRITICAL, f"Numerical fault: {reason}{action}")
        self.streams.send_soon(SITL_READY)

    def _on_gcs_heartbeat(self, now_s: float) -> None:
        silent_s = self.gcs.heard(now_s)
        if silent_s is not None:
            self._say(_M.MAV_SEVERITY_NOTICE, f"Ground station back after {silent_s:.1f} s"
                                              f"{self._gcs_action_taken}")
            self._gcs_action_taken = ""

    def _on_gcs_lost(self, silent_s: float) -> None:
        """FS_GCS_ENABLE's action if armed; said now (to any other link) and on the return."""
        action = GcsAction(round(self.params["FS_GCS_ENABLE"]))
        if not self.armed:
            self._gcs_action_taken = ": the vehicle was disarmed"
            return
        t = "" if self.mission is None or self.last_obs is None else (
            f" at mission time {self.mission.time_s(self.last_obs.step):.1f} s")
        if action is GcsAction.HOLD:
            self._set_mode(MODE_POSHOLD)
        elif action is GcsAction.STOP:
            self._failsafe_disarm()
        self._gcs_action_taken = f"; failsafe: {ACTION_WORDS[action]} since{t}"
        self._say(_M.MAV_SEVERITY_CRITICAL, f"Ground station lost: no HEARTBEAT for "
                                            f"{silent_s:.1f} s: {ACTION_WORDS[action]}")

    def telemetry_targets(self, msg: MavlinkMessage) -> list[int]:
        """The links a per-step record goes to (its field 0 is its step)."""
        return self.streams.telemetry_targets(round(msg.data[0]), self.dt_us)

    def heartbeat(self) -> MavlinkMessage:
        return heartbeat(self._snapshot())

    # --- control -----------------------------------------------------------------------------

    def _control(self, obs: Observation, now_s: float) -> Outbox:
        ctrl = self.controller
        ref = self._reference(obs)
        f, control, next_state = np.zeros(2), None, self.state
        if self.armed and self.mode == MODE_MANUAL:
            f = np.clip(self.sticks.at(now_s) * self.full_scale, -ctrl.cfg.limits,
                        ctrl.cfg.limits)
        elif self.armed and ref is not None:
            # the law on plain floats; its arrays (ControlOutput) only for the per-step record
            result = ctrl.step_result(obs.eta, obs.nu_r, ref, self.state, self.dt_us * 1e-6)
            f, control = np.array(result.f), (ref, result)
            next_state = IntegralState(np.array(result.E_next))
            trouble = force_trouble(result.f)
            if trouble is not None:
                self._numerical_fault(f"{trouble} at step {obs.step}")
                f, control, next_state = np.zeros(2), None, self.state
        actuator = actuator_message(obs.time_usec, f / self.full_scale, self.armed)
        self._answer = Answer(obs.step, self.armed, actuator, next_state)
        if self.armed:
            self._last_armed_step = obs.step
        self.steps_computed += 1
        missions = self.mission_server
        status = {
            "mission_time_s": 0.0 if self.mission is None else self.mission.time_s(obs.step),
            "mission_seq": missions.current_seq, "mission_state": missions.mission_state(),
            "controller": CONTROLLERS.index(ctrl.law), "mode": self.mode, "armed": self.armed}
        psi_unwrapped = self._psi_unwrapped

        def record() -> MavlinkMessage:
            ran = None if control is None else (control[0], control[1].output()[0])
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
        if self.mode == MODE_AUTO and self.mission is not None:
            ref, events = self.mission.update(obs.step)
            self._pending.broadcast += self.mission_server.report(events)
            return ref
        if self.mode in (MODE_POSHOLD, MODE_GUIDED, MODE_AUTO):
            if self.hold_point is None:
                self.hold_point = hand_point(obs.eta, self.controller.cfg.hand_point_l_m)
            return Reference.hold(self.hold_point)
        return None

    def _start_mission(self) -> None:
        assert self.plan is not None
        start = 0 if self.last_obs is None else self.last_obs.step
        if start == self._last_armed_step:
            start += 1  # this step's command is already with the SITL: the mission starts next
        self.mission = MissionEngine(self.plan, self.dt_us)
        self._restart_control()
        self._pending.broadcast += self.mission_server.report(self.mission.start(start))
        self._say(_M.MAV_SEVERITY_INFO,
                  f"Mission started: {len(self.plan.seqs)} waypoints, {self.plan.duration_s:.1f} s")

    # --- modes and arming --------------------------------------------------------------------

    def _cmd_arm(self, p: CommandParams) -> int:
        arm = p.param1 == 1.0
        if p.param1 not in (0.0, 1.0):
            raise CommandRejected(_M.MAV_RESULT_DENIED, "param1 must be 0 or 1")
        if arm == self.armed:
            return _M.MAV_RESULT_ACCEPTED
        if arm and self.last_obs is None:
            raise CommandRejected(_M.MAV_RESULT_TEMPORARILY_REJECTED, "no SITL data yet")
        if arm and self.sitl.lost:
            raise CommandRejected(_M.MAV_RESULT_TEMPORARILY_REJECTED, "SITL lost")
        if arm and self.last_obs is not None:
            trouble = state_trouble(self.last_obs.eta, self.last_obs.nu_r, self._speed_bounds)
            if trouble is not None:
                raise CommandRejected(_M.MAV_RESULT_TEMPORARILY_REJECTED, trouble)
        if arm and self.mode == MODE_AUTO and self.plan is None:
            raise CommandRejected(_M.MAV_RESULT_DENIED, "AUTO needs a mission")
        self.armed = arm
        if arm:
            self.fault = None
        self._restart_control()
        self._say(_M.MAV_SEVERITY_INFO, "Armed" if arm else "Disarmed")
        if arm and self.mode == MODE_AUTO:
            self._start_mission()
        if arm and self.mode == MODE_POSHOLD:
            self.hold_point = None  # hold where the vehicle is when armed (GUIDED keeps its target)
        return _M.MAV_RESULT_ACCEPTED

    def _cmd_set_mode(self, p: CommandParams) -> int:
        if not (math.isfinite(p.param1) and math.isfinite(p.param2)):
            raise CommandRejected(_M.MAV_RESULT_DENIED,
                                  f"mode and custom mode must be numbers, got {p.param1:g}, "
                                  f"{p.param2:g}")
        if not int(p.param1) & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            raise CommandRejected(_M.MAV_RESULT_UNSUPPORTED,
                                  "only custom modes (param1 with CUSTOM_MODE_ENABLED)")
        self._set_mode(int(p.param2))
        return _M.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, msg: MavlinkMessage, now_s: float) -> None:
        if msg.target_system in self._for_us:
            self._set_mode(msg.custom_mode)

    def _set_mode(self, custom_mode: int) -> None:
        """Enter a mode: hold point and integral state afresh; entering AUTO armed with a mission
        stored starts it, leaving AUTO drops the mission running."""
        if custom_mode not in MODE_NAMES:
            known = ", ".join(f"{v} {k}" for k, v in MODE_NAMES.items())
            raise CommandRejected(_M.MAV_RESULT_DENIED, f"mode {custom_mode} unknown: {known}")
        if custom_mode == self.mode:
            return
        self.mode = custom_mode
        self.hold_point = None
        self._restart_control()
        self._say(_M.MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[custom_mode]}")
        if custom_mode != MODE_AUTO:
            self.mission = None
        elif self.armed and self.plan is not None:
            self._start_mission()

    def _cmd_mission_start(self, p: CommandParams) -> int:
        if self.plan is None:
            raise CommandRejected(_M.MAV_RESULT_DENIED, "no mission")
        if not self.armed:
            raise CommandRejected(_M.MAV_RESULT_DENIED, "arm first")
        if self.mode == MODE_AUTO:
            self._start_mission()
        else:
            self._set_mode(MODE_AUTO)  # which starts it
        return _M.MAV_RESULT_ACCEPTED

    def _on_manual_control(self, msg: MavlinkMessage, now_s: float) -> None:
        if msg.target in self._for_us:
            self.sticks.on_message(msg, now_s)

    def _on_position_target(self, msg: MavlinkMessage, now_s: float) -> None:
        if msg.target_system not in self._for_us:
            return
        if self.mode != MODE_GUIDED:
            self._say(_M.MAV_SEVERITY_WARNING, "position target ignored: not in GUIDED")
            return
        eta = None if self.last_obs is None else self.last_obs.eta
        try:
            self.hold_point = position_target_ned(msg.coordinate_frame, msg.x, msg.y, eta,
                                                  self.controller.cfg.hand_point_l_m)
        except TargetError as exc:
            self._say(_M.MAV_SEVERITY_WARNING, f"position target: {exc}")

    def _cmd_reposition(self, p: CommandParams) -> int:
        """MAV_CMD_DO_REPOSITION (MAVProxy's `guided LAT LON`): go to GUIDED, hold there."""
        try:
            target = reposition_target_ned(p, self.origin)
        except TargetError as exc:
            raise CommandRejected(_M.MAV_RESULT_DENIED, str(exc)) from exc
        limit_m = self.params["MIS_DIST_1WP"]
        if self.last_obs is not None and limit_m > 0:  # as a mission's first waypoint
            here = hand_point(self.last_obs.eta, self.controller.cfg.hand_point_l_m)
            distance_m = float(np.hypot(*(target - here)))
            if distance_m > limit_m:
                raise CommandRejected(_M.MAV_RESULT_DENIED,
                                      f"target {distance_m:.0f} m away, over MIS_DIST_1WP "
                                      f"{limit_m:.0f} m")
        self._set_mode(MODE_GUIDED)
        self.hold_point = target
        return _M.MAV_RESULT_ACCEPTED

    # --- missions and parameters -------------------------------------------------------------

    def _check_mission(self, items: tuple[MissionItem, ...]) -> int:
        """The server's validator: the plan is built once, here, for `_take_mission`."""
        try:
            self._offered = self._plan(items)
            if self._offered is not None:
                self._check_first_waypoint(self._offered)
        except MissionRejected as exc:
            self._offered = None
            self._say(_M.MAV_SEVERITY_WARNING, f"Mission refused: {exc.reason}")
            return exc.result
        return _M.MAV_MISSION_ACCEPTED

    def _plan(self, items: tuple[MissionItem, ...]) -> MissionPlan | None:
        problem = self._speed_problem()
        if problem is not None:
            raise MissionRejected(_M.MAV_MISSION_DENIED, problem)
        top_speed = self.model.top_speed_m_s(self.params["LIM_SURGE_N"])
        return plan_mission(items, self.origin, self.params["WP_SPEED"], top_speed)

    def _speed_problem(self) -> str | None:
        """No mission may ask for more than the steady speed at the surge force limit."""
        top_speed = self.model.top_speed_m_s(self.params["LIM_SURGE_N"])
        if self.params["WP_SPEED"] <= top_speed:
            return None
        return (f"WP_SPEED {self.params['WP_SPEED']:g} m/s is beyond the vehicle's top speed "
                f"{top_speed:.3g} m/s (LIM_SURGE_N / d11)")

    def _check_first_waypoint(self, plan: MissionPlan) -> None:
        """MIS_DIST_1WP: the reference starts at the first waypoint, so one far away would have
        the vehicle drive at full thrust for as long as it takes, with no word."""
        limit_m = self.params["MIS_DIST_1WP"]
        eta = self.model.start_eta if self.last_obs is None else self.last_obs.eta
        here = hand_point(eta, self.controller.cfg.hand_point_l_m)
        distance_m = float(np.hypot(*(plan.points_ned_m[0] - here)))
        if limit_m > 0 and distance_m > limit_m:
            top_speed = self.model.top_speed_m_s(self.params["LIM_SURGE_N"])
            raise MissionRejected(
                _M.MAV_MISSION_DENIED,
                f"item {plan.seqs[0]}: first waypoint {distance_m:.0f} m away, over MIS_DIST_1WP "
                f"{limit_m:.0f} m (at least {distance_m / top_speed:.0f} s at the top speed "
                f"{top_speed:.2f} m/s)")

    def _take_mission(self, items: tuple[MissionItem, ...]) -> None:
        self.plan, self._offered = self._offered, None
        if self.mission is not None:
            self.mission = None
            self.hold_point = None
            self._say(_M.MAV_SEVERITY_NOTICE, "Mission replaced: holding position")
        if self.plan is not None:
            self._say(_M.MAV_SEVERITY_INFO, f"Mission accepted: {len(self.plan.seqs)} waypoints, "
                                            f"{self.plan.duration_s:.1f} s")

    def _on_set_current(self, seq: int, reset: bool) -> bool:
        """A ground station's current item: the running mission flies to it next."""
        if self.mission is None or self.last_obs is None:
            return True
        return self.mission.set_current(seq, self.last_obs.step)

    def _on_param_change(self, name: str, value: float) -> None:
        """Everything a value changes is built first: a refusal leaves nothing half-applied."""
        try:
            controller = controller_from_params(self.params.values(), self.model)
        except ValueError as exc:
            raise ParamRejected(str(exc)) from exc
        plan = self.plan
        if name in ("WP_SPEED", "LIM_SURGE_N") and self._speed_problem() is not None:
            raise ParamRejected(str(self._speed_problem()))
        if name in ("WP_SPEED", "LIM_SURGE_N") and self.mission_server.items:
            try:  # the mission stored is flown at the new speed, within the new top speed
                plan = self._plan(self.mission_server.items)
            except MissionRejected as exc:
                raise ParamRejected(f"the mission stored: {exc.reason}") from exc
        self.controller, self.plan = controller, plan
        self._say(_M.MAV_SEVERITY_INFO, f"{name} = {value:g}")
        for warning in controller.stability_warnings():
            self._say(_M.MAV_SEVERITY_WARNING, warning)

    # --- helpers -----------------------------------------------------------------------------

    def _snapshot(self) -> Snapshot:
        current = self.mission_server.mission_current if self.mission_server.items else None
        return Snapshot(self.last_obs, self.mode, self.armed, self.origin, self.controller.qv,
                        self.dt_us, current, self.sitl.lost, self.rx, self.fault)

    def _restart_control(self) -> None:
        """Integral state from zero, this step computed afresh (new mission, mode, arming...)."""
        self.state = IntegralState()
        self._answer = None

    def _say(self, severity: int, text: str) -> None:
        self._pending.broadcast += statustext_message(severity, text)

    def _take_pending(self) -> Outbox:
        out, self._pending = self._pending, Outbox()
        return out
