"""`python benchmarks/sensors.py`: what the simulated sensors cost the SITL (docs/sensors.md).

1. In-process: one step's sensor messages measured and framed (`SensorSuite.messages`,
   `Codec.encode`) per bundled profile, against the exact state's ODOMETRY framed, in us a step.
2. The process: `python -m sitl --speed 0 --max-steps N` answered by a bare client on a real
   socket (it answers each step's tick, HIL_SENSOR or ODOMETRY, with HIL_ACTUATOR_CONTROLS of that
   time), with and without `--sensors ropos-usbl`, interleaved `--repeats` times: steps/s and the
   ratio, in the same run. The client's decoding of the extra messages is in the figure.
Figures depend on the machine and on what else runs on it: quote them with both.
"""

from __future__ import annotations

import argparse
import re
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl.sensors import SensorSuite  # noqa: E402
from wire.codec import Codec, mavlink  # noqa: E402
from wire.messages import actuator_message, odometry_message  # noqa: E402
from wire.sensor_messages import is_dvl_odometry  # noqa: E402
from wire.sensor_profile import bundled_profile_names, load_sensor_profile  # noqa: E402

DT_US = 30_000
X = (1.0, 2.0, 0.3, 0.5, 0.0, 0.01)
CURRENT = (0.05, -0.08)


def in_process_us(steps: int) -> dict[str, float]:
    out = {}
    for name in bundled_profile_names():
        suite, codec = SensorSuite(load_sensor_profile(name), DT_US, 0), Codec(1, 191)
        t0 = time.perf_counter()
        for k in range(steps):
            for msg in suite.messages(k, X, CURRENT):
                codec.encode(msg)
        out[name] = (time.perf_counter() - t0) / steps * 1e6
    codec, x = Codec(1, 191), np.array(X)
    t0 = time.perf_counter()
    for k in range(steps):
        codec.encode(odometry_message(k * DT_US, x))
    out["exact-state ODOMETRY"] = (time.perf_counter() - t0) / steps * 1e6
    return out


def process_steps_s(extra: list[str], steps: int) -> float:
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--listen", "127.0.0.1:0", "--speed",
                             "0", "--max-steps", str(steps), *extra], cwd=ROOT,
                            stderr=subprocess.PIPE)
    seen = b""
    while (match := re.search(rb"listening on [0-9.]+:(\d+)", seen)) is None:
        line = proc.stderr.readline()
        if not line:
            raise SystemExit(f"the SITL did not start: {seen.decode(errors='replace')}")
        seen += line
    addr = ("127.0.0.1", int(match.group(1)))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    codec = Codec(1, 1)
    sock.sendto(codec.encode(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)), addr)
    started, last = None, 0
    while proc.poll() is None and last < steps:
        if not select.select([sock], [], [], 0.5)[0]:
            continue
        for msg in codec.decode_datagram(sock.recv(65536)):
            tick = msg.get_type() == "HIL_SENSOR" or (msg.get_type() == "ODOMETRY"
                                                      and not is_dvl_odometry(msg))
            if tick:
                started = time.perf_counter() if started is None else started
                last = msg.time_usec // DT_US
                sock.sendto(codec.encode(actuator_message(msg.time_usec, np.array([0.2, 0.1]),
                                                          True)), addr)
    elapsed = time.perf_counter() - (started or time.perf_counter())
    proc.wait(timeout=30)
    sock.close()
    return last / elapsed if elapsed > 0 else float("nan")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000, help="SITL steps per process run")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--in-process-steps", type=int, default=20_000)
    args = p.parse_args()
    for name, us in in_process_us(args.in_process_steps).items():
        print(f"{name}: {us:.1f} us per step")
    ratios = []
    for _ in range(args.repeats):
        plain = process_steps_s([], args.steps)
        sensed = process_steps_s(["--sensors", "ropos-usbl"], args.steps)
        ratios.append(sensed / plain)
        print(f"sitl --speed 0: {plain:.0f} steps/s plain, {sensed:.0f} with ropos-usbl, "
              f"ratio {ratios[-1]:.3f}")
    print(f"median ratio {float(np.median(ratios)):.3f} over {len(ratios)} pairs")


if __name__ == "__main__":
    main()
