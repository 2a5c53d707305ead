"""`make bench-batch`: vehicle-steps per second of the batch path (studies/batch.py), on one
core and on every core (`--workers`).

The seed's sine mission (300 s at dt 0.03 s: 10,000 control steps) for 1,000 / 10,000 / 100,000
scenarios: ROPOS and XX AUV, QV and CL alternating, each law with the paper's gains, the paper's
current, start poses scattered by 1 m. A vehicle-step is one control step and one BS3 plant step
of one scenario. Each size is run `--repeats` times (100,000 once); the best, the worst and the
setup share are printed and written to runs/bench/batch.json with the machine, the versions and
the command. Another Gauss-Markov line shows the cost of drawing each scenario's own noise.
Where gcc is present, a last line sets the batch path beside the C reference of its kernel
(benchmarks/c_reference: plain scalar C, and C in tiles the compiler vectorises, both equal to
the batch path bit for bit) on `--c-scenarios` QV ROPOS scenarios (constant currents, gains and
anti-windup varied), one core, the three interleaved, with the ratio numba / C tiled (issue 12's
target: at least 0.8); its figures go to the JSON record as "c_reference". Without gcc that line
is skipped.
Figures depend on the machine and on what else runs on it: quote them with both.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

from sitl.current import GaussMarkovParams
from studies.batch import default_workers, simulate_batch
from studies.scenarios import Scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from c_reference.run import measure as measure_c


def scenarios(n: int, gauss_markov: bool = False) -> list[Scenario]:
    rng = np.random.default_rng(0)
    offsets = rng.normal(size=(n, 2))
    gm = GaussMarkovParams(0.02, 30.0) if gauss_markov else None
    out = []
    for i in range(n):
        vehicle = ("ropos", "xx-auv")[i % 2]
        start = ((-2.0, 6.0), (-4.0, 8.0))[i % 2]
        out.append(Scenario(vehicle, ("qv", "cl")[(i // 2) % 2], "sine",
                            current_ned_m_s=(0.05, -0.08), gauss_markov=gm, seed=i,
                            start=(start[0] + offsets[i, 0], start[1] + offsets[i, 1], 0.0)))
    return out


def measure(n: int, repeats: int, gauss_markov: bool = False,
            workers: int = 1) -> dict[str, object]:
    scs = scenarios(n, gauss_markov)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = simulate_batch(scs, workers=workers)
        wall = time.perf_counter() - t0
        steps = int(res.steps.sum())
        runs.append({"wall_s": wall, "setup_s": res.setup_s, "loop_s": res.loop_s,
                     "vehicle_steps_per_s": steps / wall})
    rates = [r["vehicle_steps_per_s"] for r in runs]
    return {"scenarios": n, "vehicle_steps": steps, "gauss_markov": gauss_markov,
            "workers": workers,
            "repeats": repeats, "best_vehicle_steps_per_s": max(rates),
            "worst_vehicle_steps_per_s": min(rates), "runs": runs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=default_workers(),
                   help="threads for the all-cores line (default: every core)")
    p.add_argument("--c-scenarios", type=int, default=1024,
                   help="scenarios of the numba-vs-C line (0: no such line)")
    p.add_argument("--out", type=Path, default=Path("runs/bench/batch.json"))
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    simulate_batch(scenarios(4))  # compiles both laws' loops
    first_call_s = time.perf_counter() - t0
    load = os.getloadavg()
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba "
          f"{numba.__version__} on {platform.machine()} ({os.cpu_count()} cores), load "
          f"{load[0]:.2f}; first call (compile or cache) {first_call_s:.2f} s", file=sys.stderr)
    cases = []
    for n in args.sizes:
        case = measure(n, 1 if n >= 100000 else args.repeats)
        cases.append(case)
        print(f"{n:7d} scenarios: {case['best_vehicle_steps_per_s'] / 1e6:6.2f} M vehicle-steps/s"
              f" best, {case['worst_vehicle_steps_per_s'] / 1e6:6.2f} worst of "
              f"{case['repeats']}", flush=True)
    gm = measure(10000, args.repeats, gauss_markov=True)
    cases.append(gm)
    print(f"  10000 scenarios, Gauss-Markov current: {gm['best_vehicle_steps_per_s'] / 1e6:6.2f}"
          f" M vehicle-steps/s best, {gm['worst_vehicle_steps_per_s'] / 1e6:6.2f} worst",
          flush=True)
    one = max(cases[0]["best_vehicle_steps_per_s"], 1.0)
    wide = measure(args.sizes[0], args.repeats, workers=args.workers)
    cases.append(wide)
    print(f"{args.sizes[0]:7d} scenarios on {args.workers} threads: "
          f"{wide['best_vehicle_steps_per_s'] / 1e6:6.2f} M vehicle-steps/s best, "
          f"{wide['best_vehicle_steps_per_s'] / one:.2f} x one thread", flush=True)
    c_ref = measure_c(args.c_scenarios, args.repeats) if args.c_scenarios > 0 else {
        "skipped": "--c-scenarios 0"}
    if "skipped" in c_ref:
        print(f"C reference: skipped ({c_ref['skipped']})", file=sys.stderr)
    else:
        same = ", ".join(f"{name[2:]} {'yes' if c_ref[name]['bitwise_equal'] else 'NO'}"
                         for name in ("c_scalar", "c_tiled"))
        print(f"{args.c_scenarios:7d} QV ROPOS scenarios, one core, M vehicle-steps/s: numba "
              f"{c_ref['numba']['best_vehicle_steps_per_s'] / 1e6:.2f} | C scalar "
              f"{c_ref['c_scalar']['best_vehicle_steps_per_s'] / 1e6:.2f} | C tiled "
              f"{c_ref['c_tiled']['best_vehicle_steps_per_s'] / 1e6:.2f} "
              f"({c_ref['vector_width']['strict']}-wide, tiles of {c_ref['tile']}); numba / C "
              f"tiled {c_ref['numba_over_c_tiled']:.2f} (target 0.8; its loop only "
              f"{c_ref['numba_loop_over_c_tiled']:.2f}); bitwise equal to the batch path: "
              f"{same}", flush=True)
    record = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": {"platform": platform.platform(), "machine": platform.machine(),
                    "processor": platform.processor(), "cpu_count": os.cpu_count(),
                    "load_average_at_start": load},
        "python": platform.python_version(), "numpy": np.__version__,
        "numba": numba.__version__, "first_call_s": first_call_s, "cases": cases,
        "c_reference": c_ref,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
