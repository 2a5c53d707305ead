"""Names and numbers the autopilot and its ground stations share: flight modes (ArduSub's
custom_mode numbers, so stock ground stations name them) and the tracking laws' names by code
(the CTRL_TYPE parameter and the telemetry's law field are indexes into LAW_NAMES; the laws
themselves are registered in `autopilot.laws`).
Imports nothing, so the control laws can use it without loading pymavlink."""

from __future__ import annotations

LAW_NAMES = ("qv", "cl")  # quasi-velocity (the seed's), classic (Paliotta et al.)

MODE_MANUAL = 19
MODE_AUTO = 3
MODE_GUIDED = 4
MODE_POSHOLD = 16
MODE_NAMES = {MODE_MANUAL: "MANUAL", MODE_AUTO: "AUTO", MODE_GUIDED: "GUIDED",
              MODE_POSHOLD: "POSHOLD"}
