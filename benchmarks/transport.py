"""The transport floor and the full stack, measured in the same run: `make bench` runs this.

The floor: two bare processes exchange one ODOMETRY and one HIL_ACTUATOR_CONTROLS per step over
loopback UDP with pymavlink (its own MAVLink objects, pack and parse_buffer), no physics, no
control: what Python and MAVLink can do on this machine. The stack: `python -m sitl --speed 0`,
`python -m autopilot` and `python -m groundstation run sine` (the seed's 300 s sine mission,
10,000 steps, every step recorded), each its own process, as a user starts them. Its steps/s are
the mission's steps over the ground station's wall time from arming to the last sample; the
per-step latency is the SITL's (state sent to command received, `sitl.latency_histogram`).

    .venv/bin/python benchmarks/transport.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import json
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import machine_info, write_result  # noqa: E402


def _mav(system: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
    mav.robust_parsing = True
    return mav


def floor_peer(port: int) -> None:
    """The answering end: decode each ODOMETRY, send a HIL_ACTUATOR_CONTROLS back."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.sendto(b"hello", ("127.0.0.1", port))
    mav = _mav(2)
    controls = [0.0] * 16
    while True:
        data, addr = sock.recvfrom(65535)
        if data == b"stop":
            return
        for msg in mav.parse_buffer(data) or []:
            if msg.get_type() == "ODOMETRY":
                controls[0] = msg.x * 1e-3
                reply = mavlink.MAVLink_hil_actuator_controls_message(
                    msg.time_usec, controls, 128, 1)
                sock.sendto(reply.pack(mav), addr)


def floor(steps: int) -> float:
    """Steps per second of the bare exchange."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    peer = subprocess.Popen([sys.executable, __file__, "--floor-peer",
                             str(sock.getsockname()[1])])
    try:
        _, addr = sock.recvfrom(64)
        mav = _mav(1)
        q = [1.0, 0.0, 0.0, 0.0]
        cov = [float("nan")] + [0.0] * 20
        start = time.perf_counter()
        for k in range(steps):
            msg = mavlink.MAVLink_odometry_message(
                k * 30_000, 1, 12, 0.1 * k, 0.2, 0.0, q, 0.5, 0.1, 0.0, 0.0, 0.0, 0.01, cov, cov,
                0, 1)
            sock.sendto(msg.pack(mav), addr)
            while True:
                data, _ = sock.recvfrom(65535)
                got = mav.parse_buffer(data) or []
                if any(m.get_type() == "HIL_ACTUATOR_CONTROLS" for m in got):
                    break
        elapsed = time.perf_counter() - start
        sock.sendto(b"stop", addr)
    finally:
        peer.wait(timeout=10)
        sock.close()
    return steps / elapsed


def _port_of(path: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        match = re.search(r"listening on [0-9.]+:(\d+)", path.read_text())
        if match:
            return int(match.group(1))
        if proc.poll() is not None:
            break
        time.sleep(0.02)  # polling a child's log for its port
    raise RuntimeError(f"no port in {path}: {path.read_text()}")


def stack(tmp: Path) -> dict[str, float]:
    """One full three-process run of the seed's sine mission at --speed 0."""
    logs = {name: tmp / f"{name}.log" for name in ("sitl", "autopilot", "groundstation")}
    py = [sys.executable, "-m"]
    files = {name: open(path, "w") for name, path in logs.items()}
    procs: list[subprocess.Popen] = []
    try:
        sitl = subprocess.Popen([*py, "sitl", "--listen", "127.0.0.1:0", "--speed", "0"],
                                stderr=files["sitl"], cwd=ROOT)
        procs.append(sitl)
        sitl_port = _port_of(logs["sitl"], sitl)
        gs = subprocess.Popen([*py, "groundstation", "run", "sine", "--out",
                               str(tmp / "bench.rrd"), "--json", "--listen", "127.0.0.1:0"],
                              stdout=subprocess.PIPE, stderr=files["groundstation"], cwd=ROOT)
        procs.append(gs)
        gs_port = _port_of(logs["groundstation"], gs)
        procs.append(subprocess.Popen(
            [*py, "autopilot", "--sitl", f"127.0.0.1:{sitl_port}",
             "--gcs", f"udpout:127.0.0.1:{gs_port}", "--api", f"udpout:127.0.0.1:{gs_port}"],
            stderr=files["autopilot"], cwd=ROOT))
        out, _ = gs.communicate(timeout=600)
        if gs.returncode != 0:
            raise RuntimeError(f"groundstation run failed: {logs['groundstation'].read_text()}")
        summary = json.loads(out)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            proc.wait(timeout=30)
        for f in files.values():
            f.close()
    stopped = re.search(r"command latency p50 ([0-9.]+) ms p99 ([0-9.]+) ms",
                        logs["sitl"].read_text())
    if stopped is None:
        raise RuntimeError(f"no latency in the SITL's log: {logs['sitl'].read_text()}")
    steps, wall_s = int(summary["steps"]), float(summary["wall_time_s"])
    return {"steps": steps, "wall_time_s": wall_s, "steps_per_s": steps / wall_s,
            "real_time_factor": summary["sim_time_s"] / wall_s,
            "telemetry_samples": summary["telemetry_samples"],
            "latency_p50_ms": float(stopped.group(1)), "latency_p99_ms": float(stopped.group(2))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000, help="floor: steps per repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--floor-peer", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.floor_peer is not None:
        floor_peer(args.floor_peer)
        return 0
    floors, stacks = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):  # interleaved, so both see the same machine
            floors.append(floor(args.steps))
            stacks.append(stack(Path(tmp)))
    best_floor = max(floors)
    best = max(stacks, key=lambda s: s["steps_per_s"])
    result = {
        "floor_steps_per_s": floors, "stack": stacks,
        "best_floor_steps_per_s": best_floor, "best_stack": best,
        "ratio_to_floor": best["steps_per_s"] / best_floor,
    }
    print(f"transport floor (pymavlink ODOMETRY <-> HIL_ACTUATOR_CONTROLS): "
          f"{', '.join(f'{f:,.0f}' for f in floors)} steps/s")
    for s in stacks:
        print(f"stack at --speed 0 (sine, 10,000 steps recorded): {s['steps_per_s']:,.0f} "
              f"steps/s, {s['wall_time_s']:.2f} s, {s['real_time_factor']:.0f}x real time, "
              f"latency p50 {s['latency_p50_ms']:.3f} ms p99 {s['latency_p99_ms']:.3f} ms, "
              f"{s['telemetry_samples']} samples")
    print(f"best stack / best floor: {result['ratio_to_floor']:.2f}")
    write_result("transport", {**machine_info(), "command": " ".join(sys.argv), **result})
    return 0


if __name__ == "__main__":
    sys.exit(main())
