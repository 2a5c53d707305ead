"""The commander (PX4's `commander`): modes, arming and the failsafes' actions, and the mission's
start and stop that follow from them. It decides; the node dispatches messages to it and does
what it asks back (say a text, restart the control state, announce the mission's events).

Modes are ArduSub's custom_mode numbers: MANUAL 19 (MANUAL_CONTROL sticks drive surge and yaw),
AUTO 3 (the mission), GUIDED 4 (a companion computer's target: a point held, or a velocity,
position and velocity or acceleration followed until it lapses, `autopilot.guided_motion`),
POSHOLD 16 (hold where the hand point was).
Arming in AUTO with a mission, or MAV_CMD_MISSION_START while armed, starts the mission: mission
time 0 is that control step. A failsafe disarms with no command asking (the SITL lost, numerical
trouble, FS_GCS_ENABLE 2) or holds (FS_GCS_ENABLE 1); a numerical fault stands until re-armed.
What the commander needs to know of the moment comes with each call (`Situation`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from autopilot.gcs_watch import ACTION_WORDS, GcsAction
from autopilot.guided import TargetError, TargetRequest, reposition_target_ned, request_of_message
from autopilot.guided_acceptance import request_problem
from autopilot.guided_motion import GuidedMotion, continued_from, motion_of
from autopilot.mavlink.commands import CommandParams, CommandRejected
from autopilot.mission_acceptance import target_problem
from autopilot.mission_engine import Event, MissionEngine
from autopilot.numeric_guard import state_trouble
from autopilot.tracking import hand_point
from wire.codec import MavlinkMessage, mavlink
from wire.geo import GeoOrigin
from wire.messages import Observation
from wire.modes import MODE_AUTO, MODE_GUIDED, MODE_MANUAL, MODE_NAMES, MODE_POSHOLD
from wire.planner import MissionPlan, Reference
from wire.vehicle import Vehicle

_M = mavlink


@dataclass(frozen=True, kw_only=True)
class Situation:
    """What the commander reads of the moment: the SITL's last observation and whether it is
    lost, its step, the controller's hand point distance l, and the hand point [north, east] m
    a target's distance is measured from (the last observation's, else the start pose's: the
    one a mission's first waypoint is measured from)."""

    obs: Observation | None
    sitl_lost: bool
    dt_us: int
    hand_point_l_m: float
    here_ned_m: np.ndarray | None = None


@dataclass(frozen=True)
class Effects:
    """What the commander asks of the node: a STATUSTEXT said, the control state restarted
    (integral state afresh, this step computed again), the mission engine's events announced,
    the status messages sent at once."""

    say: Callable[[int, str], None]
    restart_control: Callable[[], None]
    report: Callable[[Iterable[Event]], None]
    hurry_status: Callable[[], None]


