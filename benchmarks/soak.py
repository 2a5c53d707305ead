"""`make soak`: the long soak of issue 13, in two parts (tests/test_soak.py is its two-minute
form in the suite).

1. `lossy`: a two-hour mission (7200 s of mission time, 240,000 control steps) at `--speed 0`,
   flown clean and then with both links lossy (the SITL link 5 % dropped; the ground-station
   link 10 % dropped, 5 % duplicated, 5 % reordered; tests/relay.py). Reported: whether the
   SITL's truth is the clean run's step for step, that every step was computed once, the wall
   time of each run, and the SITL's and the autopilot's resident set over the lossy mission.
2. `busy`: a ten-minute mission at `--speed 1` with every core kept busy by other processes
   (one spinning Python process per core, at the same priority). Reported: what the vehicle
   said (its STATUSTEXTs: a failsafe says so), whether the mission was flown to its end, and
   the SITL's per-step latency (state sent to command received).

    .venv/bin/python benchmarks/soak.py [lossy] [busy] [--hours H] [--busy-minutes M]
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import machine_info, write_result  # noqa: E402

from groundstation.missions import trajectory_items  # noqa: E402
from tests.lossy_flight import Flown, RelayFates, box_items, fly  # noqa: E402

SPEED_M_S = 0.5
SITL_LINK = RelayFates(31, drop=0.05, duplicate=0.0, reorder=0.0)
GCS_LINK = RelayFates(32, drop=0.10, duplicate=0.05, reorder=0.05)
LABELS = {"vehicle": "ropos", "trajectory": "box", "controller": "qv"}


def mission(duration_s: float, side_m: tuple[float, float]) -> list:
    """Laps of a box, as many as `duration_s` takes at SPEED_M_S."""
    laps = max(1, round(duration_s * SPEED_M_S / (2 * sum(side_m))))
    return box_items(trajectory_items("linear")[0], (0.0, 0.0), side_m, SPEED_M_S, laps)


def _rss_growth(run: Flown) -> dict[str, dict[str, float]]:
    """Each process's resident MB after the first tenth of the mission, at the end, and the
    largest seen after that tenth."""
    duration = run.summary["steps"] * 0.03
    out = {}
    for name, samples in run.rss_mb.items():
        later = [mb for t, mb in samples if t >= 0.1 * duration] or [samples[-1][1]]
        out[name] = {"after_first_tenth_mb": later[0], "end_mb": later[-1],
                     "max_mb": max(later), "samples": len(samples)}
    return out


def lossy(hours: float, tmp: Path) -> dict[str, object]:
    items = mission(hours * 3600.0, (400.0, 200.0))
    t0 = time.perf_counter()
    clean = fly(tmp, "clean", items, None, LABELS, stall_timeout_s=120.0)
    t1 = time.perf_counter()
    bad = fly(tmp, "lossy", items, (SITL_LINK, GCS_LINK), LABELS, sample_memory=True,
              stall_timeout_s=120.0)
    t2 = time.perf_counter()
    common = min(clean.sitl_steps, bad.sitl_steps)
    first_diff = next((k for k in range(common) if bad.truth[k] != clean.truth[k]), None)
    once = all(r.truth_records == r.sitl_steps == len(r.truth)
               and sorted(r.truth) == list(range(r.sitl_steps)) for r in (clean, bad))
    assert bad.relays is not None
    record = {
        "mission_steps": clean.summary["steps"], "lossy_mission_steps": bad.summary["steps"],
        "truth_equal_steps": common if first_diff is None else first_diff,
        "truth_equal_to_the_end": first_diff is None, "every_step_once": once,
        "clean_wall_s": t1 - t0, "lossy_wall_s": t2 - t1,
        "relay_counts": {f"{link}_{d}": vars(relay.counts(d)) for link, relay in
                         zip(("sitl", "gcs"), bad.relays, strict=True) for d in ("up", "down")},
        "telemetry_lost": bad.summary.get("telemetry_lost"), "rss": _rss_growth(bad),
        "said": bad.said,
    }
    print(f"lossy soak: {record['mission_steps']:,} steps; truth equal to the clean run's "
          f"{'to the end' if first_diff is None else f'up to step {first_diff}'}; every step "
          f"once: {once}; clean {t1 - t0:.0f} s, lossy {t2 - t1:.0f} s of wall time", flush=True)
    for name, r in record["rss"].items():
        print(f"  {name}: {r['after_first_tenth_mb']:.2f} MB after the first tenth, "
              f"{r['end_mb']:.2f} MB at the end (max {r['max_mb']:.2f})", flush=True)
    return record


def _spin() -> None:
    while True:
        pass


def busy(minutes: float, tmp: Path) -> dict[str, object]:
    items = mission(minutes * 60.0, (50.0, 25.0))
    hogs = [multiprocessing.Process(target=_spin, daemon=True)
            for _ in range(multiprocessing.cpu_count())]
    for hog in hogs:
        hog.start()
    try:
        t0 = time.perf_counter()
        run = fly(tmp, "busy", items, None, LABELS, sitl_args=("--speed", "1"),
                  stall_timeout_s=120.0)
        wall = time.perf_counter() - t0
    finally:
        for hog in hogs:
            hog.terminate()
    latency = next((line for line in run.sitl_stderr.splitlines() if "stopped at step" in line),
                   "")
    record = {"mission_steps": run.summary["steps"], "wall_s": wall, "hogs": len(hogs),
              "said": run.said, "sitl_last_line": latency,
              "telemetry_lost": run.summary.get("telemetry_lost")}
    print(f"busy soak: {run.summary['steps']:,} steps at --speed 1 in {wall:.0f} s beside "
          f"{len(hogs)} spinning processes; the vehicle said: {run.said}", flush=True)
    print(f"  SITL: {latency}", flush=True)
    return record


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("parts", nargs="*", help="lossy, busy (default: both)")
    p.add_argument("--hours", type=float, default=2.0, help="mission time of the lossy soak")
    p.add_argument("--busy-minutes", type=float, default=10.0)
    args = p.parse_args(argv)
    parts = args.parts or ["lossy", "busy"]
    if unknown := set(parts) - {"lossy", "busy"}:
        p.error(f"unknown part(s) {', '.join(sorted(unknown))}: choose lossy, busy")
    record: dict[str, object] = {"machine": machine_info(),
                                 "command": " ".join(["benchmarks/soak.py", *sys.argv[1:]])}
    with tempfile.TemporaryDirectory() as d:
        if "lossy" in parts:
            record["lossy"] = lossy(args.hours, Path(d))
        if "busy" in parts:
            record["busy"] = busy(args.busy_minutes, Path(d))
    print(f"wrote {write_result('soak', record)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
