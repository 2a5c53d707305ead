"""Stock MAVProxy (its real console, pexpect) sets the SITL's SIM_* parameters through the
autopilot, the only component it talks to: `param set` is answered by the SITL's confirmation,
relayed (MAVProxy prints the relayed text as the vehicle's, `AP: ...`), `param fetch` reads the
value back, and a bad value is refused with the reason. The fixture (real SITL, autopilot and
MAVProxy) is tests/test_stock_mavproxy.py's.
"""

from __future__ import annotations

from tests.test_stock_mavproxy import Session, mavproxy  # noqa: F401 (the fixture)


def test_param_set_of_a_sim_parameter_is_the_sitls(mavproxy: Session) -> None:  # noqa: F811
    console = mavproxy.console
    console.run("param set SIM_THR_EFF_U 0.5", r"AP: SITL: SIM_THR_EFF_U = 0\.5 from step \d+")
    console.run("param fetch SIM_THR_EFF_U", r"SIM_THR_EFF_U = 0\.5000000")
    console.run("param set SIM_THR_EFF_U 1.5",
                r"AP: PARAM_SET SIM_THR_EFF_U refused: 1\.5 outside \[0, 1\]")
    console.run("param fetch SIM_THR_EFF_U", r"SIM_THR_EFF_U = 0\.5000000")
    console.run("param set SIM_THR_EFF_U 1", r"AP: SITL: SIM_THR_EFF_U = 1 from step \d+")
