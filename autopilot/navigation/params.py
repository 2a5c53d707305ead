"""The navigation failsafe's parameters, declared once for the autopilot's parameter table
(`autopilot.param_table` serves them with the rest), and the reactions NAV_FS_ACTION names."""

from __future__ import annotations

import enum

from autopilot.mavlink.params import ParamSpec


class NavFsAction(enum.IntEnum):
    """NAV_FS_ACTION: what the navigation failsafe does (in the spirit of ArduPilot's EKF
    failsafe and its FS_EKF_THRESH: a variance over a bound)."""

    WARN = 0  # say so (CRITICAL) and fly on, coasting on the estimate
    STOP = 1  # zero thrust, disarmed (re-arm once the estimate is good again, or to coast on)


NAV_PARAMS = (
    ParamSpec("NAV_POS_SD_MAX", 5.0, 0.01, 1e4, "m",
              "navigation failsafe: the estimate's horizontal position 1-sigma (worst "
              "direction) beyond which it is no longer good enough (with the SITL's sensors)"),
    ParamSpec("NAV_FS_ACTION", float(NavFsAction.STOP), 0, max(NavFsAction), "",
              "navigation failsafe's reaction: 0 = warn and coast on, 1 = stop (disarm, zero "
              "thrust)", whole=True),
)
