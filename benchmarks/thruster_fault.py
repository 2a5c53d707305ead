"""`.venv/bin/python benchmarks/thruster_fault.py [--vehicle ropos] [--mission sine]
[--controller qv] NAME=VALUE ...`: one mission flown by the real processes, the SITL's SIM_*
parameters set first over MAVLink (through the autopilot, as any ground station sets them),
then the same mission with none set; prints both summaries' tracking figures side by side.

Each run is a fresh SITL and autopilot on free ports at --speed 0 (`groundstation.processes`),
the project's ground station flying it (`groundstation.session.run_mission`, recordings in
--out-dir). The SIM_* sets are confirmed by the SITL's own PARAM_VALUE before the arm.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundstation.client import VehicleConnection  # noqa: E402
from groundstation.missions import mission_from_argument  # noqa: E402
from groundstation.processes import sitl_and_autopilot  # noqa: E402
from wire.codec import float32  # noqa: E402

FIGURES = ("settle_time_s", "settle_time_0.2m_s", "final_error_m", "max_abs_tau_u_N",
           "max_abs_tau_r_Nm")


def fly(vehicle: str, mission: str, controller: str, sets: dict[str, float],
        out: Path) -> dict[str, object]:
    from groundstation.session import run_mission

    conn = VehicleConnection(("127.0.0.1", 0), {"truth": ("127.0.0.1", 0)})
    try:
        with sitl_and_autopilot(vehicle, controller, conn.port, conn.extra_port("truth")):
            conn.wait_vehicle()  # ready: the SITL has spoken, a set reaches it
            for name, value in sets.items():
                got = conn.set_param(name, value)
                if got != float32(value):  # PARAM_VALUE carries a float32
                    raise SystemExit(f"{name} = {value}: the SITL holds {got} "
                                     f"({'; '.join(conn.statustexts[-2:])})")
            return run_mission(conn, mission_from_argument(mission), out,
                               {"vehicle": vehicle, "trajectory": mission,
                                "controller": controller}, with_truth=True)
    finally:
        conn.close()


def _figure(value: object) -> str:
    """A summary figure; a settle time of None: the error never stayed within the band."""
    return "never" if value is None else f"{float(value):.4g}"  # type: ignore[arg-type]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sets", nargs="+", metavar="NAME=VALUE")
    p.add_argument("--vehicle", default="ropos")
    p.add_argument("--mission", default="sine")
    p.add_argument("--controller", default="qv")
    p.add_argument("--out-dir", type=Path, default=Path("runs/thruster-fault"))
    args = p.parse_args()
    sets = {}
    for item in args.sets:
        name, _, value = item.partition("=")
        sets[name] = float(value)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    faulty = fly(args.vehicle, args.mission, args.controller, sets, args.out_dir / "fault.rrd")
    clean = fly(args.vehicle, args.mission, args.controller, {}, args.out_dir / "clean.rrd")
    print(f"{args.vehicle} {args.mission} {args.controller}: "
          + ", ".join(f"{k} = {v:g}" for k, v in sets.items()))
    print(f"{'figure':<20} {'clean':>12} {'fault':>12}")
    for key in FIGURES:
        print(f"{key:<20} {_figure(clean[key]):>12} {_figure(faulty[key]):>12}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
