"""The tracking laws, registered once: `LAWS[name]` gives a law's per-step float function
(`.step`), how its constants are made from the settings and the model (`.constants`, a named
tuple whose `loop` holds the outer loop's gains as the law applies them), its paper gains, the
parameters it reads and its numeric code (CTRL_TYPE, the telemetry's `law` field:
`wire.modes.LAW_NAMES`).

One module per law (`qv`, `cl`), plus what they share (`loop`: the outer loop, the clip and
anti-windup) and the QV diagnostics (`diagnostics`). Every per-step function is plain floats and
named tuples: the autopilot calls it as Python, the batch path (`studies.batch`) compiles the very
same function with numba. Nothing else chooses a law by name: ask `law_named`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from autopilot.laws import cl, qv
from autopilot.laws.loop import StepFloats
from autopilot.laws.settings import ControllerConfig, Gains
from wire.modes import LAW_NAMES
from wire.vehicle import Vehicle

_COMMON_PARAMS = ("CTRL_KV_X", "CTRL_KP_X", "CTRL_KI_X", "CTRL_KV_Y", "CTRL_KP_Y", "CTRL_KI_Y",
                  "CTRL_HAND_L", "CTRL_AW", "LIM_SURGE_N", "LIM_YAW_NM")


@dataclass(frozen=True)
class Law:
    name: str  # as the command line (--controller) and LAW_NAMES say it
    title: str
    step: Callable[..., StepFloats]  # (x, y, psi, u, v, r, ref, E, consts, dt_s)
    constants: Callable[[ControllerConfig, Vehicle], Any]  # -> the named tuple `step` takes
    paper_gains: Gains
    param_names: tuple[str, ...]  # the parameters the law reads

    @property
    def code(self) -> int:
        """CTRL_TYPE's value and the telemetry's `law` field."""
        return LAW_NAMES.index(self.name)


LAWS: dict[str, Law] = {law.name: law for law in (
    Law("qv", "quasi-velocity, the seed's", qv.step, qv.constants, qv.PAPER_GAINS,
        (*_COMMON_PARAMS, "CTRL_EQ42")),
    Law("cl", "classic, Paliotta et al.", cl.step, cl.constants, cl.PAPER_GAINS,
        _COMMON_PARAMS),
)}
assert tuple(LAWS) == LAW_NAMES, "every law the wire numbers is registered, in its order"


def law_named(name: str) -> Law:
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"unknown law {name!r}: choose one of {', '.join(LAWS)}") from None


def law_of_code(code: int) -> Law:
    return LAWS[LAW_NAMES[code]]