class Commander:
    """Mode, arming, the mission in force and running, the hold point, the fault that disarmed."""

    def __init__(self, effects: Effects, *, params: Mapping[str, float], origin: GeoOrigin,
                 speed_bounds: tuple[float, ...], model: Vehicle) -> None:
        """`params`: the parameters in force (read live: MIS_DIST_1WP, FS_GCS_ENABLE,
        GUID_TIMEOUT); `speed_bounds`: the diverging-state bounds (`numeric_guard.speed_bounds`);
        `model`: the controller's, whose top speed GUIDED's velocities are held to."""
        self._fx = effects
        self._params = params
        self._model = model
        self._origin = origin
        self._speed_bounds = speed_bounds
        self.mode = MODE_MANUAL
        self.armed = False
        self.plan: MissionPlan | None = None  # the stored mission's, flown at the next start
        self.mission: MissionEngine | None = None  # the mission running
        self.hold_point: np.ndarray | None = None
        self.motion: GuidedMotion | None = None  # GUIDED's moving target, until it lapses
        self._vertical_said = False  # GUIDED's unflown z, vz, afz said since GUIDED was entered
        self.fault: str | None = None  # numerical trouble that disarmed us, until re-armed
        self.last_armed_step: int | None = None  # the last step answered armed
        self._gcs_action_taken = ""  # what the ground-station failsafe did, told on its return

    # --- commands ----------------------------------------------------------------------------

    def arm(self, p: CommandParams, now: Situation) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arms, 0 disarms."""
        arm = p.param1 == 1.0
        if p.param1 not in (0.0, 1.0):
            raise CommandRejected(_M.MAV_RESULT_DENIED, "param1 must be 0 or 1")
        if arm == self.armed:
            return _M.MAV_RESULT_ACCEPTED
        if arm:
            self._check_can_arm(now)
        self.armed = arm
        if arm:
            self.fault = None
        self._fx.restart_control()
        self._fx.say(_M.MAV_SEVERITY_INFO, "Armed" if arm else "Disarmed")
        if arm and self.mode == MODE_AUTO:
            self._start_mission(now)
        if arm and self.mode == MODE_POSHOLD:
            self.hold_point = None  # hold where the vehicle is when armed (GUIDED keeps its target)
        return _M.MAV_RESULT_ACCEPTED

    def _check_can_arm(self, now: Situation) -> None:
        if now.obs is None:
            raise CommandRejected(_M.MAV_RESULT_TEMPORARILY_REJECTED, "no SITL data yet")
        if now.sitl_lost:
            raise CommandRejected(_M.MAV_RESULT_TEMPORARILY_REJECTED, "SITL lost")
        trouble = state_trouble(now.obs.eta, now.obs.nu_r, self._speed_bounds)
        if trouble is not None:
            raise CommandRejected(_M.MAV_RESULT_TEMPORARILY_REJECTED, trouble)
        if self.mode == MODE_AUTO and self.plan is None:
            raise CommandRejected(_M.MAV_RESULT_DENIED, "AUTO needs a mission")

    def set_mode_command(self, p: CommandParams, now: Situation) -> int:
        """MAV_CMD_DO_SET_MODE: param1 with CUSTOM_MODE_ENABLED, param2 the custom mode."""
        if not (math.isfinite(p.param1) and math.isfinite(p.param2)):
            raise CommandRejected(_M.MAV_RESULT_DENIED,
                                  f"mode and custom mode must be numbers, got {p.param1:g}, "
                                  f"{p.param2:g}")
        if not int(p.param1) & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            raise CommandRejected(_M.MAV_RESULT_UNSUPPORTED,
                                  "only custom modes (param1 with CUSTOM_MODE_ENABLED)")
        self.set_mode(int(p.param2), now)
        return _M.MAV_RESULT_ACCEPTED

    def set_mode(self, custom_mode: int, now: Situation) -> None:
        """Enter a mode: hold point and integral state afresh; entering AUTO armed with a mission
        stored starts it, leaving AUTO drops the mission running."""
        if custom_mode not in MODE_NAMES:
            known = ", ".join(f"{v} {k}" for k, v in MODE_NAMES.items())
            raise CommandRejected(_M.MAV_RESULT_DENIED, f"mode {custom_mode} unknown: {known}")
        if custom_mode == self.mode:
            return
        self.mode = custom_mode
        self.hold_point = None
        self.motion = None
        self._vertical_said = False
        self._fx.restart_control()
        self._fx.say(_M.MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[custom_mode]}")
        if custom_mode != MODE_AUTO:
            self.mission = None
        elif self.armed and self.plan is not None:
            self._start_mission(now)

    def mission_start(self, p: CommandParams, now: Situation) -> int:
        """MAV_CMD_MISSION_START: the stored mission from its start, in AUTO, armed."""
        if self.plan is None:
            raise CommandRejected(_M.MAV_RESULT_DENIED, "no mission")
        if not self.armed:
            raise CommandRejected(_M.MAV_RESULT_DENIED, "arm first")
        if self.mode == MODE_AUTO:
            self._start_mission(now)
        else:
            self.set_mode(MODE_AUTO, now)  # which starts it
        return _M.MAV_RESULT_ACCEPTED

    def reposition(self, p: CommandParams, now: Situation) -> int:
        """MAV_CMD_DO_REPOSITION (MAVProxy's `guided LAT LON`): go to GUIDED, hold there; a
        target is refused as a mission's first waypoint would be (MIS_DIST_1WP)."""
        try:
            target = reposition_target_ned(p, self._origin)
        except TargetError as exc:
            raise CommandRejected(_M.MAV_RESULT_DENIED, str(exc)) from exc
        problem = target_problem(target, self._here(now), self._params)
        if problem is not None:
            raise CommandRejected(_M.MAV_RESULT_DENIED, problem)
        self.set_mode(MODE_GUIDED, now)
        self.hold_point, self.motion = target, None
        return _M.MAV_RESULT_ACCEPTED

    def position_target(self, msg: MavlinkMessage, now: Situation) -> None:
        """SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT: GUIDED's new target (a point held, or
        a motion from the next control step), held to `guided_acceptance`'s rules (it has no
        ACK: a refusal is said, and the target in force stays); ignored, and said, in another
        mode."""
        if self.mode != MODE_GUIDED:
            self._fx.say(_M.MAV_SEVERITY_WARNING, "position target ignored: not in GUIDED")
            return
        eta = None if now.obs is None else now.obs.eta
        try:
            request = request_of_message(msg, eta, now.hand_point_l_m, self._origin)
            motion = self._motion_of(request, now)
        except TargetError as exc:
            self._fx.say(_M.MAV_SEVERITY_WARNING, f"position target refused: {exc}")
            return
        problem = request_problem(request, motion, self._here(now), self._model, self._params)
        if problem is not None:
            self._fx.say(_M.MAV_SEVERITY_WARNING, f"position target refused: {problem}")
            return
        if request.vertical and not self._vertical_said:
            self._vertical_said = True
            self._fx.say(_M.MAV_SEVERITY_NOTICE,
                         f"GUIDED: {', '.join(request.vertical)} not flown: the vehicle "
                         "moves in the horizontal plane only")
        if motion is None:
            self.hold_point, self.motion = request.position_ned_m, None
        else:
            self.motion = motion

    def _motion_of(self, request: TargetRequest, now: Situation) -> GuidedMotion | None:
        """A moving request's motion, from the next control step; None for a point."""
        if not request.moves:
            return None
        if now.obs is None:
            raise TargetError("a velocity or acceleration needs the vehicle's state first "
                              "(no SITL data yet)")
        start = now.obs.step + 1
        here = hand_point(now.obs.eta, now.hand_point_l_m)
        return motion_of(request, continued_from(self.motion, start, here), start, now.dt_us,
                         self._params["GUID_TIMEOUT"])

    def reference(self, step: int, hand_ned_m: np.ndarray
                  ) -> tuple[Reference | None, list[Event]]:
        """The reference of control step `step` in the mode in force, the measured hand point
        given, and the mission's events: AUTO's mission; GUIDED's moving target (at its lapse
        the hold at its stop point, said once); else a held point, where the vehicle was when
        the hold began; None in MANUAL."""
        if self.mode == MODE_AUTO and self.mission is not None:
            return self.mission.update(step, hand_ned_m)
        motion = self.motion if self.mode == MODE_GUIDED else None
        if motion is not None and not motion.lapsed(step):
            return motion.reference(step), []
        if motion is not None:
            self.motion, self.hold_point = None, motion.stop_point()
            north, east = self.hold_point
            self._fx.say(_M.MAV_SEVERITY_NOTICE,
                         f"GUIDED target lapsed: no new one for {motion.timeout_us * 1e-6:g} s "
                         f"(GUID_TIMEOUT): holding ({north:.1f}, {east:.1f})")
        if self.mode in (MODE_POSHOLD, MODE_GUIDED, MODE_AUTO):
            if self.hold_point is None:
                self.hold_point = hand_ned_m
            return Reference.hold(self.hold_point), []
        return None, []

    @staticmethod
    def _here(now: Situation) -> np.ndarray | None:
        if now.here_ned_m is not None:
            return now.here_ned_m
        return None if now.obs is None else hand_point(now.obs.eta, now.hand_point_l_m)

    # --- the mission -------------------------------------------------------------------------

    def _start_mission(self, now: Situation) -> None:
        assert self.plan is not None
        start = 0 if now.obs is None else now.obs.step
        if start == self.last_armed_step:
            start += 1  # this step's command is already with the SITL: the mission starts next
        self.mission = MissionEngine(self.plan, now.dt_us)
        self._fx.restart_control()
        self._fx.report(self.mission.start(start))
        self._fx.say(_M.MAV_SEVERITY_INFO, f"Mission started: {len(self.plan.seqs)} waypoints, "
                                           f"{self.plan.duration_s:.1f} s")

    def take_plan(self, plan: MissionPlan | None) -> None:
        """An accepted mission replaces the one in force; one running stops (hold position)."""
        self.plan = plan
        if self.mission is not None:
            self.mission = None
            self.hold_point = None
            self._fx.say(_M.MAV_SEVERITY_NOTICE, "Mission replaced: holding position")
        if plan is not None:
            self._fx.say(_M.MAV_SEVERITY_INFO, f"Mission accepted: {len(plan.seqs)} waypoints, "
                                               f"{plan.duration_s:.1f} s")

    # --- failsafes ---------------------------------------------------------------------------

    def failsafe_disarm(self) -> bool:
        """Disarm with no command asking (a failsafe): no thrust, the integral state afresh.
        True if it was armed."""
        if not self.armed:
            return False
        self.armed = False
        self._fx.restart_control()
        return True

    def on_sitl_lost(self, silent_s: float) -> None:
        """The failsafe: no thrust (disarmed, so the SITL's clock stands still when it comes
        back), CRITICAL, and a warning; the SITL's return makes it STANDBY, waiting for an arm."""
        action = ": disarmed" if self.failsafe_disarm() else ""
        self._fx.say(_M.MAV_SEVERITY_CRITICAL,
                     f"SITL lost: no state for {silent_s:.2f} s{action}")
        self._fx.hurry_status()

    def on_sitl_jump(self, step: int) -> None:
        """A restarted SITL: as if lost and back, it waits for an arm; a mission that starts
        later than its new step is dropped."""
        if self.mission is not None and step < self.mission.start_step:
            self.mission = None
        self.motion = None  # its clock is the old simulation's
        action = ", disarmed: arm to move" if self.failsafe_disarm() else ""
        self._fx.say(_M.MAV_SEVERITY_WARNING, f"SITL step jumped to {step}: state reset{action}")

    def numerical_fault(self, reason: str) -> None:
        """Zero thrust (disarmed: the SITL's clock stands still), CRITICAL until re-armed."""
        if self.fault is not None and not self.armed:
            return  # said already, and nothing moves
        self.fault = reason
        action = ": disarmed" if self.failsafe_disarm() else ""
        self._fx.say(_M.MAV_SEVERITY_CRITICAL, f"Numerical fault: {reason}{action}")
        self._fx.hurry_status()

    def on_nav_bad(self, sd_m: float, bound_m: float, stop: bool) -> None:
        """The estimate no longer good enough (docs/navigation.md): CRITICAL; with `stop`
        (NAV_FS_ACTION 1) zero thrust, disarmed; else the vehicle coasts on the estimate."""
        action = ": disarmed" if stop and self.failsafe_disarm() else ": coasting on"
        self._fx.say(_M.MAV_SEVERITY_CRITICAL, f"Navigation: position sd {sd_m:.2f} m over "
                                               f"NAV_POS_SD_MAX {bound_m:g} m{action}")
        self._fx.hurry_status()

    def on_nav_good(self, sd_m: float) -> None:
        self._fx.say(_M.MAV_SEVERITY_NOTICE, f"Navigation good again: position sd {sd_m:.2f} m")

    def on_gcs_back(self, silent_s: float) -> None:
        self._fx.say(_M.MAV_SEVERITY_NOTICE, f"Ground station back after {silent_s:.1f} s"
                                             f"{self._gcs_action_taken}")
        self._gcs_action_taken = ""

    def on_gcs_lost(self, silent_s: float, now: Situation) -> None:
        """FS_GCS_ENABLE's action if armed; said now (to any other link) and on the return."""
        action = GcsAction(round(self._params["FS_GCS_ENABLE"]))
        if not self.armed:
            self._gcs_action_taken = ": the vehicle was disarmed"
            return
        t = "" if self.mission is None or now.obs is None else (
            f" since mission time {self.mission.time_s(now.obs.step):.1f} s")
        if action is GcsAction.HOLD:
            self.set_mode(MODE_POSHOLD, now)
        elif action is GcsAction.STOP:
            self.failsafe_disarm()
        self._gcs_action_taken = f"; failsafe: {ACTION_WORDS[action]}{t}"
        self._fx.say(_M.MAV_SEVERITY_CRITICAL, f"Ground station lost: no HEARTBEAT for "
                                               f"{silent_s:.1f} s: {ACTION_WORDS[action]}")
        self._fx.hurry_status()  # the mode (or disarm) it took, told now, not at the next 1 Hz
